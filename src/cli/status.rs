//! `jamming status`: per stage, what the plan finds cached, stale by code,
//! to run or pending; and every artefact in the store made by other source.

use std::collections::BTreeMap;
use std::path::PathBuf;

use jamming::pipeline::{Options, Runner, Silent};
use jamming::store::{ProgramId, Store};

use super::Global;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The campaign file.
    #[arg(long, default_value = "pipeline.toml")]
    pub config: PathBuf,
    /// Preset.
    #[arg(long)]
    pub preset: Option<String>,
    /// List every artefact that is stale by code (default: the first 20).
    #[arg(long)]
    pub all: bool,
}

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let config = super::run::load(&args.config, args.preset.as_deref())?;
    let store = Store::open(&global.store);
    let opts = Options {
        threads: 1,
        reports: global.reports.clone(),
    };
    let plan = Runner::new(&store, &config, opts, &Silent)
        .plan()
        .map_err(super::run::classify)?;
    println!(
        "plan of {} (preset `{}`):",
        config.path.display(),
        config.preset
    );
    super::run::print_plan(&plan);
    let me = ProgramId::current();
    let mut by_stage: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let mut stale = Vec::new();
    for e in store.list()? {
        if e.path != store.primary_path(&e.stage, &e.key) {
            continue;
        }
        let entry = by_stage.entry(e.stage.clone()).or_default();
        entry.0 += 1;
        match store.provenance(&e.stage, &e.key) {
            Ok(p) if p.source_hash != jamming::pipeline::source::stage_hash(&e.stage) => {
                entry.1 += 1;
                stale.push(format!(
                    "{}/{} (source {}, program {})",
                    e.stage, e.key, p.source_hash, p.program_version
                ));
            }
            Ok(_) => {}
            Err(err) => stale.push(format!("{}/{}: unreadable: {err}", e.stage, e.key)),
        }
    }
    println!(
        "store {} (this program's source: {}):",
        store.root().display(),
        me.source_hash
    );
    for (s, (n, st)) in &by_stage {
        println!("  {s:<16} {n:>6} artefacts, {st:>6} stale by code");
    }
    let shown = if args.all { stale.len() } else { 20 };
    for s in stale.iter().take(shown) {
        println!("  stale by code: {s}");
    }
    if stale.len() > shown {
        println!(
            "  … and {} more stale by code (`jamming status --all` lists every one)",
            stale.len() - shown
        );
    }
    // Queued / running / done / failed per unit, when jobs were submitted.
    super::exec::print_status(global, &config, &plan)?;
    Ok(())
}
