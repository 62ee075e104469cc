//! The Slurm side of `jamming run --executor slurm` and `jamming status`:
//! their options, the campaign's paths as jobs see them, and the printing
//! of a submission and of the units' states. `jamming exec`, which the jobs
//! run, is `exec.rs`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use jamming::pipeline::config::Config;
use jamming::pipeline::executor::Executor;
use jamming::pipeline::executor::slurm::{
    self, SlurmCli, SlurmConfig, SlurmExecutor, SubmitContext, Unit, UnitState,
};
use jamming::pipeline::{Plan, Runner};

use super::Global;
use super::common::bad;

/// `jamming run --executor slurm` options; each overrides `[slurm]` in
/// pipeline.toml.
#[derive(Debug, Clone, Default, clap::Args)]
#[command(next_help_heading = "Slurm (--executor slurm)")]
pub struct SlurmArgs {
    /// Partition (`sbatch --partition`).
    #[arg(long)]
    pub partition: Option<String>,
    /// Account to charge (`sbatch --account`).
    #[arg(long)]
    pub account: Option<String>,
    /// Time limit per job, Slurm format (`2:00:00`).
    #[arg(long)]
    pub time: Option<String>,
    /// CPUs per job; also the threads `jamming exec` uses.
    #[arg(long)]
    pub cpus_per_task: Option<u32>,
    /// Memory per node, Slurm format (`4G`).
    #[arg(long)]
    pub mem: Option<String>,
    /// Most chain tasks running at once (`--array=…%N`).
    #[arg(long)]
    pub array_throttle: Option<u32>,
    /// Extra sbatch flag, verbatim (repeatable): `--sbatch-flag=--qos=long`.
    #[arg(long = "sbatch-flag", allow_hyphen_values = true)]
    pub extra: Vec<String>,
    /// Seconds before the time limit at which a job checkpoints and requeues.
    #[arg(long)]
    pub signal_lead: Option<u32>,
    /// Chains per array task (bundle short chains).
    #[arg(long)]
    pub bundle: Option<usize>,
    /// The analysis job's time limit, Slurm format (default: the
    /// partition's; `--time` is the simulation jobs').
    #[arg(long)]
    pub analysis_time: Option<String>,
    /// The analysis job's CPUs (default: the partition's; `--cpus-per-task`
    /// is the simulation jobs').
    #[arg(long)]
    pub analysis_cpus_per_task: Option<u32>,
    /// After submitting, poll the queue until the campaign's jobs end, then
    /// report each unit (exit 1 if any failed).
    #[arg(long)]
    pub wait: bool,
    /// Give up waiting after this many seconds (the jobs keep running).
    #[arg(long, default_value_t = 3600)]
    pub wait_timeout: u64,
}

