//! The forecast itself: per planned point its predicted errors, per fit
//! window the Fisher errors of the plain and corrected fits with a refit
//! check, and the plain fit's drift on corrected data.

use crate::analysis::average::Observable;
use crate::analysis::fit::influence::quantity_responses;
use crate::analysis::fit::model::{Corrected, DataPoint, Plain, Role, ScalingModel};
use crate::analysis::forecast::fisher::{fisher, quantities, quantity_errors, window_points};
use crate::analysis::forecast::refit::{self, RefitCheck};
use crate::analysis::forecast::{ForecastWindow, QUANTITIES};
use crate::analysis::table1::PointResponse;

use super::*;

/// Predicted errors at one planned point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointForecast {
    /// The point.
    pub planned: Planned,
    /// x at the reference exponents.
    pub x: f64,
    /// Reference value of p (corrected model); none where the reference
    /// shapes do not reach (`no_reference`).
    pub p: Option<f64>,
    /// Predicted relative error of p as the averages stage will state it
    /// (blocking times the calibration's stated/blocking factor for the
    /// point's seed count).
    pub p_rel: f64,
    /// Predicted relative blocking error of p alone.
    pub p_blocking_rel: f64,
    /// Uncertainty of ln(p_rel).
    pub p_ln_sd: f64,
    /// Reference value of σ (none where `no_reference`).
    pub sigma: Option<f64>,
    /// Predicted relative error of σ as stated (see `p_rel`).
    pub sigma_rel: f64,
    /// Predicted relative blocking error of σ alone.
    pub sigma_blocking_rel: f64,
    /// Uncertainty of ln(sigma_rel).
    pub sigma_ln_sd: f64,
    /// Outside the calibrated (x, γ̇, N) range.
    pub extrapolated: bool,
    /// |x| beyond the reference shapes' fitted range ([`REFERENCE_X_MAX`]):
    /// no reference value of p and σ (NaN in the table). The shapes' exponent polynomials are
    /// fitted at |x| ≤ 1 only and diverge beyond it (at φ = 0.80, γ̇ = 1e-5,
    /// x = −1.73, the correction term alone gave p = 2.9 where the run
    /// measured 7.6e-9), so an absolute error there would be invented.
    pub no_reference: bool,
}

/// The forecast of one window for one model and observable.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowForecast {
    /// `plain` or `corrected`.
    pub model: &'static str,
    /// Observable.
    pub observable: Observable,
    /// The window.
    pub window: ForecastWindow,
    /// Planned points it selects at the reference (at the fits' N).
    pub n_points: usize,
    /// Of those, how many the fits are expected to keep: `n_points` times
    /// the fraction of the calibration's runs that passed the steady-state
    /// check (the fits leave unsteady runs out; the errors here are those
    /// of all `n_points`, ×√(n_points/expected) for the expected subset).
    pub expected_fit_points: f64,
    /// Predicted errors, [`QUANTITIES`] order (`None`: not in this model,
    /// or no forecast).
    pub errors: Vec<Option<f64>>,
    /// Condition number of JᵀWJ.
    pub condition: f64,
    /// How nonlinear the fit is over its one-σ region: the largest Fisher
    /// error of an exponent (q, 1/zν, ω/z) times ln(γ̇_max/γ̇_min) of the
    /// window's points — the change of ln γ̇^{exponent} across the window
    /// when the exponent moves by one σ — or, if larger, the shift of x at
    /// the smallest γ̇ by one σ of φ_J, σ(φ_J)·γ̇_min^{−1/zν}, relative to
    /// the window's x_max. Well below 1 the model is linear
    /// over the errors and (JᵀWJ)⁻¹ is the fit's covariance; near or above
    /// ~½ the refit scatter departs from it (skewed, long-tailed ω/z and
    /// b₀…), and the refit check, not the Fisher error, is the forecast.
    pub nonlinearity: f64,
    /// Why there is no forecast, if none.
    pub failure: Option<String>,
    /// Synthetic-refit check, if made.
    pub check: Option<RefitCheck>,
    /// How each quantity responds to each selected point at the reference
    /// (σᵢ ∂θ/∂yᵢ, the state point by its index among the fits' planned
    /// points): what Table I's pooled error is computed from. `None` where
    /// there is no forecast.
    pub responses: Option<Vec<PointResponse>>,
}

