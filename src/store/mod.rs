//! The content-addressed Parquet store: keys, tables, atomic writes, locks,
//! verification and garbage collection.
//!
//! Layout under the root (default `data/`):
//! - `<stage>/<key>.parquet` — a stage run's primary table (the first
//!   table the stage returns); its presence is what "cached" means. Extra
//!   tables of the same run sit beside it as `<stage>/<key>.<table>.parquet`
//!   and are written *before* the primary, so a killed run never looks
//!   complete.
//!   Between the companions and the primary the writer puts
//!   `<stage>/<key>.manifest.json`: every file's size and blake3 as written
//!   ([`integrity`]), which every reuse checks before trusting the run.
//! - `checkpoints/<key>.ckpt` — resumable state of a long simulation.
//! - `locks/<key>.lock` — advisory locks that only avoid duplicated work;
//!   correctness comes from content addressing plus atomic renames.
//!   `locks/campaign.<pid>.<n>.lock` — held by a running campaign, listing
//!   the keys it needs, so `gc` leaves them alone.
//! - `quarantine/<stage>/<file>.<stamp>` — damaged files moved aside (never
//!   deleted by the program); the run log says what was wrong.
//! - `log.jsonl` — the run log: one JSON object per `ran`/`reused`/
//!   `resumed`/`quarantined` event.
//!
//! **Invariant:** every file is written with [`atomic::write_atomic`] (or, for
//! the log, one `O_APPEND` write per line), so a kill at any moment leaves
//! either no file or a complete one under each name.

pub mod atomic;
pub mod bench;
pub mod checkpoint;
pub mod configuration;
pub mod csv;
pub mod gc;
pub mod health;
pub mod integrity;
pub mod key;
pub mod lock;
pub mod log;
pub mod output;
pub mod parquet;
pub mod provenance;
pub mod table;
pub mod timeseries;
pub mod units;
pub mod verify;

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

pub use bench::{BenchRate, BenchRecord};
pub use gc::{GcItem, GcPlan};
pub use integrity::{Damage, Health};
pub use key::{InputHash, Key, KeyError, KeyParseError, Params};
pub use lock::{CampaignLock, KeyLock};
pub use log::LogEvent;
pub use provenance::{InputRef, ProgramId, Provenance, RunRecord, output_hash};
pub use table::{Column, ColumnData, Table, TableError};
pub use verify::{Entry, VerifyReport};

/// Errors of the store; each carries the path it concerns.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// A filesystem operation failed.
    /// The cause is part of the message, not a separate link of the error
    /// chain: the binary prints the chain, and "No space left on device"
    /// once is enough.
    #[error("{action} {path}: {cause}")]
    Io {
        /// What was being done ("cannot write", …).
        action: &'static str,
        /// The path.
        path: PathBuf,
        /// Cause.
        cause: std::io::Error,
    },
    /// Parquet encoding or decoding failed.
    #[error(transparent)]
    Parquet(#[from] parquet::ParquetError),
    /// An artefact the caller expected is not there.
    #[error("no artefact {stage}/{key} in the store at {root}")]
    Missing {
        /// Store root.
        root: PathBuf,
        /// Stage.
        stage: String,
        /// Key.
        key: Key,
    },
    /// `bench.json` exists but does not hold a usable measurement.
    #[error("{path}: {reason}")]
    Bench {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A stored file is not what was written (see [`integrity`]).
    #[error(
        "{path}: {what} (`jamming run` quarantines and recomputes it; `jamming store verify --repair` quarantines it)"
    )]
    Damaged {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The store directory does not exist (a mistyped `--store`?).
    #[error("no store at {root}: the directory does not exist")]
    NoStore {
        /// The root given.
        root: PathBuf,
    },
    /// A stage output without its primary table, or with two tables of one name.
    #[error("stage `{stage}` output is malformed: {reason}")]
    Output {
        /// Stage.
        stage: String,
        /// What is wrong.
        reason: String,
    },
}

