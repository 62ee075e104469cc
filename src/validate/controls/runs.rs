//! The stored runs of the controls campaign, read through each preset's
//! plan, and their seeds grouped into state points.

use std::collections::{BTreeMap, BTreeSet};

use crate::analysis::stats;
use crate::pipeline::config::Config;
use crate::pipeline::stages::names;
use crate::pipeline::{Options, PipelineError, Runner, Silent, Status};
use crate::store::{Store, Table, TableError};

use super::super::{RunMeans, Series2, combine};
use super::MIN_SEEDS;

/// One stored, trimmed run of the controls campaign.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    pub n: u64,
    pub phi: f64,
    pub gdot: f64,
    pub dt: f64,
    pub seed: u64,
    /// Means and blocking errors of the kept series.
    pub means: RunMeans,
    /// The kept series passes the drift test (`stats::drift`).
    pub steady: bool,
}

/// What the store holds of the campaign.
#[derive(Debug, Clone, Default)]
pub struct Collected {
    /// Every stored run once, in (N, φ, γ̇, Δt, seed) order.
    pub runs: Vec<Run>,
    /// Particle-steps of the stored simulate runs (each key once).
    pub particle_steps_done: u64,
    /// Particle-steps of the planned runs not stored yet.
    pub particle_steps_missing: u64,
    /// Planned runs not stored yet.
    pub runs_missing: usize,
}

/// Means, blocking errors and steadiness of one trimmed series (`p`,
/// `sigma`, `strain` columns), as the averages stage computes them.
///
/// # Errors
/// A missing column.
pub fn run_means(t: &Table) -> Result<(RunMeans, bool), TableError> {
    let p = t.f64("p")?;
    let s = t.f64("sigma")?;
    let strain = t.f64("strain")?;
    let means = Series2 {
        p: p.to_vec(),
        sigma: s.to_vec(),
    }
    .means();
    let dp = stats::drift(p, strain).worst();
    let ds = stats::drift(s, strain).worst();
    // NaN (too short to judge) is not steady.
    let steady = dp <= stats::DRIFT_LIMIT && ds <= stats::DRIFT_LIMIT;
    Ok((means, steady))
}

/// Reads every stored run of `configs` (the presets of one campaign file)
/// from `store`, through each preset's plan: a run is read when its trim
/// is stored (cached, or stale by code: the engine is unchanged by what
/// marks it stale), and skipped, counted as missing, otherwise.
///
/// # Errors
/// The store or a stored table failed to read.
pub fn collect(store: &Store, configs: &[Config]) -> Result<Collected, PipelineError> {
    let mut out = Collected::default();
    let mut seen_sim = BTreeSet::new();
    let mut seen_trim = BTreeSet::new();
    let mut missing = BTreeSet::new();
    let mut runs: BTreeMap<(u64, u64, u64, u64, u64), Run> = BTreeMap::new();
    let stored = |s: Status| matches!(s, Status::Cached | Status::Stale);
    for config in configs {
        let opts = Options {
            threads: 1,
            reports: std::path::PathBuf::new(),
        };
        let plan = Runner::new(store, config, opts, &Silent).plan()?;
        // The plan lists each chain's runs in order, simulate then trim.
        let mut items = plan
            .items
            .iter()
            .filter(|i| i.stage == names::SIMULATE || i.stage == names::TRIM);
        for ch in &config.chains {
            for run in &ch.runs {
                let (Some(sim), Some(trim)) = (items.next(), items.next()) else {
                    return Err(PipelineError::UnknownUnit(format!(
                        "{}: the plan has fewer runs than the chain",
                        ch.id()
                    )));
                };
                let id = (
                    ch.n,
                    ch.phi.to_bits(),
                    run.gdot.to_bits(),
                    config.model.dt.to_bits(),
                    ch.seed,
                );
                if !(stored(sim.status) && stored(trim.status)) {
                    if missing.insert(id) {
                        out.particle_steps_missing += sim.particle_steps;
                    }
                    continue;
                }
                let (Some(sk), Some(tk)) = (&sim.key, &trim.key) else {
                    continue;
                };
                if seen_sim.insert(sk.clone()) {
                    out.particle_steps_done += sim.particle_steps;
                }
                if !seen_trim.insert(tk.clone()) {
                    continue;
                }
                let table = store.read_primary(names::TRIM, tk)?;
                let (means, steady) = run_means(&table).map_err(|source| PipelineError::Table {
                    label: trim.label.clone(),
                    source,
                })?;
                runs.insert(
                    id,
                    Run {
                        n: ch.n,
                        phi: ch.phi,
                        gdot: run.gdot,
                        dt: config.model.dt,
                        seed: ch.seed,
                        means,
                        steady,
                    },
                );
            }
        }
    }
    // A run listed as missing by one preset and stored by another (a chain
    // still running under a longer ladder) is stored.
    let stored_ids: BTreeSet<_> = runs.keys().copied().collect();
    out.runs_missing = missing.difference(&stored_ids).count();
    out.runs = runs.into_values().collect();
    Ok(out)
}

