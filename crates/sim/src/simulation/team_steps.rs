//! Stretches of unsampled steps on the thread team, one phase a step.

use std::sync::atomic::{AtomicU32, Ordering};

use super::Simulation;
use crate::forces::{self, Inputs};
use crate::integrator::Integrator;
use crate::neighbours;
use crate::potential::PairForce;
use crate::team;

impl Simulation {
    /// Up to `max` unsampled steps on a team of up to `team` threads of
    /// the current pool (see `crate::team`), one phase per step over the
    /// blocks of `neighbours::block_len`. Phase 0 drifts the first step;
    /// phase p ≥ 1 completes step `first + p − 1` (each block its forces
    /// and kick, [`forces::block_forces`], reading every block's positions)
    /// and drifts the next step of its own particles into the other of two
    /// position buffers, so no block writes what another may still read.
    /// The member that closes a phase decides from the blocks' max |Δu|²
    /// whether the list must be rebuilt; the team leaves before a sampled
    /// step (not drifted) or after the drift of a step that needs a
    /// rebuild. Returns the steps completed and, in the second case, that
    /// step's max |Δu|². Same arithmetic per particle as
    /// [`Simulation::one_step`], so the same bits, whoever runs which block.
    /// Two phases a step, not three (drift, cross pairs, forces): a
    /// phase's end waits for its slowest block, so each phase costs a tail
    /// of idle members (three phases reached 1.64× of one thread on 2).
    pub(super) fn team_steps<P: PairForce, I: Integrator>(
        &mut self,
        pot: P,
        integ: I,
        max: u64,
        team: usize,
    ) -> (u64, Option<f64>) {
        let n = self.xv.len();
        let (b, nb) = (neighbours::block_len(n), neighbours::blocks(n));
        let first = self.step + 1;
        // Steps before the next sampled one (which the team leaves to
        // `one_step`), at most `max`, and few enough to count phases in u32.
        let to_sample = self.sample_interval - first % self.sample_interval;
        let steps = max.min(to_sample % self.sample_interval).min(1 << 30);
        if steps == 0 {
            return (0, None);
        }
        self.xv_next.resize(n, [0.0; 4]);
        // Positions of even phases' reads (and odd phases' writes), and the
        // other buffer.
        let bufs = [
            team::Shared::new(&mut self.xv),
            team::Shared::new(&mut self.xv_next),
        ];
        let vel = team::Shared::new(&mut self.vel);
        let acc = team::Shared::new(&mut self.acc);
        let u = team::Shared::new(&mut self.u);
        let xf = team::Shared::new(self.fscratch.cross_for(&self.list));
        let mut slots = vec![0.0f64; nb];
        let slot = team::Shared::new(&mut slots);
        // The phase in which each block last completed its entries' forces.
        let done_in: Vec<AtomicU32> = (0..nb).map(|_| AtomicU32::new(u32::MAX)).collect();
        // (steps completed, max |Δu|² of a drifted step left to finish,
        // whether the newest positions are in `xv_next`).
        let result = std::sync::Mutex::new((steps, None, false));
        let phases = team::Phases::new(nb, team);
        let this = &*self;
        let list = &this.list;
        let rows = |c: usize| c * b..((c + 1) * b).min(n);
        // SAFETY (all the `Shared` accesses below): the slices outlive the
        // team (it ends inside this function). In phase p the buffer
        // bufs[p % 2] is only read, by every block; block c writes only its
        // own rows of bufs[(p + 1) % 2], vel, acc, u, its own
        // slots of xf and slot c, and reads another block's slots of xf only after that block has
        // published them (`done_in`, Release/Acquire) in this phase, which
        // no one writes again before the next. The phases order everything
        // else (`team::Phases::run`).
        let work = |p: u32, c: usize| {
            let r = rows(c);
            let (read, write) = (bufs[p as usize % 2], bufs[(p as usize + 1) % 2]);
            let (vc, ac) = unsafe { (vel.part(r.clone()), acc.part(r.clone())) };
            if p >= 1 {
                let inp = Inputs {
                    xv: unsafe { read.all() },
                    d: &this.d,
                    bx: this.box_at(first + u64::from(p) - 1),
                    kd: this.kd,
                };
                let finish = forces::finisher::<I, true>(integ, &this.d, this.model.dt);
                let out = unsafe { xf.part(list.out_range(c)) };
                let ready = list
                    .sources_of(c)
                    .iter()
                    .all(|&a| done_in[a as usize].load(Ordering::Acquire) == p);
                let incoming = if ready {
                    forces::Incoming::Ready(xf)
                } else {
                    forces::Incoming::Compute
                };
                forces::block_forces(pot, &inp, list, r.start, c, out, incoming, vc, ac, &finish);
                // Block c's cross slots are complete for this phase: a later
                // block may read them.
                done_in[c].store(p, Ordering::Release);
            }
            if u64::from(p) < steps {
                let ds = this.drift_step(first + u64::from(p));
                let (src, dst, uc) =
                    unsafe { (read.all(), write.part(r.clone()), u.part(r.clone())) };
                let m = ds.apply_from(integ, &src[r], dst, vc, ac, uc);
                unsafe { slot.part(c..c + 1)[0] = m };
            }
        };
        let close = |p: u32| -> bool {
            let t = std::time::Instant::now();
            let p64 = u64::from(p);
            let more = if p64 < steps {
                // SAFETY: every block of the phase is done; nobody
                // writes the slots until the next phase.
                let max_u2 = unsafe { slot.all() }.iter().copied().fold(0.0, f64::max);
                let rebuild = this.needs_rebuild(first + p64, max_u2);
                if rebuild {
                    *result
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner) =
                        (p64, Some(max_u2), p.is_multiple_of(2));
                }
                !rebuild
            } else {
                // The last step is complete, its positions in the buffer
                // this phase read.
                *result
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner) = (steps, None, p % 2 == 1);
                false
            };
            crate::profile::add_serial(t);
            more
        };
        // The calling worker and team − 1 spawned jobs that idle workers
        // take. A job no worker took by the end of the stretch is run by
        // the caller while it waits for the scope, and returns at once: a
        // worker the scheduler has not run holds nothing up (a broadcast
        // would wait for every worker to run its part).
        rayon::scope(|sc| {
            for m in 1..team {
                let (phases, work, close) = (&phases, &work, &close);
                sc.spawn(move |_| phases.run(m, work, close));
            }
            phases.run(0, work, close);
        });
        let (done, drifted, in_next) = result
            .into_inner()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if in_next {
            std::mem::swap(&mut self.xv, &mut self.xv_next);
        }
        self.step += done;
        (done, drifted)
    }
}
