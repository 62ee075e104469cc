//! Windows pooled into one value: the weighted mean, its statistical error
//! from the windows' responses to the points they share, and the
//! systematic error beyond what statistics alone gives (the module rule).

use crate::average::Observable;
use crate::fit::influence::quantity_responses;
use crate::fit::model::{Corrected, DataPoint, ScalingModel};
use crate::fit::row::Estimate;
use crate::fit::select::{Window, select};
use crate::forecast::fisher::FisherFailure;

use super::{NONE, Param, PointResponse, WindowFit, est};

/// Windows combined: the weighted mean, its statistical error and its
/// systematic one (module rule).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Combined {
    /// Weighted mean and its statistical error.
    pub stat: Estimate,
    /// Systematic error (NaN for one window).
    pub sys: f64,
    /// The standard deviation the windows' values would show from
    /// statistics alone, √E₀[s²] (NaN for one window, or without the
    /// windows' responses).
    pub expected_spread: f64,
}

/// Combines windows whose responses to their points are not known: the
/// weighted mean, the median single-window error (windows sharing points
/// must not shrink it) and the raw standard deviation of the values.
#[must_use]
pub fn combine(values: &[Estimate]) -> Combined {
    let good: Vec<Estimate> = values
        .iter()
        .copied()
        .filter(|e| e.value.is_finite() && e.err.is_finite() && e.err > 0.0)
        .collect();
    if good.is_empty() {
        return Combined {
            stat: NONE,
            sys: f64::NAN,
            expected_spread: f64::NAN,
        };
    }
    let sw: f64 = good.iter().map(|e| e.err.powi(-2)).sum();
    let mean = good.iter().map(|e| e.value * e.err.powi(-2)).sum::<f64>() / sw;
    let mut errs: Vec<f64> = good.iter().map(|e| e.err).collect();
    errs.sort_by(f64::total_cmp);
    let m = errs.len();
    let median = if m % 2 == 1 {
        errs[m / 2]
    } else {
        0.5 * (errs[m / 2 - 1] + errs[m / 2])
    };
    let sys = if m > 1 {
        let mf = m as f64;
        let avg = good.iter().map(|e| e.value).sum::<f64>() / mf;
        (good.iter().map(|e| (e.value - avg).powi(2)).sum::<f64>() / (mf - 1.0)).sqrt()
    } else {
        f64::NAN
    };
    Combined {
        stat: est(mean, median),
        sys,
        expected_spread: f64::NAN,
    }
}

/// Combines windows by the module rule from their responses to the points
/// they share: the weighted mean, its standard error, and the spread beyond
/// the one statistics alone gives. `rho` is the correlation of a state
/// point's p and σ errors. `None` when a window with a value lacks its
/// responses.
#[must_use]
pub fn combine_correlated(windows: &[&WindowFit], p: Param, rho: f64) -> Option<Combined> {
    let k = p as usize;
    let good: Vec<&WindowFit> = windows
        .iter()
        .copied()
        .filter(|w| {
            let e = w.get(p);
            e.value.is_finite() && e.err.is_finite() && e.err > 0.0
        })
        .collect();
    if good.is_empty() {
        return Some(Combined {
            stat: NONE,
            sys: f64::NAN,
            expected_spread: f64::NAN,
        });
    }
    let sw: f64 = good.iter().map(|w| w.get(p).err.powi(-2)).sum();
    let c: Vec<f64> = good.iter().map(|w| w.get(p).err.powi(-2) / sw).collect();
    let mean: f64 = good.iter().zip(&c).map(|(w, c)| c * w.get(p).value).sum();
    // Per state point: the weighted (mean's) and unweighted (sum's)
    // responses, p and σ apart; tr C from each window's own responses.
    let mut by_point: std::collections::BTreeMap<usize, [f64; 4]> =
        std::collections::BTreeMap::new();
    let mut trace = 0.0;
    for (w, cw) in good.iter().zip(&c) {
        let off = usize::from(w.observable != Observable::P);
        for r in w.responses.as_ref()? {
            let d = r.d[k];
            let acc = by_point.entry(r.point).or_insert([0.0; 4]);
            acc[off] += cw * d;
            acc[2 + off] += d;
            trace += d * d;
        }
    }
    // Σ over points of uᵀ Σᵢ u with Σᵢ = [[1, ρ], [ρ, 1]] (standardised).
    let quad = |a: f64, b: f64| a * a + b * b + 2.0 * rho * a * b;
    let var: f64 = by_point.values().map(|v| quad(v[0], v[1])).sum();
    let m = good.len();
    let (sys, expected_spread) = if m > 1 {
        let mf = m as f64;
        let avg = good.iter().map(|w| w.get(p).value).sum::<f64>() / mf;
        let s2 = good
            .iter()
            .map(|w| (w.get(p).value - avg).powi(2))
            .sum::<f64>()
            / (mf - 1.0);
        let one_c_one: f64 = by_point.values().map(|v| quad(v[2], v[3])).sum();
        let expected = ((trace - one_c_one / mf) / (mf - 1.0)).max(0.0);
        ((s2 - expected).max(0.0).sqrt(), expected.sqrt())
    } else {
        (f64::NAN, f64::NAN)
    };
    Some(Combined {
        stat: est(mean, var.max(0.0).sqrt()),
        sys,
        expected_spread,
    })
}

