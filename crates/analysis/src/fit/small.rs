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
/// well conditioned becomes [`Outcome::Failed`] with `fit::lm`'s label, a
/// converged one whose χ² p-value is below `min_p` [`Outcome::PoorFit`]
/// ([`crate::gof`]). The errors are scaled by √χ²_dof where it exceeds 1.
pub(crate) fn run_lm<F>(model: &F, y: &[f64], err: &[f64], start: &[f64], min_p: f64) -> Small
where
    F: Fn(usize, &[f64], &mut [f64]) -> f64 + Sync,
{
    let free = vec![true; start.len()];
    let fit = weighted_lm(model, y, err, start, &free, &LmSettings::default());
    let label = fit.label();
    let dof = y.len().saturating_sub(start.len());
    match fit.outcome {
        Ok(sol) => {
            let scale = crate::gof::error_scale(sol.chi2_dof);
            Small {
                outcome: if !sol.status.is_converged() {
                    Outcome::Failed(label)
                } else if let Some(why) = crate::gof::poor_fit(sol.chi2, dof, min_p) {
                    Outcome::PoorFit(why)
                } else {
                    Outcome::Ok
                },
                params: sol.params,
                errs: sol.errors.iter().map(|e| e * scale).collect(),
                chi2_dof: sol.chi2_dof,
            }
        }
        Err(_) => Small {
            params: start.to_vec(),
            errs: vec![f64::NAN; start.len()],
            chi2_dof: f64::NAN,
            outcome: Outcome::Failed(label),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y = b0 + b1 x and its two derivatives, for [`run_lm`].
    fn line(i: usize, th: &[f64], g: &mut [f64]) -> f64 {
        let x = i as f64;
        g[0] = 1.0;
        g[1] = x;
        th[0] + th[1] * x
    }

    #[test]
    fn a_line_through_a_parabola_is_a_poor_fit() {
        // y = x² at x = 0..9 with errors 0.1: a line misses by ~5.
        let y: Vec<f64> = (0..10).map(|i| (i * i) as f64).collect();
        let e = vec![0.1; 10];
        let f = run_lm(&line, &y, &e, &[0.0, 1.0], 1e-3);
        assert_eq!(f.outcome.status(), "poor_fit", "{:?}", f.outcome);
        assert!(
            f.outcome.reason().contains("8 dof"),
            "{}",
            f.outcome.reason()
        );
    }

    #[test]
    fn a_line_through_a_line_with_honest_noise_is_ok_and_errors_are_scaled() {
        // Fixed ±0.1 alternating residuals with errors 0.1: χ²/dof = 10/8.
        let y: Vec<f64> = (0..10)
            .map(|i| 1.0 + 2.0 * i as f64 + if i % 2 == 0 { 0.1 } else { -0.1 })
            .collect();
        let e = vec![0.1; 10];
        let f = run_lm(&line, &y, &e, &[0.0, 1.0], 1e-3);
        assert!(f.outcome.is_ok(), "{:?}", f.outcome);
        assert!(f.chi2_dof > 1.0, "{}", f.chi2_dof);
        // The unscaled slope error of a weighted line: σ/√Σ(x − x̄)².
        let sxx: f64 = (0..10).map(|i| (i as f64 - 4.5).powi(2)).sum();
        let raw = 0.1 / sxx.sqrt();
        // LM's covariance matches the closed form to ~1e-9; the scaled
        // error is raw·√χ²_dof.
        let want = raw * f.chi2_dof.sqrt();
        assert!(
            (f.errs[1] / want - 1.0).abs() < 1e-6,
            "{} vs {want}",
            f.errs[1]
        );
        // The same data judged at a threshold above their p-value (≈ 0.26)
        // are a poor fit: the rule is the threshold's, not a constant.
        let strict = run_lm(&line, &y, &e, &[0.0, 1.0], 0.5);
        assert_eq!(strict.outcome.status(), "poor_fit");
    }
}
