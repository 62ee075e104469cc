//! A fixed team of threads that stays together over many steps.
//!
//! A step has two parallel phases (drift, then forces) with a barrier in
//! between, and at N ≈ 10⁴ a phase lasts ~0.2 ms. Run as two rayon
//! parallel loops, each step paid two fork-joins; on this 2-vCPU VM the
//! idle worker often falls asleep between them and waking it costs tens of
//! µs (~10 % of the step, measured). A team of OS threads that spins on a
//! barrier between phases pays ~1 µs instead. Which thread does which block
//! never changes a result: every particle's arithmetic is the same whoever
//! does it (see `forces`), so the bits do not depend on the team size.

use std::sync::atomic::{AtomicUsize, Ordering};

/// A reusable barrier for a fixed number of threads that spins (then
/// yields, so an oversubscribed machine still makes progress) instead of
/// sleeping: the phases it separates are far shorter than a futex wake-up.
#[derive(Debug)]
pub(crate) struct SpinBarrier {
    n: usize,
    arrived: AtomicUsize,
    generation: AtomicUsize,
}

/// Spins before each yield: ~15 µs of `spin_loop` (a `pause` is ~50 ns on
/// this machine's Xeon), about the usual imbalance between the members'
/// halves of a phase; a member that waits longer yields its core, which
/// matters when the team outnumbers the cores.
const SPINS: u32 = 1 << 8;

impl SpinBarrier {
    pub(crate) fn new(n: usize) -> Self {
        SpinBarrier {
            n,
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
        }
    }

    /// Returns once all `n` threads have called it. Everything a thread
    /// wrote before `wait` is visible to every thread after it (the last
    /// arrival's Release on `generation`, every waiter's Acquire on it,
    /// and the AcqRel `arrived` chain that orders the earlier arrivals).
    pub(crate) fn wait(&self) {
        let g = self.generation.load(Ordering::Acquire);
        if self.arrived.fetch_add(1, Ordering::AcqRel) + 1 == self.n {
            self.arrived.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
            return;
        }
        let mut spins = 0u32;
        while self.generation.load(Ordering::Acquire) == g {
            if spins < SPINS {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }
}

/// A slice that team members share, each taking disjoint parts mutably (or
/// the whole immutably) in a phase, with a [`SpinBarrier`] between phases.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shared<T> {
    ptr: *mut T,
    len: usize,
}

// SAFETY: `Shared` is a pointer and a length; the accessors below are
// unsafe and their callers guarantee the aliasing discipline.
unsafe impl<T: Send> Send for Shared<T> {}
unsafe impl<T: Send + Sync> Sync for Shared<T> {}

impl<T> Shared<T> {
    pub(crate) fn new(s: &mut [T]) -> Self {
        Shared {
            ptr: s.as_mut_ptr(),
            len: s.len(),
        }
    }

    /// Elements `range` for writing.
    ///
    /// # Safety
    /// The slice this was made from outlives the use, and no other thread
    /// accesses `range` until the next barrier.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn part(&self, range: std::ops::Range<usize>) -> &mut [T] {
        assert!(range.start <= range.end && range.end <= self.len);
        // SAFETY: in bounds (checked above); exclusivity is the caller's.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(range.start), range.len()) }
    }

    /// The whole slice for reading.
    ///
    /// # Safety
    /// The slice this was made from outlives the use, and no thread writes
    /// any of it until the next barrier.
    pub(crate) unsafe fn all(&self) -> &[T] {
        // SAFETY: the pointer and length came from a live slice; no writer
        // until the next barrier is the caller's guarantee.
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each round every thread writes its own slot, and after the barrier
    /// reads every slot: a barrier that let a thread through early (or
    /// lost a write) shows a stale value.
    #[test]
    fn barrier_orders_rounds() {
        let t = 3;
        let rounds = 2000;
        let barrier = SpinBarrier::new(t);
        let mut slots = vec![0usize; t];
        let shared = Shared::new(&mut slots);
        std::thread::scope(|s| {
            for me in 0..t {
                let (barrier, shared) = (&barrier, shared);
                s.spawn(move || {
                    for r in 1..=rounds {
                        // SAFETY: slot `me` is this thread's alone in this phase.
                        unsafe { shared.part(me..me + 1)[0] = r * t + me };
                        barrier.wait();
                        // SAFETY: no thread writes until the next barrier.
                        let all = unsafe { shared.all() };
                        for (k, &v) in all.iter().enumerate() {
                            assert_eq!(v, r * t + k, "round {r}, slot {k}");
                        }
                        barrier.wait();
                    }
                });
            }
        });
        assert_eq!(slots, (0..t).map(|k| rounds * t + k).collect::<Vec<_>>());
    }
}
