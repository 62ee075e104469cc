//! Synthetic refits: the check that the Fisher matrix is the fit's real
//! scatter, the reference scaling functions the forecast is evaluated at,
//! and the drift the plain fits will show when the truth has a correction.
//!
//! The optimiser is MINPACK's Levenberg–Marquardt (the
//! `levenberg-marquardt` crate) on residuals (f − y)/σ, as in the pipeline's
//! fits, but on a *fixed* point set: the forecast's window is the one the
//! reference parameters select, so the refit scatter it is compared with is
//! that of the same points.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};
use rand::SeedableRng;
use rayon::prelude::*;

use super::fisher::{Fisher, quantities, quantity_errors};
use super::{Exponents, QUANTITIES, normal};
use crate::fit::model::{Corrected, DataPoint, Plain, ScalingModel};

struct Problem<'a, M: ScalingModel + ?Sized> {
    model: &'a M,
    points: &'a [DataPoint],
    full: Vec<f64>,
    free: Vec<usize>,
}

impl<M: ScalingModel + ?Sized> Problem<'_, M> {
    fn eval(&self, want_jac: bool) -> (DVector<f64>, Option<DMatrix<f64>>) {
        let m = self.points.len();
        let mut r = DVector::zeros(m);
        let mut jac = want_jac.then(|| DMatrix::zeros(m, self.free.len()));
        let mut g = vec![0.0; self.full.len()];
        for (i, p) in self.points.iter().enumerate() {
            let f = self.model.eval(&self.full, p.phi, p.gdot, &mut g);
            r[i] = (f - p.y) / p.err;
            if let Some(j) = jac.as_mut() {
                for (c, &k) in self.free.iter().enumerate() {
                    j[(i, c)] = g[k] / p.err;
                }
            }
        }
        (r, jac)
    }
}

impl<M: ScalingModel + ?Sized> LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, M> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        for (c, &k) in self.free.iter().enumerate() {
            self.full[k] = x[c];
        }
    }
    fn params(&self) -> DVector<f64> {
        DVector::from_iterator(self.free.len(), self.free.iter().map(|&k| self.full[k]))
    }
    fn residuals(&self) -> Option<DVector<f64>> {
        let (mut r, _) = self.eval(false);
        // An overflowing trial step is a wall (rejected, trust region
        // shrinks), not the end of the fit — as in `fit::lm`.
        for v in r.iter_mut() {
            if !v.is_finite() {
                *v = 1e100;
            }
        }
        Some(r)
    }
    fn jacobian(&self) -> Option<DMatrix<f64>> {
        self.eval(true)
            .1
            .filter(|j| j.iter().all(|v| v.is_finite()))
    }
}

/// A least-squares solution on a fixed point set.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Full parameter vector.
    pub params: Vec<f64>,
    /// χ² at the end.
    pub chi2: f64,
    /// MINPACK reported convergence.
    pub converged: bool,
}

/// Fits `model` to `points` from `start`, varying the parameters with
/// `free[k]`. `None` when the problem is malformed or the model is not
/// finite at the start.
#[must_use]
pub fn fit<M: ScalingModel + ?Sized>(
    model: &M,
    points: &[DataPoint],
    start: &[f64],
    free: &[bool],
) -> Option<Solution> {
    let free_idx: Vec<usize> = (0..start.len()).filter(|&k| free[k]).collect();
    if free.len() != start.len() || points.len() <= free_idx.len() || free_idx.is_empty() {
        return None;
    }
    let problem = Problem {
        model,
        points,
        full: start.to_vec(),
        free: free_idx,
    };
    let (r0, _) = problem.eval(false);
    if r0.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let (problem, report) = LevenbergMarquardt::new().minimize(problem);
    let (r, _) = problem.eval(false);
    let chi2 = r.norm_squared();
    chi2.is_finite().then(|| Solution {
        params: problem.full,
        chi2,
        converged: report.termination.was_successful(),
    })
}

/// Weighted polynomial least squares of ln y − q ln γ̇ on x (weights
/// (y/err)², the log-space errors): the exp-polynomial's coefficients with
/// the exponents held.
fn log_poly(e: &Exponents, points: &[DataPoint], degree: usize) -> Option<Vec<f64>> {
    let k = degree + 1;
    let mut a = DMatrix::zeros(points.len(), k);
    let mut b = DVector::zeros(points.len());
    for (i, p) in points.iter().enumerate() {
        let w = p.y / p.err;
        let x = e.x(p.phi, p.gdot);
        let mut xn = 1.0;
        for c in 0..k {
            a[(i, c)] = w * xn;
            xn *= x;
        }
        b[i] = w * (p.y.ln() - e.q * p.gdot.ln());
    }
    let sol = a.svd(true, true).solve(&b, 1e-14).ok()?;
    sol.iter()
        .all(|v| v.is_finite())
        .then(|| sol.iter().copied().collect())
}

