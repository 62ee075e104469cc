//! Weighted nonlinear least squares: MINPACK's Levenberg–Marquardt (the
//! `levenberg-marquardt` crate, a port with scaled steps) plus the covariance
//! and the diagnostics a critical-scaling fit must report honestly.
//!
//! The minimised quantity is χ² = Σᵢ ((yᵢ − f(xᵢ; θ))/σᵢ)², i.e. weights 1/σᵢ².
//! Parameter errors are √diag (JᵀWJ)⁻¹ at the minimum, *not* rescaled by
//! χ²_dof: a bad χ²_dof must stay visible instead of silently inflating the
//! errors. Any parameter can be held fixed (mask `free`), which the
//! log-correction variants with q and 1/zν pinned need.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, TerminationReason};
use nalgebra::{DMatrix, DVector, Dyn, Owned};

/// Above this (column-equilibrated) condition number of JᵀWJ a fit is
/// reported as ill-conditioned: with κ ≳ 10¹² the inverse loses all but ~4
/// of the 16 significant digits, so the covariance is not a trustworthy error.
pub const ILL_CONDITIONED: f64 = 1e12;

/// Above this the normal matrix is treated as singular (κ·ε ≳ 10⁻²): no
/// parameter or error can be quoted at all.
pub const SINGULAR: f64 = 1e14;

/// Residual substituted for a non-finite one during the iteration: large
/// enough that any step reaching it is rejected, small enough that the sum of
/// squares of a million of them stays finite.
const NONFINITE_WALL: f64 = 1e100;

/// Convergence controls, passed straight to MINPACK's criteria.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmSettings {
    /// Relative reduction of χ² below which the fit stops (MINPACK `ftol`).
    pub ftol: f64,
    /// Relative step in the scaled parameters below which it stops (`xtol`).
    pub xtol: f64,
    /// Cosine between residuals and Jacobian columns below which it stops (`gtol`).
    pub gtol: f64,
    /// Evaluation budget: `patience · (n_free + 1)` residual evaluations.
    pub patience: usize,
    /// Initial trust-region bound factor (MINPACK `factor`).
    pub stepbound: f64,
}

impl Default for LmSettings {
    /// MINPACK's recommended tolerances (√ε for `ftol`/`xtol`) and budget
    /// (`maxfev = 100·(n + 1)`); `gtol` small but nonzero so a fit sitting on
    /// a flat valley floor still stops.
    fn default() -> Self {
        LmSettings {
            ftol: 1.49012e-8,
            xtol: 1.49012e-8,
            gtol: 1e-10,
            patience: 100,
            stepbound: 100.0,
        }
    }
}

impl LmSettings {
    /// Rejects settings the MINPACK port would panic on.
    ///
    /// # Errors
    /// [`FitFailure::BadSettings`] naming the offending field.
    pub fn validate(&self) -> Result<(), FitFailure> {
        let bad = |field: &'static str, reason: &'static str| {
            Err(FitFailure::BadSettings { field, reason })
        };
        for (field, v) in [
            ("ftol", self.ftol),
            ("xtol", self.xtol),
            ("gtol", self.gtol),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, "must be finite and >= 0");
            }
        }
        if !(self.stepbound.is_finite() && self.stepbound > 0.0) {
            return bad("stepbound", "must be finite and > 0");
        }
        if self.patience == 0 {
            return bad("patience", "must be > 0");
        }
        Ok(())
    }
}

/// Why a fit produced no numbers at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitFailure {
    /// χ²_dof needs at least one degree of freedom.
    #[error(
        "too few points: {n_points} points for {n_free} free parameters (need more points than parameters)"
    )]
    TooFewPoints {
        /// Points in the window.
        n_points: usize,
        /// Free parameters.
        n_free: usize,
    },
    /// JᵀWJ cannot be inverted: some parameter combination is not constrained.
    #[error("singular Jacobian: condition number of JᵀWJ {condition:.3e}")]
    Singular {
        /// Column-equilibrated condition number (may be infinite).
        condition: f64,
    },
    /// The model or the data produced NaN or infinity.
    #[error("non-finite value: {what}")]
    NonFinite {
        /// Where it appeared.
        what: &'static str,
    },
    /// A setting outside its domain.
    #[error("bad fit setting `{field}`: {reason}")]
    BadSettings {
        /// Setting name.
        field: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
    /// Vectors of inconsistent length were passed.
    #[error("inconsistent input: {what}")]
    BadInput {
        /// Which lengths disagree.
        what: &'static str,
    },
}

