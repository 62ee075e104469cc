//! One row per (model, observable, γ̇_max, x_max): what the `fits_plain`,
//! `fits_corrected` and `logcorr` tables hold. Derived exponents are computed
//! here from the full covariance, so every table propagates errors one way.

use super::lm::LmFit;
use super::model::Role;
use super::select::Selection;
use crate::average::Observable;

/// A value with its one-standard-error uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Value.
    pub value: f64,
    /// One standard error (0 for a parameter held fixed).
    pub err: f64,
}

/// A fitted window.
#[derive(Debug, Clone, PartialEq)]
pub struct FitRow {
    /// `plain`, `corrected`, or a log-correction variant name.
    pub model: String,
    /// Observable fitted.
    pub observable: Observable,
    /// γ̇_max of the window.
    pub gdot_max: f64,
    /// x_max of the window.
    pub x_max: f64,
    /// Parameter names, in the order of the fit's parameter vector.
    pub param_names: Vec<&'static str>,
    /// Which parameters were free.
    pub free: Vec<bool>,
    /// The chosen fit (parameters, covariance, χ², status).
    pub fit: LmFit,
    /// How the self-consistent selection ended.
    pub selection: Selection,
    /// Fits the selection loop performed.
    pub n_fits: usize,
    /// Starts tried at the first selection.
    pub starts: usize,
    /// Starts that reached the best minimum (Δχ² within the agreement tolerance).
    pub starts_agreed: usize,
    /// For models with ω/z: whether it is resolved (inside the plausible
    /// range and more than one standard error from zero). `None` otherwise.
    pub omega_resolved: Option<bool>,
    /// For a selection that ended in a cycle: the members' largest
    /// disagreement in combined errors ([`super::select::SelfConsistent::cycle_spread`]).
    pub cycle_spread: Option<f64>,
    /// Smallest and largest φ of the points fitted (NaN when none): a φ_J
    /// outside this range is an extrapolation, not a critical point.
    pub phi_used: (f64, f64),
    /// The points fitted, as indices into the canonically sorted points of
    /// the scan: two windows with the same set are one fit.
    pub selected: Vec<usize>,
    /// Smallest χ² p-value of a result ([`crate::gof`]).
    pub min_p_value: f64,
    /// `(γ̇_max, x_max)` of the earlier window in table order whose point
    /// set this window selected too: this row repeats that fit and is not
    /// counted again by the audit, Table I or the figures.
    pub same_points_as: Option<(f64, f64)>,
}

/// Whether a window is a result: the `verdict` column of the fits tables.
/// Only [`FitVerdict::Ok`] rows enter the stability audit and Table I.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitVerdict {
    /// Converged, self-consistent, physically plausible.
    Ok,
    /// The selection cycles between sets whose fits disagree beyond their
    /// errors: no set is selected by its own fit.
    NotSelfConsistent,
    /// Numbers that cannot be the critical point: φ_J outside the φ of its
    /// points, an exponent of the wrong sign or with an error above its value.
    Implausible,
    /// Converged and self-consistent, but χ² is improbable at its degrees
    /// of freedom (p below `min_p_value`): the model does not describe the
    /// points within their errors, so its numbers are shown, never used.
    PoorFit,
    /// The optimiser or the selection loop did not converge, or the fit is
    /// ill conditioned.
    NotConverged,
}

impl FitVerdict {
    /// `ok`, `not_self_consistent`, `implausible`, `poor_fit`,
    /// `not_converged`.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            FitVerdict::Ok => "ok",
            FitVerdict::NotSelfConsistent => "not_self_consistent",
            FitVerdict::Implausible => "implausible",
            FitVerdict::PoorFit => "poor_fit",
            FitVerdict::NotConverged => "not_converged",
        }
    }
}

/// Cycle members further apart than this many combined standard errors
/// disagree: within 1σ the flipped edge points do not change the answer.
pub const CYCLE_AGREE_SIGMA: f64 = 1.0;

impl FitRow {
    /// Points in the chosen fit.
    #[must_use]
    pub fn n_points(&self) -> usize {
        self.fit.n_points
    }