/// Reference parameter vectors of both models for one observable: the
/// exponents held at `e`, the scaling functions (a₀…, b₀…) fitted to
/// `points` (measured data of that observable). A Fisher matrix needs the
/// whole θ, and the paper quotes only the exponents; the shapes of f₁, f₂
/// come from the data instead.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Plain: φ_J, q, 1/zν, a₀…a₅.
    pub plain: Vec<f64>,
    /// Corrected: φ_J, q, 1/zν, ω/z, a₀…a₄, b₀…b₃.
    pub corrected: Vec<f64>,
    /// χ²/dof of the plain shape fit (how far the data are from the
    /// reference exponents' collapse).
    pub plain_chi2_dof: f64,
    /// Same for the corrected shape fit.
    pub corrected_chi2_dof: f64,
    /// Points the shapes were fitted to.
    pub n_points: usize,
}

/// Fits the reference scaling functions with the exponents held at `e`.
/// `None` when the points do not constrain them.
#[must_use]
pub fn reference(e: &Exponents, points: &[DataPoint]) -> Option<Reference> {
    let a = log_poly(e, points, Plain::DEGREE)?;
    let mut plain = vec![e.phi_j, e.q, e.inv_znu];
    plain.extend_from_slice(&a);
    let mut free = vec![true; plain.len()];
    free[..3].fill(false);
    let p = fit(&Plain, points, &plain, &free)?;
    let a4 = log_poly(e, points, 4)?;
    let mut c = vec![e.phi_j, e.q, e.inv_znu, e.omega_z];
    c.extend_from_slice(&a4);
    c.extend_from_slice(&[0.0; 4]);
    // b₀ by linear least squares on what the leading term leaves (the
    // model is linear in b₀ with b₁…b₃ = 0).
    let (mut num, mut den) = (0.0, 0.0);
    let mut g = vec![0.0; c.len()];
    for pt in points {
        let lead = Corrected.eval(&c, pt.phi, pt.gdot, &mut g);
        let basis = g[Corrected::B0];
        let w = 1.0 / (pt.err * pt.err);
        num += w * basis * (pt.y - lead);
        den += w * basis * basis;
    }
    if den > 0.0 {
        c[Corrected::B0] = num / den;
    }
    let mut free = vec![true; c.len()];
    free[..4].fill(false);
    let cs = fit(&Corrected, points, &c, &free)?;
    #[allow(clippy::cast_precision_loss)]
    let dof = |k: usize| (points.len().saturating_sub(k)).max(1) as f64;
    Some(Reference {
        plain_chi2_dof: p.chi2 / dof(6),
        corrected_chi2_dof: cs.chi2 / dof(9),
        plain: p.params,
        corrected: cs.params,
        n_points: points.len(),
    })
}

/// Fisher errors against the scatter of refits of synthetic draws.
#[derive(Debug, Clone, PartialEq)]
pub struct RefitCheck {
    /// Draws made.
    pub draws: usize,
    /// Draws whose refit converged (the scatter is over these).
    pub converged: usize,
    /// Standard deviation over the converged refits, [`QUANTITIES`] order.
    pub scatter: Vec<Option<f64>>,
    /// Robust scatter, 1.4826·median |θ̂ − median θ̂| (= σ for a Gaussian):
    /// the core of the refit distribution, blind to the few refits that a
    /// nonlinear window sends to a secondary minimum (which inflate
    /// `scatter`; the two disagreeing is the sign of it).
    pub robust: Vec<Option<f64>>,
    /// Fisher prediction, same order.
    pub fisher: Vec<Option<f64>>,
}

impl RefitCheck {
    /// Largest |Fisher/scatter − 1| over the quantities both have.
    #[must_use]
    pub fn worst_ratio_error(&self) -> f64 {
        self.fisher
            .iter()
            .zip(&self.scatter)
            .filter_map(|(f, s)| match (f, s) {
                (Some(f), Some(s)) if *s > 0.0 => Some((f / s - 1.0).abs()),
                _ => None,
            })
            .fold(0.0, f64::max)
    }
}

