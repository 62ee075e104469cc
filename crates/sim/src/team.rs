//! The thread team of a stretch of steps: a phase sequencer over fixed
//! blocks of work, run on the threads of the current rayon pool.
//!
//! A step is one parallel phase over the blocks of `neighbours::block_len`
//! (each block: its forces and kick, then the next step's drift into a
//! second position buffer; `Simulation::team_steps`). Members do not own
//! blocks: each *claims* the next unclaimed block of the current phase
//! (from its home segment first, see [`Phases`]), and the member that completes
//! a phase's last block closes the phase (reduces, decides whether the team
//! goes on) and opens the next. So a phase waits only for the blocks, never
//! for a member that is not running: on a loaded machine a descheduled
//! member simply finds the work done when it comes back, and the others
//! have done it. The one wait left is a member descheduled *while holding*
//! a block, which is why blocks are small (see `neighbours::block_len`).
//!
//! A member that finds no block to claim spins briefly (the phases last
//! 10–500 µs, and on an idle machine the next one opens within a few µs),
//! then sleeps on a condition variable (a futex on Linux) so that its core
//! goes to whoever else needs it. A barrier that needs every member to
//! arrive, with members yielding in a loop, does not survive a busy machine:
//! under a competing `cargo build` a 2-thread run took 7× as long as a
//! 1-thread one.
//!
//! Which member runs which block never changes a result: every particle's
//! arithmetic is the same whoever does it (see `forces`), so the bits do not
//! depend on the team size or on the scheduling.
//!
//! The team's threads are the rayon pool's (jobs spawned in a scope, see
//! `Simulation::team_steps`): persistent, so a stretch starts no thread.

use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, PoisonError};

/// Phase number of the "stretch is over" state.
const FINISHED: u32 = u32::MAX;

/// Spins of `spin_loop` (a `pause`, 20–50 ns on the x86 machines this ran
/// on, so 10–25 µs in all) before a member without work sleeps: longer
/// than the usual gap between a phase's last block and the next phase on
/// an idle machine, far shorter than a scheduler time slice under load.
const SPINS: u32 = 1 << 9;

/// The sequencer of one stretch: phases 0, 1, 2, … of `blocks` blocks each.
///
/// The blocks are split into one contiguous *home segment* per member, and
/// a member claims the blocks of its own segment first, then (once that is
/// exhausted) those left in the others, in order. On a steady machine each
/// member so runs the same blocks step after step, and finds their
/// particles in its own core's cache: with blocks claimed first-come, a
/// block's data was as often as not last written by the other core, and
/// every step moved it between the caches (at N = 4096, where the whole
/// state fits one core's L2, two threads each ran ~25 % slower than one
/// alone on the same code, with under 3 % of the time idle). A member
/// that falls behind has its blocks taken by the others.
#[derive(Debug)]
pub(crate) struct Phases {
    blocks: u32,
    /// The current phase (`FINISHED`: the stretch is over), published
    /// after the segments have been reset for it.
    phase: AtomicU32,
    /// Per home segment: `(phase << 32) | next unclaimed block`, one word
    /// so that a claim can never take a block of a phase other than the
    /// one it read; each on its own cache line.
    segs: Vec<Padded>,
    /// First block of each segment, and the end.
    bounds: Vec<u32>,
    /// Blocks of the current phase completed.
    done: AtomicUsize,
    /// Members asleep (or about to sleep) on `wake`.
    sleepers: AtomicUsize,
    lock: Mutex<()>,
    wake: Condvar,
}

/// An atomic word alone on a (128-byte, adjacent-line prefetch) line.
#[derive(Debug, Default)]
#[repr(align(128))]
struct Padded(AtomicU64);

impl Phases {
    /// A sequencer at phase 0 with `blocks` (≥ 1) blocks per phase, in
    /// home segments for `members` (≥ 1) members (at most one a block).
    pub(crate) fn new(blocks: usize, members: usize) -> Self {
        assert!(blocks >= 1 && blocks < u32::MAX as usize && members >= 1);
        let m = members.min(blocks);
        let bounds: Vec<u32> = (0..=m).map(|k| (k * blocks / m) as u32).collect();
        let segs = (0..m)
            .map(|k| Padded(AtomicU64::new(u64::from(bounds[k]))))
            .collect();
        Phases {
            blocks: blocks as u32,
            phase: AtomicU32::new(0),
            segs,
            bounds,
            done: AtomicUsize::new(0),
            sleepers: AtomicUsize::new(0),
            lock: Mutex::new(()),
            wake: Condvar::new(),
        }
    }

