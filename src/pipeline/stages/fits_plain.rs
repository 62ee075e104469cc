//! Stage `fits_plain` (paper, "Without corrections-to-scaling", Eq.
//! escalfun): p, σ = γ̇^q exp(Σ_{n=0..5} aₙxⁿ), x = (φ − φ_J)/γ̇^{1/zν}, fitted
//! to p and to σ separately over the window grid of `[fits]`, each window
//! with the self-consistent selection of `analysis::fit::select`.
//!
//! Table `fits_plain` (`fits_plain.csv`), one row per (observable, γ̇_max,
//! x_max), observable-major: the contract columns
//! `observable,gdot_max,x_max,n_points,chi2_dof,converged,phiJ,phiJ_err,q,q_err,
//! inv_znu,inv_znu_err,beta,beta_err,y,y_err`, then `status` (the LM outcome),
//! `selection` (`converged`, `cycle(k)`, `max_iter`, `diverged`, `unstable` (corrected fit: no damped step kept enough points), `failed`),
//! `verdict` (`ok`, `not_self_consistent`, `implausible`, `not_converged`:
//! only `ok` windows are results) and `verdict_reason`, `cycle_spread`,
//! `n_fits`, `starts`, `starts_agreed`, `condition` (column-equilibrated
//! condition number of JᵀWJ), `chi2`, and every remaining parameter with its
//! error (`a0`, `a0_err`, …). A window without numbers has NaN values and
//! `converged = false`; `converged` is true only for a converged,
//! well-conditioned fit with a self-consistent selection.
//!
//! After the main columns, `<param>_narrow`: each `ok` window refitted on the
//! middle of the φ range (the paper's narrower-φ-window check), NaN unless
//! that refit is itself a result; `narrow_verdict` its verdict. Only the
//! campaign's main N (`[fits] n`) is fitted, and `steady == false` averages
//! are left out unless `include_unsteady`; metadata `N`, `rows_other_N`,
//! `rows_unsteady` say what was fitted.
//!
//! Table `fits_plain_covariance`: the full covariance (JᵀWJ)⁻¹ of every
//! window with numbers, long format `observable,gdot_max,x_max,row,col,cov`
//! (parameter names in `row`/`col`), not rescaled by χ²_dof.

use super::names;
use serde::{Deserialize, Serialize};

use super::columns::{Cols, count};
use crate::analysis::average::main_n;
use crate::analysis::average::{Average, Observable};
use crate::analysis::fit::lm::LmSettings;
use crate::analysis::fit::model::{DataPoint, InitialGuess, Plain, ScalingModel};
use crate::analysis::fit::row::{Estimate, FitRow};
use crate::analysis::fit::scan::{ScanSettings, narrow_refits, scan_plain};
use crate::analysis::fit::select::Window;
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::{Table, TableError};

/// `[fits]` in pipeline.toml, shared by `fits_plain` and `fits_corrected`.
/// Defaults: the paper's grid and φ window, its final exponents as starts
/// (Table I), a₀ from the data, MINPACK's tolerances.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitsSettings {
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
    /// System size fitted; 0 = the campaign's main N (the one with the most
    /// state points, ties → the larger). The paper fits one N: other sizes
    /// belong to the finite-size stage, and at φ ≈ φ_J a small N is off by
    /// far more than the errors.
    pub n: u64,
    /// Fit the averages the exclusion rule leaves out (not steady, or no
    /// blocking plateau) as well. Off by default: a run still relaxing is
    /// not a steady-state point, and an error without a plateau is a lower
    /// bound.
    pub include_unsteady: bool,
    /// The narrower-φ-window check (paper l. 409): each result window is
    /// refitted with this fraction of the φ span cut from either end (0.25:
    /// the middle half); the `*_narrow` columns, audited by `stability`.
    pub narrow_phi_fraction: f64,
    /// A window whose χ² p-value at its degrees of freedom is below this
    /// is `poor_fit`: shown, never a result.
    pub min_p_value: f64,
}

impl Default for FitsSettings {
    fn default() -> Self {
        let d = ScanSettings::default();
        FitsSettings {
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
            n: 0,
            include_unsteady: false,
            narrow_phi_fraction: 0.25,
            min_p_value: d.min_p_value,
        }
    }
}

