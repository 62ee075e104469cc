//! The report's view of a stage output: named columns plus key-value
//! metadata, read **by column name** (the tables' column contracts), so the report
//! never depends on the Rust row types of the stages that wrote them.

use std::collections::BTreeMap;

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

    #[test]
    fn numbers_format_deterministically() {
        assert_eq!(fmt_num(0.84335), "0.84335");
        assert_eq!(fmt_num(5e-6), "5e-6");
        assert_eq!(fmt_num(2.5e-5), "2.5e-5");
        assert_eq!(fmt_num(2.0), "2");
        assert_eq!(fmt_num(0.0), "0");
    }
}
