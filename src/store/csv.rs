//! Averages from another code: a CSV with header
//! `phi,gdot,N,p,p_err,sigma,sigma_err`, optionally `mu,mu_err` (μ = σ/p and
//! its error from the time series, e.g. a jackknife: p and σ are strongly
//! correlated, so propagating their errors overstates it); both or neither.
//! Other columns are ignored; lines starting with `#` are comments.
//!
//! polars reads the file with every column as text; each row is then
//! validated here, so an error names the file, the line (1 = header), the
//! column and the reason, and nothing is written unless every row is valid.

use std::path::Path;

use polars::prelude::*;

use crate::analysis::average::Average;

/// The required columns, in the contract's order.
pub const COLUMNS: [&str; 7] = ["phi", "gdot", "N", "p", "p_err", "sigma", "sigma_err"];

/// The optional columns: μ and its error from the source's time series.
pub const MU_COLUMNS: [&str; 2] = ["mu", "mu_err"];

/// A bad averages CSV.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CsvError {
    /// File unreadable or not CSV.
    #[error("{path}: {reason}")]
    File {
        /// File.
        path: String,
        /// Why.
        reason: String,
    },
    /// A required column is absent.
    #[error("{path}: line 1: missing column `{column}` (need {})", COLUMNS.join(","))]
    MissingColumn {
        /// File.
        path: String,
        /// Column.
        column: String,
    },
    /// One bad value.
    #[error("{path}: line {line}, column `{column}`: {reason}")]
    Value {
        /// File.
        path: String,
        /// 1-based line (the header is line 1).
        line: usize,
        /// Column.
        column: String,
        /// Why.
        reason: String,
    },
}

/// A CSV read with every column as text: each value is checked where it
/// is used, so an error names the file, the line and the column. The
/// averages are read from it by [`averages_of`]; a caller that needs more
/// columns of the same file (the forecast's `strain`) reads them here too.
pub struct CsvText {
    path: String,
    df: DataFrame,
    /// The file's 1-based line of each line polars read (header first):
    /// comment and blank lines are dropped before it reads.
    line_of: Vec<usize>,
}

/// The file's text without its comment lines (first non-blank character
/// `#`, as other codes write headers of provenance) and blank lines, and
/// for each kept line its 1-based line in the file, so every error still
/// names the line a user sees in an editor.
fn without_comments(bytes: &[u8]) -> Result<(String, Vec<usize>), String> {
    let text = std::str::from_utf8(bytes)
        .map_err(|e| format!("not UTF-8 text (byte {}): not a CSV", e.valid_up_to()))?;
    let mut kept = String::with_capacity(text.len());
    let mut line_of = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let t = l.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        kept.push_str(l);
        kept.push('\n');
        line_of.push(i + 1);
    }
    if line_of.is_empty() {
        return Err("no header line (the file is empty or only comments)".into());
    }
    Ok((kept, line_of))
}

impl CsvText {
    /// Reads `path` (every column as text).
    ///
    /// # Errors
    /// An unreadable file or one that is not CSV.
    pub fn read(path: &Path) -> Result<Self, CsvError> {
        let p = path.display().to_string();
        let bytes = super::read_bytes(path).map_err(|e| CsvError::File {
            path: p.clone(),
            reason: e.to_string(),
        })?;
        let (text, line_of) = without_comments(&bytes).map_err(|reason| CsvError::File {
            path: p.clone(),
            reason,
        })?;
        let df = CsvReadOptions::default()
            .with_has_header(true)
            .with_infer_schema_length(Some(0))
            .into_reader_with_file_handle(std::io::Cursor::new(text.into_bytes()))
            .finish()
            .map_err(|e| CsvError::File {
                path: p.clone(),
                reason: format!("not a readable CSV: {e}"),
            })?;
        Ok(CsvText {
            path: p,
            df,
            line_of,
        })
    }

    /// The file, as errors name it.
    #[must_use]
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Data rows (the header not counted).
    #[must_use]
    pub fn rows(&self) -> usize {
        self.df.height()
    }

    fn file_error(&self, reason: String) -> CsvError {
        CsvError::File {
            path: self.path.clone(),
            reason,
        }
    }

    /// The file's line of data row `row` (0-based).
    #[must_use]
    pub fn line(&self, row: usize) -> usize {
        self.line_of.get(row + 1).copied().unwrap_or(row + 2)
    }

