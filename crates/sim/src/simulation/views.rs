//! Views of a run: progress, samples, the configuration in the original
//! order, forces and energies of the current state, diagnostics.

use super::spec::{ForceCheck, Progress};
use super::{Potential, Simulation};
use crate::configuration::Configuration;
use crate::forces;
use crate::lees_edwards::LeesEdwards;
use crate::neighbours::CellGrid;
use crate::observables::TimeSeries;

impl Simulation {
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

    /// Number of particles, without copying the state (as
    /// `configuration().len()` or a checkpoint would).
    #[must_use]
    pub fn n(&self) -> usize {
        self.xv.len()
    }

    /// The packing fraction the run was set up at.
    #[must_use]
    pub fn phi(&self) -> f64 {
        self.point.phi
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
