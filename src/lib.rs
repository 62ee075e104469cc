//! `jamming`: reproduces Vågberg, Olsson & Teitel, Phys. Rev. E 93, 052902
//! (2016) from one command. See `ARCHITECTURE.md` for the map.
//!
//! **Invariant:** only the modules `tests/architecture.rs` lists touch the
//! filesystem (`store` above all); `sim` and `analysis`
//! (the two sub-crates re-exported here) do no I/O at all.

pub use jamming_analysis as analysis;
pub use jamming_sim as sim;

pub mod closure;
pub mod error;
pub mod forecast;
pub mod pipeline;
pub mod report;
pub mod store;
pub mod validate;