    /// The next unclaimed block of segment `s` in `phase`, if any.
    fn claim(&self, s: usize, phase: u32) -> Option<usize> {
        let w = &self.segs[s].0;
        loop {
            let v = w.load(Ordering::Acquire);
            if (v >> 32) as u32 != phase || v as u32 >= self.bounds[s + 1] {
                return None;
            }
            // Acquire: the claim synchronises with the opening of the
            // phase, so the block sees everything the earlier phases wrote.
            if w.compare_exchange_weak(v, v + 1, Ordering::Acquire, Ordering::Relaxed)
                .is_ok()
            {
                return Some(v as u32 as usize);
            }
        }
    }

    /// One member's loop: `work(phase, block)` for every block it claims
    /// until the stretch is over, its home segment `member % members`
    /// first. The member completing a phase calls `close(phase)`, which
    /// sees every write of the phase's blocks and returns whether phase + 1
    /// follows. Any number of threads may run this concurrently (one alone
    /// does every block); each returns when `close` has returned false, or
    /// when a member panicked (the panic is passed on in that member, and
    /// the others stop instead of waiting for a phase that would never
    /// close).
    pub(crate) fn run(
        &self,
        member: usize,
        work: impl Fn(u32, usize),
        close: impl Fn(u32) -> bool,
    ) {
        let m = self.segs.len();
        let home = member % m;
        loop {
            let phase = self.phase.load(Ordering::Acquire);
            if phase == FINISHED {
                return;
            }
            let Some(block) = (0..m).find_map(|k| self.claim((home + k) % m, phase)) else {
                self.wait_for_phase_after(phase);
                continue;
            };
            let r = catch_unwind(AssertUnwindSafe(|| {
                work(phase, block);
                // AcqRel: the completions form one release sequence, so the
                // last one sees every block's writes.
                if self.done.fetch_add(1, Ordering::AcqRel) + 1 == self.blocks as usize {
                    self.done.store(0, Ordering::Relaxed);
                    let more = close(phase) && phase + 1 < FINISHED;
                    self.open(if more { phase + 1 } else { FINISHED });
                }
            }));
            if let Err(e) = r {
                self.open(FINISHED);
                resume_unwind(e);
            }
        }
    }

    /// Resets the segments for `phase`, publishes it and wakes the sleepers.
    fn open(&self, phase: u32) {
        for (k, w) in self.segs.iter().enumerate() {
            w.0.store(
                (u64::from(phase) << 32) | u64::from(self.bounds[k]),
                Ordering::Relaxed,
            );
        }
        // SeqCst store (a release of the segment words too) and SeqCst load
        // of `sleepers`, against the sleeper's SeqCst increment and load of
        // `phase`: one of the two sees the other, so no sleeper can miss
        // this phase.
        self.phase.store(phase, Ordering::SeqCst);
        if self.sleepers.load(Ordering::SeqCst) > 0 {
            let _g = self.lock.lock().unwrap_or_else(PoisonError::into_inner);
            self.wake.notify_all();
        }
    }

    fn wait_for_phase_after(&self, phase: u32) {
        let t = std::time::Instant::now();
        self.wait(phase);
        crate::profile::add_idle(t);
    }

