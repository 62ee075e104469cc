//! Stage `table1`: the paper's Table I for this run, beside the paper's
//! values (`reports/tables/table1.csv` and `.md`). The selection rule is
//! documented in `jamming::analysis::table1`.
//!
//! Inputs, read by their contract column names:
//! - `fits_corrected`: `observable, gdot_max, x_max, chi2_dof, converged`,
//!   and `phiJ, q, inv_znu, beta, y, omega_z, omega_nu` with `_err`;
//!   rows of another `model` than `corrected` (if that column exists) are
//!   skipped.
//! - `stability`: `observable, parameter, x_max, gdot_max_min, gdot_max_max,
//!   verdict` (and `model` if present). A window is stable when φ_J, q and
//!   1/zν all have verdict `stable` for its observable and x_max and its
//!   γ̇_max lies in the audited range. A stability table without these
//!   columns marks no window stable, and the reason says so.
//! - `hardcore` and `mu_at_phiJ`: their primary tables.
//! - `averages`: the points the corrected fits used (as `fits_corrected`
//!   selects them under `[fits]`, which `[table1]` sees as its field
//!   `fits`), so that each window's response to its points gives the
//!   pooled error (`analysis::table1::window_responses` finds the set; the
//!   rule names any window whose set it could only approximate, and a row
//!   with a window without responses falls back to the median window
//!   error, saying so).
//!
//! Table `table1`: one row per fit, in this order (`row` column): this run's
//! corrected fits, the paper's Bagnoldian and Newtonian Table I rows; this
//! run's hard-core I(φ) with μ(φ) at φ_J fixed from I(φ), the paper's I(φ);
//! this run's hard-core μ(φ) with φ_J free, the paper's (φ_J = 0.84308, ων =
//! 0.96 ± 0.19); this run's and the paper's μ(γ̇). Columns `row`, `source`,
//! each quantity and its `_err`, `n_windows`, `status`, `reason`, `rule`.
//! A `hardcore` table without fit rows (hard-core limit not reached) gives
//! empty hard-core rows with its reason. The metadata key
//! `markdown` holds the table with "value ± error" cells for the report.

use super::names;
use serde::{Deserialize, Serialize};

use super::columns::{Cols, status_cols};
use super::fits_settings::{FitData, FitsSettings};
use crate::analysis::average::Average;
use crate::analysis::average::Observable;
use crate::analysis::consistency::{self, Pair, Side};
use crate::analysis::fit::model::{Corrected, DataPoint, ScalingModel};
use crate::analysis::fit::row::Estimate;
use crate::analysis::fit::select::Window;
use crate::analysis::outcome::Outcome;
use crate::analysis::table1::{self, Param, Table1Row, Table1Settings, WindowFit};
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::{Table, TableError};

/// `[table1]` in pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Largest acceptable χ²_dof of a window (the paper: ≲ 1.5 reasonable).
    pub chi2_dof_max: f64,
    /// Factors on the corrected row's total errors, by quantity (`phiJ`,
    /// `q`, `inv_znu`, `beta`, `y`, `omega_z`, `omega_nu`): what a closure
    /// test on this campaign's design measured its total errors to
    /// under-cover by (`jamming closure` prints them as `widen`). Each
    /// ≥ 1: a closure widens, it never narrows. Empty: none.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub closure_widen: std::collections::BTreeMap<String, f64>,
    /// Where the factors were measured, in words (printed beside them).
    #[serde(skip_serializing_if = "String::is_empty")]
    pub closure_widen_from: String,
    /// The `[fits]` settings: which averages and φ window the corrected
    /// fits used.
    pub fits: FitsSettings,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            chi2_dof_max: Table1Settings::default().chi2_dof_max,
            closure_widen: std::collections::BTreeMap::new(),
            closure_widen_from: String::new(),
            fits: FitsSettings::default(),
        }
    }
}

impl Settings {
    /// The widening factors in [`Param::ALL`] order (1 where not given).
    #[must_use]
    pub fn widen(&self) -> [f64; 7] {
        let mut w = table1::NO_WIDEN;
        for p in Param::ALL {
            if let Some(&f) = self.closure_widen.get(p.name()) {
                w[p as usize] = f;
            }
        }
        w
    }