    /// χ²_dof, if the fit has numbers.
    #[must_use]
    pub fn chi2_dof(&self) -> Option<f64> {
        self.fit.outcome.as_ref().ok().map(|s| s.chi2_dof)
    }

    /// Degrees of freedom: points less free parameters (0 when none left).
    #[must_use]
    pub fn dof(&self) -> usize {
        let free = self.free.iter().filter(|&&f| f).count();
        self.n_points().saturating_sub(free)
    }

    /// P(χ² ≥ observed) at [`FitRow::dof`]; NaN without numbers or dof.
    #[must_use]
    pub fn p_value(&self) -> f64 {
        self.fit
            .outcome
            .as_ref()
            .map_or(f64::NAN, |s| crate::gof::p_value(s.chi2, self.dof()))
    }

    /// The factor every error of this row is multiplied by:
    /// √(χ²/dof) where it exceeds 1 ([`crate::gof::error_scale`]), so
    /// the errors printed, audited and put in Table I cover the scatter the
    /// points show. The stored covariance is the unscaled (JᵀWJ)⁻¹.
    #[must_use]
    pub fn err_scale(&self) -> f64 {
        self.chi2_dof().map_or(1.0, crate::gof::error_scale)
    }

    /// The `converged` column: the fit converged, is well conditioned, and
    /// its data selection is self-consistent (converged or a cycle). A window
    /// whose selection wandered (`max_iter`, `diverged`, `unstable`) is not a
    /// result.
    #[must_use]
    pub fn converged(&self) -> bool {
        self.fit.converged() && self.selection.is_self_consistent()
    }

    /// The `verdict` and `verdict_reason` columns (reason empty for `ok`).
    ///
    /// Impossible numbers (φ_J outside its points' φ range, an exponent of
    /// the wrong sign) are named first, whenever the fit has numbers at all:
    /// a table row that shows them must say they are impossible, whether or
    /// not the optimiser or the selection also failed. Convergence comes
    /// next, then self-consistency, then errors larger than their values.
    #[must_use]
    pub fn verdict(&self) -> (FitVerdict, String) {
        let Ok(sol) = &self.fit.outcome else {
            return (
                FitVerdict::NotConverged,
                format!("no fit: {}", self.status()),
            );
        };
        if let Some(why) = self.impossible(sol) {
            return (FitVerdict::Implausible, why);
        }
        if !self.fit.converged() {
            return (
                FitVerdict::NotConverged,
                format!("the optimiser ended {}", self.status()),
            );
        }
        if !self.selection.is_self_consistent() {
            return (
                FitVerdict::NotConverged,
                format!(
                    "the data selection did not settle ({})",
                    self.selection.label()
                ),
            );
        }
        // NaN disagreement counts as disagreement: hence the `is_some_and`.
        if let Some(d) = self.cycle_spread
            && !d.partial_cmp(&CYCLE_AGREE_SIGMA).is_some_and(|o| o.is_le())
        {
            return (
                FitVerdict::NotSelfConsistent,
                format!(
                    "the selection cycles ({}) between sets whose fits differ by {d:.1}σ: no set is selected by its own fit",
                    self.selection.label()
                ),
            );
        }
        if let Some(why) = crate::gof::poor_fit(sol.chi2, self.dof(), self.min_p_value) {
            return (FitVerdict::PoorFit, why);
        }
        for (k, name) in self.exponents() {
            let (v, e) = (sol.params[k], sol.errors[k] * self.err_scale());
            let free = self.free.get(k).copied().unwrap_or(true);
            // A NaN error is not a bound either.
            if free && !e.partial_cmp(&v.abs()).is_some_and(|o| o.is_le()) {
                return (
                    FitVerdict::Implausible,
                    format!("{name} = {v:.3} ± {e:.3}: the error exceeds the value"),
                );
            }
        }
        (FitVerdict::Ok, String::new())
    }

