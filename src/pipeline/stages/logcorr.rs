//! Stage `logcorr` (Appendix B, Figs. fA1–fA4): the log-correction form
//! p = γ̇^q |ln γ̇|^{c₁} f̃(δφ/(γ̇^{1/zν}|ln γ̇|^{c₂})) in three variants (all
//! free; q = 1/zν = 0.4; q = 1/zν = 2/6.7) over the plain fits' window grid
//! (`[fits]`, shared with `fits_plain` and `fits_corrected`), each window
//! started from the `fits_plain` row of the same window (φ_J, q, 1/zν,
//! a₀…a₅) with c₁ = c₂ = 0; windows whose plain fit has no numbers start
//! from the `[fits]` guess.
//!
//! The window's points are selected once, from the plain fit's φ_J and 1/zν
//! with c₂ = 0, then fitted (`selection = once`), as the appendix does;
//! `[logcorr] iterate = true` reselects with the fitted parameters instead.
//!
//! Table `logcorr` (`logcorr.csv`): the contract columns
//! `variant,observable,gdot_max,x_max,n_points,chi2_dof,converged,phiJ,phiJ_err,
//! q,q_err,inv_znu,inv_znu_err,c1,c1_err,c2,c2_err`, then β and y (with errors
//! from the full covariance; the pinned exponents have error 0), the fit
//! `status`, the self-consistent `selection`, and the start bookkeeping.
//! Rows: observable-major, then variant, then the grid (γ̇_max, x_max).

use super::names;
use serde::{Deserialize, Serialize};

use super::columns::Cols;
use super::fits_settings::{FitData, FitsSettings};
use super::fits_table::PlainStarts;
use crate::analysis::average::Observable;
use crate::analysis::fit::model::DataPoint;
use crate::analysis::fit::row::{Estimate, FitRow};
use crate::analysis::fit::select::Window;
use crate::analysis::logcorr::{Variant, scan_logcorr_mode};
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::{Table, TableError};

/// `[logcorr]` in pipeline.toml; `[fits]` (grid, φ window, optimiser)
/// arrives as its field `fits` (see `config::EXTENDS`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Iterate the selection with the fitted parameters (c₂ included)
    /// instead of the paper's single selection from the plain fit's window.
    pub iterate: bool,
    /// The `[fits]` settings.
    pub fits: FitsSettings,
}

/// The stage.
pub struct Logcorr;

impl Stage for Logcorr {
    type Settings = Settings;
    const NAME: &'static str = names::LOGCORR;
    /// 3.2.0: `poor_fit` verdicts and errors scaled by √χ²_dof.
    /// 3.3.0: `chi2`, `dof`, `p_value` columns (the verdict's test, shown).
    const VERSION: &'static str = "3.3.0";
    const SETTINGS: &'static str = "logcorr";
    const INPUTS: &'static [&'static str] = &[names::AVERAGES, names::FITS_PLAIN];

    fn validate(&self, s: &Settings) -> Result<(), String> {
        s.fits.check().map_err(|e| format!("fits.{e}"))
    }

    fn run(&self, ctx: &Context<'_>, settings: &Settings) -> Result<Vec<Table>, StageError> {
        let s = &settings.fits;
        let data = FitData::read(ctx, s)?;
        let avgs = &data.rows;
        let plain =
            PlainStarts::read(ctx.table(names::FITS_PLAIN)?).map_err(|e| ctx.table_error(e))?;
        let scan = s.scan();
        let mut rows: Vec<(Variant, FitRow)> = Vec::new();
        for obs in Observable::ALL {
            let pts = DataPoint::from_averages(avgs, obs);
            let lookup = |w: &Window| plain.exact(obs, w);
            for v in Variant::ALL {
                rows.extend(
                    scan_logcorr_mode(v, &pts, obs, &lookup, settings.iterate, &scan)
                        .into_iter()
                        .map(|r| (v, r)),
                );
            }
        }
        let mut t = table(&rows).map_err(|e| ctx.table_error(e))?;
        data.annotate(&mut t);
        if !rows.iter().any(|(_, r)| r.converged()) {
            t.set_reason(format!(
                "none of the {} log-correction fits converged ({} averages; e.g. {})",
                rows.len(),
                avgs.len(),
                rows.first()
                    .map_or_else(|| "no windows".to_owned(), |(_, r)| r.status())
            ));
        }
        Ok(vec![t])
    }
}

