//! Stage `fits_plain` (paper, "Without corrections-to-scaling", Eq.
//! escalfun): p, σ = γ̇^q exp(Σ_{n=0..5} aₙxⁿ), x = (φ − φ_J)/γ̇^{1/zν}, fitted
//! to p and to σ separately over the window grid of `[fits]`, each window
//! with the self-consistent selection of `analysis::fit::select`.
//!
//! Table `fits_plain` (`fits_plain.csv`), one row per (observable, γ̇_max,
//! x_max), observable-major: DESIGN's columns
//! `observable,gdot_max,x_max,n_points,chi2_dof,converged,phiJ,phiJ_err,q,q_err,
//! inv_znu,inv_znu_err,beta,beta_err,y,y_err`, then `status` (the LM outcome),
//! `selection` (`converged`, `cycle(k)`, `max_iter`, `diverged`, `unstable` (corrected fit: no damped step kept enough points), `failed`),
//! `n_fits`, `starts`, `starts_agreed`, `condition` (column-equilibrated
//! condition number of JᵀWJ), `chi2`, and every remaining parameter with its
//! error (`a0`, `a0_err`, …). A window without numbers has NaN values and
//! `converged = false`; `converged` is true only for a converged,
//! well-conditioned fit with a self-consistent selection.
//!
//! Table `fits_plain_covariance`: the full covariance (JᵀWJ)⁻¹ of every
//! window with numbers, long format `observable,gdot_max,x_max,row,col,cov`
//! (parameter names in `row`/`col`), not rescaled by χ²_dof.

use serde::{Deserialize, Serialize};

use super::hardcore::Cols;
use crate::analysis::average::Observable;
use crate::analysis::fit::lm::LmSettings;
use crate::analysis::fit::model::{DataPoint, InitialGuess};
use crate::analysis::fit::row::{Estimate, FitRow};
use crate::analysis::fit::scan::{ScanSettings, scan_plain};
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::{Table, TableError};

/// `[fits]` in pipeline.toml, shared by `fits_plain` and `fits_corrected`.
/// Defaults: the paper's grid and φ window, its final exponents as starts
/// (Table I), a₀ from the data, MINPACK's tolerances.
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
    /// φ_J start.
    pub phi_j: f64,
    /// q start.
    pub q: f64,
    /// 1/zν start.
    pub inv_znu: f64,
    /// ω/z start of the corrected fit (one of its starts).
    pub omega_z: f64,
    /// a₀ start; absent = from the data (log-space polynomial fit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub a0: Option<f64>,
    /// Most fits in one self-consistent selection.
    pub max_fits: usize,
    /// Extra ω/z starts of the corrected fit.
    pub omega_starts: Vec<f64>,
    /// Bracket `[lo, hi]` of the χ² profile over ω/z that seeds one start.
    pub omega_profile: [f64; 2],
    /// ω/z outside `[lo, hi]` is flagged unresolved.
    pub omega_plausible: [f64; 2],
    /// Starts agree when their χ² differ by at most this.
    pub agree_chi2: f64,
    /// MINPACK `ftol`.
    pub ftol: f64,
    /// MINPACK `xtol`.
    pub xtol: f64,
    /// MINPACK `gtol`.
    pub gtol: f64,
    /// Evaluation budget factor: `patience·(n_free + 1)` evaluations.
    pub patience: usize,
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
            omega_z: d.guess.omega_z,
            a0: d.guess.a0,
            max_fits: d.max_fits,
            omega_starts: d.omega_starts,
            omega_profile: [d.omega_profile.0, d.omega_profile.1],
            omega_plausible: [d.omega_plausible.0, d.omega_plausible.1],
            agree_chi2: d.agree_chi2,
            ftol: d.lm.ftol,
            xtol: d.lm.xtol,
            gtol: d.lm.gtol,
            patience: d.lm.patience,
        }
    }
}

impl Settings {
    /// The analysis crate's settings.
    #[must_use]
    pub fn scan(&self) -> ScanSettings {
        ScanSettings {
            gdot_max: self.gdot_max.clone(),
            x_max: self.x_max.clone(),
            phi_min: self.phi_min,
            phi_max: self.phi_max,
            guess: InitialGuess {
                phi_j: self.phi_j,
                q: self.q,
                inv_znu: self.inv_znu,
                omega_z: self.omega_z,
                a0: self.a0,
            },
            lm: LmSettings {
                ftol: self.ftol,
                xtol: self.xtol,
                gtol: self.gtol,
                patience: self.patience,
                ..LmSettings::default()
            },
            max_fits: self.max_fits,
            omega_starts: self.omega_starts.clone(),
            omega_profile: (self.omega_profile[0], self.omega_profile[1]),
            omega_plausible: (self.omega_plausible[0], self.omega_plausible[1]),
            agree_chi2: self.agree_chi2,
        }
    }