    /// "φ_J ×1.40, q ×1.25 (closure: …)", or empty without widening.
    fn widen_note(&self) -> String {
        let parts: Vec<String> = Param::ALL
            .iter()
            .filter_map(|p| {
                self.closure_widen
                    .get(p.name())
                    .map(|f| format!("{} ×{f:.2}", p.label()))
            })
            .collect();
        if parts.is_empty() {
            return String::new();
        }
        let from = if self.closure_widen_from.is_empty() {
            String::new()
        } else {
            format!(" ({})", self.closure_widen_from)
        };
        format!(
            "total errors widened by the closure test: {}{from}",
            parts.join(", ")
        )
    }
}

/// The stage.
pub struct Table1;

impl Stage for Table1 {
    type Settings = Settings;
    const NAME: &'static str = names::TABLE1;
    /// 2.1.0: the μ(γ̇) paper row cites Eq. (38), not a LaTeX label.
    /// 2.2.0: reads a hard-core status `implausible` as such (it was an
    /// unknown status, read as failed).
    /// 3.0.0: statistical and systematic errors (`_err`, `_sys`, `_tot`);
    /// windows repeating an earlier window's point set are skipped.
    /// 3.1.0: `_widen` columns; `_tot` carries the closure widening.
    /// 4.0.0: the statistical error is the pooled mean's, from the windows'
    /// responses to their shared points (reads `averages` and `[fits]`);
    /// the systematic one is the spread beyond what statistics gives.
    /// 4.1.0: that excess counts only where it is significant (more than
    /// two standard deviations of the spread statistics alone gives).
    /// 4.2.0: a window's ω/z must be resolved by the fits' rule
    /// (`omega_resolved`), as in the audit: every stage excludes the same
    /// windows.
    const VERSION: &'static str = "4.2.0";
    const SETTINGS: &'static str = "table1";
    const INPUTS: &'static [&'static str] = &[
        names::FITS_CORRECTED,
        names::STABILITY,
        names::HARDCORE,
        names::MU_AT_PHIJ,
        names::FITS_PLAIN,
        names::AVERAGES,
    ];

    fn validate(&self, s: &Settings) -> Result<(), String> {
        if !(s.chi2_dof_max.is_finite() && s.chi2_dof_max > 0.0) {
            return Err(format!(
                "chi2_dof_max = {} must be finite and > 0",
                s.chi2_dof_max
            ));
        }
        for (k, &f) in &s.closure_widen {
            if !Param::ALL.iter().any(|p| p.name() == k) {
                let names: Vec<&str> = Param::ALL.iter().map(|p| p.name()).collect();
                return Err(format!(
                    "closure_widen: unknown quantity `{k}` (one of {})",
                    names.join(", ")
                ));
            }
            // Written so that NaN fails too.
            if !(f.is_finite() && f >= 1.0) {
                return Err(format!(
                    "closure_widen.{k} = {f} must be finite and >= 1 (a closure widens errors, never narrows them)"
                ));
            }
        }
        Ok(())
    }

    fn run(&self, ctx: &Context<'_>, s: &Settings) -> Result<Vec<Table>, StageError> {
        let te = |e| ctx.table_error(e);
        let stab = stable_keys(ctx.table(names::STABILITY)?);
        let (keys, stab_note) = match stab {
            Ok(k) => (k, None),
            Err(e) => (
                Vec::new(),
                Some(format!(
                    "stability table unreadable ({e}): no window marked stable"
                )),
            ),
        };
        let fc = ctx.table(names::FITS_CORRECTED)?;
        let (mut windows, rows) = windows(fc, &keys).map_err(te)?;
        let points = Points::new(&FitData::read(ctx, &s.fits)?.rows);
        let unmatched = responses(fc, &points, &s.fits, &mut windows, &rows);
        let mut corrected = table1::from_windows(
            &windows,
            &Table1Settings {
                chi2_dof_max: s.chi2_dof_max,
                p_sigma_corr: points.p_sigma_corr,
            },
        );
        if let Some(note) = stab_note {
            corrected.rule = format!("{}; {note}", corrected.rule);
        }
        if let Some(note) = unmatched {
            corrected.rule = format!("{}; {note}", corrected.rule);
        }
        let widen_note = s.widen_note();
        if !widen_note.is_empty() && corrected.n_windows > 0 {
            corrected = corrected.widened(s.widen());
            corrected.rule = format!("{}; {widen_note}", corrected.rule);
        }
        let hardcore = hardcore_rows(ctx.table(names::HARDCORE)?).map_err(te)?;
        let mu = mu_row(ctx.table(names::MU_AT_PHIJ)?).map_err(te)?;
        let rows = table1::assemble(corrected, hardcore, mu);
        let t = table(&rows)
            .map_err(te)?
            .with_meta("markdown", table1::to_markdown(&rows));
        let plain = plain_phi_j(ctx.table(names::FITS_PLAIN)?).map_err(te)?;
        let mu_t = ctx.table(names::MU_AT_PHIJ)?;
        let mu_phi = if mu_t.n_rows() > 0 {
            mu_t.f64("phi").map_err(te)?[0]
        } else {
            f64::NAN
        };
        let pairs = consistency::pairs(&rows, plain, mu_phi);
        Ok(vec![t, consistency_table(&pairs).map_err(te)?])
    }
}

