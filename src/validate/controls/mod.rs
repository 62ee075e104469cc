//! Physics controls in the laptop campaign's own conditions: the Δt = 0.1
//! bias and the N = 512 finite-size effect of p, σ and μ = σ/p at the
//! state points the fits use, from chained steady runs with many seeds.
//!
//! The runs are an ordinary campaign (`reports/validation/controls/
//! controls.toml`, one preset per Δt and ladder); this module reads what
//! the store holds of it through the planner, so a run counts only once
//! its trimmed series is stored and verified, and a run shared by two
//! presets (the same key) counts once.
//!
//! Per state point (N, φ, γ̇) and Δt the seeds are independent chains:
//! their scatter is the error of the mean (the fits take the blocking
//! error where it is larger, see [`Point::fit_err`]), and its ratio to the
//! mean blocking error says whether one run's blocking error (all the
//! laptop campaign has) covers the run-to-run scatter. The Δt → 0 limit is a
//! weighted straight line in Δt (the leading error of the integrator is
//! first order), with a curvature term where the line's χ² is improbable
//! and a fourth Δt allows it. μ's error comes from the per-seed μ, so the
//! p–σ correlation is in it; the per-seed correlations are tabled too.
//!
//! Reading the store is [`collect`]; everything after it is pure.
//!
//! The files: `runs` reads the store and groups the seeds into points,
//! `dt` fits the Δt → 0 limit, `effects` builds the bias, size and
//! scatter/blocking rows, `tables`, `reading` and `figure` present them.

mod dt;
mod effects;
mod figure;
mod reading;
mod runs;
mod tables;
#[cfg(test)]
mod tests;

pub use dt::*;
pub use effects::*;
pub use figure::*;
pub use reading::*;
pub use runs::*;
pub use tables::*;

/// p, σ, μ: the order of every per-quantity array here.
pub const QUANT: [&str; 3] = ["p", "sigma", "mu"];

/// Fewest seeds whose scatter is taken as the error of their mean (two
/// degrees of freedom; with two seeds the scatter is a coin toss).
pub const MIN_SEEDS: usize = 3;

/// The production time step whose bias is measured.
pub const DT_PRODUCTION: f64 = 0.1;

/// The small size the controls compare larger N with: the laptop
/// campaign's main size until these controls moved it to 2048.
pub const N_MAIN: u64 = 512;
