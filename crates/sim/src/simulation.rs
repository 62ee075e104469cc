//! One run: a [`RunSpec`] turned into a stepping engine.

use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{Rng, SeedableRng};
use rayon::prelude::*;

use crate::checkpoint::Checkpoint;
use crate::configuration::{Configuration, Init};
use crate::forces::{self, Inputs, PairSums};
use crate::integrator::{HeunVerlet, Integrator};
use crate::lees_edwards::LeesEdwards;
use crate::model::{Model, ModelError, StatePoint};
use crate::neighbours::{self, CHUNK, CellGrid, VerletList};
use crate::observables::{Sample, TimeSeries};
use crate::potential::{Harmonic, PairForce, PowerLaw};
use crate::team;
use crate::units;
use std::sync::atomic::{AtomicU32, Ordering};

/// Verlet skin (in d_s). Larger means fewer rebuilds but more pairs checked
/// per step. At N = 4096, φ = 0.8434, γ̇ = 1e-4 (CPU-time rates): 0.15 and 0.2
/// within 4 %, 0.25 ~5 % slower, 0.3 ~10 % slower.
pub const SKIN: f64 = 0.2;
/// Re-sort particles spatially every this many list builds (cache locality).
pub const RESORT_EVERY: u64 = 10;

/// Errors of building or resuming a run; each names the offending field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("initial configuration, {field}: {reason}")]
    Configuration { field: String, reason: String },
    #[error("{field}: the run asks for {spec} but {source_name} has {found}")]
    Mismatch {
        field: &'static str,
        spec: String,
        found: String,
        source_name: &'static str,
    },
    #[error(
        "box side L = {l} is smaller than two interaction ranges (needs >= {needed}); use more particles or a lower phi"
    )]
    BoxTooSmall { l: f64, needed: f64 },
    #[error("run length: {0}")]
    Length(String),
    #[error("sample_every = {0}: must be finite and > 0")]
    SampleEvery(f64),
}

/// How long a run is: strain *added* by this run, or a number of steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Length {
    Strain(f64),
    Steps(u64),
}

/// Everything that defines a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    pub model: Model,
    pub point: StatePoint,
    pub init: Init,
    pub length: Length,
    /// Strain between samples (default 1e-3), rounded to a whole number of
    /// steps (≥ 1). At γ̇ = 0 it is read as a time interval (strain does not
    /// advance). `Length::Strain` is rounded to whole steps the same way.
    pub sample_every: f64,
}

impl RunSpec {
    /// Default sampling interval in strain.
    pub const DEFAULT_SAMPLE_EVERY: f64 = 1e-3;

    /// A spec with the default sampling interval.
    #[must_use]
    pub fn new(model: Model, point: StatePoint, init: Init, length: Length) -> Self {
        RunSpec {
            model,
            point,
            init,
            length,
            sample_every: Self::DEFAULT_SAMPLE_EVERY,
        }
    }

    /// Steps in the whole run.
    pub fn total_steps(&self) -> Result<u64, SimError> {
        match self.length {
            Length::Steps(k) => Ok(k),
            Length::Strain(s) => {
                if !(s.is_finite() && s >= 0.0) {
                    return Err(SimError::Length(format!(
                        "strain {s} must be finite and >= 0"
                    )));
                }
                if self.point.gdot <= 0.0 {
                    return Err(SimError::Length(
                        "a strain length needs gdot > 0; give a number of steps".into(),
                    ));
                }
                let k = (s / (self.point.gdot * self.model.dt)).round();
                if k > 1e15 {
                    return Err(SimError::Length(format!("strain {s} needs {k} steps")));
                }
                Ok(k as u64)
            }
        }
    }

    /// Steps between samples (at least 1).
    pub fn sample_interval(&self) -> Result<u64, SimError> {
        let s = self.sample_every;
        if !(s.is_finite() && s > 0.0) {
            return Err(SimError::SampleEvery(s));
        }
        let per_step = if self.point.gdot > 0.0 {
            self.point.gdot * self.model.dt
        } else {
            self.model.dt
        };
        Ok(((s / per_step).round() as u64).max(1))
    }
}

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub step: u64,
    pub total_steps: u64,
    /// Accumulated strain (including the initial configuration's).
    pub strain: f64,
}

