//! One run: a [`RunSpec`] turned into a stepping engine.

use crate::forces::{self, Inputs};
use crate::lees_edwards::LeesEdwards;
use crate::model::{Model, StatePoint};
use crate::neighbours::{CellGrid, VerletList};
use crate::observables::TimeSeries;
use crate::potential::{Harmonic, PowerLaw};
use crate::team;

mod drift;
mod rebuild;
mod spec;
mod start;
mod steps;
mod team_steps;
#[cfg(test)]
mod tests;
mod views;

pub use spec::{ForceCheck, Length, Progress, RunSpec, SimError};

/// Verlet skin (in d_s). Larger means fewer rebuilds but more pairs checked
/// per step. At N = 4096, φ = 0.8434, γ̇ = 1e-4 (CPU-time rates): 0.15 and 0.2
/// within 4 %, 0.25 ~5 % slower, 0.3 ~10 % slower. At N = 262144, where the
/// largest of N displacements calls the rebuild (11.7 builds per 1000 steps
/// after 10 000 steps, against 5.8 at N = 4096), 0.3 and 0.4 cut the
/// builds to 7.7 and 5.3 per 1000 steps but the cost per particle-step
/// stayed within the host's noise (±15 %) of 0.2's: a skin chosen by N
/// would change those runs' bits for no measured gain.
pub const SKIN: f64 = 0.2;
/// Re-sort particles spatially every this many list builds (cache locality).
pub const RESORT_EVERY: u64 = 10;

#[derive(Debug, Clone, Copy)]
enum Potential {
    Harmonic(Harmonic),
    Power(PowerLaw),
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

impl Simulation {
    pub(super) fn strain_at(&self, step: u64) -> f64 {
        self.strain0 + step as f64 * self.point.gdot * self.model.dt
    }

    pub(super) fn inputs(&self, bx: LeesEdwards) -> Inputs<'_> {
        Inputs {
            xv: &self.xv,
            d: &self.d,
            bx,
            kd: self.kd,
        }
    }

    pub(super) fn box_at(&self, step: u64) -> LeesEdwards {
        LeesEdwards::new(self.l, self.strain_at(step), self.point.gdot)
    }
}
