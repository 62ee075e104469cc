//! Stage `logcorr` (Appendix B, Figs. fA1–fA4): the log-correction form
//! p = γ̇^q |ln γ̇|^{c₁} f̃(δφ/(γ̇^{1/zν}|ln γ̇|^{c₂})) in three variants (all
//! free; q = 1/zν = 0.4; q = 1/zν = 2/6.7) over the plain fits' window grid,
//! each window started from the plain fit of the same window with c₁ = c₂ = 0.
//!
//! The plain fits used as starts are recomputed here from the averages with
//! the same grid (the plain scan is deterministic, so they equal the
//! `fits_plain` stage's whenever `[logcorr]` and `[fits]` hold the same grid;
//! recomputing keeps this stage independent of that table's layout). The
//! defaults of `[logcorr]` are the paper's grid, as are those of `[fits]`.
//!
//! Table `logcorr` (`logcorr.csv`): DESIGN's columns
//! `variant,observable,gdot_max,x_max,n_points,chi2_dof,converged,phiJ,phiJ_err,
//! q,q_err,inv_znu,inv_znu_err,c1,c1_err,c2,c2_err`, then β and y (with errors
//! from the full covariance; the pinned exponents have error 0), the fit
//! `status`, the self-consistent `selection`, and the start bookkeeping.

use serde::{Deserialize, Serialize};

use super::hardcore::Cols;
use crate::analysis::average::Observable;
use crate::analysis::fit::model::{DataPoint, InitialGuess};
use crate::analysis::fit::row::{Estimate, FitRow};
use crate::analysis::fit::scan::{ScanSettings, scan_plain};
use crate::analysis::logcorr::{Variant, scan_logcorr};
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::{Table, TableError};

/// `[logcorr]` in pipeline.toml: the window grid and the starts of the
/// plain fits that seed each window. Defaults: the paper's.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// γ̇_max of the windows.
    pub gdot_max: Vec<f64>,
    /// x_max of the windows.
    pub x_max: Vec<f64>,
    /// Smallest φ fitted.
    pub phi_min: f64,
    /// Largest φ fitted.
    pub phi_max: f64,
    /// φ_J start of the plain fits.
    pub phi_j: f64,
    /// q start of the plain fits.
    pub q: f64,
    /// 1/zν start of the plain fits.
    pub inv_znu: f64,
    /// Most fits in one self-consistent selection.
    pub max_fits: usize,
}

impl Default for Settings {
    fn default() -> Self {
        let d = ScanSettings::default();
        Settings {
            gdot_max: d.gdot_max,
            x_max: d.x_max,
            phi_min: d.phi_min,
            phi_max: d.phi_max,
            phi_j: d.guess.phi_j,
            q: d.guess.q,
            inv_znu: d.guess.inv_znu,
            max_fits: d.max_fits,
        }
    }
}

impl Settings {
    fn scan(&self) -> ScanSettings {
        ScanSettings {
            gdot_max: self.gdot_max.clone(),
            x_max: self.x_max.clone(),
            phi_min: self.phi_min,
            phi_max: self.phi_max,
            guess: InitialGuess {
                phi_j: self.phi_j,
                q: self.q,
                inv_znu: self.inv_znu,
                ..InitialGuess::default()
            },
            max_fits: self.max_fits,
            ..ScanSettings::default()
        }
    }
}

/// The stage.
pub struct Logcorr;

impl Stage for Logcorr {
    type Settings = Settings;
    const NAME: &'static str = "logcorr";
    const VERSION: &'static str = "1.0.0";
    const SETTINGS: &'static str = "logcorr";
    const INPUTS: &'static [&'static str] = &["averages"];

    fn validate(&self, s: &Settings) -> Result<(), String> {
        if s.gdot_max.is_empty() || s.gdot_max.iter().any(|g| !(g.is_finite() && *g > 0.0)) {
            return Err("gdot_max: need at least one value, each finite and > 0".into());
        }
        if s.x_max.is_empty() || s.x_max.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return Err("x_max: need at least one value, each finite and > 0".into());
        }
        if !(s.phi_min.is_finite() && s.phi_max.is_finite() && s.phi_min < s.phi_max) {
            return Err(format!(
                "phi_min = {} must be < phi_max = {}",
                s.phi_min, s.phi_max
            ));
        }
        if s.max_fits == 0 {
            return Err("max_fits must be >= 1".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &Context<'_>, s: &Settings) -> Result<Vec<Table>, StageError> {
        let avgs = ctx.averages()?;
        let scan = s.scan();
        let mut rows: Vec<(Variant, FitRow)> = Vec::new();
        for obs in Observable::ALL {
            let pts = DataPoint::from_averages(&avgs, obs);
            let plain = scan_plain(&pts, obs, &scan);
            for v in Variant::ALL {
                rows.extend(
                    scan_logcorr(v, &pts, obs, &plain, &scan)
                        .into_iter()
                        .map(|r| (v, r)),
                );
            }
        }
        let mut t = table(&rows).map_err(|e| ctx.table_error(e))?;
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
            rows.iter()
                .map(|(_, r)| {
                    #[allow(clippy::cast_possible_truncation)] // a point count
                    let n = r.n_points() as u64;
                    n
                })
                .collect(),
        )
        .f(
            "chi2_dof",
            "1",
            "χ² per degree of freedom",
            rows.iter()
                .map(|(_, r)| r.chi2_dof().unwrap_or(f64::NAN))
                .collect(),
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
            "selection",
            "how the self-consistent selection ended",
            rows.iter().map(|(_, r)| r.selection.label()).collect(),
        )
        .u(
            "n_fits",
            "fits in the selection loop",
            rows.iter()
                .map(|(_, r)| {
                    #[allow(clippy::cast_possible_truncation)] // small counts
                    let n = r.n_fits as u64;
                    n
                })
                .collect(),
        )
        .u(
            "starts_agreed",
            "of the two starts per selection (previous, re-seeded polynomial), how many reached the best χ²",
            rows.iter()
                .map(|(_, r)| {
                    #[allow(clippy::cast_possible_truncation)] // small counts
                    let n = r.starts_agreed as u64;
                    n
                })
                .collect(),
        )
        .done()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::stages::hardcore::tests::{averages, run_stage};
    use std::collections::BTreeMap;

    #[test]
    fn logcorr_stage_has_design_columns_and_explains_no_data() {
        // Hard-core averages lie far outside the φ window [0.838, 0.846]:
        // every window is empty, the table says so.
        let avg = [averages(false)];
        let out = run_stage(
            &Logcorr,
            BTreeMap::from([("averages".to_string(), &avg[..])]),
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
        // 3 variants × 2 observables × 8 × 4 windows.
        assert_eq!(t.n_rows(), 192);
        assert!(
            t.reason().is_some_and(|r| r.contains("converged")),
            "{:?}",
            t.reason()
        );
    }
}