/// Forces and pair sums of the current state, from the list or by brute
/// force: what the neighbour-list test compares.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceCheck {
    /// Force on each particle, original particle order.
    pub force: Vec<[f64; 2]>,
    /// Pair sums (each pair counted twice).
    pub sums: PairSums,
}

#[derive(Debug, Clone, Copy)]
enum Potential {
    Harmonic(Harmonic),
    Power(PowerLaw),
}

/// What the drift to a given step needs besides the particles' state.
#[derive(Debug, Clone, Copy)]
struct DriftStep {
    /// The box of the step drifted to (its offset wraps the crossings).
    bx: LeesEdwards,
    /// γ̇Δt: the affine flow's x displacement per unit height.
    affine_dx: f64,
    half: f64,
    dt: f64,
}

impl DriftStep {
    /// Drifts the particles of `xc` (positions, predicted velocities) from
    /// their v, a; updates the affine-relative displacement u (measured
    /// from the height before the step, unwrapped) and, on a boundary
    /// crossing, v_x. Returns max |u|² (max is order-free).
    #[inline(always)]
    fn apply<I: Integrator>(
        &self,
        integ: I,
        xc: &mut [[f64; 4]],
        vc: &mut [[f64; 2]],
        ac: &[[f64; 2]],
        uc: &mut [[f64; 2]],
    ) -> f64 {
        let mut m = 0.0f64;
        for k in 0..xc.len() {
            xc[k] = self.one(integ, xc[k], &mut vc[k], ac[k], &mut uc[k], &mut m);
        }
        m
    }

    /// [`DriftStep::apply`] reading the particles from `src` and writing
    /// them to `dst` (the thread team's two position buffers): the same
    /// arithmetic, without a copy first.
    #[inline(always)]
    fn apply_from<I: Integrator>(
        &self,
        integ: I,
        src: &[[f64; 4]],
        dst: &mut [[f64; 4]],
        vc: &mut [[f64; 2]],
        ac: &[[f64; 2]],
        uc: &mut [[f64; 2]],
    ) -> f64 {
        let mut m = 0.0f64;
        for k in 0..dst.len() {
            dst[k] = self.one(integ, src[k], &mut vc[k], ac[k], &mut uc[k], &mut m);
        }
        m
    }

    /// One particle's drift: its new record, v_x and u updated, `m` the
    /// running max |u|².
    #[inline(always)]
    fn one<I: Integrator>(
        &self,
        integ: I,
        p: [f64; 4],
        v: &mut [f64; 2],
        a: [f64; 2],
        u: &mut [f64; 2],
        m: &mut f64,
    ) -> [f64; 4] {
        let (disp, vp) = integ.drift(*v, a, self.dt);
        let y_ref = p[1] - u[1];
        u[0] += disp[0] - self.affine_dx * (y_ref - self.half);
        u[1] += disp[1];
        *m = m.max(u[0] * u[0] + u[1] * u[1]);
        let (mut x, mut y) = (p[0] + disp[0], p[1] + disp[1]);
        let mut vx = [v[0], vp[0]];
        self.bx.wrap(&mut x, &mut y, &mut vx);
        v[0] = vx[0];
        [x, y, vx[1], vp[1]]
    }
}

/// A run in progress. Internal particle order is spatially sorted; every
/// public view is in the original order.
#[derive(Debug, Clone)]
pub struct Simulation {
    model: Model,
    point: StatePoint,
    pot: Potential,
    kd: f64,
    l: f64,
    strain0: f64,
    d_max: f64,
    total_steps: u64,
    sample_interval: u64,
    step: u64,
    build_step: u64,
    builds: u64,
    /// x, y, ṽ_x, ṽ_y (ṽ: the predicted velocity of the last force call).
    xv: Vec<[f64; 4]>,
    /// The thread team's second position buffer (see `team_steps`): not
    /// part of the state.
    xv_next: Vec<[f64; 4]>,
    vel: Vec<[f64; 2]>,
    acc: Vec<[f64; 2]>,
    /// Displacement relative to the affine flow since the last build.
    u: Vec<[f64; 2]>,
    d: Vec<f64>,
    id: Vec<u32>,
    list: VerletList,
    grid: Option<CellGrid>,
    /// Partial forces of a force evaluation (see `forces::evaluate`).
    fscratch: forces::Scratch,
    /// Whole pool or one thread per chunk of steps; changes no result.
    tuner: team::Tuner,
    /// The 1-thread pool of the chunks the tuner runs alone.
    solo: Option<std::sync::Arc<rayon::ThreadPool>>,
    /// Runs one-thread stretches on the team path too (a team of one);
    /// see [`Simulation::team_path_always`].
    team_always: bool,
    samples: TimeSeries,
}

