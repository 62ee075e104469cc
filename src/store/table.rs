//! `Table`: the one in-memory shape every stage reads and writes.
//!
//! Named, typed columns with a unit and a description each, plus string
//! key-value metadata. A table's identity is its *logical content hash*
//! ([`Table::content_hash`]): schema, values and metadata in a canonical byte
//! encoding, never the Parquet bytes, so two writers (or two Parquet versions)
//! that lay the same table out differently still give the same hash, and a
//! recomputed upstream artefact with identical values leaves every downstream
//! key unchanged (early cutoff).

use std::collections::BTreeMap;

/// The typed values of one column.
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnData {
    /// 64-bit floats (physics values). NaN is allowed (e.g. "not resolved").
    F64(Vec<f64>),
    /// Signed integers.
    I64(Vec<i64>),
    /// Unsigned integers (counts, N, steps).
    U64(Vec<u64>),
    /// Text (labels, observable names, status).
    Str(Vec<String>),
    /// Flags.
    Bool(Vec<bool>),
}

impl ColumnData {
    /// Number of rows.
    #[must_use]
    pub fn len(&self) -> usize {
        match self {
            ColumnData::F64(v) => v.len(),
            ColumnData::I64(v) => v.len(),
            ColumnData::U64(v) => v.len(),
            ColumnData::Str(v) => v.len(),
            ColumnData::Bool(v) => v.len(),
        }
    }

    /// True when there are no rows.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The type's name as written in errors and in `store show`.
    #[must_use]
    pub fn type_name(&self) -> &'static str {
        match self {
            ColumnData::F64(_) => "f64",
            ColumnData::I64(_) => "i64",
            ColumnData::U64(_) => "u64",
            ColumnData::Str(_) => "string",
            ColumnData::Bool(_) => "bool",
        }
    }

    /// The value at `row`, formatted for CSV/Markdown export. Floats use
    /// Rust's shortest round-trip form, so a CSV re-read gives the same bits.
    #[must_use]
    pub fn format(&self, row: usize) -> String {
        match self {
            ColumnData::F64(v) => format!("{:?}", v[row]),
            ColumnData::I64(v) => v[row].to_string(),
            ColumnData::U64(v) => v[row].to_string(),
            ColumnData::Str(v) => v[row].clone(),
            ColumnData::Bool(v) => v[row].to_string(),
        }
    }

    fn type_tag(&self) -> u8 {
        match self {
            ColumnData::F64(_) => 1,
            ColumnData::I64(_) => 2,
            ColumnData::U64(_) => 3,
            ColumnData::Str(_) => 4,
            ColumnData::Bool(_) => 5,
        }
    }
}

/// One named column with its unit (`"1"` for dimensionless, `""` for labels)
/// and a one-line description; both travel into the Parquet field metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// Column name, e.g. `p_err`.
    pub name: String,
    /// Unit in the `jamming_sim::units` convention, e.g. `k_e/d_s^2`.
    pub unit: String,
    /// What the column means.
    pub description: String,
    /// The values.
    pub data: ColumnData,
}

/// Errors of building or reading a [`Table`]; each names the column.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TableError {
    /// A column was asked for that the table does not have.
    #[error("table `{table}` has no column `{column}`")]
    MissingColumn {
        /// Table name.
        table: String,
        /// Column name.
        column: String,
    },
    /// A column exists but holds another type.
    #[error("column `{column}` of table `{table}` is {found}, expected {expected}")]
    WrongType {
        /// Table name.
        table: String,
        /// Column name.
        column: String,
        /// Type found.
        found: &'static str,
        /// Type asked for.
        expected: &'static str,
    },
    /// A pushed column's length differs from the table's row count.
    #[error("column `{column}` of table `{table}` has {found} rows, the table has {expected}")]
    Length {
        /// Table name.
        table: String,
        /// Column name.
        column: String,
        /// Its length.
        found: usize,
        /// The table's row count.
        expected: usize,
    },
    /// Two columns with one name.
    #[error("table `{table}` already has a column `{column}`")]
    Duplicate {
        /// Table name.
        table: String,
        /// Column name.
        column: String,
    },
}

/// Metadata key under which an analysis stage explains an empty result.
pub const REASON_KEY: &str = "reason";

/// Metadata key of a stage-written Markdown body for [`Table::to_markdown`].
pub const MARKDOWN_KEY: &str = "markdown";

/// A named table: ordered columns of equal length, plus key-value metadata
/// that is part of the content (unlike the store's provenance metadata).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    name: String,
    columns: Vec<Column>,
    metadata: BTreeMap<String, String>,
}

