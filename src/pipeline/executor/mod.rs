//! Executors: who carries out a plan. `Local` runs it in this process (chains
//! in parallel on a split thread pool); the Slurm executor (`slurm.rs`)
//! submits units to a cluster, where `jamming exec UNIT` calls
//! [`crate::pipeline::execute_key`]. Either way the results are the same
//! artefacts under the same keys: safety comes from content addressing and
//! atomic renames, not from the executor.

pub mod slurm;

use super::{PipelineError, Plan, Runner, Summary};

/// Carries out a plan.
pub trait Executor {
    /// Name as given to `--executor`.
    fn name(&self) -> &'static str;
    /// Runs (or submits) everything the plan still needs. `plan.units`
    /// lists the units in dependency order: chains, then `import` (with a
    /// `[source]`), then `analysis`.
    fn execute(&self, runner: &Runner<'_>, plan: &Plan) -> Result<Summary, PipelineError>;
}

/// In-process execution.
pub struct Local;

impl Executor for Local {
    fn name(&self) -> &'static str {
        "local"
    }
    fn execute(&self, runner: &Runner<'_>, _plan: &Plan) -> Result<Summary, PipelineError> {
        runner.run_all()
    }
}
