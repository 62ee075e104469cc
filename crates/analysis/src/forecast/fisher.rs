//! The Fisher matrix of a scaling fit: what (JᵀWJ)⁻¹ the fit of one window
//! will report, before the data exist.
//!
//! For Gaussian errors σᵢ and a model f(φ, γ̇; θ), the covariance of the
//! least-squares estimate is (JᵀWJ)⁻¹ to first order, with Jᵢₖ = ∂f/∂θₖ at
//! the true θ and W = diag(1/σᵢ²) — the same matrix the fit itself quotes
//! (`fit::lm`, not rescaled by χ²_dof). Evaluated at reference parameters
//! and the planned points' predicted errors, it is the forecast; whether
//! first order is enough is what [`super::refit`] checks.

use nalgebra::DMatrix;

use super::{ForecastWindow, QUANTITIES};
use crate::fit::model::{DataPoint, Role, ScalingModel};

/// Above this column-equilibrated condition number of JᵀWJ the window
/// does not constrain some parameter combination (the fit's own
/// `fit::lm::SINGULAR` criterion: κ·ε ≳ 10⁻²).
pub const SINGULAR: f64 = 1e14;

/// The points of `points` a window selects at parameters `theta`.
#[must_use]
pub fn window_points<M: ScalingModel + ?Sized>(
    model: &M,
    theta: &[f64],
    points: &[DataPoint],
    w: &ForecastWindow,
) -> Vec<DataPoint> {
    points
        .iter()
        .filter(|p| {
            p.phi >= w.phi_min
                && p.phi <= w.phi_max
                && p.gdot <= w.gdot_max
                && model.scaling_x(theta, p.phi, p.gdot).abs() <= w.x_max
        })
        .copied()
        .collect()
}

/// Why a window has no forecast.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FisherFailure {
    /// Fewer points than parameters + 1 (the fit would refuse too).
    #[error("{n_points} points for {n_params} parameters")]
    TooFewPoints {
        /// Points in the window.
        n_points: usize,
        /// Parameters.
        n_params: usize,
    },
    /// JᵀWJ singular: a parameter combination the window cannot see.
    #[error("JᵀWJ singular (condition number {condition:.2e})")]
    Singular {
        /// Condition number.
        condition: f64,
    },
}

/// The forecast covariance of one window.
#[derive(Debug, Clone, PartialEq)]
pub struct Fisher {
    /// Points in the window.
    pub n_points: usize,
    /// Parameters.
    pub n_params: usize,
    /// (JᵀWJ)⁻¹, row-major n_params × n_params.
    pub cov: Vec<f64>,
    /// Column-equilibrated condition number of JᵀWJ.
    pub condition: f64,
}

impl Fisher {
    /// Element (i, j).
    #[must_use]
    pub fn cov(&self, i: usize, j: usize) -> f64 {
        self.cov[i * self.n_params + j]
    }
}

/// (JᵀWJ)⁻¹ of `model` at `theta` on `points` (their `err` are the σᵢ;
/// `y` is not used: the Fisher matrix does not depend on the data).
///
/// # Errors
/// Too few points, or a singular matrix.
pub fn fisher<M: ScalingModel + ?Sized>(
    model: &M,
    theta: &[f64],
    points: &[DataPoint],
) -> Result<Fisher, FisherFailure> {
    let k = model.n_params();
    if points.len() <= k {
        return Err(FisherFailure::TooFewPoints {
            n_points: points.len(),
            n_params: k,
        });
    }
    let mut j = DMatrix::zeros(points.len(), k);
    let mut g = vec![0.0; k];
    for (i, p) in points.iter().enumerate() {
        model.eval(theta, p.phi, p.gdot, &mut g);
        for c in 0..k {
            j[(i, c)] = g[c] / p.err;
        }
    }
    let (cov, condition) = inverse_normal(&j)?;
    Ok(Fisher {
        n_points: points.len(),
        n_params: k,
        cov,
        condition,
    })
}

/// (JᵀJ)⁻¹ via the SVD of the column-equilibrated J (as the fit does it).
pub(crate) fn inverse_normal(j: &DMatrix<f64>) -> Result<(Vec<f64>, f64), FisherFailure> {
    let k = j.ncols();
    let mut js = j.clone();
    let mut scale = vec![0.0; k];
    for (c, sc) in scale.iter_mut().enumerate() {
        let norm = j.column(c).norm();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(FisherFailure::Singular {
                condition: f64::INFINITY,
            });
        }
        *sc = 1.0 / norm;
        js.column_mut(c).scale_mut(*sc);
    }
    let svd = js.svd(false, true);
    let Some(v_t) = svd.v_t else {
        return Err(FisherFailure::Singular {
            condition: f64::INFINITY,
        });
    };
    let s = &svd.singular_values;
    let (smax, smin) = (s.max(), s.min());
    let condition = if smin > 0.0 {
        (smax / smin).powi(2)
    } else {
        f64::INFINITY
    };
    if condition.is_nan() || condition >= SINGULAR {
        return Err(FisherFailure::Singular { condition });
    }
    let mut cov = vec![0.0; k * k];
    for a in 0..k {
        for b in 0..k {
            let mut acc = 0.0;
            for q in 0..k {
                acc += v_t[(q, a)] * v_t[(q, b)] / (s[q] * s[q]);
            }
            cov[a * k + b] = acc * scale[a] * scale[b];
        }
    }
    Ok((cov, condition))
}

