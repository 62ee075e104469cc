//! `jamming run`: plan, print the plan, run with progress bars, summarize.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::Context as _;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use jamming::error::BadInput;
use jamming::pipeline::config::Config;
use jamming::pipeline::executor::{Executor, Local};
use jamming::pipeline::{Observer, Options, PipelineError, Plan, Runner, Status};
use jamming::store::Store;

use super::Global;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The campaign file.
    #[arg(long, default_value = "pipeline.toml")]
    pub config: PathBuf,
    /// A preset defined in the file (`smoke`, `laptop`, `paper`); default `laptop`.
    #[arg(long)]
    pub preset: Option<String>,
    /// Where to run: this machine, or a Slurm cluster.
    #[arg(long, default_value = "local", value_parser = ["local", "slurm"])]
    pub executor: String,
    /// Print the plan and its cost, run nothing.
    #[arg(long)]
    pub dry_run: bool,
    #[command(flatten)]
    pub slurm: super::exec::SlurmArgs,
}

/// Threads: `--threads`, else all cores.
pub fn threads(global: &Global) -> usize {
    global
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get))
}

/// Loads a config, marking every failure as bad input (exit 2).
pub fn load(path: &std::path::Path, preset: Option<&str>) -> anyhow::Result<Config> {
    Config::load(path, preset).map_err(|e| anyhow::Error::new(BadInput::wrap(e)))
}

/// Marks CSV errors as bad input; everything else stays exit 1.
pub fn classify(e: PipelineError) -> anyhow::Error {
    match e {
        PipelineError::Csv(c) => anyhow::Error::new(BadInput::wrap(c)),
        other => anyhow::Error::new(other),
    }
}

/// Prints the plan: counts per stage and status, stale runs by name.
pub fn print_plan(plan: &Plan) {
    let counts = plan.counts();
    let mut stages: Vec<String> = Vec::new();
    for i in &plan.items {
        if !stages.contains(&i.stage) {
            stages.push(i.stage.clone());
        }
    }
    println!(
        "{:<16} {:>7} {:>7} {:>7} {:>8}",
        "stage", "cached", "stale", "to run", "pending"
    );
    for s in &stages {
        let c = |st: Status| counts.get(&(s.clone(), st)).copied().unwrap_or(0);
        println!(
            "{:<16} {:>7} {:>7} {:>7} {:>8}",
            s,
            c(Status::Cached),
            c(Status::Stale),
            c(Status::ToRun),
            c(Status::Pending)
        );
    }
    let stale: Vec<_> = plan
        .items
        .iter()
        .filter(|i| i.status == Status::Stale)
        .collect();
    if !stale.is_empty() {
        println!(
            "stale by code: {} cached outputs were made by other source; they are kept, not rerun \
             (bump the stage's version or delete them to recompute; `jamming status` lists them)",
            stale.len()
        );
        for i in stale.iter().take(3) {
            println!(
                "  e.g. {} {} {}",
                i.stage,
                i.label,
                i.key.as_deref().unwrap_or("")
            );
        }
    }
    let ps = plan.particle_steps_to_run();
    println!(
        "to simulate: {:.3e} particle-steps ≈ {:.3} core-hours at {:.2e} particle-steps/core-s",
        ps as f64,
        plan.core_hours_to_run(),
        plan.throughput
    );
}

struct Bars {
    multi: MultiProgress,
    overall: ProgressBar,
    sims: Mutex<BTreeMap<String, ProgressBar>>,
}

impl Observer for Bars {
    fn sim_started(&self, id: &str, label: &str, total: u64) {
        let pb = self.multi.add(ProgressBar::new(total));
        pb.set_style(
            ProgressStyle::with_template("  {msg:40} [{bar:30}] {percent:>3}% eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        pb.set_message(label.to_string());
        if let Ok(mut m) = self.sims.lock() {
            m.insert(id.to_string(), pb);
        }
    }
    fn sim_progress(&self, id: &str, step: u64) {
        if let Ok(m) = self.sims.lock()
            && let Some(pb) = m.get(id)
        {
            pb.set_position(step);
        }
    }
    fn sim_finished(&self, id: &str) {
        if let Ok(mut m) = self.sims.lock()
            && let Some(pb) = m.remove(id)
        {
            pb.finish_and_clear();
        }
    }
    fn stage_done(&self, stage: &str, label: &str, ran: bool) {
        self.overall.inc(1);
        if ran {
            self.overall.set_message(format!("{stage} {label}"));
        }
    }
}

pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let config = load(&args.config, args.preset.as_deref())?;
    let store = Store::open(&global.store);
    let opts = Options {
        threads: threads(global),
        reports: global.reports.clone(),
    };
    let silent = jamming::pipeline::Silent;
    let planner = Runner::new(&store, &config, opts.clone(), &silent);
    let plan = planner.plan().map_err(classify)?;
    println!(
        "plan: {} ({}preset `{}`), store {}",
        config.path.display(),
        if config.preset.is_empty() { "no " } else { "" },
        config.preset,
        store.root().display()
    );
    print_plan(&plan);
    if args.dry_run {
        println!("throughput: {}", planner.throughput_basis().1);
        return Ok(());
    }
    if args.executor == "slurm" {
        // Submits and returns (or waits with --wait); see cli/exec.rs.
        let runner = Runner::new(&store, &config, opts, &silent);
        return super::exec::run_slurm(global, &args.slurm, &config, &runner, &plan);
    }
    let executor: Box<dyn Executor> = match args.executor.as_str() {
        "local" => Box::new(Local),
        other => anyhow::bail!("executor `{other}` is not available in this build"),
    };
    let multi = MultiProgress::new();
    let overall = multi.add(ProgressBar::new(plan.items.len() as u64));
    overall.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} stage runs  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    overall.set_prefix("overall");
    let bars = Bars {
        multi,
        overall,
        sims: Mutex::new(BTreeMap::new()),
    };
    let runner = Runner::new(&store, &config, opts, &bars);
    let summary = executor
        .execute(&runner, &plan)
        .map_err(classify)
        .with_context(|| format!("jamming run ({} executor)", executor.name()))?;
    bars.overall.finish_and_clear();
    // The plan again, now that everything is in the store: the report
    // reads the finished outputs through it.
    let done = Runner::new(&store, &config, runner.opts.clone(), &silent)
        .plan()
        .map_err(classify)?;
    let (files, verdicts) = super::report::write(&store, &done, &config, &global.reports)?;
    println!("report: {files} files in {}", global.reports.display());
    println!(
        "done: ran {}, reused {}, wall time {:.2} s; tables in {}",
        summary.ran,
        summary.reused,
        summary.wall_s,
        global.reports.join("tables").display()
    );
    super::report::print_verdicts(&verdicts);
    println!("open {}", global.reports.join("index.html").display());
    Ok(())
}
