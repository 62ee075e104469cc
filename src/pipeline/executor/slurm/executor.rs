//! The executor proper: submit a plan's missing units and, with `--wait`,
//! poll until they leave the queue and collect their states.

use std::time::Duration;

use super::decide::{Unit, UnitState, Work};
use super::{SlurmApi, SlurmCli, SlurmError, SubmitContext, SubmitReport};
use super::{status, submit, wait_for_units, work_from_plan};
use crate::pipeline::{PipelineError, Plan, Runner};

/// What `jamming run --executor slurm` did, for the CLI to print: the
/// executor's typed report (a submission is not a count of stage runs).
#[derive(Debug, Clone)]
pub struct Submission {
    pub report: SubmitReport,
    /// Each unit's state after `--wait`; `None` without it.
    pub after_wait: Option<Vec<(Unit, UnitState)>>,
}

/// The executor: submits the plan's missing units, and with `wait` polls
/// until they leave the queue and collects their states.
pub struct SlurmExecutor {
    pub ctx: SubmitContext,
    /// Campaign identity for the unit ids (see [`work_from_plan`]).
    pub identity: Vec<String>,
    pub wait: Option<Duration>,
    pub poll: Duration,
}

impl SlurmExecutor {
    #[must_use]
    pub fn new(ctx: SubmitContext, identity: Vec<String>, wait: Option<Duration>) -> Self {
        SlurmExecutor {
            ctx,
            identity,
            wait,
            poll: Duration::from_secs(2),
        }
    }

    /// The work of `plan` as this executor identifies it.
    #[must_use]
    pub fn work(&self, plan: &Plan) -> Work {
        let id: Vec<&str> = self.identity.iter().map(String::as_str).collect();
        work_from_plan(plan, &id)
    }

    /// Submits and, with `wait`, polls until the units leave the queue;
    /// `replan` then gives the plan as the store has it now, for the units'
    /// final states. Any [`SlurmApi`] (tests use a fake queue).
    ///
    /// # Errors
    /// As [`submit`], [`wait_for_units`] and [`status`]; `replan`'s error as
    /// [`SlurmError::Record`].
    pub fn run_with(
        &self,
        plan: &Plan,
        api: &mut dyn SlurmApi,
        replan: &dyn Fn() -> Result<Plan, String>,
    ) -> Result<Submission, SlurmError> {
        let work = self.work(plan);
        let report = submit(&work, &self.ctx, api)?;
        let after_wait = match self.wait {
            Some(t) => {
                wait_for_units(&work, t, self.poll, api)?;
                let now = replan().map_err(|reason| SlurmError::Record {
                    path: self.ctx.store.clone(),
                    reason,
                })?;
                Some(status(&self.work(&now), &self.ctx, api)?)
            }
            None => None,
        };
        Ok(Submission { report, after_wait })
    }
}

impl crate::pipeline::executor::Executor for SlurmExecutor {
    type Report = Submission;

    fn name(&self) -> &'static str {
        "slurm"
    }

    fn execute(&self, runner: &Runner<'_>, plan: &Plan) -> Result<Submission, PipelineError> {
        let replan = || {
            runner
                .plan()
                .map_err(|e| format!("re-planning after the jobs ended: {e}"))
        };
        self.run_with(plan, &mut SlurmCli, &replan).map_err(|e| {
            PipelineError::Stage(crate::pipeline::stages::StageError::Failed {
                stage: "slurm",
                reason: e.to_string(),
            })
        })
    }
}
