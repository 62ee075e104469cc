//! `jamming report`: regenerate `reports/` from the store, recomputing nothing.

use std::path::PathBuf;

use jamming::pipeline::{Options, Runner, Silent};
use jamming::store::Store;

use super::Global;
use super::run::{classify, load, threads};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The campaign file whose outputs are reported.
    #[arg(long, default_value = "pipeline.toml")]
    pub config: PathBuf,
    /// A preset defined in the file (`smoke`, `laptop`, `paper`); default `laptop`.
    #[arg(long)]
    pub preset: Option<String>,
}

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let config = load(&args.config, args.preset.as_deref())?;
    let store = Store::open(&global.store);
    let opts = Options {
        threads: threads(global),
        reports: global.reports.clone(),
    };
    let plan = Runner::new(&store, &config, opts, &Silent)
        .plan()
        .map_err(classify)?;
    let written = write(&store, &plan, &config, &global.reports)?;
    outln!("report: {} files in {}", written, global.reports.display());
    outln!("open {}", global.reports.join("index.html").display());
    Ok(())
}

/// Reads the campaign's finished outputs and writes every report file;
/// `jamming run` calls this after its last stage. Returns the file count.
pub fn write(
    store: &Store,
    plan: &jamming::pipeline::Plan,
    config: &jamming::pipeline::config::Config,
    reports: &std::path::Path,
) -> anyhow::Result<usize> {
    let input = jamming::report::load::from_store(store, plan, config)?;
    Ok(jamming::report::write_all(&input, reports)?.len())
}
