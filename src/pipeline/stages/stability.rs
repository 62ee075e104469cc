//! Stage `stability`: the audit of `analysis::fit::audit` over the
//! `fits_plain` and `fits_corrected` tables — is each parameter constant
//! within errors as γ̇_max shrinks (paper, Figs. fitparams vs fitparams-corr:
//! the plain fits drift, the corrected ones do not)?
//!
//! Table `stability` (`stability.csv`), one row per (model, parameter,
//! x_max, observable), p and σ of one parameter adjacent:
//! - `model` (`plain`, `corrected`), `observable`, `parameter` (`phiJ`, `q`,
//!   `inv_znu`, `beta`, `y`, and for `corrected` also `omega_z`, `omega_nu`),
//!   `x_max`;
//! - `n_windows`: windows used — the `k_smallest` smallest γ̇_max whose
//!   `verdict` is `ok` (converged, self-consistent, plausible; for ω/z and
//!   ων also `omega_resolved`);
//!   `gdot_max_min`, `gdot_max_max`: their γ̇_max range;
//! - `mean`, `mean_err`: weighted mean (weights 1/err²) and, as its error,
//!   the smallest single-window error (nested windows share data, so
//!   1/√Σw would claim too much), or the windows' scatter (sample sd) when
//!   larger — the corrected fit's covariance errors under-cover;
//! - `slope`, `slope_err`: weighted straight line of the parameter against
//!   log₁₀ γ̇_max (per decade), windows treated as independent — which
//!   overstates `slope_err` for nested windows, so the drift is conservative;
//! - `drift_sigma` = |slope|/slope_err; `chi2_const`: χ²/dof of the windows
//!   about their mean;
//! - `p_sigma_diff`: (this − other observable)/√(err² + err²) of the means;
//! - `narrow_phi_sigma`: the paper's narrower-φ-window check (l. 409): the
//!   largest |change| of the parameter, in its error, over the windows used,
//!   when each is refitted on the middle of its φ range (the fits tables'
//!   `*_narrow` columns); ≤ 1 means unchanged within errors;
//! - `verdict`: `drifting` if drift_sigma > `drift_sigma` (default 3),
//!   `unresolved` if fewer than `min_windows` windows or the error exceeds
//!   the value, else `stable`;
//! - `sentence`: the verdict in words, e.g. "beta from p (corrected, x_max =
//!   0.2): stable at 5.0 ± 0.4 over the 4 smallest windows; agrees with sigma
//!   within 0.8σ".

use super::names;

use super::columns::{Cols, count};
use crate::analysis::average::Observable;
use crate::analysis::fit::audit::{AuditPoint, AuditSettings, StabilityRow, audit_points};
use crate::analysis::fit::row::Estimate;
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::{Table, TableError};

/// The stage.
pub struct Stability;

impl Stage for Stability {
    /// `[stability]` (`parameters` is not a setting: every parameter the
    /// fits report is audited).
    type Settings = AuditSettings;
    const NAME: &'static str = names::STABILITY;
    /// 2.1.0: the sentence says where the narrower-φ refit is not a result.
    /// 2.2.0: a window repeating an earlier one's point set is skipped.
    const VERSION: &'static str = "2.2.0";
    const SETTINGS: &'static str = "stability";
    const INPUTS: &'static [&'static str] = &[names::FITS_PLAIN, names::FITS_CORRECTED];

    fn validate(&self, s: &AuditSettings) -> Result<(), String> {
        if s.min_windows < 2 {
            return Err(format!(
                "min_windows = {} must be >= 2 (a slope needs two windows)",
                s.min_windows
            ));
        }
        if s.k_smallest < s.min_windows {
            return Err(format!(
                "k_smallest = {} must be >= min_windows = {}",
                s.k_smallest, s.min_windows
            ));
        }
        if !(s.drift_sigma.is_finite() && s.drift_sigma > 0.0) {
            return Err(format!(
                "drift_sigma = {} must be finite and > 0",
                s.drift_sigma
            ));
        }
        Ok(())
    }

    fn run(&self, ctx: &Context<'_>, settings: &AuditSettings) -> Result<Vec<Table>, StageError> {
        let mut points = Vec::new();
        for (stage, model) in [("fits_plain", "plain"), ("fits_corrected", "corrected")] {
            let t = ctx.table(stage)?;
            points.extend(
                read_points(t, model, &settings.parameters).map_err(|e| ctx.table_error(e))?,
            );
        }
        let rows = audit_points(&points, settings);
        let mut t = table(&rows).map_err(|e| ctx.table_error(e))?;
        if rows.iter().all(|r| r.n_windows == 0) {
            t.set_reason(format!(
                "no converged fit window to audit ({} windows in fits_plain and fits_corrected)",
                points.len()
            ));
        }
        Ok(vec![t])
    }
}