/// The seeds of one state point (N, φ, γ̇) at one Δt.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    pub n: u64,
    pub phi: f64,
    pub gdot: f64,
    pub dt: f64,
    pub seeds: Vec<u64>,
    /// Seed means of p, σ, μ (μ: the mean of each seed's σ/p).
    pub mean: [f64; 3],
    /// Standard error of each mean from the scatter over seeds (NaN below
    /// [`MIN_SEEDS`]).
    pub err: [f64; 3],
    /// The seeds' blocking errors combined as for independent runs,
    /// √Σe²/k: what the error of the mean would be if blocking were right.
    pub blocking: [f64; 3],
    /// Relative error of one run (mean of blocking error / value over the
    /// seeds): the error a one-seed campaign point carries.
    pub one_run_rel: [f64; 3],
    /// Per-seed correlations of (p, σ), (p, μ), (σ, μ) (NaN below 3 seeds).
    pub corr: [f64; 3],
    /// Seeds whose kept series passes the drift test.
    pub steady: usize,
}

impl Point {
    /// Scatter / blocking error of quantity `q`: > 1 where one run's
    /// blocking error understates the run-to-run scatter.
    #[must_use]
    pub fn ratio(&self, q: usize) -> f64 {
        self.err[q] / self.blocking[q]
    }

    /// The error the fits use: the seeds' scatter, or the blocking error
    /// where that is larger. Three to eight seeds can scatter less than
    /// they should by chance (the scatter of 3 seeds is uncertain by 50 %),
    /// and an error that small would make a chance agreement look like a
    /// precise one; the averages stage combines seeds by the same rule.
    /// NaN below [`MIN_SEEDS`].
    #[must_use]
    pub fn fit_err(&self, q: usize) -> f64 {
        if self.err[q].is_nan() {
            f64::NAN
        } else {
            self.err[q].max(self.blocking[q])
        }
    }
}

/// Pearson correlation of two equally long samples; NaN below 3 values or
/// where one does not vary.
#[must_use]
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let k = a.len();
    if k < 3 || b.len() != k {
        return f64::NAN;
    }
    let (ma, mb) = (stats::mean(a), stats::mean(b));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    let d = (saa * sbb).sqrt();
    if d > 0.0 { sab / d } else { f64::NAN }
}

/// Groups runs by (N, φ, γ̇, Δt) and combines their seeds.
#[must_use]
pub fn points(runs: &[Run]) -> Vec<Point> {
    let mut by: BTreeMap<(u64, u64, u64, u64), Vec<&Run>> = BTreeMap::new();
    for r in runs {
        by.entry((r.n, r.phi.to_bits(), r.gdot.to_bits(), r.dt.to_bits()))
            .or_default()
            .push(r);
    }
    by.into_values()
        .map(|rs| {
            let means: Vec<RunMeans> = rs.iter().map(|r| r.means).collect();
            let row = combine(&means);
            let k = means.len();
            let vals = |f: fn(&RunMeans) -> f64| means.iter().map(f).collect::<Vec<f64>>();
            let (p, s, mu) = (vals(|m| m.p), vals(|m| m.sigma), vals(|m| m.mu));
            let rel = |v: fn(&RunMeans) -> f64, e: fn(&RunMeans) -> f64| {
                means.iter().map(|m| e(m) / v(m).abs()).sum::<f64>() / k as f64
            };
            let mut err = row.scatter;
            if k < MIN_SEEDS {
                err = [f64::NAN; 3];
            }
            Point {
                n: rs[0].n,
                phi: rs[0].phi,
                gdot: rs[0].gdot,
                dt: rs[0].dt,
                seeds: rs.iter().map(|r| r.seed).collect(),
                mean: row.mean,
                err,
                blocking: row.blocking,
                one_run_rel: [
                    rel(|m| m.p, |m| m.p_blk),
                    rel(|m| m.sigma, |m| m.sigma_blk),
                    rel(|m| m.mu, |m| m.mu_blk),
                ],
                corr: [pearson(&p, &s), pearson(&p, &mu), pearson(&s, &mu)],
                steady: rs.iter().filter(|r| r.steady).count(),
            }
        })
        .collect()
}
