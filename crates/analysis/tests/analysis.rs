//! The paper's remaining analyses on synthetic averages with known truth:
//! hard-core I(φ) and μ(φ), μ(γ̇) at φ_J, log corrections, finite size,
//! Table I.

use jamming_analysis::average;
use jamming_analysis::average::{Average, Observable};
use jamming_analysis::finite_size::{self, FiniteSizeSettings};
use jamming_analysis::fit::model::{DataPoint, InitialGuess};
use jamming_analysis::fit::row::{Estimate, FitRow};
use jamming_analysis::fit::scan::{ScanSettings, scan_plain};
use jamming_analysis::hardcore::{self, HardcoreSettings, Quantity};
use jamming_analysis::logcorr::{LogCorr, Variant, scan_logcorr};
use jamming_analysis::mu_at_phij::{self, MuAtPhiJSettings};
use jamming_analysis::outcome::Outcome;
use jamming_analysis::table1::{self, Param, Table1Settings, WindowFit};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Standard normal deviates by Box–Muller (rand_distr is not a dependency).
struct Gauss(Xoshiro256PlusPlus);

impl Gauss {
    fn new(seed: u64) -> Self {
        Gauss(Xoshiro256PlusPlus::seed_from_u64(seed))
    }
    fn next(&mut self) -> f64 {
        let u1: f64 = 1.0 - self.0.random::<f64>(); // (0, 1]
        let u2: f64 = self.0.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
    /// `value` with relative Gaussian noise `rel`, and the error `rel·value`.
    fn noisy(&mut self, value: f64, rel: f64) -> (f64, f64) {
        (value * (1.0 + rel * self.next()), rel * value)
    }
}

/// |value − truth| ≤ k·err, with err required finite and positive: the test
/// criterion "recovered within k standard errors".
fn within_sigma(value: f64, truth: f64, err: f64, k: f64) -> bool {
    err.is_finite() && err > 0.0 && (value - truth).abs() <= k * err
}

#[test]
fn within_sigma_rejects_a_wrong_value_and_a_missing_error() {
    assert!(within_sigma(1.02, 1.0, 0.01, 3.0));
    // 5σ off: must fail.
    assert!(!within_sigma(1.05, 1.0, 0.01, 3.0));
    // A NaN or zero error is never "within".
    assert!(!within_sigma(1.0, 1.0, f64::NAN, 3.0));
    assert!(!within_sigma(1.0, 1.0, 0.0, 3.0));
}

// ---------------------------------------------------------------- hard core

const PHI_J: f64 = 0.84335;
const BETA: f64 = 4.0; // a = 2/β = 0.5
const C_B: f64 = 0.01; // B_p = C_B (φ_J − φ)^{−β}, so I = 10 (φ_J − φ)²
const MU_J: f64 = 0.1;
const C_MU: f64 = 1.5;
const OMEGA_NU: f64 = 1.0;

/// φ whose two γ̇ are both in the hard-core limit.
fn hardcore_phis() -> Vec<f64> {
    (0..16).map(|k| 0.812 + 0.002 * f64::from(k)).collect() // up to 0.842
}

/// φ where B_p still varies with γ̇ (soft core near and above φ_J).
const SOFT_PHIS: [f64; 3] = [0.8428, 0.8432, 0.8434];
const ABOVE_PHIS: [f64; 2] = [0.846, 0.85];

/// Synthetic hard-core campaign, N = 4096, two γ̇ per φ, 1 % noise on p and σ.
/// Soft φ: B_p ∝ γ̇^{-0.3} (19 % apart between γ̇ and 2γ̇). Above φ_J: p tends
/// to a yield stress, B_p ∝ 1/γ̇². A second N (64) at one φ must be ignored.
fn hardcore_data(seed: u64) -> Vec<Average> {
    let mut g = Gauss::new(seed);
    let mut out = Vec::new();
    let mut push = |phi: f64, gdot: f64, p: f64, mu: f64, n: u64, g: &mut Gauss| {
        let (p_n, p_err) = g.noisy(p, 0.01);
        let (s_n, s_err) = g.noisy(mu * p, 0.01);
        out.push(Average {
            phi,
            gdot,
            n,
            p: p_n,
            p_err,
            sigma: s_n,
            sigma_err: s_err,
            mu: f64::NAN,
            mu_err: f64::NAN,
        });
    };
    for phi in hardcore_phis() {
        let d: f64 = PHI_J - phi;
        let bp = C_B * d.powf(-BETA);
        let mu = MU_J + C_MU * d.powf(OMEGA_NU);
        for gdot in [1e-6, 2e-6] {
            push(phi, gdot, bp * gdot * gdot, mu, 4096, &mut g);
        }
    }
    for phi in SOFT_PHIS {
        let d: f64 = (PHI_J - phi).abs().max(1e-4);
        for gdot in [1e-6, 2e-6] {
            let p = C_B * d.powf(-BETA) * gdot * gdot * (gdot / 1e-6_f64).powf(-0.3);
            push(phi, gdot, p, MU_J, 4096, &mut g);
        }
    }
    for phi in ABOVE_PHIS {
        for gdot in [1e-6, 2e-6] {
            push(
                phi,
                gdot,
                1e-3 * (phi - PHI_J) + gdot.powf(0.4),
                0.12,
                4096,
                &mut g,
            );
        }
    }
    // A small system at a hard-core φ with wildly different values.
    push(0.83, 1e-6, 1.0, 0.3, 64, &mut g);
    out
}

#[test]
fn hardcore_recovers_phij_a_and_omega_nu_within_3_sigma() {
    for seed in [1, 2, 3] {
        let res = hardcore::analyse(&hardcore_data(seed), &HardcoreSettings::default())
            .expect("synthetic input");
        let i = &res.fits[0];
        let mu = &res.fits[1];
        assert_eq!(i.quantity, Quantity::I);
        assert_eq!(mu.quantity, Quantity::Mu);
        assert!(i.outcome.is_ok(), "seed {seed}: {:?}", i.outcome);
        assert!(mu.outcome.is_ok(), "seed {seed}: {:?}", mu.outcome);
        assert!(
            within_sigma(i.phi_j, PHI_J, i.phi_j_err, 3.0),
            "seed {seed}: φ_J {} ± {}",
            i.phi_j,
            i.phi_j_err
        );
        assert!(
            within_sigma(i.exponent, 2.0 / BETA, i.exponent_err, 3.0),
            "seed {seed}: a {} ± {}",
            i.exponent,
            i.exponent_err
        );
        assert!(
            within_sigma(i.beta, BETA, i.beta_err, 3.0),
            "seed {seed}: β {} ± {}",
            i.beta,
            i.beta_err
        );
        assert!(
            within_sigma(mu.exponent, OMEGA_NU, mu.exponent_err, 3.0),
            "seed {seed}: ων {} ± {}",
            mu.exponent,
            mu.exponent_err
        );
        assert!(
            within_sigma(mu.mu_j, MU_J, mu.mu_j_err, 3.0),
            "seed {seed}: μ_J {} ± {}",
            mu.mu_j,
            mu.mu_j_err
        );
        // The μ row carries the I fit's φ_J, not a second, degenerate one.
        assert_eq!(mu.phi_j.to_bits(), i.phi_j.to_bits());
        assert_eq!(mu.phi_j_source, "fixed_from_I");
        // Errors are unscaled: with the true model and true errors χ²_dof ≈ 1
        // (13 dof: the 99.9 % range of χ²_dof is about 0.2 to 2.6).
        assert!(
            i.chi2_dof > 0.1 && i.chi2_dof < 3.0,
            "seed {seed}: χ²_dof {}",
            i.chi2_dof
        );
        assert!(
            mu.chi2_dof > 0.1 && mu.chi2_dof < 3.0,
            "seed {seed}: χ²_dof {}",
            mu.chi2_dof
        );
    }
}

#[test]
fn hardcore_free_phij_friction_fit_is_a_wider_cross_check() {
    // The known degeneracy made visible: with φ_J free the fit is degenerate
    // near ων = 1; on these data φ_J mostly runs onto the highest φ (a
    // boundary the fit must report as failed, not as a tiny error bar) or
    // does not converge. When it does converge it must be right within its
    // (wider) errors.
    let (mut ok, mut wall) = (0, 0);
    for seed in 1..=6 {
        let res = hardcore::analyse(&hardcore_data(seed), &HardcoreSettings::default())
            .expect("synthetic input");
        let (mu, free) = (&res.fits[1], &res.fits[2]);
        assert_eq!(free.quantity, Quantity::MuFree);
        assert_eq!(free.phi_j_source, "free");
        if !free.outcome.is_ok() {
            assert_eq!(free.outcome.status(), "failed");
            assert!(free.exponent.is_nan(), "no number from a failed fit");
            wall += usize::from(free.outcome.reason().contains("boundary"));
            continue;
        }
        ok += 1;
        assert!(
            within_sigma(free.exponent, OMEGA_NU, free.exponent_err, 3.0),
            "seed {seed}: ων {} ± {}",
            free.exponent,
            free.exponent_err
        );
        assert!(
            within_sigma(free.phi_j, PHI_J, free.phi_j_err, 3.0),
            "seed {seed}: φ_J {} ± {}",
            free.phi_j,
            free.phi_j_err
        );
        assert!(
            free.exponent_err > mu.exponent_err,
            "freeing φ_J must widen the ων error: {} vs {}",
            free.exponent_err,
            mu.exponent_err
        );
    }
    // Both branches are exercised on these seeds (observed: 1 ok, the
    // boundary guard fires on several).
    assert!(ok >= 1 && wall >= 1, "ok {ok}, boundary {wall}");
}

#[test]
fn hardcore_selection_excludes_points_where_bp_varies_with_gdot() {
    let res = hardcore::analyse(&hardcore_data(7), &HardcoreSettings::default())
        .expect("synthetic input");
    for p in &res.points {
        assert_eq!(p.n, 4096, "only the main N is used");
        if SOFT_PHIS.contains(&p.phi) || ABOVE_PHIS.contains(&p.phi) {
            assert!(!p.hardcore && !p.selected, "φ = {} must be rejected", p.phi);
            assert!(p.reason.contains("varies"), "φ = {}: {}", p.phi, p.reason);
        }
    }
    // The 2σ rule rejects a true hard-core φ with probability ≈ 5 %; at
    // least 13 of the 16 must survive (P(≥ 4 rejections) ≈ 0.7 %).
    let kept = res
        .points
        .iter()
        .filter(|p| p.selected && hardcore_phis().contains(&p.phi))
        .count();
    assert!(kept >= 13, "kept {kept} of 16");
    assert_eq!(res.fits[0].n_points, kept);
    // The lowest γ̇ is the one used.
    // Exact: the γ̇ is copied from the input, not computed.
    assert!(
        res.points
            .iter()
            .all(|p| p.gdot.to_bits() == 1e-6_f64.to_bits())
    );
}

/// One hard-core φ with `rates` γ̇ on the plateau B_p = `bp` (1 % errors, no
/// noise), the lowest rate optionally `contaminated` by a factor (the start-up
/// of its chain) and a soft-core rate on top (B_p 30 % below: the plateau's end).
fn plateau_phi(phi: f64, bp: f64, rates: &[f64], contaminated: f64) -> Vec<Average> {
    let mut out = Vec::new();
    for (k, &gdot) in rates.iter().enumerate() {
        let mut b = bp;
        if k == 0 {
            b *= contaminated;
        }
        if k + 1 == rates.len() {
            b *= 0.7;
        }
        let p = b * gdot * gdot;
        out.push(Average {
            phi,
            gdot,
            n: 512,
            p,
            p_err: 0.01 * p,
            sigma: 0.2 * p,
            sigma_err: 0.002 * p,
            mu: f64::NAN,
            mu_err: f64::NAN,
        });
    }
    out
}

#[test]
fn hardcore_plateau_skips_a_contaminated_lowest_rate() {
    // Rates 1e-6 … 1e-4; B_p = 100 on 2e-6…4e-5, the lowest rate 2× off (the
    // laptop data's 200-230 against a plateau of 85-130), the highest soft.
    let rates = [1e-6, 2e-6, 5e-6, 1e-5, 4e-5, 1e-4];
    let data = plateau_phi(0.80, 100.0, &rates, 2.0);
    let pts = hardcore::select(&data, &HardcoreSettings::default()).expect("settings");
    assert_eq!(pts.len(), 1);
    let p = &pts[0];
    assert!(p.hardcore, "{}", p.reason);
    // The plateau is the four rates 2e-6 … 4e-5: neither the contaminated
    // lowest nor the soft highest one.
    assert_eq!(p.n_plateau, 4);
    assert_eq!(p.gdot.to_bits(), 2e-6_f64.to_bits());
    assert_eq!(p.gdot_hi.to_bits(), 4e-5_f64.to_bits());
    // Exact data on the plateau: its weighted mean is 100 to rounding.
    assert!((p.bp - 100.0).abs() < 1e-9, "{}", p.bp);
    assert!((p.i - 0.1).abs() < 1e-12, "I = B_p^-1/2: {}", p.i);
    // A clean lowest rate joins the plateau.
    let clean = plateau_phi(0.80, 100.0, &rates, 1.0);
    let q = &hardcore::select(&clean, &HardcoreSettings::default()).expect("settings")[0];
    assert_eq!((q.n_plateau, q.gdot.to_bits()), (5, 1e-6_f64.to_bits()));
}

#[test]
fn hardcore_plateau_needs_three_rates_where_there_are_three() {
    // Three rates, each 10 % from the next (10σ): no two-rate run may pass
    // for a plateau, since three are available.
    let mut data = Vec::new();
    for (k, gdot) in [1e-6, 2e-6, 4e-6].into_iter().enumerate() {
        let p = 100.0 * (1.0 + 0.1 * f64::from(u8::try_from(k).unwrap_or(0))) * gdot * gdot;
        data.push(Average {
            phi: 0.80,
            gdot,
            n: 512,
            p,
            p_err: 0.01 * p,
            sigma: 0.2 * p,
            sigma_err: 0.002 * p,
            mu: f64::NAN,
            mu_err: f64::NAN,
        });
    }
    let pts = hardcore::select(&data, &HardcoreSettings::default()).expect("settings");
    assert!(!pts[0].hardcore);
    assert!(
        pts[0].reason.contains("no 3 consecutive"),
        "{}",
        pts[0].reason
    );
}

#[test]
fn chi2_bound_is_the_95_percent_quantile_within_4_percent() {
    // Tabulated 95 % points of χ²: dof 1: 3.841, 2: 5.991, 5: 11.070, 10: 18.307.
    for (dof, q) in [(1, 3.841), (2, 5.991), (5, 11.070), (10, 18.307)] {
        let b = hardcore::chi2_bound(dof, 2.0);
        assert!((b - q).abs() <= 0.04 * q, "dof {dof}: {b} vs {q}");
    }
    // A wrong quantile (the 99 % point at dof 1, 6.63) is not within 4 %.
    assert!((hardcore::chi2_bound(1, 2.0) - 6.635).abs() > 0.04 * 6.635);
}

#[test]
fn hardcore_without_hardcore_points_says_the_limit_is_not_reached() {
    // Only soft and above-φ_J points.
    let data: Vec<Average> = hardcore_data(3)
        .into_iter()
        .filter(|a| a.phi > 0.8425)
        .collect();
    let res = hardcore::analyse(&data, &HardcoreSettings::default()).expect("synthetic input");
    // No fit of noise: no rows, and the verdict.
    assert!(res.fits.is_empty());
    let why = res.not_reached.as_deref().expect("not reached");
    assert!(why.contains("none of the 5 φ"), "{why}");
    assert_eq!(hardcore::NOT_REACHED, "hard-core limit not reached");
    // No data at all: still a result.
    let res = hardcore::analyse(&[], &HardcoreSettings::default()).expect("synthetic input");
    assert_eq!(res.not_reached.as_deref(), Some("no state points"));
    // An I window that excludes everything.
    let s = HardcoreSettings {
        i_min: 0.5,
        i_max: 1.0,
        ..HardcoreSettings::default()
    };
    let res = hardcore::analyse(&hardcore_data(3), &s).expect("synthetic input");
    assert_eq!(res.fits[0].outcome.status(), "empty");
    assert!(res.points.iter().any(|p| p.reason.contains("outside")));
}

#[test]
fn mu_errors_are_the_jackknife_of_correlated_series() {
    // σ_t = μ p_t (1 + 0.001 ε_t) with p_t fluctuating by 5 %: p and σ are
    // almost perfectly correlated, μ is known to 0.1 % per sample, while
    // propagating p and σ errors as independent gives ~5 %·√2 per sample.
    let mut g = Gauss::new(5);
    let n = 4000;
    let (mut ps, mut ss) = (Vec::new(), Vec::new());
    for _ in 0..n {
        let p = 1.0 + 0.05 * g.next();
        ps.push(p);
        ss.push(0.3 * p * (1.0 + 0.001 * g.next()));
    }
    let (mu, mu_err) = jamming_analysis::stats::jackknife(&ss, &ps, 40, |s, p| s / p);
    let se = |x: &[f64]| {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() as f64 * (x.len() as f64 - 1.0)))
            .sqrt()
    };
    let a = Average {
        phi: 0.8433,
        gdot: 1e-5,
        n: 512,
        p: ps.iter().sum::<f64>() / n as f64,
        p_err: se(&ps),
        sigma: ss.iter().sum::<f64>() / n as f64,
        sigma_err: se(&ss),
        mu,
        mu_err,
    };
    let (_, used) = average::mu_with_err(&a);
    assert_eq!(
        used.to_bits(),
        mu_err.to_bits(),
        "the jackknife error is used as is"
    );
    let (_, propagated) = average::mu_of(&a);
    // The uncorrelated propagation overstates it by far (here ~50×).
    assert!(propagated > 10.0 * mu_err, "{propagated} vs {mu_err}");
    // Without the column the propagated upper bound is the fallback.
    let bare = Average {
        mu: f64::NAN,
        mu_err: f64::NAN,
        ..a
    };
    assert_eq!(
        average::mu_with_err(&bare).1.to_bits(),
        propagated.to_bits()
    );
    // And μ(γ̇) at φ_J weights its points by it.
    let mut rows = Vec::new();
    for (k, gdot) in [1e-6, 2e-6, 5e-6, 1e-5, 2e-5].into_iter().enumerate() {
        let mut r = a;
        r.gdot = gdot;
        r.mu = 0.3 + 0.01 * f64::from(u8::try_from(k).unwrap_or(0));
        rows.push(r);
    }
    let m =
        mu_at_phij::analyse(&rows, &MuAtPhiJSettings::default(), Some(0.8433)).expect("settings");
    assert!(
        m.points
            .iter()
            .all(|p| p.mu_err.to_bits() == mu_err.to_bits())
    );
}

