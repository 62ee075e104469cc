//! `jamming run`: plan, print the plan, run with progress bars, summarize.

use std::collections::BTreeMap;
use std::sync::Mutex;

use anyhow::Context as _;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use jamming::pipeline::executor::{Executor, Local};
use jamming::pipeline::{Observer, Options, PipelineError, Plan, Runner, Selection, Status};
use jamming::store::Store;

use super::Global;
use super::common::{classify, reports_dir, threads};
use super::plan::{plan_json, print_explain, print_plan};

/// Where `jamming run` runs the campaign.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExecutorKind {
    /// This machine: chains in parallel on the thread pool.
    Local,
    /// A Slurm cluster: chains as job arrays, the analysis as a dependent job.
    Slurm,
}

#[derive(Debug, clap::Args)]
#[command(mut_arg("preset", |a| a.help("A preset defined in the file (`smoke`, `laptop`, `paper`); default `laptop`. `jamming presets` lists them")))]
pub struct Args {
    #[command(flatten)]
    pub campaign: super::common::CampaignArgs,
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
    /// Seconds between progress lines when stderr is not a terminal
    /// (piped, under nohup or a batch system); 0: a line at every update.
    #[arg(long, default_value_t = 30.0, value_name = "SECONDS")]
    pub progress_every: f64,
    /// Run only this stage (a name `jamming status` lists): its runs whose
    /// inputs are stored; the others are listed, not run. A chain's
    /// simulations follow each other (each one's input is the run before).
    #[arg(long, value_name = "STAGE", conflicts_with = "until")]
    pub only: Option<String>,
    /// Run this stage and everything upstream of it, nothing downstream.
    #[arg(long, value_name = "STAGE")]
    pub until: Option<String>,
    /// Run only this chain's simulate and trim runs (`chain/N=64/phi=0.84/seed=1`
    /// as the plan's units are named, or `N=64 phi=0.84 seed=1`; a field
    /// left out matches every chain); repeatable. Downstream stages run
    /// only when `--only`/`--until` names them.
    #[arg(long, value_name = "LABEL")]
    pub chain: Vec<String>,
    /// A failing unit (a chain, an analysis stage) does not stop the
    /// units that do not depend on it; the run exits 1 at the end and
    /// lists the failures.
    #[arg(long)]
    pub keep_going: bool,
    /// Run without asking, however long the estimate (a local run of more
    /// than 10 core-hours asks first when stdin is a terminal; it never
    /// asks when stdin is not one).
    #[arg(long, short = 'y')]
    pub yes: bool,
    #[command(flatten)]
    pub slurm: super::slurm::SlurmArgs,
}

/// A local run estimated above this asks before it starts (on a terminal).
const CONFIRM_CORE_HOURS: f64 = 10.0;

/// The answer to the confirmation was not yes.
#[derive(Debug, thiserror::Error)]
#[error(
    "not started (answered no); `--yes` runs without asking, `--dry-run` prices without running"
)]
struct Declined;

/// `--only`, `--until` or `--chain` with `--executor slurm`.
#[derive(Debug, thiserror::Error)]
#[error(
    "--only, --until and --chain select stage runs on this machine; with --executor slurm submit the whole campaign (each job runs what is missing)"
)]
struct SelectOnSlurm;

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

/// One simulation as the progress lines follow it.
struct SimLine {
    label: String,
    particle_steps: f64,
    total: u64,
    first: Option<u64>,
    step: u64,
}

/// Progress for a reader that is not a terminal (a pipe, a log file under
/// nohup or a batch system): a line to stderr every `every`, counting
/// particle-steps (what the time goes into; most stage runs are instant)
/// with an ETA from this process's own rate, and a line for each
/// simulation resumed from a checkpoint.
struct Lines {
    every: std::time::Duration,
    total: f64,
    sims_planned: usize,
    by_label: BTreeMap<String, u64>,
    start: std::time::Instant,
    state: Mutex<LinesState>,
}

struct LinesState {
    running: BTreeMap<String, SimLine>,
    done: f64,
    done_here: f64,
    finished: usize,
    last: Option<std::time::Instant>,
}

