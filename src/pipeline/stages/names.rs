//! The stages' names, one constant each. A stage's `NAME`, the `INPUTS` of
//! the stages that read it and their `Context::table` calls all use these,
//! so a misspelt input is a compile error instead of a stage left pending
//! until every simulation has run. The names enter every key and
//! the store's layout, so the strings never change. In a file of their own
//! so that naming another stage's output is not a use of that stage's code
//! (`pipeline::source` derives each stage's source set from its uses).

pub const SIMULATE: &str = "simulate";
pub const TRIM: &str = "trim";
pub const AVERAGES: &str = "averages";
pub const IMPORT: &str = "import";
pub const HARDCORE: &str = "hardcore";
pub const MU_AT_PHIJ: &str = "mu_at_phiJ";
pub const FINITE_SIZE: &str = "finite_size";
pub const FITS_PLAIN: &str = "fits_plain";
pub const LOGCORR: &str = "logcorr";
pub const FITS_CORRECTED: &str = "fits_corrected";
pub const STABILITY: &str = "stability";
pub const TABLE1: &str = "table1";
