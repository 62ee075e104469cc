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
    /// What it did: [`Summary`] (stage runs computed and reused) for
    /// [`Local`]; the submission, and with `--wait` each unit's final state,
    /// for Slurm ([`slurm::Submission`]). Typed, because a count of submitted
    /// jobs is not a count of stage runs.
    type Report;
    /// Name as given to `--executor`.
    fn name(&self) -> &'static str;
    /// Runs (or submits) everything the plan still needs. `plan.units`
    /// lists the units in dependency order: chains, then `import` (with a
    /// `[source]`), then `analysis`.
    fn execute(&self, runner: &Runner<'_>, plan: &Plan) -> Result<Self::Report, PipelineError>;
}

/// In-process execution.
pub struct Local;

impl Executor for Local {
    type Report = Summary;

    fn name(&self) -> &'static str {
        "local"
    }
    fn execute(&self, runner: &Runner<'_>, _plan: &Plan) -> Result<Summary, PipelineError> {
        runner.run_all()
    }
}
