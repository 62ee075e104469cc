//! The molecular-dynamics engine of `jamming`: sheared bidisperse soft disks
//! with normal contact dissipation under Lees–Edwards boundaries.
//!
//! **Invariant:** this crate does no I/O and knows nothing of Parquet, serde or
//! clap. Everything that reaches disk goes through explicit record types in the
//! root crate's `store`.

pub mod checkpoint;
pub mod configuration;
pub mod forces;
pub mod integrator;
pub mod lees_edwards;
pub mod model;
pub mod neighbours;
pub mod observables;
pub mod potential;
pub mod profile;
pub mod simulation;
mod team;
pub mod units;

pub use checkpoint::Checkpoint;
pub use configuration::{Configuration, Init};
pub use model::{Model, ModelError, StatePoint};
pub use observables::{Sample, TimeSeries};
pub use profile::{idle_seconds, serial_seconds};
pub use simulation::{ForceCheck, Length, Progress, RunSpec, SimError, Simulation};