/// What the plain fit of one window converges to when the truth is the
/// corrected reference (no noise): its expected drift with γ̇_max.
#[derive(Debug, Clone, PartialEq)]
pub struct DriftForecast {
    /// Observable.
    pub observable: Observable,
    /// The window.
    pub window: ForecastWindow,
    /// Points.
    pub n_points: usize,
    /// Expected plain estimates of φ_J, q, 1/zν, β, y (`None`: fit failed).
    pub expected: Vec<Option<f64>>,
    /// Their forecast errors (plain Fisher at the expected estimate).
    pub errors: Vec<Option<f64>>,
    /// Expected χ²_dof of the plain fit: 1 + misfit/dof.
    pub chi2_dof: f64,
}

/// A whole forecast.
#[derive(Debug, Clone, PartialEq)]
pub struct Forecast {
    /// The variant.
    pub variant: Variant,
    /// Core-hours of the whole campaign at the throughput given.
    pub core_hours: f64,
    /// Per planned point.
    pub points: Vec<PointForecast>,
    /// Per (model, observable, window).
    pub windows: Vec<WindowForecast>,
    /// Plain-fit drift per (observable, window).
    pub drift: Vec<DriftForecast>,
}

/// Options of one forecast.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Refit draws per window (0 = no check).
    pub draws: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// Particle-steps per core-second.
    pub throughput: f64,
    /// Refit-check every window; otherwise only the two ends of the grid
    /// (largest x_max at the largest and at the smallest γ̇_max), which
    /// keeps the laptop forecast under a second.
    pub check_all: bool,
    /// The N the fit windows take points of ([`fit_n`]); 0: the main N of
    /// the planned points.
    pub fit_n: u64,
}

impl Calibration {
    /// Fraction of the calibration's runs that passed the steady-state
    /// check: what a planned point's chance of entering the fits is taken
    /// to be (the laptop campaign: 106 of 118).
    #[must_use]
    pub fn steady_fraction(&self) -> f64 {
        if self.runs == 0 {
            return 1.0;
        }
        #[allow(clippy::cast_precision_loss)]
        let f = 1.0 - self.excluded.not_steady as f64 / self.runs as f64;
        f
    }
}

pub(super) fn point_forecasts(cal: &Calibration, planned: &[Planned]) -> Vec<PointForecast> {
    let model = cal.noise();
    let e = cal.exponents();
    let mut g = vec![0.0; Corrected.n_params()];
    planned
        .iter()
        .map(|pl| {
            let pp = model.predict(Observable::P, pl.phi, pl.gdot, pl.n, pl.strain_kept);
            let ps = model.predict(Observable::Sigma, pl.phi, pl.gdot, pl.n, pl.strain_kept);
            let x = e.x(pl.phi, pl.gdot);
            let no_reference = x.is_nan() || x.abs() > REFERENCE_X_MAX;
            let mut reference = |theta: &[f64]| {
                (!no_reference).then(|| Corrected.eval(theta, pl.phi, pl.gdot, &mut g))
            };
            PointForecast {
                planned: *pl,
                x,
                p: reference(&cal.shape_p.corrected),
                p_rel: pp.rel * cal.stated.factor(pl.runs, false),
                p_blocking_rel: pp.rel,
                p_ln_sd: pp.ln_sd,
                sigma: reference(&cal.shape_sigma.corrected),
                sigma_rel: ps.rel * cal.stated.factor(pl.runs, true),
                sigma_blocking_rel: ps.rel,
                sigma_ln_sd: ps.ln_sd,
                extrapolated: pp.extrapolated || ps.extrapolated,
                no_reference,
            }
        })
        .collect()
}

