//! `store ls` and `store verify`: every artefact file by stage and key,
//! re-read and checked against its key, provenance and manifest; `--repair`
//! quarantines what is damaged.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

use super::{
    Damage, InputHash, Key, RESERVED, Store, StoreError, decode_reason, integrity, io, key,
    key_of_name, parquet,
};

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

impl Store {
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
    pub(super) fn scan(&self) -> Result<Vec<(String, String, PathBuf, u64)>, StoreError> {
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

    pub(super) fn leftovers(&self) -> Vec<PathBuf> {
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
}
