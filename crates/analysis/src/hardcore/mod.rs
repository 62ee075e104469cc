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
//! I = B_p^{−1/2}) and of μ. Comparing only the two lowest rates would keep
//! the shortest and noisiest run, the one most exposed to its chain's
//! start-up; with the plateau a contaminated lowest rate fails the test and
//! the plateau is the run above it. Points without a plateau are kept in the output with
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
//!
//! The files: this one holds the settings and the result types;
//! `plateau` selects the hard-core points, `fits` fits I(φ) and μ(φ) on
//! them, `paper_law` compares the points with the paper's I(φ).

mod fits;
mod paper_law;
mod plateau;
#[cfg(test)]
mod tests;

pub use fits::*;
pub use paper_law::*;
pub use plateau::*;

use crate::outcome::Outcome;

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