impl Lines {
    fn new(plan: &jamming::pipeline::Plan, every: f64) -> Lines {
        let todo = |i: &&jamming::pipeline::PlanItem| {
            matches!(i.status, Status::ToRun | Status::Pending) && i.stage == "simulate"
        };
        Lines {
            every: std::time::Duration::from_secs_f64(every.max(0.0)),
            total: plan.particle_steps_to_run() as f64,
            sims_planned: plan.items.iter().filter(todo).count(),
            by_label: plan
                .items
                .iter()
                .filter(todo)
                .map(|i| (i.label.clone(), i.particle_steps))
                .collect(),
            start: std::time::Instant::now(),
            state: Mutex::new(LinesState {
                running: BTreeMap::new(),
                done: 0.0,
                done_here: 0.0,
                finished: 0,
                last: None,
            }),
        }
    }

    /// The line, if one is due (`force`: whatever the clock says).
    fn line(&self, s: &mut LinesState, force: bool) -> Option<String> {
        let now = std::time::Instant::now();
        if !force && s.last.is_some_and(|t| now.duration_since(t) < self.every) {
            return None;
        }
        s.last = Some(now);
        let (mut done, mut here) = (s.done, s.done_here);
        for r in s.running.values() {
            let f = |k: u64| r.particle_steps * k as f64 / r.total.max(1) as f64;
            done += f(r.step);
            here += f(r.step) - f(r.first.unwrap_or(r.step));
        }
        let elapsed = self.start.elapsed().as_secs_f64();
        // Nothing left: no estimate to make (the rate may be unknown when
        // every run was resumed from its end).
        let eta = if s.finished == self.sims_planned {
            "0:00:00 (all done)".to_string()
        } else if here > 0.0 && self.total > done {
            hms((self.total - done) * elapsed / here)
        } else {
            "unknown".to_string()
        };
        Some(format!(
            "progress: {:.3e} of {:.3e} particle-steps ({:.1} %), {} of {} simulations done, {} running; elapsed {}, ETA {eta}",
            done,
            self.total,
            if self.total > 0.0 {
                100.0 * done / self.total
            } else {
                100.0
            },
            s.finished,
            self.sims_planned,
            s.running.len(),
            hms(elapsed)
        ))
    }
}

/// Seconds as h:mm:ss.
fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

impl Observer for Lines {
    fn sim_started(&self, id: &str, label: &str, total: u64) {
        if let Ok(mut s) = self.state.lock() {
            let particle_steps = self.by_label.get(label).copied().unwrap_or(0) as f64;
            s.running.insert(
                id.to_string(),
                SimLine {
                    label: label.to_string(),
                    particle_steps,
                    total,
                    first: None,
                    step: 0,
                },
            );
        }
    }
    fn sim_progress(&self, id: &str, step: u64) {
        let Ok(mut s) = self.state.lock() else {
            return;
        };
        if let Some(r) = s.running.get_mut(id) {
            r.step = step;
            if r.first.is_none() {
                r.first = Some(step);
                if step > 0 {
                    eprintln!(
                        "resumed {} from its checkpoint at step {step} of {}",
                        r.label, r.total
                    );
                }
            }
        }
        if let Some(l) = self.line(&mut s, false) {
            eprintln!("{l}");
        }
    }
    fn sim_finished(&self, id: &str) {
        let Ok(mut s) = self.state.lock() else {
            return;
        };
        if let Some(r) = s.running.remove(id) {
            let first = r.first.unwrap_or(0) as f64 / r.total.max(1) as f64;
            s.done += r.particle_steps;
            s.done_here += r.particle_steps * (1.0 - first);
            s.finished += 1;
        }
        let last = s.finished == self.sims_planned;
        if let Some(l) = self.line(&mut s, last) {
            eprintln!("{l}");
        }
    }
    fn warning(&self, message: &str) {
        eprintln!("warning: {message}");
    }
}

