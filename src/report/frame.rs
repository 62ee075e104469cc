//! The report's view of a stage output: named columns plus key-value
//! metadata, read **by column name** (the tables' column contracts), so the report
//! never depends on the Rust row types of the stages that wrote them.

use std::collections::BTreeMap;

use crate::analysis::average::{Average, Exclusion, exclusion, main_n};

/// One column of a [`Frame`]: the store's own typed column, so a stage
/// output enters the report without a second copy of the type.
pub use crate::store::ColumnData as Column;

/// The value in row `i` of `c` as text, the way tables in the report print it.
#[must_use]
pub fn cell(c: &Column, i: usize) -> String {
    match c {
        Column::F64(v) => fmt_num(v[i]),
        Column::I64(v) => v[i].to_string(),
        Column::U64(v) => v[i].to_string(),
        Column::Bool(v) => v[i].to_string(),
        Column::Str(v) => v[i].clone(),
    }
}

/// Formats a number for tables: short, fixed rules, so output is deterministic.
#[must_use]
pub fn fmt_num(v: f64) -> String {
    if v.is_nan() {
        return "NaN".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let s = format!("{v:.6}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    } else {
        // Five significant digits, trailing zeros of the mantissa dropped.
        let s = format!("{v:.4e}");
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.')),
            None => s,
        }
    }
}

/// Three significant digits (strains are targets, not measurements).
#[must_use]
pub fn sig3(v: f64) -> String {
    fmt_num(format!("{v:.2e}").parse().unwrap_or(v))
}

/// A table: ordered named columns of equal length, plus metadata.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    columns: Vec<(String, Column)>,
    /// Key-value metadata (stage, key, wall time, reason of an empty result, ...).
    pub meta: BTreeMap<String, String>,
}

impl Frame {
    /// An empty frame with no columns.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or replaces) a column. Columns keep their insertion order.
    #[must_use]
    pub fn with(mut self, name: &str, col: Column) -> Self {
        self.push(name, col);
        self
    }

    /// Adds (or replaces) a column.
    pub fn push(&mut self, name: &str, col: Column) {
        if let Some(slot) = self.columns.iter_mut().find(|(n, _)| n == name) {
            slot.1 = col;
        } else {
            self.columns.push((name.to_string(), col));
        }
    }

    /// Adds a metadata entry.
    #[must_use]
    pub fn with_meta(mut self, key: &str, value: &str) -> Self {
        self.meta.insert(key.to_string(), value.to_string());
        self
    }

    /// Rows (of the first column; all columns have the same length).
    #[must_use]
    pub fn n_rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, c)| c.len())
    }

    /// Column names, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.columns.iter().map(|(n, _)| n.as_str())
    }

    /// The column called `name`; failing an exact match, the one whose name
    /// differs only in ASCII case (stages write `I` or `i`, `mu_J` or `mu_j`).
    #[must_use]
    pub fn column(&self, name: &str) -> Option<&Column> {
        self.columns
            .iter()
            .find(|(n, _)| n == name)
            .or_else(|| {
                self.columns
                    .iter()
                    .find(|(n, _)| n.eq_ignore_ascii_case(name))
            })
            .map(|(_, c)| c)
    }

    /// A numeric column as f64 (integers and booleans convert; strings do not).
    #[must_use]
    pub fn f64s(&self, name: &str) -> Option<Vec<f64>> {
        match self.column(name)? {
            Column::F64(v) => Some(v.clone()),
            Column::I64(v) => Some(v.iter().map(|&x| x as f64).collect()),
            Column::U64(v) => Some(v.iter().map(|&x| x as f64).collect()),
            Column::Bool(v) => Some(v.iter().map(|&x| f64::from(u8::from(x))).collect()),
            Column::Str(_) => None,
        }
    }

    /// A column as text, whatever its type.
    #[must_use]
    pub fn strs(&self, name: &str) -> Option<Vec<String>> {
        let c = self.column(name)?;
        Some((0..c.len()).map(|i| cell(c, i)).collect())
    }

    /// A boolean column; numeric columns count as true when non-zero, strings
    /// when they read "true".
    #[must_use]
    pub fn bools(&self, name: &str) -> Option<Vec<bool>> {
        match self.column(name)? {
            Column::Bool(v) => Some(v.clone()),
            Column::Str(v) => Some(v.iter().map(|s| s.eq_ignore_ascii_case("true")).collect()),
            _ => self
                .f64s(name)
                .map(|v| v.iter().map(|&x| x != 0.0).collect()),
        }
    }

    /// Why this table is empty, when the stage said so (metadata `reason`, or
    /// the first non-empty cell of a `reason` column).
    #[must_use]
    pub fn reason(&self) -> Option<String> {
        if let Some(r) = self.meta.get("reason").filter(|r| !r.is_empty()) {
            return Some(r.clone());
        }
        self.strs("reason")?.into_iter().find(|r| !r.is_empty())
    }
}

/// A state point of `averages` as the report reads it: the analyses' own
/// row and why the one exclusion rule leaves it out, if it does (drawn
/// hollow in every figure).
#[derive(Debug, Clone, Copy)]
pub struct StatePoint {
    pub avg: Average,
    pub excluded: Option<Exclusion>,
}

impl StatePoint {
    /// Kept by the exclusion rule: a result.
    #[must_use]
    pub fn usable(&self) -> bool {
        self.excluded.is_none()
    }
}

