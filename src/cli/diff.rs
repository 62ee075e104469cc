//! `jamming diff A B`: two campaigns side by side — two presets of one
//! file, or of two files (`--config-b`), from one store or two
//! (`--store-b`): what differs in their settings, Table I with each
//! difference in combined errors, and the audit's verdicts.

use std::collections::BTreeMap;
use std::path::PathBuf;

use jamming::pipeline::{Options, Runner, Silent};
use jamming::report::diff::{Side, diff, flatten};
use jamming::report::input::ReportInput;
use jamming::report::load::from_store;
use jamming::store::Store;
use jamming::store::key::params_json;

use super::Global;
use super::common::{bad, classify, load, reports_dir, threads};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The first campaign: a preset of `--config` (`default` for the
    /// file's default campaign).
    pub a: String,
    /// The second campaign: a preset of `--config-b` (else `--config`).
    pub b: String,
    /// The campaign file of A (and of B unless `--config-b`).
    #[arg(long, default_value = "pipeline.toml")]
    pub config: PathBuf,
    /// B's campaign file.
    #[arg(long, value_name = "FILE")]
    pub config_b: Option<PathBuf>,
    /// B's store (else `--store`).
    #[arg(long, value_name = "DIR")]
    pub store_b: Option<PathBuf>,
}

/// What the report would read for `preset` of `config` from `store`, and
/// every planned stage's settings flattened (each distinct stage once).
fn side(
    global: &Global,
    config: &std::path::Path,
    preset: &str,
    store: &std::path::Path,
) -> anyhow::Result<(ReportInput, BTreeMap<String, String>)> {
    let preset = (preset != "default").then_some(preset);
    let config = load(config, preset)?;
    let store = Store::open(store);
    store.require_existing().map_err(bad)?;
    let opts = Options {
        threads: threads(global),
        reports: reports_dir(global, &config),
    };
    let plan = Runner::new(&store, &config, opts, &Silent)
        .plan()
        .map_err(classify)?;
    let mut settings = BTreeMap::new();
    let mut seen = std::collections::BTreeSet::new();
    for item in &plan.items {
        // Per-run stages differ by state point, not by setting: their
        // settings are the campaign section's.
        if matches!(item.stage.as_str(), "simulate" | "trim") || !seen.insert(item.stage.clone()) {
            continue;
        }
        flatten(&item.stage, &params_json(&item.params)?, &mut settings);
    }
    Ok((from_store(&store, &plan, &config)?, settings))
}

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let config_b = args.config_b.clone().unwrap_or_else(|| args.config.clone());
    let store_b = args.store_b.clone().unwrap_or_else(|| global.store.clone());
    let (a, sa) = side(global, &args.config, &args.a, &global.store)?;
    let (b, sb) = side(global, &config_b, &args.b, &store_b)?;
    let name = |preset: &str, config: &std::path::Path, store: &std::path::Path| {
        format!("{preset} ({}, {})", config.display(), store.display())
    };
    let (na, nb) = (
        name(&args.a, &args.config, &global.store),
        name(&args.b, &config_b, &store_b),
    );
    outln!("# diff: A = {na}, B = {nb}\n");
    outln!(
        "{}",
        diff(
            &Side {
                name: "A",
                input: &a,
                settings: &sa
            },
            &Side {
                name: "B",
                input: &b,
                settings: &sb
            }
        )
        .trim_end()
    );
    Ok(())
}