/// Rebuilds the audit's view of each window from a fits table; parameters
/// the table lacks are skipped (e.g. `omega_z` in `fits_plain`).
fn read_points(
    t: &Table,
    model: &str,
    parameters: &[String],
) -> Result<Vec<AuditPoint>, TableError> {
    let obs = t.str("observable")?;
    let g = t.f64("gdot_max")?;
    let x = t.f64("x_max")?;
    let conv = t.bool("converged")?;
    // Only `ok` windows are results; tables from before the verdict column
    // fall back to `converged`.
    let verdict = if t.has_column("verdict") {
        Some(t.str("verdict")?)
    } else {
        None
    };
    let resolved = if t.has_column("omega_resolved") {
        Some(t.bool("omega_resolved")?)
    } else {
        None
    };
    let mut cols: Vec<(&str, &[f64], &[f64])> = Vec::new();
    let mut narrow: Vec<(&str, &[f64])> = Vec::new();
    for p in parameters {
        if t.has_column(p) {
            cols.push((p.as_str(), t.f64(p)?, t.f64(&format!("{p}_err"))?));
        }
        let n = format!("{p}_narrow");
        if t.has_column(&n) {
            narrow.push((p.as_str(), t.f64(&n)?));
        }
    }
    // Tables before fits 2.2.0 have no `narrow_verdict`: no refit failed.
    let narrow_verdict = if t.has_column("narrow_verdict") {
        Some(t.str("narrow_verdict")?)
    } else {
        None
    };
    // A window that repeats an earlier window's point set is that fit
    // again: the audit counts each point set once.
    let repeat = if t.has_column("same_points_as") {
        Some(t.str("same_points_as")?)
    } else {
        None
    };
    let mut out = Vec::new();
    for i in 0..t.n_rows() {
        if repeat.is_some_and(|r| !r[i].is_empty()) {
            continue;
        }
        let observable = match obs[i].as_str() {
            "p" => Observable::P,
            "sigma" => Observable::Sigma,
            _ => continue,
        };
        out.push(AuditPoint {
            model: model.to_owned(),
            observable,
            gdot_max: g[i],
            x_max: x[i],
            converged: conv[i] && verdict.is_none_or(|v| v[i] == "ok"),
            narrow_failed: narrow_verdict.is_some_and(|v| v[i] != "ok" && v[i] != "none"),
            omega_resolved: resolved.map(|r| r[i]),
            values: cols
                .iter()
                .map(|(n, v, e)| {
                    (
                        (*n).to_owned(),
                        Estimate {
                            value: v[i],
                            err: e[i],
                        },
                    )
                })
                .collect(),
            narrow: narrow
                .iter()
                .map(|(n, v)| {
                    (
                        (*n).to_owned(),
                        Estimate {
                            value: v[i],
                            err: f64::NAN,
                        },
                    )
                })
                .collect(),
        });
    }
    Ok(out)
}

