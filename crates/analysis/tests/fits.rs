//! Critical-scaling fits on synthetic averages with known truth.

use jamming_analysis::average::Observable;
use jamming_analysis::fit::audit::{
    AuditPoint, AuditSettings, Verdict, audit, audit_points, format_pm,
};
use jamming_analysis::fit::lm::{FitFailure, FitStatus, LmSettings, weighted_lm};
use jamming_analysis::fit::model::{Corrected, DataPoint, Plain, Role, ScalingModel};
use jamming_analysis::fit::row::{Estimate, FitRow, FitVerdict};
use jamming_analysis::fit::scan::{ScanSettings, fit_window, scan_corrected, scan_plain};
use jamming_analysis::fit::select::{Selection, Window};

/// splitmix64: a tiny deterministic generator so the synthetic data do not
/// depend on the `rand` API.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// Box–Muller standard normal.
    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

const GDOTS: [f64; 12] = [
    1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6, 5e-7, 2e-7, 1e-7, 5e-8, 2e-8,
];

/// φ grid like the paper's: coarse over 0.838…0.846, fine near φ_J.
fn phis() -> Vec<f64> {
    let mut v: Vec<f64> = (0..=16).map(|k| 0.838 + 0.0005 * f64::from(k)).collect();
    v.extend((0..=30).map(|k| 0.842 + 0.0001 * f64::from(k)));
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    v
}

const PLAIN_TRUTH: [f64; 9] = [0.8434, 0.38, 0.32, 0.5, 3.0, 1.0, -0.5, 0.2, 0.1];
const CORR_TRUTH: [f64; 13] = [
    0.8434, 0.38, 0.32, 0.35, 0.5, 3.0, 1.0, -0.5, 0.2, 10.0, 1.0, 0.5, 0.1,
];

/// Points from `model` at `truth` with 1 % Gaussian noise, err = 1 % of the
/// true value, keeping |x| ≤ 1 (the paper's simulations sit at small x).
fn synthetic<M: ScalingModel>(model: &M, truth: &[f64], seed: u64) -> Vec<DataPoint> {
    synthetic_noise(model, truth, seed, 0.01)
}

/// As [`synthetic`] with relative noise `rel`.
fn synthetic_noise<M: ScalingModel>(
    model: &M,
    truth: &[f64],
    seed: u64,
    rel: f64,
) -> Vec<DataPoint> {
    let mut rng = Rng(seed);
    let mut g = vec![0.0; truth.len()];
    let mut out = Vec::new();
    for &gdot in &GDOTS {
        for &phi in &phis() {
            if model.scaling_x(truth, phi, gdot).abs() > 1.0 {
                continue;
            }
            let f = model.eval(truth, phi, gdot, &mut g);
            out.push(DataPoint {
                phi,
                gdot,
                y: f * (1.0 + rel * rng.normal()),
                err: rel * f,
            });
        }
    }
    out
}

/// |a − b| ≤ tol·max(|a|, |b|, floor).
fn close(a: f64, b: f64, rel: f64, floor: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(floor)
}

#[test]
fn close_rejects_a_wrong_value() {
    assert!(close(1.0, 1.0 + 1e-9, 1e-6, 0.0));
    assert!(!close(1.0, 1.001, 1e-6, 0.0));
    assert!(!close(0.0, 1e-3, 1e-6, 1.0));
}

fn within_sigma(row: &FitRow, name: &str, truth: f64, n_sigma: f64) -> Result<(), String> {
    let e = row.param(name).ok_or(format!("{name}: no value"))?;
    let d = (e.value - truth).abs();
    if d <= n_sigma * e.err {
        Ok(())
    } else {
        Err(format!(
            "{name} = {} ± {} is {:.1}σ from {truth}",
            e.value,
            e.err,
            d / e.err
        ))
    }
}

#[test]
fn within_sigma_rejects_a_wrong_truth() {
    let pts = synthetic(&Plain, &PLAIN_TRUTH, 1);
    let w = Window {
        gdot_max: 1e-5,
        x_max: 0.3,
        phi_min: 0.838,
        phi_max: 0.846,
    };
    let row = fit_window(
        &Plain,
        Observable::P,
        &pts,
        &w,
        &PLAIN_TRUTH,
        &[true; 9],
        &ScanSettings::default(),
    );
    assert!(within_sigma(&row, "phiJ", PLAIN_TRUTH[0], 3.0).is_ok());
    // φ_J errors are ~1e-5: 0.01 away is hundreds of σ.
    assert!(within_sigma(&row, "phiJ", PLAIN_TRUTH[0] + 0.01, 3.0).is_err());
}

/// Central differences with a step 1e-7 relative to each parameter: the
/// truncation error ~(h ∂x/∂θ)² (x moves by ≲ 3e-5 for φ_J at γ̇ = 2e-8) and
/// the rounding ~ε/1e-7 are both ≲ 1e-9 relative, so 1e-5 is a safe bound.
fn check_jacobian<M: ScalingModel>(model: &M, params: &[f64]) -> Result<(), String> {
    let n = params.len();
    let mut g = vec![0.0; n];
    let mut scratch = vec![0.0; n];
    for &gdot in &[1e-4, 3e-6, 2e-8] {
        for &phi in &[0.8390, 0.8431, 0.8434, 0.8440] {
            let f = model.eval(params, phi, gdot, &mut g);
            for k in 0..n {
                let h = 1e-7 * params[k].abs().max(1e-3);
                let mut tp = params.to_vec();
                tp[k] += h;
                let mut tm = params.to_vec();
                tm[k] -= h;
                let fd = (model.eval(&tp, phi, gdot, &mut scratch)
                    - model.eval(&tm, phi, gdot, &mut scratch))
                    / (2.0 * h);
                // Judge tiny components (a₅ x⁵ f at small x) against the
                // function size: the rounding error of the quotient is
                // ~ε|f|/h ≤ 1e-6|f|, far below the 1e-5|f| floor.
                let floor = f.abs();
                if !close(g[k], fd, 1e-5, floor) {
                    return Err(format!(
                        "{} d/d{}: analytic {} vs fd {} at phi={phi}, gdot={gdot}",
                        model.name(),
                        model.param_names()[k],
                        g[k],
                        fd
                    ));
                }
            }
        }
    }
    Ok(())
}

