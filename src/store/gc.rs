//! Garbage collection: what to remove to keep only the live keys, the runs
//! downstream of anything a running process holds, and the removal itself
//! (primary tables first, so a run never looks complete with parts gone).

use std::collections::BTreeSet;
use std::fs::{self, OpenOptions};
use std::path::PathBuf;

use super::{Key, Store, StoreError, io, is_temp, key_of_name, parquet};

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

impl Store {
    /// Keys held by running processes: (key locks held, campaign-lock keys,
    /// the earliest start of a held campaign lock), and the stale lock
    /// files (held by nobody).
    pub(super) fn held(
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
    pub(super) fn downstream_of(
        &self,
        mut held: BTreeSet<String>,
    ) -> Result<BTreeSet<String>, StoreError> {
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
}
