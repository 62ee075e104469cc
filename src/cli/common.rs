//! What the subcommands share: loading a campaign file (every failure is
//! bad input, exit 2), the thread count, and the exit-status class of a
//! pipeline error. Not a subcommand, so that no subcommand is another's
//! library.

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
