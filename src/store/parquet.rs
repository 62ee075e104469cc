//! Parquet encoding of a [`Table`] plus its provenance (arrow-rs + parquet).
//!
//! Column units and descriptions go into the Arrow field metadata (pyarrow
//! shows them as `field.metadata`) and, for tools that ignore field
//! metadata (polars), also into the file key-value `jamming.columns` (JSON).
//! Provenance lives in file key-value metadata under `jamming.*`; the
//! table's own metadata under `table.<key>`.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt64Array,
};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

pub use super::provenance::{InputRef, Provenance};
use super::table::{ColumnData, Table};

/// Errors of encoding/decoding Parquet; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ParquetError {
    /// Arrow/Parquet refused to write.
    #[error("cannot encode table `{table}` as Parquet: {reason}")]
    Encode {
        /// Table name.
        table: String,
        /// Library message.
        reason: String,
    },
    /// The file could not be opened.
    #[error("cannot open {path}: {source}")]
    Open {
        /// File.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a Parquet file we can read, or lacks our metadata.
    #[error("cannot read {path}: {reason}")]
    Decode {
        /// File.
        path: String,
        /// What is wrong.
        reason: String,
    },
}

const PREFIX_TABLE: &str = "table.";

fn encode_err(t: &Table, e: impl std::fmt::Display) -> ParquetError {
    ParquetError::Encode {
        table: t.name().to_string(),
        reason: e.to_string(),
    }
}

/// Encodes `table` with `provenance` into Parquet bytes (snappy).
pub fn encode(table: &Table, provenance: &Provenance) -> Result<Vec<u8>, ParquetError> {
    let mut fields = Vec::new();
    let mut arrays: Vec<ArrayRef> = Vec::new();
    let mut units = BTreeMap::new();
    for c in table.columns() {
        let (dt, arr): (DataType, ArrayRef) = match &c.data {
            ColumnData::F64(v) => (DataType::Float64, Arc::new(Float64Array::from(v.clone()))),
            ColumnData::I64(v) => (DataType::Int64, Arc::new(Int64Array::from(v.clone()))),
            ColumnData::U64(v) => (DataType::UInt64, Arc::new(UInt64Array::from(v.clone()))),
            ColumnData::Str(v) => (DataType::Utf8, Arc::new(StringArray::from(v.clone()))),
            ColumnData::Bool(v) => (DataType::Boolean, Arc::new(BooleanArray::from(v.clone()))),
        };
        fields.push(Field::new(&c.name, dt, false).with_metadata([
            ("unit", c.unit.as_str()),
            ("description", c.description.as_str()),
        ]));
        units.insert(
            c.name.clone(),
            serde_json::json!({"unit": c.unit, "description": c.description}),
        );
        arrays.push(arr);
    }
    let schema = Arc::new(Schema::new(fields));
    let mut kv = vec![
        KeyValue::new("jamming.table".into(), table.name().to_string()),
        KeyValue::new(
            "jamming.columns".into(),
            serde_json::to_string(&units).map_err(|e| encode_err(table, e))?,
        ),
        KeyValue::new(
            "jamming.provenance".into(),
            serde_json::to_string(provenance).map_err(|e| encode_err(table, e))?,
        ),
        // Flat copies for humans browsing with other tools.
        KeyValue::new("jamming.stage".into(), provenance.stage.clone()),
        KeyValue::new("jamming.key".into(), provenance.key.to_string()),
        KeyValue::new(
            "jamming.stage_version".into(),
            provenance.stage_version.clone(),
        ),
        KeyValue::new(
            "jamming.content_hash".into(),
            provenance.content_hash.clone(),
        ),
        KeyValue::new("jamming.source_hash".into(), provenance.source_hash.clone()),
    ];
    for (k, v) in table.metadata() {
        kv.push(KeyValue::new(format!("{PREFIX_TABLE}{k}"), v.clone()));
    }
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(kv))
        .build();
    let mut buf = Vec::new();
    {
        let mut w = ArrowWriter::try_new(&mut buf, schema.clone(), Some(props))
            .map_err(|e| encode_err(table, e))?;
        if table.n_rows() > 0 {
            let batch = RecordBatch::try_new(schema, arrays).map_err(|e| encode_err(table, e))?;
            w.write(&batch).map_err(|e| encode_err(table, e))?;
        }
        w.close().map_err(|e| encode_err(table, e))?;
    }
    Ok(buf)
}

/// Reads only the provenance of a file (footer only; cheap).
pub fn read_provenance(path: &Path) -> Result<Provenance, ParquetError> {
    let (kv, _) = open(path)?;
    provenance_from(&kv, path)
}

fn dec(path: &Path, reason: impl std::fmt::Display) -> ParquetError {
    ParquetError::Decode {
        path: path.display().to_string(),
        reason: reason.to_string(),
    }
}

fn open(
    path: &Path,
) -> Result<
    (
        BTreeMap<String, String>,
        ParquetRecordBatchReaderBuilder<File>,
    ),
    ParquetError,
> {
    let f = File::open(path).map_err(|source| ParquetError::Open {
        path: path.display().to_string(),
        source,
    })?;
    let b = ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| dec(path, e))?;
    let kv = b
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|v| {
            v.iter()
                .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    Ok((kv, b))
}

