//! Forecast before you spend: the errors a campaign *will* have, from its
//! plan alone.
//!
//! - [`noise`]: the relative error of p and σ of one run,
//!   `err/value = √(τ/(N·γ_kept))`, with the correlation strain τ(φ, γ̇)
//!   fitted in the scaling variable x to measured runs (blocking errors),
//!   with its own uncertainty.
//! - [`fisher`]: the covariance the plain and corrected scaling fits of one
//!   window will have, (JᵀWJ)⁻¹ at reference parameters, and the derived
//!   β, y, ων with their propagated errors.
//! - [`refit`]: synthetic draws with the predicted errors refitted (the
//!   check of the Fisher matrix), the reference scaling functions, and the
//!   expected drift of the plain fits when the truth has a correction to
//!   scaling (the paper's central finding).
//!
//! No I/O: the root crate turns a campaign into planned points and prints.

pub mod fisher;
pub mod noise;
pub mod refit;

/// Why a forecast could not be made; each names what is missing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ForecastError {
    /// Too few usable runs to fit the noise model.
    #[error(
        "noise calibration of {observable}: {n} usable runs (steady, blocking plateau, positive value and error) for {need} coefficients; need at least {need} + 3"
    )]
    TooFewRuns {
        /// `p` or `sigma`.
        observable: &'static str,
        /// Usable runs.
        n: usize,
        /// Coefficients of the model.
        need: usize,
    },
    /// The calibration runs do not constrain the τ model (e.g. all at one x).
    #[error("noise calibration of {observable}: the runs do not constrain the model ({reason})")]
    Degenerate {
        /// `p` or `sigma`.
        observable: &'static str,
        /// What failed.
        reason: String,
    },
    /// A setting or input outside its domain.
    #[error("forecast input `{field}`: {reason}")]
    BadInput {
        /// Field name.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// A value with its one-σ error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValErr {
    /// Value.
    pub value: f64,
    /// One standard error.
    pub err: f64,
}

/// The quantities of the paper's Table I, in its column order.
pub const QUANTITIES: [&str; 7] = ["phiJ", "q", "inv_znu", "beta", "y", "omega_z", "omega_nu"];

/// The paper's Table I (Bagnoldian row), values and quoted errors, in
/// [`QUANTITIES`] order: the default reference of a forecast and the
/// yardstick its predicted errors are printed next to.
pub const PAPER_TABLE_I: [ValErr; 7] = [
    ValErr {
        value: 0.84335,
        err: 0.00010,
    },
    ValErr {
        value: 0.38,
        err: 0.05,
    },
    ValErr {
        value: 0.32,
        err: 0.02,
    },
    ValErr {
        value: 5.0,
        err: 0.4,
    },
    ValErr {
        value: 1.15,
        err: 0.05,
    },
    ValErr {
        value: 0.35,
        err: 0.07,
    },
    ValErr {
        value: 1.1,
        err: 0.3,
    },
];

/// Critical exponents of a reference point: what the scaling functions are
/// fitted around and what the Fisher matrix is evaluated at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exponents {
    /// φ_J.
    pub phi_j: f64,
    /// q = y/zν.
    pub q: f64,
    /// 1/zν.
    pub inv_znu: f64,
    /// ω/z.
    pub omega_z: f64,
}

impl Exponents {
    /// Table I of the paper.
    #[must_use]
    pub fn paper() -> Self {
        Exponents {
            phi_j: PAPER_TABLE_I[0].value,
            q: PAPER_TABLE_I[1].value,
            inv_znu: PAPER_TABLE_I[2].value,
            omega_z: PAPER_TABLE_I[5].value,
        }
    }

    /// x = (φ − φ_J)/γ̇^{1/zν}.
    #[must_use]
    pub fn x(&self, phi: f64, gdot: f64) -> f64 {
        (phi - self.phi_j) * (-self.inv_znu * gdot.ln()).exp()
    }
}

/// A fit window: φ range, γ̇ ≤ γ̇_max and |x| ≤ x_max at the reference
/// parameters (the selection the self-consistent loop converges to when
/// the fit lands on the reference).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForecastWindow {
    /// Largest γ̇.
    pub gdot_max: f64,
    /// Largest |x|.
    pub x_max: f64,
    /// Smallest φ.
    pub phi_min: f64,
    /// Largest φ.
    pub phi_max: f64,
}

/// Standard normal by Box–Muller from a xoshiro stream: deterministic for a
/// seed, the same on every platform.
pub(crate) fn normal(rng: &mut rand_xoshiro::Xoshiro256PlusPlus) -> f64 {
    use rand::RngExt;
    let u: f64 = rng.random::<f64>().max(1e-300);
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
}