/// Values of the Table I quantities ([`QUANTITIES`] order) at `theta` and
/// the gradient of each in parameter space; `None` where the model lacks
/// the parameter (ω/z, ων of the plain model).
///
/// β = (2 − q)/(1/zν), y = q/(1/zν), ων = (ω/z)/(1/zν) (paper Table I,
/// n = 2 for Bagnoldian rheology).
#[must_use]
pub fn quantities<M: ScalingModel + ?Sized>(
    model: &M,
    theta: &[f64],
) -> Vec<Option<(f64, Vec<f64>)>> {
    let k = model.n_params();
    let unit = |i: usize| {
        let mut g = vec![0.0; k];
        g[i] = 1.0;
        g
    };
    let (Some(ip), Some(iq), Some(is)) = (
        model.index(Role::PhiJ),
        model.index(Role::Q),
        model.index(Role::InvZnu),
    ) else {
        return vec![None; QUANTITIES.len()];
    };
    let (q, s) = (theta[iq], theta[is]);
    let mut out: Vec<Option<(f64, Vec<f64>)>> = vec![
        Some((theta[ip], unit(ip))),
        Some((q, unit(iq))),
        Some((s, unit(is))),
    ];
    let mut g = vec![0.0; k];
    g[iq] = -1.0 / s;
    g[is] = -(2.0 - q) / (s * s);
    out.push(Some(((2.0 - q) / s, g)));
    let mut g = vec![0.0; k];
    g[iq] = 1.0 / s;
    g[is] = -q / (s * s);
    out.push(Some((q / s, g)));
    match model.index(Role::OmegaZ) {
        Some(iw) => {
            let w = theta[iw];
            out.push(Some((w, unit(iw))));
            let mut g = vec![0.0; k];
            g[iw] = 1.0 / s;
            g[is] = -w / (s * s);
            out.push(Some((w / s, g)));
        }
        None => {
            out.push(None);
            out.push(None);
        }
    }
    out
}

/// Forecast errors of the Table I quantities: √(gᵀ C g) for each gradient g.
#[must_use]
pub fn quantity_errors<M: ScalingModel + ?Sized>(
    model: &M,
    theta: &[f64],
    fisher: &Fisher,
) -> Vec<Option<f64>> {
    let k = model.n_params();
    quantities(model, theta)
        .into_iter()
        .map(|q| {
            q.map(|(_, g)| {
                let mut v = 0.0;
                for a in 0..k {
                    for b in 0..k {
                        v += g[a] * fisher.cov[a * k + b] * g[b];
                    }
                }
                v.max(0.0).sqrt()
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::model::Plain;

    /// A straight line y = a + b·t as a "scaling model": its Fisher matrix
    /// is known in closed form.
    struct Line;
    impl ScalingModel for Line {
        fn name(&self) -> &'static str {
            "line"
        }
        fn param_names(&self) -> &[&'static str] {
            &["a", "b"]
        }
        fn index(&self, _: Role) -> Option<usize> {
            None
        }
        fn eval(&self, p: &[f64], phi: f64, _: f64, g: &mut [f64]) -> f64 {
            g[0] = 1.0;
            g[1] = phi;
            p[0] + p[1] * phi
        }
        fn scaling_x(&self, _: &[f64], phi: f64, _: f64) -> f64 {
            phi
        }
    }

    #[test]
    fn straight_line_fisher_matches_the_textbook_formula() {
        let pts: Vec<DataPoint> = (0..10)
            .map(|i| DataPoint {
                phi: f64::from(i),
                gdot: 1.0,
                y: 0.0,
                err: 0.5,
            })
            .collect();
        let f = fisher(&Line, &[1.0, 2.0], &pts).expect("regular");
        // var(b) = σ²/Σ(t − t̄)² = 0.25/82.5 for t = 0..9.
        let var_b = 0.25 / 82.5;
        assert!((f.cov(1, 1) / var_b - 1.0).abs() < 1e-10, "{}", f.cov(1, 1));
        // var(a) = σ²(1/n + t̄²/Sₜₜ) = 0.25(0.1 + 20.25/82.5).
        let var_a = 0.25 * (0.1 + 20.25 / 82.5);
        assert!((f.cov(0, 0) / var_a - 1.0).abs() < 1e-10);
        // A deliberately degenerate window: all points at one t.
        let same: Vec<DataPoint> = pts.iter().map(|p| DataPoint { phi: 3.0, ..*p }).collect();
        assert!(matches!(
            fisher(&Line, &[1.0, 2.0], &same),
            Err(FisherFailure::Singular { .. })
        ));
    }

    #[test]
    fn derived_gradients_match_finite_differences() {
        let theta = [0.8434, 0.38, 0.32, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let qs = quantities(&Plain, &theta);
        for (k, q) in qs.iter().enumerate().take(5) {
            let (v, g) = q.clone().expect("plain has the first five");
            for i in [1usize, 2] {
                let h = 1e-6;
                let mut t = theta;
                t[i] += h;
                let v2 = quantities(&Plain, &t)[k].clone().expect("same").0;
                // Central enough: forward difference error ~h·f'' ≈ 1e-5.
                assert!(
                    ((v2 - v) / h - g[i]).abs() < 1e-3 * (1.0 + g[i].abs()),
                    "{k} {i}"
                );
            }
        }
        assert!(qs[5].is_none() && qs[6].is_none());
    }
}
