//! The Slurm executor: takes a campaign to a cluster with Slurm itself. Ready
//! simulation chains go out as one job array (each task runs a chain, or a
//! bundle of short chains, through the hidden `jamming exec`), the analysis
//! as one job that waits for them (`--dependency=afterok`). Jobs write their
//! artefacts into the shared store with the store's atomic renames, so many
//! writers are safe without a lock.
//!
//! Idempotent: every job's comment names the units it runs (see
//! [`decide`]), so a second submission finds them in `squeue` and submits
//! only what is neither done in the store nor queued/running. The submitter
//! may exit; `jamming status` rebuilds the picture from `squeue`, the store
//! and the submission records under `<store>/slurm/jobs/`.
//!
//! Failure: dependents of a failed job are cancelled by Slurm
//! (`--kill-on-invalid-dep=yes`); the failed unit is reported with its log;
//! a rerun resubmits only what is not done.

pub mod decide;
pub mod parse;
pub mod price;
pub mod script;

mod api;
mod executor;
mod records;
mod status;
mod submit;

pub use crate::pipeline::config::slurm::{DEFAULT_SIGNAL_LEAD_S, SlurmConfig};
pub use api::{SlurmApi, SlurmCli};
pub use executor::{SlurmExecutor, Submission};
pub use records::SubmitContext;
pub use status::{status, wait_for_units};
pub use submit::{MAX_ARRAY_TASKS, SubmitReport, analysis_argv, submit};

use std::path::{Path, PathBuf};

pub use decide::{Unit, UnitState, Work};
pub use script::{EXIT_REQUEUE, SbatchOptions};

use crate::pipeline::{Plan, Status};

