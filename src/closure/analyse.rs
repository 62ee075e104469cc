//! One synthetic campaign through the real analysis: its averages become
//! the `import` stage's table (`pipeline::stages::import::table`, what
//! `jamming import` stores), and every registry stage that Table I depends
//! on runs on it with the preset's settings, in the registry's order, as
//! `jamming run` runs them on an imported campaign. Nothing is written: the
//! stages are pure functions of their input tables, so the store would
//! only add Parquet round trips (the tests check that a scratch store gives
//! the same Table I bit for bit).

use std::collections::BTreeMap;
use std::path::Path;

use crate::analysis::average::Average;
use crate::analysis::fit::row::Estimate;
use crate::analysis::table1::Param;
use crate::pipeline::config::Config;
use crate::pipeline::stages::{self, Context, DynStage, StageSettings, names};
use crate::store::{Table, TableError};

use super::ClosureError;

/// What the closure reads back from one campaign's analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimates {
    /// Table I's row of this run's corrected fits.
    pub table1: RowEstimate,
    /// Every fit window of both models.
    pub windows: Vec<WindowEstimate>,
}

/// Table I's corrected row.
#[derive(Debug, Clone, PartialEq)]
pub struct RowEstimate {
    /// Its status (`ok`, `provisional`, `empty`, …).
    pub status: String,
    /// Windows combined.
    pub n_windows: u64,
    /// Values and errors in [`Param::ALL`] order (NaN where none): the
    /// statistical error (`<p>_err`).
    pub values: [Estimate; 7],
    /// The same values with the total error, statistical and systematic
    /// (`<p>_tot`; NaN errors where the table has no such column).
    pub total: [Estimate; 7],
}

/// One window of `fits_plain` or `fits_corrected`.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowEstimate {
    /// `plain` or `corrected`.
    pub model: &'static str,
    /// `p` or `sigma`.
    pub observable: String,
    /// γ̇_max.
    pub gdot_max: f64,
    /// x_max.
    pub x_max: f64,
    /// The stage's verdict; only `ok` windows are results.
    pub verdict: String,
    /// Points the fit selected.
    pub n_points: u64,
    /// Its χ².
    pub chi2: f64,
    /// χ² of the truth on the points the truth's own x selects in this
    /// window, and how many (corrected windows only; NaN and 0 otherwise):
    /// a fit on the same points with a larger χ² than the truth has stopped
    /// at a local minimum.
    pub truth_chi2: f64,
    /// Points of `truth_chi2`.
    pub truth_points: u64,
    /// Values and errors in [`Param::ALL`] order (NaN where the model has
    /// no such quantity).
    pub values: [Estimate; 7],
}

const NAN: Estimate = Estimate {
    value: f64::NAN,
    err: f64::NAN,
};

/// The registry stages Table I reads, directly or through other stages, in
/// registry order, with the preset's settings.
fn needed(config: &Config) -> Vec<(&'static dyn DynStage, &StageSettings)> {
    let want = crate::pipeline::select::upstream(config, names::TABLE1);
    config
        .stages()
        .into_iter()
        .filter(|(st, _)| want.contains(st.name()))
        .collect()
}

/// The tables of every stage Table I depends on, for averages `rows`,
/// keyed by stage name (`averages` included).
///
/// # Errors
/// A stage that fails (a bug-like failure: no usable data gives empty
/// tables, not an error) or a table that cannot be built.
pub fn stage_tables(
    config: &Config,
    rows: &[Average],
) -> Result<BTreeMap<String, Vec<Table>>, ClosureError> {
    let avg = stages::import::table(rows).map_err(|source| ClosureError::Table {
        what: "synthetic averages".into(),
        source,
    })?;
    let mut outputs: BTreeMap<String, Vec<Table>> = BTreeMap::new();
    outputs.insert(names::AVERAGES.to_string(), vec![avg]);
    let threads = rayon::current_num_threads();
    for (st, params) in needed(config) {
        let inputs: BTreeMap<String, &[Table]> = st
            .inputs()
            .iter()
            .filter_map(|i| outputs.get(*i).map(|t| ((*i).to_string(), &t[..])))
            .collect();
        let ctx = Context::new(st.name(), inputs, threads, Path::new(""));
        let out = st.run_dyn(&ctx, params)?;
        outputs.insert(st.name().to_string(), out);
    }
    Ok(outputs)
}

