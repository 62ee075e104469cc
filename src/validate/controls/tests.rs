use super::super::RunMeans;
use super::*;
use crate::analysis::finite_size::chi2_quantile_95;

fn means(p: f64, s: f64, e: f64) -> RunMeans {
    RunMeans {
        p,
        p_blk: e * p,
        sigma: s,
        sigma_blk: e * s,
        mu: s / p,
        mu_blk: e * s / p,
    }
}

/// A straight line through exact points gives its own intercept and
/// the bias b·0.1/a; a wrong slope reads as a different bias.
#[test]
fn line_limit_and_bias_on_exact_data() {
    // y = 2 (1 + 0.5 Δt): bias at 0.1 is +5 %.
    let pts: Vec<(f64, f64, f64)> = [0.1, 0.05, 0.025]
        .iter()
        .map(|&dt| (dt, 2.0 * (1.0 + 0.5 * dt), 0.01))
        .collect();
    let f = dt_limit(&pts, 0.1).expect("fit");
    assert_eq!(f.model, DtModel::Line);
    // Exact data: round-off only (a few ulps of sums of order 1e5).
    assert!((f.limit - 2.0).abs() < 1e-10, "{}", f.limit);
    assert!((f.bias - 0.05).abs() < 1e-10, "{}", f.bias);
    assert!(f.line_chi2 < 1e-16);
    // χ² = 0: no scaling, exactly.
    assert_eq!(f.scale.to_bits(), 1.0f64.to_bits());
    // The bias error follows from errors 0.01 on y ≈ 2: of order 1 %.
    assert!(f.bias_err > 0.002 && f.bias_err < 0.05, "{}", f.bias_err);
    // Deliberately wrong: data with slope 1.0 are not a 5 % bias.
    let wrong: Vec<(f64, f64, f64)> = pts
        .iter()
        .map(|&(dt, _, e)| (dt, 2.0 * (1.0 + dt), e))
        .collect();
    let g = dt_limit(&wrong, 0.1).expect("fit");
    assert!((g.bias - 0.05).abs() > 0.04, "{}", g.bias);
}

/// Curved data: the line is rejected by its χ²; with four Δt the
/// curvature fit recovers the limit, with three it is flagged.
#[test]
fn curvature_where_the_line_fails() {
    let truth = |dt: f64| 1.0 + 2.0 * dt + 40.0 * dt * dt;
    let four: Vec<(f64, f64, f64)> = [0.1, 0.05, 0.025, 0.0125]
        .iter()
        .map(|&dt| (dt, truth(dt), 0.002))
        .collect();
    let f = dt_limit(&four, 0.1).expect("fit");
    assert_eq!(f.model, DtModel::Curved, "{f:?}");
    assert!(f.line_chi2 > chi2_quantile_95(2));
    // Exact quadratic data: LM converges to round-off.
    assert!((f.limit - 1.0).abs() < 1e-6, "{}", f.limit);
    assert!((f.bias - truth(0.1) + 1.0).abs() < 1e-6, "{}", f.bias);
    let three = &four[..3];
    let g = dt_limit(three, 0.1).expect("fit");
    assert_eq!(g.model, DtModel::LineRejected);
    // The line's intercept misses the true limit by far more than
    // its (scaled) error claims to cover... or its error is huge:
    // either way it is flagged, not trusted.
    assert!(g.limit < 0.99, "{}", g.limit);
}

/// χ²/dof > 1 scales the errors by its square root; a single point or
/// non-finite errors give no fit.
#[test]
fn scale_and_degenerate_inputs() {
    // Offsets (0.6, −1.2, 0.6)σ about y = 1 + Δt: χ² = 2.08 on 1 dof
    // (below the 95 % quantile 3.84): kept, errors scaled by √2.08.
    let e = 0.01;
    let pts = [
        (0.1, 1.1 + 0.6 * e, e),
        (0.05, 1.05 - 1.2 * e, e),
        (0.025, 1.025 + 0.6 * e, e),
    ];
    let f = dt_limit(&pts, 0.1).expect("fit");
    assert_eq!(f.model, DtModel::Line);
    assert!((f.line_chi2 - 2.0829).abs() < 1e-3, "{}", f.line_chi2);
    assert!(f.scale > 1.0);
    assert!(
        (f.scale - (f.line_chi2 / 1.0).sqrt()).abs() < 1e-12,
        "{f:?}"
    );
    assert!(dt_limit(&pts[..1], 0.1).is_none());
    assert!(dt_limit(&[(0.1, 1.0, f64::NAN), (0.05, 1.0, 0.1)], 0.1).is_none());
}

