//! A stage run's output on disk: written companions first, then the
//! manifest, the primary table last, each atomically; read back only after
//! its health check; a long simulation's checkpoint beside it.

use std::fs;
use std::path::{Path, PathBuf};

use super::{
    Health, Key, ProgramId, Provenance, RunRecord, Store, StoreError, Table, atomic, integrity, io,
    key, output_hash, parquet, unix_now,
};

impl Store {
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

    /// [`Store::check_run`] as a precondition of reading.
    pub(super) fn ensure_good(&self, stage: &str, key: &Key) -> Result<(), StoreError> {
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

    pub(super) fn missing(&self, stage: &str, key: &Key) -> StoreError {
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

    /// Whether a checkpoint of run `key` is in the store (the run will
    /// continue from it rather than start anew).
    #[must_use]
    pub fn has_checkpoint(&self, key: &Key) -> bool {
        self.checkpoint_path(key).is_file()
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

    /// Exports a table as `<dir>/<name>.csv` and `<dir>/<name>.md`.
    pub fn export_table(dir: &Path, table: &Table) -> Result<(), StoreError> {
        let csv = dir.join(format!("{}.csv", table.name()));
        atomic::write_atomic(&csv, table.to_csv().as_bytes()).map_err(io("cannot write", &csv))?;
        let md = dir.join(format!("{}.md", table.name()));
        atomic::write_atomic(&md, table.to_markdown().as_bytes()).map_err(io("cannot write", &md))
    }
}
