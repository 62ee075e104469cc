//! One file per subcommand. Only this module prints, through [`outln!`].

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// `println!` that survives a closed stdout: `jamming store ls | head -1`
/// ends quietly with exit 0 once the reader is gone, instead of panicking
/// (exit 101) as `println!` does on a broken pipe. SIGPIPE stays ignored
/// (Rust's default), so pipes to child processes (`sbatch`) still report
/// their errors instead of killing this process.
macro_rules! outln {
    () => {
        $crate::cli::out_line(format_args!(""))
    };
    ($($t:tt)*) => {
        $crate::cli::out_line(format_args!($($t)*))
    };
}

/// Writes one line to stdout; see [`outln!`].
pub fn out_line(args: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.write_all(b"\n")) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            // The reader has what it wanted; nothing is half-written in the
            // store (every artefact is an atomic rename).
            std::process::exit(0);
        }
        eprintln!("error: cannot write to stdout: {e}");
        std::process::exit(1);
    }
}

pub mod bench;
pub mod closure;
pub mod common;
pub mod completions;
pub mod diff;
pub mod exec;
pub mod forecast;
pub mod import;
pub mod init;
pub mod plan;
pub mod presets;
pub mod report;
pub mod run;
pub mod sim;
pub mod slurm;
pub mod slurm_dry;
pub mod status;
pub mod store;
pub mod store_ls;
pub mod validate;

/// Shear-driven jamming of soft frictionless disks: simulate, average, fit,
/// audit, report (Vågberg, Olsson & Teitel, PRE 93, 052902, 2016).
#[derive(Debug, Parser)]
#[command(
    name = "jamming",
    version = concat!(env!("CARGO_PKG_VERSION"), " (source ", env!("JAMMING_SOURCE_HASH"), ")"),
    about
)]
pub struct Options {
    #[command(flatten)]
    pub global: Global,
    #[command(subcommand)]
    pub command: Command,
}

/// Options every subcommand takes.
#[derive(Debug, Clone, Args)]
pub struct Global {
    /// The content-addressed store.
    #[arg(long, global = true, default_value = "data")]
    pub store: PathBuf,
    /// Where tables, figures and index.html are written (default:
    /// `reports/` for the default preset, `reports/<preset>/` for another,
    /// so two campaigns never share a folder).
    #[arg(long, global = true, value_name = "DIR")]
    pub reports: Option<PathBuf>,
    /// Worker threads (default: all cores; more than the cores here are
    /// capped to them, with a warning, unless `--oversubscribe`).
    #[arg(long, global = true)]
    pub threads: Option<usize>,
    /// Run `--threads` above the core count as given: only for checking
    /// that results do not depend on the thread count (they are slower).
    #[arg(long, global = true)]
    pub oversubscribe: bool,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Plan and run the campaign of a pipeline.toml, then write the reports.
    Run(run::Args),
    /// What is cached, missing, or stale by code, per stage.
    Status(status::Args),
    /// Regenerate reports/ from the store without recomputing anything.
    Report(report::Args),
    /// Inspect and maintain the store.
    #[command(subcommand)]
    Store(store::Command),
    /// Engine throughput and memory at several N.
    Bench(bench::Args),
    /// One simulation outside the pipeline.
    Sim(sim::Args),
    /// Import averages from another code (CSV) into the store.
    Import(import::Args),
    /// The presets of a pipeline.toml: chains, runs, particle-steps, cost.
    Presets(presets::Args),
    /// Start a campaign elsewhere: write a commented pipeline.toml into DIR.
    Init(init::Args),
    /// Validation tier: our engine vs LAMMPS at several Δt (slow).
    Validate(validate::Args),
    /// Predicted point and Table I errors of a campaign, before running it.
    Forecast(forecast::Args),
    /// Closure test: synthetic campaigns with a known truth through the real stages.
    Closure(closure::Args),
    /// Two campaigns side by side: settings that differ, Table I, the audit.
    Diff(diff::Args),
    /// A completion script for bash, zsh or fish, on stdout.
    Completions(completions::Args),
    /// Execute one store key (used by cluster jobs).
    #[command(hide = true)]
    Exec(exec::Args),
}

/// The global options given on the command line (not by default), by
/// their flag names: a global option may follow the subcommand, where clap
/// records it in the subcommand's matches.
#[must_use]
pub fn given_globals(matches: &clap::ArgMatches) -> Vec<&'static str> {
    const NAMES: [(&str, &str); 4] = [
        ("store", "--store"),
        ("reports", "--reports"),
        ("threads", "--threads"),
        ("oversubscribe", "--oversubscribe"),
    ];
    let given = |m: &clap::ArgMatches, id: &str| {
        m.value_source(id) == Some(clap::parser::ValueSource::CommandLine)
    };
    let mut levels = vec![matches];
    while let Some((_, sub)) = levels.last().and_then(|m| m.subcommand()) {
        levels.push(sub);
    }
    NAMES
        .iter()
        .filter(|(id, _)| levels.iter().any(|m| given(m, id)))
        .map(|(_, flag)| *flag)
        .collect()
}

/// The global options `command` has no use for: given, they are ignored,
/// and the user is told so.
fn unused_globals(command: &Command) -> (&'static str, &'static [&'static str]) {
    const ALL: &[&str] = &["--store", "--reports", "--threads", "--oversubscribe"];
    match command {
        Command::Init(_) => ("init", ALL),
        Command::Presets(_) => ("presets", ALL),
        Command::Completions(_) => ("completions", ALL),
        // `sim` runs on the thread pool; it writes only its `--out`.
        Command::Sim(_) => ("sim", &["--store", "--reports"]),
        Command::Import(_) => ("import", &["--reports", "--threads", "--oversubscribe"]),
        _ => ("", &[]),
    }
}

/// Runs the chosen subcommand; `given` are the global options named on
/// the command line ([`given_globals`]).
pub fn dispatch(options: Options, given: &[&str]) -> anyhow::Result<()> {
    let Options {
        mut global,
        command,
    } = options;
    // A warning, not a refusal: wrappers that pass `--store` to every
    // command (as scripts and aliases do) keep working, and the user
    // learns the option did nothing.
    let (name, unused) = unused_globals(&command);
    for flag in unused.iter().filter(|f| given.contains(f)) {
        eprintln!("warning: {flag} has no effect on `jamming {name}` (ignored)");
    }
    if let Some(n) = global.threads {
        let n = common::thread_count(n, global.oversubscribe)?;
        global.threads = Some(n);
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| anyhow::anyhow!("cannot start {n} threads: {e}"))?;
    }
    common::check_store_path(&global)?;
    match command {
        Command::Run(args) => run::run(&global, args),
        Command::Status(args) => status::run(&global, args),
        Command::Report(args) => report::run(&global, args),
        Command::Store(cmd) => store::run(&global, cmd),
        Command::Bench(args) => bench::run(&global, args),
        Command::Sim(args) => sim::run(&global, args),
        Command::Import(args) => import::run(&global, args),
        Command::Presets(args) => presets::run(&global, args),
        Command::Init(args) => init::run(&global, args),
        Command::Validate(args) => validate::run(&global, args),
        Command::Forecast(args) => forecast::run(&global, args),
        Command::Closure(args) => closure::run(&global, args),
        Command::Completions(args) => completions::run(&args),
        Command::Diff(args) => diff::run(&global, args),
        Command::Exec(args) => exec::run(&global, args),
    }
}
