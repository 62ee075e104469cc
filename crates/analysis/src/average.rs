//! The averages of one state point: the data every analysis stage consumes.

/// Steady-state averages at one state point (φ, γ̇, N), in simulation units.
///
/// This is the contract between `averages` (or `import`) and every analysis
/// stage: columns `phi,gdot,N,p,p_err,sigma,sigma_err` of `averages.csv`,
/// and optionally `mu,mu_err`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Average {
    /// Packing fraction φ.
    pub phi: f64,
    /// Shear strain rate γ̇.
    pub gdot: f64,
    /// Number of particles N.
    pub n: u64,
    /// Elastic pressure p = (p_xx + p_yy)/2.
    pub p: f64,
    /// One standard error of `p`.
    pub p_err: f64,
    /// Elastic shear stress σ = −p_xy.
    pub sigma: f64,
    /// One standard error of `sigma`.
    pub sigma_err: f64,
    /// μ = σ/p from the time series (NaN when the source has no `mu`).
    pub mu: f64,
    /// Its block-jackknife error, which keeps the strong p–σ correlation
    /// (NaN when absent: μ errors then fall back to uncorrelated
    /// propagation, an upper bound).
    pub mu_err: f64,
}

/// Which observable a fit or a figure is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Observable {
    /// Pressure p.
    P,
    /// Shear stress σ.
    Sigma,
}

impl Observable {
    /// Both, in the paper's order (p left, σ right).
    pub const ALL: [Observable; 2] = [Observable::P, Observable::Sigma];

    /// Name as written in tables: `p` or `sigma`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Observable::P => "p",
            Observable::Sigma => "sigma",
        }
    }

    /// Value and error of this observable at a state point.
    #[must_use]
    pub fn of(self, a: &Average) -> (f64, f64) {
        match self {
            Observable::P => (a.p, a.p_err),
            Observable::Sigma => (a.sigma, a.sigma_err),
        }
    }
}
