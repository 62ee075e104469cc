//! Statistics and critical-scaling analysis for `jamming`.
//!
//! **Invariant:** this crate does no I/O and knows nothing of Parquet, serde or
//! clap; it works on plain slices and structs.

pub mod average;
pub mod consistency;
pub mod finite_size;
pub mod fit;
pub mod forecast;
pub mod gof;
pub mod hardcore;
pub mod logcorr;
pub mod mu_at_phij;
pub mod outcome;
pub mod paper;
pub mod stats;
pub mod table1;