/// Data points of a model at its reference: value f(θ), error rel·f(θ).
pub(super) fn model_points<M: ScalingModel>(
    m: &M,
    theta: &[f64],
    pts: &[PointForecast],
    obs: Observable,
) -> Vec<DataPoint> {
    let mut g = vec![0.0; m.n_params()];
    let mut out: Vec<DataPoint> = pts
        .iter()
        .map(|p| {
            let y = m.eval(theta, p.planned.phi, p.planned.gdot, &mut g);
            let rel = match obs {
                Observable::P => p.p_rel,
                Observable::Sigma => p.sigma_rel,
            };
            DataPoint {
                phi: p.planned.phi,
                gdot: p.planned.gdot,
                y,
                err: rel * y,
            }
        })
        .filter(|d| d.y.is_finite() && d.err.is_finite() && d.err > 0.0)
        .collect();
    crate::analysis::fit::model::sort_canonical(&mut out);
    out
}

#[allow(clippy::too_many_arguments)]
pub(super) fn window_forecast<M: ScalingModel>(
    m: &M,
    theta: &[f64],
    all: &[DataPoint],
    obs: Observable,
    w: &ForecastWindow,
    draws: usize,
    seed: u64,
    keep: f64,
    ids: &PointIds,
) -> WindowForecast {
    let sel = window_points(m, theta, all, w);
    #[allow(clippy::cast_precision_loss)]
    let expected_fit_points = keep * sel.len() as f64;
    let base = WindowForecast {
        model: m.name(),
        observable: obs,
        window: *w,
        n_points: sel.len(),
        expected_fit_points,
        errors: vec![None; QUANTITIES.len()],
        condition: f64::NAN,
        nonlinearity: f64::NAN,
        failure: None,
        check: None,
        responses: None,
    };
    let (g_lo, g_hi) = sel.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), p| {
        (lo.min(p.gdot), hi.max(p.gdot))
    });
    match fisher(m, theta, &sel) {
        Ok(f) => {
            let errors = quantity_errors(m, theta, &f);
            // q, 1/zν, ω/z: the exponents, in the model as γ̇^q, γ̇^{−1/zν}
            // (inside x) and γ̇^{ω/z}; φ_J shifts x by σ·γ̇^{−1/zν}, most at
            // the smallest γ̇, against the window's x extent.
            let worst = [1usize, 2, 5]
                .iter()
                .filter_map(|&k| errors[k])
                .fold(0.0f64, f64::max);
            let inv_znu = m.index(Role::InvZnu).map_or(f64::NAN, |i| theta[i]);
            let shift = errors[0].unwrap_or(f64::NAN) * (-inv_znu * g_lo.ln()).exp() / w.x_max;
            // Only a model with every quantity has them all (the plain form
            // has no ω/z: NaN, which would also make two equal forecasts
            // compare unequal).
            let responses = quantity_responses(m, theta, &sel)
                .ok()
                .filter(|r| r.iter().all(|d| d.iter().all(|v| v.is_finite())))
                .map(|r| {
                    sel.iter()
                        .zip(r)
                        .map(|(p, d)| PointResponse {
                            point: ids.of(p),
                            d,
                        })
                        .collect()
                });
            WindowForecast {
                nonlinearity: (worst * (g_hi / g_lo).ln()).max(shift),
                errors,
                responses,
                condition: f.condition,
                check: (draws > 0).then(|| refit::check(m, theta, &sel, &f, draws, seed)),
                ..base
            }
        }
        Err(e) => WindowForecast {
            failure: Some(e.to_string()),
            ..base
        },
    }
}

/// The fits' planned state points by (φ, γ̇), numbered so that a p and a σ
/// window selecting the same state point name it alike (Table I's pooled
/// error correlates their responses there).
pub(super) struct PointIds(std::collections::BTreeMap<(u64, u64), usize>);

