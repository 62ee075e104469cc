//! `jamming status`: per stage, what the plan finds cached, stale by code,
//! to run or pending; and every artefact in the store made by other source.
//! Without a pipeline.toml (none given, none in the working directory) it
//! reports the store alone.

use std::collections::BTreeMap;
use std::path::PathBuf;

use jamming::pipeline::{Options, Runner, Selection, Silent};
use jamming::store::{ProgramId, Store};

use super::Global;

const DEFAULT_CONFIG: &str = "pipeline.toml";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The campaign file (default `pipeline.toml`; when that does not
    /// exist, the store alone is reported).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Preset.
    #[arg(long)]
    pub preset: Option<String>,
    /// List every artefact that is stale by code (default: the first 20).
    #[arg(long)]
    pub all: bool,
    /// Each stage run of the plan with its reason (see `run --explain`).
    #[arg(long)]
    pub explain: bool,
    /// One JSON object instead of text: `plan` (null without a config) and
    /// `store`.
    #[arg(long)]
    pub json: bool,
}

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let store = Store::open(&global.store);
    let path = match &args.config {
        Some(p) => Some(p.clone()),
        None => {
            let p = PathBuf::from(DEFAULT_CONFIG);
            p.exists().then_some(p)
        }
    };
    let config = match &path {
        Some(p) => Some(super::common::load(p, args.preset.as_deref())?),
        None if args.preset.is_some() => anyhow::bail!(
            "--preset needs a campaign file: no {DEFAULT_CONFIG} here (give --config)"
        ),
        None => None,
    };
    let opts = Options {
        threads: 1,
        reports: super::common::reports_root(global),
    };
    let plan = match &config {
        Some(c) => Some(
            Runner::new(&store, c, opts, &Silent)
                .plan()
                .map_err(super::common::classify)?,
        ),
        None => None,
    };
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
    if args.json {
        let plan_v = match (&plan, &config) {
            (Some(p), Some(c)) => {
                let basis = Runner::new(
                    &store,
                    c,
                    Options {
                        threads: 1,
                        reports: super::common::reports_root(global),
                    },
                    &Silent,
                )
                .throughput_basis()
                .1;
                super::plan::plan_json(p, &Selection::default(), c, &store, &basis)
            }
            _ => serde_json::Value::Null,
        };
        let stages: serde_json::Map<String, serde_json::Value> = by_stage
            .iter()
            .map(|(s, (n, st))| {
                (
                    s.clone(),
                    serde_json::json!({"artefacts": n, "stale_by_code": st}),
                )
            })
            .collect();
        outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "plan": plan_v,
                "store": {
                    "root": store.root().display().to_string(),
                    "source_hash": me.source_hash,
                    "stages": stages,
                    "stale_by_code": stale,
                },
            }))?
        );
        return Ok(());
    }
    match (&config, &plan) {
        (Some(c), Some(p)) => {
            outln!("plan of {} (preset `{}`):", c.path.display(), c.preset);
            super::plan::print_plan(p);
            if args.explain {
                super::plan::print_explain(p);
            }
        }
        _ => outln!("no {DEFAULT_CONFIG} here (give --config for the plan): the store alone"),
    }
    outln!(
        "store {} (this program's source: {}):",
        store.root().display(),
        me.source_hash
    );
    if by_stage.is_empty() {
        outln!("  empty");
    }
    for (s, (n, st)) in &by_stage {
        outln!("  {s:<16} {n:>6} artefacts, {st:>6} stale by code");
    }
    let shown = if args.all { stale.len() } else { 20 };
    for s in stale.iter().take(shown) {
        outln!("  stale by code: {s}");
    }
    if stale.len() > shown {
        outln!(
            "  … and {} more stale by code (`jamming status --all` lists every one)",
            stale.len() - shown
        );
    }
    // Queued / running / done / failed per unit, when jobs were submitted.
    if let (Some(c), Some(p)) = (&config, &plan) {
        super::slurm::print_status(global, c, p)?;
    }
    Ok(())
}
