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
