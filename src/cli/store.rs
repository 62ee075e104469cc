//! `jamming store ls|verify|gc|show`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use anyhow::Context as _;
use jamming::error::BadInput;
use jamming::pipeline::{Options, Runner, Silent};
use jamming::store::{Entry, GcPlan, Store, StoreError};

use super::Global;
use super::common::bad;

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// List artefacts: stage, key, φ, γ̇, N, strain, bytes, file.
    Ls(super::store_ls::Args),
    /// Re-hash every artefact against the bytes written, its recorded
    /// content hash and key; report missing companion files.
    Verify {
        /// Move every damaged run (and orphaned companion table) to
        /// `<store>/quarantine/`, so the next `jamming run` recomputes it.
        #[arg(long)]
        repair: bool,
    },
    /// Remove artefacts that no preset of a config refers to.
    ///
    /// Every preset of the file is kept, whichever campaign `--preset`
    /// names: removing another campaign's artefacts takes `--only-preset P`
    /// (keep P's alone). Refuses to remove more than half of the store's
    /// artefacts unless `--yes`. Keys a running campaign holds are kept.
    Gc {
        /// The campaign file whose presets' artefacts are kept.
        #[arg(long, default_value = "pipeline.toml")]
        config: PathBuf,
        /// The campaign in question (as everywhere else): checked to exist;
        /// the other presets' artefacts are kept all the same.
        #[arg(long, value_name = "P", conflicts_with = "only_preset")]
        preset: Option<String>,
        /// Keep only this preset's artefacts: every other campaign's go.
        #[arg(long, value_name = "P")]
        only_preset: Option<String>,
        /// Print what would go and what stays, per stage; remove nothing.
        #[arg(long)]
        dry_run: bool,
        /// Remove even when that is more than half of the store.
        #[arg(long, visible_alias = "force")]
        yes: bool,
    },
    /// Print one artefact's table (polars) and provenance.
    Show {
        /// Key (or a unique prefix).
        key: String,
    },
    /// Write one run's table as CSV (to stdout, or `--out FILE`): a
    /// simulate run's time series, a fit's rows, for plotting elsewhere.
    Export {
        /// Key (or a unique prefix).
        key: String,
        /// The format (CSV, the only one; named so that scripts say what
        /// they read).
        #[arg(long, required = true)]
        csv: bool,
        /// Which of the run's tables: its primary one by default, else a
        /// companion by name (e.g. `configuration` of a simulate run).
        #[arg(long, value_name = "NAME")]
        table: Option<String>,
        /// Write here (atomically) instead of stdout.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
}

