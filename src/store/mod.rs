//! The content-addressed Parquet store: keys, tables, atomic writes, locks,
//! verification and garbage collection. The only module that touches disk.
//!
//! Layout under the root (default `data/`):
//! - `<stage>/<key>.parquet` — a stage run's primary table (the first
//!   table the stage returns); its presence is what "cached" means. Extra
//!   tables of the same run sit beside it as `<stage>/<key>.<table>.parquet`
//!   and are written *before* the primary, so a killed run never looks
//!   complete.
//! - `checkpoints/<key>.ckpt` — resumable state of a long simulation.
//! - `locks/<key>.lock` — advisory locks that only avoid duplicated work;
//!   correctness comes from content addressing plus atomic renames.
//! - `log.jsonl` — the run log: one JSON object per `ran`/`reused` event.
//!
//! **Invariant:** every file is written with [`atomic::write_atomic`] (or, for
//! the log, one `O_APPEND` write per line), so a kill at any moment leaves
//! either no file or a complete one under each name.

pub mod atomic;
pub mod checkpoint;
pub mod configuration;
pub mod csv;
pub mod key;
pub mod parquet;
pub mod table;
pub mod timeseries;

use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

pub use key::{InputHash, KeyError, Params};
pub use parquet::{InputRef, Provenance};
pub use table::{Column, ColumnData, Table, TableError};

