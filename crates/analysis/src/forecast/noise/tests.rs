use super::*;
use rand::SeedableRng;

/// An averages row of p, its error, σ, its error (μ unknown).
fn row(phi: f64, gdot: f64, n: u64, [p, p_err, sigma, sigma_err]: [f64; 4]) -> Average {
    Average {
        phi,
        gdot,
        n,
        p,
        p_err,
        sigma,
        sigma_err,
        mu: f64::NAN,
        mu_err: f64::NAN,
    }
}

/// Runs from a known τ law with lognormal scatter `s` on the error.
fn synthetic(s: f64, seed: u64) -> Vec<Run> {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let e = Exponents::paper();
    let mut out = Vec::new();
    for i in 0..16 {
        let phi = 0.80 + 0.004 * f64::from(i);
        for &gdot in &[1e-3, 4e-4, 1e-4, 4e-5, 1e-5] {
            let x = e.x(phi, gdot);
            let ln_tau = -3.0 - 0.45 * gdot.ln() - 4.0 * x - 2.0 * x * x;
            let strain_kept = 1.0 + 10.0 * gdot.sqrt();
            let n = 512;
            let rel = (0.5 * (ln_tau - 512f64.ln() - strain_kept.ln())).exp()
                * (s * super::super::normal(&mut rng)).exp();
            out.push(Run {
                average: row(phi, gdot, n, [1.0, rel, 2.0, 2.0 * rel]),
                strain_kept,
                plateau: true,
                steady: true,
                seeds: 1,
                stated: [rel, 2.0 * rel],
            });
        }
    }
    out
}

#[test]
fn recovers_a_known_tau_law_and_its_scatter() {
    let runs = synthetic(0.1, 3);
    let m = NoiseModel::calibrate(&runs, &Exponents::paper(), 2).expect("calibrates");
    // 80 runs, 4 coefficients, ln-τ scatter 0.2 (twice the 0.1 on the
    // error): the slope of ln γ̇ is known to ~0.03; 0.1 is > 3σ.
    assert!((m.p.coeffs[1] + 0.45).abs() < 0.1, "{:?}", m.p.coeffs);
    // The scatter estimate of 76 dof is within ~8 %: allow 25 %.
    assert!((m.p.scatter / 0.2 - 1.0).abs() < 0.25, "{}", m.p.scatter);
    let v = validate(&m, &runs, 1.5, true);
    // ln 1.5 = 0.405 is 4σ of a 0.1 scatter: essentially all within.
    assert!(v.fraction > 0.97, "{v:?}");
}

/// Held-out runs are predicted by a calibration without them: one law
/// everywhere, and a band of φ left out is predicted from outside it;
/// the band's errors 2.5× the law's, and none of its runs is within
/// ×1.5 out of sample, while the calibration that saw them sits closer.
#[test]
fn held_out_runs_are_predicted_by_a_calibration_without_them() {
    let runs = synthetic(0.05, 11);
    let band = |r: &Run| (0.835..0.849).contains(&r.average.phi);
    let h = held_out(&runs, &Exponents::paper(), 2, 1.5, band).expect("calibrates");
    assert_eq!(h.held, 20, "four φ of five rates");
    assert_eq!(h.held + h.calibrated_on, runs.len());
    for v in h.out_of_sample.iter().chain(&h.in_sample) {
        // ln 1.5 is 8σ of the 0.05 scatter: all within, but for the
        // extrapolation of a degree-2 law across the gap.
        assert!(v.fraction > 0.9 && v.compared == 20, "{v:?}");
    }
    // The deliberately wrong input: the band off the law by 2.5×.
    let odd: Vec<Run> = runs
        .iter()
        .map(|r| {
            if band(r) {
                Run {
                    average: Average {
                        p_err: 2.5 * r.average.p_err,
                        sigma_err: 2.5 * r.average.sigma_err,
                        ..r.average
                    },
                    ..*r
                }
            } else {
                *r
            }
        })
        .collect();
    let h = held_out(&odd, &Exponents::paper(), 2, 1.5, band).expect("calibrates");
    for (i, o) in h.in_sample.iter().zip(&h.out_of_sample) {
        assert!(o.fraction < 0.1, "{o:?}");
        assert!(i.median_abs_ln < o.median_abs_ln, "{i:?} {o:?}");
    }
}

