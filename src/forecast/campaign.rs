//! The campaign as the forecast sees it: its planned state points (seeds
//! pooled), its fit windows and N, and what-if variants of it.

use std::collections::BTreeMap;

use crate::analysis::forecast::ForecastWindow;
use crate::pipeline::config::Config;

use super::*;

/// A modified campaign, without editing the file.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Multiply every run's strain.
    pub strain_scale: f64,
    /// Drop the k lowest γ̇ of the campaign's ladder.
    pub drop_lowest: usize,
    /// Every chain at this N instead.
    pub n: Option<u64>,
}

impl Default for Variant {
    fn default() -> Self {
        Variant {
            strain_scale: 1.0,
            drop_lowest: 0,
            n: None,
        }
    }
}

impl Variant {
    /// `preset`, `strain ×2`, `drop 1 lowest γ̇`, `N = 4096`, combined with `, `.
    #[must_use]
    pub fn label(&self) -> String {
        let mut parts = Vec::new();
        if (self.strain_scale - 1.0).abs() > 1e-12 {
            parts.push(format!("strain ×{}", self.strain_scale));
        }
        if self.drop_lowest > 0 {
            parts.push(format!("drop {} lowest γ̇", self.drop_lowest));
        }
        if let Some(n) = self.n {
            parts.push(format!("N = {n}"));
        }
        if parts.is_empty() {
            "preset".into()
        } else {
            parts.join(", ")
        }
    }

    /// Range checks.
    ///
    /// # Errors
    /// A non-positive scale or N.
    pub fn check(&self) -> Result<(), ForecastFileError> {
        if !(self.strain_scale.is_finite() && self.strain_scale > 0.0) {
            return Err(ForecastFileError::Setting {
                field: "--scale-strain".into(),
                reason: format!("{} must be finite and > 0", self.strain_scale),
            });
        }
        if self.n == Some(0) {
            return Err(ForecastFileError::Setting {
                field: "--n".into(),
                reason: "must be > 0".into(),
            });
        }
        Ok(())
    }
}

/// One planned state point (seeds pooled).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planned {
    /// φ.
    pub phi: f64,
    /// γ̇.
    pub gdot: f64,
    /// N.
    pub n: u64,
    /// Kept strain summed over seeds.
    pub strain_kept: f64,
    /// Runs pooled (seeds).
    pub runs: u32,
    /// Particle-steps of those runs.
    pub particle_steps: f64,
}

/// The campaign's state points under `variant`, sorted by (φ, γ̇, N).
#[must_use]
pub fn planned(config: &Config, variant: &Variant) -> Vec<Planned> {
    let mut ladder: Vec<f64> = config
        .chains
        .iter()
        .flat_map(|c| c.runs.iter().map(|r| r.gdot))
        .collect();
    ladder.sort_by(f64::total_cmp);
    ladder.dedup();
    let dropped: Vec<f64> = ladder.iter().take(variant.drop_lowest).copied().collect();
    let keep = 1.0 - config.trim.fraction;
    let mut by: BTreeMap<(u64, u64, u64), Planned> = BTreeMap::new();
    for c in &config.chains {
        let n = variant.n.unwrap_or(c.n);
        for r in &c.runs {
            if dropped.iter().any(|d| d.to_bits() == r.gdot.to_bits()) {
                continue;
            }
            let strain = r.strain * variant.strain_scale;
            #[allow(clippy::cast_precision_loss)]
            let steps = (strain / (r.gdot * config.model.dt)).round() * n as f64;
            // Sort key: φ and γ̇ are positive, so their bit patterns order
            // like the values.
            let e = by
                .entry((c.phi.to_bits(), r.gdot.to_bits(), n))
                .or_insert(Planned {
                    phi: c.phi,
                    gdot: r.gdot,
                    n,
                    strain_kept: 0.0,
                    runs: 0,
                    particle_steps: 0.0,
                });
            e.strain_kept += keep * strain;
            e.runs += 1;
            e.particle_steps += steps;
        }
    }
    by.into_values().collect()
}

/// The fit windows of the campaign's `[fits]` (shared by both models).
///
/// # Errors
/// When the configuration has no `[fits]` settings (a registry without the
/// plain fits).
pub fn windows(config: &Config) -> Result<Vec<ForecastWindow>, ForecastFileError> {
    let fits = config.fits().ok_or_else(|| ForecastFileError::Setting {
        field: "[fits]".into(),
        reason: "no plain-fits stage reads it".into(),
    })?;
    let (g, x, lo, hi) = (&fits.gdot_max, &fits.x_max, fits.phi_min, fits.phi_max);
    Ok(g.iter()
        .flat_map(|&gdot_max| {
            x.iter().map(move |&x_max| ForecastWindow {
                gdot_max,
                x_max,
                phi_min: lo,
                phi_max: hi,
            })
        })
        .collect())
}

/// The system size the campaign's scaling fits use: `[fits] n` (when the
/// plan has points there), or (0, the default) the main N of the planned points — the one with the most state
/// points, ties → the larger — as the fits stage picks it from the
/// averages. Other sizes belong to the finite-size stage and are not in any
/// fit window.
#[must_use]
pub fn fit_n(config: &Config, planned: &[Planned]) -> u64 {
    let set = config.fits().map_or(0, |fits| fits.n);
    // A what-if at another N plans no point at the configured one.
    if set > 0 && planned.iter().any(|p| p.n == set) {
        return set;
    }
    planned_main_n(planned)
}

/// The N with the most planned state points (ties → the larger): the one
/// rule of [`crate::analysis::average::main_n_of`]; 0 for none.
#[must_use]
pub fn planned_main_n(planned: &[Planned]) -> u64 {
    crate::analysis::average::main_n_of(planned.iter().map(|p| p.n)).unwrap_or(0)
}