    /// Range checks; messages name the field.
    pub fn check(&self) -> Result<(), String> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if self.gdot_max.is_empty() || !self.gdot_max.iter().all(|g| pos(*g)) {
            return Err("gdot_max: need at least one value, each finite and > 0".into());
        }
        if self.x_max.is_empty() || !self.x_max.iter().all(|x| pos(*x)) {
            return Err("x_max: need at least one value, each finite and > 0".into());
        }
        if !(self.phi_min.is_finite() && self.phi_max.is_finite() && self.phi_min < self.phi_max) {
            return Err(format!(
                "phi_min = {} must be < phi_max = {}",
                self.phi_min, self.phi_max
            ));
        }
        for (name, v) in [
            ("phi_j", self.phi_j),
            ("q", self.q),
            ("inv_znu", self.inv_znu),
            ("omega_z", self.omega_z),
        ] {
            if !v.is_finite() {
                return Err(format!("{name} = {v} must be finite"));
            }
        }
        if !pos(self.inv_znu) {
            return Err(format!("inv_znu = {} must be > 0", self.inv_znu));
        }
        if self.a0.is_some_and(|a| !a.is_finite()) {
            return Err("a0 must be finite".into());
        }
        if self.max_fits == 0 {
            return Err("max_fits must be >= 1".into());
        }
        if !self.omega_starts.iter().all(|w| w.is_finite()) {
            return Err("omega_starts: every value must be finite".into());
        }
        for (name, [lo, hi]) in [
            ("omega_profile", self.omega_profile),
            ("omega_plausible", self.omega_plausible),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(format!("{name} = [{lo}, {hi}] must be finite with lo < hi"));
            }
        }
        if !(self.agree_chi2.is_finite() && self.agree_chi2 >= 0.0) {
            return Err(format!(
                "agree_chi2 = {} must be finite and >= 0",
                self.agree_chi2
            ));
        }
        self.scan().lm.validate().map_err(|e| e.to_string())
    }
}

/// The stage.
pub struct FitsPlain;

impl Stage for FitsPlain {
    type Settings = Settings;
    const NAME: &'static str = "fits_plain";
    const VERSION: &'static str = "1.0.0";
    const SETTINGS: &'static str = "fits";
    const INPUTS: &'static [&'static str] = &["averages"];

    fn validate(&self, s: &Settings) -> Result<(), String> {
        s.check()
    }

    fn run(&self, ctx: &Context<'_>, s: &Settings) -> Result<Vec<Table>, StageError> {
        let avgs = ctx.averages()?;
        let scan = s.scan();
        let mut rows = Vec::new();
        for obs in Observable::ALL {
            let pts = DataPoint::from_averages(&avgs, obs);
            rows.extend(scan_plain(&pts, obs, &scan));
        }
        let mut t = fit_table(Self::NAME, &rows, false).map_err(|e| ctx.table_error(e))?;
        explain_if_empty(&mut t, &rows, avgs.len());
        let cov = covariance_table(&format!("{}_covariance", Self::NAME), &rows)
            .map_err(|e| ctx.table_error(e))?;
        Ok(vec![t, cov])
    }
}

/// A reason on the table when no window gave a result.
pub(crate) fn explain_if_empty(t: &mut Table, rows: &[FitRow], n_averages: usize) {
    if !rows.iter().any(FitRow::converged) {
        t.set_reason(format!(
            "none of the {} windows gave a converged, self-consistent fit ({} averages; first window: {})",
            rows.len(),
            n_averages,
            rows.first().map_or_else(|| "no windows".to_owned(), FitRow::status)
        ));
    }
}

fn count(v: usize) -> u64 {
    v as u64
}

