//! The complete engine state between two steps.
//!
//! Holds everything the next steps depend on, in the engine's internal
//! (spatially sorted) particle order: positions, velocities, accelerations,
//! affine-relative displacements since the last list build, the neighbour
//! list itself (rebuilding it would change the summation order and thus the
//! last bits), step counters and the samples so far. Together with the
//! [`crate::RunSpec`] this resumes a run bit-identically.

use crate::observables::TimeSeries;

/// Plain data; the root crate's `store::checkpoint` owns its file format.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Checkpoint {
    /// The run it belongs to (checked against the spec on resume).
    pub n: u64,
    pub phi: f64,
    pub gdot: f64,
    pub alpha: f64,
    pub q: f64,
    pub size_ratio: f64,
    pub dt: f64,
    pub l: f64,
    pub strain0: f64,
    pub total_steps: u64,
    pub sample_interval: u64,
    /// Progress.
    pub step: u64,
    pub build_step: u64,
    pub builds: u64,
    /// Per particle, internal order.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    pub ax: Vec<f64>,
    pub ay: Vec<f64>,
    pub ux: Vec<f64>,
    pub uy: Vec<f64>,
    pub d: Vec<f64>,
    /// Original index of each internal slot.
    pub id: Vec<u32>,
    /// The neighbour list (compressed rows).
    pub list_start: Vec<u32>,
    pub list_j: Vec<u32>,
    pub samples: TimeSeries,
}