#[test]
fn jacobian_matches_finite_differences_plain() {
    check_jacobian(&Plain, &PLAIN_TRUTH).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn jacobian_matches_finite_differences_corrected() {
    check_jacobian(&Corrected, &CORR_TRUTH).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn jacobian_check_catches_a_wrong_derivative() {
    /// Plain with ∂f/∂q deliberately off by 1 %.
    struct Wrong;
    impl ScalingModel for Wrong {
        fn name(&self) -> &'static str {
            "wrong"
        }
        fn param_names(&self) -> &[&'static str] {
            Plain.param_names()
        }
        fn index(&self, r: Role) -> Option<usize> {
            Plain.index(r)
        }
        fn eval(&self, p: &[f64], phi: f64, gdot: f64, g: &mut [f64]) -> f64 {
            let f = Plain.eval(p, phi, gdot, g);
            g[1] *= 1.01;
            f
        }
        fn scaling_x(&self, p: &[f64], phi: f64, gdot: f64) -> f64 {
            Plain.scaling_x(p, phi, gdot)
        }
    }
    let r = check_jacobian(&Wrong, &PLAIN_TRUTH);
    assert!(
        r.is_err_and(|e| e.contains("d/dq")),
        "a 1 % error in ∂f/∂q must be caught"
    );
}

#[test]
fn lm_linear_model_has_the_textbook_covariance() {
    // y = a + b t with errors σᵢ: Cov = (AᵀWA)⁻¹ exactly, independent of the
    // scatter (not rescaled by χ²_dof).
    let t: Vec<f64> = (0..10).map(f64::from).collect();
    let err: Vec<f64> = t.iter().map(|x| 0.1 + 0.01 * x).collect();
    let y: Vec<f64> = t
        .iter()
        .enumerate()
        .map(|(i, x)| 2.0 + 0.5 * x + if i % 2 == 0 { 0.3 } else { -0.3 })
        .collect();
    let model = |i: usize, p: &[f64], g: &mut [f64]| {
        g[0] = 1.0;
        g[1] = t[i];
        p[0] + p[1] * t[i]
    };
    let fit = weighted_lm(
        &model,
        &y,
        &err,
        &[0.0, 0.0],
        &[true, true],
        &LmSettings::default(),
    );
    let s = fit.outcome.as_ref().expect("linear fit has numbers");
    let (mut sw, mut swx, mut swxx) = (0.0, 0.0, 0.0);
    for (x, e) in t.iter().zip(&err) {
        let w = 1.0 / (e * e);
        sw += w;
        swx += w * x;
        swxx += w * x * x;
    }
    let det = sw * swxx - swx * swx;
    // Covariance from SVD vs closed form: agreement to ~1e-10 relative
    // (condition ~1e3 costs 3 of 16 digits).
    assert!(close(s.cov(0, 0), swxx / det, 1e-9, 0.0));
    assert!(close(s.cov(1, 1), sw / det, 1e-9, 0.0));
    assert!(close(s.cov(0, 1), -swx / det, 1e-9, 0.0));
    assert!(fit.converged());
    // χ²_dof is reported, not folded into the errors: the scatter is ~3σ.
    assert!(s.chi2_dof > 3.0, "chi2_dof {}", s.chi2_dof);
}

#[test]
fn too_few_points_is_a_reported_failure() {
    let pts = synthetic(&Plain, &PLAIN_TRUTH, 3);
    // γ̇ ≤ 3e-8 leaves one γ̇ and |x| ≤ 0.05 a handful of φ: fewer than 9.
    let w = Window {
        gdot_max: 3e-8,
        x_max: 0.05,
        phi_min: 0.838,
        phi_max: 0.846,
    };
    let row = fit_window(
        &Plain,
        Observable::P,
        &pts,
        &w,
        &PLAIN_TRUTH,
        &[true; 9],
        &ScanSettings::default(),
    );
    assert!(!row.converged());
    assert_eq!(row.selection, Selection::Failed);
    assert!(
        matches!(
            row.fit.outcome,
            Err(FitFailure::TooFewPoints { n_free: 9, .. })
        ),
        "{:?}",
        row.fit.outcome
    );
    assert!(row.param("phiJ").is_none() && row.beta().is_none() && row.chi2_dof().is_none());
    assert!(row.status().contains("too few points"));
}

#[test]
fn singular_jacobian_is_a_reported_failure() {
    // One γ̇ only: q ln γ̇ and a₀ enter identically, so JᵀWJ is singular.
    let pts: Vec<DataPoint> = synthetic(&Plain, &PLAIN_TRUTH, 4)
        .into_iter()
        // The grid holds 1e-6 exactly as written, so bit equality selects it.
        .filter(|p| p.gdot.to_bits() == 1e-6f64.to_bits())
        .collect();
    assert!(
        pts.len() > 9,
        "need enough points to reach the Jacobian: {}",
        pts.len()
    );
    let w = Window {
        gdot_max: 1e-6,
        x_max: 10.0,
        phi_min: 0.0,
        phi_max: 1.0,
    };
    let row = fit_window(
        &Plain,
        Observable::P,
        &pts,
        &w,
        &PLAIN_TRUTH,
        &[true; 9],
        &ScanSettings::default(),
    );
    assert!(!row.converged());
    assert!(
        matches!(row.fit.outcome, Err(FitFailure::Singular { .. })),
        "{:?}",
        row.fit.outcome.as_ref().map(|s| s.condition)
    );
}

#[test]
fn fixed_parameters_stay_fixed_and_have_zero_error() {
    let pts = synthetic(&Plain, &PLAIN_TRUTH, 5);
    let w = Window {
        gdot_max: 1e-5,
        x_max: 0.3,
        phi_min: 0.838,
        phi_max: 0.846,
    };
    let mut free = [true; 9];
    free[1] = false;
    free[2] = false;
    let row = fit_window(
        &Plain,
        Observable::P,
        &pts,
        &w,
        &PLAIN_TRUTH,
        &free,
        &ScanSettings::default(),
    );
    assert!(row.converged(), "{}", row.status());
    let q = row.param("q").expect("q");
    assert_eq!(q.value.to_bits(), PLAIN_TRUTH[1].to_bits());
    assert!(q.err.abs() < f64::MIN_POSITIVE);
    // β = (2 − q)/s is then exact too.
    let b = row.beta().expect("beta");
    assert!(close(b.value, (2.0 - 0.38) / 0.32, 1e-12, 0.0));
    assert!(b.err.abs() < f64::MIN_POSITIVE);
}

fn small_grid() -> ScanSettings {
    ScanSettings {
        gdot_max: vec![1e-5, 1e-6],
        x_max: vec![0.2, 0.4],
        ..ScanSettings::default()
    }
}

#[test]
fn verdict_labels_implausible_and_non_self_consistent_fits() {
    let pts = synthetic(&Plain, &PLAIN_TRUTH, 11);
    let rows = scan_plain(&pts, Observable::P, &small_grid());
    let row = rows[0].clone();
    assert_eq!(row.verdict(), (FitVerdict::Ok, String::new()));
    // Its points span the data's φ, which contains φ_J.
    assert!(row.phi_used.0 < PLAIN_TRUTH[0] && row.phi_used.1 > PLAIN_TRUTH[0]);
    let with = |f: &dyn Fn(&mut FitRow)| {
        let mut r = row.clone();
        f(&mut r);
        r.verdict()
    };
    let set = |k: usize, v: f64, e: f64| {
        move |r: &mut FitRow| {
            if let Ok(s) = &mut r.fit.outcome {
                s.params[k] = v;
                s.errors[k] = e;
            }
        }
    };
    // φ_J beyond every point it used: an extrapolation.
    let v = with(&|r| r.phi_used = (0.838, 0.842));
    assert_eq!(v.0, FitVerdict::Implausible, "{}", v.1);
    assert!(v.1.contains("outside"), "{}", v.1);
    // q < 0, 1/zν ≤ 0, an error larger than the value.
    for (k, val, err) in [(1, -0.1, 0.01), (2, -0.3, 0.01), (2, 0.3, 0.31)] {
        let v = with(&set(k, val, err));
        assert_eq!(v.0, FitVerdict::Implausible, "param {k}: {}", v.1);
    }
    // A value just inside the rule stays ok: the rule compares the error
    // as printed, i.e. scaled by √χ²_dof where that exceeds 1.
    let scale = row.err_scale();
    assert!(scale >= 1.0);
    assert_eq!(with(&set(2, 0.3, 0.29 / scale)).0, FitVerdict::Ok);
    assert_eq!(with(&set(2, 0.3, 0.301 / scale)).0, FitVerdict::Implausible);
    // Impossible numbers are named even when the selection also failed
    // (the table shows them); a failed selection with possible numbers,
    // however large their errors, stays not_converged.
    let unsettled = |r: &mut FitRow| r.selection = Selection::Unstable;
    let v = with(&|r| {
        unsettled(r);
        set(2, -0.3, 0.01)(r);
    });
    assert_eq!(v.0, FitVerdict::Implausible, "{}", v.1);
    let v = with(&|r| {
        unsettled(r);
        set(2, 0.3, 0.31)(r);
    });
    assert_eq!(v.0, FitVerdict::NotConverged, "{}", v.1);
    // A cycle whose members disagree is not self-consistent; one whose
    // members agree within errors is a result.
    let cyc = |d: f64| {
        move |r: &mut FitRow| {
            r.selection = Selection::Cycle { len: 2 };
            r.cycle_spread = Some(d);
        }
    };
    assert_eq!(with(&cyc(3.0)).0, FitVerdict::NotSelfConsistent);
    assert_eq!(with(&cyc(0.4)).0, FitVerdict::Ok);
    // Labels are the contract's words.
    assert_eq!(FitVerdict::NotSelfConsistent.label(), "not_self_consistent");
    assert_eq!(FitVerdict::NotConverged.label(), "not_converged");
}

#[test]
fn plain_fit_recovers_truth_over_windows_and_seeds() {
    for seed in [11, 12, 13] {
        let pts = synthetic(&Plain, &PLAIN_TRUTH, seed);
        let rows = scan_plain(&pts, Observable::P, &small_grid());
        for row in &rows {
            assert!(
                row.converged(),
                "seed {seed} window {} {}: {}",
                row.gdot_max,
                row.x_max,
                row.status()
            );
            for (name, k) in [("phiJ", 0), ("q", 1), ("inv_znu", 2)] {
                if let Err(e) = within_sigma(row, name, PLAIN_TRUTH[k], 3.0) {
                    panic!("seed {seed} window {} {}: {e}", row.gdot_max, row.x_max);
                }
            }
            let c = row.chi2_dof().expect("chi2");
            // χ²_dof of n ≳ 40 points has sd √(2/dof) ≲ 0.22: 0.4…1.7 is > 3 sd.
            assert!(
                (0.4..1.7).contains(&c),
                "seed {seed}: chi2_dof {c} n {}",
                row.n_points()
            );
            let b = row.beta().expect("beta");
            assert!((b.value - (2.0 - 0.38) / 0.32).abs() <= 3.0 * b.err);
        }
    }
}

/// At 1 % noise the corrected model's likelihood is visibly non-Gaussian in
/// q and ω/z (over 200 seeds with the window fixed at the truth, the pulls of
/// q and ω/z had sd 1.9 and 2.6; at 0.1 % noise all four had sd ≈ 1.0 and
/// mean ≈ 0), so a strict "every window within 3σ" would be a coin toss.
/// The test asks what a correct fit guarantees: most windows converge with
/// χ²_dof ≈ 1, at least 90 % of the (window, parameter) pulls lie within 3σ,
/// and none beyond 6σ. A covariance too small by 2× fails the 90 % bound.
#[test]
fn corrected_fit_recovers_truth_over_windows_and_seeds() {
    let settings = ScanSettings {
        gdot_max: vec![1e-4, 2e-5],
        x_max: vec![0.2, 0.3],
        ..ScanSettings::default()
    };
    let (mut rows_total, mut rows_ok, mut within, mut pulls_n) = (0, 0, 0, 0);
    for seed in [21, 22, 23, 24, 25] {
        let pts = synthetic(&Corrected, &CORR_TRUTH, seed);
        let plain = scan_plain(&pts, Observable::Sigma, &settings);
        let rows = scan_corrected(&pts, Observable::Sigma, &plain, &settings);
        for row in &rows {
            rows_total += 1;
            let at = format!("seed {seed} window {} {}", row.gdot_max, row.x_max);
            assert!(row.starts >= 2 && row.starts_agreed >= 1, "{at}");
            if !row.converged() {
                continue;
            }
            rows_ok += 1;
            let c = row.chi2_dof().expect("chi2");
            assert!(
                (0.4..1.7).contains(&c),
                "{at}: chi2_dof {c} n {}",
                row.n_points()
            );
            for (name, k) in [("phiJ", 0), ("q", 1), ("inv_znu", 2), ("omega_z", 3)] {
                let e = row.param(name).expect("converged row has numbers");
                let pull = (e.value - CORR_TRUTH[k]) / e.err;
                assert!(pull.abs() < 6.0, "{at}: {name} pull {pull}");
                pulls_n += 1;
                within += usize::from(pull.abs() <= 3.0);
            }
        }
    }
    assert!(
        rows_ok * 10 >= rows_total * 8,
        "{rows_ok}/{rows_total} windows converged"
    );
    assert!(
        within * 10 >= pulls_n * 9,
        "{within}/{pulls_n} pulls within 3σ"
    );
}

#[test]
fn result_does_not_depend_on_row_order() {
    let pts = synthetic(&Corrected, &CORR_TRUTH, 31);
    let mut rev = pts.clone();
    rev.reverse();
    // A deterministic shuffle: interleave halves.
    let (a, b) = rev.split_at(rev.len() / 2);
    let shuffled: Vec<DataPoint> = b
        .iter()
        .zip(a)
        .flat_map(|(x, y)| [*x, *y])
        .chain(b.iter().skip(a.len()).copied())
        .collect();
    assert_eq!(shuffled.len(), pts.len());
    let s = ScanSettings {
        gdot_max: vec![2e-5],
        x_max: vec![0.3],
        ..ScanSettings::default()
    };
    let p1 = scan_plain(&pts, Observable::P, &s);
    let p2 = scan_plain(&shuffled, Observable::P, &s);
    assert_eq!(p1, p2);
    let c1 = scan_corrected(&pts, Observable::P, &p1, &s);
    let c2 = scan_corrected(&shuffled, Observable::P, &p2, &s);
    assert_eq!(c1, c2);
}

#[test]
fn result_does_not_depend_on_thread_count() {
    let pts = synthetic(&Corrected, &CORR_TRUTH, 41);
    let s = ScanSettings {
        gdot_max: vec![1e-4, 1e-5],
        x_max: vec![0.2, 0.3],
        ..ScanSettings::default()
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
            .install(|| {
                let plain = scan_plain(&pts, Observable::Sigma, &s);
                let corrected = scan_corrected(&pts, Observable::Sigma, &plain, &s);
                (plain, corrected)
            })
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.1.len(), 4);
    assert_eq!(a, b);
}

#[test]
fn plain_fit_to_corrected_data_drifts_and_the_audit_flags_it() {
    // Strong corrections (b₀ large) so the leading form is visibly wrong at
    // large γ̇_max, as in the paper's Figs. fitparams.
    let mut truth = CORR_TRUTH;
    truth[9] = 40.0;
    let pts = synthetic(&Corrected, &truth, 51);
    // The χ² rule catches the misfit first: the widest windows (largest
    // γ̇_max, where the corrections are largest) are poor fits.
    let default_rows = scan_plain(
        &pts,
        Observable::P,
        &ScanSettings {
            x_max: vec![0.3],
            ..ScanSettings::default()
        },
    );
    assert_eq!(
        default_rows[0].verdict().0,
        FitVerdict::PoorFit,
        "{:?}",
        default_rows[0].verdict()
    );
    // The audit is a second, independent check: with the χ² rule off it
    // alone must flag the drift.
    let settings = ScanSettings {
        x_max: vec![0.3],
        min_p_value: f64::MIN_POSITIVE,
        ..ScanSettings::default()
    };
    let rows = scan_plain(&pts, Observable::P, &settings);
    let audit_s = AuditSettings {
        k_smallest: 8,
        ..AuditSettings::default()
    };
    let st = audit(&rows, &audit_s);
    let drifting: Vec<&str> = st
        .iter()
        .filter(|r| r.verdict == Verdict::Drifting)
        .map(|r| r.parameter.as_str())
        .collect();
    assert!(
        !drifting.is_empty(),
        "{:#?}",
        st.iter().map(|r| &r.sentence).collect::<Vec<_>>()
    );
    // And the same audit on data that follow the plain model finds no drift.
    let clean = scan_plain(
        &synthetic(&Plain, &PLAIN_TRUTH, 52),
        Observable::P,
        &settings,
    );
    let st2 = audit(&clean, &audit_s);
    assert!(
        st2.iter().all(|r| r.verdict != Verdict::Drifting),
        "{:#?}",
        st2.iter().map(|r| &r.sentence).collect::<Vec<_>>()
    );
    assert!(
        st2.iter()
            .any(|r| r.verdict == Verdict::Stable && r.parameter == "beta")
    );
}

fn audit_group(obs: Observable, centre: f64, wiggle: f64, err: f64) -> Vec<AuditPoint> {
    [1e-6, 2e-6, 5e-6, 1e-5]
        .iter()
        .enumerate()
        .map(|(k, &g)| AuditPoint {
            model: "corrected".to_owned(),
            observable: obs,
            gdot_max: g,
            x_max: 0.3,
            converged: true,
            omega_resolved: Some(true),
            narrow: Vec::new(),
            narrow_failed: false,
            values: vec![(
                "q".to_owned(),
                Estimate {
                    value: centre + if k % 2 == 0 { wiggle } else { -wiggle },
                    err,
                },
            )],
        })
        .collect()
}

/// Windows that scatter by ±0.01 while each claims ±0.001 (the corrected
/// fit's under-covered q): the mean's error is the scatter, sd =
/// √(4·10⁻⁴/3) = 0.01155, so p = 0.38 and σ = 0.40 agree at 1.2σ instead of
/// "differing" at 14σ on the single-window errors. When the errors exceed
/// the scatter, the smallest error stays the mean's error.
#[test]
fn audit_mean_error_is_the_windows_scatter_when_larger() {
    let settings = AuditSettings {
        parameters: vec!["q".to_owned()],
        ..AuditSettings::default()
    };
    let mut pts = audit_group(Observable::P, 0.38, 0.01, 0.001);
    pts.extend(audit_group(Observable::Sigma, 0.40, 0.01, 0.001));
    let st = audit_points(&pts, &settings);
    assert_eq!(st.len(), 2);
    let sd = (4e-4f64 / 3.0).sqrt();
    for r in &st {
        // Sums of four squares: agreement to ~1e-12 relative.
        assert!(close(r.mean_err, sd, 1e-9, 0.0), "{}", r.mean_err);
        assert!(r.p_sigma_diff.abs() < 2.0, "{}", r.sentence);
        assert!(r.sentence.contains("agrees"), "{}", r.sentence);
    }
    let quiet = audit_points(&audit_group(Observable::P, 0.38, 1e-4, 0.001), &settings);
    assert_eq!(quiet.len(), 1);
    assert_eq!(quiet[0].mean_err.to_bits(), 0.001f64.to_bits());
}

#[test]
fn audit_reports_the_narrower_phi_window_check() {
    let settings = AuditSettings {
        parameters: vec!["q".to_owned()],
        ..AuditSettings::default()
    };
    let shifted = |d: f64| -> Vec<AuditPoint> {
        audit_group(Observable::P, 0.38, 1e-4, 0.01)
            .into_iter()
            .map(|mut a| {
                let v = a.values[0].1;
                a.narrow = vec![(
                    "q".to_owned(),
                    Estimate {
                        value: v.value + d,
                        err: f64::NAN,
                    },
                )];
                a
            })
            .collect()
    };
    // Narrow refits 0.5σ away: unchanged; 3σ away: changed, and it says so.
    let ok = &audit_points(&shifted(0.005), &settings)[0];
    assert!(
        close(ok.narrow_sigma, 0.5, 1e-9, 0.0),
        "{}",
        ok.narrow_sigma
    );
    assert!(
        ok.sentence.contains("leaves it unchanged"),
        "{}",
        ok.sentence
    );
    let bad = &audit_points(&shifted(0.03), &settings)[0];
    assert!(
        close(bad.narrow_sigma, 3.0, 1e-9, 0.0),
        "{}",
        bad.narrow_sigma
    );
    assert!(
        bad.sentence.contains("changed (at most 3.0σ)"),
        "{}",
        bad.sentence
    );
    // Without refits the column is NaN.
    let none = &audit_points(&audit_group(Observable::P, 0.38, 1e-4, 0.01), &settings)[0];
    assert!(none.narrow_sigma.is_nan());
    assert!(!none.sentence.contains("narrower"), "{}", none.sentence);
    // Refits that are not results: no number, and the sentence says so.
    let failed: Vec<AuditPoint> = audit_group(Observable::P, 0.38, 1e-4, 0.01)
        .into_iter()
        .map(|a| AuditPoint {
            narrow_failed: true,
            ..a
        })
        .collect();
    let f = &audit_points(&failed, &settings)[0];
    assert!(f.narrow_sigma.is_nan());
    assert!(
        f.sentence
            .contains("the narrower-φ refit is not a result in 4 of the 4 windows used"),
        "{}",
        f.sentence
    );
}

#[test]
fn format_pm_rounds_to_the_error() {
    assert_eq!(format_pm(5.0123, 0.4), "5.0 ± 0.4");
    assert_eq!(format_pm(0.843_349, 0.000_10), "0.84335 ± 0.00010");
    assert_ne!(format_pm(5.0123, 0.4), "5.01 ± 0.40");
}

/// The paper's remedy works on data with a known correction: the corrected
/// fit's φ_J, q, 1/zν, β, y do not drift where the plain fit's do (same data
/// as the test above). ω/z itself is left out: at 1 % noise its covariance
/// error is too small (pull sd ≈ 2.6, see
/// `corrected_fit_recovers_truth_over_windows_and_seeds`) and the
/// audit flags ω/z drift at ~4σ on this data — a known limitation, reported
/// rather than hidden by a looser threshold.
#[test]
fn corrected_fit_to_corrected_data_does_not_drift() {
    let mut truth = CORR_TRUTH;
    truth[9] = 40.0;
    let pts = synthetic(&Corrected, &truth, 51);
    let settings = ScanSettings {
        x_max: vec![0.3],
        ..ScanSettings::default()
    };
    let plain = scan_plain(&pts, Observable::P, &settings);
    let rows = scan_corrected(&pts, Observable::P, &plain, &settings);
    // The plain audit below is the contrast: with the χ² rule off, so that
    // the audit alone judges the plain fits (the rule rejects them).
    let plain_unjudged = scan_plain(
        &pts,
        Observable::P,
        &ScanSettings {
            min_p_value: f64::MIN_POSITIVE,
            ..settings.clone()
        },
    );
    let audit_s = AuditSettings {
        k_smallest: 8,
        parameters: ["phiJ", "q", "inv_znu", "beta", "y"]
            .iter()
            .map(|s| (*s).to_owned())
            .collect(),
        ..AuditSettings::default()
    };
    let st = audit(&rows, &audit_s);
    let st_plain = audit(&plain_unjudged, &audit_s);
    let sentences = |v: &[jamming_analysis::fit::audit::StabilityRow]| {
        v.iter().map(|r| r.sentence.clone()).collect::<Vec<_>>()
    };
    assert_eq!(st.len(), 5);
    assert!(
        st.iter().all(|r| r.verdict == Verdict::Stable),
        "{:#?}",
        sentences(&st)
    );
    assert!(
        st_plain
            .iter()
            .filter(|r| r.verdict == Verdict::Drifting)
            .count()
            >= 3,
        "{:#?}",
        sentences(&st_plain)
    );
    // And the stable β is the true one, (2 − 0.38)/0.32 = 5.0625.
    let beta = st.iter().find(|r| r.parameter == "beta").expect("beta row");
    assert!(
        (beta.mean - 5.0625).abs() <= 3.0 * beta.mean_err,
        "{}",
        beta.sentence
    );
}

mod selection {
    //! The self-consistent loop's outcomes on a toy model whose window is
    //! |φ − θ₀|·θ₁ ≤ x_max over points at φ = 0, 1, …, 99, with scripted fits.
    use jamming_analysis::fit::lm::{FitFailure, FitStatus, LmFit, LmSolution};
    use jamming_analysis::fit::model::{DataPoint, Role, ScalingModel};
    use jamming_analysis::fit::select::{
        Attempt, Damping, Selection, Window, self_consistent, self_consistent_damped,
    };

    struct Toy;
    impl ScalingModel for Toy {
        fn name(&self) -> &'static str {
            "toy"
        }
        fn param_names(&self) -> &[&'static str] {
            &["c", "s"]
        }
        fn index(&self, r: Role) -> Option<usize> {
            // The centre plays φ_J, so cycles are judged on it.
            (r == Role::PhiJ).then_some(0)
        }
        fn eval(&self, p: &[f64], _: f64, _: f64, g: &mut [f64]) -> f64 {
            g[0] = 1.0;
            g[1] = 0.0;
            p[0]
        }
        fn scaling_x(&self, p: &[f64], phi: f64, _: f64) -> f64 {
            (phi - p[0]) * p[1]
        }
    }

    fn points() -> Vec<DataPoint> {
        (0..100)
            .map(|k| DataPoint {
                phi: f64::from(k),
                gdot: 1e-6,
                y: 1.0,
                err: 0.1,
            })
            .collect()
    }

    const WINDOW: Window = Window {
        gdot_max: 1.0,
        x_max: 2.5,
        phi_min: 0.0,
        phi_max: 100.0,
    };

    fn fitted(n_points: usize, params: Vec<f64>, chi2_dof: f64) -> Attempt {
        Attempt::single(LmFit {
            n_points,
            n_free: 2,
            outcome: Ok(LmSolution {
                params,
                errors: vec![0.1, 0.1],
                covariance: vec![0.01, 0.0, 0.0, 0.01],
                chi2: chi2_dof,
                chi2_dof,
                condition: 1.0,
                evaluations: 1,
                status: FitStatus::Converged { reason: "ftol" },
            }),
        })
    }

    #[test]
    fn a_fixed_point_converges() {
        let sc = self_consistent(&Toy, &points(), &WINDOW, &[50.0, 1.0], 10, |sub, st, _| {
            fitted(sub.len(), st.to_vec(), 1.0)
        });
        assert_eq!(sc.selection, Selection::Converged { fits: 1 });
        assert_eq!(sc.selected, vec![48, 49, 50, 51, 52]);
    }

    #[test]
    fn a_two_cycle_is_detected_and_the_larger_member_chosen() {
        // 5 points (48..=52) → centre 50.5 → 6 points (48..=53) → centre 50 → …
        let sc = self_consistent(&Toy, &points(), &WINDOW, &[50.0, 1.0], 10, |sub, _, _| {
            let c = if sub.len() == 5 { 50.5 } else { 50.0 };
            fitted(sub.len(), vec![c, 1.0], 1.0)
        });
        assert_eq!(sc.selection, Selection::Cycle { len: 2 });
        assert_eq!(sc.selected.len(), 6);
        assert_eq!(sc.n_fits, 2);
        assert_eq!(sc.selection.label(), "cycle(2)");
        // Centres 50.5 and 50.0, errors 0.1 each: 0.5/√0.02 = 3.54σ apart.
        let d = sc.cycle_spread.expect("a cycle has a spread");
        assert!((d - 0.5 / 0.02_f64.sqrt()).abs() < 1e-12, "{d}");
    }

    #[test]
    fn equal_size_members_go_to_the_lower_chi2() {
        // 48..=52 ↔ 49..=53, both 5 points; the second has the lower χ²_dof.
        let sc = self_consistent(&Toy, &points(), &WINDOW, &[50.0, 1.0], 10, |sub, _, _| {
            let first = sub[0].phi;
            if first < 48.5 {
                fitted(5, vec![51.0, 1.0], 2.0)
            } else {
                fitted(5, vec![50.0, 1.0], 1.0)
            }
        });
        assert_eq!(sc.selection, Selection::Cycle { len: 2 });
        assert_eq!(sc.selected[0], 49);
        assert!(
            sc.attempt
                .fit
                .outcome
                .as_ref()
                .is_ok_and(|s| s.chi2_dof < 1.5)
        );
    }

    #[test]
    fn a_wandering_window_stops_at_max_fits() {
        let sc = self_consistent(&Toy, &points(), &WINDOW, &[10.0, 1.0], 10, |sub, st, _| {
            fitted(sub.len(), vec![st[0] + 3.0, 1.0], 1.0)
        });
        assert_eq!(sc.selection, Selection::MaxIter);
        assert_eq!(sc.n_fits, 10);
        assert!(!sc.selection.is_self_consistent());
    }

    fn too_few(n: usize) -> Attempt {
        Attempt::single(LmFit {
            n_points: n,
            n_free: 2,
            outcome: Err(FitFailure::TooFewPoints {
                n_points: n,
                n_free: 2,
            }),
        })
    }

    /// 4 points per parameter (8 for the toy's 2), no relaxation.
    const DAMP: Damping = Damping {
        min_points_per_param: 4.0,
        max_step_sigma: f64::INFINITY,
        relax_after: usize::MAX,
        halvings: 3,
    };

    /// Half-width h → scale 2.5/h: the toy window is |φ − 50| ≤ h.
    fn scale(h: f64) -> f64 {
        2.5 / h
    }

    /// 21 points (h = 10.2) → the fit says h = 2.2 (5 points, fewer than 8:
    /// its fit fails) unless it sees ≤ 15 points, then h = 5.5 (11 points,
    /// a fixed point). Undamped this diverges; damped, the quarter step
    /// (h = 5.34 → 11 points) lands on the fixed point.
    fn runaway(sub: &[DataPoint], _: &[f64], _: usize) -> Attempt {
        let n = sub.len();
        if n < 8 {
            too_few(n)
        } else if n >= 15 {
            fitted(n, vec![50.0, scale(2.2)], 1.0)
        } else {
            fitted(n, vec![50.0, scale(5.5)], 1.0)
        }
    }

    #[test]
    fn a_runaway_diverges_undamped_and_converges_damped() {
        let start = [50.0, scale(10.2)];
        let plain = self_consistent(&Toy, &points(), &WINDOW, &start, 10, runaway);
        assert_eq!(plain.selection, Selection::Diverged);
        let damped = self_consistent_damped(&Toy, &points(), &WINDOW, &start, 10, &DAMP, runaway);
        assert_eq!(damped.selection, Selection::Converged { fits: 2 });
        assert_eq!(damped.selected, (45..=55).collect::<Vec<usize>>());
        // NONE is the undamped loop, bit for bit.
        let none = self_consistent_damped(
            &Toy,
            &points(),
            &WINDOW,
            &start,
            10,
            &Damping::NONE,
            runaway,
        );
        assert_eq!(none, plain);
    }

    #[test]
    fn a_runaway_no_step_can_tame_is_reported_unstable() {
        // The fit always says h = 1.2 (3 points). From h = 10.2 the 1/8 step
        // gives h = 5.26 (11 points); from there even 1/8 gives h = 3.70
        // (7 points < 8): unstable, with the fit on the 11 points reported.
        let sc = self_consistent_damped(
            &Toy,
            &points(),
            &WINDOW,
            &[50.0, scale(10.2)],
            10,
            &DAMP,
            |sub, _, _| fitted(sub.len(), vec![50.0, scale(1.2)], 1.0),
        );
        assert_eq!(sc.selection, Selection::Unstable);
        assert_eq!(sc.selection.label(), "unstable");
        assert!(!sc.selection.is_self_consistent());
        assert_eq!(sc.n_fits, 2);
        assert_eq!(sc.selected.len(), 11);
        assert!(sc.attempt.fit.outcome.is_ok());
    }

    #[test]
    fn relaxation_crosses_a_boundary_a_half_step_never_would() {
        // The two-cycle of `a_two_cycle_is_detected_and_the_larger_member_chosen`
        // relaxed from the first fit: the half step (centre 50.25) selects
        // the same 5 points, so the full step is taken after the stall and
        // the cycle is still found rather than crept at forever.
        let relax = Damping {
            relax_after: 0,
            ..DAMP
        };
        let sc = self_consistent_damped(
            &Toy,
            &points(),
            &WINDOW,
            &[50.0, 1.0],
            10,
            &Damping {
                min_points_per_param: 0.0,
                ..relax
            },
            |sub, _, _| {
                let c = if sub.len() == 5 { 50.5 } else { 50.0 };
                fitted(sub.len(), vec![c, 1.0], 1.0)
            },
        );
        assert_eq!(sc.selection, Selection::Cycle { len: 2 });
        assert_eq!(sc.selected.len(), 6);
    }

    /// The toy with its scale s playing 1/zν, so the step test sees it.
    struct ToyInvZnu;
    impl ScalingModel for ToyInvZnu {
        fn name(&self) -> &'static str {
            "toy_inv_znu"
        }
        fn param_names(&self) -> &[&'static str] {
            &["c", "s"]
        }
        fn index(&self, r: Role) -> Option<usize> {
            (r == Role::InvZnu).then_some(1)
        }
        fn eval(&self, p: &[f64], phi: f64, gdot: f64, g: &mut [f64]) -> f64 {
            Toy.eval(p, phi, gdot, g)
        }
        fn scaling_x(&self, p: &[f64], phi: f64, gdot: f64) -> f64 {
            Toy.scaling_x(p, phi, gdot)
        }
    }

    #[test]
    fn a_step_of_many_sigma_in_inv_znu_is_damped() {
        // s: 1 → 2 with error 0.1 is a 10σ step. One halving (5σ) is not
        // enough: unstable. Three are: 1.125 (same set, a stall), then from
        // there 1.34 (2.2σ, points 49..=51), whose fit selects itself.
        let sigma = |halvings| Damping {
            min_points_per_param: 0.0,
            max_step_sigma: 3.0,
            relax_after: usize::MAX,
            halvings,
        };
        let run = |d: &Damping| {
            self_consistent_damped(
                &ToyInvZnu,
                &points(),
                &WINDOW,
                &[50.0, 1.0],
                10,
                d,
                |sub, _, _| fitted(sub.len(), vec![50.0, 2.0], 1.0),
            )
        };
        assert_eq!(run(&sigma(1)).selection, Selection::Unstable);
        let three = run(&sigma(3));
        assert_eq!(three.selection, Selection::Converged { fits: 2 });
        assert_eq!(three.selected, vec![49, 50, 51]);
        // Undamped, the same fixed point.
        let plain = run(&Damping::NONE);
        assert_eq!(plain.selected, three.selected);
    }

    #[test]
    fn a_shrinking_window_is_reported_as_diverged_with_the_last_numbers() {
        // Each fit triples the scale: 5 points, then 1 — too few for 2 parameters.
        let sc = self_consistent(&Toy, &points(), &WINDOW, &[50.0, 1.0], 10, |sub, st, _| {
            if sub.len() <= 2 {
                Attempt::single(LmFit {
                    n_points: sub.len(),
                    n_free: 2,
                    outcome: Err(FitFailure::TooFewPoints {
                        n_points: sub.len(),
                        n_free: 2,
                    }),
                })
            } else {
                fitted(sub.len(), vec![50.0, st[1] * 3.0], 1.0)
            }
        });
        assert_eq!(sc.selection, Selection::Diverged);
        assert_eq!(sc.selected.len(), 5);
        assert!(sc.attempt.fit.outcome.is_ok());
    }
}

