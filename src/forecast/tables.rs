//! The forecast as tables (`forecast_points`, `forecast_windows`,
//! `forecast_drift`, `forecast_budget`), and reference shapes taken from a
//! finished campaign's fits.

use std::path::Path;

use crate::analysis::average::Observable;
use crate::analysis::fit::model::{Corrected, Plain, ScalingModel};
use crate::analysis::forecast::{PAPER_TABLE_I, QUANTITIES};
use crate::pipeline::config::Config;
use crate::store::{Table, TableError};

use super::*;

pub(super) fn opt(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

/// Table `forecast_points`: predicted errors per planned state point.
///
/// # Errors
/// Never for consistent columns.
pub fn points_table(f: &Forecast) -> Result<Table, TableError> {
    let p = &f.points;
    let col = |g: &dyn Fn(&PointForecast) -> f64| p.iter().map(g).collect::<Vec<f64>>();
    let t = Table::new("forecast_points")
        .with_f64("phi", "1", "packing fraction", col(&|r| r.planned.phi))?
        .with_f64("gdot", "1/tau_e", "strain rate", col(&|r| r.planned.gdot))?
        .with_u64(
            "N",
            "1",
            "particles",
            p.iter().map(|r| r.planned.n).collect(),
        )?
        .with_f64(
            "strain_kept",
            "1",
            "strain averaged over (after the trim, seeds summed)",
            col(&|r| r.planned.strain_kept),
        )?
        .with_f64(
            "x",
            "1",
            "(φ − φ_J)/γ̇^{1/zν} at the reference exponents",
            col(&|r| r.x),
        )?
        .with_f64(
            "p",
            "k_e/d_s",
            "reference p (corrected model)",
            col(&|r| r.p.unwrap_or(f64::NAN)),
        )?
        .with_f64(
            "p_err",
            "k_e/d_s",
            "predicted blocking error of p",
            col(&|r| r.p.map_or(f64::NAN, |p| p * r.p_rel)),
        )?
        .with_f64(
            "p_rel_err",
            "1",
            "predicted relative error of p",
            col(&|r| r.p_rel),
        )?
        .with_f64(
            "p_factor",
            "1",
            "one-σ uncertainty factor of the predicted p error: exp(sd of its ln)",
            col(&|r| r.p_ln_sd.exp()),
        )?
        .with_f64(
            "sigma",
            "k_e/d_s",
            "reference σ (corrected model)",
            col(&|r| r.sigma.unwrap_or(f64::NAN)),
        )?
        .with_f64(
            "sigma_err",
            "k_e/d_s",
            "predicted blocking error of σ",
            col(&|r| r.sigma.map_or(f64::NAN, |s| s * r.sigma_rel)),
        )?
        .with_f64(
            "sigma_rel_err",
            "1",
            "predicted relative error of σ",
            col(&|r| r.sigma_rel),
        )?
        .with_f64(
            "sigma_factor",
            "1",
            "one-σ uncertainty factor of the predicted σ error",
            col(&|r| r.sigma_ln_sd.exp()),
        )?
        .with_bool(
            "extrapolated",
            "",
            "outside the calibrated x, γ̇ or N range (τ frozen at the x edge, power law in γ̇)",
            p.iter().map(|r| r.extrapolated).collect(),
        )?
        .with_bool(
            "no_reference",
            "",
            "|x| beyond the reference shapes' fitted range: p, σ and their absolute errors are NaN",
            p.iter().map(|r| r.no_reference).collect(),
        )?;
    Ok(t.with_meta("variant", f.variant.label()))
}

/// Table `forecast_table1`: predicted Table I errors per window and model,
/// with the synthetic-refit scatter beside them.
///
/// # Errors
/// Never for consistent columns.
pub fn windows_table(f: &Forecast) -> Result<Table, TableError> {
    let w = &f.windows;
    let mut t = Table::new("forecast_table1")
        .with_str(
            "model",
            "",
            "plain or corrected",
            w.iter().map(|r| r.model.to_string()).collect(),
        )?
        .with_str(
            "observable",
            "",
            "p or sigma",
            w.iter().map(|r| r.observable.name().to_string()).collect(),
        )?
        .with_f64(
            "gdot_max",
            "1/tau_e",
            "window: γ̇ ≤ gdot_max",
            w.iter().map(|r| r.window.gdot_max).collect(),
        )?
        .with_f64(
            "x_max",
            "1",
            "window: |x| ≤ x_max at the reference",
            w.iter().map(|r| r.window.x_max).collect(),
        )?
        .with_u64(
            "n_points",
            "1",
            "planned points in the window (at the fits' N)",
            w.iter().map(|r| r.n_points as u64).collect(),
        )?
        .with_f64(
            "expected_fit_points",
            "1",
            "of those, expected to pass the steady-state check (the fraction of the calibration's runs that did)",
            w.iter().map(|r| r.expected_fit_points).collect(),
        )?
        .with_f64(
            "condition",
            "1",
            "condition number of JᵀWJ",
            w.iter().map(|r| r.condition).collect(),
        )?
        .with_f64(
            "nonlinearity",
            "1",
            "max of: largest Fisher error of q, 1/zν, ω/z times ln(γ̇_max/γ̇_min) of the window; σ(φ_J)·γ̇_min^(−1/zν)/x_max. ≪ 1: linear regime, Fisher = fit covariance",
            w.iter().map(|r| r.nonlinearity).collect(),
        )?;
    for (k, q) in QUANTITIES.iter().enumerate() {
        t = t.with_f64(
            &format!("{q}_err"),
            "1",
            &format!("forecast error of {q} (Fisher)"),
            w.iter().map(|r| opt(r.errors[k])).collect(),
        )?;
    }
    for (k, q) in QUANTITIES.iter().enumerate() {
        t = t.with_f64(
            &format!("{q}_refit"),
            "1",
            &format!("scatter of {q} over synthetic refits"),
            w.iter()
                .map(|r| r.check.as_ref().map_or(f64::NAN, |c| opt(c.scatter[k])))
                .collect(),
        )?;
    }
    for (k, q) in QUANTITIES.iter().enumerate() {
        t = t.with_f64(
            &format!("{q}_refit_robust"),
            "1",
            &format!(
                "robust scatter of {q} over the refits, 1.4826·MAD (differs from {q}_refit where refits have tails)"
            ),
            w.iter()
                .map(|r| r.check.as_ref().map_or(f64::NAN, |c| opt(c.robust[k])))
                .collect(),
        )?;
    }
    t = t
        .with_u64(
            "draws",
            "1",
            "synthetic draws refitted (0 = no check)",
            w.iter()
                .map(|r| r.check.as_ref().map_or(0, |c| c.draws as u64))
                .collect(),
        )?
        .with_u64(
            "refits_converged",
            "1",
            "refits that converged",
            w.iter()
                .map(|r| r.check.as_ref().map_or(0, |c| c.converged as u64))
                .collect(),
        )?
        .with_str(
            "reason",
            "",
            "why a window has no forecast (empty: it has one)",
            w.iter()
                .map(|r| r.failure.clone().unwrap_or_default())
                .collect(),
        )?;
    Ok(t.with_meta("variant", f.variant.label()))
}

/// Table `forecast_drift`: expected plain-fit estimates per window when the
/// truth is the corrected reference.
///
/// # Errors
/// Never for consistent columns.
pub fn drift_table(f: &Forecast) -> Result<Table, TableError> {
    let d = &f.drift;
    let mut t = Table::new("forecast_drift")
        .with_str(
            "observable",
            "",
            "p or sigma",
            d.iter().map(|r| r.observable.name().to_string()).collect(),
        )?
        .with_f64(
            "gdot_max",
            "1/tau_e",
            "window: γ̇ ≤ gdot_max",
            d.iter().map(|r| r.window.gdot_max).collect(),
        )?
        .with_f64(
            "x_max",
            "1",
            "window: |x| ≤ x_max",
            d.iter().map(|r| r.window.x_max).collect(),
        )?
        .with_u64(
            "n_points",
            "1",
            "points",
            d.iter().map(|r| r.n_points as u64).collect(),
        )?
        .with_f64(
            "chi2_dof",
            "1",
            "expected χ²_dof of the plain fit (1 + misfit of the correction)",
            d.iter().map(|r| r.chi2_dof).collect(),
        )?;
    for (k, q) in QUANTITIES.iter().enumerate().take(5) {
        t = t
            .with_f64(
                q,
                "1",
                &format!("expected plain estimate of {q}"),
                d.iter().map(|r| opt(r.expected[k])).collect(),
            )?
            .with_f64(
                &format!("{q}_err"),
                "1",
                &format!("forecast error of {q}"),
                d.iter().map(|r| opt(r.errors[k])).collect(),
            )?;
    }
    Ok(t.with_meta("variant", f.variant.label()))
}

/// The smallest forecast error of quantity `k` over the windows of one
/// model and observable (the best any window of the grid gives).
#[must_use]
pub fn best_error(f: &Forecast, model: &str, obs: Observable, k: usize) -> Option<f64> {
    f.windows
        .iter()
        .filter(|w| w.model == model && w.observable == obs)
        .filter_map(|w| w.errors[k])
        .filter(|e| e.is_finite())
        .min_by(f64::total_cmp)
}

/// The correlation of a state point's p and σ errors that the forecast's
/// pooled error assumes: the Table I stage's own value where the points
/// carry no μ error (the largest, the pooled error's upper end; the laptop
/// campaign's median is 0.94).
pub const FORECAST_P_SIGMA_CORR: f64 = 1.0;

/// The forecast error of quantity `k` by Table I's rule: the grid's
/// corrected fits of p and σ pooled as the stage pools the windows the
/// stability audit calls stable, the standard error of their weighted mean
/// from each window's response to the points it shares with the others
/// ([`crate::analysis::table1::combine_correlated`]); the median
/// single-window error where a window lacks its responses. It assumes every
/// window is found stable, as on data that follow the scaling form; where
/// the audit keeps fewer, Table I pools fewer and states a larger error.
/// The grid's best window is an optimist's pick that no Table I row
/// reports. Statistical only: a systematic error is the data's departure
/// from the scaling form, which a forecast at the reference form cannot
/// know.
#[must_use]
pub fn table1_rule_error(f: &Forecast, k: usize) -> Option<f64> {
    use crate::analysis::fit::row::Estimate;
    use crate::analysis::table1::{Param, WindowFit, combine, combine_correlated};
    let at: Vec<&WindowForecast> = f
        .windows
        .iter()
        .filter(|w| w.model == "corrected" && w.errors[k].is_some_and(f64::is_finite))
        .collect();
    if at.is_empty() {
        return None;
    }
    let param = *Param::ALL.get(k)?;
    let fits: Vec<WindowFit> = at
        .iter()
        .enumerate()
        .map(|(i, w)| WindowFit {
            observable: w.observable,
            gdot_max: w.window.gdot_max,
            x_max: w.window.x_max,
            converged: true,
            omega_resolved: true,
            chi2_dof: 1.0,
            stable: true,
            identity: (w.n_points as u64, i as u64),
            values: std::array::from_fn(|j| Estimate {
                value: 0.0,
                err: w.errors.get(j).copied().flatten().unwrap_or(f64::NAN),
            }),
            responses: w.responses.clone(),
        })
        .collect();
    let refs: Vec<&WindowFit> = fits.iter().collect();
    let pooled = combine_correlated(&refs, param, FORECAST_P_SIGMA_CORR)
        .unwrap_or_else(|| combine(&fits.iter().map(|w| w.values[k]).collect::<Vec<_>>()));
    Some(pooled.stat.err).filter(|e| e.is_finite())
}

/// The campaign's main N, the base of the budget's N variants: the fits' N
/// (`[fits] n`, else the N with most planned points), not the largest N of
/// any chain (the laptop's finite-size chains reach 1024 at one φ).
#[must_use]
pub fn budget_base_n(config: &Config) -> u64 {
    fit_n(config, &planned(config, &Variant::default()))
}

/// The factors of the budget's N variants on [`budget_base_n`]: ÷16 and ÷4
/// (where N stays ≥ 16) and ×4.
pub const BUDGET_N_FACTORS: [(u64, u64); 3] = [(1, 16), (1, 4), (4, 1)];

/// The variants of the budget figure: the preset, strains ×¼…×4, N ÷16,
/// ÷4, ×4 of the main N (every chain at that N), the lowest one or two γ̇
/// dropped.
#[must_use]
pub fn budget_variants(config: &Config) -> Vec<(String, Variant)> {
    let main_n = budget_base_n(config).max(1);
    let mut v = vec![("preset".to_string(), Variant::default())];
    for s in [0.25, 0.5, 2.0, 4.0] {
        v.push((
            "strain".into(),
            Variant {
                strain_scale: s,
                ..Variant::default()
            },
        ));
    }
    for k in [1, 2] {
        v.push((
            "drop lowest γ̇".into(),
            Variant {
                drop_lowest: k,
                ..Variant::default()
            },
        ));
    }
    for (num, den) in BUDGET_N_FACTORS {
        let n = main_n * num / den;
        if n >= 16 {
            v.push((
                "N".into(),
                Variant {
                    n: Some(n),
                    ..Variant::default()
                },
            ));
        }
    }
    v
}

/// Table `forecast_budget`: per variant its cost and the best forecast
/// errors of β and ω/z (Fisher only, no refits: this is the cheap scan).
///
/// # Errors
/// When the campaign has no fit windows or no chains.
pub fn budget_table(
    cal: &Calibration,
    config: &Config,
    throughput: f64,
) -> Result<Table, ForecastFileError> {
    let ws = windows(config)?;
    if config.chains.is_empty() {
        return Err(ForecastFileError::Setting {
            field: "[campaign]".into(),
            reason: "no planned simulations (an imported campaign has nothing to forecast)".into(),
        });
    }
    let mut rows = Vec::new();
    for (family, v) in budget_variants(config) {
        let pl = planned(config, &v);
        let opts = Options {
            draws: 0,
            seed: 0,
            throughput,
            check_all: false,
            fit_n: fit_n(config, &pl),
        };
        let f = forecast(cal, &v, &pl, &ws, &opts);
        rows.push((family, v.label(), f));
    }
    let col = |model: &str, obs: Observable, k: usize| -> Vec<f64> {
        rows.iter()
            .map(|(_, _, f)| opt(best_error(f, model, obs, k)))
            .collect()
    };
    let mut t = Table::new("forecast_budget")
        .with_str(
            "family",
            "",
            "variant family",
            rows.iter().map(|r| r.0.clone()).collect(),
        )
        .and_then(|t| {
            t.with_str(
                "variant",
                "",
                "the change to the preset",
                rows.iter().map(|r| r.1.clone()).collect(),
            )
        })
        .and_then(|t| {
            t.with_f64(
                "core_hours",
                "h",
                "core-hours of the whole campaign",
                rows.iter().map(|r| r.2.core_hours).collect(),
            )
        })
        .map_err(table_err)?;
    for (k, name) in [(3, "beta_err_table1"), (5, "omega_z_err_table1")] {
        t = t
            .with_f64(
                name,
                "1",
                "forecast statistical error by Table I's rule: the grid's corrected fits of p and σ pooled (every window taken as stable), the standard error of their weighted mean from the points they share",
                rows.iter()
                    .map(|(_, _, f)| opt(table1_rule_error(f, k)))
                    .collect(),
            )
            .map_err(table_err)?;
    }
    for (model, obs, k, name) in [
        ("corrected", Observable::P, 3, "beta_err_corrected_p"),
        (
            "corrected",
            Observable::Sigma,
            3,
            "beta_err_corrected_sigma",
        ),
        ("plain", Observable::P, 3, "beta_err_plain_p"),
        ("corrected", Observable::P, 5, "omega_z_err_corrected_p"),
        (
            "corrected",
            Observable::Sigma,
            5,
            "omega_z_err_corrected_sigma",
        ),
    ] {
        t = t
            .with_f64(
                name,
                "1",
                &format!(
                    "smallest forecast error over the {model} {} windows",
                    obs.name()
                ),
                col(model, obs, k),
            )
            .map_err(table_err)?;
    }
    Ok(t.with_meta(
        "throughput",
        format!("{throughput:e} particle-steps per core-second"),
    )
    .with_meta("base_n", budget_base_n(config).to_string())
    .with_meta(
        "steady_check",
        format!(
            "{} of {} calibration runs",
            cal.excluded.not_steady, cal.runs
        ),
    ))
}

pub(super) fn table_err(e: TableError) -> ForecastFileError {
    ForecastFileError::Setting {
        field: "forecast table".into(),
        reason: e.to_string(),
    }
}

/// The paper's quoted error of quantity `k` (for printing beside forecasts).
#[must_use]
pub fn paper_error(k: usize) -> f64 {
    PAPER_TABLE_I[k].err
}

/// Where a reference θ came from, for printing.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceChoice {
    /// `plain` or `corrected`.
    pub model: &'static str,
    /// Observable.
    pub observable: Observable,
    /// The window of the fit used, or `None` when the calibration's Table I
    /// shape was kept (no usable fit).
    pub window: Option<(f64, f64)>,
}