macro_rules! typed_getter {
    ($fn:ident, $variant:ident, $t:ty, $tname:literal) => {
        /// The values of column `name`, or an error naming the column.
        pub fn $fn(&self, name: &str) -> Result<&[$t], TableError> {
            match &self.column(name)?.data {
                ColumnData::$variant(v) => Ok(v),
                other => Err(TableError::WrongType {
                    table: self.name.clone(),
                    column: name.to_string(),
                    found: other.type_name(),
                    expected: $tname,
                }),
            }
        }
    };
}

impl Table {
    /// An empty table (no columns yet). `name` is the table's public name:
    /// a stage's primary table carries the stage's name, and is exported as
    /// `reports/tables/<name>.csv`.
    #[must_use]
    pub fn new(name: impl Into<String>) -> Self {
        Table {
            name: name.into(),
            columns: Vec::new(),
            metadata: BTreeMap::new(),
        }
    }

    /// The table's name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Appends a column. All columns must have the same length; the first
    /// column fixes it. Errors name the column.
    pub fn push(
        &mut self,
        name: &str,
        unit: &str,
        description: &str,
        data: ColumnData,
    ) -> Result<&mut Self, TableError> {
        if self.columns.iter().any(|c| c.name == name) {
            return Err(TableError::Duplicate {
                table: self.name.clone(),
                column: name.to_string(),
            });
        }
        if let Some(first) = self.columns.first()
            && first.data.len() != data.len()
        {
            return Err(TableError::Length {
                table: self.name.clone(),
                column: name.to_string(),
                found: data.len(),
                expected: first.data.len(),
            });
        }
        self.columns.push(Column {
            name: name.to_string(),
            unit: unit.to_string(),
            description: description.to_string(),
            data,
        });
        Ok(self)
    }

    /// Builder form of [`Table::push`] for f64 columns.
    pub fn with_f64(
        mut self,
        name: &str,
        unit: &str,
        description: &str,
        v: Vec<f64>,
    ) -> Result<Self, TableError> {
        self.push(name, unit, description, ColumnData::F64(v))?;
        Ok(self)
    }

    /// Builder form of [`Table::push`] for u64 columns.
    pub fn with_u64(
        mut self,
        name: &str,
        unit: &str,
        description: &str,
        v: Vec<u64>,
    ) -> Result<Self, TableError> {
        self.push(name, unit, description, ColumnData::U64(v))?;
        Ok(self)
    }

    /// Builder form of [`Table::push`] for i64 columns.
    pub fn with_i64(
        mut self,
        name: &str,
        unit: &str,
        description: &str,
        v: Vec<i64>,
    ) -> Result<Self, TableError> {
        self.push(name, unit, description, ColumnData::I64(v))?;
        Ok(self)
    }

    /// Builder form of [`Table::push`] for string columns.
    pub fn with_str(
        mut self,
        name: &str,
        unit: &str,
        description: &str,
        v: Vec<String>,
    ) -> Result<Self, TableError> {
        self.push(name, unit, description, ColumnData::Str(v))?;
        Ok(self)
    }

    /// Builder form of [`Table::push`] for bool columns.
    pub fn with_bool(
        mut self,
        name: &str,
        unit: &str,
        description: &str,
        v: Vec<bool>,
    ) -> Result<Self, TableError> {
        self.push(name, unit, description, ColumnData::Bool(v))?;
        Ok(self)
    }

    /// Sets a metadata entry (part of the content hash).
    pub fn set_meta(&mut self, key: &str, value: impl Into<String>) -> &mut Self {
        self.metadata.insert(key.to_string(), value.into());
        self
    }

    /// Builder form of [`Table::set_meta`].
    #[must_use]
    pub fn with_meta(mut self, key: &str, value: impl Into<String>) -> Self {
        self.set_meta(key, value);
        self
    }