/// `jamming run` in one of its five modes: the plan as JSON, a Slurm or a
/// local dry run, a Slurm submission, or the run on this machine.
pub fn run(global: &Global, args: Args) -> anyhow::Result<()> {
    let config = args.campaign.load()?;
    let store = Store::open(&global.store);
    let reports = reports_dir(global, &config);
    let opts = Options {
        threads: threads(global),
        reports: reports.clone(),
    };
    let select = Selection::new(
        &config,
        args.only.as_deref(),
        args.until.as_deref(),
        &args.chain,
        args.keep_going,
    )
    .map_err(super::common::bad)?;
    if !select.is_everything() && args.executor == ExecutorKind::Slurm {
        return Err(super::common::bad(SelectOnSlurm));
    }
    let silent = jamming::pipeline::Silent;
    let planner = Runner::new(&store, &config, opts.clone(), &silent).selecting(select);
    let plan = planner.plan().map_err(classify)?;
    if args.json && args.executor == ExecutorKind::Local {
        return print_plan_json(&planner, &plan);
    }
    if !args.quiet && !args.json {
        print_plan_header(&args, &planner, &plan);
    }
    match (args.dry_run, args.executor) {
        (true, ExecutorKind::Slurm) => super::slurm_dry::run(
            global,
            &args.slurm,
            args.show_scripts,
            args.json,
            &config,
            &planner,
            &plan,
        ),
        (true, ExecutorKind::Local) => dry_run_local(global, &args, &planner, &plan),
        (false, executor) => {
            // Before any simulation: a report that cannot be written would
            // only show after hours of work.
            if planner.selection().is_everything() {
                jamming::report::check_writable(&reports).map_err(super::common::bad)?;
            }
            match executor {
                ExecutorKind::Slurm => submit_slurm(global, &args, opts, &plan, &planner),
                ExecutorKind::Local => {
                    confirm(global, &args, &planner, &plan)?;
                    run_local(&args, opts, &plan, &planner)
                }
            }
        }
    }
}

/// `--dry-run --json`: the plan as one JSON object.
fn print_plan_json(planner: &Runner<'_>, plan: &Plan) -> anyhow::Result<()> {
    let basis = planner.throughput_basis().1;
    outln!(
        "{}",
        serde_json::to_string_pretty(&plan_json(
            plan,
            planner.selection(),
            planner.config,
            planner.store,
            &basis
        ))?
    );
    Ok(())
}

/// The plan as text (and with `--explain` every reason).
fn print_plan_header(args: &Args, planner: &Runner<'_>, plan: &Plan) {
    let config = planner.config;
    let preset = if config.preset.is_empty() {
        "no presets: the base campaign".to_string()
    } else {
        format!("preset `{}`", config.preset)
    };
    outln!(
        "plan: {} ({preset}), store {}",
        config.path.display(),
        planner.store.root().display()
    );
    print_plan(plan);
    if args.explain {
        print_explain(plan);
    }
    if let Some(what) = planner.selection().describe() {
        let part = plan.selected(planner.selection());
        let n = |st: Status| part.items.iter().filter(|i| i.status == st).count();
        outln!(
            "selected: {what}: {} stage runs, {} to run, {} pending (inputs not stored yet), {:.3e} particle-steps",
            part.items.len(),
            n(Status::ToRun),
            n(Status::Pending),
            part.particle_steps_to_run() as f64
        );
    }
}

/// `--dry-run` on this machine: the throughput basis, and with
/// `--forecast` the predicted errors.
fn dry_run_local(
    global: &Global,
    args: &Args,
    planner: &Runner<'_>,
    plan: &Plan,
) -> anyhow::Result<()> {
    outln!("throughput: {}", planner.throughput_basis().1);
    let cores = threads(global);
    let wall = local_wall(planner, plan, cores);
    if wall > 0.0 {
        outln!(
            "wall time here: ≈ {} on this machine's {cores} cores (estimate: chains side by side at the rates above, then the analysis)",
            super::slurm_dry::hms(wall)
        );
    }
    if wall > CLUSTER_WALL_S {
        outln!(
            "hint: ≈ {:.0} days here; this is a campaign for a cluster: `jamming run{} --executor slurm --dry-run` prices it as Slurm jobs",
            wall / 86400.0,
            campaign_flags(planner.config)
        );
    }
    if args.forecast {
        super::forecast::dry_run(global, planner.config, plan.throughput)?;
    }
    Ok(())
}

