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

/// Where `jamming run` runs the campaign.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExecutorKind {
    /// This machine: chains in parallel on the thread pool.
    Local,
    /// A Slurm cluster: chains as job arrays, the analysis as a dependent job.
    Slurm,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The campaign file.
    #[arg(long, default_value = "pipeline.toml")]
    pub config: PathBuf,
    /// A preset defined in the file (`smoke`, `laptop`, `paper`); default
    /// `laptop`. `jamming presets` lists them.
    #[arg(long)]
    pub preset: Option<String>,
    /// Where to run: this machine, or a Slurm cluster.
    #[arg(long, value_enum, default_value_t = ExecutorKind::Local)]
    pub executor: ExecutorKind,
    /// Print the plan and its cost, run nothing (with `--executor slurm`:
    /// the jobs, their sizes, wall times and the critical path).
    #[arg(long)]
    pub dry_run: bool,
    /// List every stage run that is not cached with its reason (new,
    /// changed setting, upstream changed, stale by code), and after the run
    /// what ran and what was reused after an identical recomputation.
    #[arg(long, conflicts_with = "quiet")]
    pub explain: bool,
    /// The dry run's plan as one JSON object on stdout.
    #[arg(long, requires = "dry_run", conflicts_with = "quiet")]
    pub json: bool,
    /// No plan, no progress bars, no summary: errors only (exit status
    /// tells the rest).
    #[arg(long, short)]
    pub quiet: bool,
    /// With `--executor slurm --dry-run`: print the sbatch scripts.
    #[arg(long, requires = "dry_run")]
    pub show_scripts: bool,
    /// With --dry-run: also the predicted point and Table I errors (`jamming forecast`).
    #[arg(long, requires = "dry_run")]
    pub forecast: bool,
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
    outln!(
        "{:<16} {:>7} {:>7} {:>7} {:>8}",
        "stage",
        "cached",
        "stale",
        "to run",
        "pending"
    );
    for s in &stages {
        let c = |st: Status| counts.get(&(s.clone(), st)).copied().unwrap_or(0);
        outln!(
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
        outln!(
            "stale by code: {} cached outputs were made by other source; they are kept, not rerun \
             (bump the stage's version or delete them to recompute; `jamming status` lists them)",
            stale.len()
        );
        for i in stale.iter().take(3) {
            outln!(
                "  e.g. {} {} {}",
                i.stage,
                i.label,
                i.key.as_deref().unwrap_or("")
            );
        }
    }
    let ps = plan.particle_steps_to_run();
    outln!(
        "to simulate: {:.3e} particle-steps ≈ {:.3} core-hours at {:.2e} particle-steps/core-s",
        ps as f64,
        plan.core_hours_to_run(),
        plan.throughput
    );
}

/// `--explain`: every stage run that is not cached, with its reason;
/// cached runs as one count.
pub fn print_explain(plan: &Plan) {
    let cached = plan
        .items
        .iter()
        .filter(|i| i.status == Status::Cached)
        .count();
    outln!("explain: {cached} cached stage runs reused; the others:");
    for i in plan.items.iter().filter(|i| i.status != Status::Cached) {
        let label = if i.label.is_empty() { "-" } else { &i.label };
        outln!(
            "  {:<8} {:<16} {:<44} {}",
            i.status.name(),
            i.stage,
            label,
            i.reason
        );
    }
}

/// One stage run of the plan as JSON.
fn item_json(i: &jamming::pipeline::PlanItem) -> serde_json::Value {
    serde_json::json!({
        "unit": i.unit,
        "stage": i.stage,
        "label": i.label,
        "key": i.key,
        "status": i.status.name(),
        "reason": i.reason.word(),
        "why": i.reason.to_string(),
        "detail": i.reason,
        "particle_steps": i.particle_steps,
    })
}

