//! Hard-core limit: inverted dilatancy law I(φ) and friction law μ(φ)
//! (paper, "Hard-core limit", Eqs. ec1, emuphi).
//!
//! # Selection rule (which state points are in the hard-core limit)
//!
//! The hard-core limit is where B_p = p/γ̇² no longer depends on γ̇. Only one
//! system size is used: [`HardcoreSettings::n`], or by default the N with the
//! most state points (ties → the larger N), because the finite-size campaign
//! adds other N at φ ≈ φ_J that must not mix into these fits. At each φ of that
//! N with at least two γ̇, a **plateau** is sought: the longest run of
//! consecutive rates (ascending γ̇; at least `min_plateau` = 3 where the φ
//! has them, else all it has) whose B_p agree by a χ² test, χ² about their
//! weighted mean ≤ dof + `agree_sigma`·√(2 dof) (z = 2: about the 95 %
//! quantile, [`chi2_bound`]); ties go to the run at the lower rates. The φ is
//! hard-core when a plateau exists and its mean B_p has a relative error at
//! most `max_rel_err`; its point is the plateau's weighted mean of B_p (so
//! I = B_p^{−1/2}) and of μ. Comparing only the two lowest rates, as before,
//! kept the shortest and noisiest run, the one most exposed to its chain's
//! start-up; a contaminated lowest rate now fails the test and the plateau
//! is the run above it. Points without a plateau are kept in the output with
//! the reason, so the figure can show them. Above φ_J, B_p grows as γ̇ falls
//! (p → the yield stress), so the test rejects those φ by itself; after the
//! I fit, any selected φ ≥ φ_J is dropped as well and the fit repeated (at
//! most [`MAX_REFITS`] times). When no φ has a plateau the result is
//! [`NOT_REACHED`] with no fit rows.
//!
//! # Fits
//!
//! * `I`: ln I = ln C + (1/a) ln(φ_J − φ), I = γ̇/√p (units: m_s = d_s = 1,
//!   `jamming_sim::units`), weighted by σ_I/I = σ_p/(2p), over
//!   `i_min ≤ I ≤ i_max` (the paper's I_min ≤ I ≤ 10⁻²). Fitting ln I rather
//!   than I is the same weighted problem to first order in the relative error
//!   and is far better conditioned across three decades of I. Free: φ_J, a, C;
//!   β = 2/a.
//! * `mu`: μ = μ_J + C_μ (φ_J − φ)^{ων} on the same points, **φ_J fixed at the
//!   I-fit value**: with φ_J free this fit is degenerate near ων ≈ 1 (φ_J trades
//!   off against μ_J). The φ_J uncertainty is propagated into ων and μ_J by
//!   refitting at φ_J ± σ(φ_J) and adding the finite-difference shift in
//!   quadrature to the covariance error. μ errors are the averages' jackknife
//!   `mu_err` (p and σ are strongly correlated); averages without that column
//!   fall back to propagation as if uncorrelated ([`crate::average::mu_of`]), an
//!   upper bound.
//! * `mu_free`: the same law with φ_J free as well, the paper's own fit (its
//!   φ_J ≈ 0.84308, ων ≈ 0.96 ± 0.19), started from the `mu` fit; reported
//!   as a cross-check whose (large, correlated) errors show the degeneracy.
//!
//! A converged fit whose exponent (a or ων) is not positive has status
//! `implausible`, its numbers kept for the table but never a result (no μ
//! fit from such a φ_J, nothing in Table I). φ_J above every fitted φ is
//! the law's domain, not an extrapolation to flag here; the report names a
//! gap wider than the paper's as a departure.

use crate::average::{Average, main_n, mu_with_err};
use crate::fit::small::{Small, linreg, run_lm};
use crate::outcome::Outcome;
use crate::paper;
use std::collections::BTreeMap;

/// Refits after dropping selected points that lie at or above the fitted φ_J.
pub const MAX_REFITS: usize = 5;

/// Bad settings: the only error of this module (data never make it fail).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HardcoreError {
    /// A settings field is out of range.
    #[error("hardcore settings: field `{field}` = {value}: {reason}")]
    Settings {
        /// Field name as in the `[hardcore]` table.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// Why.
        reason: &'static str,
    },
}

/// Settings of the hard-core analysis; `Default` = the paper's choices.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct HardcoreSettings {
    /// Lower end of the I window (the paper: the smallest I available, so 0).
    pub i_min: f64,
    /// Upper end of the I window (the paper, after Peyneau & Roux: 10⁻²).
    pub i_max: f64,
    /// z of the plateau's χ² test: the B_p of a run agree when χ² ≤ dof +
    /// z·√(2 dof) (z = 2: about the 95 % quantile).
    pub agree_sigma: f64,
    /// Largest relative error of the plateau's B_p for the test to mean anything.
    pub max_rel_err: f64,
    /// Shortest plateau, in rates, where a φ has that many (else all it has).
    pub min_plateau: usize,
    /// System size to use; `None` (0 in a config file) = the N with the most
    /// state points.
    #[cfg_attr(feature = "serde", serde(with = "crate::settings_serde::zero_is_none"))]
    pub n: Option<u64>,
    /// Smallest χ² p-value of a result ([`crate::gof`]).
    pub min_p_value: f64,
}

