//! What the subcommands share: loading a campaign file (every failure is
//! bad input, exit 2), the thread count, and the exit-status class of a
//! pipeline error. Not a subcommand, so that no subcommand is another's
//! library.

use std::path::PathBuf;

use jamming::error::BadInput;
use jamming::pipeline::PipelineError;
use jamming::pipeline::config::Config;

use super::Global;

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

/// Marks an error as bad input (exit 2).
pub fn bad(e: impl std::error::Error + Send + Sync + 'static) -> anyhow::Error {
    anyhow::Error::new(BadInput::wrap(e))
}
