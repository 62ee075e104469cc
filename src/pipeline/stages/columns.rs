//! Table building shared by the analysis stages: one line per column
//! ([`Cols`]), the `status`/`reason` pair every result table carries, and
//! row counts as the `u64` columns they are stored in. Kept apart from any
//! one stage so that editing a stage does not mark the others stale
//! ([`crate::pipeline::source`] follows these `use`s).

use crate::analysis::outcome::Outcome;
use crate::store::{Table, TableError};

/// Column builder: keeps the stage code to one line per column; the first
/// error (a length mismatch, a duplicate name) is kept and returned by
/// [`Cols::done`].
pub(crate) struct Cols(Result<Table, TableError>);

impl Cols {
    pub(crate) fn new(name: &str) -> Self {
        Cols(Ok(Table::new(name)))
    }
    pub(crate) fn f(self, name: &str, unit: &str, desc: &str, v: Vec<f64>) -> Self {
        Cols(self.0.and_then(|t| t.with_f64(name, unit, desc, v)))
    }
    pub(crate) fn u(self, name: &str, desc: &str, v: Vec<u64>) -> Self {
        Cols(self.0.and_then(|t| t.with_u64(name, "", desc, v)))
    }
    pub(crate) fn s(self, name: &str, desc: &str, v: Vec<String>) -> Self {
        Cols(self.0.and_then(|t| t.with_str(name, "", desc, v)))
    }
    pub(crate) fn b(self, name: &str, desc: &str, v: Vec<bool>) -> Self {
        Cols(self.0.and_then(|t| t.with_bool(name, "", desc, v)))
    }
    pub(crate) fn done(self) -> Result<Table, TableError> {
        self.0
    }
}

/// `status` and `reason` columns of an outcome list.
pub(crate) fn status_cols(c: Cols, outcomes: &[&Outcome]) -> Cols {
    c.s(
        "status",
        "ok, empty (nothing to fit), failed (no trustworthy fit) or provisional",
        outcomes.iter().map(|o| o.status().to_owned()).collect(),
    )
    .s(
        "reason",
        "why the status is not ok",
        outcomes.iter().map(|o| o.reason().to_owned()).collect(),
    )
}

/// A count as stored in a `u64` column (`usize` is at most 64 bits on every
/// target this runs on, so the conversion is exact).
pub(crate) fn count(v: usize) -> u64 {
    v as u64
}
