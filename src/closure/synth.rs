//! The synthetic campaigns: a known truth on a preset's own design, drawn
//! with the scatter real data have while carrying the errors the pipeline
//! would state.
//!
//! **Truth.** The corrected scaling form (`analysis::fit::model::Corrected`)
//! at the paper's Table I exponents (φ_J = 0.84335, q = 0.38, 1/zν = 0.32,
//! ω/z = 0.35) with the amplitudes a₀…a₄, b₀…b₃ of the forecast's shipped
//! calibration: fitted to the committed laptop campaign
//! (`reports/tables/averages.csv`) with those exponents held fixed, for p and
//! σ separately (`src/forecast/laptop_calibration.toml`, `[shape_p]` and
//! `[shape_sigma]`, `corrected`). The corrected fit has exactly this form,
//! so the closure tests the statistics of the chain (noise, window
//! selection, the audit, Table I's rule), not a misspecified model.
//!
//! **Stated errors.** Each point carries the error the pipeline would state
//! for it: the forecast's noise model, the blocking error predicted from
//! (φ, γ̇, N, kept strain) of the planned point, times the stated/blocking
//! factor the averages stage applies (the calibration's `[stated]`: a
//! single run's blocking error times the campaign's scatter/blocking ratio,
//! a pooled point's larger of scatter and blocking), times the true value.
//!
//! **Drawn noise.** Not those errors (that would close by construction):
//! the predicted blocking error times the between-seed scatter/blocking
//! ratio measured in the campaign's conditions (`scatter_ratio`), with p and
//! σ correlated as in the real data (`p_sigma_corr`). μ = σ/p gets the error a jackknife would
//! give, the stated errors with that correlation.

use crate::analysis::average::Average;
use crate::analysis::fit::model::{Corrected, ScalingModel};
use crate::analysis::forecast::fisher::quantities;
use crate::forecast::PointForecast;

use super::rng::SplitMix64;

/// The truth of every synthetic campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// Corrected θ of p (φ_J, q, 1/zν, ω/z, a₀…a₄, b₀…b₃).
    pub p: Vec<f64>,
    /// Corrected θ of σ (same exponents).
    pub sigma: Vec<f64>,
    /// Table I's quantities at the truth, in `analysis::table1::Param::ALL`
    /// order: φ_J, q, 1/zν, β = (2 − q)/(1/zν), y = q/(1/zν), ω/z,
    /// ων = (ω/z)/(1/zν).
    pub values: [f64; 7],
}

impl Truth {
    /// The truth of parameter vectors `p` and `sigma` (which must share the
    /// exponents: they are one critical point).
    ///
    /// # Errors
    /// When the exponents differ or a vector has the wrong length.
    pub fn new(p: Vec<f64>, sigma: Vec<f64>) -> Result<Truth, String> {
        let k = Corrected.n_params();
        if p.len() != k || sigma.len() != k {
            return Err(format!(
                "corrected parameter vectors need {k} entries (p has {}, sigma {})",
                p.len(),
                sigma.len()
            ));
        }
        if p[..4]
            .iter()
            .zip(&sigma[..4])
            .any(|(a, b)| a.to_bits() != b.to_bits())
        {
            return Err(format!(
                "p and sigma truths have different exponents: {:?} vs {:?}",
                &p[..4],
                &sigma[..4]
            ));
        }
        let mut values = [f64::NAN; 7];
        for (v, q) in values.iter_mut().zip(quantities(&Corrected, &p)) {
            if let Some((x, _)) = q {
                *v = x;
            }
        }
        Ok(Truth { p, sigma, values })
    }
}

/// How the noise of a synthetic campaign is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// Drawn standard deviation over the blocking error (the measured
    /// between-seed scatter over the blocking error).
    pub scatter_ratio: f64,
    /// Correlation of the p and σ noise at one state point.
    pub p_sigma_corr: f64,
    /// Factor on the stated errors only (1 = as the pipeline would state
    /// them; 0.5 = deliberately halved, the closure's negative control).
    pub stated_scale: f64,
}

impl Noise {
    /// Checks the ranges, naming the option.
    ///
    /// # Errors
    /// A ratio or scale that is not finite and positive, a correlation
    /// outside [−1, 1].
    pub fn check(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {v} must be finite and > 0"))
            }
        };
        pos("scatter ratio", self.scatter_ratio)?;
        pos("stated-error scale", self.stated_scale)?;
        if (-1.0..=1.0).contains(&self.p_sigma_corr) {
            Ok(())
        } else {
            Err(format!(
                "p–σ correlation = {} must lie in [-1, 1]",
                self.p_sigma_corr
            ))
        }
    }
}

