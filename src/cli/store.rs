//! `jamming store ls|verify|gc|show`.

use std::collections::BTreeSet;
use std::path::PathBuf;

use jamming::pipeline::{Options, Runner, Silent};
use jamming::store::Store;

use super::Global;

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// List artefacts: stage, key, φ, γ̇, N, strain, bytes, file.
    Ls(super::store_ls::Args),
    /// Re-hash every artefact against its recorded content hash and key.
    Verify,
    /// Remove artefacts the plan of a config does not refer to.
    Gc {
        /// The campaign whose artefacts are kept.
        #[arg(long, default_value = "pipeline.toml")]
        config: PathBuf,
        /// Preset.
        #[arg(long)]
        preset: Option<String>,
    },
    /// Print one artefact's table (polars) and provenance.
    Show {
        /// Key (or a unique prefix).
        key: String,
    },
}

pub fn run(global: &Global, cmd: Command) -> anyhow::Result<()> {
    let store = Store::open(&global.store);
    match cmd {
        Command::Ls(args) => super::store_ls::run(&store, &args)?,
        Command::Verify => {
            let rep = store.verify()?;
            for p in &rep.problems {
                outln!("BAD {p}");
            }
            for l in &rep.leftovers {
                outln!(
                    "leftover temp file (harmless; `jamming store gc` removes it): {}",
                    l.display()
                );
            }
            outln!("{} files verified, {} problems", rep.ok, rep.problems.len());
            if !rep.problems.is_empty() {
                anyhow::bail!("store {} failed verification", store.root().display());
            }
        }
        Command::Gc { config, preset } => {
            let config = super::run::load(&config, preset.as_deref())?;
            let opts = Options {
                threads: 1,
                reports: global.reports.clone(),
            };
            let plan = Runner::new(&store, &config, opts, &Silent)
                .plan()
                .map_err(super::run::classify)?;
            let live: BTreeSet<String> = plan.items.iter().filter_map(|i| i.key.clone()).collect();
            let removed = store.gc(&live)?;
            for r in &removed {
                outln!("removed {}", r.display());
            }
            outln!("{} files removed, {} keys kept", removed.len(), live.len());
        }
        Command::Show { key } => {
            let matches: Vec<_> = store
                .list()?
                .into_iter()
                .filter(|e| e.key.starts_with(&key))
                .collect();
            if matches.is_empty() {
                anyhow::bail!("no artefact with key {key} in {}", store.root().display());
            }
            let keys: BTreeSet<&str> = matches.iter().map(|e| e.key.as_str()).collect();
            if keys.len() > 1 {
                anyhow::bail!("key prefix {key} is ambiguous ({} keys)", keys.len());
            }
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
    }
    Ok(())
}
