//! `jamming store ls|verify|gc|show`.

use std::collections::BTreeSet;
use std::path::PathBuf;

use jamming::pipeline::{Options, Runner, Silent};
use jamming::store::Store;

use super::Global;

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// List artefacts: stage, key, bytes, file.
    Ls {
        /// Also each file's content hash and its run's output hash, after
        /// the key (`stage key content_hash output_hash bytes file`): what
        /// must agree between two stores of one campaign.
        #[arg(long)]
        hashes: bool,
    },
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
        Command::Ls { hashes } => {
            for e in store.list()? {
                let h = if hashes {
                    let p = jamming::store::parquet::read_provenance(&e.path)
                        .map_err(jamming::store::StoreError::from)?;
                    format!("  {} {}", p.content_hash, p.output_hash)
                } else {
                    String::new()
                };
                println!(
                    "{:<10} {}{h}  {:>10}  {}",
                    e.stage,
                    e.key,
                    e.bytes,
                    e.path.display()
                );
            }
        }
        Command::Verify => {
            let rep = store.verify()?;
            for p in &rep.problems {
                println!("BAD {p}");
            }
            for l in &rep.leftovers {
                println!(
                    "leftover temp file (harmless; `jamming store gc` removes it): {}",
                    l.display()
                );
            }
            println!("{} files verified, {} problems", rep.ok, rep.problems.len());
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
                println!("removed {}", r.display());
            }
            println!("{} files removed, {} keys kept", removed.len(), live.len());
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
                println!(
                    "{}:\n{}",
                    e.path.display(),
                    jamming::store::csv::show_parquet(&e.path)?
                );
            }
            let e = &matches[0];
            let prov = store.provenance(&e.stage, &e.key)?;
            println!("{}", serde_json::to_string_pretty(&prov)?);
        }
    }
    Ok(())
}
