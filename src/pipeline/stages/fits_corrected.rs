//! Stage `fits_corrected` (paper, "Including corrections-to-scaling", Eqs.
//! ecorrection and escalfun2): p, σ = γ̇^q [exp(Σ_{n=0..4} aₙxⁿ) +
//! γ̇^{ω/z} b₀ exp(Σ_{n=1..3} bₙxⁿ)], fitted to p and σ separately over the
//! grid of `[fits]` (the same table as `fits_plain`).
//!
//! Each window starts from the `fits_plain` fit of the same (observable,
//! γ̇_max, x_max), read back from that stage's table (`phiJ, q, inv_znu,
//! a0..a4`); b₀ from a linear least-squares fit of what the leading term
//! misses; ω/z from a Brent search of the χ² profile plus `omega_starts`.
//! The lowest χ² of the starts wins; `starts_agreed` says how many reached it.
//!
//! Table `fits_corrected`: the columns of `fits_plain` plus `omega_z,
//! omega_z_err, omega_nu, omega_nu_err` (after `y_err`), `omega_resolved`,
//! and the coefficients `a0..a4`, `b0..b3` with errors. Table
//! `fits_corrected_covariance`: the full covariance, as for `fits_plain`.

use super::fits_plain::{Settings, covariance_table, explain_if_empty, fit_table};
use crate::analysis::average::Observable;
use crate::analysis::fit::model::{DataPoint, Plain, ScalingModel};
use crate::analysis::fit::scan::scan_corrected_from;
use crate::analysis::fit::select::Window;
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::{Table, TableError};

/// The stage.
pub struct FitsCorrected;

impl Stage for FitsCorrected {
    type Settings = Settings;
    const NAME: &'static str = "fits_corrected";
    const VERSION: &'static str = "1.1.0";
    const SETTINGS: &'static str = "fits";
    const INPUTS: &'static [&'static str] = &["averages", "fits_plain"];

    fn validate(&self, s: &Settings) -> Result<(), String> {
        s.check()
    }

    fn run(&self, ctx: &Context<'_>, s: &Settings) -> Result<Vec<Table>, StageError> {
        let avgs = ctx.averages()?;
        let plain = PlainStarts::read(ctx.table("fits_plain")?).map_err(|e| ctx.table_error(e))?;
        let scan = s.scan();
        let mut rows = Vec::new();
        for obs in Observable::ALL {
            let pts = DataPoint::from_averages(&avgs, obs);
            let lookup = |w: &Window| plain.get(obs, w);
            rows.extend(scan_corrected_from(&pts, obs, &lookup, &scan));
        }
        let mut t = fit_table(Self::NAME, &rows, true).map_err(|e| ctx.table_error(e))?;
        explain_if_empty(&mut t, &rows, avgs.len());
        let cov = covariance_table(&format!("{}_covariance", Self::NAME), &rows)
            .map_err(|e| ctx.table_error(e))?;
        Ok(vec![t, cov])
    }
}

/// The plain parameter vectors of the `fits_plain` table, by window.
struct PlainStarts {
    rows: Vec<(String, u64, u64, Vec<f64>)>,
}

impl PlainStarts {
    fn read(t: &Table) -> Result<Self, TableError> {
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

    /// NaN vectors (failed windows) are passed on; the scan rejects
    /// non-finite starts and falls back to the guess.
    fn get(&self, obs: Observable, w: &Window) -> Option<Vec<f64>> {
        self.rows
            .iter()
            .find(|(o, g, x, _)| {
                o == obs.name() && *g == w.gdot_max.to_bits() && *x == w.x_max.to_bits()
            })
            .map(|r| r.3.clone())
    }
}
