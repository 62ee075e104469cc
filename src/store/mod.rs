//! The content-addressed Parquet store: keys, tables, atomic writes, locks,
//! verification and garbage collection. The only module that touches disk.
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
pub mod checkpoint;
pub mod configuration;
pub mod csv;
pub mod integrity;
pub mod key;
pub mod parquet;
pub mod table;
pub mod timeseries;

use std::collections::{BTreeMap, BTreeSet};
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

pub use integrity::{Damage, Health};

pub use key::{InputHash, Key, KeyError, KeyParseError, Params};
pub use parquet::{InputRef, Provenance};
pub use table::{Column, ColumnData, Table, TableError};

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

/// One event of the run log.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LogEvent {
    /// `ran`, `reused`, or `resumed` (a simulation restarted from its checkpoint).
    pub event: String,
    /// Stage.
    pub stage: String,
    /// Key (text: the log is a record kept across versions, and a
    /// quarantined file whose name is not a key is logged with an empty one).
    pub key: String,
    /// Human label (e.g. `phi=0.84 gdot=1e-5 N=64 seed=1`).
    #[serde(default)]
    pub label: String,
    /// Seconds (0 for `reused`).
    #[serde(default)]
    pub wall_s: f64,
    /// Writer process id.
    #[serde(default)]
    pub pid: u32,
    /// Unix seconds.
    #[serde(default)]
    pub t: u64,
    /// Why it ran or was reused (`jamming run --explain`'s reason); absent
    /// in older logs.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
    /// For `quarantined`: what was wrong and where the files went.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
}

/// An entry of `store ls`.
#[derive(Debug, Clone)]
pub struct Entry {
    /// Stage directory.
    pub stage: String,
    /// Key (the file name's stem; files whose stem is not a key are not
    /// entries).
    pub key: Key,
    /// File name (primary or extra table).
    pub path: PathBuf,
    /// File size in bytes.
    pub bytes: u64,
}

/// Result of `store verify`.
#[derive(Debug, Default)]
pub struct VerifyReport {
    /// Files checked and found consistent.
    pub ok: usize,
    /// Problems, one line each, naming the file.
    pub problems: Vec<String>,
    /// Temp files left by killed writers (harmless; `gc` removes them).
    pub leftovers: Vec<PathBuf>,
    /// Runs with at least one damaged or missing file (what `--repair`
    /// quarantines): stage, key, damages.
    pub damaged: Vec<(String, Key, Vec<Damage>)>,
    /// Companion tables whose primary is missing (interrupted writes).
    pub orphans: Vec<PathBuf>,
    /// Runs written before manifests, checked logically only.
    pub without_manifest: usize,
}

/// A held advisory lock on one key; released on drop (and by the OS when
/// the process dies, so a kill never leaves a stale lock).
#[derive(Debug)]
pub struct KeyLock {
    _file: File,
}

/// A running campaign's hold on the keys it needs: `gc` keeps them, and any
/// file written after the hold was taken (keys the plan could not know yet).
/// Released on drop or by the OS when the process dies.
#[derive(Debug)]
pub struct CampaignLock {
    file: Option<File>,
    path: PathBuf,
}

impl Drop for CampaignLock {
    fn drop(&mut self) {
        // Unlink while still holding the lock, so `gc` never sees a file
        // that is neither held nor stale.
        let _ = fs::remove_file(&self.path);
        self.file.take();
    }
}

/// One file `gc` would remove or keep.
#[derive(Debug, Clone)]
pub struct GcItem {
    /// Stage directory (or `checkpoints`, `locks`).
    pub stage: String,
    /// Key the file belongs to, as text: the name stem of any file `gc`
    /// may remove (temp files of killed writers included; empty for
    /// campaign locks).
    pub key: String,
    /// The file.
    pub path: PathBuf,
    /// Its size.
    pub bytes: u64,
    /// True for a stage run's Parquet table (what "half the store" counts).
    pub artefact: bool,
}

/// What `gc` would do: nothing is removed until [`Store::gc_apply`].
#[derive(Debug, Clone, Default)]
pub struct GcPlan {
    /// Files to remove.
    pub remove: Vec<GcItem>,
    /// Files kept.
    pub keep: Vec<GcItem>,
    /// Keys kept only because a running process holds them (a key lock or
    /// a campaign lock).
    pub held: BTreeSet<String>,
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

/// `<store>/bench.json`: the engine throughput that `jamming bench` measured
/// on this machine, which `jamming run --dry-run` prefers over `[cost]` so
/// the cost of a campaign is priced with the hardware it will run on.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchRecord {
    /// One-thread particle-steps per CPU-second at `n`.
    pub particle_steps_per_core_second: f64,
    /// The largest N measured (the rate that best predicts large runs).
    pub n: u64,
    /// Packing fraction and shear rate of the measurement.
    pub phi: f64,
    /// Shear rate of the measurement.
    pub gdot: f64,
    /// Program version that measured it.
    pub program_version: String,
    /// Unix seconds.
    pub created_at: u64,
    /// Fraction of the 1-thread wall time at `n` spent in serial sections
    /// (Amdahl's s): a run on p threads is at most 1/(s + (1 − s)/p) times
    /// faster. Absent in records of engines that did not measure it.
    #[serde(default)]
    pub serial_share: Option<f64>,
    /// Every N measured, smallest first (the top-level fields repeat the
    /// largest). Empty in records written before `jamming bench` kept one
    /// rate per N: then the top-level fields are the only measurement.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rates: Vec<BenchRate>,
}

/// One N of a [`BenchRecord`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchRate {
    /// The system size.
    pub n: u64,
    /// One-thread particle-steps per CPU-second at `n`.
    pub particle_steps_per_core_second: f64,
    /// Serial share of the 1-thread wall time at `n` (see
    /// [`BenchRecord::serial_share`]).
    #[serde(default)]
    pub serial_share: Option<f64>,
}