#[test]
fn hardcore_bad_settings_name_the_field() {
    let s = HardcoreSettings {
        i_max: -1.0,
        ..HardcoreSettings::default()
    };
    let e = hardcore::analyse(&[], &s).expect_err("bad settings");
    assert!(e.to_string().contains("i_max"), "{e}");
}

// ------------------------------------------------------------- μ(γ̇) at φ_J

const H1: f64 = 0.11;
const H2: f64 = 0.8;
const OMEGA_Z: f64 = 0.35;

fn mu_gdot_data(seed: u64) -> Vec<Average> {
    let mut g = Gauss::new(seed);
    let mut out = Vec::new();
    for phi in [0.8430, 0.8434, 0.8440] {
        for k in 0..13 {
            let gdot = 1e-7 * 10f64.powf(0.5 * f64::from(k)); // 1e-7 … 1e-1… capped below
            if gdot > 1e-3 {
                continue;
            }
            let p = gdot.powf(0.38);
            let mu = H1 + H2 * gdot.powf(OMEGA_Z) + 50.0 * (phi - 0.8434);
            let (p_n, p_err) = g.noisy(p, 0.01);
            let (s_n, s_err) = g.noisy(mu * p, 0.01);
            out.push(Average {
                phi,
                gdot,
                n: 1024,
                p: p_n,
                p_err,
                sigma: s_n,
                sigma_err: s_err,
                mu: f64::NAN,
                mu_err: f64::NAN,
            });
        }
    }
    out
}

