//! Finite size (Appendix A, Fig. finitesize): p and σ versus γ̇ for several N
//! at φ = 0.8433, the low-γ̇ plateau of each N, and whether the two largest N
//! agree.
//!
//! # Plateau rule
//!
//! For one N and one observable, sort by ascending γ̇ and grow a run from the
//! lowest γ̇ upward: the next point joins while it agrees with the run's
//! weighted mean within `agree_sigma` · √(σ_point² + σ_mean²) (default 2σ).
//! A run of at least two points is a plateau: its value is the weighted mean,
//! its error 1/√Σw, and γ̇* is the largest γ̇ in the run. In the paper's picture,
//! a plateau means L ~ ξ (a finite-size effect); an N without one is in the
//! infinite-size limit over the simulated γ̇.
//!
//! # Size comparison
//!
//! For the two largest N, at every γ̇ both have, zᵢ = (y_a − y_b)/√(σ_a² + σ_b²).
//! They "agree" when χ² = Σ zᵢ² is at most the 95 % quantile of χ² with
//! n_common degrees of freedom (Wilson–Hilferty approximation, good to ~1 %
//! for n ≥ 2). A per-point test (every |zᵢ| ≤ 2) would flag a spurious size
//! effect in a third of nine-point comparisons by chance alone.

use crate::average::{Average, Observable};
use crate::outcome::Outcome;
use std::collections::BTreeMap;

/// Bad settings: the only error of this module.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FiniteSizeError {
    /// A settings field out of range.
    #[error("finite_size settings: field `{field}` = {value}: {reason}")]
    Settings {
        /// Field name as in the `[finite_size]` table.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// Why.
        reason: &'static str,
    },
}

/// Settings; `Default` = the paper's φ = 0.8433.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct FiniteSizeSettings {
    /// The φ of the study.
    pub phi: f64,
    /// For each N, the nearest simulated φ is used if within this of `phi`.
    pub max_dphi: f64,
    /// Agreement threshold of the plateau rule, in σ.
    pub agree_sigma: f64,
}

impl Default for FiniteSizeSettings {
    fn default() -> Self {
        Self {
            phi: 0.8433,
            // Half the paper's finest φ spacing near φ_J (10⁻⁴): an N never
            // borrows its neighbour grid φ (0.8434) for the study φ.
            max_dphi: 5e-5,
            agree_sigma: 2.0,
        }
    }
}

impl FiniteSizeSettings {
    /// # Errors
    /// [`FiniteSizeError::Settings`] naming the field.
    pub fn validate(&self) -> Result<(), FiniteSizeError> {
        let bad = |field, value, reason| {
            Err(FiniteSizeError::Settings {
                field,
                value,
                reason,
            })
        };
        if !(self.phi.is_finite() && self.phi > 0.0 && self.phi < 1.0) {
            return bad("phi", self.phi, "must be in (0, 1)");
        }
        if !(self.max_dphi.is_finite() && self.max_dphi >= 0.0) {
            return bad("max_dphi", self.max_dphi, "must be finite and >= 0");
        }
        if !(self.agree_sigma.is_finite() && self.agree_sigma > 0.0) {
            return bad("agree_sigma", self.agree_sigma, "must be finite and > 0");
        }
        Ok(())
    }
}

/// One (N, γ̇) point at the study φ: the figure's data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FsPoint {
    /// System size.
    pub n: u64,
    /// The simulated φ used for this N.
    pub phi: f64,
    /// Strain rate.
    pub gdot: f64,
    /// Pressure and error.
    pub p: f64,
    /// One standard error of `p`.
    pub p_err: f64,
    /// Shear stress and error.
    pub sigma: f64,
    /// One standard error of `sigma`.
    pub sigma_err: f64,
}

/// The plateau of one N and observable (a row of `finite_size.csv`).
#[derive(Debug, Clone, PartialEq)]
pub struct Plateau {
    /// System size.
    pub n: u64,
    /// p or σ.
    pub observable: Observable,
    /// Whether a plateau was found.
    pub has_plateau: bool,
    /// Plateau value p* or σ* (NaN if none).
    pub value: f64,
    /// Its standard error.
    pub value_err: f64,
    /// Largest γ̇ on the plateau (NaN if none).
    pub gdot_star: f64,
    /// Points on the plateau.
    pub n_plateau: usize,
    /// Points of this N.
    pub n_points: usize,
    /// Why there is or is not a plateau.
    pub reason: String,
}

