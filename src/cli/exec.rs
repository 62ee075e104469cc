//! `jamming exec` (hidden): runs units of a campaign on a cluster node, as
//! the Slurm executor's batch scripts call it. The submitting side of
//! `jamming run --executor slurm` is in `slurm.rs`.

use jamming::pipeline::executor::slurm;
use jamming::pipeline::{Options, PipelineError, Runner, Silent, Unit};
use jamming::store::Store;

use super::Global;
use super::common::{bad, classify, threads};

/// Set to a target prefix (e.g. `chain`), it makes `jamming exec` fail on
/// matching targets before doing any work: the CI's injected job failure.
pub const FAIL_ENV: &str = "JAMMING_EXEC_FAIL";

#[derive(Debug, clap::Args)]
#[command(mut_arg("config", |a| a.help("The campaign file (as the submitter saw it, on the shared filesystem)")))]
#[command(mut_arg("preset", |a| a.help("Preset")))]
pub struct Args {
    #[command(flatten)]
    pub campaign: super::common::CampaignArgs,
    /// blake3 of the campaign file at submission: a job refuses to run a
    /// file that changed since, instead of computing something else.
    #[arg(long)]
    pub config_hash: Option<String>,
    /// The campaign file as the submitter named it: what the report of the
    /// analysis unit calls it, as a local run's does.
    #[arg(long, hide = true)]
    pub config_shown: Option<std::path::PathBuf>,
    /// Unit to run: a chain id, `import` or `analysis` (repeatable; run in order).
    #[arg(long = "target", required = true)]
    pub targets: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
enum ExecError {
    #[error(
        "{path} changed since submission (hash {now}, submitted {then}); resubmit with `jamming run --executor slurm`"
    )]
    ConfigChanged {
        path: String,
        now: String,
        then: String,
    },
    #[error("injected failure: {var}={prefix} matches target `{target}`")]
    Injected {
        var: &'static str,
        prefix: String,
        target: String,
    },
}

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    // Slurm's `--signal=B:USR1@lead`, passed on by the batch script: the
    // running simulation checkpoints and this process exits EXIT_REQUEUE.
    // Registered first, so that a signal during start-up (config loading,
    // store checks) is caught rather than killing the process.
    signal_hook::flag::register(
        signal_hook::consts::SIGUSR1,
        jamming::pipeline::interrupt::stop_flag(),
    )?;
    if let Ok(prefix) = std::env::var(FAIL_ENV)
        && !prefix.is_empty()
        && let Some(t) = args.targets.iter().find(|t| t.starts_with(&prefix))
    {
        return Err(ExecError::Injected {
            var: FAIL_ENV,
            prefix,
            target: t.clone(),
        }
        .into());
    }
    let mut config = args.campaign.load()?;
    if let Some(then) = &args.config_hash {
        let now = blake3::hash(&jamming::store::read_bytes(&config.path)?)
            .to_hex()
            .to_string();
        if &now != then {
            return Err(bad(ExecError::ConfigChanged {
                path: config.path.display().to_string(),
                now,
                then: then.clone(),
            }));
        }
    }
    if let Some(shown) = &args.config_shown {
        // Loaded and checked from the absolute path; named as the user did.
        config.path.clone_from(shown);
    }
    let store = Store::open(&global.store);
    let opts = Options {
        threads: threads(global),
        reports: super::common::reports_dir(global, &config),
    };
    for t in &args.targets {
        match jamming::pipeline::execute_key(&store, &config, t, opts.clone()) {
            Ok(s) => outln!(
                "exec {t}: ran {}, reused {}, {:.2} s",
                s.ran,
                s.reused,
                s.wall_s
            ),
            Err(e @ PipelineError::Interrupted { .. }) => {
                eprintln!("exec {t}: {e}");
                std::process::exit(slurm::EXIT_REQUEUE);
            }
            Err(e) => return Err(classify(e)),
        }
        if t == Unit::Analysis.name() || t == Unit::Import.name() {
            // The analysis is the last unit: the report it ends with is the
            // one a local run writes (figures, report.md, index.html), so a
            // cluster campaign needs no `jamming report` afterwards.
            let plan = Runner::new(&store, &config, opts.clone(), &Silent)
                .plan()
                .map_err(classify)?;
            let (files, _) = jamming::report::write(&store, &plan, &config, &opts.reports)?;
            outln!(
                "exec {t}: report: {files} files in {}",
                opts.reports.display()
            );
        }
        if jamming::pipeline::interrupt::stop_requested() {
            // The signal came between simulations: stop before the next.
            eprintln!("exec: stop requested after {t}; the rest runs when the job is requeued");
            std::process::exit(slurm::EXIT_REQUEUE);
        }
    }
    Ok(())
}