impl FitsSettings {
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
            min_p_value: self.min_p_value,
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
        if !(self.narrow_phi_fraction.is_finite()
            && self.narrow_phi_fraction > 0.0
            && self.narrow_phi_fraction < 0.5)
        {
            return Err(format!(
                "narrow_phi_fraction = {} must lie in (0, 0.5)",
                self.narrow_phi_fraction
            ));
        }
        if !crate::analysis::gof::valid_min_p(self.min_p_value) {
            return Err(format!(
                "min_p_value = {} must be a probability in (0, 1)",
                self.min_p_value
            ));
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
    type Settings = FitsSettings;
    const NAME: &'static str = names::FITS_PLAIN;
    /// 3.0.0: verdict `poor_fit` (χ² p-value below `min_p_value`), every
    /// error scaled by √χ²_dof where it exceeds 1 (`err_scale`), `dof`,
    /// `p_value`, and windows with one point set sharing one fit
    /// (`same_points_as`).
    const VERSION: &'static str = "3.0.0";
    const SETTINGS: &'static str = "fits";
    const INPUTS: &'static [&'static str] = &[names::AVERAGES];

    fn validate(&self, s: &FitsSettings) -> Result<(), String> {
        s.check()
    }

    fn run(&self, ctx: &Context<'_>, s: &FitsSettings) -> Result<Vec<Table>, StageError> {
        let data = FitData::read(ctx, s)?;
        let avgs = &data.rows;
        let scan = s.scan();
        let mut rows = Vec::new();
        let mut narrow = Vec::new();
        for obs in Observable::ALL {
            let pts = DataPoint::from_averages(avgs, obs);
            let r = scan_plain(&pts, obs, &scan);
            narrow.extend(narrow_refits(false, &pts, &r, s.narrow_phi_fraction, &scan));
            rows.extend(r);
        }
        let mut t =
            fit_table(Self::NAME, &rows, false, Some(&narrow)).map_err(|e| ctx.table_error(e))?;
        explain_if_empty(&mut t, &rows, avgs.len());
        data.annotate(&mut t);
        let cov = covariance_table(&format!("{}_covariance", Self::NAME), &rows)
            .map_err(|e| ctx.table_error(e))?;
        Ok(vec![t, cov])
    }
}

/// The averages a scaling fit sees: one system size, the rows the one
/// exclusion rule keeps (unless `include_unsteady`), with what was left out
/// for the metadata.
pub(crate) struct FitData {
    /// The rows fitted.
    pub(crate) rows: Vec<Average>,
    /// Their N (0 when there are no averages).
    pub(crate) n: u64,
    /// Rows of other N left out.
    pub(crate) other_n: usize,
    /// Rows of this N left out as not steady.
    pub(crate) unsteady: usize,
    /// Rows of this N left out for want of a blocking plateau.
    pub(crate) no_plateau: usize,
}

impl FitData {
    /// Reads `averages` and keeps N = `s.n` (0: the main N) and, unless
    /// `s.include_unsteady`, the rows the exclusion rule keeps.
    pub(crate) fn read(ctx: &Context<'_>, s: &FitsSettings) -> Result<Self, StageError> {
        let t = ctx.table(names::AVERAGES)?;
        let all = ctx.averages()?;
        let flags = super::usable_flags(t).map_err(|e| ctx.table_error(e))?;
        Ok(Self::select(&all, &flags, s.n, s.include_unsteady))
    }

    /// The selection of [`FitData::read`] on rows already parsed.
    pub(crate) fn select(
        all: &[Average],
        flags: &[Option<crate::analysis::average::Exclusion>],
        n: u64,
        include_unsteady: bool,
    ) -> Self {
        use crate::analysis::average::Exclusion;
        let n = if n > 0 { n } else { main_n(all).unwrap_or(0) };
        let mut out = FitData {
            rows: Vec::new(),
            n,
            other_n: 0,
            unsteady: 0,
            no_plateau: 0,
        };
        for (a, f) in all.iter().zip(flags) {
            if a.n != n {
                out.other_n += 1;
                continue;
            }
            match f {
                Some(Exclusion::Unsteady) if !include_unsteady => out.unsteady += 1,
                Some(Exclusion::NoPlateau) if !include_unsteady => out.no_plateau += 1,
                _ => out.rows.push(*a),
            }
        }
        out
    }