impl Default for HardcoreSettings {
    fn default() -> Self {
        Self {
            i_min: 0.0,
            i_max: 1e-2,
            agree_sigma: 2.0,
            max_rel_err: 0.25,
            min_plateau: 3,
            n: None,
            min_p_value: crate::gof::DEFAULT_MIN_P_VALUE,
        }
    }
}

impl HardcoreSettings {
    /// Rejects settings that would make the selection meaningless.
    ///
    /// # Errors
    /// [`HardcoreError::Settings`] naming the field.
    pub fn validate(&self) -> Result<(), HardcoreError> {
        let bad = |field, value, reason| {
            Err(HardcoreError::Settings {
                field,
                value,
                reason,
            })
        };
        if !(self.i_min.is_finite() && self.i_min >= 0.0) {
            return bad("i_min", self.i_min, "must be finite and >= 0");
        }
        if !(self.i_max.is_finite() && self.i_max > self.i_min) {
            return bad("i_max", self.i_max, "must be finite and > i_min");
        }
        if !crate::gof::valid_min_p(self.min_p_value) {
            return bad(
                "min_p_value",
                self.min_p_value,
                "must be a probability in (0, 1)",
            );
        }
        if !(self.agree_sigma.is_finite() && self.agree_sigma > 0.0) {
            return bad("agree_sigma", self.agree_sigma, "must be finite and > 0");
        }
        if !(self.max_rel_err.is_finite() && self.max_rel_err > 0.0) {
            return bad("max_rel_err", self.max_rel_err, "must be finite and > 0");
        }
        if self.min_plateau < 2 {
            #[allow(clippy::cast_precision_loss)] // a small count
            let v = self.min_plateau as f64;
            return bad("min_plateau", v, "must be >= 2 (a plateau needs two rates)");
        }
        Ok(())
    }
}

/// One φ of the chosen N, with the verdict of the selection rule; the rows of
/// the figure I-vs-phi / mu-vs-phi (only `selected` ones are fitted).
#[derive(Debug, Clone, PartialEq)]
pub struct HardcorePoint {
    /// Packing fraction.
    pub phi: f64,
    /// Lowest γ̇ of the plateau (without one: the lowest γ̇ at this φ).
    pub gdot: f64,
    /// Highest γ̇ of the plateau (without one: `gdot`).
    pub gdot_hi: f64,
    /// System size.
    pub n: u64,
    /// Number of γ̇ simulated at this φ.
    pub n_gdot: usize,
    /// Rates on the plateau (0: none).
    pub n_plateau: usize,
    /// B_p = p/γ̇²: the plateau's weighted mean (without one: at `gdot`).
    pub bp: f64,
    /// One standard error of `bp`.
    pub bp_err: f64,
    /// χ² of the plateau's B_p about their mean (NaN without one).
    pub plateau_chi2: f64,
    /// Inertial number I = γ̇/√p = B_p^{−1/2} (m_s = d_s = 1).
    pub i: f64,
    /// One standard error of `i`.
    pub i_err: f64,
    /// Macroscopic friction μ = σ/p (the plateau's weighted mean).
    pub mu: f64,
    /// One standard error of `mu`.
    pub mu_err: f64,
    /// In the hard-core limit by the selection rule.
    pub hardcore: bool,
    /// Hard-core, below the fitted φ_J and inside the I window: used in fits.
    pub selected: bool,
    /// Why not selected (empty when selected).
    pub reason: String,
}

/// Which law a [`HardcoreFit`] row is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Inverted dilatancy law I = C (φ_J − φ)^{1/a}; exponent = a.
    I,
    /// Friction law μ = μ_J + C_μ (φ_J − φ)^{ων}; exponent = ων.
    Mu,
    /// The same law with φ_J free too, as the paper fitted it (its φ_J ≈
    /// 0.84308, ων ≈ 0.96 ± 0.19): degenerate near ων ≈ 1, so it is a
    /// cross-check beside `mu`, not the estimate; its errors show how much.
    MuFree,
    /// The `I` law on the plateau points inside the paper's own window
    /// I ≤ 10⁻² only: the fit that can be set beside the paper's a.
    IPaperWindow,
}

impl Quantity {
    /// `I`, `mu` or `mu_free`, the `quantity` column of `hardcore.csv`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Quantity::I => "I",
            Quantity::Mu => "mu",
            Quantity::MuFree => "mu_free",
            Quantity::IPaperWindow => "I_paper_window",
        }
    }
}

/// One row of `hardcore.csv`. Numbers are NaN when `outcome` is not ok.
#[derive(Debug, Clone, PartialEq)]
pub struct HardcoreFit {
    /// Which law.
    pub quantity: Quantity,
    /// φ_J (fitted for `I`; taken from the `I` fit for `mu`).
    pub phi_j: f64,
    /// Its standard error.
    pub phi_j_err: f64,
    /// a for `I`, ων for `mu`.
    pub exponent: f64,
    /// Its standard error (for `mu`: including the φ_J uncertainty).
    pub exponent_err: f64,
    /// C for `I`, C_μ for `mu`.
    pub amplitude: f64,
    /// Its standard error.
    pub amplitude_err: f64,
    /// μ_J (`mu` only; NaN for `I`).
    pub mu_j: f64,
    /// Its standard error (including the φ_J uncertainty).
    pub mu_j_err: f64,
    /// β = 2/a (`I` only; NaN for `mu`).
    pub beta: f64,
    /// Its standard error.
    pub beta_err: f64,
    /// χ² per degree of freedom.
    pub chi2_dof: f64,
    /// Points fitted.
    pub n_points: usize,
    /// Lowest and highest φ fitted.
    pub phi_min: f64,
    /// Highest φ fitted.
    pub phi_max: f64,
    /// Smallest and largest I of the points fitted (NaN when none).
    pub i_used: (f64, f64),
    /// `free` (fitted) or `fixed_from_I` (for `mu`).
    pub phi_j_source: &'static str,
    /// Status and reason.
    pub outcome: Outcome,
}