fn uniform(rng: &mut Xoshiro256PlusPlus) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

fn cfg_err(field: impl Into<String>, reason: impl Into<String>) -> SimError {
    SimError::Configuration {
        field: field.into(),
        reason: reason.into(),
    }
}

impl Simulation {
    /// Validates the spec and prepares the initial state (list built, a(0)
    /// computed).
    pub fn new(spec: RunSpec) -> Result<Self, SimError> {
        spec.model.validate()?;
        spec.point.validate()?;
        let total_steps = spec.total_steps()?;
        let sample_interval = spec.sample_interval()?;
        let n = spec.point.n;
        let gdot = spec.point.gdot;
        let cfg = match spec.init {
            Init::Random { seed } => {
                let l = spec.model.box_side(n, spec.point.phi);
                let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
                let mut c = Configuration {
                    l,
                    strain: 0.0,
                    ..Configuration::default()
                };
                for i in 0..n {
                    let x = (l * uniform(&mut rng)).min(l * (1.0 - f64::EPSILON));
                    let y = (l * uniform(&mut rng)).min(l * (1.0 - f64::EPSILON));
                    c.x.push(x);
                    c.y.push(y);
                    c.vx.push(gdot * (y - 0.5 * l));
                    c.vy.push(0.0);
                    c.d.push(if i < n / 2 {
                        units::D_SMALL
                    } else {
                        units::D_SMALL * spec.model.size_ratio
                    });
                }
                c
            }
            Init::From(c) => {
                Self::check_configuration(&c)?;
                if c.len() != n {
                    return Err(SimError::Mismatch {
                        field: "n",
                        spec: n.to_string(),
                        found: c.len().to_string(),
                        source_name: "the initial configuration",
                    });
                }
                let phi = c.phi();
                // φ computed from the file's diameters and L differs from the
                // requested φ by rounding only when they describe the same box.
                if (phi - spec.point.phi).abs() > 1e-9 * spec.point.phi {
                    return Err(SimError::Mismatch {
                        field: "phi",
                        spec: spec.point.phi.to_string(),
                        found: phi.to_string(),
                        source_name: "the initial configuration",
                    });
                }
                c
            }
        };
        let mut sim = Self::empty(&spec.model, &spec.point, &cfg, total_steps, sample_interval)?;
        let bx = LeesEdwards::new(sim.l, sim.strain0, gdot);
        for i in 0..n {
            let (mut x, mut y) = (cfg.x[i], cfg.y[i]);
            let mut vx = [cfg.vx[i]];
            bx.wrap(&mut x, &mut y, &mut vx);
            if !(0.0..sim.l).contains(&x) || !(0.0..sim.l).contains(&y) {
                return Err(cfg_err(
                    format!("row {}", i + 1),
                    "position more than one box side outside the box",
                ));
            }
            sim.xv.push([x, y, vx[0], cfg.vy[i]]);
            sim.vel.push([vx[0], cfg.vy[i]]);
        }
        // The engine holds its own copy now; free this one before the list
        // build so the peak memory is not the sum of both.
        drop(cfg);
        sim.rebuild(&bx);
        sim.initial_force(&bx);
        Ok(sim)
    }