impl BenchRecord {
    /// The measurements, one per N, smallest N first (a record of the old
    /// format: its one measurement).
    #[must_use]
    pub fn measured(&self) -> Vec<BenchRate> {
        if self.rates.is_empty() {
            vec![BenchRate {
                n: self.n,
                particle_steps_per_core_second: self.particle_steps_per_core_second,
                serial_share: self.serial_share,
            }]
        } else {
            let mut r = self.rates.clone();
            r.sort_by_key(|x| x.n);
            r
        }
    }

    /// The measurement at the measured N nearest to `n`, nearest by ratio
    /// (|ln(N/n)|: the cost per particle-step changes with the decade of N,
    /// not with its difference); a tie goes to the larger N.
    #[must_use]
    pub fn nearest(&self, n: u64) -> BenchRate {
        // max/min of the two: exact for powers of two, so ties are ties.
        let d = |m: u64| {
            let (a, b) = (m.max(1) as f64, n.max(1) as f64);
            a.max(b) / a.min(b)
        };
        let all = self.measured();
        let mut best = all[0].clone();
        for r in &all[1..] {
            if d(r.n) <= d(best.n) {
                best = r.clone();
            }
        }
        best
    }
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

    /// Where [`BenchRecord`] lives.
    #[must_use]
    pub fn bench_path(&self) -> PathBuf {
        self.root.join("bench.json")
    }

    /// Records a throughput measurement atomically, stamping version and time.
    pub fn write_bench(&self, rec: &BenchRecord) -> Result<(), StoreError> {
        let p = self.bench_path();
        let mut rec = rec.clone();
        rec.program_version = env!("CARGO_PKG_VERSION").to_string();
        rec.created_at = unix_now();
        let mut text = serde_json::to_string_pretty(&rec).map_err(|e| StoreError::Bench {
            path: p.clone(),
            reason: e.to_string(),
        })?;
        text.push('\n');
        atomic::write_atomic(&p, text.as_bytes()).map_err(io("cannot write", &p))
    }