/// Two nearly collinear columns t and t + e·t²: the equilibrated condition
/// number grows like 1/e², so e sweeps a fit through well conditioned,
/// ill-conditioned (reported with numbers, not converged) and singular
/// (reported with none).
#[test]
fn ill_conditioned_and_singular_fits_are_reported_as_such() {
    let t: Vec<f64> = (0..20).map(|k| 1.0 + 0.05 * f64::from(k)).collect();
    let err = vec![0.01; t.len()];
    let fit = |e: f64| {
        let y: Vec<f64> = t.iter().map(|x| 2.0 * x + e * x * x).collect();
        let model = |i: usize, p: &[f64], g: &mut [f64]| {
            g[0] = t[i];
            g[1] = t[i] + e * t[i] * t[i];
            p[0] * g[0] + p[1] * g[1]
        };
        weighted_lm(
            &model,
            &y,
            &err,
            &[0.5, 0.5],
            &[true, true],
            &LmSettings::default(),
        )
    };
    let good = fit(0.5);
    assert!(good.converged(), "{}", good.label());
    let ill = fit(1e-6);
    let s = ill
        .outcome
        .as_ref()
        .expect("ill-conditioned fits keep their numbers");
    assert!(
        matches!(s.status, FitStatus::IllConditioned { .. }),
        "{} cond {:.2e}",
        ill.label(),
        s.condition
    );
    assert!(!ill.converged());
    assert!(ill.label().starts_with("ill_conditioned"));
    let singular = fit(1e-9);
    assert!(
        matches!(singular.outcome, Err(FitFailure::Singular { .. })),
        "{}",
        singular.label()
    );
}