    /// A bad value in data row `row` (0-based; its line in the file).
    #[must_use]
    pub fn bad_value(&self, row: usize, column: &str, reason: String) -> CsvError {
        CsvError::Value {
            path: self.path.clone(),
            line: self.line(row),
            column: column.to_string(),
            reason,
        }
    }

    /// Column `name` as text; `None` when the file has no such column.
    ///
    /// # Errors
    /// A column polars cannot give as text.
    pub fn column(&self, name: &str) -> Result<Option<Vec<Option<String>>>, CsvError> {
        let Ok(col) = self.df.column(name) else {
            return Ok(None);
        };
        let s = col
            .str()
            .map_err(|e| self.file_error(format!("column `{name}`: {e}")))?;
        Ok(Some(s.iter().map(|v| v.map(str::to_string)).collect()))
    }

    /// Column `name` with each value (trimmed, with its 0-based row) parsed
    /// by `parse`; `None` when the file has no such column.
    fn parsed<T>(
        &self,
        name: &str,
        parse: impl Fn(usize, &str) -> Result<T, CsvError>,
    ) -> Result<Option<Vec<T>>, CsvError> {
        let Some(col) = self.column(name)? else {
            return Ok(None);
        };
        col.iter()
            .enumerate()
            .map(|(r, v)| parse(r, v.as_deref().map(str::trim).unwrap_or_default()))
            .collect::<Result<Vec<T>, CsvError>>()
            .map(Some)
    }

    /// Column `name` as finite numbers; `None` when the file has no such
    /// column.
    ///
    /// # Errors
    /// An empty value, or one that is not a finite number, naming its line.
    pub fn numbers(&self, name: &str) -> Result<Option<Vec<f64>>, CsvError> {
        self.parsed(name, |r, s| {
            if s.is_empty() {
                return Err(self.bad_value(r, name, "empty".into()));
            }
            let x: f64 = s
                .parse()
                .map_err(|_| self.bad_value(r, name, format!("`{s}` is not a number")))?;
            if x.is_finite() {
                Ok(x)
            } else {
                Err(self.bad_value(r, name, format!("`{s}` is not finite")))
            }
        })
    }

    /// Column `name` as flags (`true`/`false`, any case, or `1`/`0`);
    /// `None` when the file has no such column.
    ///
    /// # Errors
    /// A value that is not a flag, naming its line.
    pub fn flags(&self, name: &str) -> Result<Option<Vec<bool>>, CsvError> {
        self.parsed(name, |r, s| match s.to_ascii_lowercase().as_str() {
            "true" | "1" => Ok(true),
            "false" | "0" => Ok(false),
            _ => Err(self.bad_value(r, name, format!("`{s}` is not true/false"))),
        })
    }
}

/// Reads and validates an averages CSV.
///
/// # Errors
/// As [`CsvText::read`] and [`averages_of`].
pub fn read_averages(path: &Path) -> Result<Vec<Average>, CsvError> {
    averages_of(&CsvText::read(path)?)
}