    /// The exponents a verdict checks, with their index in the parameters.
    fn exponents(&self) -> impl Iterator<Item = (usize, &'static str)> + '_ {
        [
            (Role::Q, "q"),
            (Role::InvZnu, "1/zν"),
            (Role::OmegaZ, "ω/z"),
        ]
        .into_iter()
        .filter_map(|(role, name)| Some((self.role_index(role)?, name)))
    }

    /// Why the fitted numbers cannot be physical, if they cannot: φ_J
    /// outside the φ range of its points (NaN included), q or ω/z < 0,
    /// 1/zν ≤ 0.
    fn impossible(&self, sol: &super::lm::LmSolution) -> Option<String> {
        let (lo, hi) = self.phi_used;
        if let Some(pj) = self.role(Role::PhiJ)
            && !(lo..=hi).contains(&pj.value)
        {
            return Some(format!(
                "φ_J = {:.5} outside the φ range [{lo}, {hi}] of its points",
                pj.value
            ));
        }
        self.exponents().find_map(|(k, name)| {
            let v = sol.params[k];
            let wrong_sign = if name == "1/zν" { v <= 0.0 } else { v < 0.0 };
            wrong_sign.then(|| format!("{name} = {v:.3} has the wrong sign"))
        })
    }

    /// True when the window is a result (`verdict == ok`).
    #[must_use]
    pub fn is_ok(&self) -> bool {
        self.verdict().0 == FitVerdict::Ok
    }

    /// True when the window is a result counted once: `ok` and not a
    /// repeat of an earlier window's point set. What the audit, Table I
    /// and the figures' filled markers take.
    #[must_use]
    pub fn is_counted_result(&self) -> bool {
        self.same_points_as.is_none() && self.is_ok()
    }

    /// The `status` column: `converged(ftol)`, `ill_conditioned(..)`, `failed: ...`.
    #[must_use]
    pub fn status(&self) -> String {
        self.fit.label()
    }

    /// A parameter by name, its error scaled by [`FitRow::err_scale`].
    #[must_use]
    pub fn param(&self, name: &str) -> Option<Estimate> {
        let k = self.param_names.iter().position(|n| *n == name)?;
        let s = self.fit.outcome.as_ref().ok()?;
        Some(Estimate {
            value: s.params[k],
            err: s.errors[k] * self.err_scale(),
        })
    }

    fn role_index(&self, role: Role) -> Option<usize> {
        let name = match role {
            Role::PhiJ => "phiJ",
            Role::Q => "q",
            Role::InvZnu => "inv_znu",
            Role::OmegaZ => "omega_z",
        };
        self.param_names.iter().position(|n| *n == name)
    }

    /// A parameter by role, its error scaled by [`FitRow::err_scale`].
    #[must_use]
    pub fn role(&self, role: Role) -> Option<Estimate> {
        let k = self.role_index(role)?;
        let s = self.fit.outcome.as_ref().ok()?;
        Some(Estimate {
            value: s.params[k],
            err: s.errors[k] * self.err_scale(),
        })
    }

    /// g(a/s) for a = `num` and s = 1/zν: value a/s, gradient (∂/∂a, ∂/∂s).
    fn ratio(&self, num: impl Fn(f64) -> (f64, f64), num_role: Role) -> Option<Estimate> {
        let s = self.fit.outcome.as_ref().ok()?;
        let ka = self.role_index(num_role)?;
        let ks = self.role_index(Role::InvZnu)?;
        let (a, da) = num(s.params[ka]);
        let inv = s.params[ks];
        let mut grad = vec![0.0; s.params.len()];
        grad[ka] = da / inv;
        grad[ks] = -a / (inv * inv);
        let (value, err) = s.propagate(a / inv, &grad);
        Some(Estimate {
            value,
            err: err * self.err_scale(),
        })
    }

    /// β = (2 − q)/(1/zν).
    #[must_use]
    pub fn beta(&self) -> Option<Estimate> {
        self.ratio(|q| (2.0 - q, -1.0), Role::Q)
    }

    /// y = q/(1/zν).
    #[must_use]
    pub fn y(&self) -> Option<Estimate> {
        self.ratio(|q| (q, 1.0), Role::Q)
    }

    /// ων = (ω/z)/(1/zν).
    #[must_use]
    pub fn omega_nu(&self) -> Option<Estimate> {
        self.ratio(|w| (w, 1.0), Role::OmegaZ)
    }
}