/// The damped corrected selection on the benchmark's data (default grid,
/// both observables, 64 windows). Measured on this data: 55 of 64 windows
/// self-consistent undamped (38 converged, 17 cycles; 6 diverged, 3
/// max_iter), 57 with `scan::CORRECTED_DAMPING`; the bound is the damped count,
/// so losing the damping (or its stall handling) fails it. Every outcome is
/// one of the documented labels, and a `converged` window's own estimates
/// select exactly the points it was fitted to.
#[test]
fn damped_corrected_selection_converges_on_more_default_windows() {
    let settings = ScanSettings::default();
    let (mut total, mut consistent) = (0, 0);
    for (obs, seed, scale) in [(Observable::P, 1u64, 1.0), (Observable::Sigma, 2, 0.1)] {
        let mut pts = bench_data(seed);
        for p in &mut pts {
            p.y *= scale;
            p.err *= scale;
        }
        let plain = scan_plain(&pts, obs, &settings);
        let rows = scan_corrected(&pts, obs, &plain, &settings);
        for (r, w) in rows.iter().zip(settings.windows()) {
            total += 1;
            let label = r.selection.label();
            assert!(
                ["converged", "max_iter", "diverged", "unstable"].contains(&label.as_str())
                    || label.starts_with("cycle("),
                "{label}"
            );
            if let Selection::Converged { .. } = r.selection {
                let s = r
                    .fit
                    .outcome
                    .as_ref()
                    .expect("converged selection has numbers");
                let own = jamming_analysis::fit::select::select(&Corrected, &s.params, &pts, &w);
                assert_eq!(own.len(), r.n_points(), "{} {}", w.gdot_max, w.x_max);
            }
            consistent += usize::from(r.selection.is_self_consistent());
        }
    }
    assert_eq!(total, 64);
    assert!(consistent >= 57, "{consistent}/64 self-consistent");
}

