//! The Δt → 0 limit of one quantity: a weighted line in Δt, with a
//! curvature term where the line's χ² is improbable and a fourth Δt
//! allows it.

use crate::analysis::finite_size::chi2_quantile_95;
use crate::analysis::fit::lm::{LmSettings, weighted_lm};
use crate::analysis::fit::small::weighted_line;

use super::super::DtLine;

/// Which Δt model gave a limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DtModel {
    /// y = a + bΔt.
    Line,
    /// y = a + bΔt + cΔt², where the line's χ² was improbable.
    Curved,
    /// The line's χ² was improbable and too few Δt for a curvature term:
    /// the line's numbers, not to be trusted.
    LineRejected,
}

impl DtModel {
    /// Name in tables.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            DtModel::Line => "line",
            DtModel::Curved => "curved",
            DtModel::LineRejected => "line_rejected",
        }
    }
}

/// The Δt → 0 limit of one quantity at one state point and the relative
/// bias of Δt = `at` against it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DtLimit {
    pub model: DtModel,
    /// Δt values fitted.
    pub n_dt: usize,
    /// The straight line's χ² and degrees of freedom (the test that chose
    /// the model).
    pub line_chi2: f64,
    pub line_dof: usize,
    /// √(χ²/dof) of the model used where it exceeds 1 (the errors below
    /// are scaled by it), else 1.
    pub scale: f64,
    pub limit: f64,
    pub limit_err: f64,
    /// (y(at) − limit)/limit from the model, and its error (delta method
    /// with the fit's covariance).
    pub bias: f64,
    pub bias_err: f64,
    /// The model's coefficients (a, b, c) of a + bΔt + cΔt² (c = 0 for a
    /// line), for drawing it.
    pub coef: [f64; 3],
}

impl DtLimit {
    /// The model at `dt`.
    #[must_use]
    pub fn at(&self, dt: f64) -> f64 {
        let [a, b, c] = self.coef;
        a + b * dt + c * dt * dt
    }
}

/// The fit of [`dt_limit`] through (Δt, y, error) points: a weighted line,
/// replaced by a line with a curvature term where the line's χ² exceeds
/// its 95 % quantile and there are four or more Δt (a curvature fit of
/// three points has no χ² left to judge it by). Errors are scaled by
/// √(χ²/dof) where that exceeds 1. `None` with fewer than two points or a
/// degenerate design.
#[must_use]
pub fn dt_limit(points: &[(f64, f64, f64)], at: f64) -> Option<DtLimit> {
    let ok: Vec<(f64, f64, f64)> = points
        .iter()
        .copied()
        .filter(|p| p.1.is_finite() && p.2.is_finite() && p.2 > 0.0)
        .collect();
    if ok.len() < 2 {
        return None;
    }
    let x: Vec<f64> = ok.iter().map(|p| p.0).collect();
    let y: Vec<f64> = ok.iter().map(|p| p.1).collect();
    let e: Vec<f64> = ok.iter().map(|p| p.2).collect();
    let w: Vec<f64> = e.iter().map(|v| 1.0 / (v * v)).collect();
    let l = weighted_line(&x, &y, &w)?;
    let dof = ok.len() - 2;
    let rejected = dof > 0 && l.chi2 > chi2_quantile_95(dof);
    if rejected && ok.len() >= 4 {
        let model = |i: usize, th: &[f64], g: &mut [f64]| {
            let xi = x[i];
            g[0] = 1.0;
            g[1] = xi;
            g[2] = xi * xi;
            th[0] + th[1] * xi + th[2] * xi * xi
        };
        let fit = weighted_lm(
            &model,
            &y,
            &e,
            &[l.b0, l.b1, 0.0],
            &[true; 3],
            &LmSettings::default(),
        );
        if let (true, Ok(s)) = (fit.converged(), &fit.outcome) {
            let scale = s.chi2_dof.sqrt().max(1.0);
            let (a, b, c) = (s.params[0], s.params[1], s.params[2]);
            let bias = (b * at + c * at * at) / a;
            // ∂bias/∂(a, b, c).
            let grad = [-bias / a, at / a, at * at / a];
            let (_, bias_err) = s.propagate(bias, &grad);
            return Some(DtLimit {
                model: DtModel::Curved,
                n_dt: ok.len(),
                line_chi2: l.chi2,
                line_dof: dof,
                scale,
                limit: a,
                limit_err: s.errors[0] * scale,
                bias,
                bias_err: bias_err * scale,
                coef: [a, b, c],
            });
        }
    }
    let scale = if dof > 0 {
        (l.chi2 / dof as f64).sqrt().max(1.0)
    } else {
        1.0
    };
    let line = DtLine {
        a: l.b0,
        a_err: l.var_b0.sqrt() * scale,
        b: l.b1,
        b_err: l.var_b1.sqrt() * scale,
        cov_ab: l.cov * scale * scale,
    };
    let (bias, bias_err) = line.bias(at);
    Some(DtLimit {
        model: if rejected {
            DtModel::LineRejected
        } else {
            DtModel::Line
        },
        n_dt: ok.len(),
        line_chi2: l.chi2,
        line_dof: dof,
        scale,
        limit: line.a,
        limit_err: line.a_err,
        bias,
        bias_err,
        coef: [line.a, line.b, 0.0],
    })
}