/// How a fit that produced numbers ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FitStatus {
    /// A MINPACK convergence criterion was met and JᵀWJ is well conditioned.
    Converged {
        /// Which criterion: `ftol`, `xtol`, `ftol+xtol`, `gtol` or `zero_residuals`.
        reason: &'static str,
    },
    /// The optimiser stopped without meeting a criterion (budget, no progress).
    NotConverged {
        /// MINPACK's reason.
        reason: &'static str,
    },
    /// Converged, but JᵀWJ is so ill conditioned that the errors are not reliable.
    IllConditioned {
        /// Column-equilibrated condition number.
        condition: f64,
    },
}

impl FitStatus {
    /// Only a converged, well-conditioned fit is a confident number.
    #[must_use]
    pub fn is_converged(&self) -> bool {
        matches!(self, FitStatus::Converged { .. })
    }

    /// Short machine-readable label for tables, e.g. `converged(ftol)`.
    #[must_use]
    pub fn label(&self) -> String {
        match self {
            FitStatus::Converged { reason } => format!("converged({reason})"),
            FitStatus::NotConverged { reason } => format!("not_converged({reason})"),
            FitStatus::IllConditioned { condition } => {
                format!("ill_conditioned(cond={condition:.2e})")
            }
        }
    }
}

/// The numbers of a fit that got far enough to have them.
#[derive(Debug, Clone, PartialEq)]
pub struct LmSolution {
    /// Full parameter vector (fixed entries as given).
    pub params: Vec<f64>,
    /// √diag of the covariance; 0 for fixed parameters.
    pub errors: Vec<f64>,
    /// (JᵀWJ)⁻¹ in the full parameter space, row-major `n_params × n_params`;
    /// rows and columns of fixed parameters are zero.
    pub covariance: Vec<f64>,
    /// χ² at the minimum.
    pub chi2: f64,
    /// χ² / (n_points − n_free).
    pub chi2_dof: f64,
    /// Condition number of JᵀWJ after scaling every free parameter to unit
    /// column norm: measures degeneracy between parameters, not their units
    /// (φ_J ~ 10⁻⁴ and a₅ ~ 10 would otherwise dominate it).
    pub condition: f64,
    /// Residual evaluations used.
    pub evaluations: usize,
    /// How it ended.
    pub status: FitStatus,
}

impl LmSolution {
    /// Covariance element (i, j) in the full parameter space.
    #[must_use]
    pub fn cov(&self, i: usize, j: usize) -> f64 {
        self.covariance[i * self.params.len() + j]
    }

    /// Value and error of a function g(θ) with gradient `grad` (full length),
    /// propagated through the full covariance: var = gᵀ C g.
    #[must_use]
    pub fn propagate(&self, value: f64, grad: &[f64]) -> (f64, f64) {
        let n = self.params.len();
        let mut var = 0.0;
        for i in 0..n {
            for j in 0..n {
                var += grad[i] * self.covariance[i * n + j] * grad[j];
            }
        }
        (value, var.max(0.0).sqrt())
    }
}

/// Outcome of one weighted least-squares fit.
#[derive(Debug, Clone, PartialEq)]
pub struct LmFit {
    /// Points fitted.
    pub n_points: usize,
    /// Free parameters.
    pub n_free: usize,
    /// Numbers, or why there are none.
    pub outcome: Result<LmSolution, FitFailure>,
}

impl LmFit {
    /// True only for a converged, well-conditioned fit.
    #[must_use]
    pub fn converged(&self) -> bool {
        self.outcome.as_ref().is_ok_and(|s| s.status.is_converged())
    }

    /// χ² if there are numbers.
    #[must_use]
    pub fn chi2(&self) -> Option<f64> {
        self.outcome.as_ref().ok().map(|s| s.chi2)
    }

    /// `converged(ftol)`, `not_converged(..)`, `failed: too few points ...`.
    #[must_use]
    pub fn label(&self) -> String {
        match &self.outcome {
            Ok(s) => s.status.label(),
            Err(e) => format!("failed: {e}"),
        }
    }

    fn failed(n_points: usize, n_free: usize, e: FitFailure) -> Self {
        LmFit {
            n_points,
            n_free,
            outcome: Err(e),
        }
    }
}

/// A model evaluated at data point `i`: returns f(xᵢ; θ) and writes ∂f/∂θ
/// (full parameter length) into `grad`. The analytic Jacobian comes from here.
pub trait PointModel: Sync {
    /// f(xᵢ; θ) and its gradient.
    fn eval(&self, i: usize, params: &[f64], grad: &mut [f64]) -> f64;
}

impl<F> PointModel for F
where
    F: Fn(usize, &[f64], &mut [f64]) -> f64 + Sync,
{
    fn eval(&self, i: usize, params: &[f64], grad: &mut [f64]) -> f64 {
        self(i, params, grad)
    }
}