/// Agreement of one window's corrected fit with a reference: MINPACK's LM
/// (the same `levenberg-marquardt` port, called directly) from the known
/// truth with a 20× evaluation budget, on the points the window selects
/// under our converged parameters (or under the truth when we have none).
/// A reported fit must satisfy its own selection (issue 11, item 0), so the
/// reference counts only where it does: a reference fit whose own estimates
/// select other points is no answer to agree with.
enum Reference {
    /// Fewer than 4 points per parameter, or the reference did not converge.
    NotEligible,
    /// The reference converged, but its estimates select another set.
    NotSelfConsistent,
    /// Whether ours converged to the reference's minimum: φ_J, q, 1/zν, ω/z
    /// within 0.2 reference σ.
    Agrees(bool),
}

fn agrees_with_reference(pts: &[DataPoint], truth: &[f64], row: &FitRow, w: &Window) -> Reference {
    let own = row
        .fit
        .outcome
        .as_ref()
        .ok()
        .filter(|_| row.converged())
        .map(|s| s.params.clone());
    let sel =
        jamming_analysis::fit::select::select(&Corrected, own.as_deref().unwrap_or(truth), pts, w);
    if sel.len() < 4 * Corrected.n_params() {
        return Reference::NotEligible;
    }
    let sub: Vec<DataPoint> = sel.iter().map(|&i| pts[i]).collect();
    let lm = LmSettings {
        patience: 2000,
        ..LmSettings::default()
    };
    let free = vec![true; Corrected.n_params()];
    let reference = jamming_analysis::fit::scan::fit_points(&Corrected, &sub, truth, &free, &lm);
    let Some(r) = reference
        .outcome
        .as_ref()
        .ok()
        .filter(|_| reference.converged())
    else {
        return Reference::NotEligible;
    };
    if jamming_analysis::fit::select::select(&Corrected, &r.params, pts, w) != sel {
        return Reference::NotSelfConsistent;
    }
    let Some(ours) = own else {
        return Reference::Agrees(false);
    };
    Reference::Agrees((0..4).all(|k| (ours[k] - r.params[k]).abs() <= 0.2 * r.errors[k]))
}