/// Errors of the store; each carries the path it concerns.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// A filesystem operation failed.
    #[error("{action} {path}: {source}")]
    Io {
        /// What was being done ("cannot write", …).
        action: &'static str,
        /// The path.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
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
        key: String,
    },
    /// `bench.json` exists but does not hold a usable measurement.
    #[error("{path}: {reason}")]
    Bench {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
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
    move |source| StoreError::Io {
        action,
        path: path.to_path_buf(),
        source,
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
    pub key: String,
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
    /// Key.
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
}

/// An entry of `store ls`.
#[derive(Debug, Clone)]
pub struct Entry {
    /// Stage directory.
    pub stage: String,
    /// Key.
    pub key: String,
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
}

/// A held advisory lock on one key; released on drop (and by the OS when
/// the process dies, so a kill never leaves a stale lock).
#[derive(Debug)]
pub struct KeyLock {
    _file: File,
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
}

/// The store at a root directory. Opening creates nothing: a command that
/// fails on bad input leaves the store exactly as it was.
#[derive(Debug, Clone)]
pub struct Store {
    root: PathBuf,
}

const RESERVED: [&str; 2] = ["checkpoints", "locks"];

impl Store {
    /// The store under `root`.
    #[must_use]
    pub fn open(root: impl Into<PathBuf>) -> Self {
        Store { root: root.into() }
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
        Ok(Some(rec))
    }

    /// Path of a stage run's primary table.
    #[must_use]
    pub fn primary_path(&self, stage: &str, key: &str) -> PathBuf {
        self.root.join(stage).join(format!("{key}.parquet"))
    }

    /// Path of an extra table of a stage run.
    #[must_use]
    pub fn extra_path(&self, stage: &str, key: &str, table: &str) -> PathBuf {
        self.root.join(stage).join(format!("{key}.{table}.parquet"))
    }

    /// True when the run `stage/key` is complete in the store.
    #[must_use]
    pub fn exists(&self, stage: &str, key: &str) -> bool {
        self.primary_path(stage, key).is_file()
    }

    /// Writes a stage output: extra tables first, the primary (the first
    /// table) last, each atomically. Returns the output hash.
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
            atomic::write_atomic(&path, &bytes).map_err(io("cannot write", &path))?;
        }
        Ok(out_hash)
    }

    /// Provenance of a run's primary table (footer only).
    pub fn provenance(&self, stage: &str, key: &str) -> Result<Provenance, StoreError> {
        let p = self.primary_path(stage, key);
        if !p.is_file() {
            return Err(self.missing(stage, key));
        }
        Ok(parquet::read_provenance(&p)?)
    }

    fn missing(&self, stage: &str, key: &str) -> StoreError {
        StoreError::Missing {
            root: self.root.clone(),
            stage: stage.to_string(),
            key: key.to_string(),
        }
    }

    /// The primary table of a run.
    pub fn read_primary(&self, stage: &str, key: &str) -> Result<Table, StoreError> {
        let p = self.primary_path(stage, key);
        if !p.is_file() {
            return Err(self.missing(stage, key));
        }
        Ok(parquet::read(&p)?.0)
    }

    /// All tables of a run, primary first, and the primary's provenance.
    pub fn read_output(
        &self,
        stage: &str,
        key: &str,
    ) -> Result<(Vec<Table>, Provenance), StoreError> {
        let p = self.primary_path(stage, key);
        if !p.is_file() {
            return Err(self.missing(stage, key));
        }
        let (primary, prov) = parquet::read(&p)?;
        let mut tables = vec![primary];
        let dir = self.root.join(stage);
        let prefix = format!("{key}.");
        let mut extras: Vec<PathBuf> = fs::read_dir(&dir)
            .map_err(io("cannot list", &dir))?
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| {
                p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                    n.starts_with(&prefix)
                        && n.ends_with(".parquet")
                        && n != format!("{key}.parquet")
                })
            })
            .collect();
        extras.sort();
        for e in extras {
            tables.push(parquet::read(&e)?.0);
        }
        Ok((tables, prov))
    }

    /// Path of a run's checkpoint.
    #[must_use]
    pub fn checkpoint_path(&self, key: &str) -> PathBuf {
        self.root.join("checkpoints").join(format!("{key}.ckpt"))
    }

    /// Writes a checkpoint atomically.
    pub fn write_checkpoint(&self, key: &str, bytes: &[u8]) -> Result<(), StoreError> {
        let p = self.checkpoint_path(key);
        atomic::write_atomic(&p, bytes).map_err(io("cannot write", &p))
    }

    /// The checkpoint of a run, if any.
    pub fn read_checkpoint(&self, key: &str) -> Result<Option<Vec<u8>>, StoreError> {
        let p = self.checkpoint_path(key);
        match fs::read(&p) {
            Ok(b) => Ok(Some(b)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io("cannot read", &p)(e)),
        }
    }

    /// Removes a run's checkpoint once its output is in the store.
    pub fn remove_checkpoint(&self, key: &str) -> Result<(), StoreError> {
        let p = self.checkpoint_path(key);
        match fs::remove_file(&p) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(io("cannot remove", &p)(e)),
        }
    }

    /// Takes the advisory lock of `key`, waiting while another process (or
    /// thread) holds it. Callers re-check [`Store::exists`] after locking.
    pub fn lock(&self, key: &str) -> Result<KeyLock, StoreError> {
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

    /// Appends one event to the run log. One `write` per line on an
    /// `O_APPEND` file: concurrent processes interleave whole lines.
    pub fn log(
        &self,
        event: &str,
        stage: &str,
        key: &str,
        label: &str,
        wall_s: f64,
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

    /// The run log (lines that do not parse, e.g. cut by a kill, are skipped).
    pub fn read_log(&self) -> Result<Vec<LogEvent>, StoreError> {
        let p = self.root.join("log.jsonl");
        match fs::read_to_string(&p) {
            Ok(s) => Ok(s
                .lines()
                .filter_map(|l| serde_json::from_str(l).ok())
                .collect()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
            Err(e) => Err(io("cannot read", &p)(e)),
        }
    }

    /// Every artefact file, by stage and key.
    pub fn list(&self) -> Result<Vec<Entry>, StoreError> {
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
                let key = name.split('.').next().unwrap_or_default().to_string();
                let bytes = fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
                out.push(Entry {
                    stage: stage.clone(),
                    key,
                    path,
                    bytes,
                });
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
    /// give; each extra table belongs to a complete run.
    pub fn verify(&self) -> Result<VerifyReport, StoreError> {
        let mut rep = VerifyReport::default();
        for e in self.list()? {
            let name = e.path.display().to_string();
            let (table, prov) = match parquet::read(&e.path) {
                Ok(x) => x,
                Err(err) => {
                    rep.problems.push(format!("{name}: {err}"));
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
            let inputs: Vec<InputHash> = prov
                .inputs
                .iter()
                .map(|i| InputHash {
                    role: i.role.clone(),
                    content_hash: i.content_hash.clone(),
                })
                .collect();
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
                bad.push("extra table of a run whose primary table is missing (interrupted write; gc removes it)".into());
            }
            if bad.is_empty() {
                rep.ok += 1;
            } else {
                rep.problems.push(format!("{name}: {}", bad.join("; ")));
            }
        }
        rep.leftovers = self.leftovers();
        Ok(rep)
    }

    /// Removes every artefact whose key is not in `live`, plus temp files of
    /// killed writers, orphaned checkpoints and lock files. Returns what was
    /// removed.
    pub fn gc(
        &self,
        live: &std::collections::BTreeSet<String>,
    ) -> Result<Vec<PathBuf>, StoreError> {
        let mut removed = Vec::new();
        for e in self.list()? {
            if !live.contains(&e.key) {
                fs::remove_file(&e.path).map_err(io("cannot remove", &e.path))?;
                removed.push(e.path);
            }
        }
        for p in self.leftovers() {
            fs::remove_file(&p).map_err(io("cannot remove", &p))?;
            removed.push(p);
        }
        for sub in RESERVED {
            let d = self.root.join(sub);
            let Ok(files) = fs::read_dir(&d) else {
                continue;
            };
            for f in files.filter_map(Result::ok).map(|e| e.path()) {
                let key = f
                    .file_stem()
                    .and_then(|n| n.to_str())
                    .unwrap_or_default()
                    .to_string();
                if !live.contains(&key) || sub == "locks" {
                    // A lock file is recreated on demand; removing one that a
                    // live process holds only lets a second process duplicate
                    // work, never corrupt the store.
                    fs::remove_file(&f).map_err(io("cannot remove", &f))?;
                    removed.push(f);
                }
            }
        }
        Ok(removed)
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
        for bad in [
            "{",
            r#"{"particle_steps_per_core_second": -1.0, "n": 1, "phi": 0.8, "gdot": 1e-4, "program_version": "x", "created_at": 1}"#,
            r#"{"particle_steps_per_core_second": 1.0, "n": 1, "phi": 0.8, "gdot": 1e-4, "program_version": "x", "created_at": 1, "extra": 2}"#,
        ] {
            fs::write(store.bench_path(), bad).expect("write bad");
            let e = store.read_bench().expect_err(bad);
            assert!(e.to_string().contains("bench.json"), "{e}");
        }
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
        s.log("ran", "trim", "k1", "x", 0.5).expect("log");
        s.log("reused", "trim", "k1", "x", 0.0).expect("log");
        let ev = s.read_log().expect("read");
        assert_eq!(ev.len(), 2);
        assert_eq!(
            (ev[0].event.as_str(), ev[1].event.as_str()),
            ("ran", "reused")
        );

        let g = s.lock("k").expect("lock");
        let f = OpenOptions::new()
            .write(true)
            .open(dir.path().join("locks/k.lock"))
            .expect("open");
        assert!(
            f.try_lock().is_err(),
            "a second handle must not get the lock"
        );
        drop(g);
        assert!(f.try_lock().is_ok(), "released on drop");
    }
}