    fn check_configuration(c: &Configuration) -> Result<(), SimError> {
        if !(c.l.is_finite() && c.l > 0.0) {
            return Err(cfg_err("L", format!("{} must be finite and > 0", c.l)));
        }
        if !c.strain.is_finite() {
            return Err(cfg_err("strain", format!("{} must be finite", c.strain)));
        }
        let n = c.x.len();
        for (name, col) in [("y", &c.y), ("vx", &c.vx), ("vy", &c.vy), ("d", &c.d)] {
            if col.len() != n {
                return Err(cfg_err(
                    name,
                    format!("{} values for {n} particles", col.len()),
                ));
            }
        }
        for i in 0..n {
            for (name, v) in [
                ("x", c.x[i]),
                ("y", c.y[i]),
                ("vx", c.vx[i]),
                ("vy", c.vy[i]),
            ] {
                if !v.is_finite() {
                    return Err(cfg_err(
                        format!("row {}, {name}", i + 1),
                        format!("{v} is not finite"),
                    ));
                }
            }
            if !(c.d[i].is_finite() && c.d[i] > 0.0) {
                return Err(cfg_err(
                    format!("row {}, d", i + 1),
                    format!("{} must be finite and > 0", c.d[i]),
                ));
            }
        }
        Ok(())
    }

    /// Engine with scalars set and particle arrays empty (filled by callers).
    fn empty(
        model: &Model,
        point: &StatePoint,
        cfg: &Configuration,
        total_steps: u64,
        sample_interval: u64,
    ) -> Result<Self, SimError> {
        let n = point.n;
        let d_max = cfg.d.iter().copied().fold(0.0, f64::max);
        let needed = 2.0 * (d_max + SKIN);
        if cfg.l < needed {
            return Err(SimError::BoxTooSmall { l: cfg.l, needed });
        }
        let pot = if model.alpha.to_bits() == 2.0f64.to_bits() {
            Potential::Harmonic(Harmonic)
        } else {
            Potential::Power(PowerLaw { alpha: model.alpha })
        };
        Ok(Simulation {
            model: *model,
            point: *point,
            pot,
            kd: model.kd(),
            l: cfg.l,
            strain0: cfg.strain,
            d_max,
            total_steps,
            sample_interval,
            step: 0,
            build_step: 0,
            builds: 0,
            xv: Vec::with_capacity(n),
            xv_next: Vec::new(),
            vel: Vec::with_capacity(n),
            acc: vec![[0.0; 2]; n],
            u: vec![[0.0; 2]; n],
            d: cfg.d.clone(),
            id: (0..n as u32).collect(),
            list: VerletList::default(),
            grid: CellGrid::new(cfg.l, d_max + SKIN),
            fscratch: forces::Scratch::default(),
            tuner: team::Tuner::default(),
            solo: None,
            team_always: false,
            samples: TimeSeries::default(),
        })
    }