fn io<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> StoreError + 'a {
    move |cause| StoreError::Io {
        action,
        path: path.to_path_buf(),
        cause,
    }
}

static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

fn seq() -> u64 {
    SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

fn decode_reason(e: &parquet::ParquetError) -> String {
    match e {
        parquet::ParquetError::Decode { reason, .. } => reason.clone(),
        parquet::ParquetError::Open { source, .. } => source.to_string(),
        other => other.to_string(),
    }
}

/// The key a file name in a stage directory belongs to (temp files
/// `.<key>.….tmp.<pid>.<n>` included).
fn key_of_name(name: &str) -> &str {
    name.trim_start_matches('.')
        .split('.')
        .next()
        .unwrap_or_default()
}

fn is_temp(name: &str) -> bool {
    name.starts_with('.') && name.contains(".tmp.")
}

fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// The store at a root directory. Opening creates nothing: a command that
/// fails on bad input leaves the store exactly as it was.
///
/// Runs found good are remembered for the life of the value (and its
/// clones), so planning, running and reporting in one process hash each
/// file once; the flag says whether the run has a manifest.
#[derive(Debug, Clone)]
pub struct Store {
    root: PathBuf,
    verified: Arc<Mutex<BTreeMap<(String, String), bool>>>,
}

/// Directories under the root that hold no stage runs.
const RESERVED: [&str; 3] = ["checkpoints", "locks", "quarantine"];

impl Store {
    /// The store under `root`.
    #[must_use]
    pub fn open(root: impl Into<PathBuf>) -> Self {
        Store {
            root: root.into(),
            verified: Arc::default(),
        }
    }

    /// Errors with [`StoreError::NoStore`] unless the root is a directory:
    /// for commands that only make sense on an existing store.
    pub fn require_existing(&self) -> Result<(), StoreError> {
        if self.root.is_dir() {
            Ok(())
        } else {
            Err(StoreError::NoStore {
                root: self.root.clone(),
            })
        }
    }

    /// The root directory.
    #[must_use]
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Path of a stage run's primary table.
    #[must_use]
    pub fn primary_path(&self, stage: &str, key: &Key) -> PathBuf {
        self.root.join(stage).join(format!("{key}.parquet"))
    }

    /// Path of an extra table of a stage run.
    #[must_use]
    pub fn extra_path(&self, stage: &str, key: &Key, table: &str) -> PathBuf {
        self.root.join(stage).join(format!("{key}.{table}.parquet"))
    }

    /// True when the run `stage/key` is complete in the store.
    #[must_use]
    pub fn exists(&self, stage: &str, key: &Key) -> bool {
        self.primary_path(stage, key).is_file()
    }

    /// Path of a run's manifest ([`integrity`]).
    #[must_use]
    pub fn manifest_path(&self, stage: &str, key: &Key) -> PathBuf {
        self.root.join(stage).join(format!("{key}.manifest.json"))
    }
}

/// Reads a text file (configs, CSVs), with the path in the error.
pub fn read_text(path: &Path) -> Result<String, StoreError> {
    fs::read_to_string(path).map_err(io("cannot read", path))
}

/// Reads a binary file, with the path in the error.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, StoreError> {
    fs::read(path).map_err(io("cannot read", path))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::OpenOptions;
    use std::io::Write;

    fn rec(stage: &str, params: &str) -> RunRecord {
        let params: Params = toml::from_str(params).expect("params");
        let key = key::key(stage, "1.0.0", &params, &[]).expect("key");
        RunRecord {
            stage: stage.into(),
            key,
            stage_version: "1.0.0".into(),
            params,
            inputs: vec![],
            wall_s: 0.0,
            threads: 1,
        }
    }

    fn t(name: &str, x: f64) -> Table {
        Table::new(name).with_f64("x", "1", "", vec![x]).expect("t")
    }

    #[test]
    fn write_read_verify_gc() {
        let dir = tempfile::tempdir().expect("tmp");
        let s = Store::open(dir.path().join("data"));
        let r = rec("trim", "a = 1");
        assert!(!s.exists("trim", &r.key));
        let h = s
            .write_output(
                &r,
                &[t("trim", 1.0), t("extra", 2.0)],
                &ProgramId::current(),
            )
            .expect("write");
        assert!(s.exists("trim", &r.key));
        let (tables, prov) = s.read_output("trim", &r.key).expect("read");
        assert_eq!(tables.len(), 2);
        assert_eq!(tables[0].name(), "trim");
        assert_eq!(prov.output_hash, h);
        assert_eq!(
            h,
            output_hash(&[t("trim", 1.0), t("extra", 2.0)]),
            "order-free"
        );
        let v = s.verify().expect("verify");
        assert_eq!((v.ok, v.problems.len()), (2, 0), "{:?}", v.problems);

        // Tamper: a file filed under another key is caught.
        let other = rec("trim", "a = 2");
        fs::copy(
            s.primary_path("trim", &r.key),
            s.primary_path("trim", &other.key),
        )
        .expect("copy");
        let v = s.verify().expect("verify");
        assert_eq!(v.problems.len(), 1, "{:?}", v.problems);
        assert!(v.problems[0].contains("filed as"), "{}", v.problems[0]);

        let live = std::collections::BTreeSet::from([r.key.clone()]);
        let removed = s.gc(&live).expect("gc");
        assert_eq!(removed.len(), 1);
        assert!(s.verify().expect("verify").problems.is_empty());
    }

    #[test]
    fn malformed_output_is_refused_and_writes_nothing() {
        let dir = tempfile::tempdir().expect("tmp");
        let s = Store::open(dir.path());
        let r = rec("trim", "a = 1");
        let e = s
            .write_output(&r, &[], &ProgramId::current())
            .expect_err("no tables");
        assert!(e.to_string().contains("no tables"), "{e}");
        let e = s
            .write_output(&r, &[t("a", 1.0), t("a", 2.0)], &ProgramId::current())
            .expect_err("duplicate");
        assert!(e.to_string().contains("share a name"), "{e}");
        assert!(s.list().expect("ls").is_empty());
    }

    #[test]
    fn log_round_trip_and_lock_is_exclusive_within_process() {
        let dir = tempfile::tempdir().expect("tmp");
        let s = Store::open(dir.path());
        let k1 = rec("trim", "a = 1").key;
        let k2 = rec("averages", "a = 2").key;
        s.log("ran", "trim", &k1, "x", 0.5).expect("log");
        s.log("reused", "trim", &k1, "x", 0.0).expect("log");
        let ev = s.read_log().expect("read");
        assert_eq!(ev.len(), 2);
        assert_eq!(
            (ev[0].event.as_str(), ev[1].event.as_str()),
            ("ran", "reused")
        );

        // A line cut by a full disk or a kill (no newline) is skipped, and
        // the whole line appended after it is still read.
        let mut f = OpenOptions::new()
            .append(true)
            .open(dir.path().join("log.jsonl"))
            .expect("open log");
        f.write_all(br#"{"event":"ran","stage":"tr"#)
            .expect("cut line");
        drop(f);
        s.log("ran", "averages", &k2, "", 0.1).expect("log");
        let ev = s.read_log().expect("read");
        assert_eq!(ev.len(), 3, "{ev:?}");
        assert_eq!(
            (ev[2].stage.as_str(), ev[2].key.as_str()),
            ("averages", k2.as_str())
        );

        let g = s.lock(&k1).expect("lock");
        let f = OpenOptions::new()
            .write(true)
            .open(dir.path().join(format!("locks/{k1}.lock")))
            .expect("open");
        assert!(
            f.try_lock().is_err(),
            "a second handle must not get the lock"
        );
        drop(g);
        assert!(f.try_lock().is_ok(), "released on drop");
    }
}