#[test]
fn mu_at_phij_recovers_omega_z_within_3_sigma() {
    for seed in [11, 12, 13] {
        let r = mu_at_phij::analyse(
            &mu_gdot_data(seed),
            &MuAtPhiJSettings::default(),
            Some(0.84335),
        )
        .expect("synthetic input");
        assert!(r.outcome.is_ok(), "{:?}", r.outcome);
        // Exact: φ is copied from the input row.
        assert_eq!(
            r.phi.to_bits(),
            0.8434_f64.to_bits(),
            "nearest simulated φ to the fitted φ_J"
        );
        assert_eq!(r.phi_source, "fitted_phiJ");
        assert_eq!(r.n_points, 9);
        assert!(
            within_sigma(r.omega_z, OMEGA_Z, r.omega_z_err, 3.0),
            "seed {seed}: ω/z {} ± {}",
            r.omega_z,
            r.omega_z_err
        );
        assert!(
            within_sigma(r.h1, H1, r.h1_err, 3.0),
            "seed {seed}: h1 {} ± {}",
            r.h1,
            r.h1_err
        );
        assert!(
            r.chi2_dof > 0.05 && r.chi2_dof < 4.0,
            "χ²_dof {}",
            r.chi2_dof
        );
    }
    // A φ from settings overrides the fitted φ_J.
    let s = MuAtPhiJSettings {
        phi: Some(0.8441),
        ..MuAtPhiJSettings::default()
    };
    let r = mu_at_phij::analyse(&mu_gdot_data(11), &s, Some(0.84335)).expect("synthetic input");
    assert_eq!(r.phi.to_bits(), 0.8440_f64.to_bits());
    assert_eq!(r.phi_source, "settings");
}

#[test]
fn mu_at_phij_without_a_phi_near_phij_is_an_explained_empty_result() {
    let r = mu_at_phij::analyse(&mu_gdot_data(1), &MuAtPhiJSettings::default(), Some(0.80))
        .expect("synthetic input");
    assert_eq!(r.outcome.status(), "empty");
    assert!(
        r.outcome.reason().contains("max_dphi"),
        "{}",
        r.outcome.reason()
    );
    assert!(r.omega_z.is_nan());
    let r = mu_at_phij::analyse(&mu_gdot_data(1), &MuAtPhiJSettings::default(), None)
        .expect("synthetic input");
    assert_eq!(r.outcome.status(), "empty");
    assert!(
        r.outcome.reason().contains("no fitted φ_J"),
        "{}",
        r.outcome.reason()
    );
    // Too few γ̇ at every φ.
    let few: Vec<Average> = mu_gdot_data(1)
        .into_iter()
        .filter(|a| a.gdot < 3e-7)
        .collect();
    let r = mu_at_phij::analyse(&few, &MuAtPhiJSettings::default(), Some(0.8434))
        .expect("synthetic input");
    assert_eq!(r.outcome.status(), "empty");
}

// ----------------------------------------------------------- log corrections

/// Synthetic Eq. eA2 data on a paper-like grid.
fn logcorr_data(truth: &[f64], rel: f64, seed: u64, obs: Observable) -> Vec<DataPoint> {
    let mut g = Gauss::new(seed);
    let model = LogCorr {
        variant: Variant::Free,
    };
    let mut grad = vec![0.0; truth.len()];
    let mut out = Vec::new();
    for i in 0..17 {
        let phi = 0.838 + 0.0005 * f64::from(i);
        for k in 0..13 {
            let gdot = 1e-4 * 10f64.powf(-f64::from(k) / 3.0); // 1e-4 … 1e-8
            use jamming_analysis::fit::model::ScalingModel;
            let y = model.eval(truth, phi, gdot, &mut grad);
            let (yn, err) = g.noisy(y, rel);
            out.push(DataPoint {
                phi,
                gdot,
                y: yn,
                err,
            });
        }
    }
    let _ = obs;
    out
}

fn logcorr_settings() -> ScanSettings {
    ScanSettings {
        gdot_max: vec![1e-4, 1e-5],
        x_max: vec![0.3],
        guess: InitialGuess {
            phi_j: PHI_J,
            q: 0.38,
            inv_znu: 0.32,
            omega_z: 0.35,
            a0: None,
        },
        ..ScanSettings::default()
    }
}