    /// Records N and the rows left out in the table's metadata (`N`,
    /// `rows_other_N`, `rows_unsteady`, `rows_no_plateau`).
    pub(crate) fn annotate(&self, t: &mut Table) {
        t.set_meta("N", self.n.to_string());
        t.set_meta("rows_other_N", self.other_n.to_string());
        t.set_meta("rows_unsteady", self.unsteady.to_string());
        t.set_meta("rows_no_plateau", self.no_plateau.to_string());
    }
}

/// A reason on the table when no window gave a result.
pub(crate) fn explain_if_empty(t: &mut Table, rows: &[FitRow], n_averages: usize) {
    if !rows.iter().any(FitRow::is_ok) {
        let mut by: std::collections::BTreeMap<&str, usize> = std::collections::BTreeMap::new();
        for r in rows {
            *by.entry(r.verdict().0.label()).or_default() += 1;
        }
        let counts = by
            .iter()
            .map(|(v, n)| format!("{n} {v}"))
            .collect::<Vec<_>>()
            .join(", ");
        t.set_reason(format!(
            "none of the {} windows is a result ({counts}; {n_averages} averages; first window: {})",
            rows.len(),
            rows.first().map_or_else(|| "no windows".to_owned(), FitRow::status)
        ));
    }
}

/// The plain fits' parameter vectors (`phiJ, q, inv_znu, a0..a5`) by
/// observable and window, read back from the `fits_plain` table by contract
/// column names: the starts of the `fits_corrected` and `logcorr` scans.
pub(crate) struct PlainStarts {
    /// (observable, γ̇_max bits, x_max bits, parameters).
    rows: Vec<(String, u64, u64, Vec<f64>)>,
}

impl PlainStarts {
    pub(crate) fn read(t: &Table) -> Result<Self, TableError> {
        let obs = t.str("observable")?;
        let g = t.f64("gdot_max")?;
        let x = t.f64("x_max")?;
        let cols: Vec<&[f64]> = Plain
            .param_names()
            .iter()
            .map(|n| t.f64(n))
            .collect::<Result<_, _>>()?;
        let rows = (0..t.n_rows())
            .map(|i| {
                (
                    obs[i].clone(),
                    g[i].to_bits(),
                    x[i].to_bits(),
                    cols.iter().map(|c| c[i]).collect(),
                )
            })
            .collect();
        Ok(PlainStarts { rows })
    }

    /// The plain fit of exactly this window (NaN vectors included: the
    /// caller's scan decides what a failed start means).
    pub(crate) fn exact(&self, obs: Observable, w: &Window) -> Option<Vec<f64>> {
        self.rows
            .iter()
            .find(|(o, g, x, _)| {
                o == obs.name() && *g == w.gdot_max.to_bits() && *x == w.x_max.to_bits()
            })
            .map(|(_, _, _, p)| p.clone())
    }

    /// The plain fit of the same window, or — the corrected grid being its
    /// own — of the plain window of the same x_max nearest in log γ̇_max
    /// (ties → the larger γ̇_max), or of the nearest x_max. NaN vectors
    /// (failed windows) are skipped; `None` → the scan starts from the guess.
    pub(crate) fn nearest(&self, obs: Observable, w: &Window) -> Option<Vec<f64>> {
        let dist = |g: u64, x: u64| {
            let (g, x) = (f64::from_bits(g), f64::from_bits(x));
            ((x / w.x_max).ln().abs(), (g / w.gdot_max).ln().abs(), -g)
        };
        self.rows
            .iter()
            .filter(|(o, _, _, p)| o == obs.name() && p.iter().all(|v| v.is_finite()))
            .min_by(|a, b| {
                let (da, db) = (dist(a.1, a.2), dist(b.1, b.2));
                da.0.total_cmp(&db.0)
                    .then(da.1.total_cmp(&db.1))
                    .then(da.2.total_cmp(&db.2))
            })
            .map(|r| r.3.clone())
    }
}

