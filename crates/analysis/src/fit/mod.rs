//! Weighted nonlinear least squares and the critical-scaling fits.
//!
//! - [`lm`]: Levenberg–Marquardt (MINPACK port) with covariance, condition
//!   number and reported failures — the entry every fit in the crate uses.
//! - [`model`]: the [`ScalingModel`](model::ScalingModel) trait, the plain and
//!   corrected forms, data points, data-driven starts.
//! - [`select`]: self-consistent window selection with limit-cycle detection.
//! - [`scan`]: window grids (rayon over windows), multi-start for the
//!   corrected form.
//! - [`row`]: the per-window result rows with derived β, y, ων.
//! - [`audit`]: stability of each parameter as the window shrinks.
//! - [`influence`]: how a window's quantities respond to each point it fitted.
//! - [`small`]: the few-parameter fits of the hard-core and μ(γ̇) analyses.

pub mod audit;
pub mod influence;
pub mod lm;
pub mod model;
pub mod row;
pub mod scan;
pub mod select;
pub mod small;