/// rel_diff: exact on exact inputs; the error adds relative errors in
/// quadrature. Deliberately wrong: an error that adds linearly is off.
#[test]
fn relative_difference() {
    let (d, e) = rel_diff((1.1, 0.011), (1.0, 0.01));
    assert!((d - 0.1).abs() < 1e-12);
    // 1.1 · √(0.01² + 0.01²) = 0.015556.
    assert!((e - 1.1 * 0.02f64.sqrt() * 0.1).abs() < 1e-12, "{e}");
    assert!((e - 1.1 * 0.02).abs() > 1e-3, "not linear addition");
}

#[test]
fn bias_matters_needs_both_conditions() {
    assert!(bias_matters(0.10, 0.03, 0.05));
    // Within 2σ of zero.
    assert!(!bias_matters(0.10, 0.06, 0.05));
    // Significant but below one run's own error.
    assert!(!bias_matters(0.03, 0.01, 0.05));
    assert!(bias_matters(-0.10, 0.03, 0.05), "sign does not matter");
}

#[test]
fn pearson_correlation() {
    let a = [1.0, 2.0, 3.0, 4.0];
    assert!((pearson(&a, &[2.0, 4.0, 6.0, 8.0]) - 1.0).abs() < 1e-12);
    assert!((pearson(&a, &[8.0, 6.0, 4.0, 2.0]) + 1.0).abs() < 1e-12);
    assert!(pearson(&a[..2], &[1.0, 2.0]).is_nan(), "two values");
    assert!(pearson(&a, &[1.0; 4]).is_nan(), "constant");
}

fn run(n: u64, phi: f64, dt: f64, seed: u64, m: RunMeans) -> Run {
    Run {
        n,
        phi,
        gdot: 1e-4,
        dt,
        seed,
        means: m,
        steady: true,
    }
}

/// Synthetic seeds on p = 1 + 2Δt (σ = 0.1 p): the pipeline from runs
/// to biases gives +20 % for p and σ and 0 for μ, scatter errors from
/// the seeds, and the size comparison finds a planted 10 % effect.
#[test]
fn runs_to_points_to_biases_and_sizes() {
    let mut runs = Vec::new();
    // Seed offsets with mean 0 and sample sd 0.01·√(5/4)… (symmetric).
    let off = [-0.02, -0.01, 0.0, 0.01, 0.02];
    for &dt in &[0.1, 0.05, 0.025] {
        for (i, o) in off.iter().enumerate() {
            let p = (1.0 + 2.0 * dt) * (1.0 + o);
            runs.push(run(512, 0.84, dt, i as u64 + 1, means(p, 0.1 * p, 0.005)));
        }
    }
    for (i, o) in off.iter().enumerate() {
        let p = 1.1 * (1.0 + 2.0 * 0.1) * (1.0 + o);
        runs.push(run(2048, 0.84, 0.1, i as u64 + 1, means(p, 0.1 * p, 0.005)));
    }
    let pts = points(&runs);
    assert_eq!(pts.len(), 4);
    let p01 = pts
        .iter()
        .find(|p| p.n == 512 && p.dt.to_bits() == 0.1f64.to_bits())
        .expect("point");
    assert_eq!(p01.seeds.len(), 5);
    // Mean of a symmetric offset set: exact up to round-off.
    assert!((p01.mean[0] - 1.2).abs() < 1e-12);
    // sd of the offsets: √(0.001/4) = 0.0158; error of the mean /√5.
    let want = 1.2 * (0.001f64 / 4.0).sqrt() / 5f64.sqrt();
    assert!((p01.err[0] - want).abs() < 1e-9, "{} vs {want}", p01.err[0]);
    // μ does not scatter: σ/p is the same for every seed.
    assert!(p01.err[2] < 1e-12);
    // Blocking: 0.005 relative per run, √Σe²/5 with Σ(1 + o)² = 5.001.
    let blk = 0.005 * 1.2 * 5.001f64.sqrt() / 5.0;
    assert!((p01.blocking[0] - blk).abs() < 1e-12, "{}", p01.blocking[0]);
    assert!((p01.corr[0] - 1.0).abs() < 1e-9, "p and σ move together");
    let b = biases(&pts);
    assert_eq!(b.len(), 3);
    let fp = b[0].fit.expect("fit p");
    assert!((fp.bias - 0.2).abs() < 1e-9, "{}", fp.bias);
    assert!((b[1].fit.expect("fit σ").bias - 0.2).abs() < 1e-9);
    // μ: constant data with zero scatter has no usable errors: no fit.
    assert!(b[2].fit.is_none() || b[2].fit.expect("μ").bias.abs() < 1e-9);
    let s = sizes(&pts);
    assert_eq!(s.len(), 3);
    assert!((s[0].diff.0 - 0.1).abs() < 1e-9, "{:?}", s[0].diff);
    assert_eq!(s[0].err_source, "seed scatter");
    // Two seeds are too few: the point is listed without an error and
    // takes no part in a fit.
    let two: Vec<Run> = runs.iter().copied().filter(|r| r.seed <= 2).collect();
    let pts2 = points(&two);
    assert!(pts2.iter().all(|p| p.err[0].is_nan()));
    assert!(biases(&pts2).is_empty());
    // One seed at N = 2048 against five at 512: compared with its
    // blocking error times the 512 points' scatter/blocking ratio (the
    // same 3.2 at every Δt here: the offsets scale with the mean).
    let one: Vec<Run> = runs
        .iter()
        .copied()
        .filter(|r| r.n == 512 || r.seed == 1)
        .collect();
    let s1 = sizes(&points(&one));
    assert_eq!(s1.len(), 3);
    assert_eq!(s1[0].err_source, "blocking x r");
    let p2048 = points(&one)
        .into_iter()
        .find(|p| p.n == 2048)
        .expect("2048");
    let m = p01;
    let r = m.ratio(0);
    assert!(r > 3.0, "{r}");
    let want = (p2048.mean[0] / m.mean[0])
        * ((r * p2048.blocking[0] / p2048.mean[0]).powi(2) + (m.fit_err(0) / m.mean[0]).powi(2))
            .sqrt();
    assert!(
        (s1[0].diff.1 - want).abs() < 1e-12 * want.max(1.0),
        "{:?} vs {want}",
        s1[0].diff
    );
}