    /// A metadata entry.
    #[must_use]
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }

    /// All metadata entries, sorted by key.
    #[must_use]
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// Marks the table as an explained empty result: why there is no data.
    /// An analysis stage that finds nothing usable returns its usual columns
    /// with zero rows and this reason, never an error.
    pub fn set_reason(&mut self, reason: impl Into<String>) -> &mut Self {
        self.set_meta(REASON_KEY, reason)
    }

    /// The reason recorded by [`Table::set_reason`], if any.
    #[must_use]
    pub fn reason(&self) -> Option<&str> {
        self.meta(REASON_KEY)
    }

    /// The columns, in order.
    #[must_use]
    pub fn columns(&self) -> &[Column] {
        &self.columns
    }

    /// Number of rows (0 for a table without columns).
    #[must_use]
    pub fn n_rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.data.len())
    }

    /// True when the table has a column `name`.
    #[must_use]
    pub fn has_column(&self, name: &str) -> bool {
        self.columns.iter().any(|c| c.name == name)
    }

    /// Column `name`, or an error naming it.
    pub fn column(&self, name: &str) -> Result<&Column, TableError> {
        self.columns
            .iter()
            .find(|c| c.name == name)
            .ok_or_else(|| TableError::MissingColumn {
                table: self.name.clone(),
                column: name.to_string(),
            })
    }

    typed_getter!(f64, F64, f64, "f64");
    typed_getter!(i64, I64, i64, "i64");
    typed_getter!(u64, U64, u64, "u64");
    typed_getter!(str, Str, String, "string");
    typed_getter!(bool, Bool, bool, "bool");

    /// The canonical byte encoding the content hash is taken over: a version
    /// tag, the name, every column's name, unit, description, type and
    /// values (floats by exact bit pattern, little-endian; strings length-
    /// prefixed), then the metadata in key order.
    #[must_use]
    pub fn canonical_bytes(&self) -> Vec<u8> {
        fn put_str(out: &mut Vec<u8>, s: &str) {
            out.extend_from_slice(&(s.len() as u64).to_le_bytes());
            out.extend_from_slice(s.as_bytes());
        }
        let mut out = Vec::with_capacity(64 + self.n_rows() * self.columns.len() * 8);
        out.extend_from_slice(b"jamming.table.v1\0");
        put_str(&mut out, &self.name);
        out.extend_from_slice(&(self.columns.len() as u64).to_le_bytes());
        for c in &self.columns {
            put_str(&mut out, &c.name);
            put_str(&mut out, &c.unit);
            put_str(&mut out, &c.description);
            out.push(c.data.type_tag());
            out.extend_from_slice(&(c.data.len() as u64).to_le_bytes());
            match &c.data {
                ColumnData::F64(v) => v
                    .iter()
                    .for_each(|x| out.extend_from_slice(&x.to_bits().to_le_bytes())),
                ColumnData::I64(v) => v
                    .iter()
                    .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
                ColumnData::U64(v) => v
                    .iter()
                    .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
                ColumnData::Str(v) => v.iter().for_each(|s| put_str(&mut out, s)),
                ColumnData::Bool(v) => v.iter().for_each(|b| out.push(u8::from(*b))),
            }
        }
        out.extend_from_slice(&(self.metadata.len() as u64).to_le_bytes());
        for (k, v) in &self.metadata {
            put_str(&mut out, k);
            put_str(&mut out, v);
        }
        out
    }

    /// Logical content hash (blake3 of [`Table::canonical_bytes`]), hex.
    #[must_use]
    pub fn content_hash(&self) -> String {
        blake3::hash(&self.canonical_bytes()).to_hex().to_string()
    }

    /// CSV text: a header of column names, then one line per row. Fields
    /// holding a comma, quote or newline are quoted.
    #[must_use]
    pub fn to_csv(&self) -> String {
        fn field(s: &str) -> String {
            if s.contains([',', '"', '\n']) {
                format!("\"{}\"", s.replace('"', "\"\""))
            } else {
                s.to_string()
            }
        }
        let mut out = self
            .columns
            .iter()
            .map(|c| field(&c.name))
            .collect::<Vec<_>>()
            .join(",");
        out.push('\n');
        for r in 0..self.n_rows() {
            let line: Vec<String> = self
                .columns
                .iter()
                .map(|c| field(&c.data.format(r)))
                .collect();
            out.push_str(&line.join(","));
            out.push('\n');
        }
        out
    }

    /// Markdown text: a title, the reason if the table is an explained empty
    /// result, a pipe table, and the units under it. A stage that knows a
    /// better human layout than one column per field (Table I's
    /// "value ± error" cells) stores it under [`MARKDOWN_KEY`], and that body
    /// replaces the generated pipe table; the CSV always keeps every column.
    #[must_use]
    pub fn to_markdown(&self) -> String {
        let mut out = format!("# {}\n\n", self.name);
        if let Some(reason) = self.reason() {
            out.push_str(&format!("No rows: {reason}\n\n"));
        }
        if let Some(body) = self.meta(MARKDOWN_KEY).filter(|b| !b.trim().is_empty()) {
            out.push_str(body.trim_end());
            out.push('\n');
            return self.push_units(out);
        }
        let names: Vec<&str> = self.columns.iter().map(|c| c.name.as_str()).collect();
        out.push_str(&format!("| {} |\n", names.join(" | ")));
        out.push_str(&format!("|{}\n", "---|".repeat(names.len().max(1))));
        for r in 0..self.n_rows() {
            let cells: Vec<String> = self
                .columns
                .iter()
                .map(|c| match &c.data {
                    ColumnData::F64(v) => format_sig(v[r]),
                    other => other.format(r).replace('|', "\\|"),
                })
                .collect();
            out.push_str(&format!("| {} |\n", cells.join(" | ")));
        }
        self.push_units(out)
    }

    fn push_units(&self, mut out: String) -> String {
        out.push_str("\nUnits: ");
        let units: Vec<String> = self
            .columns
            .iter()
            .filter(|c| !c.unit.is_empty())
            .map(|c| format!("`{}` [{}]", c.name, c.unit))
            .collect();
        out.push_str(&units.join(", "));
        out.push('\n');
        out
    }
}