impl PointIds {
    fn new(points: &[PointForecast]) -> Self {
        let mut m = std::collections::BTreeMap::new();
        for p in points {
            let n = m.len();
            m.entry((p.planned.phi.to_bits(), p.planned.gdot.to_bits()))
                .or_insert(n);
        }
        PointIds(m)
    }

    fn of(&self, p: &DataPoint) -> usize {
        // Every selected point is one of the planned points the map was
        // built from (the windows select from `model_points` of them), so
        // the fallback, an index no planned point has, is never taken.
        self.0
            .get(&(p.phi.to_bits(), p.gdot.to_bits()))
            .copied()
            .unwrap_or(usize::MAX)
    }
}

/// The forecast of `planned` (from [`planned`]) over `windows`.
#[must_use]
pub fn forecast(
    cal: &Calibration,
    variant: &Variant,
    planned: &[Planned],
    windows: &[ForecastWindow],
    opts: &Options,
) -> Forecast {
    use rayon::prelude::*;
    let points = point_forecasts(cal, planned);
    let n_fit = if opts.fit_n > 0 {
        opts.fit_n
    } else {
        planned_main_n(planned)
    };
    let fit_points: Vec<PointForecast> = points
        .iter()
        .filter(|p| p.planned.n == n_fit)
        .copied()
        .collect();
    let keep = cal.steady_fraction();
    let ids = PointIds::new(&fit_points);
    let mut jobs = Vec::new();
    for obs in Observable::ALL {
        for (wi, w) in windows.iter().enumerate() {
            for corrected in [false, true] {
                jobs.push((obs, wi, *w, corrected));
            }
        }
    }
    let per_obs: Vec<(Observable, Vec<DataPoint>, Vec<DataPoint>)> = Observable::ALL
        .iter()
        .map(|&obs| {
            let s = cal.shape(obs);
            (
                obs,
                model_points(&Plain, &s.plain, &fit_points, obs),
                model_points(&Corrected, &s.corrected, &fit_points, obs),
            )
        })
        .collect();
    let find = |obs: Observable| {
        per_obs
            .iter()
            .find(|(o, _, _)| *o == obs)
            .map(|(_, p, c)| (p, c))
    };
    let x_top = windows
        .iter()
        .map(|w| w.x_max)
        .fold(f64::NEG_INFINITY, f64::max);
    let g_hi = windows
        .iter()
        .map(|w| w.gdot_max)
        .fold(f64::NEG_INFINITY, f64::max);
    let g_lo = windows
        .iter()
        .map(|w| w.gdot_max)
        .fold(f64::INFINITY, f64::min);
    let checked = |w: &ForecastWindow| {
        opts.check_all
            || (w.x_max.to_bits() == x_top.to_bits()
                && (w.gdot_max.to_bits() == g_hi.to_bits()
                    || w.gdot_max.to_bits() == g_lo.to_bits()))
    };
    let windows_out: Vec<WindowForecast> = jobs
        .par_iter()
        .filter_map(|&(obs, wi, w, corrected)| {
            let (pp, cp) = find(obs)?;
            let s = cal.shape(obs);
            let draws = if checked(&w) { opts.draws } else { 0 };
            // One seed per (observable, window, model): reproducible and
            // independent of the thread count.
            let seed = opts
                .seed
                .wrapping_add(1_000_000 * u64::from(obs == Observable::Sigma))
                .wrapping_add(10_000 * wi as u64)
                .wrapping_add(u64::from(corrected) * 5_000);
            Some(if corrected {
                window_forecast(
                    &Corrected,
                    &s.corrected,
                    cp,
                    obs,
                    &w,
                    draws,
                    seed,
                    keep,
                    &ids,
                )
            } else {
                window_forecast(&Plain, &s.plain, pp, obs, &w, draws, seed, keep, &ids)
            })
        })
        .collect();
    let drift = windows
        .iter()
        .flat_map(|w| Observable::ALL.map(|o| (o, *w)))
        .collect::<Vec<_>>()
        .par_iter()
        .filter_map(|&(obs, w)| {
            let (_, cp) = find(obs)?;
            let s = cal.shape(obs);
            // The corrected truth's points, selected with the plain
            // reference's x (the same exponents).
            let sel = window_points(&Plain, &s.plain, cp, &w);
            let sol = refit::plain_on_corrected(&s.corrected, &s.plain, &sel);
            let (expected, errors, chi2_dof) = match &sol {
                Some(sol) => {
                    let vals: Vec<Option<f64>> = quantities(&Plain, &sol.params)
                        .into_iter()
                        .take(5)
                        .map(|q| q.map(|(v, _)| v))
                        .collect();
                    let errs = fisher(&Plain, &sol.params, &sel)
                        .map(|f| {
                            quantity_errors(&Plain, &sol.params, &f)
                                .into_iter()
                                .take(5)
                                .collect()
                        })
                        .unwrap_or_else(|_| vec![None; 5]);
                    #[allow(clippy::cast_precision_loss)]
                    let dof = sel.len().saturating_sub(Plain.n_params()).max(1) as f64;
                    (vals, errs, 1.0 + sol.chi2 / dof)
                }
                None => (vec![None; 5], vec![None; 5], f64::NAN),
            };
            Some(DriftForecast {
                observable: obs,
                window: w,
                n_points: sel.len(),
                expected,
                errors,
                chi2_dof,
            })
        })
        .collect();
    let steps: f64 = planned.iter().map(|p| p.particle_steps).sum();
    Forecast {
        variant: variant.clone(),
        core_hours: steps / opts.throughput / 3600.0,
        points,
        windows: windows_out,
        drift,
    }
}