struct Problem<'a, M: PointModel + ?Sized> {
    model: &'a M,
    y: &'a [f64],
    err: &'a [f64],
    full: Vec<f64>,
    free_idx: Vec<usize>,
    x: DVector<f64>,
}

impl<M: PointModel + ?Sized> Problem<'_, M> {
    /// Residuals (f − y)/σ and Jacobian rows ∂f/∂θ_free / σ at the current θ.
    fn residuals_and_jacobian(&self, want_jac: bool) -> (DVector<f64>, Option<DMatrix<f64>>) {
        let m = self.y.len();
        let nf = self.free_idx.len();
        let mut r = DVector::zeros(m);
        let mut jac = want_jac.then(|| DMatrix::zeros(m, nf));
        let mut grad = vec![0.0; self.full.len()];
        for i in 0..m {
            let f = self.model.eval(i, &self.full, &mut grad);
            let w = 1.0 / self.err[i];
            r[i] = (f - self.y[i]) * w;
            if let Some(j) = jac.as_mut() {
                for (c, &k) in self.free_idx.iter().enumerate() {
                    j[(i, c)] = grad[k] * w;
                }
            }
        }
        (r, jac)
    }
}

impl<M: PointModel + ?Sized> LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, M> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
        for (c, &k) in self.free_idx.iter().enumerate() {
            self.full[k] = x[c];
        }
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let (mut r, _) = self.residuals_and_jacobian(false);
        // A trial step into a region where the model overflows is a wall,
        // not the end: a huge finite residual makes MINPACK reject the step
        // and shrink the trust region, where `None` would abort the fit.
        for v in r.iter_mut() {
            if !v.is_finite() {
                *v = NONFINITE_WALL;
            }
        }
        Some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let (_, j) = self.residuals_and_jacobian(true);
        j.filter(|j| j.iter().all(|v| v.is_finite()))
    }
}