fn truth_logcorr(c1: f64, c2: f64) -> Vec<f64> {
    // φ_J, q, 1/zν, c1, c2, a0..a5
    vec![PHI_J, 0.38, 0.32, c1, c2, -0.5, 3.0, 1.0, 0.0, 0.0, 0.0]
}

fn by_name(row: &FitRow, name: &str) -> Estimate {
    row.param(name).unwrap_or(Estimate {
        value: f64::NAN,
        err: f64::NAN,
    })
}

#[test]
fn logcorr_selects_once_from_the_plain_fit_by_default() {
    // The appendix: the window's points come from the plain fit's φ_J and
    // 1/zν with c₂ = 0, once; no reselection with the fitted c₂.
    let truth = truth_logcorr(0.6, -0.4);
    let pts = logcorr_data(&truth, 0.005, 21, Observable::P);
    let s = logcorr_settings();
    let plain = scan_plain(&pts, Observable::P, &s);
    let rows = scan_logcorr(Variant::Free, &pts, Observable::P, &plain, &s);
    for (r, p) in rows.iter().zip(&plain) {
        assert_eq!(r.selection.label(), "once", "{}", r.status());
        assert_eq!(r.n_fits, 1);
        // Exactly the plain fit's own window.
        let pp = &p.fit.outcome.as_ref().expect("plain fit").params;
        let w = s.windows()[rows.iter().position(|x| std::ptr::eq(x, r)).unwrap_or(0)];
        let want = jamming_analysis::fit::select::select(
            &jamming_analysis::fit::model::Plain,
            pp,
            &{
                let mut v = pts.clone();
                jamming_analysis::fit::model::sort_canonical(&mut v);
                v
            },
            &w,
        );
        assert_eq!(r.n_points(), want.len());
    }
    // The iteration is an option, and it does reselect.
    let it = jamming_analysis::logcorr::scan_logcorr_mode(
        Variant::Free,
        &pts,
        Observable::P,
        &|w: &jamming_analysis::fit::select::Window| {
            plain
                .iter()
                .find(|r| {
                    r.gdot_max.to_bits() == w.gdot_max.to_bits()
                        && r.x_max.to_bits() == w.x_max.to_bits()
                })
                .and_then(|r| r.fit.outcome.as_ref().ok().map(|o| o.params.clone()))
        },
        true,
        &s,
    );
    assert!(it.iter().all(|r| r.selection.label() != "once"));
}

#[test]
fn logcorr_free_recovers_known_c1_and_c2() {
    let truth = truth_logcorr(0.6, -0.4);
    let pts = logcorr_data(&truth, 0.005, 21, Observable::P);
    let s = logcorr_settings();
    let plain = scan_plain(&pts, Observable::P, &s);
    let rows = scan_logcorr(Variant::Free, &pts, Observable::P, &plain, &s);
    assert_eq!(rows.len(), 2);
    let mut checked = 0;
    for r in &rows {
        assert!(r.converged(), "window {}: {}", r.gdot_max, r.status());
        let (c1, c2, q) = (by_name(r, "c1"), by_name(r, "c2"), by_name(r, "q"));
        assert!(
            within_sigma(c1.value, 0.6, c1.err, 3.0),
            "γ̇max {}: c1 {} ± {}",
            r.gdot_max,
            c1.value,
            c1.err
        );
        assert!(
            within_sigma(c2.value, -0.4, c2.err, 3.0),
            "γ̇max {}: c2 {} ± {}",
            r.gdot_max,
            c2.value,
            c2.err
        );
        // The recovery is not vacuous: both logs are resolved from zero
        // (errors ≈ 0.1 here, so c = 0 would be rejected at > 4σ).
        assert!(c1.value.abs() > 3.0 * c1.err && c2.value.abs() > 3.0 * c2.err);
        assert!(
            within_sigma(q.value, 0.38, q.err, 3.0),
            "q {} ± {}",
            q.value,
            q.err
        );
        assert!(
            r.chi2_dof().expect("synthetic input") < 2.0,
            "χ²_dof {:?}",
            r.chi2_dof()
        );
        checked += 1;
    }
    assert_eq!(checked, 2);
}

#[test]
fn logcorr_fixed_exponents_fit_visibly_worse_on_data_without_logs() {
    let truth = truth_logcorr(0.0, 0.0);
    let pts = logcorr_data(&truth, 0.005, 22, Observable::P);
    // Four decades of γ̇ (γ̇_max = 1e-4): over narrower ranges |ln γ̇|^c can
    // mimic a shifted power law, which is the appendix's own caveat.
    let s = ScanSettings {
        gdot_max: vec![1e-4],
        x_max: vec![0.3, 0.5],
        ..logcorr_settings()
    };
    let plain = scan_plain(&pts, Observable::P, &s);
    let free = scan_logcorr(Variant::Free, &pts, Observable::P, &plain, &s);
    for v in [Variant::OtsukiHayakawa, Variant::DeGiuli] {
        let fixed = scan_logcorr(v, &pts, Observable::P, &plain, &s);
        for (f, x) in free.iter().zip(&fixed) {
            assert!(x.converged(), "{}: {}", v.name(), x.status());
            let cf = f.chi2_dof().expect("synthetic input");
            let cx = x.chi2_dof().expect("synthetic input");
            // The free variant holds the true model: χ²_dof ≈ 1. "Visibly
            // worse": > 2.5× that and > 2; with > 100 dof a χ²_dof of 2 has
            // p < 1e-9, far beyond noise.
            assert!(cf < 1.5, "free χ²_dof {cf}");
            assert!(
                cx > 2.5 * cf && cx > 2.0,
                "{}: χ²_dof {cx} vs free {cf} at x_max {}",
                v.name(),
                f.x_max
            );
            assert!(x.n_points() > 100);
            // The pinned exponents really are pinned.
            let (q, s) = v.fixed().expect("synthetic input");
            // Exact: held parameters are returned as given.
            assert_eq!(by_name(x, "q").value.to_bits(), q.to_bits());
            assert_eq!(by_name(x, "inv_znu").value.to_bits(), s.to_bits());
            assert_eq!(by_name(x, "q").err.to_bits(), 0.0_f64.to_bits());
        }
    }
}

#[test]
fn logcorr_jacobian_matches_finite_differences() {
    use jamming_analysis::fit::model::ScalingModel;
    let m = LogCorr {
        variant: Variant::Free,
    };
    let th = vec![
        PHI_J, 0.38, 0.32, 0.6, -0.4, -0.5, 3.0, 1.0, 0.2, -0.1, 0.05,
    ];
    let mut g = vec![0.0; th.len()];
    let mut scratch = vec![0.0; th.len()];
    for (phi, gdot) in [(0.840, 1e-5), (0.846, 3e-7), (0.8434, 1e-8)] {
        let f0 = m.eval(&th, phi, gdot, &mut g);
        for k in 0..th.len() {
            let h = 1e-6 * th[k].abs().max(1e-3);
            let mut tp = th.clone();
            tp[k] += h;
            let mut tm = th.clone();
            tm[k] -= h;
            let fd = (m.eval(&tp, phi, gdot, &mut scratch) - m.eval(&tm, phi, gdot, &mut scratch))
                / (2.0 * h);
            // Central differences: relative error O(h²·f'''/f') ≈ 1e-8 here;
            // 1e-5 of the function scale leaves room for rounding.
            assert!(
                (fd - g[k]).abs() <= 1e-5 * (g[k].abs() + f0.abs()),
                "param {k} at ({phi}, {gdot}): {fd} vs {}",
                g[k]
            );
        }
    }
}

// --------------------------------------------------------------- finite size