/// Plain-fit drift of one quantity from the largest to the smallest
/// γ̇_max (at one x_max), in units of the smallest window's error.
#[derive(Debug, Clone, PartialEq)]
pub struct DriftSummary {
    /// Observable.
    pub observable: Observable,
    /// x_max.
    pub x_max: f64,
    /// Quantity (φ_J, q, 1/zν, β, y).
    pub quantity: &'static str,
    /// Largest γ̇_max.
    pub gdot_hi: f64,
    /// Smallest γ̇_max with an estimate.
    pub gdot_lo: f64,
    /// Expected estimate at the largest γ̇_max minus that at the smallest.
    pub drift: f64,
    /// Forecast error at the smallest γ̇_max.
    pub err: f64,
}

impl DriftSummary {
    /// |drift| / err: above 1 the drift exceeds the errors.
    #[must_use]
    pub fn ratio(&self) -> f64 {
        (self.drift / self.err).abs()
    }
}

/// The drift of every quantity per (observable, x_max).
#[must_use]
pub fn drift_summary(f: &Forecast) -> Vec<DriftSummary> {
    let mut out = Vec::new();
    let mut xs: Vec<f64> = f.drift.iter().map(|d| d.window.x_max).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    for obs in Observable::ALL {
        for &x in &xs {
            let mut rows: Vec<&DriftForecast> = f
                .drift
                .iter()
                .filter(|d| d.observable == obs && d.window.x_max.to_bits() == x.to_bits())
                .collect();
            rows.sort_by(|a, b| b.window.gdot_max.total_cmp(&a.window.gdot_max));
            for (k, name) in QUANTITIES.iter().enumerate().take(5) {
                let with: Vec<(&DriftForecast, f64, f64)> = rows
                    .iter()
                    .filter_map(|r| match (r.expected[k], r.errors[k]) {
                        (Some(v), Some(e)) => Some((*r, v, e)),
                        _ => None,
                    })
                    .collect();
                if let (Some(hi), Some(lo)) = (with.first(), with.last())
                    && with.len() >= 2
                {
                    out.push(DriftSummary {
                        observable: obs,
                        x_max: x,
                        quantity: name,
                        gdot_hi: hi.0.window.gdot_max,
                        gdot_lo: lo.0.window.gdot_max,
                        drift: hi.1 - lo.1,
                        err: lo.2,
                    });
                }
            }
        }
    }
    out
}
