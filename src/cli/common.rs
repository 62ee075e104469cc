//! What the subcommands share: loading a campaign file (every failure is
//! bad input, exit 2), the thread count, and the exit-status class of a
//! pipeline error. Not a subcommand, so that no subcommand is another's
//! library.

use std::path::PathBuf;

use jamming::error::BadInput;
use jamming::pipeline::PipelineError;
use jamming::pipeline::config::Config;

use super::Global;

/// `--config` and `--preset`, as every subcommand that reads one campaign
/// takes them (a subcommand may reword their help with `mut_arg`).
#[derive(Debug, Clone, clap::Args)]
pub struct CampaignArgs {
    /// The campaign file.
    #[arg(long, default_value = "pipeline.toml")]
    pub config: PathBuf,
    /// A preset defined in the file (`smoke`, `laptop`, `paper`); default `laptop`.
    #[arg(long)]
    pub preset: Option<String>,
}

impl CampaignArgs {
    /// The campaign, every failure bad input (exit 2): [`load`].
    pub fn load(&self) -> anyhow::Result<Config> {
        load(&self.config, self.preset.as_deref())
    }
}

/// `--threads` refused (exit 2).
#[derive(Debug, thiserror::Error)]
#[error("--threads {0}: must be at least 1")]
struct NoThreads(usize);

/// The thread count to use for `--threads n`: n, refused when 0, and
/// capped at the cores here (with a warning) unless `oversubscribe`:
/// threads beyond the cores only wait on each other (`--threads 1000`
/// turned a 0 s job into 4.5 s), and results are bit-identical for any
/// count, so the cap changes nothing but the time.
pub fn thread_count(n: usize, oversubscribe: bool) -> anyhow::Result<usize> {
    if n == 0 {
        return Err(bad(NoThreads(n)));
    }
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    if n > cores && !oversubscribe {
        eprintln!(
            "warning: --threads {n} is more than the {cores} cores here: using {cores} \
             (results do not depend on the count; `--oversubscribe` runs {n})"
        );
        return Ok(cores);
    }
    Ok(n)
}

/// Threads: `--threads`, else all cores.
pub fn threads(global: &Global) -> usize {
    global
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get))
}

/// The reports folder when no `--reports` is given.
pub const REPORTS: &str = "reports";

/// `--reports`, else `reports/`: for what is not one campaign's (imports,
/// closure tests, the validation tier).
pub fn reports_root(global: &Global) -> PathBuf {
    global.reports.clone().unwrap_or_else(|| REPORTS.into())
}

/// `--reports`, else `reports/` for the default preset (where the README
/// and the committed report point) and `reports/<preset>/` for any other:
/// a smoke run never overwrites the laptop report, and no folder mixes
/// two campaigns' tables.
pub fn reports_dir(global: &Global, config: &Config) -> PathBuf {
    match &global.reports {
        Some(r) => r.clone(),
        None if config.is_default_preset() => REPORTS.into(),
        None => PathBuf::from(REPORTS).join(&config.preset),
    }
}

/// No campaign file where one was expected.
#[derive(Debug, thiserror::Error)]
#[error(
    "{0}: no such file; give --config FILE, or start a campaign with `jamming init DIR` (a commented pipeline.toml)"
)]
struct NoConfig(String);

/// Loads a config, marking every failure as bad input (exit 2).
pub fn load(path: &std::path::Path, preset: Option<&str>) -> anyhow::Result<Config> {
    if !path.exists() {
        return Err(bad(NoConfig(path.display().to_string())));
    }
    Config::load(path, preset).map_err(|e| anyhow::Error::new(BadInput::wrap(e)))
}

/// `--store` naming something that is not a directory.
#[derive(Debug, thiserror::Error)]
#[error("--store {0}: not a directory (a store is a directory; give another path)")]
struct StoreNotDir(String);

/// Refuses a `--store` that exists and is not a directory (exit 2), before
/// a command fails on it with the OS's "Not a directory".
pub fn check_store_path(global: &Global) -> anyhow::Result<()> {
    if global.store.exists() && !global.store.is_dir() {
        return Err(bad(StoreNotDir(global.store.display().to_string())));
    }
    Ok(())
}

/// Marks CSV errors as bad input; everything else stays exit 1.
pub fn classify(e: PipelineError) -> anyhow::Error {
    match e {
        PipelineError::Csv(c) => anyhow::Error::new(BadInput::wrap(c)),
        other => anyhow::Error::new(other),
    }
}

/// Marks an error as bad input (exit 2).
pub fn bad(e: impl std::error::Error + Send + Sync + 'static) -> anyhow::Error {
    anyhow::Error::new(BadInput::wrap(e))
}
