use super::*;
use crate::fit::model::{Corrected, DataPoint, ScalingModel};
use crate::fit::select::{Window, select};

#[test]
fn window_responses_are_traced_only_to_the_fitted_set() {
    let m = Corrected;
    let theta = [
        0.84335, 0.38, 0.32, 0.35, -1.0, 2.0, -0.5, 0.1, 0.0, 0.3, 0.5, 0.0, 0.0,
    ];
    let mut g = vec![0.0; m.n_params()];
    let mut pts = Vec::new();
    for i in 0..9 {
        let phi = 0.836 + 0.002 * f64::from(i);
        for (j, gdot) in [1e-4, 4e-5, 1e-5, 4e-6, 1e-6].into_iter().enumerate() {
            let y = m.eval(&theta, phi, gdot, &mut g);
            // Deterministic 1 % scatter so that χ² is not zero.
            let wiggle = 0.01 * (f64::from(i) * 1.3 + j as f64 * 0.7).sin();
            pts.push(DataPoint {
                phi,
                gdot,
                y: y * (1.0 + wiggle),
                err: 0.01 * y,
            });
        }
    }
    let index: Vec<usize> = (100..100 + pts.len()).collect();
    // γ̇ ≤ 4e-5 and |x| ≤ 0.3: a subset of the 36 points at those rates.
    let window = Window {
        gdot_max: 4e-5,
        x_max: 0.3,
        phi_min: 0.83,
        phi_max: 0.86,
    };
    let chi2_of = |set: &[usize]| -> f64 {
        let mut g = vec![0.0; m.n_params()];
        set.iter()
            .map(|&i| {
                let p = pts[i];
                ((p.y - m.eval(&theta, p.phi, p.gdot, &mut g)) / p.err).powi(2)
            })
            .sum()
    };
    let inside = select(&m, &theta, &pts, &window);
    let n = inside.len();
    assert!(n > 14 && n < 36, "{n} points inside");
    let t = window_responses(&theta, &pts, &index, &window, (n, chi2_of(&inside)), 2.0)
        .expect("responses");
    assert!(t.exact);
    assert_eq!(t.responses.len(), n);
    // Traced to the shared state-point indices, not positions.
    assert!(t.responses.iter().all(|x| x.point >= 100));
    let chosen: Vec<DataPoint> = inside.iter().map(|&i| pts[i]).collect();
    let f = crate::forecast::fisher::fisher(&m, &theta, &chosen).expect("fisher");
    let var: f64 = t.responses.iter().map(|x| x.d[0] * x.d[0]).sum();
    // Scale 2: the variance is 4·(JᵀWJ)⁻¹₀₀; 1e-9 relative is rounding.
    assert!((var / (4.0 * f.cov(0, 0)) - 1.0).abs() < 1e-9, "{var}");
    // A cycle member fitted one edge point more: the nearest point
    // outside the cut completes the set exactly.
    let wide = Window {
        x_max: f64::INFINITY,
        ..window
    };
    let edge = select(&m, &theta, &pts, &wide)
        .into_iter()
        .filter(|i| !inside.contains(i))
        .min_by(|&a, &b| {
            let x = |i: usize| m.scaling_x(&theta, pts[i].phi, pts[i].gdot).abs();
            x(a).total_cmp(&x(b))
        })
        .expect("a point outside");
    let mut plus = inside.clone();
    plus.push(edge);
    let t = window_responses(&theta, &pts, &index, &window, (n + 1, chi2_of(&plus)), 1.0)
        .expect("responses");
    assert!(t.exact);
    assert!(t.responses.iter().any(|r| r.point == index[edge]));
    // Deliberately wrong: a χ² off by 10⁻⁶ relative is not the set.
    let off = window_responses(
        &theta,
        &pts,
        &index,
        &window,
        (n, chi2_of(&inside) * (1.0 + 1e-6)),
        1.0,
    )
    .expect("responses");
    assert!(!off.exact);
}

#[test]
fn widening_multiplies_the_total_error_only() {
    let mut r = missing_paper_row();
    r.values[Param::Q as usize] = Estimate {
        value: 0.4,
        err: 0.03,
    };
    r.sys[Param::Q as usize] = 0.04;
    // hypot(0.03, 0.04) = 0.05 exactly in decimal; 1e-15 is rounding.
    assert!((r.total(Param::Q).err - 0.05).abs() < 1e-15);
    let mut f = NO_WIDEN;
    f[Param::Q as usize] = 1.5;
    let w = r.widened(f);
    assert!((w.total(Param::Q).err - 0.075).abs() < 1e-15);
    // The statistical and systematic parts stay what they were, and the
    // report says the total was widened.
    assert_eq!(w.get(Param::Q).err.to_bits(), 0.03f64.to_bits());
    assert!(to_markdown(&[w]).contains("q ×1.50"));
    assert!(!to_markdown(&[missing_paper_row()]).contains("widened"));
}

#[test]
fn stat_and_sys_are_both_printed_at_the_smaller_errors_digits() {
    let e = Estimate {
        value: 0.843_21,
        err: 0.000_4,
    };
    assert_eq!(format_stat_sys(e, 0.002), "0.8432 ± 0.0004 ± 0.0020 (sys)");
    // No systematic estimate: the plain form.
    assert_eq!(format_stat_sys(e, f64::NAN), format_estimate(e));
    assert_ne!(format_stat_sys(e, 0.002), format_estimate(e));
}