/// One planned state point with its true values and stated errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthPoint {
    /// φ.
    pub phi: f64,
    /// γ̇.
    pub gdot: f64,
    /// N.
    pub n: u64,
    /// True p.
    pub p: f64,
    /// The error the pipeline would state for p.
    pub p_err: f64,
    /// The blocking error of p, the drawn noise's unit.
    pub p_blocking: f64,
    /// True σ.
    pub sigma: f64,
    /// The error the pipeline would state for σ.
    pub sigma_err: f64,
    /// The blocking error of σ.
    pub sigma_blocking: f64,
}

/// The design's points at the truth: values from `truth`, errors from the
/// forecast's predicted relative errors of each planned point.
#[must_use]
pub fn points(truth: &Truth, planned: &[PointForecast]) -> Vec<SynthPoint> {
    let mut g = vec![0.0; Corrected.n_params()];
    planned
        .iter()
        .map(|f| {
            let (phi, gdot) = (f.planned.phi, f.planned.gdot);
            let p = Corrected.eval(&truth.p, phi, gdot, &mut g);
            let sigma = Corrected.eval(&truth.sigma, phi, gdot, &mut g);
            SynthPoint {
                phi,
                gdot,
                n: f.planned.n,
                p,
                p_err: f.p_rel * p,
                p_blocking: f.p_blocking_rel * p,
                sigma,
                sigma_err: f.sigma_rel * sigma,
                sigma_blocking: f.sigma_blocking_rel * sigma,
            }
        })
        .collect()
}

/// Campaign `index`'s averages: every point of the design drawn once, in
/// design order, from the stream of (`seed`, `index`).
#[must_use]
pub fn draw(points: &[SynthPoint], noise: &Noise, seed: u64, index: u64) -> Vec<Average> {
    let mut rng = SplitMix64::for_campaign(seed, index);
    let rho = noise.p_sigma_corr;
    let rho_c = (1.0 - rho * rho).max(0.0).sqrt();
    let k = noise.stated_scale;
    points
        .iter()
        .map(|t| {
            let (z1, z2) = rng.normal_pair();
            let p = t.p + noise.scatter_ratio * t.p_blocking * z1;
            let sigma = t.sigma + noise.scatter_ratio * t.sigma_blocking * (rho * z1 + rho_c * z2);
            let (p_err, sigma_err) = (k * t.p_err, k * t.sigma_err);
            let mu = sigma / p;
            let (rp, rs) = (p_err / p, sigma_err / sigma);
            let mu_rel = (rp * rp + rs * rs - 2.0 * rho * rp * rs).max(0.0).sqrt();
            Average {
                phi: t.phi,
                gdot: t.gdot,
                n: t.n,
                p,
                p_err,
                sigma,
                sigma_err,
                mu,
                mu_err: (mu * mu_rel).abs(),
            }
        })
        .collect()
}