/// (agreeing, eligible, disagreeing windows with their selection, eligible
/// windows whose reference is not self-consistent) of the corrected scan
/// over `seeds` on the paper's corrected grid (γ̇_max ≥ 5·10⁻⁶).
fn convergence_rate(seeds: &[u64]) -> (usize, usize, Vec<(String, Selection)>, usize) {
    let settings = ScanSettings {
        gdot_max: vec![1e-4, 5e-5, 2e-5, 1e-5, 5e-6],
        x_max: vec![0.2, 0.3, 0.4],
        ..ScanSettings::default()
    };
    let (mut agree, mut eligible, mut bad, mut inconsistent) = (0, 0, Vec::new(), 0);
    for &seed in seeds {
        let pts = synthetic(&Corrected, &CORR_TRUTH, seed);
        let plain = scan_plain(&pts, Observable::P, &settings);
        let rows = scan_corrected(&pts, Observable::P, &plain, &settings);
        for (row, w) in rows.iter().zip(settings.windows()) {
            let ok = match agrees_with_reference(&pts, &CORR_TRUTH, row, &w) {
                Reference::NotEligible => continue,
                Reference::NotSelfConsistent => {
                    inconsistent += 1;
                    continue;
                }
                Reference::Agrees(ok) => ok,
            };
            eligible += 1;
            agree += usize::from(ok);
            if !ok {
                bad.push((
                    format!(
                        "seed {seed} γ̇_max {} x_max {}: {} / {}",
                        w.gdot_max,
                        w.x_max,
                        row.status(),
                        row.selection.label()
                    ),
                    row.selection,
                ));
            }
        }
    }
    (agree, eligible, bad, inconsistent)
}