/// The averages rows of a CSV: the contract columns, validated row by row.
///
/// # Errors
/// A missing column, or a bad value naming its line and column.
pub fn averages_of(csv: &CsvText) -> Result<Vec<Average>, CsvError> {
    let p = csv.path().to_string();
    let file = |reason: String| csv.file_error(reason);
    let mut cols = Vec::new();
    for c in COLUMNS {
        cols.push(csv.column(c)?.ok_or_else(|| CsvError::MissingColumn {
            path: p.clone(),
            column: c.to_string(),
        })?);
    }
    let has_mu = MU_COLUMNS.map(|c| csv.df.column(c).is_ok());
    if has_mu[0] != has_mu[1] {
        let missing = MU_COLUMNS[usize::from(has_mu[0])];
        return Err(file(format!(
            "line 1: column `{missing}` missing: the optional columns mu,mu_err come together"
        )));
    }
    if has_mu[0] {
        for c in MU_COLUMNS {
            cols.push(
                csv.column(c)?
                    .ok_or_else(|| file(format!("column `{c}` missing")))?,
            );
        }
    }
    let names: Vec<&str> = COLUMNS.iter().chain(MU_COLUMNS.iter()).copied().collect();
    if csv.rows() == 0 {
        return Err(file("no data rows".into()));
    }
    let mut rows = Vec::with_capacity(csv.rows());
    #[allow(clippy::needless_range_loop)] // r indexes every column and numbers the line
    for r in 0..csv.rows() {
        let line = csv.line(r);
        let val = |j: usize| -> Result<&str, CsvError> {
            cols[j][r]
                .as_deref()
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .ok_or_else(|| CsvError::Value {
                    path: p.clone(),
                    line,
                    column: names[j].to_string(),
                    reason: "empty".into(),
                })
        };
        let num = |j: usize| -> Result<f64, CsvError> {
            let s = val(j)?;
            let bad = |reason: String| CsvError::Value {
                path: p.clone(),
                line,
                column: names[j].to_string(),
                reason,
            };
            let x: f64 = s
                .parse()
                .map_err(|_| bad(format!("`{s}` is not a number")))?;
            if !x.is_finite() {
                return Err(bad(format!("`{s}` is not finite")));
            }
            Ok(x)
        };
        let bad = |j: usize, reason: String| CsvError::Value {
            path: p.clone(),
            line,
            column: names[j].to_string(),
            reason,
        };
        let phi = num(0)?;
        if !(phi > 0.0 && phi < 1.0) {
            return Err(bad(0, format!("{phi}: φ must lie in (0, 1)")));
        }
        let gdot = num(1)?;
        if gdot <= 0.0 {
            return Err(bad(1, format!("{gdot}: γ̇ must be > 0")));
        }
        let n_text = val(2)?;
        let n: u64 = n_text
            .parse()
            .map_err(|_| bad(2, format!("`{n_text}` is not a positive integer")))?;
        if n < 2 {
            return Err(bad(2, format!("{n}: N must be >= 2")));
        }
        let (pv, pe, sv, se) = (num(3)?, num(4)?, num(5)?, num(6)?);
        if pv <= 0.0 {
            return Err(bad(3, format!("{pv}: p must be > 0")));
        }
        for (j, e) in [(4, pe), (6, se)] {
            if e < 0.0 {
                return Err(bad(j, format!("{e}: an error cannot be negative")));
            }
            if e <= 0.0 {
                return Err(bad(
                    j,
                    format!("{e}: a zero error would give this point infinite weight in the fits"),
                ));
            }
        }
        let (mu, mu_err) = if has_mu[0] {
            let (m, me) = (num(7)?, num(8)?);
            if me <= 0.0 {
                return Err(bad(8, format!("{me}: the error of μ must be > 0")));
            }
            (m, me)
        } else {
            (f64::NAN, f64::NAN)
        };
        rows.push(Average {
            phi,
            gdot,
            n,
            p: pv,
            p_err: pe,
            sigma: sv,
            sigma_err: se,
            mu,
            mu_err,
        });
    }
    let mut seen = std::collections::BTreeMap::new();
    for (i, a) in rows.iter().enumerate() {
        if let Some(first) = seen.insert((a.n, a.phi.to_bits(), a.gdot.to_bits()), csv.line(i)) {
            return Err(CsvError::Value {
                path: p.clone(),
                line: csv.line(i),
                column: "phi,gdot,N".into(),
                reason: format!("duplicate state point (also on line {first})"),
            });
        }
    }
    Ok(rows)
}

/// A Parquet file as polars prints it (for `jamming store show`, and the
/// proof that the files are readable by polars).
pub fn show_parquet(path: &Path) -> Result<String, CsvError> {
    let df = read_parquet_polars(path)?;
    Ok(format!("{df}"))
}