fn observable(name: &str) -> Option<Observable> {
    Observable::ALL.into_iter().find(|o| o.name() == name)
}

/// A stable (observable, x_max, γ̇_max range) of the corrected model.
#[derive(Debug, Clone, PartialEq)]
struct StableKey {
    observable: Observable,
    x_max: f64,
    gdot_lo: f64,
    gdot_hi: f64,
}

/// Keys where φ_J, q and 1/zν are all `stable`.
fn stable_keys(t: &Table) -> Result<Vec<StableKey>, TableError> {
    let obs = t.str("observable")?;
    let par = t.str("parameter")?;
    let xm = t.f64("x_max")?;
    let lo = t.f64("gdot_max_min")?;
    let hi = t.f64("gdot_max_max")?;
    let verdict = t.str("verdict")?;
    let model = t.str("model").ok();
    let mut keys: Vec<StableKey> = Vec::new();
    for i in 0..t.n_rows() {
        if model.is_some_and(|m| m[i] != "corrected") || verdict[i] != "stable" || par[i] != "phiJ"
        {
            continue;
        }
        let Some(o) = observable(&obs[i]) else {
            continue;
        };
        let all = ["q", "inv_znu"].iter().all(|p| {
            (0..t.n_rows()).any(|j| {
                par[j] == *p
                    && obs[j] == obs[i]
                    && xm[j].to_bits() == xm[i].to_bits()
                    && verdict[j] == "stable"
                    && model.is_none_or(|m| m[j] == "corrected")
            })
        });
        if all {
            keys.push(StableKey {
                observable: o,
                x_max: xm[i],
                gdot_lo: lo[i],
                gdot_hi: hi[i],
            });
        }
    }
    Ok(keys)
}

/// The corrected windows of `fits_corrected`, each with its table row.
fn windows(t: &Table, keys: &[StableKey]) -> Result<(Vec<WindowFit>, Vec<usize>), TableError> {
    let obs = t.str("observable")?;
    let g = t.f64("gdot_max")?;
    let xm = t.f64("x_max")?;
    let chi = t.f64("chi2_dof")?;
    let conv = t.bool("converged")?;
    let model = t.str("model").ok();
    // Only `ok` windows are results (tables without the column: `converged`).
    let verdict = t.str("verdict").ok();
    let n_points = t.u64("n_points").ok();
    let chi2 = t.f64("chi2").ok();
    // The fits' own ω/z rule (tables without the column: resolved).
    let resolved = t.bool("omega_resolved").ok();
    let mut cols: Vec<(&[f64], &[f64])> = Vec::new();
    for p in Param::ALL {
        cols.push((t.f64(p.name())?, t.f64(&format!("{}_err", p.name()))?));
    }
    // A window repeating an earlier window's point set is that fit again.
    let repeat = t.str("same_points_as").ok();
    let mut out = Vec::new();
    let mut rows = Vec::new();
    for i in 0..t.n_rows() {
        if model.is_some_and(|m| m[i] != "corrected") || repeat.is_some_and(|r| !r[i].is_empty()) {
            continue;
        }
        let Some(o) = observable(&obs[i]) else {
            continue;
        };
        let mut values = [Estimate {
            value: f64::NAN,
            err: f64::NAN,
        }; 7];
        for (k, (v, e)) in cols.iter().enumerate() {
            values[k] = Estimate {
                value: v[i],
                err: e[i],
            };
        }
        let stable = keys.iter().any(|k| {
            k.observable == o
                && k.x_max.to_bits() == xm[i].to_bits()
                && g[i] >= k.gdot_lo
                && g[i] <= k.gdot_hi
        });
        out.push(WindowFit {
            observable: o,
            gdot_max: g[i],
            x_max: xm[i],
            converged: conv[i] && verdict.is_none_or(|v| v[i] == "ok"),
            omega_resolved: resolved.is_none_or(|r| r[i]),
            chi2_dof: chi[i],
            identity: (
                n_points.map_or(0, |n| n[i]),
                chi2.map_or(chi[i], |c| c[i]).to_bits(),
            ),
            stable,
            values,
            responses: None,
        });
        rows.push(i);
    }
    Ok((out, rows))
}