    fn wait(&self, phase: u32) {
        let current = |o| self.phase.load(o) == phase;
        for _ in 0..SPINS {
            if !current(Ordering::Acquire) {
                return;
            }
            std::hint::spin_loop();
        }
        let mut g = self.lock.lock().unwrap_or_else(PoisonError::into_inner);
        self.sleepers.fetch_add(1, Ordering::SeqCst);
        while current(Ordering::SeqCst) {
            g = self.wake.wait(g).unwrap_or_else(PoisonError::into_inner);
        }
        self.sleepers.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Picks, per chunk of steps, the whole pool or one thread, from the rates
/// the two have measured (on a loaded machine a thread
/// descheduled inside a parallel section stalls it until the scheduler runs
/// it again, and more threads can then be slower than one). Which runs
/// never changes a bit. The faster one runs; the other is tried again after
/// 8 chunks, then after twice as many each time it
/// loses (at most 256), so a wrong choice costs little on a steady machine;
/// and at once when the chosen size runs at under half its usual rate (the
/// load changed). The team must be clearly faster to be chosen
/// (`TEAM_MARGIN`).
#[derive(Debug, Clone, Default)]
pub(crate) struct Tuner {
    /// Particle-steps per second, alone and as a team (0: not measured):
    /// each new stretch's rate averaged half and half with the old value.
    rate: [f64; 2],
    /// Stretches until the size not chosen is tried again, and the next
    /// such wait.
    until_try: u32,
    wait: u32,
    /// Whether the chunk being timed is a try of the size not chosen.
    trying: bool,
}

/// How much faster than one thread the team must run to be chosen.
const TEAM_MARGIN: f64 = 1.15;

/// Wall time a chunk aims at: long enough that its start (waking a pool,
/// ~50 µs) is negligible, short enough to follow the load.
const STRETCH_S: f64 = 0.02;

impl Tuner {
    /// Whether the next chunk runs on the whole pool (else on one thread).
    pub(crate) fn team_next(&mut self) -> bool {
        let best_is_team = self.team_best();
        if self.rate[1] == 0.0 {
            return true;
        }
        if self.rate[0] == 0.0 {
            self.wait = 8;
            self.until_try = 8;
            return false;
        }
        if self.until_try == 0 {
            self.trying = true;
            return !best_is_team;
        }
        self.until_try -= 1;
        best_is_team
    }

    /// Whether the team is the better choice: only when it is clearly
    /// faster. Under load the two rates come close and each chunk's is
    /// noisy (14–23 and 15–20 M particle-steps/s at N = 4096); with ties
    /// going to the team, a 2-thread run at N = 4096 under a competing build switched
    /// about 50 times in 4 s and ran at a median 0.82 of a 1-thread one
    /// (9 rounds), 0.95 with the margin. Idle, the team is 1.5–1.7× faster.
    fn team_best(&self) -> bool {
        self.rate[1] > TEAM_MARGIN * self.rate[0]
    }

    /// Steps for the next stretch at `n` particles (the team may stop
    /// earlier, at a sample or a list rebuild).
    pub(crate) fn stretch_steps(&self, n: usize) -> u64 {
        let r = self.rate[0].max(self.rate[1]);
        if r == 0.0 {
            return 16;
        }
        ((STRETCH_S * r / n.max(1) as f64) as u64).clamp(4, 1 << 20)
    }

    /// Records a stretch of `steps` steps at `n` that took `secs`, run as a
    /// team or not. Stretches of fewer than 4 steps are too short to time.
    pub(crate) fn record(&mut self, team: bool, n: usize, steps: u64, secs: f64) {
        let trial = std::mem::take(&mut self.trying);
        if steps < 4 || secs <= 0.0 {
            return;
        }
        let r = n as f64 * steps as f64 / secs;
        let k = usize::from(team);
        let before = self.rate[0] != 0.0 && self.rate[1] != 0.0 && self.team_best();
        let old = self.rate[k];
        self.rate[k] = if old == 0.0 { r } else { 0.5 * (old + r) };
        if !trial && r < 0.5 * old {
            // The chosen size just ran at under half its usual rate: the
            // load changed, so try the other one next.
            self.until_try = 0;
        }
        if trial {
            let after = self.team_best();
            // Lost again: wait twice as long; won: the choice flips, and
            // the old one is retried soon.
            self.wait = if after == before {
                (self.wait * 2).min(256)
            } else {
                8
            };
            self.until_try = self.wait;
        }
    }
}

/// A slice that team members share, each taking disjoint parts mutably (or
/// the whole immutably) in a phase, with the phases (`Phases`) ordering the accesses.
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

    /// Element `k`, read.
    ///
    /// # Safety
    /// The slice this was made from outlives the use, and no thread writes
    /// element `k` until the next barrier.
    pub(crate) unsafe fn get(&self, k: usize) -> T
    where
        T: Copy,
    {
        assert!(k < self.len);
        // SAFETY: in bounds (checked above); no writer is the caller's
        // guarantee.
        unsafe { self.ptr.add(k).read() }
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
    use std::sync::atomic::AtomicU64;

    /// Runs `rounds` phases of `blocks` blocks on `members` threads. Block
    /// k of phase p stores p·B + k + 1 in slot k and first checks that every
    /// slot holds a value of phase p − 1 or p (a block run before the
    /// previous phase closed, or a lost write, shows another); `close` sees
    /// every slot of its phase. Returns the closes and the blocks run.
    fn run_phases(members: usize, blocks: usize, rounds: u32) -> (Vec<u32>, usize) {
        let ph = Phases::new(blocks, members);
        let slots: Vec<AtomicU64> = (0..blocks).map(|_| AtomicU64::new(0)).collect();
        let closed = Mutex::new(Vec::new());
        let ran = AtomicUsize::new(0);
        let b = blocks as u64;
        let work = |p: u32, k: usize| {
            let p = u64::from(p);
            for (j, s) in slots.iter().enumerate() {
                let v = s.load(Ordering::Relaxed);
                let old = if p == 0 {
                    0
                } else {
                    (p - 1) * b + j as u64 + 1
                };
                assert!(
                    v == old || v == p * b + j as u64 + 1,
                    "phase {p} slot {j}: {v}"
                );
            }
            slots[k].store(p * b + k as u64 + 1, Ordering::Relaxed);
            ran.fetch_add(1, Ordering::Relaxed);
        };
        let close = |p: u32| {
            for (j, s) in slots.iter().enumerate() {
                let want = u64::from(p) * b + j as u64 + 1;
                assert_eq!(s.load(Ordering::Relaxed), want, "close {p}, slot {j}");
            }
            closed.lock().expect("not poisoned").push(p);
            p + 1 < rounds
        };
        std::thread::scope(|s| {
            for m in 0..members {
                let (ph, work, close) = (&ph, &work, &close);
                s.spawn(move || ph.run(m, work, close));
            }
        });
        (closed.into_inner().expect("not poisoned"), ran.into_inner())
    }

    /// Every phase closes once, in order, after all its blocks, for teams
    /// smaller and larger than the number of blocks.
    #[test]
    fn phases_close_in_order_after_all_blocks() {
        for (members, blocks) in [(1, 5), (2, 5), (3, 7), (8, 3), (4, 1)] {
            let (closed, ran) = run_phases(members, blocks, 300);
            assert_eq!(
                closed,
                (0..300).collect::<Vec<_>>(),
                "{members} on {blocks}"
            );
            assert_eq!(ran, 300 * blocks, "{members} on {blocks}");
        }
    }

    /// A member that is not running holds nothing up: one thread finishes
    /// the whole stretch before the others start, and they then return at
    /// once (what makes a descheduled member harmless).
    #[test]
    fn absent_members_do_not_hold_the_phases() {
        let ph = Phases::new(4, 4);
        let count = AtomicUsize::new(0);
        let work = |_: u32, _: usize| {
            count.fetch_add(1, Ordering::Relaxed);
        };
        let close = |p: u32| p + 1 < 50;
        std::thread::scope(|s| {
            s.spawn(|| ph.run(2, work, close))
                .join()
                .expect("the lone member finishes");
            assert_eq!(count.load(Ordering::Relaxed), 200);
            for m in [0, 1, 3] {
                let (ph, work) = (&ph, &work);
                s.spawn(move || ph.run(m, work, close));
            }
        });
        assert_eq!(count.into_inner(), 200);
    }

    /// A panicking block ends the stretch for everyone (no member waits for
    /// a phase that cannot close) and the panic reaches its thread.
    #[test]
    fn a_panic_ends_the_stretch() {
        let ph = Phases::new(3, 3);
        let work = |p: u32, k: usize| assert!(!(p == 5 && k == 1), "deliberate");
        let close = |_: u32| true;
        let panics = std::thread::scope(|s| {
            let hs: Vec<_> = (0..3)
                .map(|m| {
                    let ph = &ph;
                    s.spawn(move || ph.run(m, work, close))
                })
                .collect();
            hs.into_iter()
                .map(|h| h.join().is_err())
                .filter(|&e| e)
                .count()
        });
        assert_eq!(panics, 1);
    }

    /// A member claims its home segment's blocks first, in order, and then
    /// the other segments' (here alone, so it does them all): member 1 of 3
    /// over 8 blocks (segments 0–1, 2–4, 5–7) runs 2, 3, 4, then 5, 6, 7,
    /// then 0, 1, in every phase.
    #[test]
    fn a_member_claims_its_home_segment_first() {
        let ph = Phases::new(8, 3);
        let order = Mutex::new(Vec::new());
        let work = |p: u32, k: usize| order.lock().expect("not poisoned").push((p, k));
        ph.run(1, work, |p| p < 2);
        let want: Vec<(u32, usize)> = (0..3)
            .flat_map(|p| [2, 3, 4, 5, 6, 7, 0, 1].map(|k| (p, k)))
            .collect();
        assert_eq!(order.into_inner().expect("not poisoned"), want);
        // More members than blocks: one segment a block, no empty one.
        let ph = Phases::new(2, 5);
        let seen = Mutex::new(Vec::new());
        ph.run(
            4,
            |_, k| seen.lock().expect("not poisoned").push(k),
            |_| false,
        );
        assert_eq!(seen.into_inner().expect("not poisoned"), vec![0, 1]);
    }

    /// With the team twice as fast, almost every stretch runs as a team
    /// (the lone tries get rarer); when the team turns 5× slower than one
    /// thread (a loaded machine), the tuner switches within a few tries and
    /// then runs alone almost always.
    #[test]
    fn tuner_follows_the_faster_size() {
        let mut t = Tuner::default();
        let n = 4096;
        let run = |t: &mut Tuner, team_secs: f64, rounds: usize| {
            let mut teams = 0;
            for _ in 0..rounds {
                let team = t.team_next();
                teams += usize::from(team);
                t.record(team, n, 100, if team { team_secs } else { 1.0 });
            }
            teams
        };
        let idle = run(&mut t, 0.5, 1000);
        assert!(idle > 970, "{idle} of 1000 as a team");
        // The load arrives: a team now takes 5 s where one thread takes 1.
        let first = run(&mut t, 5.0, 300);
        let later = run(&mut t, 5.0, 1000);
        assert!(first < 20, "{first} of the first 300 as a team under load");
        assert!(later < 30, "{later} of 1000 as a team under load");
        assert!(t.stretch_steps(n) >= 4);
    }

    /// Runs `chunks` chunks through `t`, with the team and one thread at
    /// these rates (M particle-steps/s), each chunk's off by up to ±25 %
    /// (what 20 ms chunks showed under load): the choices made.
    fn drive(
        t: &mut Tuner,
        seed: &mut u64,
        team_rate: f64,
        solo_rate: f64,
        chunks: usize,
    ) -> Vec<bool> {
        let n = 4096;
        (0..chunks)
            .map(|_| {
                let team = t.team_next();
                *seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let noise = 0.75 + 0.5 * (*seed >> 11) as f64 / (1u64 << 53) as f64;
                let rate = if team { team_rate } else { solo_rate } * noise * 1e6;
                t.record(team, n, 100, n as f64 * 100.0 / rate);
                team
            })
            .collect()
    }

    fn teams(v: &[bool]) -> usize {
        v.iter().filter(|&&b| b).count()
    }

    /// A load change as measured at N = 4096 (idle 54 as a team, 34
    /// alone; under two busy processes 15 as a team, 19 alone), and the
    /// load's end: the tuner follows it through the noise, both ways.
    #[test]
    fn tuner_follows_a_mild_load_change_through_noise() {
        let mut t = Tuner::default();
        let mut seed = 12345u64;
        let idle = drive(&mut t, &mut seed, 54.0, 34.0, 1000);
        let first = drive(&mut t, &mut seed, 15.0, 19.0, 20);
        let loaded = drive(&mut t, &mut seed, 15.0, 19.0, 1000);
        let back = drive(&mut t, &mut seed, 54.0, 34.0, 1000);
        let (idle, first, loaded) = (teams(&idle), teams(&first), teams(&loaded));
        // The next scheduled try of the team comes at most 256 chunks on.
        let returned = back.iter().position(|&b| b).unwrap_or(back.len());
        // Margins: a wrong flip costs about 8 chunks before the next try,
        // and the noise flips a try now and then.
        assert!(idle > 950, "{idle} of 1000 idle chunks as a team");
        assert!(
            first < 10,
            "{first} of the first 20 loaded chunks as a team"
        );
        assert!(loaded < 50, "{loaded} of 1000 loaded chunks as a team");
        assert!(
            returned <= 256,
            "the team came back {returned} chunks after the load"
        );
        assert!(
            teams(&back) > 950,
            "{} of 1000 chunks as a team after the load",
            teams(&back)
        );
    }

    /// Team and one thread within a few per cent of each other (under load
    /// at N = 4096 the two ran at 14–23 and 15–20): the tuner keeps to one
    /// thread and tries the team now and then, instead of following the
    /// noise (each switch costs; with ties going to the team, 2-thread runs
    /// of the command fell to 0.82 of 1-thread ones).
    #[test]
    fn tuner_does_not_follow_noise_between_close_rates() {
        let mut t = Tuner::default();
        let mut seed = 777u64;
        let v = drive(&mut t, &mut seed, 18.0, 17.0, 1000);
        let switches = v.windows(2).filter(|w| w[0] != w[1]).count();
        assert!(switches < 60, "{switches} switches in 1000 chunks");
        assert!(teams(&v) < 100, "{} of 1000 chunks as a team", teams(&v));
    }
}