impl SlurmArgs {
    fn as_config(&self) -> SlurmConfig {
        SlurmConfig {
            partition: self.partition.clone(),
            account: self.account.clone(),
            time: self.time.clone(),
            cpus_per_task: self.cpus_per_task,
            mem: self.mem.clone(),
            array_throttle: self.array_throttle,
            extra: self.extra.clone(),
            signal_lead_s: self.signal_lead,
            bundle: self.bundle,
            analysis_time: self.analysis_time.clone(),
            analysis_cpus_per_task: self.analysis_cpus_per_task,
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("{path}: [slurm]: {reason}")]
struct SlurmTableError {
    path: String,
    reason: String,
}

/// `[slurm]` of the campaign file (checked at load), with the command line
/// over it.
pub(crate) fn settings(config: &Config, cli: &SlurmArgs) -> anyhow::Result<SlurmConfig> {
    let file = config.slurm.clone().unwrap_or_default();
    let merged = file.overridden_by(&cli.as_config());
    jamming::pipeline::config::slurm::validate_both(&merged).map_err(bad)?;
    if merged.bundle == Some(0) {
        return Err(bad(SlurmTableError {
            path: config.path.display().to_string(),
            reason: "bundle must be at least 1".into(),
        }));
    }
    Ok(merged)
}

/// The campaign's identity and the paths jobs use: absolute, so any node
/// and working directory resolve them alike.
pub(crate) struct Campaign {
    store: PathBuf,
    reports: PathBuf,
    config: PathBuf,
    /// The campaign file as the submitter named it, for the report.
    config_shown: PathBuf,
    config_hash: String,
    preset: String,
}

impl Campaign {
    pub(crate) fn of(global: &Global, config: &Config) -> anyhow::Result<Campaign> {
        let bytes = jamming::store::read_bytes(&config.path)?;
        Ok(Campaign {
            store: slurm::absolute(&global.store)?,
            reports: slurm::absolute(&super::common::reports_dir(global, config))?,
            config: slurm::absolute(&config.path)?,
            config_shown: config.path.clone(),
            config_hash: blake3::hash(&bytes).to_hex().to_string(),
            preset: config.preset.clone(),
        })
    }

    pub(crate) fn identity(&self) -> Vec<String> {
        vec![
            self.store.display().to_string(),
            self.config.display().to_string(),
            self.config_hash.clone(),
            self.preset.clone(),
        ]
    }

    fn exec_argv(&self, threads: u32) -> anyhow::Result<Vec<String>> {
        let exe = std::env::current_exe()?;
        let mut v = vec![
            exe.display().to_string(),
            "--store".into(),
            self.store.display().to_string(),
            "--reports".into(),
            self.reports.display().to_string(),
            "--threads".into(),
            threads.to_string(),
            "exec".into(),
            "--config".into(),
            self.config.display().to_string(),
            "--config-hash".into(),
            self.config_hash.clone(),
            "--config-shown".into(),
            self.config_shown.display().to_string(),
        ];
        if !self.preset.is_empty() {
            v.push("--preset".into());
            v.push(self.preset.clone());
        }
        Ok(v)
    }

    pub(crate) fn context(&self, settings: SlurmConfig) -> anyhow::Result<SubmitContext> {
        let threads = settings.cpus_per_task.unwrap_or(1);
        Ok(SubmitContext {
            store: self.store.clone(),
            exec_argv: self.exec_argv(threads)?,
            config: settings,
        })
    }
}

fn describe(state: &UnitState) -> String {
    match state {
        UnitState::Done => String::new(),
        UnitState::Queued { job, reason } => format!("job {job} {reason}"),
        UnitState::Running { job, node } => format!("job {job} on {node}"),
        UnitState::Failed {
            job,
            state,
            reason,
            log,
        } => {
            let started = if Path::new(log).exists() {
                ""
            } else {
                " (never started)"
            };
            format!("job {job} {state} ({reason}), log {log}{started}")
        }
        UnitState::Lost { job, log } => {
            format!("job {job} left the queue without its outputs; log {log}")
        }
        UnitState::NotSubmitted => String::new(),
    }
}

fn print_states(states: &[(Unit, UnitState)]) {
    for (u, st) in states {
        outln!("  {:<14} {:<44} {}", st.word(), u.target, describe(st));
    }
}

/// `jamming run --executor slurm`: submit (and with `--wait`, wait and
/// report).
pub fn run_slurm(
    global: &Global,
    cli: &SlurmArgs,
    config: &Config,
    runner: &Runner<'_>,
    plan: &Plan,
) -> anyhow::Result<()> {
    let settings = settings(config, cli)?;
    let campaign = Campaign::of(global, config)?;
    let ctx = campaign.context(settings)?;
    let log_dir = ctx.log_dir();
    let wait = cli.wait.then(|| Duration::from_secs(cli.wait_timeout));
    let executor = SlurmExecutor::new(ctx, campaign.identity(), wait);
    let out = executor.execute(runner, plan)?;
    let d = &out.report.decision;
    outln!("slurm: submitted {} jobs", out.report.submitted.len());
    for (id, name, tasks, targets) in &out.report.submitted {
        let what = if *tasks > 1 || name.starts_with("jm-sim") {
            format!("array of {tasks} tasks: {} chains", targets.len())
        } else {
            targets.join(", ")
        };
        outln!("  job {id} {name}: {what}");
    }
    if d.already_queued.len() <= 8 {
        for (t, job) in &d.already_queued {
            outln!("  already queued or running: {t} (job {job})");
        }
    } else {
        let mut jobs: Vec<&str> = d
            .already_queued
            .iter()
            .map(|(_, j)| j.split('_').next().unwrap_or(j))
            .collect();
        jobs.sort_unstable();
        jobs.dedup();
        outln!(
            "  already queued or running: {} units (jobs {})",
            d.already_queued.len(),
            jobs.join(", ")
        );
    }
    if let Some(j) = &d.extend_analysis {
        outln!("  queued analysis job {j} now also waits for the new chains");
    }
    outln!(
        "  done in the store: {} units; logs in {}",
        d.done.len(),
        log_dir.display()
    );
    if let Some(states) = &out.after_wait {
        outln!("slurm: the campaign's jobs have left the queue:");
        print_states(states);
        let bad: Vec<&str> = states
            .iter()
            .filter(|(_, s)| *s != UnitState::Done)
            .map(|(u, _)| u.target.as_str())
            .collect();
        if !bad.is_empty() {
            anyhow::bail!(
                "{} of {} units did not complete: {} (fix and rerun `jamming run --executor slurm`; done work is kept)",
                bad.len(),
                states.len(),
                bad.join(", ")
            );
        }
        let reports = super::common::reports_dir(global, config);
        outln!(
            "slurm: all {} units done; report in {} (open {})",
            states.len(),
            reports.display(),
            reports.join("index.html").display()
        );
    } else if out.report.submitted.is_empty() {
        outln!("slurm: nothing to submit");
    } else {
        outln!("slurm: see `jamming status` for progress");
    }
    Ok(())
}

/// The cluster section of `jamming status`, when the store has Slurm
/// submissions.
pub fn print_status(global: &Global, config: &Config, plan: &Plan) -> anyhow::Result<()> {
    if !slurm::has_submissions(&global.store) {
        return Ok(());
    }
    let campaign = Campaign::of(global, config)?;
    let ctx = campaign.context(SlurmConfig::default())?;
    let executor = SlurmExecutor::new(ctx, campaign.identity(), None);
    let work = executor.work(plan);
    match slurm::status(&work, &executor.ctx, &mut SlurmCli) {
        Ok(states) => {
            outln!("slurm (queue, store and submission records):");
            print_states(&states);
        }
        // Off the cluster (or with the controller down) the store's view
        // above is still right; say why the queue's is missing.
        Err(e) => {
            outln!("slurm: jobs were submitted from this store, but the queue cannot be read: {e}")
        }
    }
    Ok(())
}