fn finite_size_data(seed: u64) -> Vec<Average> {
    let mut g = Gauss::new(seed);
    let mut out = Vec::new();
    // p* per N: plateaus at γ̇ ≲ 3e-5 (N = 64) and ≲ 3e-6 (256); for 1024 and
    // 4096 p* is far below p(γ̇_min = 1e-7) = 2.2e-3, so no plateau.
    for (n, pstar) in [(64_u64, 0.02_f64), (256, 0.008), (1024, 3e-4), (4096, 5e-5)] {
        for k in 0..9 {
            let gdot = 1e-7 * 10f64.powf(0.5 * f64::from(k));
            let bulk = gdot.powf(0.38);
            let p = (pstar.powi(4) + bulk.powi(4)).powf(0.25);
            let (p_n, p_err) = g.noisy(p, 0.01);
            let (s_n, s_err) = g.noisy(0.12 * p, 0.01);
            out.push(Average {
                phi: 0.8433,
                gdot,
                n,
                p: p_n,
                p_err,
                sigma: s_n,
                sigma_err: s_err,
                mu: f64::NAN,
                mu_err: f64::NAN,
            });
        }
    }
    // A neighbouring grid φ of another N, and another φ: both ignored.
    out.push(Average {
        phi: 0.8434,
        gdot: 1e-6,
        n: 8192,
        p: 1.0,
        p_err: 0.01,
        sigma: 0.1,
        sigma_err: 0.001,
        mu: f64::NAN,
        mu_err: f64::NAN,
    });
    out.push(Average {
        phi: 0.84,
        gdot: 1e-6,
        n: 64,
        p: 1.0,
        p_err: 0.01,
        sigma: 0.1,
        sigma_err: 0.001,
        mu: f64::NAN,
        mu_err: f64::NAN,
    });
    out
}

#[test]
fn finite_size_finds_plateaus_for_small_n_only_and_large_n_agree() {
    let r = finite_size::analyse(&finite_size_data(5), &FiniteSizeSettings::default())
        .expect("synthetic input");
    assert!(r.outcome.is_ok());
    assert_eq!(r.points.len(), 36);
    let pl = |n: u64| {
        r.plateaus
            .iter()
            .find(|p| p.n == n && p.observable == Observable::P)
            .expect("synthetic input")
    };
    let small = pl(64);
    assert!(small.has_plateau, "{}", small.reason);
    assert!(
        within_sigma(small.value, 0.02, small.value_err, 3.0),
        "p* {} ± {}",
        small.value,
        small.value_err
    );
    // p(γ̇) leaves p* by 0.6 % at γ̇ = 3e-6 and by 5 % at 1e-5.
    assert!(
        small.gdot_star >= 1e-6 && small.gdot_star <= 1e-5,
        "γ̇* {}",
        small.gdot_star
    );
    for n in [1024, 4096] {
        assert!(!pl(n).has_plateau, "N = {n}: {}", pl(n).reason);
    }
    // p* falls with N where it exists.
    assert!(pl(256).has_plateau && pl(256).value < small.value);
    // N = 1024 and 4096 agree within errors (their p* are far below p(γ̇_min)).
    assert_eq!(r.comparisons.len(), 2);
    for c in &r.comparisons {
        assert_eq!((c.n_a, c.n_b), (1024, 4096));
        assert_eq!(c.n_common, 9);
        assert!(c.agree, "{c:?}");
    }
}

#[test]
fn finite_size_comparison_flags_a_real_size_effect() {
    // Deliberately wrong input for the agreement rule: N = 256 vs 4096 data
    // relabelled as the two largest sizes must disagree.
    let data: Vec<Average> = finite_size_data(5)
        .into_iter()
        .filter(|a| a.n == 256 || a.n == 4096)
        .collect();
    let r = finite_size::analyse(&data, &FiniteSizeSettings::default()).expect("synthetic input");
    assert!(
        r.comparisons
            .iter()
            .all(|c| !c.agree && c.max_dev_sigma > 5.0),
        "{:?}",
        r.comparisons
    );
}

#[test]
fn finite_size_with_one_size_is_an_explained_empty_result() {
    let data: Vec<Average> = finite_size_data(5)
        .into_iter()
        .filter(|a| a.n == 64)
        .collect();
    let r = finite_size::analyse(&data, &FiniteSizeSettings::default()).expect("synthetic input");
    assert_eq!(r.outcome.status(), "empty");
    assert!(
        r.outcome.reason().contains(">= 2 N"),
        "{}",
        r.outcome.reason()
    );
    assert!(r.comparisons.is_empty());
    // The one size still gets its plateau row.
    assert_eq!(r.plateaus.len(), 2);
    let r = finite_size::analyse(&[], &FiniteSizeSettings::default()).expect("synthetic input");
    assert_eq!(r.outcome.status(), "empty");
}

// ------------------------------------------------------------------ Table I

fn window(obs: Observable, gdot_max: f64, stable: bool, phij: f64, beta: f64) -> WindowFit {
    let e = |v: f64, err: f64| Estimate { value: v, err };
    WindowFit {
        observable: obs,
        gdot_max,
        x_max: 0.2,
        converged: true,
        omega_resolved: true,
        chi2_dof: 1.1,
        stable,
        // Distinct fits unless a test says otherwise.
        identity: (40, gdot_max.to_bits() ^ phij.to_bits()),
        responses: None,
        values: [
            e(phij, 1e-4),
            e(0.38, 0.03),
            e(0.32, 0.02),
            e(beta, 0.3),
            e(1.19, 0.05),
            e(0.35, 0.05),
            e(1.1, 0.2),
        ],
    }
}

#[test]
fn table1_combines_only_stable_windows() {
    let w = vec![
        window(Observable::P, 1e-5, true, 0.84330, 5.0),
        window(Observable::Sigma, 1e-5, true, 0.84340, 5.0),
        // Unstable outlier: must not move the result.
        window(Observable::P, 1e-4, false, 0.8500, 9.0),
    ];
    let row = table1::from_windows(&w, &Table1Settings::default());
    assert!(row.outcome.is_ok());
    assert_eq!(row.n_windows, 2);
    let pj = row.get(Param::PhiJ);
    // Equal weights: mean 0.84335; error = max(median 1e-4, spread 7.07e-5).
    assert!((pj.value - 0.84335).abs() < 1e-12, "{}", pj.value);
    assert!((pj.err - 1e-4).abs() < 1e-15, "{}", pj.err);
    assert!((row.get(Param::Beta).value - 5.0).abs() < 1e-12);
}

#[test]
fn table1_counts_a_fit_shared_by_two_windows_once() {
    // The x_max = 0.3 and 1.0 windows of one γ̇_max that selected the same
    // points are one fit: pooling it twice would double its weight.
    let mut same = window(Observable::P, 1e-5, true, 0.84330, 5.0);
    same.x_max = 0.3;
    let mut twin = same.clone();
    twin.x_max = 1.0;
    let other = window(Observable::Sigma, 1e-5, true, 0.84340, 5.0);
    let row = table1::from_windows(&[same, twin, other], &Table1Settings::default());
    assert_eq!(row.n_windows, 2);
    // Equal weights over the two distinct fits: mean 0.84335 exactly
    // (a double count would give 0.843333…).
    let pj = row.get(Param::PhiJ);
    assert!((pj.value - 0.84335).abs() < 1e-12, "{}", pj.value);
}

#[test]
fn table1_states_the_window_spread_as_systematic_beside_the_statistical_error() {
    // Two windows 10 errors apart: the statistical error stays one window's
    // (1e-4), the spread (7.07 errors) is the systematic one, and the total
    // is both in quadrature.
    let w = vec![
        window(Observable::P, 1e-5, true, 0.8430, 5.0),
        window(Observable::P, 5e-6, true, 0.8440, 5.0),
    ];
    let row = table1::from_windows(&w, &Table1Settings::default());
    let pj = row.get(Param::PhiJ);
    let spread = (0.001_f64 * 0.001 / 2.0).sqrt();
    // Exact up to rounding of a few operations on numbers ~1e-3.
    assert!((pj.err - 1e-4).abs() < 1e-15, "{}", pj.err);
    assert!((row.sys[Param::PhiJ as usize] - spread).abs() < 1e-15);
    let tot = row.total(Param::PhiJ).err;
    assert!((tot - 1e-4_f64.hypot(spread)).abs() < 1e-15, "{tot}");
    // One window: no systematic estimate, the total is the statistical error.
    let one = table1::from_windows(&w[..1], &Table1Settings::default());
    assert!(one.sys[Param::PhiJ as usize].is_nan());
    assert!((one.total(Param::PhiJ).err - 1e-4).abs() < 1e-15);
}