    /// Resumes a run from a checkpoint taken by [`Simulation::checkpoint`];
    /// the continuation is bit-identical to the uninterrupted run.
    pub fn resume(spec: RunSpec, ck: Checkpoint) -> Result<Self, SimError> {
        spec.model.validate()?;
        spec.point.validate()?;
        let total_steps = spec.total_steps()?;
        let sample_interval = spec.sample_interval()?;
        let mismatch = |field: &'static str, spec: String, found: String| SimError::Mismatch {
            field,
            spec,
            found,
            source_name: "the checkpoint",
        };
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
        let m = &spec.model;
        let p = &spec.point;
        for (field, a, b) in [
            ("phi", p.phi, ck.phi),
            ("gdot", p.gdot, ck.gdot),
            ("alpha", m.alpha, ck.alpha),
            ("q", m.q, ck.q),
            ("size_ratio", m.size_ratio, ck.size_ratio),
            ("dt", m.dt, ck.dt),
        ] {
            if !same(a, b) {
                return Err(mismatch(field, a.to_string(), b.to_string()));
            }
        }
        if p.n as u64 != ck.n {
            return Err(mismatch("n", p.n.to_string(), ck.n.to_string()));
        }
        if total_steps != ck.total_steps {
            return Err(mismatch(
                "length",
                total_steps.to_string(),
                ck.total_steps.to_string(),
            ));
        }
        if sample_interval != ck.sample_interval {
            return Err(mismatch(
                "sample_every",
                sample_interval.to_string(),
                ck.sample_interval.to_string(),
            ));
        }
        if let Init::From(c) = &spec.init
            && (!same(c.l, ck.l) || !same(c.strain, ck.strain0))
        {
            return Err(mismatch(
                "init",
                format!("L={} strain={}", c.l, c.strain),
                format!("L={} strain={}", ck.l, ck.strain0),
            ));
        }
        let n = p.n;
        let cols = [
            &ck.x, &ck.y, &ck.vx, &ck.vy, &ck.ax, &ck.ay, &ck.ux, &ck.uy, &ck.d,
        ];
        if cols.iter().any(|c| c.len() != n)
            || ck.id.len() != n
            || ck.list_start.len() != n + 1
            || ck.list_start[n] as usize != ck.list_j.len()
            || ck.list_j.iter().any(|&j| j as usize >= n)
            || ck.list_start.windows(2).any(|w| w[0] > w[1])
            || !ck.list_start.windows(2).enumerate().all(|(i, w)| {
                ck.list_j[w[0] as usize..w[1] as usize]
                    .iter()
                    .all(|&j| j as usize > i)
            })
            || ck.step > ck.total_steps
        {
            return Err(mismatch(
                "arrays",
                "consistent lengths".into(),
                "inconsistent ones".into(),
            ));
        }
        let cfg = Configuration {
            l: ck.l,
            strain: ck.strain0,
            d: ck.d.clone(),
            ..Configuration::default()
        };
        let mut sim = Self::empty(m, p, &cfg, total_steps, sample_interval)?;
        sim.step = ck.step;
        sim.build_step = ck.build_step;
        sim.builds = ck.builds;
        sim.id = ck.id;
        for i in 0..n {
            sim.xv.push([ck.x[i], ck.y[i], ck.vx[i], ck.vy[i]]);
            sim.vel.push([ck.vx[i], ck.vy[i]]);
            sim.acc[i] = [ck.ax[i], ck.ay[i]];
            sim.u[i] = [ck.ux[i], ck.uy[i]];
        }
        sim.list = VerletList::from_rows(ck.list_start, ck.list_j);
        sim.samples = ck.samples;
        Ok(sim)
    }

    /// The full state; see [`Checkpoint`].
    #[must_use]
    pub fn checkpoint(&self) -> Checkpoint {
        let col = |f: &dyn Fn(usize) -> f64| (0..self.xv.len()).map(f).collect::<Vec<f64>>();
        Checkpoint {
            n: self.point.n as u64,
            phi: self.point.phi,
            gdot: self.point.gdot,
            alpha: self.model.alpha,
            q: self.model.q,
            size_ratio: self.model.size_ratio,
            dt: self.model.dt,
            l: self.l,
            strain0: self.strain0,
            total_steps: self.total_steps,
            sample_interval: self.sample_interval,
            step: self.step,
            build_step: self.build_step,
            builds: self.builds,
            x: col(&|i| self.xv[i][0]),
            y: col(&|i| self.xv[i][1]),
            vx: col(&|i| self.vel[i][0]),
            vy: col(&|i| self.vel[i][1]),
            ax: col(&|i| self.acc[i][0]),
            ay: col(&|i| self.acc[i][1]),
            ux: col(&|i| self.u[i][0]),
            uy: col(&|i| self.u[i][1]),
            d: self.d.clone(),
            id: self.id.clone(),
            list_start: self.list.start.clone(),
            list_j: self.list.j.clone(),
            samples: self.samples.clone(),
        }
    }

    fn strain_at(&self, step: u64) -> f64 {
        self.strain0 + step as f64 * self.point.gdot * self.model.dt
    }

    fn inputs(&self, bx: LeesEdwards) -> Inputs<'_> {
        Inputs {
            xv: &self.xv,
            d: &self.d,
            bx,
            kd: self.kd,
        }
    }

    fn rebuild(&mut self, bx: &LeesEdwards) {
        if self.builds.is_multiple_of(RESORT_EVERY)
            && let Some(g) = self.grid.as_mut()
        {
            g.bin(&self.xv);
            let order = g.order();
            permute(&mut self.xv, order);
            permute(&mut self.vel, order);
            permute(&mut self.acc, order);
            permute(&mut self.d, order);
            permute(&mut self.id, order);
        }
        neighbours::build(&mut self.list, &mut self.grid, &self.xv, &self.d, bx, SKIN);
        self.u.par_iter_mut().for_each(|u| *u = [0.0; 2]);
        self.builds += 1;
        self.build_step = self.step;
    }

    fn initial_force(&mut self, bx: &LeesEdwards) {
        let inp = Inputs {
            xv: &self.xv,
            d: &self.d,
            bx: *bx,
            kd: self.kd,
        };
        match self.pot {
            Potential::Harmonic(p) => {
                forces::evaluate::<_, _, false, false>(
                    p,
                    HeunVerlet,
                    inp,
                    &self.list,
                    &mut self.vel,
                    &mut self.acc,
                    &mut self.fscratch,
                    self.model.dt,
                );
            }
            Potential::Power(p) => {
                forces::evaluate::<_, _, false, false>(
                    p,
                    HeunVerlet,
                    inp,
                    &self.list,
                    &mut self.vel,
                    &mut self.acc,
                    &mut self.fscratch,
                    self.model.dt,
                );
            }
        }
    }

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
    fn advance_with_team(&mut self, max_steps: u64, team: usize) -> bool {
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
    fn run_steps<P: PairForce, I: Integrator>(&mut self, pot: P, integ: I, k: u64, team: usize) {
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
    fn tuned_chunks<P: PairForce, I: Integrator>(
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
    fn solo_pool(&mut self) -> Option<std::sync::Arc<rayon::ThreadPool>> {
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
    fn plain_steps<P: PairForce, I: Integrator>(&mut self, pot: P, integ: I, k: u64, team: usize) {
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

    fn box_at(&self, step: u64) -> LeesEdwards {
        LeesEdwards::new(self.l, self.strain_at(step), self.point.gdot)
    }

    fn drift_step(&self, step: u64) -> DriftStep {
        DriftStep {
            bx: self.box_at(step),
            affine_dx: self.point.gdot * self.model.dt,
            half: 0.5 * self.l,
            dt: self.model.dt,
        }
    }

    /// The skin criterion (stated and proved in `neighbours`) for the step
    /// `next` given the largest affine-relative displacement².
    fn needs_rebuild(&self, next: u64, max_u2: f64) -> bool {
        let m = max_u2.sqrt();
        let dgamma = self.point.gdot * (next - self.build_step) as f64 * self.model.dt;
        2.0 * m + dgamma * (self.d_max + 2.0 * m) >= SKIN
    }

    fn one_step<P: PairForce, I: Integrator>(&mut self, pot: P, integ: I) {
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
    fn finish_step<P: PairForce, I: Integrator>(&mut self, pot: P, integ: I, max_u2: f64) {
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
    /// (The previous team ran three phases a step, drift, cross pairs and
    /// forces; a phase's end waits for its slowest block, so each phase
    /// cost a tail of idle members, and at 2 threads it reached 1.64× of
    /// one thread where the engine before it reached 1.77×, issue 18.)
    fn team_steps<P: PairForce, I: Integrator>(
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

    fn record(&mut self, bx: &LeesEdwards, sums: &PairSums) {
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

    /// Where the run stands.
    #[must_use]
    pub fn progress(&self) -> Progress {
        Progress {
            step: self.step,
            total_steps: self.total_steps,
            strain: self.strain_at(self.step),
        }
    }

    /// The samples so far.
    #[must_use]
    pub fn samples(&self) -> &TimeSeries {
        &self.samples
    }

    /// The current configuration, original particle order.
    #[must_use]
    pub fn configuration(&self) -> Configuration {
        let n = self.xv.len();
        let mut c = Configuration {
            l: self.l,
            strain: self.strain_at(self.step),
            x: vec![0.0; n],
            y: vec![0.0; n],
            vx: vec![0.0; n],
            vy: vec![0.0; n],
            d: vec![0.0; n],
        };
        for k in 0..n {
            let i = self.id[k] as usize;
            c.x[i] = self.xv[k][0];
            c.y[i] = self.xv[k][1];
            c.vx[i] = self.vel[k][0];
            c.vy[i] = self.vel[k][1];
            c.d[i] = self.d[k];
        }
        c
    }

    /// Heap bytes the engine holds, by part (capacities): where its memory
    /// goes.
    #[doc(hidden)]
    #[must_use]
    pub fn heap_bytes(&self) -> Vec<(&'static str, usize)> {
        fn b<T>(v: &Vec<T>) -> usize {
            v.capacity() * std::mem::size_of::<T>()
        }
        let mut out = vec![
            ("positions", b(&self.xv)),
            ("positions next", b(&self.xv_next)),
            ("velocities", b(&self.vel)),
            ("accelerations", b(&self.acc)),
            ("displacements", b(&self.u)),
            ("diameters", b(&self.d)),
            ("ids", b(&self.id)),
        ];
        out.extend(self.list.heap_bytes());
        out.push(("cells", self.grid.as_ref().map_or(0, CellGrid::heap_bytes)));
        let f = &self.fscratch;
        out.push(("force sums", b(&f.local)));
        out.push(("pair forces", b(&f.pf)));
        out.push(("cross forces", b(&f.xf)));
        out
    }

    /// Share of the neighbour list's pairs that cross a block boundary
    /// (see `neighbours::block_len`).
    #[must_use]
    pub fn cross_fraction(&self) -> f64 {
        self.list.cross_fraction()
    }

    /// Number of neighbour-list builds so far (the initial one included).
    #[must_use]
    pub fn list_builds(&self) -> u64 {
        self.builds
    }

    /// Strain of the initial configuration (where this run started).
    #[must_use]
    pub fn start_strain(&self) -> f64 {
        self.strain0
    }

    /// Box side L.
    #[must_use]
    pub fn box_side(&self) -> f64 {
        self.l
    }

    /// Forces of the current state (positions, last predicted velocities,
    /// the offset of the current strain) from the neighbour list or from all
    /// N² pairs by brute force.
    #[must_use]
    pub fn check_forces(&self, brute_force: bool) -> ForceCheck {
        let bx = LeesEdwards::new(self.l, self.strain_at(self.step), self.point.gdot);
        let inp = self.inputs(bx);
        let (f, sums) = match self.pot {
            Potential::Harmonic(p) => forces::diagnose(p, inp, &self.list, brute_force),
            Potential::Power(p) => forces::diagnose(p, inp, &self.list, brute_force),
        };
        let mut force = vec![[0.0; 2]; f.len()];
        for (k, fk) in f.into_iter().enumerate() {
            force[self.id[k] as usize] = fk;
        }
        ForceCheck { force, sums }
    }

    /// Kinetic energy Σ m v²/2 (lab frame) and elastic energy Σ_{i<j} V of
    /// the current state.
    #[must_use]
    pub fn energies(&self) -> (f64, f64) {
        let kin: f64 = self
            .vel
            .iter()
            .zip(&self.d)
            .map(|(v, d)| 0.5 * d * d * (v[0] * v[0] + v[1] * v[1]))
            .sum();
        (kin, 0.5 * self.check_forces(false).sums.energy)
    }
}

/// Reorders `v` so that new slot k holds old slot `order[k]`: a parallel
/// gather into a new array (one array's worth of memory for the moment of
/// the copy, which the serial in-place cycle walk it replaced did not need;
/// that walk was a serial section of every tenth rebuild). An indexed
/// collect writes straight into the new array; collecting chunks of a
/// `flat_map_iter` gathered them in pieces first and copied those, two
/// arrays' worth: at N = 262144 that was the engine's peak memory.
fn permute<T: Copy + Send + Sync>(v: &mut Vec<T>, order: &[u32]) {
    let new: Vec<T> = order
        .par_iter()
        .with_min_len(CHUNK)
        .map(|&k| v[k as usize])
        .collect();
    *v = new;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::configuration::Init;

    /// A random start at φ = 0.84, γ̇ = 1e-3, seed 5.
    fn spec(n: usize, steps: u64) -> RunSpec {
        RunSpec::new(
            Model::default(),
            StatePoint {
                n,
                phi: 0.84,
                gdot: 1e-3,
            },
            Init::Random { seed: 5 },
            Length::Steps(steps),
        )
    }

    /// Pools and teams of 2, 3, 8, 16 and 64 threads (more than this
    /// machine's cores, which `advance` would not form, and more than the
    /// 11 blocks at N = 2048) give the bits of the 1-thread run, and so
    /// does one thread on the team's path (a team of one). Samples
    /// every 10 steps, so the run alternates between the team, sampled
    /// steps (pair-buffer path), list rebuilds and the rayon blocked path.
    #[test]
    fn team_size_does_not_change_the_bits() {
        let run = |team: usize, team_path: bool| {
            let mut spec = spec(2048, 1500);
            spec.sample_every = 1e-3;
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(team)
                .build()
                .expect("pool");
            pool.install(|| {
                let mut sim = Simulation::new(spec).expect("valid");
                sim.team_path_always(team_path);
                while !sim.advance_with_team(333, team) {}
                let c = sim.configuration();
                let bits: Vec<u64> = [&c.x, &c.y, &c.vx, &c.vy]
                    .iter()
                    .flat_map(|col| col.iter().map(|v| v.to_bits()))
                    .chain(
                        sim.samples()
                            .float_columns()
                            .iter()
                            .flat_map(|(_, col)| col.iter().map(|v| v.to_bits())),
                    )
                    .collect();
                (bits, sim.list_builds())
            })
        };
        let alone = run(1, false);
        assert!(alone.1 > 3, "the run must rebuild its list: {}", alone.1);
        assert!(
            run(1, true) == alone,
            "the team path with one member differs"
        );
        assert!(neighbours::blocks(2048) > 3);
        for team in [2, 3, 8, 16, 64] {
            assert!(run(team, false) == alone, "team of {team} differs");
        }
    }

    /// What the engine holds after a run on the team's path with sampled
    /// steps and rebuilds (every buffer of either path allocated): at most
    /// 190 bytes a particle. The state is 124 (positions twice, velocities,
    /// accelerations, displacements, diameters, ids), the list ≈ 12 a
    /// pair at ≈ 2.4 pairs a particle, the one-thread walk's sums 16, the
    /// cross buffer and the cells ≈ 12; a list-sized buffer of any kind
    /// (16 bytes a pair, ≈ 39 a particle) would break the bound.
    #[test]
    fn engine_heap_is_bounded_per_particle() {
        let n = 16_384;
        let mut spec = spec(n, 400);
        spec.sample_every = 1e-2;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .expect("pool");
        let sim = pool.install(|| {
            let mut sim = Simulation::new(spec).expect("valid");
            sim.advance_with_team(200, 2);
            // One thread's walk too (its per-particle sums).
            rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .expect("pool")
                .install(|| sim.advance(200));
            sim
        });
        assert!(sim.list_builds() > 2, "{}", sim.list_builds());
        assert!(sim.samples().len() >= 2, "{}", sim.samples().len());
        let heap = sim.heap_bytes();
        let part = |what: &str| heap.iter().find(|h| h.0 == what).map_or(0, |h| h.1);
        assert!(part("positions next") > 0 && part("force sums") > 0);
        let per = heap.iter().map(|h| h.1).sum::<usize>() as f64 / n as f64;
        assert!(per <= 190.0, "{per:.1} B a particle: {heap:?}");
    }

    #[test]
    fn permute_gathers() {
        let order = [3u32, 0, 4, 1, 2, 5];
        let old = vec![10, 11, 12, 13, 14, 15];
        let mut v = old.clone();
        permute(&mut v, &order);
        assert_eq!(v, vec![13, 10, 14, 11, 12, 15]);
    }

    /// A checkpoint whose list is full (every pair in both rows, as written
    /// by engines before the half list) is refused, not resumed with every
    /// force doubled; the same checkpoint with its half list resumes.
    #[test]
    fn resume_refuses_a_full_neighbour_list() {
        let spec = spec(256, 40);
        let mut sim = Simulation::new(spec.clone()).expect("valid");
        sim.advance(20);
        let ck = sim.checkpoint();
        assert!(Simulation::resume(spec.clone(), ck.clone()).is_ok());
        let n = ck.n as usize;
        let mut rows = vec![Vec::new(); n];
        for i in 0..n {
            for &j in sim.list.of(i) {
                rows[i].push(j);
                rows[j as usize].push(i as u32);
            }
        }
        let mut full = ck;
        full.list_start = vec![0];
        full.list_j.clear();
        for r in &rows {
            full.list_j.extend_from_slice(r);
            full.list_start.push(full.list_j.len() as u32);
        }
        let err = Simulation::resume(spec, full).expect_err("a full list must be refused");
        assert!(
            matches!(
                err,
                SimError::Mismatch {
                    field: "arrays",
                    ..
                }
            ),
            "{err}"
        );
    }
}