impl HardcoreFit {
    fn empty(quantity: Quantity, outcome: Outcome) -> Self {
        Self {
            quantity,
            phi_j: f64::NAN,
            phi_j_err: f64::NAN,
            exponent: f64::NAN,
            exponent_err: f64::NAN,
            amplitude: f64::NAN,
            amplitude_err: f64::NAN,
            mu_j: f64::NAN,
            mu_j_err: f64::NAN,
            beta: f64::NAN,
            beta_err: f64::NAN,
            chi2_dof: f64::NAN,
            n_points: 0,
            phi_min: f64::NAN,
            phi_max: f64::NAN,
            i_used: (f64::NAN, f64::NAN),
            phi_j_source: match quantity {
                Quantity::I | Quantity::IPaperWindow => "free",
                Quantity::Mu => "fixed_from_I",
                Quantity::MuFree => "free",
            },
            outcome,
        }
    }
}

/// The verdict when no φ has a B_p plateau: there is nothing to fit.
pub const NOT_REACHED: &str = "hard-core limit not reached";

/// Everything the hardcore stage writes.
#[derive(Debug, Clone, PartialEq)]
pub struct HardcoreResult {
    /// Every φ of the chosen N with its verdict, ascending φ.
    pub points: Vec<HardcorePoint>,
    /// The `I` row, the `mu` row, the `mu_free` cross-check row; none when
    /// the hard-core limit is not reached (fitting noise would be worse).
    pub fits: Vec<HardcoreFit>,
    /// [`NOT_REACHED`] with the reason when no φ has a plateau; `None` when
    /// the fits were attempted.
    pub not_reached: Option<String>,
}

impl HardcoreResult {
    /// The plateau points against the paper's law ([`paper_pulls`]).
    #[must_use]
    pub fn paper_pulls(&self) -> Vec<PaperPull> {
        paper_pulls(&self.points)
    }
}

/// Groups the chosen N's averages by φ (exact bit pattern; φ comes from a
/// config or a CSV, never from arithmetic), each group sorted by ascending γ̇.
fn by_phi(avgs: &[Average], n: u64) -> Vec<Vec<Average>> {
    let mut groups: BTreeMap<u64, Vec<Average>> = BTreeMap::new();
    for a in avgs.iter().filter(|a| a.n == n) {
        // Ordered key for positive finite floats: the bit pattern.
        groups.entry(a.phi.to_bits()).or_default().push(*a);
    }
    let mut out: Vec<Vec<Average>> = groups.into_values().collect();
    for g in &mut out {
        g.sort_by(|x, y| x.gdot.total_cmp(&y.gdot));
    }
    out.sort_by(|x, y| x[0].phi.total_cmp(&y[0].phi));
    out
}

fn usable(a: &Average) -> bool {
    a.phi.is_finite()
        && a.gdot.is_finite()
        && a.gdot > 0.0
        && a.p.is_finite()
        && a.p > 0.0
        && a.p_err.is_finite()
        && a.p_err > 0.0
        && a.sigma.is_finite()
        && a.sigma_err.is_finite()
        && a.sigma_err >= 0.0
}

/// B_p = p/γ̇² and its error at one state point.
fn bp_of(a: &Average) -> (f64, f64) {
    (a.p / (a.gdot * a.gdot), a.p_err / (a.gdot * a.gdot))
}

/// Weighted mean of `v ± e`, its error and χ² about it.
fn weighted_mean(v: &[(f64, f64)]) -> (f64, f64, f64) {
    let sw: f64 = v.iter().map(|(_, e)| e.powi(-2)).sum();
    let mean = v.iter().map(|(x, e)| x * e.powi(-2)).sum::<f64>() / sw;
    let chi2 = v.iter().map(|(x, e)| ((x - mean) / e).powi(2)).sum();
    (mean, sw.sqrt().recip(), chi2)
}

/// The χ² acceptance bound for `dof` degrees of freedom: dof + z·√(2 dof),
/// the normal approximation to the χ² distribution. For z = 2 it is the 95 %
/// quantile to within 3.5 % for dof = 1…10 (3.83 vs 3.84 at dof 1, 18.9 vs
/// 18.3 at dof 10), with no special function to carry.
#[must_use]
pub fn chi2_bound(dof: usize, z: f64) -> f64 {
    #[allow(clippy::cast_precision_loss)] // a handful of rates
    let d = dof as f64;
    d + z * (2.0 * d).sqrt()
}

/// A plateau found at one φ: indices `[lo, hi]` into its rates (ascending γ̇).
#[derive(Debug, Clone, Copy)]
struct Plateau {
    lo: usize,
    hi: usize,
    bp: f64,
    bp_err: f64,
    chi2: f64,
}

