//! Wall time spent in the engine's serial sections, process-wide: what
//! `jamming bench` reports as the serial share (Amdahl's s) of a 1-thread
//! run, from which the strong-scaling ceiling on many cores can be read
//! off on a machine with few. The sections are the code between parallel
//! loops (prefix sums over blocks and chunks, splitting buffers, closing a
//! team phase, joining per-chunk sums); everything per particle or per pair
//! runs in parallel loops.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

static SERIAL_NS: AtomicU64 = AtomicU64::new(0);
static IDLE_NS: AtomicU64 = AtomicU64::new(0);

/// Runs `f`, counting its wall time as serial.
#[inline]
pub(crate) fn serial<R>(f: impl FnOnce() -> R) -> R {
    let t = Instant::now();
    let r = f();
    add_serial(t);
    r
}

/// Counts the wall time since `t` as serial.
#[inline]
pub(crate) fn add_serial(t: Instant) {
    SERIAL_NS.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
}

/// Seconds spent in serial sections by every simulation of this process so
/// far (time it around one simulation at a time).
#[must_use]
pub fn serial_seconds() -> f64 {
    SERIAL_NS.load(Ordering::Relaxed) as f64 * 1e-9
}

/// Counts the wall time since `t` as a team member's wait for the next
/// phase (summed over members).
#[inline]
pub(crate) fn add_idle(t: Instant) {
    IDLE_NS.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
}

/// Seconds team members have waited for a phase, summed over members, by
/// every simulation of this process so far: against the threads' total
/// time, the share a team loses to phase ends (idle members while the
/// last blocks finish, wake-ups).
#[must_use]
pub fn idle_seconds() -> f64 {
    IDLE_NS.load(Ordering::Relaxed) as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A section that sleeps 20 ms counts at least 20 ms (sleep never
    /// returns early) and not wildly more (1 s: a loaded machine).
    #[test]
    fn serial_counts_the_section() {
        let before = serial_seconds();
        serial(|| std::thread::sleep(std::time::Duration::from_millis(20)));
        let dt = serial_seconds() - before;
        assert!((0.02..1.0).contains(&dt), "{dt}");
    }
}