/// The points the corrected fits chose from, per observable in the fits'
/// canonical order, each with the index of its state point, and the
/// median p–σ error correlation over the state points (1 where none has
/// a μ error to read it from).
struct Points {
    by_obs: Vec<(Observable, Vec<DataPoint>, Vec<usize>)>,
    p_sigma_corr: f64,
    /// Two rows with the same (φ, γ̇): a point cannot be traced to one
    /// state point.
    ambiguous: bool,
}

impl Points {
    fn new(rows: &[Average]) -> Self {
        let key = |phi: f64, gdot: f64| (phi.to_bits(), gdot.to_bits());
        let mut index = std::collections::BTreeMap::new();
        let mut ambiguous = false;
        for (i, a) in rows.iter().enumerate() {
            ambiguous |= index.insert(key(a.phi, a.gdot), i).is_some();
        }
        let by_obs = Observable::ALL
            .into_iter()
            .map(|o| {
                let pts = DataPoint::from_averages(rows, o);
                let idx = pts
                    .iter()
                    .map(|p| {
                        index
                            .get(&key(p.phi, p.gdot))
                            .copied()
                            .unwrap_or(usize::MAX)
                    })
                    .collect();
                (o, pts, idx)
            })
            .collect();
        let rho = crate::analysis::stats::median(
            rows.iter()
                .filter_map(crate::analysis::average::p_sigma_corr),
        );
        Points {
            by_obs,
            p_sigma_corr: if rho.is_finite() { rho } else { 1.0 },
            ambiguous,
        }
    }
}

/// Each `ok` corrected window's responses to its points
/// ([`table1::window_responses`]), in `fits_corrected` row order as
/// `windows` holds them; a note naming the windows without (their
/// parameters do not select the set they were fitted to), or `None`.
fn responses(
    t: &Table,
    points: &Points,
    fits: &FitsSettings,
    windows: &mut [WindowFit],
    rows: &[usize],
) -> Option<String> {
    let names = Corrected.param_names();
    // A table without the coefficients or the χ² cannot be traced.
    let (Ok(chi2), Ok(n_points)) = (t.f64("chi2"), t.u64("n_points")) else {
        return Some("fits_corrected has no chi2/n_points: no window traced to its points".into());
    };
    let cols: Option<Vec<&[f64]>> = names.iter().map(|n| t.f64(n).ok()).collect();
    let Some(cols) = cols else {
        return Some(
            "fits_corrected has no coefficient columns: no window traced to its points".into(),
        );
    };
    if points.ambiguous {
        return Some("two averages rows share (φ, γ̇): windows not traced to their points".into());
    }
    let scale = t.f64("err_scale").ok();
    let mut missing = Vec::new();
    let mut approximate = Vec::new();
    for (w, &i) in windows.iter_mut().zip(rows) {
        if !w.converged {
            continue;
        }
        let Some((_, pts, idx)) = points.by_obs.iter().find(|(o, _, _)| *o == w.observable) else {
            continue;
        };
        let theta: Vec<f64> = cols.iter().map(|c| c[i]).collect();
        let window = Window {
            gdot_max: w.gdot_max,
            x_max: w.x_max,
            phi_min: fits.phi_min,
            phi_max: fits.phi_max,
        };
        let es = scale.map_or_else(|| crate::analysis::gof::error_scale(w.chi2_dof), |s| s[i]);
        match table1::window_responses(
            &theta,
            pts,
            idx,
            &window,
            (n_points[i] as usize, chi2[i]),
            es,
        ) {
            Ok(tr) => {
                if !tr.exact {
                    approximate.push(format!(
                        "{} ({}, {})",
                        w.observable.name(),
                        w.gdot_max,
                        w.x_max
                    ));
                }
                w.responses = Some(tr.responses);
            }
            Err(e) => missing.push(format!(
                "{} ({}, {}): {e}",
                w.observable.name(),
                w.gdot_max,
                w.x_max
            )),
        }
    }
    let mut notes = Vec::new();
    if !missing.is_empty() {
        notes.push(format!(
            "{} window(s) without responses: {}",
            missing.len(),
            missing.join("; ")
        ));
    }
    if !approximate.is_empty() {
        notes.push(format!(
            "{} window(s) traced to the nearest point set, not the fitted one (χ² differs): {}",
            approximate.len(),
            approximate.join("; ")
        ));
    }
    (!notes.is_empty()).then(|| notes.join("; "))
}