#[test]
fn a_wrong_law_fails_validation() {
    // The deliberately wrong input: predictions for N four times larger
    // than measured are a factor 2 too small, outside 1.5 for all.
    let runs = synthetic(0.02, 5);
    let m = NoiseModel::calibrate(&runs, &Exponents::paper(), 2).expect("calibrates");
    let wrong: Vec<Run> = runs
        .iter()
        .map(|r| Run {
            average: Average {
                n: r.average.n * 4,
                ..r.average
            },
            ..*r
        })
        .collect();
    let v = validate(&m, &wrong, 1.5, true);
    assert!(v.fraction < 0.05, "{v:?}");
}

#[test]
fn extrapolation_is_flagged_and_frozen() {
    let runs = synthetic(0.05, 7);
    let m = NoiseModel::calibrate(&runs, &Exponents::paper(), 2).expect("calibrates");
    let inside = m.predict(Observable::P, 0.84, 1e-4, 512, 1.0);
    assert!(!inside.extrapolated);
    let far = m.predict(Observable::P, 0.99, 1e-4, 512, 1.0);
    let edge = m.predict(Observable::P, 0.86, 1e-4, 512, 100.0);
    assert!(far.extrapolated && !edge.extrapolated);
    // Twice the N at four times the strain: exactly √8 smaller (no
    // calibration uncertainty enters a ratio at the same (φ, γ̇)).
    let a = m.predict(Observable::P, 0.84, 1e-4, 512, 1.0);
    let b = m.predict(Observable::P, 0.84, 1e-4, 1024, 4.0);
    assert!((a.rel / b.rel - 8f64.sqrt()).abs() < 1e-12);
    assert!(m.predict(Observable::P, 0.84, 1e-8, 512, 1.0).extrapolated);
}

#[test]
fn within_probability_matches_the_normal_distribution() {
    // Φ(1) − Φ(−1) = 0.682689, Φ(2) − Φ(−2) = 0.954500 (tables).
    assert!((within_probability(1.0, 1.0) - 0.682_689).abs() < 1e-6);
    assert!((within_probability(0.8, 0.4) - 0.954_500).abs() < 1e-6);
    // ln 1.5 at the 16-block floor 0.183: 97.3 %.
    let floor = blocking_error_scatter(16);
    assert!((floor - 1.0 / 30f64.sqrt()).abs() < 1e-15);
    assert!((within_probability(1.5f64.ln(), floor) - 0.973).abs() < 1e-3);
    // Deliberately wrong input: a sd twice too large gives Φ(½)-ish, far
    // from the 1σ value.
    assert!((within_probability(1.0, 2.0) - 0.682_689).abs() > 0.2);
    // No scatter: certainly within; an undefined one: undefined.
    assert!((within_probability(1.0, 0.0) - 1.0).abs() < 1e-15);
    assert!(within_probability(1.0, f64::NAN).is_nan());
    assert!(blocking_error_scatter(1).is_infinite());
}

