//! Where a submission runs ([`SubmitContext`]) and what it leaves behind:
//! one JSON record per submitted job under `<store>/slurm/jobs/`, so that a
//! failure is reported with its log after Slurm has forgotten the job.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::decide::Submitted;
use super::{SlurmConfig, SlurmError};

/// Where a submission runs and what it runs.
#[derive(Debug, Clone)]
pub struct SubmitContext {
    /// The store, as the compute nodes see it (a shared filesystem).
    pub store: PathBuf,
    /// `jamming … exec --config … [--preset …]`, without `--target`.
    pub exec_argv: Vec<String>,
    pub config: SlurmConfig,
}

impl SubmitContext {
    fn slurm_dir(&self) -> PathBuf {
        self.store.join("slurm")
    }

    /// Slurm writes each job's stdout and stderr here.
    #[must_use]
    pub fn log_dir(&self) -> PathBuf {
        self.slurm_dir().join("logs")
    }

    fn jobs_dir(&self) -> PathBuf {
        self.slurm_dir().join("jobs")
    }
}

/// One submission's record, kept so that failures are reported with their
/// log after Slurm has forgotten the job.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Record {
    pub(super) job_id: u64,
    pub(super) name: String,
    pub(super) kind: String,
    pub(super) array: bool,
    pub(super) log_dir: String,
    /// Per task: (target, unit id).
    pub(super) tasks: Vec<Vec<(String, String)>>,
    pub(super) after_ok: Vec<String>,
}

impl Record {
    pub(super) fn submitted(&self) -> Submitted {
        Submitted {
            job_id: self.job_id,
            name: self.name.clone(),
            tasks: self
                .tasks
                .iter()
                .map(|t| t.iter().map(|(_, id)| id.clone()).collect())
                .collect(),
            array: self.array,
            log_dir: self.log_dir.clone(),
        }
    }
}

pub(super) fn write_record(ctx: &SubmitContext, rec: &Record) -> Result<(), SlurmError> {
    let path = ctx.jobs_dir().join(format!("{:012}.json", rec.job_id));
    let json = serde_json::to_vec_pretty(rec).map_err(|e| SlurmError::Record {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    crate::store::atomic::write_atomic(&path, &json)
        .map_err(|source| SlurmError::Io { path, source })
}

/// Earlier submissions, oldest first (file names are zero-padded job ids).
pub(super) fn read_records(ctx: &SubmitContext) -> Result<Vec<Record>, SlurmError> {
    let dir = ctx.jobs_dir();
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => return Err(SlurmError::Io { path: dir, source }),
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .map(|path| {
            let text = std::fs::read(&path).map_err(|source| SlurmError::Io {
                path: path.clone(),
                source,
            })?;
            serde_json::from_slice(&text).map_err(|e| SlurmError::Record {
                path,
                reason: e.to_string(),
            })
        })
        .collect()
}