/// Ratios pool per γ̇ and over all rates; √(mean r²) is not the mean
/// (deliberately wrong: the plain mean of 1 and 3 is 2, the rms √5).
#[test]
fn ratio_summary_pools_per_rate() {
    let pt = |gdot: f64, ratio: f64| Point {
        n: 512,
        phi: 0.84,
        gdot,
        dt: 0.1,
        seeds: vec![1, 2, 3],
        mean: [1.0; 3],
        err: [ratio * 0.01; 3],
        blocking: [0.01; 3],
        one_run_rel: [0.02; 3],
        corr: [f64::NAN; 3],
        steady: 3,
    };
    let pts = [pt(1e-3, 1.0), pt(1e-3, 3.0), pt(1e-4, 2.0)];
    let r = ratio_summary(&pts);
    assert_eq!(r.len(), 3, "two rates and all");
    assert_eq!(r[0].points, 2);
    // Ratios from err/blocking: round-off of one division each.
    assert!((r[0].mean[0] - 2.0).abs() < 1e-12);
    assert!((r[0].rms[0] - 5f64.sqrt()).abs() < 1e-12);
    assert!((r[0].rms[0] - r[0].mean[0]).abs() > 0.2);
    assert!((r[0].max[0] - 3.0).abs() < 1e-12);
    assert!(r[2].gdot.is_nan() && r[2].points == 3);
    assert!((r[2].mean[0] - 2.0).abs() < 1e-12);
    assert_eq!(ratio_table(&r).expect("table").n_rows(), 3);
    assert!(ratio_summary(&[]).is_empty());
}

/// Pooling: the weighted mean of +10 ± 2 % and 0 ± 2 % is +5 ± 1.41 %
/// with χ² = 12.5 on 1 dof (deliberately wrong: not the plain mean's
/// error 5 %).
#[test]
fn pooled_bias_is_the_weighted_mean() {
    let row = |phi: f64, bias: f64| BiasRow {
        n: 512,
        phi,
        gdot: 1e-4,
        q: 0,
        seeds: vec![(0.1, 3), (0.05, 3)],
        fit: Some(DtLimit {
            model: DtModel::Line,
            n_dt: 2,
            line_chi2: 0.0,
            line_dof: 0,
            scale: 1.0,
            limit: 1.0,
            limit_err: 0.01,
            bias,
            bias_err: 0.02,
            coef: [1.0, 0.0, 0.0],
        }),
        one_run_rel: 0.03,
        vs_smallest: (0.0, 0.0),
    };
    let p = pooled_bias(&[row(0.82, 0.10), row(0.84, 0.0)]);
    assert_eq!(p.len(), 1, "one rate, one quantity");
    let (g, q, m, e, chi2, dof) = p[0];
    assert!((g - 1e-4).abs() < 1e-18 && q == 0 && dof == 1);
    // Round-off of a few operations on numbers of order 1e3.
    assert!((m - 0.05).abs() < 1e-12, "{m}");
    assert!((e - 0.02 / 2f64.sqrt()).abs() < 1e-12, "{e}");
    assert!((e - 0.05).abs() > 0.03, "not the plain mean's error");
    assert!((chi2 - 12.5).abs() < 1e-9, "{chi2}");
    assert!(pooled_bias(&[row(0.82, 0.1)]).is_empty(), "one point");
}

