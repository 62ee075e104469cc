//! What defines a run and what reports on it: the spec, its length, the
//! errors of building or resuming one, progress and the force check.

use crate::configuration::Init;
use crate::forces::PairSums;
use crate::model::{Model, ModelError, StatePoint};

/// Errors of building or resuming a run; each names the offending field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("initial configuration, {field}: {reason}")]
    Configuration { field: String, reason: String },
    #[error("{field}: the run asks for {spec} but {source_name} has {found}")]
    Mismatch {
        field: &'static str,
        spec: String,
        found: String,
        source_name: &'static str,
    },
    #[error(
        "box side L = {l} is smaller than two interaction ranges (needs >= {needed}); use more particles or a lower phi"
    )]
    BoxTooSmall { l: f64, needed: f64 },
    #[error("run length: {0}")]
    Length(String),
    #[error("sample_every = {0}: must be finite and > 0")]
    SampleEvery(f64),
}

/// How long a run is: strain *added* by this run, or a number of steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Length {
    Strain(f64),
    Steps(u64),
}

/// Everything that defines a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    pub model: Model,
    pub point: StatePoint,
    pub init: Init,
    pub length: Length,
    /// Strain between samples (default 1e-3), rounded to a whole number of
    /// steps (≥ 1). At γ̇ = 0 it is read as a time interval (strain does not
    /// advance). `Length::Strain` is rounded to whole steps the same way.
    pub sample_every: f64,
}

impl RunSpec {
    /// Default sampling interval in strain.
    pub const DEFAULT_SAMPLE_EVERY: f64 = 1e-3;

    /// A spec with the default sampling interval.
    #[must_use]
    pub fn new(model: Model, point: StatePoint, init: Init, length: Length) -> Self {
        RunSpec {
            model,
            point,
            init,
            length,
            sample_every: Self::DEFAULT_SAMPLE_EVERY,
        }
    }

    /// Steps in the whole run.
    pub fn total_steps(&self) -> Result<u64, SimError> {
        match self.length {
            Length::Steps(k) => Ok(k),
            Length::Strain(s) => {
                if !(s.is_finite() && s >= 0.0) {
                    return Err(SimError::Length(format!(
                        "strain {s} must be finite and >= 0"
                    )));
                }
                if self.point.gdot <= 0.0 {
                    return Err(SimError::Length(
                        "a strain length needs gdot > 0; give a number of steps".into(),
                    ));
                }
                let k = (s / (self.point.gdot * self.model.dt)).round();
                if k > 1e15 {
                    return Err(SimError::Length(format!("strain {s} needs {k} steps")));
                }
                Ok(k as u64)
            }
        }
    }

    /// Steps between samples (at least 1).
    pub fn sample_interval(&self) -> Result<u64, SimError> {
        let s = self.sample_every;
        if !(s.is_finite() && s > 0.0) {
            return Err(SimError::SampleEvery(s));
        }
        let per_step = if self.point.gdot > 0.0 {
            self.point.gdot * self.model.dt
        } else {
            self.model.dt
        };
        Ok(((s / per_step).round() as u64).max(1))
    }
}

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub step: u64,
    pub total_steps: u64,
    /// Accumulated strain (including the initial configuration's).
    pub strain: f64,
}

/// Forces and pair sums of the current state, from the list or by brute
/// force: what the neighbour-list test compares.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceCheck {
    /// Force on each particle, original particle order.
    pub force: Vec<[f64; 2]>,
    /// Pair sums (each pair counted twice).
    pub sums: PairSums,
}