/// The two hard-core rows from `hardcore.csv`. A table with no fit rows
/// (the hard-core limit not reached) gives two empty rows carrying its
/// reason.
fn hardcore_rows(t: &Table) -> Result<[Table1Row; 2], TableError> {
    let nan = Estimate {
        value: f64::NAN,
        err: f64::NAN,
    };
    if t.n_rows() == 0 {
        let why = Outcome::Empty(
            t.reason()
                .or(t.meta("verdict"))
                .unwrap_or("no hard-core fit")
                .to_owned(),
        );
        return Ok([
            table1::hardcore_row(nan, nan, &why, nan, &why),
            table1::hardcore_free_row(nan, nan, &why),
        ]);
    }
    let q = t.str("quantity")?;
    let st = t.str("status")?;
    let why = t.str("reason")?;
    let pj = t.f64("phiJ")?;
    let pje = t.f64("phiJ_err")?;
    let ex = t.f64("exponent")?;
    let exe = t.f64("exponent_err")?;
    let b = t.f64("beta")?;
    let be = t.f64("beta_err")?;
    let find = |name: &str| (0..t.n_rows()).find(|&i| q[i] == name);
    let missing = || Outcome::Empty("no row".into());
    let e = |v: &[f64], err: &[f64], i: usize| Estimate {
        value: v[i],
        err: err[i],
    };
    let (phi_j, beta, io) = find("I").map_or((nan, nan, missing()), |i| {
        (
            e(pj, pje, i),
            e(b, be, i),
            Outcome::from_columns(&st[i], &why[i]),
        )
    });
    let (on, mo) = find("mu").map_or((nan, missing()), |i| {
        (e(ex, exe, i), Outcome::from_columns(&st[i], &why[i]))
    });
    let (fpj, fon, fo) = find("mu_free").map_or((nan, nan, missing()), |i| {
        (
            e(pj, pje, i),
            e(ex, exe, i),
            Outcome::from_columns(&st[i], &why[i]),
        )
    });
    Ok([
        table1::hardcore_row(phi_j, beta, &io, on, &mo),
        table1::hardcore_free_row(fpj, fon, &fo),
    ])
}

fn mu_row(t: &Table) -> Result<Table1Row, TableError> {
    if t.n_rows() == 0 {
        return Ok(table1::mu_row(
            f64::NAN,
            Estimate {
                value: f64::NAN,
                err: f64::NAN,
            },
            &Outcome::Empty(t.reason().unwrap_or("no mu_at_phiJ row").to_owned()),
        ));
    }
    let phi = t.f64("phi")?[0];
    let w = Estimate {
        value: t.f64("omega_z")?[0],
        err: t.f64("omega_z_err")?[0],
    };
    let o = Outcome::from_columns(&t.str("status")?[0], &t.str("reason")?[0]);
    Ok(table1::mu_row(phi, w, &o))
}

