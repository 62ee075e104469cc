//! Stepping: chunks of steps on the whole pool or alone (whichever the
//! tuner measured faster), the one-thread walk's steps, and the samples.

use rayon::prelude::*;

use super::{Potential, Simulation};
use crate::forces::{self, Inputs, PairSums};
use crate::integrator::{HeunVerlet, Integrator};
use crate::lees_edwards::LeesEdwards;
use crate::neighbours::{self, CHUNK};
use crate::observables::Sample;
use crate::potential::PairForce;

impl Simulation {
    /// Runs at most `max_steps` steps; true when the run is complete.
    /// Callers loop over it to report progress and checkpoint in between;
    /// how the run is cut into calls does not change any result.
    pub fn advance(&mut self, max_steps: u64) -> bool {
        // A team member beyond the cores this process may use adds nothing
        // but waits for members preempted while holding a block, and one
        // beyond the blocks has nothing to do: the team is at most both (a
        // pool may be larger; its other workers sit the stretch out).
        static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
        let cores =
            *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |c| c.get()));
        let blocks = neighbours::blocks(self.xv.len());
        self.advance_with_team(
            max_steps,
            rayon::current_num_threads().min(cores).min(blocks),
        )
    }

    /// With `on`, a stretch the engine would run on one thread runs on
    /// the thread team's path with a team of one (blocks, cross buffer,
    /// second position buffer) instead of the one-thread walk: the same
    /// bits, a different cost. For measuring what the team's path costs a
    /// thread (the throughput bench's `1t`), not for production.
    #[doc(hidden)]
    pub fn team_path_always(&mut self, on: bool) {
        self.team_always = on;
    }

    /// [`Simulation::advance`] with at most `team` threads in the step team
    /// (1: none); the results do not depend on it.
    pub(super) fn advance_with_team(&mut self, max_steps: u64, team: usize) -> bool {
        let k = max_steps.min(self.total_steps - self.step);
        match self.pot {
            Potential::Harmonic(p) => self.run_steps(p, HeunVerlet, k, team),
            Potential::Power(p) => self.run_steps(p, HeunVerlet, k, team),
        }
        self.step == self.total_steps
    }

    /// `k` steps in chunks of ~20 ms, each run either on the whole pool
    /// (thread team, parallel loops) or on this run's own 1-thread pool,
    /// whichever `team::Tuner` measured faster. On a loaded machine any
    /// parallel section (the team's phases, but also rayon's fork-joins of
    /// the sampled steps and list rebuilds) can wait for a preempted thread;
    /// timing whole chunks, the tuner sees all of that. The bits are the
    /// same on either pool.
    ///
    /// A run of chunks with the same choice enters its pool once. Entering
    /// the 1-thread pool per chunk cost a lone thread up to a third of its
    /// share beside two busy processes: a 2-thread `jamming sim` forced to
    /// run every chunk alone took 3.4–4.8 s where a 1-thread one took
    /// 3.4–3.7 s (4.5–5.1 s against 3.1–3.8 s entering from a fresh thread
    /// per chunk), and 3.5–4.3 s against 3.3–4.3 s entering once per call.
    pub(super) fn run_steps<P: PairForce, I: Integrator>(
        &mut self,
        pot: P,
        integ: I,
        k: u64,
        team: usize,
    ) {
        // Each run of chunks runs on a pool worker: parallel loops started
        // from there skip the inject-and-block round trip of an outside
        // thread.
        if team <= 1 {
            rayon::scope(|_| self.plain_steps(pot, integ, k, team));
            return;
        }
        if k == 0 {
            // No chunk: ask the tuner nothing (a choice is a chunk timed).
            return;
        }
        let mut left = k;
        let mut whole = self.tuner.team_next();
        while left > 0 {
            let solo = if whole { None } else { self.solo_pool() };
            let (done, next) = match solo {
                Some(pool) => pool.install(|| self.tuned_chunks(pot, integ, left, whole, team)),
                None => rayon::scope(|_| self.tuned_chunks(pot, integ, left, whole, team)),
            };
            left -= done;
            whole = next;
        }
    }

    /// Timed chunks of up to `k` steps while the tuner chooses `whole` (its
    /// choice for the first is made): on a team of up to `team`, or alone.
    /// Returns the steps done, and the choice for the chunk after them
    /// (made only if steps are left).
    pub(super) fn tuned_chunks<P: PairForce, I: Integrator>(
        &mut self,
        pot: P,
        integ: I,
        k: u64,
        whole: bool,
        team: usize,
    ) -> (u64, bool) {
        let n = self.xv.len();
        let size = if whole { team } else { 1 };
        let mut done = 0;
        loop {
            let chunk = (k - done).min(self.tuner.stretch_steps(n));
            let t = std::time::Instant::now();
            self.plain_steps(pot, integ, chunk, size);
            self.tuner
                .record(whole, n, chunk, t.elapsed().as_secs_f64());
            done += chunk;
            if done == k {
                return (done, whole);
            }
            let next = self.tuner.team_next();
            if next != whole {
                return (done, next);
            }
        }
    }

    /// This run's 1-thread pool, started on first use (`None` if the OS
    /// refuses a thread: then the steps run on the current pool's thread
    /// with the team of one, still correct).
    pub(super) fn solo_pool(&mut self) -> Option<std::sync::Arc<rayon::ThreadPool>> {
        if self.solo.is_none() {
            self.solo = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .ok()
                .map(std::sync::Arc::new);
        }
        self.solo.clone()
    }

    /// `k` steps with a team of up to `team` threads: the team takes the
    /// stretches between samples and rebuilds, `one_step` the rest.
    pub(super) fn plain_steps<P: PairForce, I: Integrator>(
        &mut self,
        pot: P,
        integ: I,
        k: u64,
        team: usize,
    ) {
        let mut left = k;
        while left > 0 {
            if team > 1 || self.team_always {
                let (done, drifted) = self.team_steps(pot, integ, left, team.max(1));
                left -= done;
                if let Some(max_u2) = drifted {
                    // The team stopped after drifting a step that needs a
                    // list rebuild: finish that step here.
                    self.finish_step(pot, integ, max_u2);
                    left -= 1;
                    continue;
                }
                if left == 0 {
                    break;
                }
            }
            // A step the team does not take (a sampled one), or no team.
            self.one_step(pot, integ);
            left -= 1;
        }
    }

    pub(super) fn one_step<P: PairForce, I: Integrator>(&mut self, pot: P, integ: I) {
        // Drift: new positions, predicted velocities, affine-relative
        // displacement; max |Δu|² per fixed chunk (max is order-free).
        let ds = self.drift_step(self.step + 1);
        let max_u2 = self
            .xv
            .par_chunks_mut(CHUNK)
            .zip(self.vel.par_chunks_mut(CHUNK))
            .zip(self.acc.par_chunks(CHUNK).zip(self.u.par_chunks_mut(CHUNK)))
            .map(|((xc, vc), (ac, uc))| ds.apply(integ, xc, vc, ac, uc))
            .reduce(|| 0.0, f64::max);
        self.finish_step(pot, integ, max_u2);
    }

    /// The rest of a step whose drift is done: count it, rebuild the list if
    /// needed, forces and kick, and the sample if one is due.
    pub(super) fn finish_step<P: PairForce, I: Integrator>(
        &mut self,
        pot: P,
        integ: I,
        max_u2: f64,
    ) {
        let dt = self.model.dt;
        let next = self.step + 1;
        let bx = self.box_at(next);
        let rebuild = self.needs_rebuild(next, max_u2);
        self.step = next;
        if rebuild {
            self.rebuild(&bx);
        }
        let sample = next.is_multiple_of(self.sample_interval);
        let inp = Inputs {
            xv: &self.xv,
            d: &self.d,
            bx,
            kd: self.kd,
        };
        if sample {
            let sums = forces::evaluate::<P, I, true, true>(
                pot,
                integ,
                inp,
                &self.list,
                &mut self.vel,
                &mut self.acc,
                &mut self.fscratch,
                dt,
            );
            self.record(&bx, &sums);
        } else {
            forces::evaluate::<P, I, true, false>(
                pot,
                integ,
                inp,
                &self.list,
                &mut self.vel,
                &mut self.acc,
                &mut self.fscratch,
                dt,
            );
        }
    }

    pub(super) fn record(&mut self, bx: &LeesEdwards, sums: &PairSums) {
        let gdot = self.point.gdot;
        let half = 0.5 * self.l;
        let kin: Vec<[f64; 3]> = self
            .xv
            .par_chunks(CHUNK)
            .zip(self.vel.par_chunks(CHUNK).zip(self.d.par_chunks(CHUNK)))
            .map(|(xc, (vc, dc))| {
                let mut s = [0.0; 3];
                for k in 0..xc.len() {
                    let m = dc[k] * dc[k];
                    let vx = vc[k][0] - gdot * (xc[k][1] - half);
                    let vy = vc[k][1];
                    s[0] += m * vx * vx;
                    s[1] += m * vy * vy;
                    s[2] += m * vx * vy;
                }
                s
            })
            .collect();
        let t = std::time::Instant::now();
        let mut pkin = [0.0; 3];
        for s in &kin {
            for c in 0..3 {
                pkin[c] += s[c];
            }
        }
        let area = bx.l * bx.l;
        let n = self.xv.len() as f64;
        let sample = Sample {
            step: self.step,
            strain: self.strain_at(self.step),
            pel: sums.el.map(|v| 0.5 * v / area),
            pkin: pkin.map(|v| v / area),
            pdis: sums.dis.map(|v| 0.5 * v / area),
            energy: 0.5 * sums.energy / n,
            z: sums.contacts as f64 / n,
        };
        self.samples.push(&sample);
        crate::profile::add_serial(t);
    }
}