/// Measured on three synthetic sets (seeds 61–63, 1 % noise, p; 45 windows
/// with ≥ 4 points per parameter where the reference converges): 34 agreed
/// within 0.2σ before the continuation pass (`scan::scan_corrected_from`
/// restarts a window whose selection did not settle from its converged grid
/// neighbours), 35 with it. In each of the other 10 the reference fit
/// itself is not self-consistent (its estimates select 1 to 25 more points
/// than it was fitted to), while ours is a cycle or max_iter over sets
/// differing by a few edge points (a search of every set between a cycle's
/// members where they differ on ≤ 6 points, tried this round and not kept,
/// found no fixed point): those windows have no
/// self-consistent answer near the truth for either code, and ours says so
/// in its verdict. Two agreeing windows have a reference that flips an edge
/// point too. So of the 33 windows where the reference is a valid result,
/// ours is the same minimum in all 33: the rate asserted is 100 %. (Run in
/// its own select → fit loop from the truth, the reference finds in 2
/// windows a second fixed point ≥ 0.2σ from ours: the selection can have
/// several, and which one a loop reaches depends on its start.)
#[test]
fn corrected_fits_converge_where_a_reference_lm_converges() {
    let (agree, eligible, bad, inconsistent) = convergence_rate(&[61, 62, 63]);
    eprintln!(
        "corrected vs reference LM: {agree}/{eligible} agree; {inconsistent} references not self-consistent"
    );
    for (what, _) in &bad {
        eprintln!("  disagrees: {what}");
    }
    assert!(eligible >= 30, "only {eligible} eligible windows");
    assert!(
        inconsistent <= 12,
        "{inconsistent} references not self-consistent"
    );
    assert_eq!(agree, eligible, "{bad:#?}");
}