/// Everything that can go wrong talking to Slurm.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    #[error("cannot run `{cmd}`: {source} (is Slurm's client installed and on PATH?)")]
    Spawn {
        cmd: String,
        #[source]
        source: std::io::Error,
    },
    #[error("`{cmd}` failed ({status}): {stderr}")]
    Command {
        cmd: String,
        status: String,
        stderr: String,
    },
    #[error(transparent)]
    Parse(#[from] parse::ParseError),
    /// A bad option value: the user's input (exit code 2).
    #[error(transparent)]
    Option(#[from] script::ScriptError),
    #[error("submission record {path}: {reason}")]
    Record { path: PathBuf, reason: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("jobs {jobs} still queued after {secs} s; they keep running (see `jamming status`)")]
    Timeout { jobs: String, secs: u64 },
}

/// A stable, short id: `blake3` of its parts, 16 hex digits.
#[must_use]
pub fn unit_id(parts: &[&str]) -> String {
    let mut h = blake3::Hasher::new();
    for p in parts {
        h.update(&(p.len() as u64).to_le_bytes());
        h.update(p.as_bytes());
    }
    h.finalize().to_hex()[..16].to_string()
}

/// The store directory as an absolute path, so jobs find it from any
/// working directory on any node.
///
/// # Errors
/// When the current directory cannot be read.
pub fn absolute(p: &Path) -> Result<PathBuf, SlurmError> {
    std::path::absolute(p).map_err(|source| SlurmError::Io {
        path: p.to_path_buf(),
        source,
    })
}

/// The unit the analysis job runs (averages, or the import, and every
/// registry stage), as [`crate::pipeline::Runner::run_unit`] names it.
pub const ANALYSIS_UNIT: &str = crate::pipeline::unit::ANALYSIS;

/// The cluster view of a plan: one unit per chain plus the analysis; a unit
/// is done when every stage run of it is in the store (cached or stale by
/// code: a code change alone reruns nothing, on a cluster as locally).
/// `identity` separates campaigns: the store, the config file and its
/// content, the preset.
#[must_use]
pub fn work_from_plan(plan: &Plan, identity: &[&str]) -> Work {
    let done_of = |unit: Option<&str>| {
        plan.items
            .iter()
            .filter(|i| unit.is_none_or(|u| i.unit.name() == u))
            .all(|i| matches!(i.status, Status::Cached | Status::Stale))
    };
    let id_of = |unit: &str| {
        let mut parts = identity.to_vec();
        parts.push(unit);
        unit_id(&parts)
    };
    let chains = plan
        .units
        .iter()
        .filter_map(|u| match u {
            crate::pipeline::Unit::Chain(c) => Some(c),
            crate::pipeline::Unit::Import | crate::pipeline::Unit::Analysis => None,
        })
        .map(|u| Unit {
            target: u.clone(),
            id: id_of(u),
            done: done_of(Some(u)),
        })
        .collect();
    // The analysis job also runs the import of a `[source]` CSV; it is
    // done only when everything is.
    let analysis = Unit {
        target: ANALYSIS_UNIT.into(),
        id: id_of(ANALYSIS_UNIT),
        done: done_of(None),
    };
    Work { chains, analysis }
}

/// True when this store has records of Slurm submissions (so `jamming
/// status` shows the cluster view).
#[must_use]
pub fn has_submissions(store: &Path) -> bool {
    store.join("slurm").join("jobs").is_dir()
}

#[cfg(test)]
mod tests {
    use super::parse::{JobRecord, QueueEntry};
    use super::*;

    /// An in-memory queue: sbatch appends a pending job (or one line per
    /// array task) carrying the script's name and comment.
    #[derive(Default)]
    struct FakeSlurm {
        next: u64,
        queue: Vec<QueueEntry>,
        scripts: Vec<String>,
        updates: Vec<String>,
    }

    fn directive<'a>(script: &'a str, key: &str) -> Option<&'a str> {
        script.lines().find_map(|l| {
            l.strip_prefix("#SBATCH ")?
                .strip_prefix(key)?
                .strip_prefix('=')
        })
    }

    impl SlurmApi for FakeSlurm {
        fn sbatch(&mut self, script: &str) -> Result<u64, SlurmError> {
            self.next += 1;
            let id = self.next;
            let name = directive(script, "--job-name").unwrap_or("").to_string();
            let comment = directive(script, "--comment").unwrap_or("").to_string();
            let n = directive(script, "--array").map(|a| {
                let a = a.trim_start_matches("0-").split('%').next().unwrap_or("0");
                a.parse::<usize>().unwrap_or(0) + 1
            });
            let tasks: Vec<Option<usize>> = match n {
                Some(n) => (0..n).map(Some).collect(),
                None => vec![None],
            };
            for t in tasks {
                self.queue.push(QueueEntry {
                    job_id: t.map_or(id.to_string(), |t| format!("{id}_{t}")),
                    array_job_id: id.to_string(),
                    array_task: t.map(|t| t.to_string()),
                    name: name.clone(),
                    state: parse::JobState::Pending,
                    reason_or_nodes: "(Priority)".into(),
                    comment: comment.clone(),
                });
            }
            self.scripts.push(script.to_string());
            Ok(id)
        }
        fn squeue(&mut self) -> Result<Vec<QueueEntry>, SlurmError> {
            Ok(self.queue.clone())
        }
        fn show_job(&mut self, _job: &str) -> Result<Vec<JobRecord>, SlurmError> {
            Ok(Vec::new())
        }
        fn add_dependency(
            &mut self,
            job: &str,
            current: &str,
            jobs: &[String],
        ) -> Result<(), SlurmError> {
            self.updates
                .push(format!("{job}:{current}+{}", jobs.join(":")));
            Ok(())
        }
    }

    fn ctx(dir: &Path) -> SubmitContext {
        SubmitContext {
            store: dir.to_path_buf(),
            exec_argv: vec!["jamming".into(), "exec".into()],
            config: SlurmConfig {
                bundle: Some(2),
                ..SlurmConfig::default()
            },
        }
    }

    fn work() -> Work {
        let u = |t: &str| Unit {
            target: t.into(),
            id: unit_id(&["test", t]),
            done: false,
        };
        Work {
            chains: vec![u("chain:0"), u("chain:1"), u("chain:2")],
            analysis: u("all"),
        }
    }

    #[test]
    fn submit_twice_submits_once_and_the_analysis_waits_for_the_array() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut api = FakeSlurm::default();
        let r = submit(&work(), &ctx(dir.path()), &mut api).expect("first submission");
        assert_eq!(r.submitted.len(), 2, "{:?}", r.submitted);
        assert_eq!(
            r.submitted[0].2, 2,
            "3 chains bundled by 2 make 2 array tasks"
        );
        assert!(api.scripts[0].contains("#SBATCH --array=0-1\n"));
        assert!(
            api.scripts[1].contains("#SBATCH --dependency=afterok:1\n"),
            "{}",
            api.scripts[1]
        );
        assert!(
            dir.path().join("slurm/logs").is_dir(),
            "Slurm needs the log dir to exist"
        );
        let r2 = submit(&work(), &ctx(dir.path()), &mut api).expect("second submission");
        assert!(r2.nothing_submitted(), "{:?}", r2.decision);
        assert_eq!(api.scripts.len(), 2);
    }

    #[test]
    fn status_reports_a_vanished_job_with_its_log() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut api = FakeSlurm::default();
        submit(&work(), &ctx(dir.path()), &mut api).expect("submits");
        // Task 1 of the array (chain:2) left the queue without its outputs,
        // and the fake controller has forgotten it.
        api.queue.retain(|e| e.job_id != "1_1");
        let st = status(&work(), &ctx(dir.path()), &mut api).expect("status");
        let log = dir
            .path()
            .join("slurm/logs")
            .join(format!("{}-1_1.out", api.queue[0].name));
        assert_eq!(
            st[2].1,
            UnitState::Lost {
                job: "1_1".into(),
                log: log.to_string_lossy().into()
            }
        );
        assert_eq!(st[0].1.word(), "queued");
        assert_eq!(st[3].1.word(), "queued");
        // Resubmitting resubmits that chain alone and extends the analysis.
        let r = submit(&work(), &ctx(dir.path()), &mut api).expect("resubmits");
        assert_eq!(r.submitted.len(), 1);
        assert_eq!(r.submitted[0].3, vec!["chain:2".to_string()]);
        assert_eq!(api.updates, vec!["2:+3".to_string()]);
    }

    #[test]
    fn more_chains_than_an_array_holds_make_several_arrays() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut api = FakeSlurm::default();
        let u = |t: String| Unit {
            id: unit_id(&["big", &t]),
            target: t,
            done: false,
        };
        let w = Work {
            chains: (0..MAX_ARRAY_TASKS + 1)
                .map(|i| u(format!("chain:{i}")))
                .collect(),
            analysis: u("analysis".into()),
        };
        let mut c = ctx(dir.path());
        c.config.bundle = None;
        let r = submit(&w, &c, &mut api).expect("submits");
        assert_eq!(r.submitted.len(), 3, "two arrays and the analysis");
        assert_eq!(r.submitted[0].2, MAX_ARRAY_TASKS);
        assert_eq!(r.submitted[1].2, 1);
        assert!(
            api.scripts[2].contains("#SBATCH --dependency=afterok:1:2\n"),
            "{}",
            api.scripts[2]
        );
    }

    #[test]
    fn plan_units_become_work_done_only_when_every_item_is_stored() {
        use crate::pipeline::PlanItem;
        let unit_of = |u: &str| match u {
            "import" => crate::pipeline::Unit::Import,
            "analysis" => crate::pipeline::Unit::Analysis,
            chain => crate::pipeline::Unit::Chain(chain.into()),
        };
        let item = |unit: &str, status| PlanItem {
            unit: unit_of(unit),
            stage: "s".into(),
            label: String::new(),
            key: None,
            status,
            particle_steps: 0,
            params: toml::Value::Table(Default::default()),
            inputs: Vec::new(),
            reason: crate::pipeline::Reason::Cached,
            earlier: None,
        };
        let plan = Plan {
            items: vec![
                item("chain/a", Status::Cached),
                item("chain/a", Status::Stale),
                item("chain/b", Status::Cached),
                item("chain/b", Status::Pending),
                item("import", Status::Cached),
                item("analysis", Status::Cached),
            ],
            units: ["chain/a", "chain/b", "import", "analysis"]
                .into_iter()
                .map(unit_of)
                .collect(),
            throughput: 1.0,
        };
        let w = work_from_plan(&plan, &["store", "cfg"]);
        let t: Vec<(&str, bool)> = w
            .chains
            .iter()
            .map(|u| (u.target.as_str(), u.done))
            .collect();
        assert_eq!(
            t,
            vec![("chain/a", true), ("chain/b", false)],
            "import is the analysis job's"
        );
        assert_eq!(w.analysis.target, ANALYSIS_UNIT);
        assert!(
            !w.analysis.done,
            "a pending chain item keeps the analysis undone"
        );
        let other = work_from_plan(&plan, &["other store", "cfg"]);
        assert_ne!(w.chains[0].id, other.chains[0].id, "ids separate stores");
    }

    #[test]
    fn bad_option_is_refused_before_any_submission() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut api = FakeSlurm::default();
        let mut c = ctx(dir.path());
        c.config.partition = Some("a\nb".into());
        let err = submit(&work(), &c, &mut api).expect_err("must be refused");
        assert!(matches!(err, SlurmError::Option(_)), "{err}");
        assert!(api.scripts.is_empty());
    }

    #[test]
    fn cli_overrides_file_settings() {
        let file: SlurmConfig =
            toml::from_str("partition = \"long\"\ntime = \"1:00:00\"\nextra = [\"--qos=x\"]\n")
                .expect("parses");
        let cli = SlurmConfig {
            time: Some("2:00:00".into()),
            ..SlurmConfig::default()
        };
        let m = file.overridden_by(&cli);
        assert_eq!(m.partition.as_deref(), Some("long"));
        assert_eq!(m.time.as_deref(), Some("2:00:00"));
        assert_eq!(m.extra, vec!["--qos=x".to_string()]);
        let err =
            toml::from_str::<SlurmConfig>("partitoin = \"x\"\n").expect_err("must be refused");
        assert!(err.to_string().contains("unknown field"), "{err}");
    }

    #[test]
    fn unit_ids_are_stable_and_part_boundaries_matter() {
        assert_eq!(unit_id(&["a", "bc"]), unit_id(&["a", "bc"]));
        assert_ne!(unit_id(&["a", "bc"]), unit_id(&["ab", "c"]));
        assert_eq!(unit_id(&["x"]).len(), 16);
    }
}
