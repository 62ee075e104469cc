//! The molecular-dynamics engine of `jamming`: sheared bidisperse soft disks
//! with normal contact dissipation under Lees–Edwards boundaries.
//!
//! **Invariant:** this crate does no I/O and knows nothing of Parquet, serde or
//! clap. Everything that reaches disk goes through explicit record types in the
//! root crate's `store`.

pub mod model;
pub mod units;
