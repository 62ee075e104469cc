//! A configuration in memory (the `--init` / `--final` file's content) and
//! how a run starts.

/// Box side, accumulated strain, and per-particle position, lab velocity and
/// diameter. N and φ follow from it. Chaining runs along γ̇ passes this from
/// one run to the next, so every value must survive the on-disk round trip
/// bit for bit.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Configuration {
    pub l: f64,
    pub strain: f64,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    pub d: Vec<f64>,
}

impl Configuration {
    /// Number of particles.
    #[must_use]
    pub fn len(&self) -> usize {
        self.x.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Packing fraction Σ π d²/4 / L² (for 50/50 disks the paper's formula).
    #[must_use]
    pub fn phi(&self) -> f64 {
        let a: f64 = self.d.iter().map(|d| d * d).sum();
        std::f64::consts::PI * a / (4.0 * self.l * self.l)
    }
}

/// How a run gets its initial state.
#[derive(Debug, Clone, PartialEq)]
pub enum Init {
    /// Uniformly random positions (seeded xoshiro256++), half small and half
    /// big disks, velocities on the affine profile v_x = γ̇(y − L/2), v_y = 0.
    Random { seed: u64 },
    /// Start from a given configuration (e.g. the end of the previous run of
    /// a chain along γ̇).
    From(Configuration),
}

impl Configuration {
    /// Least-squares slope of v_x against y over all particles: the shear
    /// rate the bulk's mean velocity profile carries (NaN when empty).
    #[must_use]
    fn profile_slope(&self) -> f64 {
        let n = self.len() as f64;
        let my = self.y.iter().sum::<f64>() / n;
        let mv = self.vx.iter().sum::<f64>() / n;
        let syv: f64 = self
            .y
            .iter()
            .zip(&self.vx)
            .map(|(y, v)| (y - my) * (v - mv))
            .sum();
        let syy: f64 = self.y.iter().map(|y| (y - my) * (y - my)).sum();
        syv / syy
    }

    /// Hands a configuration sheared at one rate on to a run at `gdot_new`
    /// (a chain along γ̇): subtracts the affine velocity difference
    /// (γ̇_old − γ̇_new)(y − L/2) from every v_x, with γ̇_old the slope the
    /// configuration's mean profile actually has (least squares over all particles),
    /// so the run starts on the new rate's profile. Without it the bulk keeps
    /// the old profile while Lees–Edwards imposes the new rate, a velocity
    /// jump of (γ̇_old − γ̇_new)L at the boundary that relaxes only by
    /// momentum transport, slowest (over strains of order one) in the
    /// hard-core regime. The measured slope rather than the nominal old rate:
    /// the instantaneous profile of a steady run deviates from the nominal
    /// one by a few percent of γ̇_old (the slowest, longest-wavelength
    /// velocity mode), which after a tenfold drop of γ̇ is tens of percent of
    /// γ̇_new. y₀ = L/2 is the engine's convention (the random start's
    /// profile v_x = γ̇(y − L/2), `lees_edwards`), so the total x momentum is
    /// unchanged up to (ȳ − L/2)·(γ̇_old − γ̇_new)·N. Positions must lie in
    /// [0, L), as a finished run's do. The other non-affine velocities are
    /// kept: how they relax is physics the run has to show.
    pub fn hand_off(&mut self, gdot_new: f64) {
        let slope = self.profile_slope();
        if !slope.is_finite() {
            return;
        }
        let dg = slope - gdot_new;
        let y0 = 0.5 * self.l;
        for (vx, y) in self.vx.iter_mut().zip(&self.y) {
            *vx -= dg * (y - y0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Length, Model, RunSpec, Simulation, StatePoint};

    #[test]
    fn hand_off_subtracts_the_affine_difference_about_the_box_centre() {
        let mut c = Configuration {
            l: 10.0,
            strain: 0.0,
            x: vec![1.0, 2.0, 3.0],
            y: vec![0.0, 5.0, 9.0],
            vx: vec![-5e-3, 0.0, 4e-3],
            vy: vec![1.0, 2.0, 3.0],
            d: vec![1.0; 3],
        };
        // v_x = 1e-3·(y − 5) exactly at y = 0, 5 and 9 … plus 0 at y = 5:
        // slope 1e-3 (least squares through three points on one line).
        c.vx = vec![1e-3 * (0.0 - 5.0), 0.0, 1e-3 * (9.0 - 5.0)];
        assert!((c.profile_slope() - 1e-3).abs() < 1e-15);
        c.vx[1] = 2e-4; // one non-affine velocity, kept by the hand-off
        let s = c.profile_slope();
        c.hand_off(1e-4);
        // Each v_x moves by −(s − 1e-4)(y − 5); tolerance: a few roundings
        // of numbers of order 1e-3.
        for (i, y) in [0.0, 5.0, 9.0].into_iter().enumerate() {
            let before = [1e-3 * (0.0 - 5.0), 2e-4, 1e-3 * (9.0 - 5.0)][i];
            let want = before - (s - 1e-4) * (y - 5.0);
            assert!((c.vx[i] - want).abs() < 1e-17, "{} vs {want}", c.vx[i]);
        }
        assert!((c.profile_slope() - 1e-4).abs() < 1e-15, "new slope");
        assert_eq!(c.vy, vec![1.0, 2.0, 3.0], "v_y untouched");
    }

    /// A chain 1e-3 → 1e-4 at φ = 0.80 (hard-core regime, where the old
    /// profile relaxes slowest), N = 256: after the hand-off the mean
    /// profile's slope is γ̇_new within 5 % over the first strain 0.02 of
    /// the new run (the bound); handed on with lab velocities as
    /// they were, it is still far off then (the failure this prevents).
    /// Measured: 1.03e-4 after the hand-off, 6.1e-4 without.
    #[test]
    fn chained_run_starts_on_the_new_profile() {
        let point = |gdot| StatePoint {
            n: 256,
            phi: 0.80,
            gdot,
        };
        let first = RunSpec::new(
            Model::default(),
            point(1e-3),
            Init::Random { seed: 3 },
            Length::Strain(0.5),
        );
        let mut sim = Simulation::new(first).expect("valid");
        while !sim.advance(100_000) {}
        let end = sim.configuration();
        // Mean slope over snapshots at strain 0.005, 0.01, …, 0.02 of the
        // new run: one snapshot's slope scatters by the non-affine
        // velocities (≈ γ̇·d over ~L/√N), a few percent at N = 256.
        let profile = |c: Configuration| {
            let spec = RunSpec::new(
                Model::default(),
                point(1e-4),
                Init::From(c),
                Length::Strain(0.02),
            );
            let mut sim = Simulation::new(spec).expect("valid");
            let mut slopes = Vec::new();
            while !sim.advance(500) {
                slopes.push(sim.configuration().profile_slope());
            }
            slopes.push(sim.configuration().profile_slope());
            slopes.iter().sum::<f64>() / slopes.len() as f64
        };
        let mut handed = end.clone();
        handed.hand_off(1e-4);
        let s = profile(handed);
        assert!((s - 1e-4).abs() < 0.05 * 1e-4, "slope {s} vs 1e-4");
        let s_raw = profile(end);
        assert!(
            (s_raw - 1e-4).abs() > 0.5 * 1e-4,
            "without the hand-off the bulk should still carry the old rate: {s_raw}"
        );
    }
}
