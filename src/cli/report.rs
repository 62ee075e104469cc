//! `jamming report`: regenerate `reports/` from the store, recomputing nothing.

use std::path::PathBuf;

use jamming::pipeline::{Options, Runner, Silent};
use jamming::report::verdict::Verdict;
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
    let (written, verdicts) = write(&store, &plan, &config, &global.reports)?;
    outln!("report: {} files in {}", written, global.reports.display());
    print_verdicts(&verdicts);
    outln!("open {}", global.reports.join("index.html").display());
    Ok(())
}

/// Reads the campaign's finished outputs and writes every report file;
/// `jamming run` calls this after its last stage. Returns the file count
/// and the report banner's verdicts, for the terminal.
pub fn write(
    store: &Store,
    plan: &jamming::pipeline::Plan,
    config: &jamming::pipeline::config::Config,
    reports: &std::path::Path,
) -> anyhow::Result<(usize, Vec<Verdict>)> {
    let input = jamming::report::load::from_store(store, plan, config)?;
    let verdicts = jamming::report::verdict::verdicts(&input);
    Ok((jamming::report::write_all(&input, reports)?.len(), verdicts))
}

/// The banner's verdicts, one line each, as the report shows them.
pub fn print_verdicts(verdicts: &[Verdict]) {
    outln!("verdicts:");
    for v in verdicts {
        outln!("  {}: {}", v.analysis, plain_math(&v.text));
    }
}

/// The report's `_{…}`/`^{…}` markup removed for a terminal.
fn plain_math(s: &str) -> String {
    jamming::report::figure::plain(s)
}