/// fit_err is the larger of scatter and blocking, NaN below three
/// seeds (deliberately wrong: a scatter below blocking is not used).
#[test]
fn fit_error_is_the_larger_of_scatter_and_blocking() {
    let mut p = Point {
        n: 512,
        phi: 0.84,
        gdot: 1e-4,
        dt: 0.1,
        seeds: vec![1, 2, 3],
        mean: [1.0; 3],
        err: [0.005, 0.02, f64::NAN],
        blocking: [0.01; 3],
        one_run_rel: [0.02; 3],
        corr: [f64::NAN; 3],
        steady: 3,
    };
    assert_eq!(p.fit_err(0).to_bits(), 0.01f64.to_bits());
    assert_eq!(p.fit_err(1).to_bits(), 0.02f64.to_bits());
    assert!(p.fit_err(2).is_nan());
    assert!((p.fit_err(0) - p.err[0]).abs() > 1e-3, "not the scatter");
    p.err = [f64::NAN; 3];
    assert!(p.fit_err(0).is_nan());
}

/// The tables and the reading are built from the same rows (no panic
/// on empty inputs, NaN where nothing is known).
#[test]
fn tables_and_reading_on_empty_and_small_inputs() {
    assert_eq!(points_table(&[]).expect("t").n_rows(), 0);
    assert_eq!(bias_table(&[]).expect("t").n_rows(), 0);
    assert_eq!(size_table(&[]).expect("t").n_rows(), 0);
    let r = reading(&[], &[], &[]);
    assert!(r.contains("No state point"), "{r}");
    let f = figure(&[]);
    assert_eq!(f.panels.len(), 1);
}

/// The size figure: one panel per quantity, one series per (φ, N) at the
/// production Δt only, the difference in per cent with its error.
#[test]
fn size_figure_draws_the_production_dt_rows_in_per_cent() {
    let row = |phi: f64, gdot: f64, dt: f64, q: usize, diff: (f64, f64)| SizeRow {
        phi,
        gdot,
        dt,
        n: 2048,
        q,
        seeds: (5, 6),
        diff,
        one_run_rel: 0.2,
        err_source: "seed scatter",
    };
    let mut rows = Vec::new();
    for q in 0..3 {
        rows.push(row(0.838, 1e-5, 0.1, q, (-0.55, 0.06)));
        rows.push(row(0.838, 1e-4, 0.1, q, (-0.06, 0.03)));
        rows.push(row(0.86, 1e-4, 0.1, q, (0.0, 0.004)));
        // Another Δt: not the production one, left out.
        rows.push(row(0.838, 1e-4, 0.05, q, (9.0, 0.1)));
    }
    let f = size_figure(&rows);
    assert_eq!(f.name, "controls_size");
    assert_eq!(f.panels.len(), 3);
    for p in &f.panels {
        assert!(p.empty.is_none());
        assert_eq!(p.series.len(), 2, "φ = 0.838 and 0.86");
        let s = &p.series[0];
        assert!(s.label.contains("0.838"), "{}", s.label);
        // Sorted by γ̇; in per cent (−55 %, not −0.55).
        assert_eq!(s.points.len(), 2);
        assert!(s.points[0].x < s.points[1].x);
        assert!((s.points[0].y + 55.0).abs() < 1e-9, "{:?}", s.points[0]);
        assert!((s.points[0].yerr.expect("err") - 6.0).abs() < 1e-9);
        assert!(
            s.points.iter().all(|pt| pt.y < 50.0),
            "the Δt = 0.05 row drawn"
        );
    }
    let empty = size_figure(&[]);
    assert_eq!(empty.panels.len(), 3);
    assert!(empty.panels.iter().all(|p| p.empty.is_some()));
}