pub fn run(global: &Global, cmd: Command) -> anyhow::Result<()> {
    let store = Store::open(&global.store);
    match cmd {
        Command::Ls(args) => {
            store.require_existing().map_err(bad_store)?;
            super::store_ls::run(&store, &args)?;
        }
        Command::Verify { repair } => {
            let rep = store.verify().map_err(bad_store)?;
            for p in &rep.problems {
                outln!("BAD {p}");
            }
            for l in &rep.leftovers {
                outln!(
                    "leftover temp file (harmless; `jamming store gc` removes it): {}",
                    l.display()
                );
            }
            if rep.without_manifest > 0 {
                outln!(
                    "{} runs have no manifest (written before manifests): checked by decoding; \
                     the next `jamming run` that reuses them records one",
                    rep.without_manifest
                );
            }
            outln!("{} files verified, {} problems", rep.ok, rep.problems.len());
            if repair && !rep.problems.is_empty() {
                let moved = store.repair(&rep)?;
                for m in &moved {
                    outln!("quarantined {}", m.display());
                }
                outln!(
                    "repaired: {} damaged runs and {} orphaned tables moved to {} ({} files); \
                     `jamming run` recomputes them",
                    rep.damaged.len(),
                    rep.orphans.len(),
                    store.root().join("quarantine").display(),
                    moved.len()
                );
            } else if !rep.problems.is_empty() {
                anyhow::bail!(
                    "store {} failed verification (`jamming store verify --repair` quarantines the damaged runs)",
                    store.root().display()
                );
            }
        }
        Command::Gc {
            config,
            preset,
            only_preset,
            dry_run,
            yes,
        } => {
            store.require_existing().map_err(bad_store)?;
            if let Some(p) = &preset {
                // An unknown name is refused with the file's list, exit 2.
                super::common::load(&config, Some(p))?;
            }
            let presets = match &only_preset {
                Some(p) => vec![Some(p.clone())],
                None => all_presets(&config),
            };
            let mut live: BTreeSet<jamming::store::Key> = BTreeSet::new();
            for p in &presets {
                let config = super::common::load(&config, p.as_deref())?;
                let opts = Options {
                    threads: 1,
                    reports: super::common::reports_root(global),
                };
                let plan = Runner::new(&store, &config, opts, &Silent)
                    .plan()
                    .map_err(super::common::classify)?;
                live.extend(plan.items.iter().filter_map(|i| i.key.clone()));
            }
            let kept_for = match &only_preset {
                Some(p) => format!(
                    "preset `{p}` of {} alone (`--only-preset`: the other campaigns' artefacts go)",
                    config.display()
                ),
                None => format!(
                    "every preset of {} ({})",
                    config.display(),
                    presets
                        .iter()
                        .map(|p| p.as_deref().unwrap_or("(base)"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            };
            let plan = store.gc_plan(&live)?;
            print_gc_plan(&plan, &kept_for);
            if let Some(p) = &preset {
                outln!(
                    "`--preset {p}` names the campaign; the other presets' artefacts are kept \
                     too (`--only-preset {p}` removes them)"
                );
            }
            let (go, all) = artefact_share(&plan);
            if dry_run {
                outln!("dry run: nothing removed");
                return Ok(());
            }
            if !yes && (2 * go.0 > all.0 || 2 * go.1 > all.1) {
                return Err(anyhow::Error::new(BadInput::wrap(Refused(format!(
                    "gc would remove {} of the {} artefact files ({} of {} bytes) in {}: more than half, \
                     so nothing was removed. Check with `--dry-run`, then pass `--yes` (or `--force`)",
                    go.0,
                    all.0,
                    go.1,
                    all.1,
                    store.root().display()
                )))));
            }
            let removed = store.gc_apply(&plan)?;
            for r in &removed {
                outln!("removed {}", r.display());
            }
            outln!(
                "removed {} artefact files ({} bytes) and {} other files (manifests, stale locks, \
                 temp files, checkpoints); {} live keys",
                go.0,
                go.1,
                removed.len().saturating_sub(go.0),
                live.len()
            );
        }
        Command::Show { key } => {
            let matches = files_of(&store, &key)?;
            for e in &matches {
                outln!(
                    "{}:\n{}",
                    e.path.display(),
                    jamming::store::csv::show_parquet(&e.path)?
                );
            }
            let e = &matches[0];
            let prov = store.provenance(&e.stage, &e.key)?;
            outln!("{}", serde_json::to_string_pretty(&prov)?);
        }
        Command::Export {
            key,
            csv: _,
            table,
            out,
        } => export(&store, &key, table.as_deref(), out.as_deref())?,
    }
    Ok(())
}

/// The files of the one run whose key starts with `key`; exit 2 where no
/// run or several match.
fn files_of(store: &Store, key: &str) -> anyhow::Result<Vec<Entry>> {
    let matches: Vec<Entry> = store
        .list()?
        .into_iter()
        // `key` is a prefix (text), not a whole key.
        .filter(|e| e.key.as_str().starts_with(key))
        .collect();
    if matches.is_empty() {
        store.require_existing().map_err(bad_store)?;
        return Err(bad(Refused(format!(
            "no artefact with key {key} in {} (`jamming store ls` lists the keys)",
            store.root().display()
        ))));
    }
    let keys: BTreeSet<&str> = matches.iter().map(|e| e.key.as_str()).collect();
    if keys.len() > 1 {
        return Err(bad(Refused(format!(
            "key prefix {key} is ambiguous ({} keys): give more of it",
            keys.len()
        ))));
    }
    Ok(matches)
}

/// `store export`: the chosen table of the run as CSV.
fn export(
    store: &Store,
    key: &str,
    table: Option<&str>,
    out: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let files = files_of(store, key)?;
    // The primary table is `<key>.parquet`; a companion `<key>.<name>.parquet`.
    let name_of = |e: &Entry| -> Option<String> {
        let file = e.path.file_name()?.to_str()?;
        let rest = file
            .strip_prefix(e.key.as_str())?
            .strip_suffix(".parquet")?;
        Some(rest.trim_start_matches('.').to_string())
    };
    let want = table.unwrap_or("");
    let Some(e) = files.iter().find(|e| name_of(e).as_deref() == Some(want)) else {
        let have: Vec<String> = files
            .iter()
            .filter_map(name_of)
            .map(|n| if n.is_empty() { "(primary)".into() } else { n })
            .collect();
        return Err(bad(Refused(format!(
            "--table {want}: run {} has no such table (it has: {})",
            files[0].key,
            have.join(", ")
        ))));
    };
    let (t, _) =
        jamming::store::parquet::read(&e.path).with_context(|| e.path.display().to_string())?;
    let csv = t.to_csv();
    match out {
        Some(path) => {
            jamming::store::atomic::write_atomic(path, csv.as_bytes()).map_err(bad)?;
            eprintln!(
                "{}: {} rows of {} written",
                path.display(),
                t.n_rows(),
                e.path.display()
            );
        }
        None => outln!("{}", csv.trim_end_matches('\n')),
    }
    Ok(())
}

/// `gc` refused to act without confirmation (exit 2: the arguments decide).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct Refused(String);

/// A missing store is bad input (a mistyped `--store`): exit 2.
fn bad_store(e: StoreError) -> anyhow::Error {
    match e {
        e @ StoreError::NoStore { .. } => anyhow::Error::new(BadInput::wrap(e)),
        other => anyhow::Error::new(other),
    }
}

/// Every preset the file defines (or the base alone when it defines none).
fn all_presets(config: &std::path::Path) -> Vec<Option<String>> {
    // Parse errors are reported by `load` with file and field.
    let names = jamming::store::read_text(config)
        .ok()
        .and_then(|t| toml::from_str::<toml::Value>(&t).ok())
        .map(|v| jamming::pipeline::config::presets(&v))
        .unwrap_or_default();
    if names.is_empty() {
        vec![None]
    } else {
        names.into_iter().map(Some).collect()
    }
}

/// (files, bytes) of artefact tables to remove, and in the whole store.
fn artefact_share(plan: &GcPlan) -> ((usize, u64), (usize, u64)) {
    let sum = |it: &mut dyn Iterator<Item = &jamming::store::GcItem>| {
        it.filter(|i| i.artefact)
            .fold((0usize, 0u64), |(n, b), i| (n + 1, b + i.bytes))
    };
    let go = sum(&mut plan.remove.iter());
    let keep = sum(&mut plan.keep.iter());
    (go, (go.0 + keep.0, go.1 + keep.1))
}

/// Per stage: files and bytes that go, files and bytes that stay.
fn print_gc_plan(plan: &GcPlan, kept_for: &str) {
    let mut by: BTreeMap<&str, [(usize, u64); 2]> = BTreeMap::new();
    for (k, items) in [(0, &plan.remove), (1, &plan.keep)] {
        for i in items {
            let e = &mut by.entry(i.stage.as_str()).or_default()[k];
            e.0 += 1;
            e.1 += i.bytes;
        }
    }
    outln!("gc keeps the artefacts of {kept_for}");
    outln!(
        "{:<16} {:>8} {:>12} {:>8} {:>12}",
        "stage",
        "remove",
        "bytes",
        "keep",
        "bytes"
    );
    for (stage, [go, keep]) in &by {
        outln!(
            "{:<16} {:>8} {:>12} {:>8} {:>12}",
            stage,
            go.0,
            go.1,
            keep.0,
            keep.1
        );
    }
    let (go, all) = artefact_share(plan);
    outln!(
        "to remove: {} of {} artefact files, {} of {} bytes",
        go.0,
        all.0,
        go.1,
        all.1
    );
    if !plan.held.is_empty() {
        outln!(
            "kept because a running process holds them: {} keys",
            plan.held.len()
        );
    }
}
