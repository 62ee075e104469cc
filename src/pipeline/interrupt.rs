//! The stop flag: how a cluster job's time-limit signal reaches the
//! simulation loop. It lives beside the runner, not in the Slurm executor,
//! because the runner reads it on every executor (a local run never sets it)
//! and the signal handler only needs a place to write.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// The flag a `SIGUSR1` handler sets (`jamming exec` registers it): the
/// running simulation checkpoints at its next chunk and the run ends with
/// [`super::PipelineError::Interrupted`]. A static, because a signal handler
/// can only reach static (or leaked) state.
#[must_use]
pub fn stop_flag() -> &'static AtomicBool {
    &STOP
}

/// Asks the running simulation to checkpoint and stop.
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// True once a stop was requested.
#[must_use]
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}