    /// The recorded measurement; `None` when there is none. A file that does
    /// not parse, or whose rate is not a positive finite number, is an error
    /// so the caller can say why it fell back.
    pub fn read_bench(&self) -> Result<Option<BenchRecord>, StoreError> {
        let p = self.bench_path();
        let text = match fs::read_to_string(&p) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io("cannot read", &p)(e)),
        };
        let bad = |reason: String| StoreError::Bench {
            path: p.clone(),
            reason,
        };
        let rec: BenchRecord = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let r = rec.particle_steps_per_core_second;
        if !(r.is_finite() && r > 0.0) {
            return Err(bad(format!(
                "particle_steps_per_core_second = {r}: must be finite and > 0"
            )));
        }
        for (i, x) in rec.rates.iter().enumerate() {
            let r = x.particle_steps_per_core_second;
            if !(r.is_finite() && r > 0.0) {
                return Err(bad(format!(
                    "rates[{i}] (N = {}): particle_steps_per_core_second = {r}: must be finite and > 0",
                    x.n
                )));
            }
        }
        Ok(Some(rec))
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

    /// Writes a stage output: extra tables first, then the manifest, the
    /// primary (the first table) last, each atomically. Returns the output
    /// hash. When a write fails (full disk, I/O error, read-only store) the
    /// files this call already wrote are removed again, so a failed write
    /// leaves the store as it was.
    pub fn write_output(
        &self,
        rec: &RunRecord,
        tables: &[Table],
        program: &ProgramId,
    ) -> Result<String, StoreError> {
        let bad = |reason: String| StoreError::Output {
            stage: rec.stage.clone(),
            reason,
        };
        let mut names: Vec<&str> = tables.iter().map(Table::name).collect();
        names.sort_unstable();
        if names.windows(2).any(|w| w[0] == w[1]) {
            return Err(bad(format!("two tables share a name: {names:?}")));
        }
        if tables.is_empty() {
            return Err(bad("no tables".into()));
        }
        let primary = 0;
        let out_hash = output_hash(tables);
        let params = key::params_json(&rec.params).map_err(|e| bad(e.to_string()))?;
        let order = (0..tables.len()).filter(|&i| i != primary).chain([primary]);
        let mut files: Vec<(PathBuf, Vec<u8>)> = Vec::new();
        for i in order {
            let t = &tables[i];
            let prov = Provenance {
                stage: rec.stage.clone(),
                key: rec.key.clone(),
                stage_version: rec.stage_version.clone(),
                params: params.clone(),
                inputs: rec.inputs.clone(),
                program_version: program.version.clone(),
                source_hash: program.source_hash.clone(),
                wall_s: rec.wall_s,
                threads: rec.threads,
                created_at: unix_now(),
                content_hash: t.content_hash(),
                output_hash: out_hash.clone(),
            };
            let bytes = parquet::encode(t, &prov)?;
            let path = if i == primary {
                self.primary_path(&rec.stage, &rec.key)
            } else {
                self.extra_path(&rec.stage, &rec.key, t.name())
            };
            files.push((path, bytes));
        }
        let manifest = integrity::Manifest {
            version: integrity::MANIFEST_VERSION,
            files: files
                .iter()
                .map(|(p, b)| integrity::FileHash {
                    name: p
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default(),
                    bytes: b.len() as u64,
                    blake3: integrity::hash_bytes(b),
                })
                .collect(),
        };
        let (primary_file, extras) = files.split_last().ok_or_else(|| bad("no tables".into()))?;
        let mp = self.manifest_path(&rec.stage, &rec.key);
        let mut written: Vec<&Path> = Vec::new();
        let mut result = Ok(());
        for (path, bytes) in extras {
            result = atomic::write_atomic(path, bytes).map_err(io("cannot write", path));
            if result.is_err() {
                break;
            }
            written.push(path);
        }
        if result.is_ok() {
            result = atomic::write_atomic(&mp, integrity::manifest_text(&manifest).as_bytes())
                .map_err(io("cannot write", &mp));
            written.push(&mp);
        }
        if result.is_ok() {
            result = atomic::write_atomic(&primary_file.0, &primary_file.1)
                .map_err(io("cannot write", &primary_file.0));
        }
        if let Err(e) = result {
            if !primary_file.0.is_file() {
                for p in written {
                    let _ = fs::remove_file(p);
                }
            }
            return Err(e);
        }
        self.remember(&rec.stage, &rec.key, true);
        Ok(out_hash)
    }

    fn remember(&self, stage: &str, key: &Key, manifest: bool) {
        if let Ok(mut m) = self.verified.lock() {
            m.insert((stage.to_string(), key.to_string()), manifest);
        }
    }

    fn forget(&self, stage: &str, key: &Key) {
        if let Ok(mut m) = self.verified.lock() {
            m.remove(&(stage.to_string(), key.to_string()));
        }
    }

    fn remembered(&self, stage: &str, key: &Key) -> Option<bool> {
        self.verified
            .lock()
            .ok()
            .and_then(|m| m.get(&(stage.to_string(), key.to_string())).copied())
    }

    /// The companion tables of a run on disk (sorted; temp files excluded).
    fn extra_files(&self, stage: &str, key: &Key) -> Result<Vec<PathBuf>, StoreError> {
        let dir = self.root.join(stage);
        let prefix = format!("{key}.");
        let primary = format!("{key}.parquet");
        let mut extras: Vec<PathBuf> = fs::read_dir(&dir)
            .map_err(io("cannot list", &dir))?
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| {
                p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                    n.starts_with(&prefix) && n.ends_with(".parquet") && n != primary
                })
            })
            .collect();
        extras.sort();
        Ok(extras)
    }

    /// Is the run `stage/key` in the store, and is every file of it what was
    /// written? With a manifest: sizes and blake3 of the bytes; without one
    /// (older stores): every table decodes to its recorded content hash and
    /// together they give the recorded output hash. Reads only; a good run
    /// is remembered, so a second check in this process costs nothing.
    pub fn check_run(&self, stage: &str, key: &Key) -> Result<Health, StoreError> {
        let primary = self.primary_path(stage, key);
        if !primary.is_file() {
            self.forget(stage, key);
            return Ok(Health::Missing);
        }
        if self.remembered(stage, key).is_some() {
            return Ok(Health::Good);
        }
        let name = format!("{key}.parquet");
        let (damages, manifest) = match integrity::read_manifest(&self.manifest_path(stage, key)) {
            Ok(Some(m)) if m.files.iter().any(|f| f.name == name) => {
                (integrity::check_against(&self.root.join(stage), &m), true)
            }
            // No manifest, or one that cannot be used: the logical check
            // decides (a damaged manifest alone never costs a rerun).
            _ => (self.logical_check(stage, key)?, false),
        };
        if damages.is_empty() {
            self.remember(stage, key, manifest);
            Ok(Health::Good)
        } else {
            Ok(Health::Damaged(damages))
        }
    }

    /// The check of runs without a usable manifest (see [`Store::check_run`]).
    fn logical_check(&self, stage: &str, key: &Key) -> Result<Vec<Damage>, StoreError> {
        let primary = self.primary_path(stage, key);
        let mut out = Vec::new();
        let mut tables = Vec::new();
        let mut recorded = None;
        for path in std::iter::once(primary.clone()).chain(self.extra_files(stage, key)?) {
            let bad = |what: String| Damage {
                path: path.clone(),
                what,
            };
            match parquet::read(&path) {
                Err(e) => out.push(bad(decode_reason(&e))),
                Ok((t, prov)) => {
                    if t.content_hash() != prov.content_hash {
                        out.push(bad(format!(
                            "its content hash {} differs from the recorded {}",
                            t.content_hash(),
                            prov.content_hash
                        )));
                    }
                    if path == primary {
                        if prov.key != *key || prov.stage != stage {
                            out.push(bad(format!(
                                "records {}/{} but is filed as {stage}/{key}",
                                prov.stage, prov.key
                            )));
                        }
                        recorded = Some(prov.output_hash.clone());
                    }
                    tables.push(t);
                }
            }
        }
        if out.is_empty()
            && let Some(rec) = recorded
            && output_hash(&tables) != rec
        {
            let names: Vec<&str> = tables.iter().map(Table::name).collect();
            out.push(Damage {
                path: primary,
                what: format!(
                    "the run's tables on disk ({}) do not give its recorded output hash: a companion table is missing",
                    names.join(", ")
                ),
            });
        }
        Ok(out)
    }

    /// Gives a run found good by the logical check (no manifest) a manifest
    /// from its current bytes, so later checks are a hash pass. Best effort:
    /// a read-only store simply stays without one. Returns true if written.
    pub fn adopt(&self, stage: &str, key: &Key) -> bool {
        if self.remembered(stage, key) != Some(false) {
            return false;
        }
        let Ok(extras) = self.extra_files(stage, key) else {
            return false;
        };
        let mut files = Vec::new();
        for p in extras.into_iter().chain([self.primary_path(stage, key)]) {
            let Ok((bytes, blake3)) = integrity::hash_file(&p) else {
                return false;
            };
            files.push(integrity::FileHash {
                name: p
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                bytes,
                blake3,
            });
        }
        let m = integrity::Manifest {
            version: integrity::MANIFEST_VERSION,
            files,
        };
        let ok = atomic::write_atomic(
            &self.manifest_path(stage, key),
            integrity::manifest_text(&m).as_bytes(),
        )
        .is_ok();
        if ok {
            self.remember(stage, key, true);
        }
        ok
    }

    fn quarantine_dir(&self, sub: &str) -> Result<PathBuf, StoreError> {
        let d = self.root.join("quarantine").join(sub);
        fs::create_dir_all(&d).map_err(io("cannot create", &d))?;
        Ok(d)
    }

    fn move_aside(
        &self,
        from: &Path,
        qdir: &Path,
        stamp: &str,
    ) -> Result<Option<PathBuf>, StoreError> {
        let name = from
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let to = qdir.join(format!("{name}.{stamp}"));
        match fs::rename(from, &to) {
            Ok(()) => Ok(Some(to)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io("cannot move to quarantine", from)(e)),
        }
    }

    /// Moves every file of a damaged run to `<store>/quarantine/<stage>/`
    /// (primary first, so the run stops counting as present at once) and
    /// logs a `quarantined` line saying what was wrong. Returns where the
    /// files went.
    pub fn quarantine(
        &self,
        stage: &str,
        key: &Key,
        label: &str,
        damages: &[Damage],
    ) -> Result<Vec<PathBuf>, StoreError> {
        let qdir = self.quarantine_dir(stage)?;
        let stamp = format!("{}-{}-{}", unix_now(), std::process::id(), seq());
        let mut moved = Vec::new();
        let files = std::iter::once(self.primary_path(stage, key))
            .chain(self.extra_files(stage, key)?)
            .chain([self.manifest_path(stage, key)]);
        for f in files {
            moved.extend(self.move_aside(&f, &qdir, &stamp)?);
        }
        self.forget(stage, key);
        let what: Vec<String> = damages.iter().map(ToString::to_string).collect();
        self.log_detail(
            "quarantined",
            stage,
            key,
            label,
            0.0,
            &format!("{} -> {}/*.{stamp}", what.join("; "), qdir.display()),
        )?;
        Ok(moved)
    }

    /// Moves one file (an unusable checkpoint, an orphaned companion) to
    /// `<store>/quarantine/<sub>/` and logs why (under `key`, or an empty
    /// key for a file whose name is not a key). Returns where it went.
    pub fn quarantine_file(
        &self,
        path: &Path,
        sub: &str,
        key: Option<&Key>,
        label: &str,
        why: &str,
    ) -> Result<Option<PathBuf>, StoreError> {
        let qdir = self.quarantine_dir(sub)?;
        let stamp = format!("{}-{}-{}", unix_now(), std::process::id(), seq());
        let to = self.move_aside(path, &qdir, &stamp)?;
        if let Some(t) = &to {
            self.log_full(
                "quarantined",
                sub,
                key.map_or("", Key::as_str),
                label,
                0.0,
                "",
                &format!("{}: {why} -> {}", path.display(), t.display()),
            )?;
        }
        Ok(to)
    }

    /// [`Store::check_run`] as a precondition of reading.
    fn ensure_good(&self, stage: &str, key: &Key) -> Result<(), StoreError> {
        match self.check_run(stage, key)? {
            Health::Good => Ok(()),
            Health::Missing => Err(self.missing(stage, key)),
            Health::Damaged(d) => {
                let what: Vec<String> = d.iter().skip(1).map(ToString::to_string).collect();
                let first = d
                    .into_iter()
                    .next()
                    .ok_or_else(|| self.missing(stage, key))?;
                Err(StoreError::Damaged {
                    path: first.path,
                    what: if what.is_empty() {
                        first.what
                    } else {
                        format!("{}; also {}", first.what, what.join("; "))
                    },
                })
            }
        }
    }

    /// Provenance of a run's primary table (footer only; not verified: a
    /// caller that trusts the run checks it first with [`Store::check_run`]).
    pub fn provenance(&self, stage: &str, key: &Key) -> Result<Provenance, StoreError> {
        let p = self.primary_path(stage, key);
        if !p.is_file() {
            return Err(self.missing(stage, key));
        }
        Ok(parquet::read_provenance(&p)?)
    }

    fn missing(&self, stage: &str, key: &Key) -> StoreError {
        StoreError::Missing {
            root: self.root.clone(),
            stage: stage.to_string(),
            key: key.clone(),
        }
    }

    /// The primary table of a run, after [`Store::check_run`].
    pub fn read_primary(&self, stage: &str, key: &Key) -> Result<Table, StoreError> {
        self.ensure_good(stage, key)?;
        Ok(parquet::read(&self.primary_path(stage, key))?.0)
    }

    /// All tables of a run, primary first, and the primary's provenance,
    /// after [`Store::check_run`].
    pub fn read_output(
        &self,
        stage: &str,
        key: &Key,
    ) -> Result<(Vec<Table>, Provenance), StoreError> {
        self.ensure_good(stage, key)?;
        let (primary, prov) = parquet::read(&self.primary_path(stage, key))?;
        let mut tables = vec![primary];
        for e in self.extra_files(stage, key)? {
            tables.push(parquet::read(&e)?.0);
        }
        Ok((tables, prov))
    }

    /// Path of a run's checkpoint.
    #[must_use]
    pub fn checkpoint_path(&self, key: &Key) -> PathBuf {
        self.root.join("checkpoints").join(format!("{key}.ckpt"))
    }

    /// Writes a checkpoint atomically.
    pub fn write_checkpoint(&self, key: &Key, bytes: &[u8]) -> Result<(), StoreError> {
        let p = self.checkpoint_path(key);
        atomic::write_atomic(&p, bytes).map_err(io("cannot write", &p))
    }

    /// The checkpoint of a run, if any.
    pub fn read_checkpoint(&self, key: &Key) -> Result<Option<Vec<u8>>, StoreError> {
        let p = self.checkpoint_path(key);
        match fs::read(&p) {
            Ok(b) => Ok(Some(b)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io("cannot read", &p)(e)),
        }
    }

    /// Removes a run's checkpoint once its output is in the store.
    pub fn remove_checkpoint(&self, key: &Key) -> Result<(), StoreError> {
        let p = self.checkpoint_path(key);
        match fs::remove_file(&p) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(io("cannot remove", &p)(e)),
        }
    }

    /// Takes the advisory lock of `key`, waiting while another process (or
    /// thread) holds it. Callers re-check [`Store::exists`] after locking.
    pub fn lock(&self, key: &Key) -> Result<KeyLock, StoreError> {
        let dir = self.root.join("locks");
        fs::create_dir_all(&dir).map_err(io("cannot create", &dir))?;
        let p = dir.join(format!("{key}.lock"));
        let f = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&p)
            .map_err(io("cannot open", &p))?;
        f.lock().map_err(io("cannot lock", &p))?;
        Ok(KeyLock { _file: f })
    }

    /// Holds the keys of a running campaign against `gc` until dropped.
    /// The file is prepared under a temp name, locked, filled and only then
    /// renamed into place, so `gc` never sees an unlocked campaign file of
    /// a live process.
    pub fn campaign_lock<'k>(
        &self,
        keys: impl IntoIterator<Item = &'k Key>,
    ) -> Result<CampaignLock, StoreError> {
        let dir = self.root.join("locks");
        fs::create_dir_all(&dir).map_err(io("cannot create", &dir))?;
        let name = format!("campaign.{}.{}.lock", std::process::id(), seq());
        let tmp = dir.join(format!(".{name}.tmp.{}.0", std::process::id()));
        let path = dir.join(name);
        let mut f = File::create(&tmp).map_err(io("cannot create", &tmp))?;
        f.lock().map_err(io("cannot lock", &tmp))?;
        let mut text = String::new();
        for k in keys {
            text.push_str(k.as_str());
            text.push('\n');
        }
        let result = f
            .write_all(text.as_bytes())
            .map_err(io("cannot write", &tmp))
            .and_then(|()| fs::rename(&tmp, &path).map_err(io("cannot rename", &tmp)));
        if let Err(e) = result {
            let _ = fs::remove_file(&tmp);
            return Err(e);
        }
        Ok(CampaignLock {
            file: Some(f),
            path,
        })
    }

    /// Appends one event to the run log. One `write` per line on an
    /// `O_APPEND` file: concurrent processes interleave whole lines.
    pub fn log(
        &self,
        event: &str,
        stage: &str,
        key: &Key,
        label: &str,
        wall_s: f64,
    ) -> Result<(), StoreError> {
        self.log_full(event, stage, key.as_str(), label, wall_s, "", "")
    }

    /// [`Store::log`] with the reason the planner gave (empty: none).
    pub fn log_because(
        &self,
        event: &str,
        stage: &str,
        key: &Key,
        label: &str,
        wall_s: f64,
        reason: &str,
    ) -> Result<(), StoreError> {
        self.log_full(event, stage, key.as_str(), label, wall_s, reason, "")
    }

    /// [`Store::log`] with a detail (what a quarantine found).
    pub fn log_detail(
        &self,
        event: &str,
        stage: &str,
        key: &Key,
        label: &str,
        wall_s: f64,
        detail: &str,
    ) -> Result<(), StoreError> {
        self.log_full(event, stage, key.as_str(), label, wall_s, "", detail)
    }

    #[allow(clippy::too_many_arguments)]
    fn log_full(
        &self,
        event: &str,
        stage: &str,
        key: &str,
        label: &str,
        wall_s: f64,
        reason: &str,
        detail: &str,
    ) -> Result<(), StoreError> {
        fs::create_dir_all(&self.root).map_err(io("cannot create", &self.root))?;
        let p = self.root.join("log.jsonl");
        let ev = LogEvent {
            event: event.to_string(),
            stage: stage.to_string(),
            key: key.to_string(),
            label: label.to_string(),
            wall_s,
            pid: std::process::id(),
            t: unix_now(),
            reason: reason.to_string(),
            detail: detail.to_string(),
        };
        let mut line = serde_json::to_string(&ev).map_err(|e| StoreError::Output {
            stage: stage.to_string(),
            reason: e.to_string(),
        })?;
        line.push('\n');
        let mut f = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .map_err(io("cannot open", &p))?;
        f.write_all(line.as_bytes())
            .map_err(io("cannot append to", &p))
    }

    /// The run log. A line cut by a kill or a full disk is skipped; the
    /// whole line appended after it (glued to the cut one, with no newline
    /// between) is recovered.
    pub fn read_log(&self) -> Result<Vec<LogEvent>, StoreError> {
        let p = self.root.join("log.jsonl");
        match fs::read_to_string(&p) {
            Ok(s) => Ok(s
                .lines()
                .filter_map(|l| {
                    serde_json::from_str(l).ok().or_else(|| {
                        let at = l.rfind("{\"event\":").filter(|&i| i > 0)?;
                        serde_json::from_str(&l[at..]).ok()
                    })
                })
                .collect()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
            Err(e) => Err(io("cannot read", &p)(e)),
        }
    }

    /// Every artefact file, by stage and key. Files whose name does not
    /// start with a key are left out (`store verify` reports them).
    pub fn list(&self) -> Result<Vec<Entry>, StoreError> {
        Ok(self
            .scan()?
            .into_iter()
            .filter_map(|(stage, stem, path, bytes)| {
                let key = Key::parse(&stem, "file name").ok()?;
                Some(Entry {
                    stage,
                    key,
                    path,
                    bytes,
                })
            })
            .collect())
    }

    /// Every `.parquet` file of the stage directories: (stage, name stem,
    /// path, size).
    fn scan(&self) -> Result<Vec<(String, String, PathBuf, u64)>, StoreError> {
        let mut out = Vec::new();
        let Ok(stages) = fs::read_dir(&self.root) else {
            return Ok(out);
        };
        let mut stage_dirs: Vec<PathBuf> = stages
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.is_dir())
            .collect();
        stage_dirs.sort();
        for dir in stage_dirs {
            let stage = dir
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default()
                .to_string();
            if RESERVED.contains(&stage.as_str()) {
                continue;
            }
            let mut files: Vec<PathBuf> = fs::read_dir(&dir)
                .map_err(io("cannot list", &dir))?
                .filter_map(Result::ok)
                .map(|e| e.path())
                .collect();
            files.sort();
            for path in files {
                let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
                    continue;
                };
                if name.starts_with('.') || !name.ends_with(".parquet") {
                    continue;
                }
                let stem = name.split('.').next().unwrap_or_default().to_string();
                let bytes = fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
                out.push((stage.clone(), stem, path, bytes));
            }
        }
        Ok(out)
    }

    fn leftovers(&self) -> Vec<PathBuf> {
        let mut out = Vec::new();
        let Ok(dirs) = fs::read_dir(&self.root) else {
            return out;
        };
        for d in dirs
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.is_dir())
        {
            if let Ok(files) = fs::read_dir(&d) {
                for f in files.filter_map(Result::ok).map(|e| e.path()) {
                    if f.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with('.') && n.contains(".tmp."))
                    {
                        out.push(f);
                    }
                }
            }
        }
        out.sort();
        out
    }

    /// Re-reads every artefact and checks: the file decodes; its recomputed
    /// content hash equals the recorded one; the recorded key equals the
    /// file name and is what stage, version, parameters and input hashes
    /// give; each extra table belongs to a complete run; and, per run, every
    /// file its manifest lists is there with the bytes that were written
    /// (without a manifest: the tables present give the recorded output
    /// hash, so a lost companion is found either way). A store directory
    /// that does not exist is an error, not "0 problems".
    pub fn verify(&self) -> Result<VerifyReport, StoreError> {
        self.require_existing()?;
        let mut rep = VerifyReport::default();
        let mut per_run: BTreeMap<(String, Key), Vec<Damage>> = BTreeMap::new();
        for (_, stem, path, _) in self.scan()? {
            if let Err(e) = Key::parse(&stem, &path.display().to_string()) {
                rep.problems.push(format!(
                    "{e} (not a jamming artefact; `--repair` quarantines it)"
                ));
                rep.orphans.push(path);
            }
        }
        for e in self.list()? {
            let (table, prov) = match parquet::read(&e.path) {
                Ok(x) => x,
                Err(err) => {
                    per_run
                        .entry((e.stage.clone(), e.key.clone()))
                        .or_default()
                        .push(Damage {
                            path: e.path.clone(),
                            what: decode_reason(&err),
                        });
                    continue;
                }
            };
            let mut bad = Vec::new();
            if table.content_hash() != prov.content_hash {
                bad.push(format!(
                    "content hash {} differs from recorded {}",
                    table.content_hash(),
                    prov.content_hash
                ));
            }
            if prov.key != e.key || prov.stage != e.stage {
                bad.push(format!(
                    "records {}/{} but is filed as {}/{}",
                    prov.stage, prov.key, e.stage, e.key
                ));
            }
            let inputs: Vec<InputHash> = prov.inputs.iter().map(InputHash::from).collect();
            match key::key(
                &prov.stage,
                &prov.stage_version,
                &key::params_from_json(&prov.params),
                &inputs,
            ) {
                Ok(k) if k == prov.key => {}
                Ok(k) => bad.push(format!(
                    "its parameters and inputs give key {k}, not {}",
                    prov.key
                )),
                Err(err) => bad.push(err.to_string()),
            }
            if e.path != self.primary_path(&e.stage, &e.key) && !self.exists(&e.stage, &e.key) {
                rep.orphans.push(e.path.clone());
                rep.problems.push(format!(
                    "{}: extra table of a run whose primary table is missing (interrupted write; gc removes it)",
                    e.path.display()
                ));
                continue;
            }
            if !bad.is_empty() {
                per_run
                    .entry((e.stage.clone(), e.key.clone()))
                    .or_default()
                    .push(Damage {
                        path: e.path.clone(),
                        what: bad.join("; "),
                    });
            }
        }
        // Per run: the manifest (bytes, sizes, missing companions).
        for e in self.list()? {
            if e.path != self.primary_path(&e.stage, &e.key) {
                continue;
            }
            let name = format!("{}.parquet", e.key);
            let found = match integrity::read_manifest(&self.manifest_path(&e.stage, &e.key)) {
                Ok(Some(m)) if m.files.iter().any(|f| f.name == name) => {
                    integrity::check_against(&self.root.join(&e.stage), &m)
                }
                _ => {
                    rep.without_manifest += 1;
                    self.logical_check(&e.stage, &e.key)?
                }
            };
            let ds = per_run.entry((e.stage.clone(), e.key.clone())).or_default();
            for d in found {
                if !ds.iter().any(|x| x.path == d.path && x.what == d.what) {
                    ds.push(d);
                }
            }
        }
        let damaged_files: BTreeSet<PathBuf> =
            per_run.values().flatten().map(|d| d.path.clone()).collect();
        rep.ok = self
            .list()?
            .iter()
            .filter(|e| !damaged_files.contains(&e.path) && !rep.orphans.contains(&e.path))
            .count();
        for ((stage, key), mut ds) in per_run {
            if ds.is_empty() {
                continue;
            }
            ds.sort_by(|a, b| a.path.cmp(&b.path));
            // One line per file, naming every problem found in it.
            let mut by_file: BTreeMap<&Path, Vec<&str>> = BTreeMap::new();
            for d in &ds {
                by_file.entry(&d.path).or_default().push(&d.what);
            }
            for (f, whats) in by_file {
                rep.problems
                    .push(format!("{}: {}", f.display(), whats.join("; ")));
            }
            rep.damaged.push((stage, key, ds));
        }
        rep.leftovers = self.leftovers();
        Ok(rep)
    }

    /// What `store verify --repair` does with a report: every damaged run
    /// and every orphaned companion is moved to the quarantine (nothing is
    /// deleted), with a run-log line each. Returns the files moved.
    pub fn repair(&self, rep: &VerifyReport) -> Result<Vec<PathBuf>, StoreError> {
        let mut moved = Vec::new();
        for (stage, key, ds) in &rep.damaged {
            moved.extend(self.quarantine(stage, key, "store verify --repair", ds)?);
        }
        for o in &rep.orphans {
            let stage = o
                .parent()
                .and_then(Path::file_name)
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let key = o
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| Key::parse(key_of_name(n), "file name").ok());
            let why = if key.is_some() {
                "companion table of a run whose primary table is missing"
            } else {
                "a .parquet file whose name is not a key"
            };
            moved.extend(self.quarantine_file(
                o,
                &stage,
                key.as_ref(),
                "store verify --repair",
                why,
            )?);
        }
        Ok(moved)
    }

    /// Keys held by running processes: (key locks held, campaign-lock keys,
    /// the earliest start of a held campaign lock), and the stale lock
    /// files (held by nobody).
    fn held(
        &self,
    ) -> (
        BTreeSet<String>,
        Option<std::time::SystemTime>,
        Vec<PathBuf>,
    ) {
        let mut held = BTreeSet::new();
        let mut since: Option<std::time::SystemTime> = None;
        let mut stale = Vec::new();
        let dir = self.root.join("locks");
        let Ok(rd) = fs::read_dir(&dir) else {
            return (held, since, stale);
        };
        let mut files: Vec<PathBuf> = rd.filter_map(Result::ok).map(|e| e.path()).collect();
        files.sort();
        for f in files {
            let Some(name) = f.file_name().and_then(|n| n.to_str()).map(str::to_string) else {
                continue;
            };
            if !(is_temp(&name) || name.ends_with(".lock")) {
                continue;
            }
            let Ok(file) = OpenOptions::new().read(true).write(true).open(&f) else {
                continue;
            };
            match file.try_lock() {
                Ok(()) => stale.push(f),
                // A campaign lock being set up under its temp name.
                Err(_) if is_temp(&name) => {}
                Err(_) if name.starts_with("campaign.") => {
                    if let Ok(text) = fs::read_to_string(&f) {
                        held.extend(text.lines().map(str::to_string));
                    }
                    if let Ok(t) = fs::metadata(&f).and_then(|m| m.modified()) {
                        since = Some(since.map_or(t, |s| s.min(t)));
                    }
                }
                Err(_) => {
                    held.insert(name.trim_end_matches(".lock").to_string());
                }
            }
        }
        (held, since, stale)
    }

    /// `held` and every stored run downstream of it (an input, or an input's
    /// input, …, in `held`), from the provenance of the stored runs. A
    /// running campaign cannot know these keys when it takes its hold (they
    /// follow a run it has still to compute), yet it reuses them when that
    /// run's output comes out unchanged (early cutoff), and may have checked
    /// one already that it reads later. Reads nothing when nothing is held.
    fn downstream_of(&self, mut held: BTreeSet<String>) -> Result<BTreeSet<String>, StoreError> {
        if held.is_empty() {
            return Ok(held);
        }
        let mut inputs: Vec<(String, Vec<String>)> = Vec::new();
        for e in self.list()? {
            if held.contains(e.key.as_str()) || e.path != self.primary_path(&e.stage, &e.key) {
                continue;
            }
            // An unreadable run holds nothing; gc treats it as any other.
            if let Ok(p) = parquet::read_provenance(&e.path) {
                inputs.push((
                    e.key.to_string(),
                    p.inputs
                        .into_iter()
                        .filter_map(|i| i.key.map(|k| k.to_string()))
                        .collect(),
                ));
            }
        }
        loop {
            let before = held.len();
            for (key, ins) in &inputs {
                if !held.contains(key) && ins.iter().any(|i| held.contains(i)) {
                    held.insert(key.clone());
                }
            }
            if held.len() == before {
                return Ok(held);
            }
        }
    }

    /// What `gc` would remove to keep only the runs whose keys are in
    /// `live`: artefacts (tables and manifests) of other keys, temp files of
    /// killed writers, checkpoints of other keys, and lock files nobody
    /// holds. Kept whatever `live` says: keys a running process holds a lock
    /// on and the stored runs downstream of them ([`Store::downstream_of`]),
    /// every file written since a running campaign started, and the
    /// quarantine. Removes nothing.
    pub fn gc_plan(&self, live: &BTreeSet<Key>) -> Result<GcPlan, StoreError> {
        let (held, since, stale) = self.held();
        let held = self.downstream_of(held)?;
        let since = since.map(|t| t - std::time::Duration::from_secs(2));
        let mut plan = GcPlan::default();
        let Ok(rd) = fs::read_dir(&self.root) else {
            return Ok(plan);
        };
        let mut dirs: Vec<PathBuf> = rd
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.is_dir())
            .collect();
        dirs.sort();
        for dir in dirs {
            let stage = dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            if stage == "quarantine" || stage == "locks" {
                continue;
            }
            let mut files: Vec<PathBuf> = fs::read_dir(&dir)
                .map_err(io("cannot list", &dir))?
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.is_file())
                .collect();
            files.sort();
            for path in files {
                let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
                    continue;
                };
                let temp = is_temp(name);
                let ours = temp
                    || (stage == "checkpoints" && name.ends_with(".ckpt"))
                    || (stage != "checkpoints"
                        && (name.ends_with(".parquet") || name.ends_with(".manifest.json")));
                if !ours {
                    continue;
                }
                let key = key_of_name(name).to_string();
                let md = fs::metadata(&path).ok();
                let item = GcItem {
                    stage: stage.clone(),
                    key: key.clone(),
                    bytes: md.as_ref().map_or(0, fs::Metadata::len),
                    artefact: !temp && stage != "checkpoints" && name.ends_with(".parquet"),
                    path,
                };
                let recent = since.is_some_and(|s| {
                    md.as_ref()
                        .and_then(|m| m.modified().ok())
                        .is_some_and(|t| t >= s)
                });
                let holds = held.contains(&key);
                if holds && !live.contains(key.as_str()) {
                    plan.held.insert(key.clone());
                }
                if holds || recent || (!temp && live.contains(key.as_str())) {
                    plan.keep.push(item);
                } else {
                    plan.remove.push(item);
                }
            }
        }
        for f in stale {
            let name = f
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default()
                .to_string();
            plan.remove.push(GcItem {
                stage: "locks".into(),
                key: if name.starts_with("campaign.") {
                    String::new()
                } else {
                    name.trim_end_matches(".lock").to_string()
                },
                bytes: fs::metadata(&f).map_or(0, |m| m.len()),
                artefact: false,
                path: f,
            });
        }
        Ok(plan)
    }

    /// Removes what [`Store::gc_plan`] listed (primary tables first, so an
    /// interrupted gc leaves incomplete runs, never a complete-looking one
    /// without its companions). Returns what was removed.
    pub fn gc_apply(&self, plan: &GcPlan) -> Result<Vec<PathBuf>, StoreError> {
        let mut order: Vec<&GcItem> = plan.remove.iter().collect();
        order.sort_by_key(|i| {
            let primary =
                i.artefact && i.path == self.root.join(&i.stage).join(format!("{}.parquet", i.key));
            (!primary, i.path.clone())
        });
        let mut removed = Vec::new();
        for i in order {
            match fs::remove_file(&i.path) {
                Ok(()) => removed.push(i.path.clone()),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(io("cannot remove", &i.path)(e)),
            }
        }
        Ok(removed)
    }

    /// [`Store::gc_plan`] then [`Store::gc_apply`].
    pub fn gc(&self, live: &BTreeSet<Key>) -> Result<Vec<PathBuf>, StoreError> {
        let plan = self.gc_plan(live)?;
        self.gc_apply(&plan)
    }

    /// Exports a table as `<dir>/<name>.csv` and `<dir>/<name>.md`.
    pub fn export_table(dir: &Path, table: &Table) -> Result<(), StoreError> {
        let csv = dir.join(format!("{}.csv", table.name()));
        atomic::write_atomic(&csv, table.to_csv().as_bytes()).map_err(io("cannot write", &csv))?;
        let md = dir.join(format!("{}.md", table.name()));
        atomic::write_atomic(&md, table.to_markdown().as_bytes()).map_err(io("cannot write", &md))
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

    #[test]
    fn bench_record_round_trips_and_bad_ones_are_refused() {
        let dir = std::env::temp_dir().join(format!("jamming-bench-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let store = Store::open(&dir);
        assert!(store.read_bench().expect("absent is fine").is_none());
        let rec = BenchRecord {
            particle_steps_per_core_second: 3.25e7,
            n: 4096,
            phi: 0.8434,
            gdot: 1e-4,
            program_version: String::new(),
            created_at: 0,
            serial_share: Some(0.03),
            rates: Vec::new(),
        };
        store.write_bench(&rec).expect("write");
        let back = store.read_bench().expect("read").expect("present");
        // JSON with float_roundtrip: the exact bits come back.
        assert_eq!(
            back.particle_steps_per_core_second.to_bits(),
            rec.particle_steps_per_core_second.to_bits()
        );
        assert_eq!(back.n, 4096);
        assert_eq!(back.serial_share, Some(0.03));
        assert_eq!(back.program_version, env!("CARGO_PKG_VERSION"));
        assert!(back.created_at > 0);
        // A record written before `serial_share` existed still parses.
        fs::write(
            store.bench_path(),
            r#"{"particle_steps_per_core_second": 1.0, "n": 1, "phi": 0.8, "gdot": 1e-4, "program_version": "x", "created_at": 1}"#,
        )
        .expect("write old");
        let old = store.read_bench().expect("old parses").expect("present");
        assert_eq!(old.serial_share, None);
        // The old format is its one measurement, whatever N is asked.
        assert_eq!(old.nearest(4096).n, 1);
        assert_eq!(old.measured().len(), 1);
        for bad in [
            "{",
            r#"{"particle_steps_per_core_second": -1.0, "n": 1, "phi": 0.8, "gdot": 1e-4, "program_version": "x", "created_at": 1}"#,
            r#"{"particle_steps_per_core_second": 1.0, "n": 1, "phi": 0.8, "gdot": 1e-4, "program_version": "x", "created_at": 1, "extra": 2}"#,
            r#"{"particle_steps_per_core_second": 1.0, "n": 1, "phi": 0.8, "gdot": 1e-4, "program_version": "x", "created_at": 1, "rates": [{"n": 1, "particle_steps_per_core_second": 0.0}]}"#,
        ] {
            fs::write(store.bench_path(), bad).expect("write bad");
            let e = store.read_bench().expect_err(bad);
            assert!(e.to_string().contains("bench.json"), "{e}");
        }
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn bench_rates_per_n_round_trip_and_the_nearest_n_is_by_ratio() {
        let dir = std::env::temp_dir().join(format!("jamming-bench-n-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let store = Store::open(&dir);
        let rate = |n: u64, r: f64| BenchRate {
            n,
            particle_steps_per_core_second: r,
            serial_share: Some(0.01),
        };
        let rec = BenchRecord {
            particle_steps_per_core_second: 1e6,
            n: 16384,
            phi: 0.8434,
            gdot: 1e-4,
            program_version: String::new(),
            created_at: 0,
            serial_share: Some(0.01),
            rates: vec![rate(16384, 1e6), rate(1024, 4e6)],
        };
        store.write_bench(&rec).expect("write");
        let back = store.read_bench().expect("read").expect("present");
        assert_eq!(back.rates, rec.rates);
        assert_eq!(
            back.measured().iter().map(|r| r.n).collect::<Vec<_>>(),
            [1024, 16384]
        );
        // 6000 is nearer 16384 by ratio (2.7x vs 5.9x) but nearer 1024 by
        // difference.
        assert_eq!(back.nearest(3000).n, 1024);
        assert_eq!(back.nearest(6000).n, 16384);
        // √(1024 · 16384) = 4096: a tie, which goes to the larger N.
        assert_eq!(back.nearest(4096).n, 16384);
        assert_eq!(back.nearest(1).n, 1024);
        let _ = fs::remove_dir_all(&dir);
    }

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