/// The plan as one JSON object: what `--dry-run --json` and `status --json`
/// print.
pub fn plan_json(plan: &Plan, config: &Config, store: &Store, basis: &str) -> serde_json::Value {
    let mut counts = serde_json::Map::new();
    for ((stage, status), n) in plan.counts() {
        let e = counts.entry(stage).or_insert_with(
            || serde_json::json!({"cached": 0, "stale": 0, "to_run": 0, "pending": 0}),
        );
        e[status.name().replace(' ', "_")] = serde_json::json!(n);
    }
    serde_json::json!({
        "config": config.path.display().to_string(),
        "preset": config.preset,
        "store": store.root().display().to_string(),
        "counts": counts,
        "particle_steps_to_run": plan.particle_steps_to_run(),
        "core_hours_to_run": plan.core_hours_to_run(),
        "particle_steps_per_core_second": plan.throughput,
        "throughput_basis": basis,
        "items": plan.items.iter().map(item_json).collect::<Vec<_>>(),
    })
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
    fn warning(&self, message: &str) {
        self.multi.suspend(|| eprintln!("warning: {message}"));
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
    if args.json && args.executor == ExecutorKind::Local {
        let basis = planner.throughput_basis().1;
        outln!(
            "{}",
            serde_json::to_string_pretty(&plan_json(&plan, &config, &store, &basis))?
        );
        return Ok(());
    }
    if !args.quiet && !args.json {
        outln!(
            "plan: {} ({}preset `{}`), store {}",
            config.path.display(),
            if config.preset.is_empty() { "no " } else { "" },
            config.preset,
            store.root().display()
        );
        print_plan(&plan);
        if args.explain {
            print_explain(&plan);
        }
    }
    if args.dry_run {
        if args.executor == ExecutorKind::Slurm {
            return super::slurm_dry::run(global, &args, &config, &planner, &plan);
        }
        outln!("throughput: {}", planner.throughput_basis().1);
        if args.forecast {
            super::forecast::dry_run(global, &config, plan.throughput)?;
        }
        return Ok(());
    }
    if args.executor == ExecutorKind::Slurm {
        // Submits and returns (or waits with --wait); see cli/exec.rs.
        let runner = Runner::new(&store, &config, opts, &silent).explaining(&plan);
        return super::exec::run_slurm(global, &args.slurm, &config, &runner, &plan);
    }
    let executor: Box<dyn Executor> = Box::new(Local);
    let log_start = store.read_log().map(|l| l.len()).unwrap_or(0);
    let multi = if args.quiet {
        MultiProgress::with_draw_target(indicatif::ProgressDrawTarget::hidden())
    } else {
        MultiProgress::new()
    };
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
    let runner = Runner::new(&store, &config, opts, &bars).explaining(&plan);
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
    if args.quiet {
        return Ok(());
    }
    if args.explain {
        print_ran(&store, log_start)?;
    }
    outln!("report: {files} files in {}", global.reports.display());
    outln!(
        "done: ran {}, reused {}, wall time {:.2} s; tables in {}",
        summary.ran,
        summary.reused,
        summary.wall_s,
        global.reports.join("tables").display()
    );
    super::report::print_verdicts(&verdicts);
    outln!("open {}", global.reports.join("index.html").display());
    Ok(())
}

/// After a run with `--explain`: what this process ran, and what it reused
/// although the plan expected to run it (a recomputed input came out
/// identical), from the run log it wrote.
fn print_ran(store: &Store, from: usize) -> anyhow::Result<()> {
    let me = std::process::id();
    let events: Vec<_> = store
        .read_log()?
        .into_iter()
        .skip(from)
        .filter(|e| e.pid == me)
        .collect();
    let ran: Vec<_> = events.iter().filter(|e| e.event == "ran").collect();
    let identical_text = jamming::pipeline::Reason::ReusedIdentical.to_string();
    let identical: Vec<_> = events
        .iter()
        .filter(|e| e.event == "reused" && e.reason == identical_text)
        .collect();
    outln!(
        "ran {} stage runs; {} skipped after an identical recomputation:",
        ran.len(),
        identical.len()
    );
    for e in ran.iter().chain(identical.iter()) {
        let label = if e.label.is_empty() { "-" } else { &e.label };
        outln!(
            "  {:<8} {:<16} {:<44} {}",
            e.event,
            e.stage,
            label,
            e.reason
        );
    }
    Ok(())
}