/// Replaces the calibration's reference shapes with fitted parameter
/// vectors from a directory holding `fits_plain.csv` and `fits_corrected.csv`
/// (a `reports/tables` of a finished campaign): per model and observable the
/// converged row with the most points (corrected: ω/z in (0.02, 5), i.e.
/// resolved). Where none qualifies the Table I shape stays, and says so.
///
/// # Errors
/// A missing file or column, naming it.
pub fn reference_from_fits(
    cal: &Calibration,
    dir: &Path,
) -> Result<(Calibration, Vec<ReferenceChoice>), ForecastFileError> {
    use polars::prelude::*;
    let mut out = cal.clone();
    let mut choices = Vec::new();
    for (model, file, names) in [
        ("plain", "fits_plain.csv", Plain.param_names().to_vec()),
        (
            "corrected",
            "fits_corrected.csv",
            Corrected.param_names().to_vec(),
        ),
    ] {
        let path = dir.join(file);
        let p = path.display().to_string();
        let ferr = |reason: String| ForecastFileError::File {
            path: p.clone(),
            reason,
        };
        let bytes = crate::store::read_bytes(&path).map_err(|e| ferr(e.to_string()))?;
        let df = CsvReadOptions::default()
            .with_has_header(true)
            .with_infer_schema_length(Some(0))
            .into_reader_with_file_handle(std::io::Cursor::new(bytes))
            .finish()
            .map_err(|e| ferr(format!("not a readable CSV: {e}")))?;
        let text = |c: &str| -> Result<Vec<String>, ForecastFileError> {
            let col = df.column(c).map_err(|_| ForecastFileError::MissingColumn {
                path: p.clone(),
                column: c.to_string(),
            })?;
            let s = col.str().map_err(|e| ferr(format!("column `{c}`: {e}")))?;
            Ok(s.iter()
                .map(|v| v.unwrap_or_default().trim().to_string())
                .collect())
        };
        let num = |c: &str| -> Result<Vec<f64>, ForecastFileError> {
            Ok(text(c)?
                .iter()
                .map(|s| s.parse().unwrap_or(f64::NAN))
                .collect())
        };
        let obs = text("observable")?;
        let conv = text("converged")?;
        let npts = num("n_points")?;
        let (g, x) = (num("gdot_max")?, num("x_max")?);
        let mut cols = Vec::new();
        for n in &names {
            cols.push(num(n)?);
        }
        for o in Observable::ALL {
            let best = (0..obs.len())
                .filter(|&i| obs[i] == o.name() && conv[i] == "true")
                .filter(|&i| cols.iter().all(|c| c[i].is_finite()))
                .filter(|&i| model == "plain" || (cols[3][i] > 0.02 && cols[3][i] < 5.0))
                .max_by(|&a, &b| npts[a].total_cmp(&npts[b]).then(b.cmp(&a)));
            let shape = match o {
                Observable::P => &mut out.shape_p,
                Observable::Sigma => &mut out.shape_sigma,
            };
            if let Some(i) = best {
                let theta: Vec<f64> = cols.iter().map(|c| c[i]).collect();
                if model == "plain" {
                    shape.plain = theta;
                } else {
                    shape.corrected = theta;
                }
            }
            choices.push(ReferenceChoice {
                model,
                observable: o,
                window: best.map(|i| (g[i], x[i])),
            });
        }
    }
    Ok((out, choices))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::forecast::ForecastWindow;
    use crate::analysis::table1::PointResponse;

    /// A corrected window of `obs` at γ̇_max 1e-4 whose φ_J responds to
    /// points `ids` with `d` each (error √(Σ d²)), or without responses.
    fn window(obs: Observable, ids: &[usize], d: f64, traced: bool) -> WindowForecast {
        let err = d * (ids.len() as f64).sqrt();
        WindowForecast {
            model: "corrected",
            observable: obs,
            window: ForecastWindow {
                gdot_max: 1e-4,
                x_max: 1.0,
                phi_min: 0.8,
                phi_max: 0.86,
            },
            n_points: ids.len(),
            expected_fit_points: ids.len() as f64,
            errors: vec![Some(err); QUANTITIES.len()],
            condition: 1.0,
            nonlinearity: 0.0,
            failure: None,
            check: None,
            responses: traced.then(|| {
                ids.iter()
                    .map(|&point| PointResponse { point, d: [d; 7] })
                    .collect()
            }),
        }
    }

    fn forecast(windows: Vec<WindowForecast>) -> Forecast {
        Forecast {
            variant: Variant::default(),
            core_hours: 0.0,
            points: Vec::new(),
            windows,
            drift: Vec::new(),
        }
    }

    #[test]
    fn table1_rule_pools_windows_as_the_stage_does() {
        // A p and a σ window on the same four state points with the same
        // responses, errors 1 each: at the assumed p–σ correlation 1 they
        // are one measurement, so the pooled error is 1 (a few products of
        // 0.5: exact up to rounding).
        let same = forecast(vec![
            window(Observable::P, &[0, 1, 2, 3], 0.5, true),
            window(Observable::Sigma, &[0, 1, 2, 3], 0.5, true),
        ]);
        let e = table1_rule_error(&same, 0).expect("pooled");
        assert!((e - 1.0).abs() < 1e-12, "{e}");
        // Deliberately wrong: windows on disjoint points are independent,
        // 1/√2, and the pooling must tell the two apart.
        let apart = forecast(vec![
            window(Observable::P, &[0, 1, 2, 3], 0.5, true),
            window(Observable::Sigma, &[4, 5, 6, 7], 0.5, true),
        ]);
        let e = table1_rule_error(&apart, 0).expect("pooled");
        assert!((e - 0.5f64.sqrt()).abs() < 1e-12, "{e}");
        // Without responses: the median single-window error, 1.
        let bare = forecast(vec![
            window(Observable::P, &[0, 1, 2, 3], 0.5, false),
            window(Observable::Sigma, &[4, 5, 6, 7], 0.5, false),
        ]);
        let e = table1_rule_error(&bare, 0).expect("median");
        assert!((e - 1.0).abs() < 1e-12, "{e}");
    }
}