/// `draws` synthetic data sets yᵢ = f(θ) + σᵢ·εᵢ on `points`, each refitted
/// from θ with every parameter free; draw d uses the xoshiro stream seeded
/// `seed + d`, so the result is the same for any thread count.
#[must_use]
pub fn check<M: ScalingModel + ?Sized>(
    model: &M,
    theta: &[f64],
    points: &[DataPoint],
    fisher: &Fisher,
    draws: usize,
    seed: u64,
) -> RefitCheck {
    let truth: Vec<f64> = points
        .iter()
        .map(|p| model.eval(theta, p.phi, p.gdot, &mut vec![0.0; theta.len()]))
        .collect();
    let free = vec![true; theta.len()];
    let fits: Vec<Option<Vec<Option<f64>>>> = (0..draws)
        .into_par_iter()
        .map(|d| {
            let mut rng =
                rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed.wrapping_add(d as u64));
            let data: Vec<DataPoint> = points
                .iter()
                .zip(&truth)
                .map(|(p, &t)| DataPoint {
                    y: t + p.err * normal(&mut rng),
                    ..*p
                })
                .collect();
            let s = fit(model, &data, theta, &free)?;
            s.converged.then(|| {
                quantities(model, &s.params)
                    .into_iter()
                    .map(|q| q.map(|(v, _)| v))
                    .collect()
            })
        })
        .collect();
    let ok: Vec<&Vec<Option<f64>>> = fits.iter().flatten().collect();
    let scatter = (0..QUANTITIES.len())
        .map(|k| {
            let v: Vec<f64> = ok.iter().filter_map(|q| q[k]).collect();
            (v.len() >= 3).then(|| {
                #[allow(clippy::cast_precision_loss)]
                let n = v.len() as f64;
                let m = v.iter().sum::<f64>() / n;
                (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt()
            })
        })
        .collect();
    let robust = (0..QUANTITIES.len())
        .map(|k| {
            let mut v: Vec<f64> = ok.iter().filter_map(|q| q[k]).collect();
            (v.len() >= 3).then(|| {
                v.sort_by(f64::total_cmp);
                let med = v[v.len() / 2];
                let mut dev: Vec<f64> = v.iter().map(|x| (x - med).abs()).collect();
                dev.sort_by(f64::total_cmp);
                1.4826 * dev[dev.len() / 2]
            })
        })
        .collect();
    RefitCheck {
        draws,
        converged: ok.len(),
        scatter,
        robust,
        fisher: quantity_errors(model, theta, fisher),
    }
}

