//! `jamming report`: regenerate `reports/` from the store, recomputing nothing.

use std::path::PathBuf;

use jamming::pipeline::{Options, Runner, Silent};
use jamming::report::verdict::Verdict;
use jamming::store::Store;

use super::Global;
use super::common::{classify, load, threads};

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
    let (written, verdicts) = jamming::report::write(&store, &plan, &config, &global.reports)?;
    outln!("report: {} files in {}", written, global.reports.display());
    print_verdicts(&verdicts);
    outln!("open {}", global.reports.join("index.html").display());
    Ok(())
}

/// The banner's verdicts, one line each, as the report shows them.
pub fn print_verdicts(verdicts: &[Verdict]) {
    outln!("verdicts:");
    for v in verdicts {
        outln!("  {}: {}", plain_math(&v.analysis), plain_math(&v.text));
    }
}

/// The report's `_{…}`/`^{…}` markup as Unicode scripts for a terminal
/// (`γ̇_{max}` → `γ̇ₘₐₓ`, or `γ̇_max` where a letter has none).
fn plain_math(s: &str) -> String {
    jamming::report::figure::unicode_scripts(s)
}