/// Before a local run of more than [`CONFIRM_CORE_HOURS`]: its cost and
/// wall time here, and a question, when stdin is a terminal and `--yes`
/// is not given; anything but `y`/`yes` ends the command (exit 1) before
/// anything runs. Never asks when stdin is not a terminal (scripts, batch
/// jobs, pipes).
fn confirm(global: &Global, args: &Args, planner: &Runner<'_>, plan: &Plan) -> anyhow::Result<()> {
    use std::io::{BufRead as _, IsTerminal as _, Write as _};
    let hours = plan.selected(planner.selection()).core_hours_to_run();
    if args.yes || hours <= CONFIRM_CORE_HOURS || !std::io::stdin().is_terminal() {
        return Ok(());
    }
    let cores = threads(global);
    eprint!(
        "this run is estimated at {} core-hours, ≈ {} on this machine's {cores} cores; start it? [y/N] ",
        super::plan::core_hours(hours),
        super::slurm_dry::hms(local_wall(planner, plan, cores))
    );
    std::io::stderr().flush()?;
    let mut answer = String::new();
    std::io::stdin().lock().read_line(&mut answer)?;
    if matches!(answer.trim().to_lowercase().as_str(), "y" | "yes") {
        Ok(())
    } else {
        Err(anyhow::Error::new(Declined))
    }
}

/// A local run longer than this is better sent to a cluster.
const CLUSTER_WALL_S: f64 = 86400.0;

/// Expected wall seconds of what `plan` still runs (of the runner's
/// selection) on `cores` cores: the chains side by side
/// ([`jamming::pipeline::pricing::local_wall`]), then the analysis.
fn local_wall(planner: &Runner<'_>, plan: &Plan, cores: usize) -> f64 {
    use jamming::pipeline::pricing::{Pricing, analysis_cost, chain_costs, local_wall};
    let part = plan.selected(planner.selection());
    let pricing = Pricing::of(planner.store, planner.config);
    let chains = local_wall(&chain_costs(planner.config, &part, &pricing, 1.0), cores);
    let mut stages: Vec<String> = Vec::new();
    for i in &part.items {
        if !matches!(i.unit, jamming::pipeline::Unit::Chain(_))
            && matches!(i.status, Status::ToRun | Status::Pending)
            && !stages.contains(&i.stage)
        {
            stages.push(i.stage.clone());
        }
    }
    chains + analysis_cost(planner.config, &stages, cores as f64).wall_s
}

/// ` --config FILE --preset NAME` as the user would repeat them (the
/// defaults left out).
fn campaign_flags(config: &jamming::pipeline::config::Config) -> String {
    let mut s = String::new();
    if config.path != std::path::Path::new("pipeline.toml") {
        s.push_str(&format!(" --config {}", config.path.display()));
    }
    if !config.preset.is_empty() && !config.is_default_preset() {
        s.push_str(&format!(" --preset {}", config.preset));
    }
    s
}

/// `--executor slurm`: submits and returns (or waits with `--wait`); see
/// cli/slurm.rs.
fn submit_slurm(
    global: &Global,
    args: &Args,
    opts: Options,
    plan: &Plan,
    planner: &Runner<'_>,
) -> anyhow::Result<()> {
    let silent = jamming::pipeline::Silent;
    let runner = Runner::new(planner.store, planner.config, opts, &silent)
        .selecting(planner.selection().clone())
        .explaining(plan);
    super::slurm::run_slurm(global, &args.slurm, planner.config, &runner, plan)
}