/// Reads a Parquet file with polars.
pub fn read_parquet_polars(path: &Path) -> Result<DataFrame, CsvError> {
    let file = |reason: String| CsvError::File {
        path: path.display().to_string(),
        reason,
    };
    let f = std::fs::File::open(path).map_err(|e| file(e.to_string()))?;
    ParquetReader::new(f)
        .finish()
        .map_err(|e| file(format!("polars cannot read it: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<Vec<Average>, CsvError> {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("a.csv");
        std::fs::write(&p, text).expect("write");
        read_averages(&p)
    }

    const H: &str = "phi,gdot,N,p,p_err,sigma,sigma_err\n";

    #[test]
    fn good_file_parses_exactly() {
        let rows = read(&format!(
            "{H}0.84,1e-5,1024,0.002,1e-5,0.0005,2e-6\n0.83,1e-5,1024,0.001,1e-5,0.0003,2e-6\n"
        ))
        .expect("good");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].gdot.to_bits(), 1e-5f64.to_bits());
        assert_eq!(rows[1].n, 1024);
    }

    #[test]
    fn comment_lines_are_skipped_and_errors_keep_the_files_line_numbers() {
        // A provenance header and a comment between rows, as other codes
        // write them: read, and an error on the row after the comments is
        // reported at its line in the file (7), not its data row (2).
        let text = format!(
            "# from code X, 2026\n#\n{H}0.84,1e-5,64,1,0.1,1,0.1\n  # a note\n\n0.85,fast,64,1,0,1,0\n"
        );
        let e = read(&text).expect_err("bad gdot");
        assert!(
            e.to_string()
                .ends_with("line 7, column `gdot`: `fast` is not a number"),
            "{e}"
        );
        let good = format!("# header\n{H}0.84,1e-5,64,1,0.1,1,0.1\n# end\n");
        assert_eq!(read(&good).expect("comments only around rows").len(), 1);
        let e = read("# nothing but a comment\n").expect_err("no header");
        assert!(e.to_string().contains("no header line"), "{e}");
        // Duplicates name both lines of the file.
        let dup = format!("{H}# c\n0.84,1e-5,64,1,0.1,1,0.1\n0.84,1e-5,64,1,0.1,1,0.1\n");
        let e = read(&dup).expect_err("dup");
        assert!(
            e.to_string()
                .contains("line 4, column `phi,gdot,N`: duplicate state point (also on line 3)"),
            "{e}"
        );
    }

    #[test]
    fn each_bad_value_names_line_and_column() {
        let e = read("phi,gdot,N,p,p_err,sigma\n0.84,1e-5,64,1,0,1\n").expect_err("missing");
        assert!(
            matches!(&e, CsvError::MissingColumn { column, .. } if column == "sigma_err"),
            "{e}"
        );
        let e = read(&format!(
            "{H}0.84,1e-5,64,1,0.1,1,0.1\n0.85,fast,64,1,0,1,0\n"
        ))
        .expect_err("text");
        assert!(
            e.to_string()
                .ends_with("line 3, column `gdot`: `fast` is not a number"),
            "{e}"
        );
        let e = read(&format!("{H}0.84,1e-5,64,1,-0.1,1,0\n")).expect_err("negative");
        assert!(
            e.to_string()
                .contains("line 2, column `p_err`: -0.1: an error cannot be negative"),
            "{e}"
        );
        let e = read(&format!("{H}0.84,1e-5,64,1,0.1,1,0\n")).expect_err("zero");
        assert!(
            e.to_string().contains(
                "line 2, column `sigma_err`: 0: a zero error would give this point infinite weight in the fits"
            ),
            "{e}"
        );
        let e = read(&format!("{H}0.84,1e-5,64,NaN,0.1,1,0\n")).expect_err("nan");
        assert!(
            e.to_string()
                .contains("line 2, column `p`: `NaN` is not finite"),
            "{e}"
        );
    }

    #[test]
    fn optional_mu_columns_are_read_and_checked() {
        // Without them μ is unknown here (NaN): the analysis then propagates.
        let rows = read(&format!("{H}0.84,1e-5,1024,0.002,1e-5,0.0005,2e-6\n")).expect("good");
        assert!(rows[0].mu.is_nan() && rows[0].mu_err.is_nan());
        let h = "phi,gdot,N,p,p_err,sigma,sigma_err,mu,mu_err\n";
        let rows = read(&format!(
            "{h}0.84,1e-5,1024,0.002,1e-5,0.0005,2e-6,0.25,0.001\n"
        ))
        .expect("good");
        assert_eq!(rows[0].mu.to_bits(), 0.25f64.to_bits());
        assert_eq!(rows[0].mu_err.to_bits(), 0.001f64.to_bits());
        let e = read(&format!(
            "{h}0.84,1e-5,1024,0.002,1e-5,0.0005,2e-6,0.25,0\n"
        ))
        .expect_err("zero error");
        assert!(e.to_string().contains("column `mu_err`"), "{e}");
        let e = read("phi,gdot,N,p,p_err,sigma,sigma_err,mu\n0.84,1e-5,64,1,0,1,0,1\n")
            .expect_err("mu without mu_err");
        assert!(e.to_string().contains("`mu_err` missing"), "{e}");
    }
}