#[test]
fn scatter_shrinks_with_kept_strain_as_the_blocking_error_does() {
    // Runs whose ln(err) scatter is 0.2·√(4/γ): the model must quote the
    // 16× longer run with a band 4× narrower.
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
    let e = Exponents::paper();
    let mut runs = Vec::new();
    for i in 0..20u32 {
        let phi = 0.80 + 0.003 * f64::from(i);
        for (j, &gdot) in [1e-3, 4e-4, 1e-4, 4e-5, 1e-5].iter().enumerate() {
            let strain_kept: f64 = [1.0, 2.0, 4.0, 8.0, 16.0][(i as usize + j) % 5];
            let x = e.x(phi, gdot);
            let ln_tau = -3.0 - 0.45 * gdot.ln() - 4.0 * x - 2.0 * x * x;
            let sd = 0.2 * (4.0 / strain_kept).sqrt();
            let rel = (0.5 * (ln_tau - 512f64.ln() - strain_kept.ln())).exp()
                * (sd * super::super::normal(&mut rng)).exp();
            runs.push(Run {
                average: row(phi, gdot, 512, [1.0, rel, 1.0, rel]),
                strain_kept,
                plateau: true,
                steady: true,
                seeds: 1,
                stated: [rel, rel],
            });
        }
    }
    let m = NoiseModel::calibrate(&runs, &e, 2).expect("calibrates");
    let short = m.predict(Observable::P, 0.84, 1e-4, 512, 1.0).ln_sd;
    let long = m.predict(Observable::P, 0.84, 1e-4, 512, 16.0).ln_sd;
    // 100 runs: the amplitude is known to ~7 %; the ratio is exact up to
    // the (small) coefficient uncertainty added in quadrature.
    assert!((short / long - 4.0).abs() < 0.4, "{short} {long}");
    assert!((short / 0.4 - 1.0).abs() < 0.2, "{short}");
    // Its stated uncertainty predicts its own hit rate.
    let v = validate(&m, &runs, 1.5, true);
    assert!((v.fraction - v.expected).abs() < 0.08, "{v:?}");
}

#[test]
fn unsteady_and_plateau_less_runs_are_counted_and_not_fitted() {
    let mut runs = synthetic(0.05, 9);
    let clean = NoiseModel::calibrate(&runs, &Exponents::paper(), 2).expect("calibrates");
    // Deliberately wrong errors on the excluded runs: ten times larger.
    for (i, r) in runs.iter_mut().enumerate().take(12) {
        r.steady = i % 3 != 0;
        r.plateau = i % 3 == 0 || i % 4 == 1;
        if !r.reliable() {
            r.average.p_err *= 10.0;
        }
    }
    let ex = exclusions(&runs);
    assert_eq!(
        (ex.runs, ex.not_steady, ex.no_plateau, ex.both, ex.fitted),
        (80, 4, 6, 0, 70),
        "{ex:?}"
    );
    let m = NoiseModel::calibrate(&runs, &Exponents::paper(), 2).expect("calibrates");
    assert_eq!(m.p.n_runs, 70);
    // Excluded, the corrupted runs (φ = 0.80…0.808) leave the prediction
    // there where the clean fit has it (ln-err scatter 0.05 over 70
    // runs: ~0.02); fitted, they would move it by ~ln 10 · 10/80 ≈ 0.3.
    let ln_rel = |m: &NoiseModel| m.predict(Observable::P, 0.80, 1e-4, 512, 1.0).rel.ln();
    assert!((ln_rel(&m) - ln_rel(&clean)).abs() < 0.08);
    let fitted_anyway: Vec<Run> = runs
        .iter()
        .map(|r| Run {
            plateau: true,
            steady: true,
            ..*r
        })
        .collect();
    let bad = NoiseModel::calibrate(&fitted_anyway, &Exponents::paper(), 2).expect("fits");
    assert!((ln_rel(&bad) - ln_rel(&clean)).abs() > 0.15);
    let (a, b) = reliable_halves(&runs);
    assert_eq!((a.len(), b.len()), (35, 35));
}

#[test]
fn too_few_runs_is_an_error_naming_the_observable() {
    let runs: Vec<Run> = synthetic(0.1, 1).into_iter().take(5).collect();
    let e = NoiseModel::calibrate(&runs, &Exponents::paper(), 4).expect_err("too few");
    assert!(e.to_string().contains("p:"), "{e}");
}