/// The run on this machine: progress bars (or lines when stderr is not a
/// terminal), Ctrl-C as "checkpoint and stop", the report, the summary.
fn run_local(args: &Args, opts: Options, plan: &Plan, planner: &Runner<'_>) -> anyhow::Result<()> {
    let (store, config) = (planner.store, planner.config);
    let reports = opts.reports.clone();
    let silent = jamming::pipeline::Silent;
    let executor = Local;
    let log_start = store.read_log().map(|l| l.len()).unwrap_or(0);
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let select = planner.selection().clone();
    let part = plan.selected(&select);
    let lines = (!args.quiet && !tty).then(|| Lines::new(&part, args.progress_every));
    let multi = if args.quiet || !tty {
        MultiProgress::with_draw_target(indicatif::ProgressDrawTarget::hidden())
    } else {
        MultiProgress::new()
    };
    let overall = multi.add(ProgressBar::new(part.items.len() as u64));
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
    let observer: &dyn Observer = match &lines {
        Some(l) => l,
        None => &bars,
    };
    if let Some(l) = &lines
        && let Ok(mut s) = l.state.lock()
        && let Some(first) = l.line(&mut s, true)
    {
        eprintln!("{first}");
    }
    // Ctrl-C: the running simulations checkpoint and the run says what it
    // did; a second Ctrl-C ends the process at once (exit 130).
    let stop = jamming::pipeline::interrupt::stop_flag();
    signal_hook::flag::register_conditional_shutdown(signal_hook::consts::SIGINT, 130, stop)?;
    signal_hook::flag::register(signal_hook::consts::SIGINT, stop)?;
    let runner = Runner::new(store, config, opts, observer)
        .selecting(select.clone())
        .explaining(plan);
    let result = executor.execute(&runner, plan);
    bars.overall.finish_and_clear();
    if matches!(result, Err(PipelineError::Interrupted { .. }))
        || jamming::pipeline::interrupt::stop_requested()
    {
        let me = std::process::id();
        let ran: Vec<_> = store
            .read_log()
            .unwrap_or_default()
            .into_iter()
            .skip(log_start)
            .filter(|e| e.pid == me && e.event == "ran")
            .collect();
        let sims = ran.iter().filter(|e| e.stage == "simulate").count();
        eprintln!(
            "interrupted: this run computed and stored {} stage runs ({sims} simulations) and \
             checkpointed the simulations it was running; `jamming run` again resumes them",
            ran.len()
        );
        std::process::exit(130);
    }
    let summary = result
        .map_err(classify)
        .with_context(|| format!("jamming run ({} executor)", executor.name()))?;
    if !args.quiet && !summary.not_run.is_empty() {
        outln!(
            "not run: {} selected stage runs wait for an input that is not stored:",
            summary.not_run.len()
        );
        for n in &summary.not_run {
            outln!("  {n}");
        }
    }
    if !select.is_everything() {
        // Part of the campaign: the reports stay as the last full run or
        // `jamming report` left them.
        if !args.quiet {
            if args.explain {
                print_ran(store, log_start)?;
            }
            outln!(
                "done (selected part): ran {}, reused {}, wall time {:.2} s; reports not written \
                 (`jamming report` writes them from the store)",
                summary.ran,
                summary.reused,
                summary.wall_s
            );
        }
        return failures(&summary);
    }
    // The plan again, now that everything is in the store: the report
    // reads the finished outputs through it.
    let done = Runner::new(store, config, runner.opts.clone(), &silent)
        .plan()
        .map_err(classify)?;
    let (files, verdicts) = jamming::report::write(store, &done, config, &reports)?;
    if args.quiet {
        return failures(&summary);
    }
    if args.explain {
        print_ran(store, log_start)?;
    }
    outln!("report: {files} files in {}", reports.display());
    outln!(
        "done: ran {}, reused {}, wall time {:.2} s; tables in {}",
        summary.ran,
        summary.reused,
        summary.wall_s,
        reports.join("tables").display()
    );
    super::report::print_verdicts(&verdicts);
    outln!("open {}", reports.join("index.html").display());
    failures(&summary)
}

/// After `--keep-going`: each failed unit on stderr, and an error (exit 1)
/// when there was one.
fn failures(summary: &jamming::pipeline::Summary) -> anyhow::Result<()> {
    if summary.failed.is_empty() {
        return Ok(());
    }
    for f in &summary.failed {
        eprintln!("failed: {f}");
    }
    anyhow::bail!(
        "{} units failed (the units independent of them ran: --keep-going)",
        summary.failed.len()
    )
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
    if ran.is_empty() && identical.is_empty() {
        outln!("ran no stage run: every one was in the store");
        return Ok(());
    }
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
