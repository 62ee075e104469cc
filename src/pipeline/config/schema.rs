//! The typed tables of `pipeline.toml` (everything but the analysis
//! stages' settings, which each stage parses itself): model, campaign with
//! its strain rule, groups and overrides, trim, cost, source, and the
//! chains they expand to.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::sim::Model;

/// The strain rule: strain(γ̇, φ) = clamp((far + (near − far)·e^{−|φ−φ_J|/width})
/// · (γ̇/reference_gdot)^exponent, min, max). Defaults reproduce the paper's
/// protocol ("Model and Simulation Method"): ~10–30 at γ̇ ≥ 1e-5, 2–10 at
/// 1e-6, 0.5–2 at 1e-7, 0.5–0.8 at 2e-8, longer nearer φ_J.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct StrainRule {
    /// Where runs are longest.
    pub phi_j: f64,
    /// The γ̇ at which `far` and `near` apply.
    pub reference_gdot: f64,
    /// Strain at `reference_gdot` far from φ_J.
    pub far: f64,
    /// Strain at `reference_gdot` at φ_J.
    pub near: f64,
    /// Strain ∝ γ̇^exponent (the paper's runs get shorter in strain, longer
    /// in time, as γ̇ falls).
    pub exponent: f64,
    /// φ distance over which `near` relaxes to `far`.
    pub width: f64,
    /// Bounds.
    pub min: f64,
    /// Bounds.
    pub max: f64,
    /// Least strain of a chain's first run, which starts from a random
    /// packing and must reach steady state before the trim ends (0: none).
    pub first_min: f64,
}

impl Default for StrainRule {
    fn default() -> Self {
        StrainRule {
            phi_j: 0.8433,
            reference_gdot: 1e-6,
            far: 2.0,
            near: 10.0,
            exponent: 0.7,
            width: 0.003,
            min: 0.5,
            max: 30.0,
            first_min: 0.0,
        }
    }
}

impl StrainRule {
    /// Total strain of the run at (γ̇, φ).
    #[must_use]
    pub fn strain(&self, gdot: f64, phi: f64) -> f64 {
        let w = (-(phi - self.phi_j).abs() / self.width).exp();
        let base = self.far + (self.near - self.far) * w;
        (base * (gdot / self.reference_gdot).powf(self.exponent)).clamp(self.min, self.max)
    }
}

/// Overrides the rule's strain at one state point (optionally one N/seed).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StrainOverride {
    /// φ of the run.
    pub phi: f64,
    /// γ̇ of the run.
    pub gdot: f64,
    /// Only this N (default: all).
    #[serde(default)]
    pub n: Option<u64>,
    /// Only this seed (default: all).
    #[serde(default)]
    pub seed: Option<u64>,
    /// The strain.
    pub strain: f64,
}

/// The paper's narrowing φ window (its Fig. params): a state point is
/// simulated only where the scaling variable x = δφ/γ̇^{1/zν} is small,
/// |φ − φ_J| ≤ x_cover·γ̇^{1/zν}, so that small-x expansions of the scaling
/// functions apply; the window shrinks as γ̇ falls.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PhiWindow {
    /// Centre of the window (the paper's φ_J = 0.84335).
    pub phi_j: f64,
    /// 1/zν (the paper's 0.32).
    pub inv_znu: f64,
    /// Largest |x| simulated.
    pub x_cover: f64,
}

impl PhiWindow {
    /// Whether (φ, γ̇) lies inside the window.
    #[must_use]
    pub fn contains(&self, phi: f64, gdot: f64) -> bool {
        (phi - self.phi_j).abs() <= self.x_cover * gdot.powf(self.inv_znu)
    }
}

/// A group of chains: every (N, φ, seed) gets the whole γ̇ ladder (or, with
/// a `window`, the part of it inside the window).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Group {
    /// System sizes.
    pub n: Vec<u64>,
    /// Packing fractions (listed).
    #[serde(default)]
    pub phi: Vec<f64>,
    /// Packing fractions as `[from, to, count]` (inclusive, evenly spaced),
    /// added to `phi`.
    #[serde(default)]
    pub phi_linspace: Option<(f64, f64, u64)>,
    /// The γ̇ ladder (run in decreasing order).
    pub gdot: Vec<f64>,
    /// Seeds (default: the campaign's).
    #[serde(default)]
    pub seeds: Option<Vec<u64>>,
    /// This group's strain rule (default: the campaign's), e.g. long runs
    /// far below φ_J for the hard-core limit.
    #[serde(default)]
    pub strain: Option<StrainRule>,
    /// Keep only the state points inside this φ window. A chain's ladder
    /// then ends where its φ leaves the window (it only narrows with γ̇);
    /// a φ outside at every γ̇ gets no chain.
    #[serde(default)]
    pub window: Option<PhiWindow>,
}

/// `[campaign]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CampaignSettings {
    /// Default seeds of every group.
    pub seeds: Vec<u64>,
    /// Strain between samples.
    pub sample_every: f64,
    /// Wall seconds between checkpoints of a running simulation.
    pub checkpoint_every_s: f64,
    /// The strain rule.
    pub strain: StrainRule,
    /// Per-state-point strain overrides.
    #[serde(rename = "override")]
    pub overrides: Vec<StrainOverride>,
    /// The chains.
    pub group: Vec<Group>,
}