/// The two largest N compared at their common γ̇.
#[derive(Debug, Clone, PartialEq)]
pub struct SizeComparison {
    /// p or σ.
    pub observable: Observable,
    /// Second-largest N.
    pub n_a: u64,
    /// Largest N.
    pub n_b: u64,
    /// Common γ̇ compared.
    pub n_common: usize,
    /// Largest |y_a − y_b| / √(σ_a² + σ_b²).
    pub max_dev_sigma: f64,
    /// Σ zᵢ².
    pub chi2: f64,
    /// The 95 % quantile of χ²(n_common) it is compared with.
    pub chi2_95: f64,
    /// `chi2 ≤ chi2_95`.
    pub agree: bool,
}

/// Everything the finite_size stage writes.
#[derive(Debug, Clone, PartialEq)]
pub struct FiniteSize {
    /// The study φ.
    pub phi: f64,
    /// Points, ascending (N, γ̇).
    pub points: Vec<FsPoint>,
    /// Per N (ascending) the p row then the σ row.
    pub plateaus: Vec<Plateau>,
    /// p then σ; empty with fewer than two N.
    pub comparisons: Vec<SizeComparison>,
    /// Empty when fewer than two N are found at the study φ.
    pub outcome: Outcome,
}

/// Collects the points at the study φ and applies both rules.
///
/// # Errors
/// Bad settings only; fewer than two N give [`Outcome::Empty`].
pub fn analyse(avgs: &[Average], s: &FiniteSizeSettings) -> Result<FiniteSize, FiniteSizeError> {
    s.validate()?;
    let mut by_n: BTreeMap<u64, Vec<&Average>> = BTreeMap::new();
    for a in avgs.iter().filter(|a| {
        a.phi.is_finite()
            && a.gdot.is_finite()
            && a.gdot > 0.0
            && (a.phi - s.phi).abs() <= s.max_dphi
    }) {
        by_n.entry(a.n).or_default().push(a);
    }
    let mut points = Vec::new();
    for rows in by_n.values() {
        // The φ nearest the target for this N (ties → lower φ).
        let best = rows.iter().map(|a| a.phi).min_by(|a, b| {
            (a - s.phi)
                .abs()
                .total_cmp(&(b - s.phi).abs())
                .then(a.total_cmp(b))
        });
        let Some(phi) = best else { continue };
        let mut these: Vec<FsPoint> = rows
            .iter()
            .filter(|a| a.phi.to_bits() == phi.to_bits())
            .map(|a| FsPoint {
                n: a.n,
                phi: a.phi,
                gdot: a.gdot,
                p: a.p,
                p_err: a.p_err,
                sigma: a.sigma,
                sigma_err: a.sigma_err,
            })
            .collect();
        these.sort_by(|a, b| a.gdot.total_cmp(&b.gdot));
        points.extend(these);
    }
    let sizes: Vec<u64> = by_n.keys().copied().collect();
    let mut plateaus = Vec::new();
    for &n in &sizes {
        let pts: Vec<&FsPoint> = points.iter().filter(|p| p.n == n).collect();
        for obs in Observable::ALL {
            let series: Vec<(f64, f64, f64)> = pts
                .iter()
                .map(|p| (p.gdot, val(p, obs).0, val(p, obs).1))
                .collect();
            plateaus.push(plateau(n, obs, &series, s.agree_sigma));
        }
    }
    let mut comparisons = Vec::new();
    if let [.., na, nb] = sizes[..] {
        for obs in Observable::ALL {
            comparisons.push(compare(&points, na, nb, obs));
        }
    }
    let outcome = match sizes.len() {
        0 => Outcome::Empty(format!(
            "no state points within {} of φ = {}",
            s.max_dphi, s.phi
        )),
        1 => Outcome::Empty(format!(
            "only N = {} has points within {} of φ = {}: a size comparison needs >= 2 N",
            sizes[0], s.max_dphi, s.phi
        )),
        _ => Outcome::Ok,
    };
    Ok(FiniteSize {
        phi: s.phi,
        points,
        plateaus,
        comparisons,
        outcome,
    })
}