fn table(rows: &[StabilityRow]) -> Result<Table, TableError> {
    let f = |g: fn(&StabilityRow) -> f64| rows.iter().map(g).collect::<Vec<f64>>();
    Cols::new("stability")
        .s(
            "model",
            "plain or corrected",
            rows.iter().map(|r| r.model.clone()).collect(),
        )
        .s(
            "observable",
            "p or sigma",
            rows.iter()
                .map(|r| r.observable.name().to_owned())
                .collect(),
        )
        .s(
            "parameter",
            "audited parameter",
            rows.iter().map(|r| r.parameter.clone()).collect(),
        )
        .f("x_max", "1", "window x_max", f(|r| r.x_max))
        .u(
            "n_windows",
            "converged windows used (the smallest γ̇_max)",
            rows.iter().map(|r| count(r.n_windows)).collect(),
        )
        .f(
            "gdot_max_min",
            "1/tau_e",
            "smallest γ̇_max used",
            f(|r| r.gdot_max_min),
        )
        .f(
            "gdot_max_max",
            "1/tau_e",
            "largest γ̇_max used",
            f(|r| r.gdot_max_max),
        )
        .f(
            "mean",
            "1",
            "weighted mean over the windows used",
            f(|r| r.mean),
        )
        .f(
            "mean_err",
            "1",
            "max(smallest single-window error, sd of the windows)",
            f(|r| r.mean_err),
        )
        .f("slope", "1", "d parameter / d log10 γ̇_max", f(|r| r.slope))
        .f(
            "slope_err",
            "1",
            "standard error of the slope (windows as independent: conservative)",
            f(|r| r.slope_err),
        )
        .f(
            "drift_sigma",
            "1",
            "|slope| / slope_err",
            f(|r| r.drift_sigma),
        )
        .f(
            "chi2_const",
            "1",
            "χ²/dof of the windows about their mean",
            f(|r| r.chi2_const),
        )
        .f(
            "p_sigma_diff",
            "1",
            "(this − other observable) in combined standard errors",
            f(|r| r.p_sigma_diff),
        )
        .f(
            "narrow_phi_sigma",
            "1",
            "narrower-φ-window check: largest |change| of the parameter, in its error, when the windows used are refitted on the middle of the φ range (≤ 1: unchanged; NaN: no refit)",
            f(|r| r.narrow_sigma),
        )
        .s(
            "verdict",
            "stable, drifting or unresolved",
            rows.iter().map(|r| r.verdict.label().to_owned()).collect(),
        )
        .s(
            "sentence",
            "the verdict in words, for the report",
            rows.iter().map(|r| r.sentence.clone()).collect(),
        )
        .done()
}

#[cfg(test)]
pub(crate) mod tests {
    use std::collections::BTreeMap;
    use std::path::Path;

    use super::*;
    use crate::analysis::fit::model::{Plain, ScalingModel};
    use crate::pipeline::stages::DynStage;
    use crate::pipeline::stages::fits_corrected::FitsCorrected;
    use crate::pipeline::stages::fits_plain::FitsPlain;

    /// Averages from the plain model (σ = p/10) on a paper-like grid, with
    /// 1 % deterministic pseudo-noise.
    pub(crate) fn averages(empty: bool) -> Table {
        let truth = [0.8434, 0.38, 0.32, 0.5, 3.0, 1.0, -0.5, 0.2, 0.1];
        let mut cols: [Vec<f64>; 6] = Default::default();
        let mut state = 7u64;
        let mut g = [0.0; 9];
        for &gdot in &[1e-5, 5e-6, 2e-6, 1e-6, 5e-7, 2e-7, 1e-7] {
            for k in 0..=40 {
                let phi = 0.842 + 0.0001 * f64::from(k);
                if empty || Plain.scaling_x(&truth, phi, gdot).abs() > 0.8 {
                    continue;
                }
                let f = Plain.eval(&truth, phi, gdot, &mut g);
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                let u = ((state >> 11) as f64) / ((1u64 << 53) as f64) - 0.5;
                // Uniform on ±√3·1 %: standard deviation 1 %.
                let noise = 1.0 + 0.01 * 3f64.sqrt() * 2.0 * u;
                for (c, v) in cols.iter_mut().zip([
                    phi,
                    gdot,
                    f * noise,
                    0.01 * f,
                    0.1 * f / noise,
                    0.001 * f,
                ]) {
                    c.push(v);
                }
            }
        }
        crate::pipeline::stages::test_support::averages_table(cols, 1024)
    }

    fn settings(stage: &dyn DynStage, toml_text: &str) -> crate::pipeline::stages::StageSettings {
        stage
            .settings(Some(&toml::from_str(toml_text).expect("toml")))
            .expect("settings")
    }

