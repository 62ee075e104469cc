//! The few-parameter fits of the hard-core and μ(γ̇) analyses: a weighted
//! straight line for data-driven starts, and Levenberg–Marquardt with every
//! parameter free whose failures become an [`Outcome`]. Shared, so both
//! analyses judge a fit the same way.

use crate::fit::lm::{LmSettings, weighted_lm};
use crate::outcome::Outcome;

/// Result of a small fit: parameters, errors, χ²/dof and whether to trust it.
pub(crate) struct Small {
    pub(crate) params: Vec<f64>,
    pub(crate) errs: Vec<f64>,
    pub(crate) chi2_dof: f64,
    pub(crate) outcome: Outcome,
}

/// A weighted least-squares straight line y = b0 + b1·x with its
/// covariance: the hard-core and μ(γ̇) starts and the validation tier's
/// Δt → 0 limits are the same fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightedLine {
    /// Intercept.
    pub b0: f64,
    /// Slope.
    pub b1: f64,
    /// var(b0), var(b1), cov(b0, b1) for weights 1/σ².
    pub var_b0: f64,
    pub var_b1: f64,
    pub cov: f64,
    /// Σ w (y − b0 − b1 x)².
    pub chi2: f64,
}

/// The [`WeightedLine`] through (x, y) with weights `w`; `None` if the
/// design is degenerate (fewer than two distinct x) or χ² is not finite.
#[must_use]
pub fn weighted_line(x: &[f64], y: &[f64], w: &[f64]) -> Option<WeightedLine> {
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for ((&xi, &yi), &wi) in x.iter().zip(y).zip(w) {
        sw += wi;
        sx += wi * xi;
        sy += wi * yi;
        sxx += wi * xi * xi;
        sxy += wi * xi * yi;
    }
    let det = sw * sxx - sx * sx;
    if !(det.is_finite() && det.abs() > 1e-300 * sw * sxx.abs().max(1.0)) {
        return None;
    }
    let b1 = (sw * sxy - sx * sy) / det;
    let b0 = (sy - b1 * sx) / sw;
    let chi2: f64 = x
        .iter()
        .zip(y)
        .zip(w)
        .map(|((&xi, &yi), &wi)| wi * (yi - b0 - b1 * xi).powi(2))
        .sum();
    chi2.is_finite().then_some(WeightedLine {
        b0,
        b1,
        var_b0: sxx / det,
        var_b1: sw / det,
        cov: -sx / det,
        chi2,
    })
}

/// Weighted straight line y = b0 + b1 x: (b0, b1, χ²); `None` if degenerate.
pub(crate) fn linreg(x: &[f64], y: &[f64], w: &[f64]) -> Option<(f64, f64, f64)> {
    weighted_line(x, y, w).map(|l| (l.b0, l.b1, l.chi2))
}

/// Runs `fit::lm` with every parameter free; a fit that is not converged and
/// well conditioned becomes [`Outcome::Failed`] with `fit::lm`'s label.
pub(crate) fn run_lm<F>(model: &F, y: &[f64], err: &[f64], start: &[f64]) -> Small
where
    F: Fn(usize, &[f64], &mut [f64]) -> f64 + Sync,
{
    let free = vec![true; start.len()];
    let fit = weighted_lm(model, y, err, start, &free, &LmSettings::default());
    let label = fit.label();
    match fit.outcome {
        Ok(sol) => Small {
            outcome: if sol.status.is_converged() {
                Outcome::Ok
            } else {
                Outcome::Failed(label)
            },
            params: sol.params,
            errs: sol.errors,
            chi2_dof: sol.chi2_dof,
        },
        Err(_) => Small {
            params: start.to_vec(),
            errs: vec![f64::NAN; start.len()],
            chi2_dof: f64::NAN,
            outcome: Outcome::Failed(label),
        },
    }
}