/// The per-window table shared by `fits_plain` and `fits_corrected`.
/// `narrow`: the narrower-φ-window refits aligned with `rows` (columns
/// `<param>_narrow` for φ_J, q, 1/zν, β, y, and ω/z, ων when corrected).
pub(crate) fn fit_table(
    name: &str,
    rows: &[FitRow],
    corrected: bool,
    narrow: Option<&[Option<FitRow>]>,
) -> Result<Table, TableError> {
    let nan = Estimate {
        value: f64::NAN,
        err: f64::NAN,
    };
    let est = |f: &dyn Fn(&FitRow) -> Option<Estimate>| -> Vec<Estimate> {
        rows.iter().map(|r| f(r).unwrap_or(nan)).collect()
    };
    let verdicts: Vec<_> = rows.iter().map(FitRow::verdict).collect();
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
        c = c.f(col, "1", desc, e.iter().map(|e| e.value).collect()).f(
            &format!("{col}_err"),
            "1",
            "standard error from (JᵀWJ)⁻¹ (full covariance for derived exponents), times err_scale",
            e.iter().map(|e| e.err).collect(),
        );
    }
    if let Some(nr) = narrow {
        // A refit is judged like any window: only a result gives numbers,
        // so an implausible refit (φ_J outside its narrower window, a
        // negative exponent) never stands in the table as a plain value nor
        // enters the audit's narrow check; `narrow_verdict` says which.
        let ne = |f: &dyn Fn(&FitRow) -> Option<Estimate>| -> Vec<f64> {
            nr.iter()
                .map(|r| {
                    r.as_ref()
                        .filter(|r| r.is_ok())
                        .and_then(f)
                        .map_or(f64::NAN, |e| e.value)
                })
                .collect()
        };
        let mut cols: Vec<(&str, Vec<f64>)> = vec![
            ("phiJ", ne(&|r| r.param("phiJ"))),
            ("q", ne(&|r| r.param("q"))),
            ("inv_znu", ne(&|r| r.param("inv_znu"))),
            ("beta", ne(&FitRow::beta)),
            ("y", ne(&FitRow::y)),
        ];
        if corrected {
            cols.push(("omega_z", ne(&|r| r.param("omega_z"))));
            cols.push(("omega_nu", ne(&FitRow::omega_nu)));
        }
        for (col, v) in cols {
            c = c.f(
                &format!("{col}_narrow"),
                "1",
                "the same window refitted on the middle of the φ range (narrow_phi_fraction cut from each end); NaN when not a result",
                v,
            );
        }
        c = c.s(
            "narrow_verdict",
            "the narrower-φ refit's verdict (as `verdict`); `none` where the window is not a result or the refit has no numbers",
            nr.iter()
                .map(|r| r.as_ref().map_or("none", |r| r.verdict().0.label()).to_owned())
                .collect(),
        );
    }
    c = c
        .s("status", "LM outcome: converged(reason), not_converged(reason), ill_conditioned(cond), failed: why", rows.iter().map(FitRow::status).collect())
        .s(
            "selection",
            "self-consistent selection: converged, cycle(k) (member with most points, then lowest χ²_dof), max_iter, diverged, unstable (damped corrected reselection found no acceptable step), failed",
            rows.iter().map(|r| r.selection.label()).collect(),
        )
        .s(
            "verdict",
            "ok (a result), not_self_consistent (the selection cycles between sets whose fits differ beyond their errors), \
             implausible (φ_J outside its points' φ, an exponent of the wrong sign or with error above its value), \
             poor_fit (χ² improbable at its dof: p_value < min_p_value), not_converged",
            verdicts.iter().map(|v| v.0.label().to_owned()).collect(),
        )
        .s(
            "verdict_reason",
            "why the verdict is not ok (empty for ok)",
            verdicts.iter().map(|v| v.1.clone()).collect(),
        )
        .f(
            "cycle_spread",
            "1",
            "cycle selections: largest disagreement of the members' φ_J, q, 1/zν in combined errors (NaN otherwise)",
            rows.iter().map(|r| r.cycle_spread.unwrap_or(f64::NAN)).collect(),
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
        .f("chi2", "1", "χ² at the minimum", rows.iter().map(|r| r.fit.chi2().unwrap_or(f64::NAN)).collect())
        .u("dof", "degrees of freedom: n_points − free parameters", rows.iter().map(|r| count(r.dof())).collect())
        .f("p_value", "1", "P(χ² ≥ chi2) at dof: below min_p_value the verdict is poor_fit", rows.iter().map(FitRow::p_value).collect())
        .f("err_scale", "1", "factor every *_err of the row carries: √chi2_dof where > 1 (PDG), else 1", rows.iter().map(FitRow::err_scale).collect())
        .s(
            "same_points_as",
            "`gdot_max/x_max` of the earlier window that selected the same points (this row repeats its fit and is not counted again); empty when none",
            rows.iter()
                .map(|r| r.same_points_as.map_or(String::new(), |(g, x)| format!("{g}/{x}")))
                .collect(),
        );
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

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::path::Path;

    use super::*;
    use crate::pipeline::stages::DynStage;
    use crate::pipeline::stages::stability::tests::averages;

    const GRID: &str = "gdot_max = [1e-5, 2e-6]\nx_max = [0.3]\nphi_min = 0.842\nphi_max = 0.846";

    fn run(avg: Table, extra: &str) -> Table {
        let params = FitsPlain
            .settings(Some(
                &toml::from_str(&format!("{GRID}\n{extra}")).expect("toml"),
            ))
            .expect("settings");
        let inputs = [avg];
        let ctx = Context::new(
            "fits_plain",
            BTreeMap::from([("averages".to_owned(), &inputs[..])]),
            1,
            Path::new("reports"),
        );
        FitsPlain
            .run_dyn(&ctx, &params)
            .expect("fits_plain")
            .remove(0)
    }

    /// The averages with rows appended: `n` copies of the first `k` rows at
    /// another N, pressure and stress 1.7× (a small system off at φ_J).
    fn with_other_n(t: &Table, n: u64, k: usize) -> Table {
        let rows = crate::pipeline::stages::averages_rows(t).expect("rows");
        let mut cols: [Vec<f64>; 6] = Default::default();
        for a in &rows {
            for (c, v) in cols
                .iter_mut()
                .zip([a.phi, a.gdot, a.p, a.p_err, a.sigma, a.sigma_err])
            {
                c.push(v);
            }
        }
        let main = rows.len();
        for a in rows.iter().take(k) {
            for (c, v) in cols.iter_mut().zip([
                a.phi,
                a.gdot,
                1.7 * a.p,
                a.p_err,
                1.7 * a.sigma,
                a.sigma_err,
            ]) {
                c.push(v);
            }
        }
        let ns: Vec<u64> = (0..main + k)
            .map(|i| if i < main { 1024 } else { n })
            .collect();
        // The helper writes one N for every row: rebuild with per-row N.
        let t = crate::pipeline::stages::test_support::averages_table(cols, 1024);
        let mut out = Table::new("averages");
        for c in ["phi", "gdot"] {
            out = out
                .with_f64(c, "1", "", t.f64(c).expect("col").to_vec())
                .expect("col");
        }
        out = out.with_u64("N", "", "", ns).expect("N");
        for c in ["p", "p_err", "sigma", "sigma_err"] {
            out = out
                .with_f64(c, "1", "", t.f64(c).expect("col").to_vec())
                .expect("col");
        }
        out
    }

    fn numbers(t: &Table) -> Vec<u64> {
        let mut v: Vec<u64> = t.u64("n_points").expect("n").to_vec();
        for c in ["phiJ", "q", "inv_znu", "chi2"] {
            v.extend(t.f64(c).expect("col").iter().map(|x| x.to_bits()));
        }
        v
    }

    /// A narrower-φ refit is written only where it is itself a result: the
    /// same refit with its φ_J moved outside its points (implausible) gives
    /// NaN in every `*_narrow` column and says `implausible`.
    #[test]
    fn an_implausible_narrow_refit_gives_no_numbers_and_says_so() {
        let avgs = crate::pipeline::stages::averages_rows(&averages(false)).expect("rows");
        let pts = DataPoint::from_averages(&avgs, Observable::P);
        let s: FitsSettings = toml::from_str(GRID).expect("settings");
        let scan = s.scan();
        let rows = scan_plain(&pts, Observable::P, &scan);
        let narrow = narrow_refits(false, &pts, &rows, s.narrow_phi_fraction, &scan);
        let k = narrow
            .iter()
            .position(|n| n.as_ref().is_some_and(FitRow::is_ok))
            .expect("a narrow refit that is a result");
        let ok = fit_table("fits_plain", &rows, false, Some(&narrow)).expect("table");
        assert_eq!(ok.str("narrow_verdict").expect("col")[k], "ok");
        assert!(ok.f64("phiJ_narrow").expect("col")[k].is_finite());
        let mut bad = narrow.clone();
        if let Some(r) = bad[k].as_mut()
            && let Ok(sol) = r.fit.outcome.as_mut()
        {
            sol.params[0] = 0.9; // φ_J far above the points' φ ≤ 0.846
        }
        assert!(bad[k].as_ref().is_some_and(|r| !r.is_ok()));
        let t = fit_table("fits_plain", &rows, false, Some(&bad)).expect("table");
        assert_eq!(t.str("narrow_verdict").expect("col")[k], "implausible");
        for c in ["phiJ", "q", "inv_znu", "beta", "y"] {
            let v = t.f64(&format!("{c}_narrow")).expect("col")[k];
            assert!(v.is_nan(), "{c}_narrow = {v} from an implausible refit");
        }
    }

    #[test]
    fn adding_another_system_size_changes_no_fit() {
        let base = averages(false);
        let a = run(base.clone(), "");
        // 40 rows of N = 128 (the main N keeps the most rows).
        let b = run(with_other_n(&base, 128, 40), "");
        assert!(a.str("verdict").expect("verdict").iter().any(|v| v == "ok"));
        assert_eq!(numbers(&a), numbers(&b), "another N's rows entered a fit");
        assert_eq!(b.meta("N"), Some("1024"));
        assert_eq!(b.meta("rows_other_N"), Some("40"));
        // Asking for the other N fits it instead (and finds far fewer points).
        let c = run(with_other_n(&base, 128, 40), "n = 128");
        assert_eq!(c.meta("N"), Some("128"));
        assert_ne!(numbers(&a), numbers(&c));
    }

    #[test]
    fn unsteady_rows_are_left_out_unless_asked_for() {
        let base = averages(false);
        let n = base.n_rows();
        // Mark one row in ten unsteady and make those rows wrong by 50 %.
        let steady: Vec<bool> = (0..n).map(|i| i % 10 != 3).collect();
        let p: Vec<f64> = base
            .f64("p")
            .expect("p")
            .iter()
            .zip(&steady)
            .map(|(v, s)| if *s { *v } else { 1.5 * v })
            .collect();
        let mut t = Table::new("averages");
        for c in ["phi", "gdot"] {
            t = t
                .with_f64(c, "1", "", base.f64(c).expect("c").to_vec())
                .expect("c");
        }
        t = t
            .with_u64("N", "", "", base.u64("N").expect("N").to_vec())
            .expect("N");
        t = t.with_f64("p", "1", "", p).expect("p");
        for c in ["p_err", "sigma", "sigma_err"] {
            t = t
                .with_f64(c, "1", "", base.f64(c).expect("c").to_vec())
                .expect("c");
        }
        let unsteady = steady.iter().filter(|s| !**s).count();
        let t = t.with_bool("steady", "", "", steady).expect("steady");
        let clean = run(base, "");
        let def = run(t.clone(), "");
        assert_eq!(
            def.meta("rows_unsteady"),
            Some(unsteady.to_string().as_str())
        );
        // Leaving rows out can only shrink a window.
        let pts = |t: &Table| t.u64("n_points").expect("n").to_vec();
        assert!(pts(&def).iter().zip(pts(&clean)).all(|(a, b)| *a <= b));
        let inc = run(t, "include_unsteady = true");
        assert_eq!(inc.meta("rows_unsteady"), Some("0"));
        // With the wrong rows in, the p fits differ from the clean ones.
        assert_ne!(numbers(&inc), numbers(&clean));
    }
}
