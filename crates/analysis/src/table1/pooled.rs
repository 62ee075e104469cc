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
    /// The standard deviation of the windows' sample variance s² from
    /// statistics alone, √Var₀[s²]: the yardstick of the significance rule
    /// (NaN where `expected_spread` is).
    pub spread_sd: f64,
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
            spread_sd: f64::NAN,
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
        spread_sd: f64::NAN,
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
            spread_sd: f64::NAN,
        });
    }
    let sw: f64 = good.iter().map(|w| w.get(p).err.powi(-2)).sum();
    let c: Vec<f64> = good.iter().map(|w| w.get(p).err.powi(-2) / sw).collect();
    let mean: f64 = good.iter().zip(&c).map(|(w, c)| c * w.get(p).value).sum();
    // Per state point, each window's response to its p and to its σ (a
    // window fits one observable: the other is 0).
    let m = good.len();
    let mut by_point: std::collections::BTreeMap<usize, Vec<[f64; 2]>> =
        std::collections::BTreeMap::new();
    for (j, w) in good.iter().enumerate() {
        let off = usize::from(w.observable != Observable::P);
        for r in w.responses.as_ref()? {
            by_point.entry(r.point).or_insert_with(|| vec![[0.0; 2]; m])[j][off] += r.d[k];
        }
    }
    // The windows' covariance from statistics alone, C = Σ over points of
    // uᵀ Σᵢ v with Σᵢ = [[1, ρ], [ρ, 1]] (the responses are standardised).
    let bilinear =
        |a: [f64; 2], b: [f64; 2]| a[0] * b[0] + a[1] * b[1] + rho * (a[0] * b[1] + a[1] * b[0]);
    let mut cov = vec![0.0; m * m];
    for d in by_point.values() {
        for i in 0..m {
            for j in 0..=i {
                let v = bilinear(d[i], d[j]);
                cov[i * m + j] += v;
                if i != j {
                    cov[j * m + i] += v;
                }
            }
        }
    }
    let var: f64 = (0..m)
        .flat_map(|i| (0..m).map(move |j| (i, j)))
        .map(|(i, j)| c[i] * c[j] * cov[i * m + j])
        .sum();
    let (sys, expected_spread, spread_sd) = if m > 1 {
        let mf = m as f64;
        let avg = good.iter().map(|w| w.get(p).value).sum::<f64>() / mf;
        let s2 = good
            .iter()
            .map(|w| (w.get(p).value - avg).powi(2))
            .sum::<f64>()
            / (mf - 1.0);
        let null = spread_null(&cov, m);
        (systematic(s2, null), null.mean.sqrt(), null.var.sqrt())
    } else {
        (f64::NAN, f64::NAN, f64::NAN)
    };
    Some(Combined {
        stat: est(mean, var.max(0.0).sqrt()),
        sys,
        expected_spread,
        spread_sd,
    })
}

/// How far above its statistical expectation the windows' sample variance
/// must lie, in standard deviations of that variance under statistics
/// alone, before the excess counts as a systematic error. A consistency
/// check that passes adds nothing (Barlow, "Systematic errors: facts and
/// fictions", hep-ex/0207026): without the threshold the excess
/// max(0, s² − E₀) is positive in half of all campaigns whose windows agree
/// exactly, and the closure test on the paper's design measured the
/// resulting over-coverage of 1/zν (0.83). Two standard deviations of this
/// skewed quadratic form pass about 95–97 % of agreeing campaigns.
pub const SYS_SIGNIFICANCE: f64 = 2.0;

/// Mean and variance of the windows' sample variance s² when their values
/// scatter by statistics alone, from their covariance `cov` (m × m, row
/// major): s² = yᵀAy/(m − 1) with A = I − 11ᵀ/m, so for Gaussian values
/// E₀[s²] = tr(AC)/(m − 1) and Var₀[s²] = 2 tr(ACAC)/(m − 1)².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpreadNull {
    /// E₀[s²].
    pub mean: f64,
    /// Var₀[s²].
    pub var: f64,
}

/// [`SpreadNull`] of a covariance matrix (needs m ≥ 2).
#[must_use]
pub fn spread_null(cov: &[f64], m: usize) -> SpreadNull {
    let mf = m as f64;
    let row_mean: Vec<f64> = (0..m)
        .map(|i| cov[i * m..(i + 1) * m].iter().sum::<f64>() / mf)
        .collect();
    let grand = row_mean.iter().sum::<f64>() / mf;
    // (AC A)ᵢⱼ = Cᵢⱼ − r̄ᵢ − r̄ⱼ + ḡ for a symmetric C; tr(ACAC) is the sum
    // of the squares of A C A (A is idempotent and symmetric).
    let centred = |i: usize, j: usize| cov[i * m + j] - row_mean[i] - row_mean[j] + grand;
    let trace: f64 = (0..m).map(|i| centred(i, i)).sum();
    let frob: f64 = (0..m)
        .flat_map(|i| (0..m).map(move |j| (i, j)))
        .map(|(i, j)| centred(i, j).powi(2))
        .sum();
    SpreadNull {
        mean: (trace / (mf - 1.0)).max(0.0),
        var: (2.0 * frob / (mf - 1.0).powi(2)).max(0.0),
    }
}

/// The systematic error from the windows' sample variance `s2`: √(s² − E₀)
/// where the excess is significant ([`SYS_SIGNIFICANCE`]), else 0.
#[must_use]
pub fn systematic(s2: f64, null: SpreadNull) -> f64 {
    let excess = s2 - null.mean;
    if excess > SYS_SIGNIFICANCE * null.var.sqrt() {
        excess.sqrt()
    } else {
        0.0
    }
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
