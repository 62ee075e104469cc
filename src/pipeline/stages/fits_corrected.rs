//! Stage `fits_corrected` (paper, "Including corrections-to-scaling", Eqs.
//! ecorrection and escalfun2): p, σ = γ̇^q [exp(Σ_{n=0..4} aₙxⁿ) +
//! γ̇^{ω/z} b₀ exp(Σ_{n=1..3} bₙxⁿ)], fitted to p and σ separately over the
//! grid of `[fits_corrected]` (default: the `[fits]` γ̇_max ≥ 5·10⁻⁶, the
//! paper's corrected grid), on the same N and rows as `fits_plain`.
//!
//! Each window starts from the `fits_plain` fit of the same (observable,
//! γ̇_max, x_max) — or the nearest plain window, the grids being separate —
//! read back from that stage's table (`phiJ, q, inv_znu,
//! a0..a4`); b₀ from a linear least-squares fit of what the leading term
//! misses; ω/z from a Brent search of the χ² profile plus `omega_starts`.
//! The lowest χ² of the starts wins; `starts_agreed` says how many reached it.
//!
//! Table `fits_corrected`: the columns of `fits_plain` plus `omega_z,
//! omega_z_err, omega_nu, omega_nu_err` (after `y_err`), `omega_resolved`,
//! and the coefficients `a0..a4`, `b0..b3` with errors. Table
//! `fits_corrected_covariance`: the full covariance, as for `fits_plain`.

use super::names;
use serde::{Deserialize, Serialize};

use super::fits_settings::{FitData, FitsSettings};
use super::fits_table::{PlainStarts, covariance_table, explain_if_empty, fit_table};
use crate::analysis::average::Observable;
use crate::analysis::fit::model::DataPoint;
use crate::analysis::fit::scan::{narrow_refits, scan_corrected_from};
use crate::analysis::fit::select::Window;
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::Table;

/// `[fits_corrected]` in pipeline.toml: the corrected fits' own window
/// grid; `[fits]` (φ window, starts, optimiser) arrives as its field `fits`
/// (see `config::EXTENDS`). The paper's corrected fits use γ̇_max from
/// 5·10⁻⁶ up (l. 478), ten times the plain fits' smallest: the correction
/// term needs the larger rates to be resolved.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// γ̇_max of the windows; absent = the `[fits]` values ≥ `gdot_max_min`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gdot_max: Option<Vec<f64>>,
    /// Smallest γ̇_max taken from the `[fits]` grid when `gdot_max` is absent.
    pub gdot_max_min: f64,
    /// x_max of the windows; absent = the `[fits]` values.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub x_max: Option<Vec<f64>>,
    /// The `[fits]` settings.
    pub fits: FitsSettings,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            gdot_max: None,
            gdot_max_min: 5e-6,
            x_max: None,
            fits: FitsSettings::default(),
        }
    }
}

impl Settings {
    /// The corrected grid's γ̇_max values.
    #[must_use]
    pub fn grid(&self) -> Vec<f64> {
        self.gdot_max.clone().unwrap_or_else(|| {
            self.fits
                .gdot_max
                .iter()
                .copied()
                .filter(|&g| g >= self.gdot_max_min)
                .collect()
        })
    }

    /// The analysis crate's scan settings on the corrected grid.
    #[must_use]
    pub fn scan(&self) -> crate::analysis::fit::scan::ScanSettings {
        let mut s = self.fits.scan();
        s.gdot_max = self.grid();
        if let Some(x) = &self.x_max {
            s.x_max.clone_from(x);
        }
        s
    }

    fn check(&self) -> Result<(), String> {
        self.fits.check().map_err(|e| format!("fits.{e}"))?;
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.gdot_max_min) {
            return Err(format!(
                "gdot_max_min = {} must be finite and > 0",
                self.gdot_max_min
            ));
        }
        let g = self.grid();
        if g.is_empty() || !g.iter().all(|v| pos(*v)) {
            return Err(format!(
                "gdot_max: need at least one value, each finite and > 0 (got {g:?}; without an explicit list, \
                 the [fits] values >= gdot_max_min = {})",
                self.gdot_max_min
            ));
        }
        if let Some(x) = &self.x_max
            && (x.is_empty() || !x.iter().all(|v| pos(*v)))
        {
            return Err("x_max: need at least one value, each finite and > 0".into());
        }
        Ok(())
    }
}

/// The stage.
pub struct FitsCorrected;

impl Stage for FitsCorrected {
    type Settings = Settings;
    const NAME: &'static str = names::FITS_CORRECTED;
    /// 3.0.0: as `fits_plain` 3.0.0 (`poor_fit`, scaled errors, shared
    /// point sets).
    const VERSION: &'static str = "3.0.0";
    const SETTINGS: &'static str = "fits_corrected";
    const INPUTS: &'static [&'static str] = &[names::AVERAGES, names::FITS_PLAIN];

    fn validate(&self, s: &Settings) -> Result<(), String> {
        s.check()
    }

    fn run(&self, ctx: &Context<'_>, settings: &Settings) -> Result<Vec<Table>, StageError> {
        let s = &settings.fits;
        let data = FitData::read(ctx, s)?;
        let avgs = &data.rows;
        let plain =
            PlainStarts::read(ctx.table(names::FITS_PLAIN)?).map_err(|e| ctx.table_error(e))?;
        let scan = settings.scan();
        let mut rows = Vec::new();
        let mut narrow = Vec::new();
        for obs in Observable::ALL {
            let pts = DataPoint::from_averages(avgs, obs);
            let lookup = |w: &Window| plain.nearest(obs, w);
            let r = scan_corrected_from(&pts, obs, &lookup, &scan);
            narrow.extend(narrow_refits(true, &pts, &r, s.narrow_phi_fraction, &scan));
            rows.extend(r);
        }
        let mut t =
            fit_table(Self::NAME, &rows, true, Some(&narrow)).map_err(|e| ctx.table_error(e))?;
        explain_if_empty(&mut t, &rows, avgs.len());
        data.annotate(&mut t);
        let cov = covariance_table(&format!("{}_covariance", Self::NAME), &rows)
            .map_err(|e| ctx.table_error(e))?;
        Ok(vec![t, cov])
    }
}