fn table(rows: &[(Variant, FitRow)]) -> Result<Table, TableError> {
    let nan = Estimate {
        value: f64::NAN,
        err: f64::NAN,
    };
    let par = |name: &str| -> Vec<Estimate> {
        rows.iter()
            .map(|(_, r)| r.param(name).unwrap_or(nan))
            .collect()
    };
    let mut c = Cols::new("logcorr")
        .s(
            "variant",
            "free; oh_fixed (q = 1/zν = 0.4); degiuli_fixed (q = 1/zν = 2/6.7)",
            rows.iter().map(|(v, _)| v.name().to_owned()).collect(),
        )
        .s(
            "observable",
            "p or sigma",
            rows.iter()
                .map(|(_, r)| r.observable.name().to_owned())
                .collect(),
        )
        .f(
            "gdot_max",
            "1/tau_e",
            "window: γ̇ ≤ gdot_max",
            rows.iter().map(|(_, r)| r.gdot_max).collect(),
        )
        .f(
            "x_max",
            "1",
            "window: |x| ≤ x_max",
            rows.iter().map(|(_, r)| r.x_max).collect(),
        )
        .u(
            "n_points",
            "points in the chosen fit",
            rows.iter().map(|(_, r)| r.n_points() as u64).collect(),
        )
        .f(
            "chi2_dof",
            "1",
            "χ² per degree of freedom",
            rows.iter()
                .map(|(_, r)| r.chi2_dof().unwrap_or(f64::NAN))
                .collect(),
        )
        .f(
            "chi2",
            "1",
            "χ² at the minimum",
            rows.iter()
                .map(|(_, r)| r.fit.chi2().unwrap_or(f64::NAN))
                .collect(),
        )
        .u(
            "dof",
            "degrees of freedom: n_points − free parameters (q and 1/zν held in the fixed variants)",
            rows.iter().map(|(_, r)| r.dof() as u64).collect(),
        )
        .f(
            "p_value",
            "1",
            "P(χ² ≥ chi2) at dof: below min_p_value the verdict is poor_fit",
            rows.iter().map(|(_, r)| r.p_value()).collect(),
        )
        .b(
            "converged",
            "converged and well conditioned",
            rows.iter().map(|(_, r)| r.converged()).collect(),
        );
    for (name, desc) in [
        ("phiJ", "φ_J"),
        ("q", "q = y/zν"),
        ("inv_znu", "1/zν"),
        ("c1", "c₁, log exponent of the amplitude"),
        ("c2", "c₂, log exponent of the scaling variable"),
    ] {
        let e = par(name);
        c = c.f(name, "1", desc, e.iter().map(|e| e.value).collect()).f(
            &format!("{name}_err"),
            "1",
            "standard error (0 when held fixed)",
            e.iter().map(|e| e.err).collect(),
        );
    }
    let beta: Vec<Estimate> = rows.iter().map(|(_, r)| r.beta().unwrap_or(nan)).collect();
    let y: Vec<Estimate> = rows.iter().map(|(_, r)| r.y().unwrap_or(nan)).collect();
    c.f("beta", "1", "β = (2 − q)/(1/zν)", beta.iter().map(|e| e.value).collect())
        .f("beta_err", "1", "standard error of β (full covariance)", beta.iter().map(|e| e.err).collect())
        .f("y", "1", "y = q/(1/zν)", y.iter().map(|e| e.value).collect())
        .f("y_err", "1", "standard error of y (full covariance)", y.iter().map(|e| e.err).collect())
        .s("status", "fit status from fit::lm", rows.iter().map(|(_, r)| r.status()).collect())
        .s(
            "verdict",
            "ok (a result), not_self_consistent, implausible (φ_J outside its points' φ, q or 1/zν of the wrong sign or with error above its value), not_converged",
            rows.iter().map(|(_, r)| r.verdict().0.label().to_owned()).collect(),
        )
        .s(
            "verdict_reason",
            "why the verdict is not ok (empty for ok)",
            rows.iter().map(|(_, r)| r.verdict().1).collect(),
        )
        .s(
            "selection",
            "how the self-consistent selection ended",
            rows.iter().map(|(_, r)| r.selection.label()).collect(),
        )
        .u(
            "n_fits",
            "fits in the selection loop",
            rows.iter()
                .map(|(_, r)| r.n_fits as u64)
                .collect(),
        )
        .u(
            "starts_agreed",
            "of the two starts per selection (previous, re-seeded polynomial), how many reached the best χ²",
            rows.iter()
                .map(|(_, r)| r.starts_agreed as u64)
                .collect(),
        )
        .done()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::stages::fits_plain::FitsPlain;
    use crate::pipeline::stages::test_support::{averages, run_stage};
    use std::collections::BTreeMap;

    #[test]
    fn logcorr_stage_has_design_columns_and_explains_no_data() {
        // Hard-core averages lie far outside the φ window [0.838, 0.846]:
        // every window is empty, the table says so.
        let avg = [averages(false)];
        let plain = run_stage(
            &FitsPlain,
            BTreeMap::from([("averages".to_string(), &avg[..])]),
        );
        let out = run_stage(
            &Logcorr,
            BTreeMap::from([
                ("averages".to_string(), &avg[..]),
                ("fits_plain".to_string(), &plain[..]),
            ]),
        );
        let t = &out[0];
        for c in [
            "variant",
            "observable",
            "gdot_max",
            "x_max",
            "n_points",
            "chi2_dof",
            "converged",
            "phiJ",
            "phiJ_err",
            "q",
            "q_err",
            "inv_znu",
            "inv_znu_err",
            "c1",
            "c1_err",
            "c2",
            "c2_err",
        ] {
            assert!(t.has_column(c), "missing {c}");
        }
        // 2 observables × 3 variants × 8 × 4 windows.
        assert_eq!(t.n_rows(), 192);
        assert!(
            t.reason().is_some_and(|r| r.contains("converged")),
            "{:?}",
            t.reason()
        );
    }
}
