//! Statistics and critical-scaling analysis for `jamming`.
//!
//! **Invariant:** this crate does no I/O and knows nothing of Parquet or clap;
//! it works on plain slices and structs. Its settings types (and only those)
//! derive serde behind the optional `serde` feature, so that the pipeline
//! reads them from its config file without a copy of each.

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
#[cfg(feature = "serde")]
pub mod settings_serde;
pub mod stats;
pub mod table1;
