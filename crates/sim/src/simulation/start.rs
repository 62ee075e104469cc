//! Starting a run: from a random or given configuration, or resumed from
//! a checkpoint; and the checkpoint itself.

use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{Rng, SeedableRng};

use super::spec::{RunSpec, SimError};
use super::{Potential, SKIN, Simulation};
use crate::checkpoint::Checkpoint;
use crate::configuration::{Configuration, Init};
use crate::lees_edwards::LeesEdwards;
use crate::model::{Model, StatePoint};
use crate::neighbours::{CellGrid, VerletList};
use crate::observables::TimeSeries;
use crate::potential::{Harmonic, PowerLaw};
use crate::{forces, team, units};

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

    pub(super) fn check_configuration(c: &Configuration) -> Result<(), SimError> {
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
    pub(super) fn empty(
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
}
