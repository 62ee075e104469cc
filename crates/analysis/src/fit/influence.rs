//! How a fitted window's Table I quantities move with the values of the
//! points it fitted: the linear response of a weighted least-squares
//! estimate, ∂θ/∂yᵢ = (JᵀWJ)⁻¹ Jᵢ / σᵢ².
//!
//! Windows of one campaign share most of their points, so their estimates
//! are correlated and their errors cannot be combined as if independent.
//! With each window's response to every point, the covariance of any two
//! windows' estimates is Σᵢ (∂θ_w/∂yᵢ)(∂θ_v/∂yᵢ) σᵢ² (plus the p–σ
//! covariance of a state point for a p and a σ window), which is what Table
//! I needs to state the error of a mean over windows and the spread the
//! windows would show from statistics alone.
//!
//! First order in the noise, like the fit's own covariance: exact for a
//! linear model, and for a well-determined nonlinear fit the same
//! approximation its (JᵀWJ)⁻¹ error already makes.

use crate::fit::model::{DataPoint, ScalingModel};
use crate::forecast::QUANTITIES;
use crate::forecast::fisher::{FisherFailure, fisher, quantities};

/// For every point of `points` (the set the fit used, in that order), the
/// standardised response of each Table I quantity ([`QUANTITIES`] order):
/// σᵢ ∂θ_k/∂yᵢ = g_kᵀ (JᵀWJ)⁻¹ Jᵢ / σᵢ, with g_k the quantity's gradient in
/// parameter space at `theta` and Jᵢ = ∂f/∂θ at point i. NaN for a
/// quantity the model lacks (ω/z of the plain form). Σᵢ of the squares is
/// the quantity's variance from (JᵀWJ)⁻¹, the error the fit itself quotes
/// before any χ² scaling.
///
/// # Errors
/// Too few points for the parameters, or JᵀWJ singular (as
/// [`fisher`] decides).
pub fn quantity_responses<M: ScalingModel + ?Sized>(
    model: &M,
    theta: &[f64],
    points: &[DataPoint],
) -> Result<Vec<[f64; QUANTITIES.len()]>, FisherFailure> {
    let f = fisher(model, theta, points)?;
    let k = model.n_params();
    // h_k = (JᵀWJ)⁻¹ g_k: the response of quantity k to point i is then hₖ·Jᵢ/σᵢ.
    let h: Vec<Option<Vec<f64>>> = quantities(model, theta)
        .into_iter()
        .map(|q| {
            q.map(|(_, g)| {
                (0..k)
                    .map(|a| (0..k).map(|b| f.cov(a, b) * g[b]).sum())
                    .collect()
            })
        })
        .collect();
    let mut grad = vec![0.0; k];
    Ok(points
        .iter()
        .map(|p| {
            model.eval(theta, p.phi, p.gdot, &mut grad);
            let mut out = [f64::NAN; QUANTITIES.len()];
            for (o, hq) in out.iter_mut().zip(&h) {
                if let Some(hq) = hq {
                    *o = hq.iter().zip(&grad).map(|(a, b)| a * b).sum::<f64>() / p.err;
                }
            }
            out
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::model::Corrected;
    use crate::forecast::fisher::quantity_errors;

    fn theta() -> Vec<f64> {
        vec![
            0.84335, 0.38, 0.32, 0.35, -1.0, 2.0, -0.5, 0.1, 0.0, 0.3, 0.5, 0.0, 0.0,
        ]
    }

    fn points() -> Vec<DataPoint> {
        let m = Corrected;
        let th = theta();
        let mut g = vec![0.0; m.n_params()];
        let mut pts = Vec::new();
        for i in 0..9 {
            let phi = 0.836 + 0.002 * f64::from(i);
            for gdot in [1e-4, 4e-5, 1e-5, 4e-6, 1e-6] {
                let y = m.eval(&th, phi, gdot, &mut g);
                pts.push(DataPoint {
                    phi,
                    gdot,
                    y,
                    err: 0.01 * y,
                });
            }
        }
        pts
    }

    #[test]
    fn squared_responses_sum_to_the_fisher_variance() {
        let (m, th, pts) = (Corrected, theta(), points());
        let r = quantity_responses(&m, &th, &pts).expect("responses");
        let f = fisher(&m, &th, &pts).expect("fisher");
        let errs = quantity_errors(&m, &th, &f);
        for (k, e) in errs.iter().enumerate() {
            let e = e.expect("corrected has every quantity");
            let var: f64 = r.iter().map(|x| x[k] * x[k]).sum();
            // Same (JᵀWJ)⁻¹ both ways; the sums differ in order only
            // (45 points, 13 parameters): 1e-9 relative is rounding.
            assert!(
                (var.sqrt() / e - 1.0).abs() < 1e-9,
                "{}: {} vs {e}",
                QUANTITIES[k],
                var.sqrt()
            );
        }
    }

    #[test]
    fn responses_predict_the_refit_after_a_small_nudge() {
        // Nudging one point by δ moves a linearised estimate by
        // (response/σ)·δ; the exact refit (Gauss–Newton from the truth)
        // must agree to first order. Point 20 is near φ_J at γ̇ = 1e-4.
        let (m, th, pts) = (Corrected, theta(), points());
        let r = quantity_responses(&m, &th, &pts).expect("responses");
        let i = 20;
        let delta = 1e-4 * pts[i].err;
        let mut nudged = pts.clone();
        nudged[i].y += delta;
        // One Gauss–Newton step from θ on the nudged data: θ + (JᵀWJ)⁻¹JᵀW r.
        let f = fisher(&m, &th, &nudged).expect("fisher");
        let k = m.n_params();
        let mut g = vec![0.0; k];
        let mut jtr = vec![0.0; k];
        for p in &nudged {
            let v = m.eval(&th, p.phi, p.gdot, &mut g);
            for (a, ga) in g.iter().enumerate() {
                jtr[a] += ga * (p.y - v) / (p.err * p.err);
            }
        }
        let step: Vec<f64> = (0..k)
            .map(|a| (0..k).map(|b| f.cov(a, b) * jtr[b]).sum())
            .collect();
        // φ_J, q, 1/zν: the parameter step itself.
        for q in 0..3 {
            let predicted = r[i][q] / pts[i].err * delta;
            // The data are exactly the model at θ, so one step is the
            // linear answer; 1e-6 relative is the rounding of a 13×13
            // inverse at condition ~1e8.
            assert!(
                (step[q] - predicted).abs() <= 1e-6 * predicted.abs(),
                "{}: step {} predicted {predicted}",
                QUANTITIES[q],
                step[q]
            );
        }
        // Another point's response does not predict this nudge.
        let wrong = r[i + 1][0] / pts[i + 1].err * delta;
        assert!((step[0] - wrong).abs() > 1e-3 * step[0].abs());
    }
}