/// Six significant digits for Markdown (the CSV keeps full precision).
fn format_sig(x: f64) -> String {
    if x.is_finite() && x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e6) {
        format!("{x:.5e}")
    } else if x.is_finite() {
        let s = format!("{x:.6}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{x}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        Table::new("t")
            .with_f64("x", "1", "a value", vec![1.0, -0.5])
            .and_then(|t| t.with_u64("n", "", "a count", vec![3, 4]))
            .and_then(|t| t.with_str("s", "", "a label", vec!["a".into(), "b,c".into()]))
            .expect("sample table")
    }

    #[test]
    fn content_hash_sees_values_metadata_and_units() {
        let a = sample();
        assert_eq!(a.content_hash(), sample().content_hash());
        let mut b = sample();
        if let ColumnData::F64(v) = &mut b.columns[0].data {
            v[1] = -0.500_000_000_000_000_1;
        }
        assert_ne!(
            a.content_hash(),
            b.content_hash(),
            "one ulp must change the hash"
        );
        let c = sample().with_meta("reason", "none");
        assert_ne!(a.content_hash(), c.content_hash());
        let mut d = sample();
        d.columns[0].unit = "k_e".into();
        assert_ne!(a.content_hash(), d.content_hash());
    }

    #[test]
    fn errors_name_table_and_column() {
        let t = sample();
        let e = t.f64("missing").expect_err("no such column");
        assert_eq!(e.to_string(), "table `t` has no column `missing`");
        assert!(matches!(t.f64("n"), Err(TableError::WrongType { .. })));
        let e = sample()
            .with_f64("y", "1", "", vec![1.0])
            .expect_err("length mismatch");
        assert!(matches!(
            e,
            TableError::Length {
                found: 1,
                expected: 2,
                ..
            }
        ));
        assert!(matches!(
            sample().with_f64("x", "1", "", vec![1.0, 2.0]),
            Err(TableError::Duplicate { .. })
        ));
    }

    #[test]
    fn csv_quotes_and_round_trips_floats() {
        let t = sample();
        let csv = t.to_csv();
        assert_eq!(csv, "x,n,s\n1.0,3,a\n-0.5,4,\"b,c\"\n");
        let x = 0.1 + 0.2;
        let t = Table::new("u")
            .with_f64("x", "1", "", vec![x])
            .expect("table");
        let line = t.to_csv().lines().nth(1).expect("row").to_string();
        let back: f64 = line.parse().expect("parse");
        assert_eq!(back.to_bits(), x.to_bits());
    }

    #[test]
    fn markdown_uses_the_stage_layout_when_given_and_csv_keeps_columns() {
        let plain = Table::new("table1")
            .with_f64("phiJ", "1", "", vec![0.84335])
            .expect("t")
            .with_f64("phiJ_err", "1", "", vec![1e-4])
            .expect("t");
        let csv = plain.to_csv();
        let body = "| source | φ_J |\n|---|---|\n| this run | 0.84335 ± 0.00010 |\n";
        let laid = plain.clone().with_meta(MARKDOWN_KEY, body);
        let md = laid.to_markdown();
        assert!(md.starts_with("# table1\n\n"), "{md}");
        assert!(md.contains("| this run | 0.84335 ± 0.00010 |"), "{md}");
        let generated = "| phiJ | phiJ_err |";
        assert!(!md.contains(generated), "generated table still there: {md}");
        assert!(md.contains("Units: "), "{md}");
        assert_eq!(laid.to_csv(), csv, "CSV unchanged by the layout");
        // Without the entry, or with a blank one, the generated table stays.
        assert!(plain.to_markdown().contains(generated));
        let blank = plain.with_meta(MARKDOWN_KEY, "  \n");
        assert!(blank.to_markdown().contains(generated));
    }

    #[test]
    fn markdown_reports_reason() {
        let mut t = Table::new("hardcore")
            .with_f64("phiJ", "1", "", vec![])
            .expect("t");
        t.set_reason("no hard-core points");
        assert_eq!(t.n_rows(), 0);
        let md = t.to_markdown();
        assert!(md.contains("No rows: no hard-core points"), "{md}");
    }
}