/// The longest run of consecutive rates (ascending γ̇, at least `min_len`)
/// whose B_p agree by the χ² test; ties go to the run at the lower γ̇ (the
/// closer to the hard-core limit). A contaminated lowest rate (the shortest
/// run, the most exposed to its chain's start-up) fails the test with its
/// neighbours and leaves the run to the rates above it.
fn plateau(good: &[Average], min_len: usize, z: f64) -> Option<Plateau> {
    let n = good.len();
    for len in (min_len.max(2)..=n).rev() {
        for lo in 0..=n - len {
            let v: Vec<(f64, f64)> = good[lo..lo + len].iter().map(bp_of).collect();
            let (bp, bp_err, chi2) = weighted_mean(&v);
            if chi2 <= chi2_bound(len - 1, z) {
                return Some(Plateau {
                    lo,
                    hi: lo + len - 1,
                    bp,
                    bp_err,
                    chi2,
                });
            }
        }
    }
    None
}

/// Applies the selection rule of the module docs to every φ of the chosen N.
/// `selected` is provisional here (hard-core and inside the I window); the
/// φ < φ_J condition is applied by [`analyse`].
///
/// # Errors
/// Bad settings.
pub fn select(avgs: &[Average], s: &HardcoreSettings) -> Result<Vec<HardcorePoint>, HardcoreError> {
    s.validate()?;
    let Some(n) = s.n.or_else(|| main_n(avgs)) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for group in by_phi(avgs, n) {
        let good: Vec<Average> = group.iter().copied().filter(usable).collect();
        let Some(lowest) = good.first().copied().or(group.first().copied()) else {
            continue;
        };
        let mut reason = String::new();
        if good.len() < group.len() {
            reason = format!(
                "{} of {} γ̇ unusable (non-positive or non-finite p or errors)",
                group.len() - good.len(),
                group.len()
            );
        }
        // At least three rates where the campaign has them, two otherwise.
        let min_len = s.min_plateau.min(good.len()).max(2);
        let found = if good.len() < 2 {
            if reason.is_empty() {
                reason = "only one γ̇ at this φ: cannot test γ̇-independence of B_p".into();
            }
            None
        } else {
            match plateau(&good, min_len, s.agree_sigma) {
                None => {
                    let v: Vec<(f64, f64)> = good[..min_len].iter().map(bp_of).collect();
                    let (_, _, chi2) = weighted_mean(&v);
                    reason = format!(
                        "B_p varies with γ̇: no {min_len} consecutive rates agree (lowest {min_len}: χ² = {chi2:.1} > {:.1})",
                        chi2_bound(min_len - 1, s.agree_sigma)
                    );
                    None
                }
                Some(pl) if pl.bp_err / pl.bp > s.max_rel_err => {
                    reason = format!(
                        "B_p plateau relative error {:.2} above max_rel_err {}",
                        pl.bp_err / pl.bp,
                        s.max_rel_err
                    );
                    None
                }
                Some(pl) => {
                    reason.clear();
                    Some(pl)
                }
            }
        };
        // The value used: the plateau's weighted means (B_p, μ), or the
        // lowest rate's own values where there is no plateau (for the figure).
        let (gdot, gdot_hi, n_plateau, bp, bp_err, chi2, mu, mu_err) = match found {
            Some(pl) => {
                let run = &good[pl.lo..=pl.hi];
                let m: Vec<(f64, f64)> = run.iter().map(mu_with_err).collect();
                let (mu, mu_err, _) = weighted_mean(&m);
                (
                    run[0].gdot,
                    run[run.len() - 1].gdot,
                    run.len(),
                    pl.bp,
                    pl.bp_err,
                    pl.chi2,
                    mu,
                    mu_err,
                )
            }
            None => {
                let (b, e) = bp_of(&lowest);
                let (mu, mu_err) = mu_with_err(&lowest);
                (lowest.gdot, lowest.gdot, 0, b, e, f64::NAN, mu, mu_err)
            }
        };
        // In the hard-core limit p = B_p γ̇², so I = γ̇/√p = B_p^{−1/2}.
        let i = bp.sqrt().recip();
        let i_err = i * bp_err / (2.0 * bp);
        let hardcore = found.is_some();
        let in_window = i >= s.i_min && i <= s.i_max;
        if hardcore && !in_window {
            reason = format!("I = {i:.3e} outside [{}, {}]", s.i_min, s.i_max);
        }
        out.push(HardcorePoint {
            phi: lowest.phi,
            gdot,
            gdot_hi,
            n,
            n_gdot: group.len(),
            n_plateau,
            bp,
            bp_err,
            plateau_chi2: chi2,
            i,
            i_err,
            mu,
            mu_err,
            hardcore,
            selected: hardcore && in_window,
            reason,
        });
    }
    Ok(out)
}