/// Runs the analysis on `rows` and reads back the estimates.
///
/// # Errors
/// As [`stage_tables`], and a stage table without the columns read.
pub fn analyse(config: &Config, rows: &[Average]) -> Result<Estimates, ClosureError> {
    let out = stage_tables(config, rows)?;
    estimates(&out)
}

/// The estimates in a set of stage tables (from [`stage_tables`] or a
/// store).
///
/// # Errors
/// A missing stage or column, naming it.
pub fn estimates(out: &BTreeMap<String, Vec<Table>>) -> Result<Estimates, ClosureError> {
    let primary = |stage: &str| {
        out.get(stage)
            .and_then(|t| t.first())
            .ok_or_else(|| ClosureError::Missing(stage.to_string()))
    };
    let te = |what: &str| {
        let what = what.to_string();
        move |source: TableError| ClosureError::Table {
            what: what.clone(),
            source,
        }
    };
    let table1 = table1_row(primary(names::TABLE1)?).map_err(te(names::TABLE1))?;
    let mut windows =
        window_rows(primary(names::FITS_PLAIN)?, "plain").map_err(te(names::FITS_PLAIN))?;
    windows.extend(
        window_rows(primary(names::FITS_CORRECTED)?, "corrected")
            .map_err(te(names::FITS_CORRECTED))?,
    );
    Ok(Estimates { table1, windows })
}

fn table1_row(t: &Table) -> Result<RowEstimate, TableError> {
    let key = t.str("row")?;
    let status = t.str("status")?;
    let nw = t.u64("n_windows")?;
    let Some(i) = (0..t.n_rows()).find(|&i| key[i] == "corrected") else {
        return Ok(RowEstimate {
            status: "missing".into(),
            n_windows: 0,
            values: [NAN; 7],
            total: [NAN; 7],
        });
    };
    let mut values = [NAN; 7];
    let mut total = [NAN; 7];
    for ((v, tot), p) in values.iter_mut().zip(total.iter_mut()).zip(Param::ALL) {
        *v = Estimate {
            value: t.f64(p.name())?[i],
            err: t.f64(&format!("{}_err", p.name()))?[i],
        };
        *tot = Estimate {
            value: v.value,
            err: t
                .f64(&format!("{}_tot", p.name()))
                .map_or(f64::NAN, |c| c[i]),
        };
    }
    Ok(RowEstimate {
        status: status[i].clone(),
        n_windows: nw[i],
        values,
        total,
    })
}

fn window_rows(t: &Table, model: &'static str) -> Result<Vec<WindowEstimate>, TableError> {
    let obs = t.str("observable")?;
    let g = t.f64("gdot_max")?;
    let x = t.f64("x_max")?;
    let verdict = t.str("verdict")?;
    let npts = t.u64("n_points")?;
    let chi2 = t.f64("chi2")?;
    let mut cols: Vec<Option<(&[f64], &[f64])>> = Vec::new();
    for p in Param::ALL {
        let e = format!("{}_err", p.name());
        cols.push(match (t.f64(p.name()), t.f64(&e)) {
            (Ok(v), Ok(err)) => Some((v, err)),
            _ => None,
        });
    }
    Ok((0..t.n_rows())
        .map(|i| {
            let mut values = [NAN; 7];
            for (v, c) in values.iter_mut().zip(&cols) {
                if let Some((val, err)) = c {
                    *v = Estimate {
                        value: val[i],
                        err: err[i],
                    };
                }
            }
            WindowEstimate {
                model,
                observable: obs[i].clone(),
                gdot_max: g[i],
                x_max: x[i],
                verdict: verdict[i].clone(),
                n_points: npts[i],
                chi2: chi2[i],
                truth_chi2: f64::NAN,
                truth_points: 0,
                values,
            }
        })
        .collect())
}