#[test]
fn table1_without_stable_windows_is_provisional_and_without_any_is_empty() {
    let w = vec![
        window(Observable::P, 1e-4, false, 0.8430, 4.0),
        window(Observable::P, 1e-5, false, 0.8433, 4.5),
    ];
    let row = table1::from_windows(&w, &Table1Settings::default());
    assert_eq!(row.outcome.status(), "provisional");
    assert_eq!(row.n_windows, 1, "only the smallest γ̇_max window");
    assert!((row.get(Param::Beta).value - 4.5).abs() < 1e-12);
    let mut bad = window(Observable::P, 1e-5, true, 0.8433, 4.5);
    bad.chi2_dof = 10.0;
    let row = table1::from_windows(&[bad], &Table1Settings::default());
    assert_eq!(row.outcome.status(), "empty");
    assert!(row.get(Param::PhiJ).value.is_nan());
}

#[test]
fn table1_full_table_has_this_run_beside_the_paper() {
    let hc = hardcore::analyse(&hardcore_data(1), &HardcoreSettings::default())
        .expect("synthetic input");
    let mu = mu_at_phij::analyse(
        &mu_gdot_data(11),
        &MuAtPhiJSettings::default(),
        Some(0.84335),
    )
    .expect("synthetic input");
    let w = vec![window(Observable::P, 1e-5, true, 0.84330, 5.0)];
    let rows = table1::build(&w, &hc.fits, Some(&mu), &Table1Settings::default());
    assert_eq!(rows.len(), 9);
    assert_eq!(rows[1].source, "paper (Bagnoldian, Table I)");
    assert_eq!(rows[1].get(Param::Beta).value.to_bits(), 5.0_f64.to_bits());
    assert_eq!(rows[2].key, "paper_newtonian");
    // The hard-core row is the fit with φ_J fixed from I(φ), labelled so.
    assert_eq!(rows[3].key, "hardcore_phiJ_fixed");
    assert!((rows[3].get(Param::Beta).value - hc.fits[0].beta).abs() < 1e-12);
    assert!((rows[3].get(Param::OmegaNu).value - hc.fits[1].exponent).abs() < 1e-12);
    // Beside the paper's φ_J-free fit, this run's φ_J-free one.
    assert_eq!(rows[5].key, "hardcore_phiJ_free");
    assert_eq!(rows[5].outcome.status(), hc.fits[2].outcome.status());
    assert_eq!(rows[6].key, "paper_hardcore_mu_phiJ_free");
    assert_eq!(
        rows[6].get(Param::PhiJ).value.to_bits(),
        0.84308_f64.to_bits()
    );
    assert!(rows[7].get(Param::OmegaZ).value.is_finite());
    let md = table1::to_markdown(&rows);
    assert!(md.contains("0.84335 ± 0.00010"), "{md}");
    assert!(md.contains("5.0 ± 0.4"), "{md}");
    assert!(md.contains("0.96 ± 0.19"), "{md}");
    assert_eq!(md.lines().count(), 11);
}

#[test]
fn format_estimate_rounds_to_the_error() {
    let e = |value, err| Estimate { value, err };
    assert_eq!(
        table1::format_estimate(e(0.843347, 0.000104)),
        "0.84335 ± 0.00010"
    );
    assert_eq!(table1::format_estimate(e(5.04, 0.41)), "5.0 ± 0.4");
    assert_eq!(table1::format_estimate(e(f64::NAN, 0.1)), "—");
    // Deliberately wrong expectation must not match.
    assert_ne!(table1::format_estimate(e(5.04, 0.41)), "5.04 ± 0.41");
}

#[test]
fn outcome_columns() {
    assert_eq!(Outcome::Ok.status(), "ok");
    assert_eq!(Outcome::Ok.reason(), "");
    assert_eq!(Outcome::Empty("x".into()).status(), "empty");
    assert_eq!(Outcome::Provisional("y".into()).reason(), "y");
    let bad = Outcome::Implausible("z".into());
    assert_eq!(Outcome::from_columns(bad.status(), bad.reason()), bad);
    assert_eq!(bad.status(), "implausible");
    // An unknown status is read as failed, not as implausible or ok.
    assert_eq!(Outcome::from_columns("dubious", "w").status(), "failed");
}

#[test]
fn chi2_quantile_matches_tables() {
    // Tabulated 95 % points: k = 1: 3.841, 9: 16.919, 30: 43.773. Wilson–
    // Hilferty is 2.5 % low at k = 1 and within 0.1 % from k = 9 on.
    assert!((finite_size::chi2_quantile_95(9) - 16.919).abs() < 0.02);
    assert!((finite_size::chi2_quantile_95(30) - 43.773).abs() < 0.05);
    assert!((finite_size::chi2_quantile_95(1) - 3.841).abs() < 0.1);
    // A wrong table value must be rejected by the same tolerance.
    assert!((finite_size::chi2_quantile_95(9) - 15.0).abs() >= 0.02);
}

// -------------------------------------------------------------- determinism

fn bits(rows: &[FitRow]) -> Vec<u64> {
    rows.iter()
        .flat_map(|r| match &r.fit.outcome {
            Ok(s) => s
                .params
                .iter()
                .chain(&s.errors)
                .chain([&s.chi2])
                .map(|v| v.to_bits())
                .collect(),
            Err(_) => vec![u64::MAX],
        })
        .collect()
}

#[test]
fn logcorr_scan_is_bit_identical_for_any_thread_count() {
    let pts = logcorr_data(&truth_logcorr(0.6, -0.4), 0.005, 31, Observable::P);
    let s = ScanSettings {
        gdot_max: vec![1e-4, 1e-5],
        x_max: vec![0.3, 0.5],
        ..logcorr_settings()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let plain = scan_plain(&pts, Observable::P, &s);
            bits(&scan_logcorr(
                Variant::Free,
                &pts,
                Observable::P,
                &plain,
                &s,
            ))
        })
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
    // Row order of the input does not matter either (canonical sort).
    let mut rev = pts.clone();
    rev.reverse();
    let plain = scan_plain(&rev, Observable::P, &s);
    assert_eq!(
        one,
        bits(&scan_logcorr(
            Variant::Free,
            &rev,
            Observable::P,
            &plain,
            &s
        ))
    );
}

#[test]
fn hardcore_and_finite_size_do_not_depend_on_row_order() {
    let data = hardcore_data(4);
    let mut rev = data.clone();
    rev.reverse();
    let s = HardcoreSettings::default();
    let a = hardcore::analyse(&data, &s).expect("synthetic input");
    let b = hardcore::analyse(&rev, &s).expect("synthetic input");
    // Debug text: NaN fields (μ_J of the I row) make `==` false, while
    // Debug prints every f64 as its shortest round-trip form, i.e. bit-exact.
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
    let fs = finite_size_data(4);
    let mut fs_rev = fs.clone();
    fs_rev.reverse();
    let s = FiniteSizeSettings::default();
    let a = finite_size::analyse(&fs, &s).expect("synthetic input");
    let b = finite_size::analyse(&fs_rev, &s).expect("synthetic input");
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
}

/// [`hardcore_data`] with, at the hard-core φ, μ or B_p replaced by `f(φ_J − φ)`.
fn hardcore_data_with(
    seed: u64,
    mu: Option<fn(f64) -> f64>,
    bp: Option<fn(f64) -> f64>,
) -> Vec<Average> {
    let hard = hardcore_phis();
    hardcore_data(seed)
        .into_iter()
        .map(|mut a| {
            if a.n == 4096 && hard.iter().any(|&h| (h - a.phi).abs() < 1e-12) {
                let d = PHI_J - a.phi;
                if let Some(bp) = bp {
                    let m = a.sigma / a.p;
                    a.p = bp(d) * a.gdot * a.gdot;
                    a.p_err = 0.01 * a.p;
                    a.sigma = m * a.p;
                    a.sigma_err = 0.01 * a.sigma;
                }
                if let Some(mu) = mu {
                    a.sigma = mu(d) * a.p;
                    a.sigma_err = 0.01 * a.sigma;
                }
            }
            a
        })
        .collect()
}