impl std::ops::Deref for StatePoint {
    type Target = Average;
    fn deref(&self) -> &Average {
        &self.avg
    }
}

impl Frame {
    /// The rows of an `averages` table (or an import's): `phi, gdot, p,
    /// p_err, sigma, sigma_err` required; `N` (0 where absent: unknown),
    /// `mu, mu_err` (NaN where absent), `steady`, `plateau` optional.
    ///
    /// # Errors
    /// A required column that is missing, named.
    pub fn averages(&self) -> Result<Vec<StatePoint>, String> {
        let need = |c: &str| {
            self.f64s(c)
                .ok_or_else(|| format!("averages has no column `{c}`"))
        };
        let (phi, gdot, p, pe, s, se) = (
            need("phi")?,
            need("gdot")?,
            need("p")?,
            need("p_err")?,
            need("sigma")?,
            need("sigma_err")?,
        );
        let rows = phi.len();
        let n = self.f64s("N").unwrap_or_else(|| vec![0.0; rows]);
        let nan = || vec![f64::NAN; rows];
        let mu = self.f64s("mu").unwrap_or_else(nan);
        let mue = self.f64s("mu_err").unwrap_or_else(nan);
        let steady = self.bools("steady");
        let plateau = self.bools("plateau");
        Ok((0..rows)
            .map(|i| StatePoint {
                avg: Average {
                    phi: phi[i],
                    gdot: gdot[i],
                    // N is a count: stored as an integer, read as f64.
                    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                    n: if n[i].is_finite() && n[i] > 0.0 {
                        n[i].round() as u64
                    } else {
                        0
                    },
                    p: p[i],
                    p_err: pe[i],
                    sigma: s[i],
                    sigma_err: se[i],
                    mu: mu[i],
                    mu_err: mue[i],
                },
                excluded: exclusion(
                    steady.as_ref().map(|v| v[i]),
                    plateau.as_ref().map(|v| v[i]),
                ),
            })
            .collect())
    }

    /// The campaign's main N ([`main_n`]: the N with the most state
    /// points), `None` without averages rows or an `N` column.
    #[must_use]
    pub fn main_n(&self) -> Option<u64> {
        let rows: Vec<Average> = self.averages().ok()?.iter().map(|r| r.avg).collect();
        main_n(&rows).filter(|&n| n > 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_columns_by_name_with_conversions() {
        let f = Frame::new()
            .with("a", Column::I64(vec![1, -2]))
            .with("b", Column::Str(vec!["x".into(), "y".into()]))
            .with("ok", Column::Bool(vec![true, false]));
        assert_eq!(f.f64s("a"), Some(vec![1.0, -2.0]));
        assert_eq!(f.f64s("b"), None, "strings are not numbers");
        assert_eq!(f.strs("a"), Some(vec!["1".into(), "-2".into()]));
        assert_eq!(f.bools("ok"), Some(vec![true, false]));
        assert_eq!(f.n_rows(), 2);
        assert!(f.column("missing").is_none());
        assert_eq!(
            f.f64s("A"),
            Some(vec![1.0, -2.0]),
            "case-insensitive fallback"
        );
    }

    #[test]
    fn reason_comes_from_metadata_or_column() {
        let f = Frame::new().with_meta("reason", "no hard-core points");
        assert_eq!(f.reason().as_deref(), Some("no hard-core points"));
        let g = Frame::new().with(
            "reason",
            Column::Str(vec![String::new(), "too few N".into()]),
        );
        assert_eq!(g.reason().as_deref(), Some("too few N"));
        assert_eq!(Frame::new().reason(), None);
    }

    /// The averages rows carry the one exclusion rule and the one main-N
    /// rule: a `steady = false` row is excluded, and with N = 512 on two
    /// rows against one of 128 the main N is 512.
    #[test]
    fn averages_rows_carry_the_exclusion_and_main_n_rules() {
        let f = Frame::new()
            .with("phi", Column::F64(vec![0.84, 0.84, 0.85]))
            .with("gdot", Column::F64(vec![1e-4, 1e-5, 1e-4]))
            .with("N", Column::U64(vec![512, 512, 128]))
            .with("p", Column::F64(vec![1.0, 2.0, 3.0]))
            .with("p_err", Column::F64(vec![0.1; 3]))
            .with("sigma", Column::F64(vec![0.5; 3]))
            .with("sigma_err", Column::F64(vec![0.05; 3]))
            .with("steady", Column::Bool(vec![true, false, true]));
        let rows = f.averages().expect("rows");
        assert_eq!(rows.len(), 3);
        assert!(rows[0].usable() && !rows[1].usable() && rows[2].usable());
        assert_eq!(rows[1].excluded, Some(Exclusion::Unsteady));
        assert!(rows[0].mu.is_nan(), "no mu column: NaN, not 0");
        assert_eq!(f.main_n(), Some(512));
        let bad = Frame::new().with("phi", Column::F64(vec![0.84]));
        assert!(bad.averages().expect_err("no gdot").contains("`gdot`"));
        assert_eq!(bad.main_n(), None);
    }

    #[test]
    fn numbers_format_deterministically() {
        assert_eq!(fmt_num(0.84335), "0.84335");
        assert_eq!(fmt_num(5e-6), "5e-6");
        assert_eq!(fmt_num(2.5e-5), "2.5e-5");
        assert_eq!(fmt_num(2.0), "2");
        assert_eq!(fmt_num(0.0), "0");
    }
}