/// Fits ln I = ln C + (1/a) ln(φ_J − φ). Parameters (φ_J, a, ln C).
fn fit_i(pts: &[&HardcorePoint], min_p: f64) -> Small {
    let phi: Vec<f64> = pts.iter().map(|p| p.phi).collect();
    let y: Vec<f64> = pts.iter().map(|p| p.i.ln()).collect();
    let e: Vec<f64> = pts.iter().map(|p| p.i_err / p.i).collect();
    let w: Vec<f64> = e.iter().map(|v| v.powi(-2)).collect();
    let phi_max = phi.iter().copied().fold(f64::MIN, f64::max);
    let phi_min = phi.iter().copied().fold(f64::MAX, f64::min);
    // Start: scan φ_J above the data, linear weighted regression of ln I on
    // ln(φ_J − φ) at each, keep the lowest χ². Robust, no guess needed.
    let span = (phi_max - phi_min).max(1e-4);
    let mut best = (f64::INFINITY, [phi_max + span, 0.5, 0.0]);
    // φ_J − φ_max from 10⁻³ to ~20 times the φ span, in 4 % steps.
    for k in 1..=250 {
        let pj = phi_max + span * 1e-3 * (1.04_f64).powi(k);
        let x: Vec<f64> = phi.iter().map(|f| (pj - f).ln()).collect();
        if let Some((b0, b1, chi2)) = linreg(&x, &y, &w)
            && chi2 < best.0
            && b1 > 0.0
        {
            best = (chi2, [pj, 1.0 / b1, b0]);
        }
    }
    // Below the data (φ_J ≤ φ) the law is undefined; clamping u gives a huge
    // residual, so MINPACK rejects such a step rather than seeing NaN.
    let model = |k: usize, p: &[f64], j: &mut [f64]| -> f64 {
        let (pj, a, lnc) = (p[0], p[1], p[2]);
        let u = (pj - phi[k]).max(1e-300);
        j[0] = 1.0 / (a * u);
        j[1] = -u.ln() / (a * a);
        j[2] = 1.0;
        lnc + u.ln() / a
    };
    at_wall(run_lm(&model, &y, &e, &best.1, min_p), 0, phi_max)
}

/// Fits μ = μ_J + C_μ (φ_J − φ)^{ων} at fixed φ_J. Parameters (μ_J, C_μ, ων).
fn fit_mu(pts: &[&HardcorePoint], phi_j: f64, min_p: f64) -> Small {
    let u: Vec<f64> = pts.iter().map(|p| (phi_j - p.phi).max(1e-300)).collect();
    let y: Vec<f64> = pts.iter().map(|p| p.mu).collect();
    let e: Vec<f64> = pts.iter().map(|p| p.mu_err).collect();
    let w: Vec<f64> = e.iter().map(|v| v.powi(-2)).collect();
    // Start: scan ων, μ_J and C_μ are linear given ων.
    let mut best = (f64::INFINITY, [y[0], 0.0, 1.0]);
    for k in 1..=120 {
        let on = 0.05 * f64::from(k);
        let x: Vec<f64> = u.iter().map(|v| v.powf(on)).collect();
        if let Some((b0, b1, chi2)) = linreg(&x, &y, &w)
            && chi2 < best.0
        {
            best = (chi2, [b0, b1, on]);
        }
    }
    let model = |k: usize, p: &[f64], j: &mut [f64]| -> f64 {
        let (muj, cmu, on) = (p[0], p[1], p[2]);
        let t = u[k].powf(on);
        j[0] = 1.0;
        j[1] = t;
        j[2] = cmu * t * u[k].ln();
        muj + cmu * t
    };
    run_lm(&model, &y, &e, &best.1, min_p)
}

/// Marks a converged fit whose exponent cannot be the law's as
/// [`Outcome::Implausible`] (the project's rule: an exponent of the wrong sign is never
/// a result): a ≤ 0 would make I grow towards φ_J instead of vanishing
/// there, ων ≤ 0 would keep μ from tending to μ_J there. φ_J above every fitted φ is
/// the law's own domain (φ < φ_J), not a defect: the I fit recovers φ_J
/// from points ending 0.017 below it (test
/// `hardcore_start_reaches_a_phij_far_above_the_data`), and a φ_J at the
/// highest fitted φ is a wall ([`at_wall`]) or dropped points.
fn judge(fit: &mut HardcoreFit) {
    if fit.outcome.is_ok() && (fit.exponent.is_nan() || fit.exponent <= 0.0) {
        let (name, why) = match fit.quantity {
            Quantity::I | Quantity::IPaperWindow => {
                ("a", "I = C(φ_J − φ)^{1/a} would not vanish at φ_J")
            }
            Quantity::Mu | Quantity::MuFree => ("ων", "μ(φ) would not tend to μ_J at φ_J"),
        };
        fit.outcome = Outcome::Implausible(format!(
            "{name} = {:.3} has the wrong sign: {why}",
            fit.exponent
        ));
    }
}

/// A φ_J that ran onto the highest fitted φ sits on the clamp's wall (u ≈ 0
/// there), not at a minimum: its "converged" numbers and tiny errors are
/// meaningless, so the fit is reported as failed.
fn at_wall(mut fit: Small, k_phi_j: usize, phi_max: f64) -> Small {
    if fit.outcome.is_ok() && fit.params[k_phi_j] - phi_max <= 1e-9 {
        fit.outcome = Outcome::Failed(format!(
            "φ_J = {:.6} ran onto the highest fitted φ = {phi_max}: a boundary, not a minimum",
            fit.params[k_phi_j]
        ));
    }
    fit
}