#[test]
fn hardcore_mu_with_a_wrong_sign_law_is_not_a_result() {
    // Friction growing towards φ_J as (φ_J − φ)^{−0.2}: only ων < 0 fits,
    // which cannot be friction at jamming. The row is not ok (the fit fails
    // or is implausible) and Table I takes no ων from it.
    let data = hardcore_data_with(3, Some(|d| MU_J + 0.05 * d.powf(-0.2)), None);
    let res = hardcore::analyse(&data, &HardcoreSettings::default()).expect("synthetic input");
    let (i, mu) = (&res.fits[0], &res.fits[1]);
    assert!(i.outcome.is_ok(), "{:?}", i.outcome);
    assert!(
        ["failed", "implausible"].contains(&mu.outcome.status()),
        "{:?}",
        mu.outcome
    );
    let [row, _] = table1::from_hardcore(&res.fits);
    assert!(row.values[Param::OmegaNu as usize].value.is_nan());
    assert!(row.values[Param::PhiJ as usize].value.is_finite());
    assert_eq!(row.outcome.status(), "provisional", "{:?}", row.outcome);
    // The same data with the true friction law: ok (the label is the data's).
    let good = hardcore::analyse(&hardcore_data(3), &HardcoreSettings::default()).expect("input");
    assert!(good.fits[1].outcome.is_ok(), "{:?}", good.fits[1].outcome);
}

#[test]
fn hardcore_i_with_a_wrong_sign_law_is_not_a_result() {
    // B_p = 10⁶ (φ_J − φ)^{0.6}, so I = 10⁻³ (φ_J − φ)^{−0.3} grows towards
    // φ_J: only a < 0 fits. No μ fit can use such a φ_J, and Table I shows
    // neither φ_J nor β.
    let data = hardcore_data_with(4, None, Some(|d| 1e6 * d.powf(0.6)));
    let res = hardcore::analyse(&data, &HardcoreSettings::default()).expect("synthetic input");
    let (i, mu) = (&res.fits[0], &res.fits[1]);
    assert!(
        ["failed", "implausible"].contains(&i.outcome.status()),
        "{:?}",
        i.outcome
    );
    assert!(!mu.outcome.is_ok(), "{:?}", mu.outcome);
    let [row, _] = table1::from_hardcore(&res.fits);
    assert!(row.values[Param::PhiJ as usize].value.is_nan());
    assert!(row.values[Param::Beta as usize].value.is_nan());
}

#[test]
fn hardcore_start_reaches_a_phij_far_above_the_data() {
    // Only φ ≤ 0.826: φ_J − φ_max = 0.017, more than the φ span of the data.
    let data: Vec<Average> = hardcore_data(5)
        .into_iter()
        .filter(|a| a.phi <= 0.8265)
        .collect();
    let res = hardcore::analyse(&data, &HardcoreSettings::default()).expect("synthetic input");
    let i = &res.fits[0];
    assert!(i.outcome.is_ok(), "{:?}", i.outcome);
    assert!(
        within_sigma(i.phi_j, PHI_J, i.phi_j_err, 3.0),
        "φ_J {} ± {}",
        i.phi_j,
        i.phi_j_err
    );
    assert!(
        within_sigma(i.exponent, 2.0 / BETA, i.exponent_err, 3.0),
        "a {} ± {}",
        i.exponent,
        i.exponent_err
    );
}

// ------------------------------------------ Table I: windows sharing points

/// A window of `obs` whose every quantity is `value` ± `err`, responding
/// with `d[j]` to state point `pts[j]`.
fn window_with_responses(
    obs: Observable,
    gdot_max: f64,
    value: f64,
    err: f64,
    pts: &[usize],
    d: &[f64],
) -> WindowFit {
    let mut w = window(obs, gdot_max, true, value, value);
    w.values = [Estimate { value, err }; 7];
    w.responses = Some(
        pts.iter()
            .zip(d)
            .map(|(&point, &d)| table1::PointResponse { point, d: [d; 7] })
            .collect(),
    );
    w
}

/// Toy windows with a known linear response: each is the inverse-variance
/// mean of y over a range of state points (y = θ + noise), so its error is
/// e = (Σ 1/σᵢ²)^(−1/2) and its response to point i is σᵢ·(1/σᵢ²)·e² = e²/σᵢ.
struct Toy {
    sigma: Vec<f64>,
    /// (observable, first point, one past the last).
    windows: Vec<(Observable, usize, usize)>,
}

impl Toy {
    fn err(&self, lo: usize, hi: usize) -> f64 {
        self.sigma[lo..hi]
            .iter()
            .map(|s| s.powi(-2))
            .sum::<f64>()
            .powf(-0.5)
    }

    /// The windows fitted to one draw of the p and σ values.
    fn fits(&self, p: &[f64], s: &[f64], shared: bool) -> Vec<WindowFit> {
        self.windows
            .iter()
            .enumerate()
            .map(|(k, &(obs, lo, hi))| {
                let y = if obs == Observable::P { p } else { s };
                let e = self.err(lo, hi);
                let mean = (lo..hi).map(|i| y[i] * self.sigma[i].powi(-2)).sum::<f64>() * e * e;
                let ids: Vec<usize> = if shared {
                    (lo..hi).collect()
                } else {
                    // Deliberately wrong: every window on points of its own.
                    (lo..hi).map(|i| 1000 * (k + 1) + i).collect()
                };
                let d: Vec<f64> = (lo..hi).map(|i| e * e / self.sigma[i]).collect();
                window_with_responses(obs, 1e-5 * (k + 1) as f64, mean, e, &ids, &d)
            })
            .collect()
    }
}