fn provenance_from(kv: &BTreeMap<String, String>, path: &Path) -> Result<Provenance, ParquetError> {
    let raw = kv.get("jamming.provenance").ok_or_else(|| {
        dec(
            path,
            "no `jamming.provenance` metadata (not written by jamming)",
        )
    })?;
    serde_json::from_str(raw).map_err(|e| dec(path, format!("bad `jamming.provenance`: {e}")))
}

/// Reads a file back into the exact [`Table`] that was written (same content
/// hash) and its provenance.
pub fn read(path: &Path) -> Result<(Table, Provenance), ParquetError> {
    let (kv, builder) = open(path)?;
    let prov = provenance_from(&kv, path)?;
    let name = kv
        .get("jamming.table")
        .ok_or_else(|| dec(path, "no `jamming.table` metadata"))?
        .clone();
    let schema = builder.schema().clone();
    let reader = builder.build().map_err(|e| dec(path, e))?;
    let mut batches = Vec::new();
    for b in reader {
        batches.push(b.map_err(|e| dec(path, e))?);
    }
    let mut table = Table::new(name);
    for (i, field) in schema.fields().iter().enumerate() {
        let unit = field.metadata().get("unit").cloned().unwrap_or_default();
        let desc = field
            .metadata()
            .get("description")
            .cloned()
            .unwrap_or_default();
        let cols = batches.iter().map(|b| b.column(i));
        let data = match field.data_type() {
            DataType::Float64 => {
                ColumnData::F64(collect::<Float64Array, _>(cols, path, |a, j| a.value(j))?)
            }
            DataType::Int64 => {
                ColumnData::I64(collect::<Int64Array, _>(cols, path, |a, j| a.value(j))?)
            }
            DataType::UInt64 => {
                ColumnData::U64(collect::<UInt64Array, _>(cols, path, |a, j| a.value(j))?)
            }
            DataType::Utf8 => ColumnData::Str(collect::<StringArray, _>(cols, path, |a, j| {
                a.value(j).to_string()
            })?),
            DataType::Boolean => {
                ColumnData::Bool(collect::<BooleanArray, _>(cols, path, |a, j| a.value(j))?)
            }
            other => {
                return Err(dec(
                    path,
                    format!("column `{}` has unsupported type {other}", field.name()),
                ));
            }
        };
        table
            .push(field.name(), &unit, &desc, data)
            .map_err(|e| dec(path, e))?;
    }
    for (k, v) in &kv {
        if let Some(k) = k.strip_prefix(PREFIX_TABLE) {
            table.set_meta(k, v.clone());
        }
    }
    Ok((table, prov))
}

fn collect<'a, A: Array + 'static, T>(
    cols: impl Iterator<Item = &'a ArrayRef>,
    path: &Path,
    get: impl Fn(&A, usize) -> T,
) -> Result<Vec<T>, ParquetError> {
    let mut out = Vec::new();
    for c in cols {
        let a = c
            .as_any()
            .downcast_ref::<A>()
            .ok_or_else(|| dec(path, "column type differs from schema"))?;
        if a.null_count() > 0 {
            return Err(dec(path, "null values (jamming writes none)"));
        }
        out.extend((0..a.len()).map(|j| get(a, j)));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn provenance(t: &Table) -> Provenance {
        Provenance {
            stage: "s".into(),
            key: crate::store::key::key("s", "1.0.0", &toml::Value::Integer(1), &[]).expect("key"),
            stage_version: "1.0.0".into(),
            params: serde_json::json!({"a": 1}),
            inputs: vec![],
            program_version: "0".into(),
            source_hash: "h".into(),
            wall_s: 0.5,
            threads: 1,
            created_at: 0,
            content_hash: t.content_hash(),
            output_hash: t.content_hash(),
        }
    }

    #[test]
    fn round_trip_is_exact_including_empty_tables() {
        let dir = tempfile::tempdir().expect("tmp");
        let t = Table::new("avg")
            .with_f64(
                "p",
                "k_e/d_s^2",
                "pressure",
                vec![1.5, f64::NAN, -0.0, 1e-300],
            )
            .and_then(|t| t.with_u64("N", "", "particles", vec![1, 2, 3, u64::MAX]))
            .and_then(|t| t.with_i64("i", "", "", vec![-1, 0, 1, i64::MIN]))
            .and_then(|t| {
                t.with_str(
                    "s",
                    "",
                    "",
                    vec!["a".into(), "".into(), "ü".into(), "d".into()],
                )
            })
            .and_then(|t| t.with_bool("b", "", "", vec![true, false, true, false]))
            .expect("table")
            .with_meta("note", "x");
        let p = dir.path().join("a.parquet");
        std::fs::write(&p, encode(&t, &provenance(&t)).expect("encode")).expect("write");
        let (back, prov) = read(&p).expect("read");
        assert_eq!(back.content_hash(), t.content_hash());
        assert_eq!(prov, provenance(&t));

        let mut e = Table::new("hardcore")
            .with_f64("phiJ", "1", "", vec![])
            .expect("t");
        e.set_reason("no points");
        std::fs::write(&p, encode(&e, &provenance(&e)).expect("encode")).expect("write");
        let (back, _) = read(&p).expect("read empty");
        assert_eq!(back.n_rows(), 0);
        assert_eq!(back.reason(), Some("no points"));
        assert_eq!(back.content_hash(), e.content_hash());
    }

    #[test]
    fn foreign_file_is_a_decode_error_naming_it() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("junk.parquet");
        std::fs::write(&p, b"not parquet").expect("write");
        let e = read(&p).expect_err("junk");
        assert!(e.to_string().contains("junk.parquet"), "{e}");
    }
}
