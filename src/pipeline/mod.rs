//! The DAG of a campaign: its configuration, the planner (cached / stale /
//! to run / pending, each with its reason), the local runner, the CSV
//! import, the stages, and the executors (local thread pool; Slurm).
//!
//! ```text
//! simulate(φ, γ̇, N, seed) ─▶ trim ─▶ averages ─▶ registry stages (fits, hardcore, …, table1)
//!    ▲ chained along γ̇                   ▲
//!    └── configuration of the larger γ̇   import(CSV) replaces the left part with `[source]`
//! ```
//!
//! Read in this order: [`plan`] (what would run and why, [`reason`]),
//! [`node`] (what a key is computed from), [`chain`] (the links of a
//! chain), [`runner`] (running and committing), [`import`].
//!
//! **Invariant:** a stage runs only if no artefact exists for its key; a
//! code change without a version bump reruns nothing (it shows as
//! `stale` in the plan and in `jamming status`).

pub mod chain;
pub mod config;
pub mod executor;
pub mod import;
pub mod interrupt;
pub mod node;
pub mod plan;
pub mod pricing;
pub mod reason;
pub mod runner;
pub mod select;
pub mod source;
pub mod stages;
pub mod unit;

pub use chain::label_of;
pub use import::{Imported, import_csv, import_key};
pub(crate) use node::upstream_key;
pub use node::{Node, node_key, program_for};
pub use plan::{Plan, PlanItem, Status};
pub use reason::{Change, Reason, log_label};
pub use runner::{Observer, Options, Runner, Silent, Summary, execute_key};
pub use select::{SelectError, Selection};
pub use unit::Unit;

use crate::store::{KeyError, StoreError, TableError};
use stages::StageError;

/// Errors of planning or running; each names the stage run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A stage failed.
    #[error(transparent)]
    Stage(#[from] StageError),
    /// Parameters could not form a key.
    #[error("{label}: {source}")]
    Key {
        /// The run.
        label: String,
        /// Cause.
        #[source]
        source: KeyError,
    },
    /// The engine refused a run (bad parameters for this N, …).
    #[error("simulate {label}: {reason}")]
    Sim {
        /// The run.
        label: String,
        /// Engine message.
        reason: String,
    },
    /// A table was malformed.
    #[error("{label}: {source}")]
    Table {
        /// The run.
        label: String,
        /// Cause.
        #[source]
        source: TableError,
    },
    /// `jamming exec` was given a unit the plan does not have.
    #[error("no unit `{0}` in this plan (see `jamming run --dry-run`)")]
    UnknownUnit(String),
    /// A stop was requested ([`interrupt::request_stop`], on a
    /// cluster job's time-limit signal): the running simulation wrote its
    /// checkpoint; a rerun resumes from it.
    #[error("{label}: stopped on request after writing its checkpoint; rerun to resume")]
    Interrupted {
        /// The run that was checkpointed.
        label: String,
    },
    /// The averages CSV is bad (bad input).
    #[error(transparent)]
    Csv(#[from] crate::store::csv::CsvError),
}