/// Selection, I fit, μ fit: the whole hardcore stage on averages.
///
/// # Errors
/// Bad settings only; empty selections come back as [`Outcome::Empty`].
pub fn analyse(avgs: &[Average], s: &HardcoreSettings) -> Result<HardcoreResult, HardcoreError> {
    let mut points = select(avgs, s)?;
    if !points.iter().any(|p| p.hardcore) {
        let why = if points.is_empty() {
            "no state points".to_owned()
        } else {
            format!(
                "none of the {} φ has a B_p plateau over its lowest rates (χ² test, at least {} rates where available)",
                points.len(),
                s.min_plateau
            )
        };
        return Ok(HardcoreResult {
            points,
            fits: Vec::new(),
            not_reached: Some(why),
        });
    }
    let mut fit_row_i = HardcoreFit::empty(Quantity::I, Outcome::Empty(String::new()));
    let mut phi_j = f64::NAN;
    let mut phi_j_err = f64::NAN;
    for _ in 0..=MAX_REFITS {
        let used: Vec<&HardcorePoint> = points.iter().filter(|p| p.selected).collect();
        if used.len() < 4 {
            let why = empty_reason(&points, used.len());
            fit_row_i = HardcoreFit::empty(Quantity::I, Outcome::Empty(why));
            break;
        }
        let fit = fit_i(&used, s.min_p_value);
        fit_row_i = HardcoreFit::empty(Quantity::I, fit.outcome.clone());
        fill_range(&mut fit_row_i, &used);
        if !fit.outcome.is_ok() {
            break;
        }
        let pj = fit.params[0];
        phi_j = pj;
        phi_j_err = fit.errs[0];
        set_i_numbers(&mut fit_row_i, &fit);
        // Drop hard-core points at or above the fitted φ_J and refit.
        let mut dropped = false;
        for p in points.iter_mut().filter(|p| p.selected && p.phi >= pj) {
            p.selected = false;
            p.reason = format!("φ = {} at or above the fitted φ_J = {pj:.5}", p.phi);
            dropped = true;
        }
        if !dropped {
            break;
        }
    }
    judge(&mut fit_row_i);
    let used: Vec<&HardcorePoint> = points.iter().filter(|p| p.selected).collect();
    let mut fit_row_mu = if !fit_row_i.outcome.is_ok() {
        HardcoreFit::empty(
            Quantity::Mu,
            Outcome::Empty(format!(
                "no φ_J from the I fit: {}",
                fit_row_i.outcome.reason()
            )),
        )
    } else if used.len() < 4 {
        HardcoreFit::empty(
            Quantity::Mu,
            Outcome::Empty(empty_reason(&points, used.len())),
        )
    } else {
        mu_row(&used, phi_j, phi_j_err, s.min_p_value)
    };
    judge(&mut fit_row_mu);
    fill_range(&mut fit_row_mu, &used);
    let mut fit_row_free = if fit_row_mu.outcome.is_ok() && used.len() >= 5 {
        mu_free_row(&used, &fit_row_mu, s.min_p_value)
    } else {
        HardcoreFit::empty(
            Quantity::MuFree,
            Outcome::Empty(if fit_row_mu.outcome.is_ok() {
                format!("{} points: 4 parameters need >= 5", used.len())
            } else {
                format!(
                    "no fixed-φ_J μ fit to start from: {}",
                    fit_row_mu.outcome.reason()
                )
            }),
        )
    };
    judge(&mut fit_row_free);
    fill_range(&mut fit_row_free, &used);
    let paper_window = paper_window_row(&points, s.min_p_value);
    Ok(HardcoreResult {
        points,
        fits: vec![fit_row_i, fit_row_mu, fit_row_free, paper_window],
        not_reached: None,
    })
}

/// μ = μ_J + C_μ (φ_J − φ)^{ων} with (μ_J, C_μ, ων, φ_J) all free, started
/// from the fixed-φ_J fit.
fn mu_free_row(used: &[&HardcorePoint], fixed: &HardcoreFit, min_p: f64) -> HardcoreFit {
    let phi: Vec<f64> = used.iter().map(|p| p.phi).collect();
    let y: Vec<f64> = used.iter().map(|p| p.mu).collect();
    let e: Vec<f64> = used.iter().map(|p| p.mu_err).collect();
    let model = |k: usize, p: &[f64], j: &mut [f64]| -> f64 {
        let (muj, cmu, on, pj) = (p[0], p[1], p[2], p[3]);
        // Clamped as in the I fit: φ_J below a point is a wall, not a NaN.
        let u = (pj - phi[k]).max(1e-300);
        let t = u.powf(on);
        j[0] = 1.0;
        j[1] = t;
        j[2] = cmu * t * u.ln();
        j[3] = cmu * on * t / u;
        muj + cmu * t
    };
    let start = [fixed.mu_j, fixed.amplitude, fixed.exponent, fixed.phi_j];
    let phi_max = phi.iter().copied().fold(f64::MIN, f64::max);
    let fit = at_wall(run_lm(&model, &y, &e, &start, min_p), 3, phi_max);
    let mut row = HardcoreFit::empty(Quantity::MuFree, fit.outcome.clone());
    if fit.outcome.is_ok() {
        row.mu_j = fit.params[0];
        row.mu_j_err = fit.errs[0];
        row.amplitude = fit.params[1];
        row.amplitude_err = fit.errs[1];
        row.exponent = fit.params[2];
        row.exponent_err = fit.errs[2];
        row.phi_j = fit.params[3];
        row.phi_j_err = fit.errs[3];
        row.chi2_dof = fit.chi2_dof;
    }
    row
}

