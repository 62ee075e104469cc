//! Forecast before you spend: a campaign's predicted point errors and
//! Table I errors from its plan alone (`jamming forecast`,
//! `jamming run --dry-run --forecast`, the report's budget figure).
//!
//! The statistics live in `analysis::forecast` (noise model, Fisher
//! matrices, synthetic refits); this module connects them to the campaign
//! (`Config` → planned state points and fit windows), to the calibration
//! file (TOML, shipped from the committed laptop campaign and regenerable
//! with `jamming forecast --calibrate <averages.csv | store> --write <file>`)
//! and to tables.

pub mod calibration;
pub mod campaign;
pub mod engine;
pub mod tables;

pub use calibration::*;
pub use campaign::*;
pub use engine::*;
pub use tables::*;

use crate::analysis::forecast::ForecastError;

/// The calibration shipped with the program: the committed laptop campaign
/// (`reports/tables/averages.csv`), made by
/// `jamming forecast --calibrate reports/tables/averages.csv --write src/forecast/laptop_calibration.toml`.
pub const SHIPPED: &str = include_str!("laptop_calibration.toml");

/// Reference shapes are fitted to runs with |x| ≤ this at the reference
/// exponents: the paper's windows reach x_max = 0.4; beyond ~1 the
/// exp-polynomial of degree 5 no longer describes the laptop data.
pub const REFERENCE_X_MAX: f64 = 1.0;

/// Draws per window for the refit check unless told otherwise ("a few
/// dozen"): the scatter is then known to ±15 %.
pub const DEFAULT_DRAWS: usize = 24;

/// Format version of the calibration file.
const FILE_VERSION: u32 = 2;

/// Errors of reading runs or a calibration; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ForecastFileError {
    /// Unreadable file or not the expected format.
    #[error("{path}: {reason}")]
    File {
        /// File.
        path: String,
        /// Why.
        reason: String,
    },
    /// A required column is missing.
    #[error(
        "{path}: line 1: missing column `{column}` (the calibration needs phi,gdot,N,p,p_err,sigma,sigma_err,strain; plateau and steady are used when present)"
    )]
    MissingColumn {
        /// File.
        path: String,
        /// Column.
        column: String,
    },
    /// A bad averages CSV (the store's one reader names file, line, column).
    #[error(transparent)]
    Csv(#[from] crate::store::csv::CsvError),
    /// The runs cannot be calibrated.
    #[error("{path}: {source}")]
    Calibration {
        /// Where the runs came from.
        path: String,
        /// Why.
        source: ForecastError,
    },
    /// A bad option or setting.
    #[error("{field}: {reason}")]
    Setting {
        /// Option or settings field.
        field: String,
        /// Why.
        reason: String,
    },
}