#[test]
fn pooled_error_and_expected_spread_match_the_realised_ones_for_shared_points() {
    // Two overlapping p windows and two σ windows on the same points, p
    // and σ noise correlated (ρ = 0.5) at each point. Over 4000 draws the
    // sd of the pooled mean must match the stated statistical error, and
    // the mean sample variance of the windows' values the expected spread
    // that the systematic error subtracts: sampling precision of an sd from
    // 4000 draws is 1.1 %, of a mean s² (3 dof per draw) ≈ 1.5 %; 5 % and
    // 7 % leave room for neither being luck.
    let rho = 0.5;
    let n = 40;
    let toy = Toy {
        sigma: (0..n).map(|i| 1.0 + 0.05 * i as f64).collect(),
        windows: vec![
            (Observable::P, 0, 25),
            (Observable::P, 15, 40),
            (Observable::Sigma, 0, 25),
            (Observable::Sigma, 15, 40),
        ],
    };
    let s = Table1Settings {
        p_sigma_corr: rho,
        ..Table1Settings::default()
    };
    let mut g = Gauss::new(27);
    let (mut sum, mut sum2, mut s2_sum) = (0.0, 0.0, 0.0);
    let mut stated = f64::NAN;
    let (mut expected_s2, mut expected_s2_sd) = (f64::NAN, f64::NAN);
    let (mut s2_sq_sum, mut with_sys, mut positive_excess) = (0.0, 0u32, 0u32);
    let draws = 4000;
    for _ in 0..draws {
        let z: Vec<f64> = (0..n).map(|_| g.next()).collect();
        let zs: Vec<f64> = z
            .iter()
            .map(|z1| rho * z1 + (1.0 - rho * rho).sqrt() * g.next())
            .collect();
        // θ = 10 (ω/z must exceed its error for a window to be usable).
        let p: Vec<f64> = (0..n).map(|i| 10.0 + toy.sigma[i] * z[i]).collect();
        let sg: Vec<f64> = (0..n).map(|i| 10.0 + toy.sigma[i] * zs[i]).collect();
        let fits = toy.fits(&p, &sg, true);
        let refs: Vec<&WindowFit> = fits.iter().collect();
        let c = table1::combine_correlated(&refs, Param::Q, rho).expect("responses");
        let row = table1::from_windows(&fits, &s);
        assert_eq!(row.get(Param::Q).err.to_bits(), c.stat.err.to_bits());
        sum += c.stat.value;
        sum2 += c.stat.value * c.stat.value;
        let v: Vec<f64> = fits.iter().map(|w| w.values[1].value).collect();
        let avg = v.iter().sum::<f64>() / 4.0;
        let s2 = v.iter().map(|x| (x - avg).powi(2)).sum::<f64>() / 3.0;
        s2_sum += s2;
        s2_sq_sum += s2 * s2;
        // sys² = s² − E₀[s²] where the excess passes the significance
        // rule, else 0.
        let e0 = c.expected_spread.powi(2);
        let excess = s2 - e0;
        if excess > table1::SYS_SIGNIFICANCE * c.spread_sd {
            assert!((c.sys.powi(2) - excess).abs() <= 1e-12 * s2.max(e0));
            with_sys += 1;
        } else {
            assert_eq!(c.sys.to_bits(), 0f64.to_bits());
        }
        positive_excess += u32::from(excess > 0.0);
        expected_s2 = e0;
        expected_s2_sd = c.spread_sd;
        stated = c.stat.err;
    }
    let mean = sum / f64::from(draws);
    let sd = (sum2 / f64::from(draws) - mean * mean).sqrt();
    assert!(
        (sd / stated - 1.0).abs() < 0.05,
        "realised {sd} vs stated {stated}"
    );
    let s2_mean = s2_sum / f64::from(draws);
    assert!(
        (s2_mean / expected_s2 - 1.0).abs() < 0.07,
        "mean s² {s2_mean} vs expected {expected_s2}"
    );
    // The sd of s² against √Var₀[s²]: s² is a skewed quadratic form
    // (kurtosis ≈ 15 for ~3 dof), so the sd from 4000 draws is good to
    // ≈ √(14/4000)/2 ≈ 3 %; 10 % leaves room for that.
    let s2_sd = (s2_sq_sum / f64::from(draws) - s2_mean * s2_mean).sqrt();
    assert!(
        (s2_sd / expected_s2_sd - 1.0).abs() < 0.10,
        "sd of s² {s2_sd} vs expected {expected_s2_sd}"
    );
    // The windows agree exactly here: the significance rule gives a
    // systematic error in a few per cent of draws (a 2σ one-sided cut of a
    // skewed form: ≈ 4 %, binomial sd 0.3 %), the bare excess in about
    // half of them (the deliberately wrong rule).
    let frac = f64::from(with_sys) / f64::from(draws);
    let bare = f64::from(positive_excess) / f64::from(draws);
    assert!(frac < 0.08, "systematic in {frac} of agreeing draws");
    assert!(bare > 0.25, "bare excess in {bare} of agreeing draws");
    // Deliberately wrong inputs: windows taken as independent (no shared
    // points) state too small an error, and the median-window rule too
    // large a one, both beyond the 5 % band.
    let z: Vec<f64> = vec![10.0; n];
    let indep = toy.fits(&z, &z, false);
    let refs: Vec<&WindowFit> = indep.iter().collect();
    let wrong = table1::combine_correlated(&refs, Param::Q, rho).expect("responses");
    assert!(wrong.stat.err < 0.9 * sd, "{} vs {sd}", wrong.stat.err);
    let shared = toy.fits(&z, &z, true);
    let median = table1::combine(&shared.iter().map(|w| w.values[1]).collect::<Vec<_>>());
    assert!(median.stat.err > 1.1 * sd, "{} vs {sd}", median.stat.err);
}

#[test]
fn windows_on_the_same_points_give_one_windows_error_and_no_systematic() {
    // Two p windows with the same responses are one measurement twice: the
    // pooled error is that one's (not 1/√2 of it) and, agreeing exactly,
    // they have no systematic error.
    let d = [0.6, 0.8]; // Σ d² = 1: error 1
    let a = window_with_responses(Observable::P, 1e-5, 0.4, 1.0, &[0, 1], &d);
    let b = window_with_responses(Observable::P, 2e-5, 0.4, 1.0, &[0, 1], &d);
    let c = table1::combine_correlated(&[&a, &b], Param::Q, 1.0).expect("responses");
    // 0.6² + 0.8² = 1 up to rounding.
    assert!((c.stat.err - 1.0).abs() < 1e-12, "{}", c.stat.err);
    assert_eq!(c.sys.to_bits(), 0f64.to_bits());
    // A p and a σ window on the same state points: ρ = 1 is one
    // measurement, ρ = 0 two independent ones (error 1/√2).
    let s = window_with_responses(Observable::Sigma, 1e-5, 0.4, 1.0, &[0, 1], &d);
    let one = table1::combine_correlated(&[&a, &s], Param::Q, 1.0).expect("responses");
    let zero = table1::combine_correlated(&[&a, &s], Param::Q, 0.0).expect("responses");
    assert!((one.stat.err - 1.0).abs() < 1e-12, "{}", one.stat.err);
    assert!(
        (zero.stat.err - 0.5_f64.sqrt()).abs() < 1e-12,
        "{}",
        zero.stat.err
    );
}

#[test]
fn windows_apart_beyond_their_shared_noise_have_a_systematic_error() {
    // Two independent windows (disjoint points), error 1 each, 10 apart:
    // s² = (a − b)²/2 = 50 and E₀[s²] = (1 + 1)/2 = 1, so sys = 7, not
    // the raw spread √50.
    let a = window_with_responses(Observable::P, 1e-5, 20.0, 1.0, &[0], &[1.0]);
    let b = window_with_responses(Observable::P, 2e-5, 30.0, 1.0, &[1], &[1.0]);
    let c = table1::combine_correlated(&[&a, &b], Param::Q, 1.0).expect("responses");
    // A few operations on numbers ~10: 1e-12 is rounding.
    assert!((c.sys - 7.0).abs() < 1e-12, "{}", c.sys);
    assert!(
        (c.expected_spread - 1.0).abs() < 1e-12,
        "{}",
        c.expected_spread
    );
    assert!(
        (c.stat.err - 0.5_f64.sqrt()).abs() < 1e-12,
        "{}",
        c.stat.err
    );
    // Two such windows 2 apart: s² = 2 exceeds E₀ = 1 by 1, less than two
    // standard deviations of s² from statistics alone (Var₀ = 2 tr(A) = 2,
    // sd √2): a passed consistency check, no systematic error, where the
    // bare excess would have given 1.
    let near = window_with_responses(Observable::P, 2e-5, 22.0, 1.0, &[1], &[1.0]);
    let c = table1::combine_correlated(&[&a, &near], Param::Q, 1.0).expect("responses");
    assert!((c.spread_sd - 2f64.sqrt()).abs() < 1e-12, "{}", c.spread_sd);
    assert_eq!(c.sys.to_bits(), 0f64.to_bits());
    // A window without responses: the row falls back to the median rule
    // and says so.
    let mut bare = b.clone();
    bare.responses = None;
    assert!(table1::combine_correlated(&[&a, &bare], Param::Q, 1.0).is_none());
    let row = table1::from_windows(&[a, bare], &Table1Settings::default());
    assert!(row.rule.contains("median window error"), "{}", row.rule);
    assert!((row.get(Param::Q).err - 1.0).abs() < 1e-15);
}

#[test]
fn p_sigma_correlation_is_read_off_the_mu_error() {
    // p = 2 ± 0.02, σ = 1 ± 0.01 (1 % each), ρ = 0.6: (δμ/μ)² = 2·10⁻⁴(1 − 0.6).
    let rp: f64 = 0.01;
    let rm = (2.0 * rp * rp * (1.0 - 0.6)).sqrt();
    let a = Average {
        phi: 0.84,
        gdot: 1e-5,
        n: 512,
        p: 2.0,
        p_err: 0.02,
        sigma: 1.0,
        sigma_err: 0.01,
        mu: 0.5,
        mu_err: 0.5 * rm,
    };
    let rho = average::p_sigma_corr(&a).expect("μ error present");
    // A handful of operations on numbers ~1e-4: 1e-9 is rounding.
    assert!((rho - 0.6).abs() < 1e-9, "{rho}");
    // No μ error: no correlation (not 0, which would be a claim).
    assert!(
        average::p_sigma_corr(&Average {
            mu_err: f64::NAN,
            ..a
        })
        .is_none()
    );
    // A μ error larger than uncorrelated propagation allows: clamped to −1.
    let big = Average {
        mu_err: 0.5 * 3.0 * rp,
        ..a
    };
    assert_eq!(
        average::p_sigma_corr(&big).map(f64::to_bits),
        Some((-1f64).to_bits())
    );
}