fn val(p: &FsPoint, obs: Observable) -> (f64, f64) {
    match obs {
        Observable::P => (p.p, p.p_err),
        Observable::Sigma => (p.sigma, p.sigma_err),
    }
}

/// The plateau rule of the module docs on (γ̇, y, σ) ascending in γ̇.
#[must_use]
pub fn plateau(
    n: u64,
    observable: Observable,
    series: &[(f64, f64, f64)],
    agree_sigma: f64,
) -> Plateau {
    let good: Vec<(f64, f64, f64)> = series
        .iter()
        .copied()
        .filter(|&(_, y, e)| y.is_finite() && e.is_finite() && e > 0.0)
        .collect();
    let mut row = Plateau {
        n,
        observable,
        has_plateau: false,
        value: f64::NAN,
        value_err: f64::NAN,
        gdot_star: f64::NAN,
        n_plateau: 0,
        n_points: series.len(),
        reason: String::new(),
    };
    if good.len() < 2 {
        row.reason = format!("{} usable γ̇: a plateau needs >= 2", good.len());
        return row;
    }
    let (mut sw, mut swy) = (0.0, 0.0);
    let mut k = 0;
    let mut last_dev = 0.0;
    for &(_, y, e) in &good {
        let w = e.powi(-2);
        if k > 0 {
            let mean = swy / sw;
            let dev = (y - mean).abs() / (e * e + 1.0 / sw).sqrt();
            if dev > agree_sigma {
                last_dev = dev;
                break;
            }
        }
        sw += w;
        swy += w * y;
        k += 1;
    }
    if k < 2 {
        row.reason = format!(
            "{} changes between the two lowest γ̇ by {last_dev:.1}σ > {agree_sigma}σ: no plateau",
            observable.name()
        );
        return row;
    }
    row.has_plateau = true;
    row.value = swy / sw;
    row.value_err = sw.powf(-0.5);
    row.gdot_star = good[k - 1].0;
    row.n_plateau = k;
    row.reason = if k == good.len() {
        format!("all {k} γ̇ agree within {agree_sigma}σ: plateau over the whole range")
    } else {
        format!("{k} lowest γ̇ agree within {agree_sigma}σ; the next deviates by {last_dev:.1}σ")
    };
    row
}

/// 95 % quantile of χ² with `k` degrees of freedom (Wilson–Hilferty).
#[must_use]
pub fn chi2_quantile_95(k: usize) -> f64 {
    if k == 0 {
        return f64::NAN;
    }
    let k = k as f64;
    let z = 1.644_853_626_951_472_2; // Φ⁻¹(0.95)
    let c = 2.0 / (9.0 * k);
    k * (1.0 - c + z * c.sqrt()).powi(3)
}

fn compare(points: &[FsPoint], na: u64, nb: u64, obs: Observable) -> SizeComparison {
    let a: Vec<&FsPoint> = points.iter().filter(|p| p.n == na).collect();
    let mut n_common = 0;
    let mut max_dev: f64 = 0.0;
    let mut chi2 = 0.0;
    for pb in points.iter().filter(|p| p.n == nb) {
        // Same γ̇ to 1e-9 relative: γ̇ comes from one config ladder.
        if let Some(pa) = a
            .iter()
            .find(|p| ((p.gdot - pb.gdot) / pb.gdot).abs() < 1e-9)
        {
            let (ya, ea) = val(pa, obs);
            let (yb, eb) = val(pb, obs);
            let dev = (ya - yb).abs() / (ea * ea + eb * eb).sqrt();
            if dev.is_finite() {
                n_common += 1;
                max_dev = max_dev.max(dev);
                chi2 += dev * dev;
            }
        }
    }
    let chi2_95 = chi2_quantile_95(n_common);
    SizeComparison {
        observable: obs,
        n_a: na,
        n_b: nb,
        n_common,
        max_dev_sigma: if n_common > 0 { max_dev } else { f64::NAN },
        chi2: if n_common > 0 { chi2 } else { f64::NAN },
        chi2_95,
        agree: n_common > 0 && chi2 <= chi2_95,
    }
}
