//! The neighbour list's rebuild (with the spatial re-sort every
//! [`RESORT_EVERY`] builds), the skin criterion that calls for it, and the
//! first force evaluation.

use rayon::prelude::*;

use super::{Potential, RESORT_EVERY, SKIN, Simulation};
use crate::forces::{self, Inputs};
use crate::integrator::HeunVerlet;
use crate::lees_edwards::LeesEdwards;
use crate::neighbours::{self, CHUNK};
use crate::potential::PairForce;

impl Simulation {
    pub(super) fn rebuild(&mut self, bx: &LeesEdwards) {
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

    pub(super) fn initial_force(&mut self, bx: &LeesEdwards) {
        match self.pot {
            Potential::Harmonic(p) => self.initial_force_with(p, bx),
            Potential::Power(p) => self.initial_force_with(p, bx),
        }
    }

    /// [`Simulation::initial_force`] for one concrete pair force (the
    /// dispatch `run_steps` and `diagnose` use too).
    fn initial_force_with<P: PairForce>(&mut self, pot: P, bx: &LeesEdwards) {
        let inp = Inputs {
            xv: &self.xv,
            d: &self.d,
            bx: *bx,
            kd: self.kd,
        };
        forces::evaluate::<_, _, false, false>(
            pot,
            HeunVerlet,
            inp,
            &self.list,
            &mut self.vel,
            &mut self.acc,
            &mut self.fscratch,
            self.model.dt,
        );
    }

    /// The skin criterion (stated and proved in `neighbours`) for the step
    /// `next` given the largest affine-relative displacement².
    pub(super) fn needs_rebuild(&self, next: u64, max_u2: f64) -> bool {
        let m = max_u2.sqrt();
        let dgamma = self.point.gdot * (next - self.build_step) as f64 * self.model.dt;
        2.0 * m + dgamma * (self.d_max + 2.0 * m) >= SKIN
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

    #[test]
    fn permute_gathers() {
        let order = [3u32, 0, 4, 1, 2, 5];
        let old = vec![10, 11, 12, 13, 14, 15];
        let mut v = old.clone();
        permute(&mut v, &order);
        assert_eq!(v, vec![13, 10, 14, 11, 12, 15]);
    }
}