fn fill_range(row: &mut HardcoreFit, used: &[&HardcorePoint]) {
    row.n_points = used.len();
    if !used.is_empty() {
        row.phi_min = used.iter().map(|p| p.phi).fold(f64::MAX, f64::min);
        row.phi_max = used.iter().map(|p| p.phi).fold(f64::MIN, f64::max);
        row.i_used = (
            used.iter().map(|p| p.i).fold(f64::MAX, f64::min),
            used.iter().map(|p| p.i).fold(f64::MIN, f64::max),
        );
    }
}

/// The `I` law fitted on the selected points with I ≤ the paper's 10⁻²
/// only (one pass: φ_J from this fit is not fed back into the selection);
/// empty, with the count and the smallest I, when fewer than four points
/// lie there.
fn paper_window_row(points: &[HardcorePoint], min_p: f64) -> HardcoreFit {
    let used: Vec<&HardcorePoint> = points
        .iter()
        .filter(|p| p.selected && p.i <= paper::HARDCORE_I_MAX)
        .collect();
    if used.len() < 4 {
        let smallest = points
            .iter()
            .filter(|p| p.hardcore)
            .map(|p| p.i)
            .fold(f64::NAN, f64::min);
        let mut row = HardcoreFit::empty(
            Quantity::IPaperWindow,
            Outcome::Empty(format!(
                "{} hard-core point{} with I ≤ {} (need >= 4); the smallest I on a plateau is {smallest:.3}",
                used.len(),
                if used.len() == 1 { "" } else { "s" },
                paper::HARDCORE_I_MAX
            )),
        );
        fill_range(&mut row, &used);
        return row;
    }
    let fit = fit_i(&used, min_p);
    let mut row = HardcoreFit::empty(Quantity::IPaperWindow, fit.outcome.clone());
    fill_range(&mut row, &used);
    if fit.outcome.is_ok() {
        set_i_numbers(&mut row, &fit);
    }
    judge(&mut row);
    row
}

/// An I-law row's numbers from its fit (φ_J, a, ln C): β = 2/a and C = e^{ln C}
/// with their errors.
fn set_i_numbers(row: &mut HardcoreFit, fit: &Small) {
    let (pj, a, lnc) = (fit.params[0], fit.params[1], fit.params[2]);
    row.phi_j = pj;
    row.phi_j_err = fit.errs[0];
    row.exponent = a;
    row.exponent_err = fit.errs[1];
    row.amplitude = lnc.exp();
    row.amplitude_err = lnc.exp() * fit.errs[2];
    row.beta = 2.0 / a;
    row.beta_err = 2.0 * fit.errs[1] / (a * a);
    row.chi2_dof = fit.chi2_dof;
}

/// One hard-core point against the paper's law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperPull {
    /// Packing fraction.
    pub phi: f64,
    /// This run's I on its plateau, with its error.
    pub i: f64,
    /// Its standard error.
    pub i_err: f64,
    /// The paper's law there ([`paper_law_i`]).
    pub i_paper: f64,
    /// Its error from the paper's error on a alone.
    pub i_paper_err: f64,
    /// (I − I_paper)/√(err² + err_paper²).
    pub pull: f64,
    /// Inside the paper's I window (I ≤ 10⁻²).
    pub in_paper_window: bool,
}

/// The paper's hard-core law I(φ) = I₀ ((φ_J − φ)/(φ_J − φ₀))^{1/a}, pinned
/// at its anchor (φ₀, I₀) = [`paper::HARDCORE_I_ANCHOR`], with its error
/// from a's alone (the anchor's "≈" is not propagated; the caption says
/// so). NaN at or above the paper's φ_J.
#[must_use]
pub fn paper_law_i(phi: f64) -> (f64, f64) {
    let (phi0, i0) = paper::HARDCORE_I_ANCHOR;
    let (pj, a, da) = (
        paper::HARDCORE_I_PHIJ,
        paper::HARDCORE_I_A.value,
        paper::HARDCORE_I_A.err,
    );
    if phi >= pj {
        return (f64::NAN, f64::NAN);
    }
    let ln_ratio = ((pj - phi) / (pj - phi0)).ln();
    let i = i0 * (ln_ratio / a).exp();
    // d ln I / d a = −ln_ratio / a².
    (i, i * (ln_ratio / (a * a)).abs() * da)
}

/// Every hard-core (plateau) point below the paper's φ_J against the
/// paper's law.
#[must_use]
pub fn paper_pulls(points: &[HardcorePoint]) -> Vec<PaperPull> {
    points
        .iter()
        .filter(|p| p.hardcore && p.phi < paper::HARDCORE_I_PHIJ)
        .map(|p| {
            let (ip, ipe) = paper_law_i(p.phi);
            PaperPull {
                phi: p.phi,
                i: p.i,
                i_err: p.i_err,
                i_paper: ip,
                i_paper_err: ipe,
                pull: (p.i - ip) / p.i_err.hypot(ipe),
                in_paper_window: p.i <= paper::HARDCORE_I_MAX,
            }
        })
        .collect()
}