/// The p–σ correlation of the noise of real averages, read off their
/// errors: the jackknife error of μ = σ/p keeps the correlation, so
/// (δμ/μ)² = r_p² + r_σ² − 2ρ r_p r_σ gives ρ per state point. Returns the
/// median over the rows at `n` with φ in `[phi_min, phi_max]` and every error
/// finite and positive (robust against the few rows whose μ error is itself
/// poorly estimated), and how many rows it used; `None` without such rows.
#[must_use]
pub fn measured_correlation(
    rows: &[Average],
    n: u64,
    phi_min: f64,
    phi_max: f64,
) -> Option<(f64, usize)> {
    let rho: Vec<f64> = rows
        .iter()
        .filter(|a| a.n == n && a.phi >= phi_min && a.phi <= phi_max)
        .filter_map(crate::analysis::average::p_sigma_corr)
        .collect();
    let m = rho.len();
    (m > 0).then(|| (crate::analysis::stats::median(rho), m))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point() -> SynthPoint {
        SynthPoint {
            phi: 0.84,
            gdot: 1e-4,
            n: 512,
            p: 1e-3,
            p_err: 1.2e-5,
            p_blocking: 1e-5,
            sigma: 1e-4,
            sigma_err: 2.2e-6,
            sigma_blocking: 2e-6,
        }
    }

    /// 20 000 draws of one point: the drawn p scatter is ratio × blocking
    /// error (not × the stated one, 20 % larger here) and the p–σ
    /// correlation is the one asked for. Standard errors
    /// of an sd and a correlation at n = 20 000 are ≈ 0.5 % and ≈ 0.002;
    /// 3 % and 0.02 are far outside them but catch a missing ratio (33 %)
    /// or an uncorrelated draw (0.8).
    #[test]
    fn drawn_scatter_is_the_ratio_times_the_blocking_error_with_its_correlation() {
        let pts = vec![point(); 20_000];
        let noise = Noise {
            scatter_ratio: 1.33,
            p_sigma_corr: 0.8,
            stated_scale: 1.0,
        };
        let a = draw(&pts, &noise, 11, 0);
        let n = a.len() as f64;
        let zp: Vec<f64> = a.iter().map(|r| (r.p - 1e-3) / 1e-5).collect();
        let zs: Vec<f64> = a.iter().map(|r| (r.sigma - 1e-4) / 2e-6).collect();
        let var = |z: &[f64]| z.iter().map(|v| v * v).sum::<f64>() / n;
        let sdp = var(&zp).sqrt();
        let sds = var(&zs).sqrt();
        assert!((sdp / 1.33 - 1.0).abs() < 0.03, "p scatter {sdp}");
        assert!((sds / 1.33 - 1.0).abs() < 0.03, "σ scatter {sds}");
        let c = zp.iter().zip(&zs).map(|(x, y)| x * y).sum::<f64>() / n / (sdp * sds);
        assert!((c - 0.8).abs() < 0.02, "correlation {c}");
        // The stated errors are the pipeline's, untouched by the ratio.
        assert!(a.iter().all(|r| r.p_err.to_bits() == 1.2e-5_f64.to_bits()));
    }

    /// The correlation recovered from μ errors built with a known ρ is
    /// that ρ; rows at another N or outside the φ range are not read.
    #[test]
    fn correlation_is_read_back_from_mu_errors() {
        let pts = vec![point(); 5];
        for rho in [-0.3, 0.0, 0.88] {
            let noise = Noise {
                scatter_ratio: 1.0,
                p_sigma_corr: rho,
                stated_scale: 1.0,
            };
            let mut rows = draw(&pts, &noise, 1, 0);
            // A row elsewhere with an absurd μ error must not count.
            rows.push(Average {
                n: 128,
                mu_err: 1.0,
                ..rows[0]
            });
            rows.push(Average {
                phi: 0.9,
                mu_err: 1.0,
                ..rows[0]
            });
            let (r, used) = measured_correlation(&rows, 512, 0.82, 0.86).expect("rows");
            assert_eq!(used, 5);
            // The μ errors were built with ρ from the same relative errors
            // the estimate reads, so ρ comes back to float rounding (a few
            // ulps of quantities of order 1e-4, amplified by the division).
            assert!((r - rho).abs() < 1e-9, "{r} vs {rho}");
        }
        assert!(measured_correlation(&[], 512, 0.0, 1.0).is_none());
    }

    #[test]
    fn noise_settings_are_checked() {
        let ok = Noise {
            scatter_ratio: 1.33,
            p_sigma_corr: 0.9,
            stated_scale: 1.0,
        };
        assert!(ok.check().is_ok());
        let bad = Noise {
            p_sigma_corr: 1.5,
            ..ok
        };
        assert!(bad.check().expect_err("corr").contains("[-1, 1]"));
        let bad = Noise {
            scatter_ratio: 0.0,
            ..ok
        };
        assert!(bad.check().expect_err("ratio").contains("scatter ratio"));
    }

    #[test]
    fn truth_needs_shared_exponents() {
        let mut p = vec![
            0.84335, 0.38, 0.32, 0.35, -3.0, 1.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0,
        ];
        let t = Truth::new(p.clone(), p.clone()).expect("truth");
        // β = (2 − q)/(1/zν) = 1.62/0.32, y = q/(1/zν), ων = (ω/z)/(1/zν).
        let want = [
            0.84335,
            0.38,
            0.32,
            1.62 / 0.32,
            0.38 / 0.32,
            0.35,
            0.35 / 0.32,
        ];
        for (a, b) in t.values.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        let s = p.clone();
        p[1] = 0.4;
        assert!(Truth::new(p, s).is_err());
    }
}
