//! Whether a stored run can be trusted: its files checked against its
//! manifest (or, for runs older than manifests, decoded to their recorded
//! hashes), runs found good remembered for the life of the store value, and
//! damaged files moved to `quarantine/` (never deleted), with a run-log line
//! saying what was wrong.

use std::fs;
use std::path::{Path, PathBuf};

use super::{
    Damage, Health, Key, Store, StoreError, Table, atomic, decode_reason, integrity, io,
    output_hash, parquet, seq, unix_now,
};

impl Store {
    pub(super) fn remember(&self, stage: &str, key: &Key, manifest: bool) {
        if let Ok(mut m) = self.verified.lock() {
            m.insert((stage.to_string(), key.to_string()), manifest);
        }
    }

    pub(super) fn forget(&self, stage: &str, key: &Key) {
        if let Ok(mut m) = self.verified.lock() {
            m.remove(&(stage.to_string(), key.to_string()));
        }
    }

    pub(super) fn remembered(&self, stage: &str, key: &Key) -> Option<bool> {
        self.verified
            .lock()
            .ok()
            .and_then(|m| m.get(&(stage.to_string(), key.to_string())).copied())
    }

    /// The companion tables of a run on disk (sorted; temp files excluded).
    pub(super) fn extra_files(&self, stage: &str, key: &Key) -> Result<Vec<PathBuf>, StoreError> {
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
    pub(super) fn logical_check(&self, stage: &str, key: &Key) -> Result<Vec<Damage>, StoreError> {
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

    pub(super) fn quarantine_dir(&self, sub: &str) -> Result<PathBuf, StoreError> {
        let d = self.root.join("quarantine").join(sub);
        fs::create_dir_all(&d).map_err(io("cannot create", &d))?;
        Ok(d)
    }

    pub(super) fn move_aside(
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
}