/// The benchmark's synthetic data (`benches/fits.rs`): corrected model at
/// [`CORR_TRUTH`], 1 % noise, splitmix64 seeded by `seed`.
fn bench_data(seed: u64) -> Vec<DataPoint> {
    let mut rng = Rng(seed);
    let mut g = vec![0.0; CORR_TRUTH.len()];
    let mut out = Vec::new();
    for &gdot in &GDOTS {
        for &phi in &phis() {
            if Corrected.scaling_x(&CORR_TRUTH, phi, gdot).abs() > 1.0 {
                continue;
            }
            let f = Corrected.eval(&CORR_TRUTH, phi, gdot, &mut g);
            let u1 = rng.uniform();
            let u2 = rng.uniform();
            let n = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
            out.push(DataPoint {
                phi,
                gdot,
                y: f * (1.0 + 0.01 * n),
                err: 0.01 * f,
            });
        }
    }
    out
}

/// Two windows that select the same points are one fit with one verdict,
/// counted once; windows with different points keep their own fits.
#[test]
fn windows_with_the_same_points_share_one_fit() {
    let pts = synthetic(&Plain, &PLAIN_TRUTH, 11);
    // γ̇_max 1e-5 (1 + 1e-9) and 1e-5: no point's γ̇ lies between them.
    let g = 1e-5 * (1.0 + 1e-9);
    let s = ScanSettings {
        gdot_max: vec![g, 1e-5],
        x_max: vec![0.3, 0.15],
        ..ScanSettings::default()
    };
    let rows = scan_plain(&pts, Observable::P, &s);
    assert_eq!(rows[0].selected, rows[2].selected);
    assert_ne!(rows[0].selected, rows[1].selected);
    assert_eq!(rows[0].same_points_as, None);
    assert_eq!(rows[1].same_points_as, None, "other points, own fit");
    assert_eq!(rows[2].same_points_as, Some((g, 0.3)));
    assert_eq!(rows[0].fit, rows[2].fit);
    assert_eq!(rows[0].verdict(), rows[2].verdict());
    // Each row still says which window it is.
    assert_eq!(rows[2].gdot_max.to_bits(), 1e-5f64.to_bits());
    assert!(rows[0].is_counted_result(), "{:?}", rows[0].verdict());
    assert!(!rows[2].is_counted_result());
    // The audit sees each shared set once.
    let st = audit(
        &rows,
        &AuditSettings {
            k_smallest: 8,
            ..AuditSettings::default()
        },
    );
    for r in st.iter().filter(|r| r.parameter == "q") {
        assert_eq!(r.n_windows, 1, "{}", r.sentence);
    }
}
