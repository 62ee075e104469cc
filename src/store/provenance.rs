//! Where an artefact came from: the stage run that wrote it (its record,
//! inputs and program), which every file carries in its metadata, so a key
//! can be recomputed and stale code recognised from the file alone.

use std::collections::BTreeMap;

use super::key::{InputHash, Key, Params, or_empty};
use super::table::Table;

/// Where an artefact came from: everything needed to recompute its key and
/// to judge whether the code that made it is the running code.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Provenance {
    /// Stage that wrote it.
    pub stage: String,
    /// The stage run's key (also the file name).
    pub key: Key,
    /// Stage semantic version.
    pub stage_version: String,
    /// Canonical parameters (JSON, sorted keys).
    pub params: serde_json::Value,
    /// Inputs: role, upstream key and upstream content hash.
    pub inputs: Vec<InputRef>,
    /// `CARGO_PKG_VERSION` of the writer.
    pub program_version: String,
    /// Hash of the writer's source tree (see `build.rs`).
    pub source_hash: String,
    /// Seconds the stage run took.
    pub wall_s: f64,
    /// Threads it ran on.
    pub threads: usize,
    /// Unix seconds at write time.
    pub created_at: u64,
    /// Logical content hash of the table in this file.
    pub content_hash: String,
    /// Content hash of the whole stage output (all its tables), which is what
    /// downstream keys use; equal to `content_hash` for one-table outputs.
    pub output_hash: String,
}

/// One input of a stage run as recorded in its output.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct InputRef {
    /// Role of the input in the stage (e.g. `averages`, `previous`).
    pub role: String,
    /// Upstream stage.
    pub stage: String,
    /// Upstream key; `None` (stored as `""`) for an input that is not a
    /// stored run (the CSV of an import).
    #[serde(with = "or_empty")]
    pub key: Option<Key>,
    /// Upstream output hash the key was computed from.
    pub content_hash: String,
}

/// What of a recorded input enters a key: its role and content hash, not
/// the upstream key (so an identical recomputation keeps downstream keys).
impl From<&InputRef> for InputHash {
    fn from(i: &InputRef) -> Self {
        InputHash {
            role: i.role.clone(),
            content_hash: i.content_hash.clone(),
        }
    }
}

/// The program's identity as recorded in every artefact.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProgramId {
    /// `CARGO_PKG_VERSION`.
    pub version: String,
    /// Hash of the source tree this binary was built from.
    pub source_hash: String,
}

impl ProgramId {
    /// The running program.
    #[must_use]
    pub fn current() -> Self {
        ProgramId {
            version: env!("CARGO_PKG_VERSION").to_string(),
            source_hash: env!("JAMMING_SOURCE_HASH").to_string(),
        }
    }
}

/// Content hash of a whole stage output: the primary's own hash when it is
/// the only table, otherwise blake3 over the sorted (name, hash) pairs.
#[must_use]
pub fn output_hash(tables: &[Table]) -> String {
    if tables.len() == 1 {
        return tables[0].content_hash();
    }
    let sorted: BTreeMap<&str, String> = tables
        .iter()
        .map(|t| (t.name(), t.content_hash()))
        .collect();
    let mut h = blake3::Hasher::new();
    h.update(b"jamming.output.v1\0");
    for (n, c) in sorted {
        h.update(n.as_bytes());
        h.update(b"\0");
        h.update(c.as_bytes());
        h.update(b"\0");
    }
    h.finalize().to_hex().to_string()
}

/// What a writer records about a stage run besides its tables.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// Stage name.
    pub stage: String,
    /// Key.
    pub key: Key,
    /// Stage version.
    pub stage_version: String,
    /// Canonical parameters.
    pub params: Params,
    /// Inputs as recorded.
    pub inputs: Vec<InputRef>,
    /// Seconds the run took.
    pub wall_s: f64,
    /// Threads it used.
    pub threads: usize,
}