/// A window's responses, and whether they are those of the very set the
/// fit used.
#[derive(Debug, Clone, PartialEq)]
pub struct Traced {
    /// One per point of the set.
    pub responses: Vec<PointResponse>,
    /// The set's χ² under the fitted parameters is the fit's: the set is
    /// the fitted one. `false`: the `n_points` points of smallest |x| are
    /// not it either (a cycle member's set that no |x| cut under its own
    /// parameters gives), and the responses are those of that nearest set.
    pub exact: bool,
}

/// Relative agreement of a recomputed χ² with the fit's on the same
/// points: the same sum in another order, ~n·ε ≈ 10⁻¹³ apart, while one
/// point more or less moves it by about 1/n.
const CHI2_SAME_SET: f64 = 1e-9;

/// The responses ([`PointResponse`]) of a corrected window with fitted
/// parameters `theta` (the [`Corrected`] vector) to its points, each times
/// `err_scale`. `points` are one observable's, in the fits' canonical
/// order, `index[i]` the state point of `points[i]`; `fitted` the fit's
/// point count and χ².
///
/// The set: of the points inside the window's φ and γ̇ range, the
/// `n_points` of smallest |x| under `theta`. For a converged selection
/// that is the |x| ≤ x_max set itself; a selection that ended in a cycle
/// reports the member fitted on the set the *previous* member's
/// parameters selected, which under its own parameters is that cut plus
/// or minus the points nearest the edge. The χ² on the set says whether
/// it is the fitted one ([`Traced::exact`]).
///
/// # Errors
/// Too few points or JᵀWJ singular.
pub fn window_responses(
    theta: &[f64],
    points: &[DataPoint],
    index: &[usize],
    window: &Window,
    fitted: (usize, f64),
    err_scale: f64,
) -> Result<Traced, FisherFailure> {
    let (n_points, chi2) = fitted;
    let model = Corrected;
    let wide = Window {
        x_max: f64::INFINITY,
        ..*window
    };
    let mut by_x: Vec<(f64, usize)> = select(&model, theta, points, &wide)
        .into_iter()
        .map(|i| {
            (
                model.scaling_x(theta, points[i].phi, points[i].gdot).abs(),
                i,
            )
        })
        .collect();
    // Ties in |x| broken by the canonical order, so the set is unique.
    by_x.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut sel: Vec<usize> = by_x.iter().take(n_points).map(|&(_, i)| i).collect();
    sel.sort_unstable();
    let pts: Vec<DataPoint> = sel.iter().map(|&i| points[i]).collect();
    let mut grad = vec![0.0; model.n_params()];
    let found: f64 = pts
        .iter()
        .map(|p| ((p.y - model.eval(theta, p.phi, p.gdot, &mut grad)) / p.err).powi(2))
        .sum();
    // Written so that NaN is not exact.
    let exact = sel.len() == n_points && (found - chi2).abs() <= CHI2_SAME_SET * chi2.abs();
    let r = quantity_responses(&model, theta, &pts)?;
    Ok(Traced {
        responses: sel
            .iter()
            .zip(r)
            .map(|(&i, d)| PointResponse {
                point: index[i],
                d: d.map(|v| v * err_scale),
            })
            .collect(),
        exact,
    })
}