impl Default for CampaignSettings {
    fn default() -> Self {
        CampaignSettings {
            seeds: vec![1],
            sample_every: 1e-3,
            checkpoint_every_s: 300.0,
            strain: StrainRule::default(),
            overrides: Vec::new(),
            group: Vec::new(),
        }
    }
}

/// `[model]`; defaults are the paper's model.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSettings {
    /// Elasticity parameter Q (k_d = 1/Q).
    pub q: f64,
    /// Elastic exponent α.
    pub alpha: f64,
    /// d_b/d_s.
    pub size_ratio: f64,
    /// Time step.
    pub dt: f64,
}

impl Default for ModelSettings {
    fn default() -> Self {
        let m = Model::default();
        ModelSettings {
            q: m.q,
            alpha: m.alpha,
            size_ratio: m.size_ratio,
            dt: m.dt,
        }
    }
}

/// `[trim]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TrimSettings {
    /// Fraction of each run's strain discarded as transient (paper: 20 %).
    pub fraction: f64,
}

impl Default for TrimSettings {
    fn default() -> Self {
        TrimSettings { fraction: 0.2 }
    }
}

/// `[cost]`: how `--dry-run` turns particle-steps into core-hours.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CostSettings {
    /// Engine throughput per core. Used unless the store holds a
    /// measurement (`bench.json`, written by `jamming bench`).
    pub particle_steps_per_core_second: f64,
    /// The averages stage: kept samples read and averaged per core-second.
    pub analysis_samples_per_core_second: f64,
    /// The analysis stages after the averages (fits, audit, Table I):
    /// core-seconds per planned state point.
    pub analysis_core_seconds_per_point: f64,
}

impl Default for CostSettings {
    fn default() -> Self {
        // Measured: see `jamming bench`; a conservative single-core figure
        // for N ≈ 1000 at φ ≈ φ_J on the 2-core development machine. The
        // analysis figures: the laptop campaign's averages (3.3e5 kept
        // samples in 1.1 s) and its other stages (154 state points in
        // ≈ 12 s on 2 threads, 0.16 core-s a point) on the same machine,
        // with a factor of 3 for a loaded machine.
        CostSettings {
            particle_steps_per_core_second: 5.0e6,
            analysis_samples_per_core_second: 1.0e5,
            analysis_core_seconds_per_point: 0.5,
        }
    }
}

/// `[report]`: what the report states that no stored table holds. Read by
/// the report alone: it enters no stage's key, so changing it reuses every
/// stored result.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ReportSettings {
    /// Departures from the paper found outside the stored tables (a
    /// control run's reading, a protocol choice), each one sentence; the
    /// report lists them with the departures it reads off the tables.
    pub departures: Vec<String>,
}

/// `[source]`: analyse averages from another code instead of simulating.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SourceSettings {
    /// CSV with header `phi,gdot,N,p,p_err,sigma,sigma_err` (relative to
    /// the config file).
    pub averages: PathBuf,
}

/// One run of a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    /// Strain rate.
    pub gdot: f64,
    /// Strain added by this run.
    pub strain: f64,
}

/// A chain: one (N, φ, seed), γ̇ decreasing, each run starting from the
/// previous one's final configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// Particles.
    pub n: u64,
    /// Packing fraction.
    pub phi: f64,
    /// Seed of the random initial configuration.
    pub seed: u64,
    /// The runs, γ̇ decreasing.
    pub runs: Vec<RunPlan>,
}

impl Chain {
    /// Stable identifier (also the unit id of `jamming exec`).
    #[must_use]
    pub fn id(&self) -> String {
        format!(
            "chain/N={}/phi={}/seed={}",
            self.n,
            decimal(self.phi),
            self.seed
        )
    }
}

/// A value as a person wrote it: rounded to 13 significant digits and
/// printed in the shortest form that reads back as that rounded value, so
/// a linspace's round-off (0.8160000000000001) shows as 0.816 in labels
/// and ids, while values that differ in the first 13 digits (every
/// campaign's φ and γ̇ do, by 10⁻⁴ relative or more) stay distinct.
/// Only for display and ids: keys hash the exact value.
#[must_use]
pub fn decimal(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let rounded: f64 = format!("{x:.12e}").parse().unwrap_or(x);
    format!("{rounded}")
}

#[cfg(test)]
mod tests {
    use super::decimal;

    #[test]
    fn decimal_undoes_linspace_round_off_and_keeps_neighbours_apart() {
        // 0.8 + 8·0.002 in binary is 0.8160000000000001.
        let phi = 0.8 + 8.0 * 0.002;
        assert_ne!(format!("{phi}"), "0.816");
        assert_eq!(decimal(phi), "0.816");
        assert_eq!(decimal(0.8433), "0.8433");
        assert_eq!(decimal(2e-8), "0.00000002");
        // Neighbours 10⁻⁹ apart (far closer than any campaign spaces φ)
        // stay distinct.
        assert_ne!(decimal(0.8433), decimal(0.8433 + 1e-9));
    }
}
