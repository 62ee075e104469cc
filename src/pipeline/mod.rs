//! The DAG: stage definitions, the planner (cached / to run / stale), and the
//! executors (local thread pool; Slurm).

pub mod stages;
