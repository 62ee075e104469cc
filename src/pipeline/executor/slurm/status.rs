//! Where each unit stands (store, queue, submission records), and the
//! `--wait` poll until the campaign's jobs have left the queue.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use super::api::live_map;
use super::decide::{self, Submitted, Unit, UnitState, Work};
use super::records::{Record, read_records};
use super::{SlurmApi, SlurmError, SubmitContext};

/// Each unit's state: done (store), queued/running (squeue), failed with its
/// log (submission records + what Slurm still knows), lost, not submitted.
///
/// # Errors
/// A Slurm command failing, or an unreadable submission record.
pub fn status(
    work: &Work,
    ctx: &SubmitContext,
    api: &mut dyn SlurmApi,
) -> Result<Vec<(Unit, UnitState)>, SlurmError> {
    let live = live_map(api)?;
    let ledger: Vec<Submitted> = read_records(ctx)?.iter().map(Record::submitted).collect();
    let mut units = work.chains.clone();
    units.push(work.analysis.clone());
    let mut records = BTreeMap::new();
    for job in decide::jobs_to_look_up(&units, &live, &ledger) {
        // An array task is known to scontrol as `<array>_<task>`; one
        // record comes back for it.
        if let Some(r) = api.show_job(&job)?.into_iter().next() {
            records.insert(job, r);
        }
    }
    Ok(decide::unit_states(&units, &live, &ledger, &records))
}

/// Polls `squeue` until no job covering a unit of `work` is queued or
/// running (no `sbatch --wait`: bounded, and it also waits for jobs that an
/// earlier submission queued).
///
/// # Errors
/// [`SlurmError::Timeout`] after `timeout`; a failing squeue.
pub fn wait_for_units(
    work: &Work,
    timeout: Duration,
    poll: Duration,
    api: &mut dyn SlurmApi,
) -> Result<(), SlurmError> {
    let start = Instant::now();
    let ids: Vec<&str> = work
        .chains
        .iter()
        .chain(std::iter::once(&work.analysis))
        .map(|u| u.id.as_str())
        .collect();
    loop {
        let live = live_map(api)?;
        let mut left: Vec<String> = ids
            .iter()
            .filter_map(|id| live.get(*id))
            .map(|j| j.job_id.clone())
            .collect();
        left.sort();
        left.dedup();
        if left.is_empty() {
            return Ok(());
        }
        if start.elapsed() >= timeout {
            return Err(SlurmError::Timeout {
                jobs: left.join(", "),
                secs: timeout.as_secs(),
            });
        }
        std::thread::sleep(poll);
    }
}
