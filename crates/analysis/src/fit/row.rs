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
}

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

    /// The `converged` column: the fit converged, is well conditioned, and
    /// its data selection is self-consistent (converged or a cycle). A window
    /// whose selection wandered (`max_iter`, `diverged`, `unstable`) is not a
    /// result.
    #[must_use]
    pub fn converged(&self) -> bool {
        self.fit.converged() && self.selection.is_self_consistent()
    }

    /// The `status` column: `converged(ftol)`, `ill_conditioned(..)`, `failed: ...`.
    #[must_use]
    pub fn status(&self) -> String {
        self.fit.label()
    }

    /// A parameter by name.
    #[must_use]
    pub fn param(&self, name: &str) -> Option<Estimate> {
        let k = self.param_names.iter().position(|n| *n == name)?;
        let s = self.fit.outcome.as_ref().ok()?;
        Some(Estimate {
            value: s.params[k],
            err: s.errors[k],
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

    /// A parameter by role.
    #[must_use]
    pub fn role(&self, role: Role) -> Option<Estimate> {
        let k = self.role_index(role)?;
        let s = self.fit.outcome.as_ref().ok()?;
        Some(Estimate {
            value: s.params[k],
            err: s.errors[k],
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
        Some(Estimate { value, err })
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