/// Fits `model` to `y ± err` from `start`, varying only the parameters with
/// `free[k] == true`.
///
/// Never panics on data: too few points, singular or non-finite problems come
/// back as [`FitFailure`] in [`LmFit::outcome`].
#[must_use]
pub fn weighted_lm<M: PointModel + ?Sized>(
    model: &M,
    y: &[f64],
    err: &[f64],
    start: &[f64],
    free: &[bool],
    settings: &LmSettings,
) -> LmFit {
    let n_points = y.len();
    let free_idx: Vec<usize> = (0..start.len()).filter(|&k| free[k]).collect();
    let n_free = free_idx.len();
    if free.len() != start.len() {
        return LmFit::failed(
            n_points,
            n_free,
            FitFailure::BadInput {
                what: "free mask length differs from parameter count",
            },
        );
    }
    if err.len() != n_points {
        return LmFit::failed(
            n_points,
            n_free,
            FitFailure::BadInput {
                what: "errors and values differ in length",
            },
        );
    }
    if let Err(e) = settings.validate() {
        return LmFit::failed(n_points, n_free, e);
    }
    if n_points <= n_free || n_free == 0 {
        return LmFit::failed(
            n_points,
            n_free,
            FitFailure::TooFewPoints { n_points, n_free },
        );
    }
    if y.iter().chain(start).any(|v| !v.is_finite()) {
        return LmFit::failed(
            n_points,
            n_free,
            FitFailure::NonFinite {
                what: "data value or start parameter",
            },
        );
    }
    if err.iter().any(|e| !(e.is_finite() && *e > 0.0)) {
        return LmFit::failed(
            n_points,
            n_free,
            FitFailure::NonFinite {
                what: "error bar not finite and positive",
            },
        );
    }
    let x0 = DVector::from_iterator(n_free, free_idx.iter().map(|&k| start[k]));
    let problem = Problem {
        model,
        y,
        err,
        full: start.to_vec(),
        free_idx,
        x: x0,
    };
    let (r0, j0) = problem.residuals_and_jacobian(true);
    if r0.iter().any(|v| !v.is_finite()) || j0.is_none_or(|j| j.iter().any(|v| !v.is_finite())) {
        return LmFit::failed(
            n_points,
            n_free,
            FitFailure::NonFinite {
                what: "model at the start parameters",
            },
        );
    }
    let lm = LevenbergMarquardt::new()
        .with_ftol(settings.ftol)
        .with_xtol(settings.xtol)
        .with_gtol(settings.gtol)
        .with_patience(settings.patience)
        .with_stepbound(settings.stepbound);
    let (problem, report) = lm.minimize(problem);
    let (converged, reason) = match report.termination {
        TerminationReason::Converged {
            ftol: true,
            xtol: true,
        } => (true, "ftol+xtol"),
        TerminationReason::Converged { ftol: true, .. } => (true, "ftol"),
        TerminationReason::Converged { .. } => (true, "xtol"),
        TerminationReason::Orthogonal => (true, "gtol"),
        TerminationReason::ResidualsZero => (true, "zero_residuals"),
        TerminationReason::LostPatience => (false, "max_evaluations"),
        TerminationReason::NoImprovementPossible(_) => (false, "no_improvement_possible"),
        TerminationReason::Numerical(_) | TerminationReason::User(_) => {
            return LmFit::failed(
                n_points,
                n_free,
                FitFailure::NonFinite {
                    what: "model during the iteration",
                },
            );
        }
        TerminationReason::NoParameters
        | TerminationReason::NoResiduals
        | TerminationReason::WrongDimensions(_) => {
            return LmFit::failed(
                n_points,
                n_free,
                FitFailure::BadInput {
                    what: "problem dimensions",
                },
            );
        }
    };
    let (r, jac) = problem.residuals_and_jacobian(true);
    let Some(jac) = jac else {
        return LmFit::failed(
            n_points,
            n_free,
            FitFailure::NonFinite {
                what: "Jacobian at the minimum",
            },
        );
    };
    if r.iter().chain(jac.iter()).any(|v| !v.is_finite()) {
        return LmFit::failed(
            n_points,
            n_free,
            FitFailure::NonFinite {
                what: "model at the minimum",
            },
        );
    }
    let chi2 = r.norm_squared();
    let (cov_free, condition) = match covariance(&jac) {
        Ok(c) => c,
        Err(e) => return LmFit::failed(n_points, n_free, e),
    };
    let n = start.len();
    let mut covariance = vec![0.0; n * n];
    for (a, &ka) in problem.free_idx.iter().enumerate() {
        for (b, &kb) in problem.free_idx.iter().enumerate() {
            covariance[ka * n + kb] = cov_free[(a, b)];
        }
    }
    let errors = (0..n)
        .map(|k| covariance[k * n + k].max(0.0).sqrt())
        .collect();
    let status = if !converged {
        FitStatus::NotConverged { reason }
    } else if condition > ILL_CONDITIONED {
        FitStatus::IllConditioned { condition }
    } else {
        FitStatus::Converged { reason }
    };
    let chi2_dof = chi2 / (n_points - n_free) as f64;
    LmFit {
        n_points,
        n_free,
        outcome: Ok(LmSolution {
            params: problem.full,
            errors,
            covariance,
            chi2,
            chi2_dof,
            condition,
            evaluations: report.number_of_evaluations,
            status,
        }),
    }
}

/// (JᵀJ)⁻¹ for the weighted Jacobian `jac`, via the SVD of the
/// column-equilibrated J (more accurate than forming JᵀJ), and the condition
/// number of the equilibrated JᵀJ.
fn covariance(jac: &DMatrix<f64>) -> Result<(DMatrix<f64>, f64), FitFailure> {
    let nf = jac.ncols();
    let mut scale = vec![0.0; nf];
    let mut js = jac.clone();
    for (c, sc) in scale.iter_mut().enumerate() {
        let norm = jac.column(c).norm();
        if norm <= 0.0 || !norm.is_finite() {
            return Err(FitFailure::Singular {
                condition: f64::INFINITY,
            });
        }
        *sc = 1.0 / norm;
        js.column_mut(c).scale_mut(*sc);
    }
    let svd = js.svd(false, true);
    let Some(v_t) = svd.v_t else {
        return Err(FitFailure::Singular {
            condition: f64::INFINITY,
        });
    };
    let s = &svd.singular_values;
    let smax = s.max();
    let smin = s.min();
    let condition = if smin > 0.0 {
        (smax / smin).powi(2)
    } else {
        f64::INFINITY
    };
    // NaN compares false, so it is caught here too.
    if condition.is_nan() || condition >= SINGULAR {
        return Err(FitFailure::Singular { condition });
    }
    // (DJᵀJD)⁻¹ = V Σ⁻² Vᵀ, and Cov = D (DJᵀJD)⁻¹ D.
    let mut cov = DMatrix::zeros(nf, nf);
    for a in 0..nf {
        for b in 0..nf {
            let mut acc = 0.0;
            for k in 0..nf {
                acc += v_t[(k, a)] * v_t[(k, b)] / (s[k] * s[k]);
            }
            cov[(a, b)] = acc * scale[a] * scale[b];
        }
    }
    Ok((cov, condition))
}
