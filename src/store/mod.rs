//! The content-addressed Parquet store: keys, tables, atomic writes, locks,
//! verification and garbage collection. The only module that touches disk.

pub mod atomic;