/// What the plain fit of one window converges to when the data are the
/// corrected model at `corrected` without noise: to first order the mean of
/// the plain fits of noisy data, i.e. the plain fit's bias when the truth
/// has a correction to scaling. Started from `plain_start`.
#[must_use]
pub fn plain_on_corrected(
    corrected: &[f64],
    plain_start: &[f64],
    points: &[DataPoint],
) -> Option<Solution> {
    let mut g = vec![0.0; corrected.len()];
    let data: Vec<DataPoint> = points
        .iter()
        .map(|p| DataPoint {
            y: Corrected.eval(corrected, p.phi, p.gdot, &mut g),
            ..*p
        })
        .collect();
    fit(&Plain, &data, plain_start, &vec![true; plain_start.len()])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forecast::ForecastWindow;
    use crate::forecast::fisher::{fisher, window_points};

    /// A laptop-like grid: 16 φ × 6 γ̇ with 2 % relative errors, values
    /// from the corrected model at `theta`.
    fn grid(theta: &[f64], rel: f64) -> Vec<DataPoint> {
        let mut out = Vec::new();
        let mut g = vec![0.0; theta.len()];
        for i in 0..21 {
            let phi = 0.835 + 0.0008 * f64::from(i);
            for &gdot in &[1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6] {
                let y = Corrected.eval(theta, phi, gdot, &mut g);
                out.push(DataPoint {
                    phi,
                    gdot,
                    y,
                    err: rel * y,
                });
            }
        }
        out
    }

    /// Paper exponents and smooth shapes: f₁ = exp(a₀ + a₁x + a₂x²),
    /// a correction b₀ = 2.
    fn truth() -> Vec<f64> {
        vec![
            0.84335, 0.38, 0.32, 0.35, -1.0, 2.0, -0.5, 0.0, 0.0, 2.0, 0.5, 0.0, 0.0,
        ]
    }

    #[test]
    fn fisher_matches_refit_scatter_for_both_models_on_several_windows() {
        let th = truth();
        // Errors small enough that every quantity is in the fit's linear
        // regime, σ(ω/z)·ln(γ̇_max/γ̇_min) ≪ 1: first-order theory is then
        // what the check must confirm. At 1 % errors σ(ω/z) ≈ 0.65 on 0.35
        // and at 0.1 % the refits are still visibly nonlinear in (ω/z, b₀)
        // (1/zν scatter 44 % above Fisher): no Fisher matrix describes that,
        // which is what the check reports on a real campaign.
        let pts = grid(&th, 2e-4);
        // Plain truth: corrected's leading part (b₀ = 0), a₅ = 0.
        let plain: Vec<f64> = th[..3]
            .iter()
            .chain(&th[4..9])
            .chain(&[0.0])
            .copied()
            .collect();
        let plain_pts: Vec<DataPoint> = pts
            .iter()
            .map(|p| DataPoint {
                y: Plain.eval(&plain, p.phi, p.gdot, &mut [0.0; 9]),
                err: 2e-4 * Plain.eval(&plain, p.phi, p.gdot, &mut [0.0; 9]),
                ..*p
            })
            .collect();
        let windows = [(1e-4, 0.4), (2e-5, 0.3), (1e-5, 0.4)];
        for (gmax, xmax) in windows {
            let w = ForecastWindow {
                gdot_max: gmax,
                x_max: xmax,
                phi_min: 0.835,
                phi_max: 0.852,
            };
            for corrected in [false, true] {
                let (m, theta, all): (&dyn ScalingModel, &[f64], &[DataPoint]) = if corrected {
                    (&Corrected, &th, &pts)
                } else {
                    (&Plain, &plain, &plain_pts)
                };
                let sel = window_points(m, theta, all, &w);
                let f = fisher(m, theta, &sel).expect("regular window");
                let c = check(m, theta, &sel, &f, 60, 1000);
                assert!(c.converged >= 57, "{} {gmax} {xmax}: {c:?}", m.name());
                // 60 draws: the scatter itself is uncertain by 1/√118 ≈ 9 %,
                // so 30 % is a 3.3σ band for a Fisher matrix that is right.
                for k in [0usize, 1, 2, 3, 5] {
                    if let (Some(fe), Some(s)) = (c.fisher[k], c.scatter[k]) {
                        let r = fe / s;
                        assert!(
                            (r - 1.0).abs() < 0.3,
                            "{} window ({gmax}, {xmax}) {}: Fisher {fe:.3e} vs scatter {s:.3e}",
                            m.name(),
                            QUANTITIES[k]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_wrong_fisher_matrix_is_caught() {
        // The deliberately wrong input: errors four times smaller in the
        // Fisher matrix than in the draws; the check must see a ratio ≈ 1/4.
        let th = truth();
        let pts = grid(&th, 0.01);
        let w = ForecastWindow {
            gdot_max: 1e-4,
            x_max: 0.4,
            phi_min: 0.835,
            phi_max: 0.852,
        };
        let sel = window_points(&Corrected, &th, &pts, &w);
        let tight: Vec<DataPoint> = sel
            .iter()
            .map(|p| DataPoint {
                err: p.err / 4.0,
                ..*p
            })
            .collect();
        let wrong = fisher(&Corrected, &th, &tight).expect("regular");
        let c = check(&Corrected, &th, &sel, &wrong, 60, 7);
        assert!(c.worst_ratio_error() > 0.6, "{c:?}");
    }

    #[test]
    fn plain_fits_of_corrected_data_drift_and_uncorrected_data_do_not() {
        let th = truth();
        let pts = grid(&th, 0.01);
        let plain0: Vec<f64> = th[..3]
            .iter()
            .chain(&th[4..9])
            .chain(&[0.0])
            .copied()
            .collect();
        let est = |corr: &[f64], gmax: f64| {
            let w = ForecastWindow {
                gdot_max: gmax,
                x_max: 0.4,
                phi_min: 0.835,
                phi_max: 0.852,
            };
            let sel = window_points(&Plain, &plain0, &pts, &w);
            plain_on_corrected(corr, &plain0, &sel)
                .expect("fits")
                .params
        };
        // With the correction: q moves with γ̇_max (the paper's drift).
        let hi = est(&th, 1e-4)[1];
        let lo = est(&th, 5e-6)[1];
        assert!((hi - lo).abs() > 0.01, "q {hi} vs {lo}");
        // Without (b₀ = 0): every window recovers the truth.
        let mut none = th.clone();
        none[Corrected::B0] = 0.0;
        for g in [1e-4, 5e-6] {
            let q = est(&none, g)[1];
            assert!((q - 0.38).abs() < 1e-6, "{g}: {q}");
        }
    }

    #[test]
    fn reference_shapes_reproduce_the_data_they_come_from() {
        let th = truth();
        let pts = grid(&th, 0.01);
        let r = reference(&Exponents::paper(), &pts).expect("fits");
        // Noise-free corrected data at the paper's exponents: the corrected
        // shape fit is exact (χ² → 0), the plain one is not.
        assert!(r.corrected_chi2_dof < 1e-6, "{r:?}");
        assert!(r.plain_chi2_dof > r.corrected_chi2_dof);
    }
}