fn mu_row(used: &[&HardcorePoint], phi_j: f64, phi_j_err: f64, min_p: f64) -> HardcoreFit {
    let fit = fit_mu(used, phi_j, min_p);
    let mut row = HardcoreFit::empty(Quantity::Mu, fit.outcome.clone());
    if !fit.outcome.is_ok() {
        return row;
    }
    // φ_J uncertainty: refit at φ_J ± σ and take the central difference.
    let (mut d_on, mut d_muj) = (0.0, 0.0);
    if phi_j_err.is_finite() && phi_j_err > 0.0 {
        let up = fit_mu(used, phi_j + phi_j_err, min_p);
        let dn = fit_mu(
            used,
            (phi_j - phi_j_err).max(used.iter().map(|p| p.phi).fold(f64::MIN, f64::max) + 1e-12),
            min_p,
        );
        if up.outcome.is_ok() && dn.outcome.is_ok() {
            d_on = 0.5 * (up.params[2] - dn.params[2]);
            d_muj = 0.5 * (up.params[0] - dn.params[0]);
        }
    }
    row.phi_j = phi_j;
    row.phi_j_err = phi_j_err;
    row.mu_j = fit.params[0];
    row.mu_j_err = fit.errs[0].hypot(d_muj);
    row.amplitude = fit.params[1];
    row.amplitude_err = fit.errs[1];
    row.exponent = fit.params[2];
    row.exponent_err = fit.errs[2].hypot(d_on);
    row.chi2_dof = fit.chi2_dof;
    row
}

fn empty_reason(points: &[HardcorePoint], n_used: usize) -> String {
    if points.is_empty() {
        return "no state points".into();
    }
    let hc = points.iter().filter(|p| p.hardcore).count();
    format!(
        "{n_used} usable hard-core points (need >= 4 for 3 parameters + 1 dof): \
         {hc} of {} φ pass the B_p γ̇-independence rule, {n_used} inside the I window and below φ_J",
        points.len()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn converged(quantity: Quantity, exponent: f64) -> HardcoreFit {
        let mut f = HardcoreFit::empty(quantity, Outcome::Ok);
        f.phi_j = 0.843;
        f.exponent = exponent;
        f
    }

    /// Wrong-sign data make the fits fail before they converge (tests
    /// `hardcore_*_with_a_wrong_sign_law_is_not_a_result`), so the guard is
    /// tested on fits as the optimiser could return them.
    #[test]
    fn a_converged_fit_with_a_wrong_sign_exponent_is_implausible() {
        for (q, name) in [
            (Quantity::I, "a"),
            (Quantity::Mu, "ων"),
            (Quantity::MuFree, "ων"),
        ] {
            for bad in [-0.3, 0.0, f64::NAN] {
                let mut f = converged(q, bad);
                judge(&mut f);
                assert_eq!(f.outcome.status(), "implausible", "{q:?} {bad}");
                assert!(
                    f.outcome.reason().starts_with(&format!("{name} = ")),
                    "{:?}",
                    f.outcome
                );
                // The numbers stay, for the table to show with the status.
                assert_eq!(f.phi_j.to_bits(), 0.843f64.to_bits());
            }
            let mut ok = converged(q, 0.5);
            judge(&mut ok);
            assert!(ok.outcome.is_ok(), "{q:?}: {:?}", ok.outcome);
            // A failed fit keeps its own reason.
            let mut failed = HardcoreFit::empty(q, Outcome::Failed("wall".into()));
            judge(&mut failed);
            assert_eq!(failed.outcome, Outcome::Failed("wall".into()));
        }
    }
}

#[cfg(test)]
mod paper_law_tests {
    use super::*;

    #[test]
    fn the_paper_law_passes_its_anchor_and_predicts_the_referees_numbers() {
        let (i0, _) = paper_law_i(paper::HARDCORE_I_ANCHOR.0);
        // At the anchor the ratio is 1: I₀ to rounding.
        assert!((i0 / 5e-5 - 1.0).abs() < 1e-12, "{i0}");
        // I(0.832) ≈ 0.011 and I(0.828) ≈ 0.020 (2 digits).
        let (a, ea) = paper_law_i(0.832);
        assert!((a - 0.0114).abs() < 0.0005, "{a}");
        assert!(ea > 0.0 && ea < 0.2 * a, "{ea}");
        let (b, _) = paper_law_i(0.828);
        assert!((b - 0.0205).abs() < 0.001, "{b}");
        // No law at or above its φ_J.
        assert!(paper_law_i(0.8432).0.is_nan());
    }

    #[test]
    fn a_point_on_the_law_pulls_zero_and_one_off_it_does_not() {
        let (ip, _) = paper_law_i(0.832);
        let pt = |i: f64| HardcorePoint {
            phi: 0.832,
            gdot: 1e-5,
            gdot_hi: 1e-4,
            n: 512,
            n_gdot: 5,
            n_plateau: 3,
            bp: i.powi(-2),
            bp_err: 0.0,
            plateau_chi2: 1.0,
            i,
            i_err: 0.01 * i,
            mu: 0.1,
            mu_err: 0.001,
            hardcore: true,
            selected: true,
            reason: String::new(),
        };
        let on = paper_pulls(&[pt(ip)]);
        assert!(on[0].pull.abs() < 1e-12, "{:?}", on[0]);
        let off = paper_pulls(&[pt(2.0 * ip)]);
        assert!(off[0].pull > 3.0, "{:?}", off[0]);
        assert!(!off[0].in_paper_window, "2 × 0.0114 > 10⁻²");
    }
}