/// The per-window table shared by `fits_plain` and `fits_corrected`.
pub(crate) fn fit_table(name: &str, rows: &[FitRow], corrected: bool) -> Result<Table, TableError> {
    let nan = Estimate {
        value: f64::NAN,
        err: f64::NAN,
    };
    let est = |f: &dyn Fn(&FitRow) -> Option<Estimate>| -> Vec<Estimate> {
        rows.iter().map(|r| f(r).unwrap_or(nan)).collect()
    };
    let mut c = Cols::new(name)
        .s(
            "observable",
            "p or sigma",
            rows.iter()
                .map(|r| r.observable.name().to_owned())
                .collect(),
        )
        .f(
            "gdot_max",
            "1/tau_e",
            "window: γ̇ ≤ gdot_max",
            rows.iter().map(|r| r.gdot_max).collect(),
        )
        .f(
            "x_max",
            "1",
            "window: |x| ≤ x_max under the fitted φ_J, 1/zν",
            rows.iter().map(|r| r.x_max).collect(),
        )
        .u(
            "n_points",
            "points in the chosen fit",
            rows.iter().map(|r| count(r.n_points())).collect(),
        )
        .f(
            "chi2_dof",
            "1",
            "χ²/(n_points − n_params)",
            rows.iter()
                .map(|r| r.chi2_dof().unwrap_or(f64::NAN))
                .collect(),
        )
        .b(
            "converged",
            "LM converged, JᵀWJ well conditioned, selection self-consistent",
            rows.iter().map(FitRow::converged).collect(),
        );
    let mut main: Vec<(&str, &str, Vec<Estimate>)> = vec![
        ("phiJ", "φ_J", est(&|r| r.param("phiJ"))),
        ("q", "q = y/zν", est(&|r| r.param("q"))),
        ("inv_znu", "1/zν", est(&|r| r.param("inv_znu"))),
        ("beta", "β = (2 − q)/(1/zν)", est(&FitRow::beta)),
        ("y", "y = q/(1/zν)", est(&FitRow::y)),
    ];
    if corrected {
        main.push((
            "omega_z",
            "ω/z, correction-to-scaling exponent",
            est(&|r| r.param("omega_z")),
        ));
        main.push(("omega_nu", "ων = (ω/z)/(1/zν)", est(&FitRow::omega_nu)));
    }
    for (col, desc, e) in &main {
        c = c
            .f(col, "1", desc, e.iter().map(|e| e.value).collect())
            .f(
                &format!("{col}_err"),
                "1",
                "standard error from (JᵀWJ)⁻¹ (full covariance for derived exponents), not rescaled by χ²_dof",
                e.iter().map(|e| e.err).collect(),
            );
    }
    c = c
        .s("status", "LM outcome: converged(reason), not_converged(reason), ill_conditioned(cond), failed: why", rows.iter().map(FitRow::status).collect())
        .s(
            "selection",
            "self-consistent selection: converged, cycle(k) (member with most points, then lowest χ²_dof), max_iter, diverged, unstable (damped corrected reselection found no acceptable step), failed",
            rows.iter().map(|r| r.selection.label()).collect(),
        )
        .u("n_fits", "fits in the selection loop", rows.iter().map(|r| count(r.n_fits)).collect())
        .u("starts", "starts tried on the first selection", rows.iter().map(|r| count(r.starts)).collect())
        .u("starts_agreed", "starts that reached the best χ² (within agree_chi2)", rows.iter().map(|r| count(r.starts_agreed)).collect())
        .f(
            "condition",
            "1",
            "condition number of JᵀWJ with parameters scaled to unit column norm",
            rows.iter().map(|r| r.fit.outcome.as_ref().map_or(f64::NAN, |s| s.condition)).collect(),
        )
        .f("chi2", "1", "χ² at the minimum", rows.iter().map(|r| r.fit.chi2().unwrap_or(f64::NAN)).collect());
    if corrected {
        c = c.b(
            "omega_resolved",
            "ω/z inside omega_plausible and larger than its error",
            rows.iter()
                .map(|r| r.omega_resolved == Some(true))
                .collect(),
        );
    }
    let names: Vec<&'static str> = rows
        .first()
        .map(|r| r.param_names.clone())
        .unwrap_or_default();
    for n in names
        .iter()
        .filter(|n| !matches!(**n, "phiJ" | "q" | "inv_znu" | "omega_z"))
    {
        let e = est(&|r| r.param(n));
        c = c
            .f(
                n,
                "1",
                "scaling-function coefficient",
                e.iter().map(|e| e.value).collect(),
            )
            .f(
                &format!("{n}_err"),
                "1",
                "its standard error",
                e.iter().map(|e| e.err).collect(),
            );
    }
    c.done()
}

/// Long-format covariance of every window that has numbers.
pub(crate) fn covariance_table(name: &str, rows: &[FitRow]) -> Result<Table, TableError> {
    let (mut obs, mut g, mut x, mut ri, mut ci, mut v) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    for r in rows {
        let Ok(s) = &r.fit.outcome else { continue };
        for (i, a) in r.param_names.iter().enumerate() {
            for (j, b) in r.param_names.iter().enumerate() {
                obs.push(r.observable.name().to_owned());
                g.push(r.gdot_max);
                x.push(r.x_max);
                ri.push((*a).to_owned());
                ci.push((*b).to_owned());
                v.push(s.cov(i, j));
            }
        }
    }
    Cols::new(name)
        .s("observable", "p or sigma", obs)
        .f("gdot_max", "1/tau_e", "window γ̇_max", g)
        .f("x_max", "1", "window x_max", x)
        .s("row", "parameter of the row", ri)
        .s("col", "parameter of the column", ci)
        .f(
            "cov",
            "1",
            "(JᵀWJ)⁻¹ element, not rescaled by χ²_dof; 0 for held parameters",
            v,
        )
        .done()
}