fn table(rows: &[Table1Row]) -> Result<Table, TableError> {
    let mut c = Cols::new("table1")
        .s(
            "row",
            "which fit the row is: corrected, paper_bagnoldian, paper_newtonian, hardcore_phiJ_fixed, \
             paper_hardcore_I, hardcore_phiJ_free, paper_hardcore_mu_phiJ_free, mu_gdot, paper_mu_gdot",
            rows.iter().map(|r| r.key.to_owned()).collect(),
        )
        .s(
            "source",
            "where the numbers come from, in words",
            rows.iter().map(|r| r.source.clone()).collect(),
        );
    for p in Param::ALL {
        c = c
            .f(
                p.name(),
                "1",
                p.label(),
                rows.iter().map(|r| r.get(p).value).collect(),
            )
            .f(
                &format!("{}_err", p.name()),
                "1",
                "statistical error (each window's scaled by √χ²_dof where > 1; median over windows)",
                rows.iter().map(|r| r.get(p).err).collect(),
            )
            .f(
                &format!("{}_sys", p.name()),
                "1",
                "systematic error: spread of the windows combined (NaN: not estimated)",
                rows.iter().map(|r| r.sys[p as usize]).collect(),
            )
            .f(
                &format!("{}_tot", p.name()),
                "1",
                "statistical and systematic errors in quadrature, times the closure widening (`widen`): what comparisons use",
                rows.iter().map(|r| r.total(p).err).collect(),
            )
            .f(
                &format!("{}_widen", p.name()),
                "1",
                "factor on the total error from a closure test of this design (1: none)",
                rows.iter().map(|r| r.widen[p as usize]).collect(),
            );
    }
    c = c.u(
        "n_windows",
        "fit windows combined",
        rows.iter().map(|r| r.n_windows as u64).collect(),
    );
    let outcomes: Vec<&Outcome> = rows.iter().map(|r| &r.outcome).collect();
    status_cols(c, &outcomes)
        .s(
            "rule",
            "the selection rule that produced the numbers",
            rows.iter().map(|r| r.rule.clone()).collect(),
        )
        .done()
}

/// φ_J of the plain fits at the smallest γ̇_max that has a result (p and σ
/// pooled, each point set once), combined as Table I combines windows; `None`
/// when no plain window is a result.
fn plain_phi_j(t: &Table) -> Result<Option<Side>, TableError> {
    let g = t.f64("gdot_max")?;
    let v = t.f64("phiJ")?;
    let e = t.f64("phiJ_err")?;
    let verdict = t.str("verdict")?;
    let repeat = t.str("same_points_as").ok();
    let ok: Vec<usize> = (0..t.n_rows())
        .filter(|&i| verdict[i] == "ok" && repeat.is_none_or(|r| r[i].is_empty()))
        .collect();
    let Some(gmin) = ok.iter().map(|&i| g[i]).min_by(f64::total_cmp) else {
        return Ok(None);
    };
    let at: Vec<Estimate> = ok
        .iter()
        .filter(|&&i| g[i].to_bits() == gmin.to_bits())
        .map(|&i| Estimate {
            value: v[i],
            err: e[i],
        })
        .collect();
    let c = table1::combine(&at);
    Ok(Some(Side {
        source: format!(
            "plain fits at γ̇_max = {gmin} ({} window{})",
            at.len(),
            if at.len() == 1 { "" } else { "s" }
        ),
        estimate: Estimate {
            value: c.stat.value,
            err: if c.sys.is_finite() {
                c.stat.err.hypot(c.sys)
            } else {
                c.stat.err
            },
        },
        not_a_result: None,
    }))
}

/// Table `consistency` (`reports/tables/consistency.csv`).
fn consistency_table(pairs: &[Pair]) -> Result<Table, TableError> {
    let f = |g: &dyn Fn(&Pair) -> f64| pairs.iter().map(g).collect::<Vec<f64>>();
    Cols::new("consistency")
        .s(
            "quantity",
            "what is compared: phiJ, omega_z, omega_nu, beta; phi_mu_gdot - phiJ is where μ(γ̇) was read against each φ_J",
            pairs.iter().map(|p| p.quantity.to_owned()).collect(),
        )
        .s("a_source", "first estimate", pairs.iter().map(|p| p.a_source.clone()).collect())
        .f("a", "1", "first value", f(&|p| p.a.value))
        .f("a_err", "1", "its total error (statistical ⊕ systematic where stated)", f(&|p| p.a.err))
        .s("b_source", "second estimate", pairs.iter().map(|p| p.b_source.clone()).collect())
        .f("b", "1", "second value", f(&|p| p.b.value))
        .f("b_err", "1", "its total error", f(&|p| p.b.err))
        .f("diff", "1", "a − b", f(&|p| p.diff.value))
        .f("diff_err", "1", "a_err and b_err in quadrature", f(&|p| p.diff.err))
        .f("n_sigma", "1", "|a − b| / diff_err (NaN: a side is not a result)", f(&|p| p.n_sigma))
        .s("status", "ok, or which side is not a result and why", pairs.iter().map(|p| p.status.clone()).collect())
        .done()
}

#[cfg(test)]
mod tests;
