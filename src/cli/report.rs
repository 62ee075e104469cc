//! `jamming report`: regenerate `reports/` from the store, recomputing nothing.

use jamming::error::BadInput;
use jamming::pipeline::{Options, Runner, Silent, Status};
use jamming::report::verdict::Verdict;
use jamming::store::Store;

use super::Global;
use super::common::{classify, reports_dir, threads};

#[derive(Debug, clap::Args)]
#[command(mut_arg("config", |a| a.help("The campaign file whose outputs are reported")))]
pub struct Args {
    #[command(flatten)]
    pub campaign: super::common::CampaignArgs,
}

/// Why there is nothing to report (exit 2: the arguments name no data).
#[derive(Debug, thiserror::Error)]
enum NoData {
    #[error(
        "store {store} does not exist: nothing to report (give --store, or run `jamming run{flag}` first)"
    )]
    NoStore { store: String, flag: String },
    #[error(
        "store {store} holds no output of {campaign}: nothing to report (run `jamming run{flag}` first)"
    )]
    Empty {
        store: String,
        campaign: String,
        flag: String,
    },
}

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let config = args.campaign.load()?;
    let store = Store::open(&global.store);
    let flag = if args.campaign.preset.is_some() {
        format!(" --preset {}", config.preset)
    } else {
        String::new()
    };
    if store.require_existing().is_err() {
        return Err(anyhow::Error::new(BadInput::wrap(NoData::NoStore {
            store: store.root().display().to_string(),
            flag,
        })));
    }
    let reports = reports_dir(global, &config);
    let opts = Options {
        threads: threads(global),
        reports: reports.clone(),
    };
    let plan = Runner::new(&store, &config, opts, &Silent)
        .plan()
        .map_err(classify)?;
    if !plan
        .items
        .iter()
        .any(|i| matches!(i.status, Status::Cached | Status::Stale))
    {
        let campaign = if config.preset.is_empty() {
            format!("{}", config.path.display())
        } else {
            format!("preset `{}` of {}", config.preset, config.path.display())
        };
        return Err(anyhow::Error::new(BadInput::wrap(NoData::Empty {
            store: store.root().display().to_string(),
            campaign,
            flag,
        })));
    }
    let (written, verdicts) = jamming::report::write(&store, &plan, &config, &reports)?;
    outln!("report: {} files in {}", written, reports.display());
    print_verdicts(&verdicts);
    outln!("open {}", reports.join("index.html").display());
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
    jamming::report::plot::unicode_scripts(s)
}