    fn run_chain(avg: &[Table]) -> (Vec<Table>, Vec<Table>, Vec<Table>) {
        let reports = Path::new("reports");
        let grid =
            "gdot_max = [1e-5, 5e-6, 2e-6, 1e-6]\nx_max = [0.3]\nphi_min = 0.842\nphi_max = 0.846";
        let ctx = Context::new(
            "fits_plain",
            BTreeMap::from([("averages".to_owned(), avg)]),
            1,
            reports,
        );
        let plain = FitsPlain
            .run_dyn(&ctx, &settings(&FitsPlain, grid))
            .expect("fits_plain");
        let ctx = Context::new(
            "fits_corrected",
            BTreeMap::from([
                ("averages".to_owned(), avg),
                ("fits_plain".to_owned(), &plain[..]),
            ]),
            1,
            reports,
        );
        let corr_settings = format!("gdot_max = [1e-5, 5e-6, 2e-6, 1e-6]\n[fits]\n{grid}");
        let corr = FitsCorrected
            .run_dyn(&ctx, &settings(&FitsCorrected, &corr_settings))
            .expect("fits_corrected");
        let ctx = Context::new(
            "stability",
            BTreeMap::from([
                ("fits_plain".to_owned(), &plain[..]),
                ("fits_corrected".to_owned(), &corr[..]),
            ]),
            1,
            reports,
        );
        let st = Stability
            .run_dyn(&ctx, &Stability.settings(None).expect("defaults"))
            .expect("stability");
        (plain, corr, st)
    }

    #[test]
    fn chain_writes_design_columns_and_audits_plain_data_as_stable() {
        let avg = [averages(false)];
        let (plain, corr, st) = run_chain(&avg);
        let design = "observable,gdot_max,x_max,n_points,chi2_dof,converged,phiJ,phiJ_err,q,q_err,inv_znu,inv_znu_err,beta,beta_err,y,y_err";
        let names = |t: &Table| {
            t.columns()
                .iter()
                .map(|c| c.name.clone())
                .collect::<Vec<_>>()
                .join(",")
        };
        assert!(names(&plain[0]).starts_with(design), "{}", names(&plain[0]));
        let corr_names = names(&corr[0]);
        assert!(
            corr_names.starts_with(&format!(
                "{design},omega_z,omega_z_err,omega_nu,omega_nu_err"
            )),
            "{corr_names}"
        );
        assert_eq!(plain[0].n_rows(), 8, "2 observables × 4 windows");
        assert_eq!(plain[1].n_rows() % 81, 0, "9×9 covariance per window");
        let conv = plain[0].bool("converged").expect("converged");
        assert!(conv.iter().filter(|c| **c).count() >= 6, "{conv:?}");
        // Truth is the plain model: its β audits as stable for both observables.
        let par = st[0].str("parameter").expect("parameter");
        let model = st[0].str("model").expect("model");
        let verdict = st[0].str("verdict").expect("verdict");
        let sentence = st[0].str("sentence").expect("sentence");
        for i in 0..st[0].n_rows() {
            if model[i] == "plain" {
                assert_ne!(verdict[i], "drifting", "{}", sentence[i]);
            }
        }
        assert!(
            (0..st[0].n_rows())
                .any(|i| model[i] == "plain" && par[i] == "beta" && verdict[i] == "stable"),
            "{sentence:#?}"
        );
    }

    #[test]
    fn no_averages_give_explained_empty_results() {
        let avg = [averages(true)];
        let (plain, corr, st) = run_chain(&avg);
        assert!(
            plain[0].reason().is_some_and(|r| r.contains("none of the")),
            "{:?}",
            plain[0].reason()
        );
        assert!(corr[0].reason().is_some());
        assert!(
            st[0].reason().is_some_and(|r| r.contains("no converged")),
            "{:?}",
            st[0].reason()
        );
        assert!(
            !plain[0]
                .bool("converged")
                .expect("converged")
                .iter()
                .any(|c| *c)
        );
    }

    #[test]
    fn bad_settings_name_the_field() {
        let e = FitsPlain
            .settings(Some(&toml::from_str("x_maxx = [0.3]").expect("toml")))
            .expect_err("typo");
        assert!(e.to_string().contains("x_maxx"), "{e}");
        let e = FitsPlain
            .settings(Some(
                &toml::from_str("phi_min = 0.85\nphi_max = 0.84").expect("toml"),
            ))
            .expect_err("range");
        assert!(e.to_string().contains("phi_min"), "{e}");
        let e = Stability
            .settings(Some(&toml::from_str("k_smallest = 1").expect("toml")))
            .expect_err("range");
        assert!(e.to_string().contains("k_smallest"), "{e}");
        // An explicit default does not change the key.
        let d = FitsPlain.settings(None).expect("default");
        assert_eq!(d, settings(&FitsPlain, "x_max = [0.15, 0.2, 0.3, 0.4]"));
    }
}
