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
pub mod script;

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

pub use decide::{Unit, UnitState, Work};
pub use script::{EXIT_REQUEUE, SbatchOptions};

use decide::{Decision, LiveJob, Submitted};
use parse::{JobRecord, QueueEntry};

use crate::pipeline::{PipelineError, Plan, Runner, Status, Summary};

/// Most tasks per job array (Slurm's default `MaxArraySize` is 1001).
pub const MAX_ARRAY_TASKS: usize = 1000;

/// Default seconds between `USR1` and the time limit: enough to write a
/// checkpoint of a large system on a busy shared filesystem.
pub const DEFAULT_SIGNAL_LEAD_S: u32 = 300;

/// `[slurm]` in pipeline.toml; every field can be overridden on the command
/// line (`jamming run --executor slurm --partition …`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmConfig {
    pub partition: Option<String>,
    pub account: Option<String>,
    /// Per job, in Slurm's format (`2:00:00`).
    pub time: Option<String>,
    pub cpus_per_task: Option<u32>,
    /// Per node, in Slurm's format (`4G`).
    pub mem: Option<String>,
    /// Most array tasks running at once.
    pub array_throttle: Option<u32>,
    /// Extra sbatch flags, verbatim (`["--qos=long"]`).
    #[serde(default)]
    pub extra: Vec<String>,
    /// Seconds before the time limit at which jobs checkpoint and requeue.
    pub signal_lead_s: Option<u32>,
    /// Chains per array task: bundle short chains so that a task is worth
    /// the scheduler's overhead.
    pub bundle: Option<usize>,
}

impl SlurmConfig {
    /// `self` with every field that `over` sets replaced (CLI over file).
    #[must_use]
    pub fn overridden_by(&self, over: &SlurmConfig) -> SlurmConfig {
        SlurmConfig {
            partition: over.partition.clone().or_else(|| self.partition.clone()),
            account: over.account.clone().or_else(|| self.account.clone()),
            time: over.time.clone().or_else(|| self.time.clone()),
            cpus_per_task: over.cpus_per_task.or(self.cpus_per_task),
            mem: over.mem.clone().or_else(|| self.mem.clone()),
            array_throttle: over.array_throttle.or(self.array_throttle),
            extra: if over.extra.is_empty() {
                self.extra.clone()
            } else {
                over.extra.clone()
            },
            signal_lead_s: over.signal_lead_s.or(self.signal_lead_s),
            bundle: over.bundle.or(self.bundle),
        }
    }

    /// The sbatch options these settings give.
    #[must_use]
    pub fn sbatch_options(&self) -> SbatchOptions {
        SbatchOptions {
            partition: self.partition.clone(),
            account: self.account.clone(),
            time: self.time.clone(),
            cpus_per_task: self.cpus_per_task,
            mem: self.mem.clone(),
            array_throttle: self.array_throttle,
            extra: self.extra.clone(),
            signal_lead_s: self.signal_lead_s.unwrap_or(DEFAULT_SIGNAL_LEAD_S),
        }
    }
}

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

/// The Slurm commands the executor uses; [`SlurmCli`] runs the real ones,
/// tests substitute a fake queue.
pub trait SlurmApi {
    /// Submits a batch script (on stdin); returns the job id.
    ///
    /// # Errors
    /// When sbatch cannot be run or refuses the script.
    fn sbatch(&mut self, script: &str) -> Result<u64, SlurmError>;
    /// This user's jobs in the queue.
    ///
    /// # Errors
    /// When squeue cannot be run or prints something unreadable.
    fn squeue(&mut self) -> Result<Vec<QueueEntry>, SlurmError>;
    /// What the controller still knows of a finished job (`12`, `12_3`);
    /// empty when it has forgotten it.
    ///
    /// # Errors
    /// When scontrol cannot be run.
    fn show_job(&mut self, job: &str) -> Result<Vec<JobRecord>, SlurmError>;
    /// Makes a queued job also wait (`afterok`) for `jobs`.
    ///
    /// # Errors
    /// When scontrol refuses.
    fn add_dependency(
        &mut self,
        job: &str,
        current: &str,
        jobs: &[String],
    ) -> Result<(), SlurmError>;
}

/// The real Slurm client commands, found on PATH.
#[derive(Debug, Default, Clone)]
pub struct SlurmCli;

fn run_cmd(cmd: &mut Command, stdin: Option<&str>) -> Result<String, SlurmError> {
    let name = format!("{cmd:?}").replace('"', "");
    let spawn = |source| SlurmError::Spawn {
        cmd: name.clone(),
        source,
    };
    cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
    cmd.stdin(if stdin.is_some() {
        Stdio::piped()
    } else {
        Stdio::null()
    });
    let mut child = cmd.spawn().map_err(spawn)?;
    if let (Some(text), Some(mut pipe)) = (stdin, child.stdin.take()) {
        pipe.write_all(text.as_bytes()).map_err(spawn)?;
    }
    let out = child.wait_with_output().map_err(spawn)?;
    if !out.status.success() {
        return Err(SlurmError::Command {
            cmd: name,
            status: out.status.to_string(),
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

impl SlurmApi for SlurmCli {
    fn sbatch(&mut self, script: &str) -> Result<u64, SlurmError> {
        let out = run_cmd(Command::new("sbatch").arg("--parsable"), Some(script))?;
        Ok(parse::sbatch_job_id(&out)?)
    }

    fn squeue(&mut self) -> Result<Vec<QueueEntry>, SlurmError> {
        // -r: one line per array task, so each task's state is its own.
        let out = run_cmd(
            Command::new("squeue").args(["--me", "-h", "-r", "-o", parse::SQUEUE_FORMAT]),
            None,
        )?;
        Ok(parse::squeue(&out)?)
    }

    fn show_job(&mut self, job: &str) -> Result<Vec<JobRecord>, SlurmError> {
        match run_cmd(Command::new("scontrol").args(["show", "job", job]), None) {
            Ok(out) => Ok(parse::scontrol_jobs(&out)),
            // "Invalid job id specified": older than MinJobAge.
            // "Invalid job id specified": older than MinJobAge. Accounting
            // (sacct) still knows it where the cluster has slurmdbd; where it
            // has none, sacct fails and the job is reported as lost.
            Err(SlurmError::Command { stderr, .. }) if stderr.contains("Invalid job id") => {
                let mut sacct = Command::new("sacct");
                sacct.args(["-n", "-P", "-X", "-j", job, "--format=JobID,State,ExitCode"]);
                Ok(run_cmd(&mut sacct, None)
                    .map(|out| parse::sacct(&out))
                    .unwrap_or_default())
            }
            Err(e) => Err(e),
        }
    }

    fn add_dependency(
        &mut self,
        job: &str,
        current: &str,
        jobs: &[String],
    ) -> Result<(), SlurmError> {
        // scontrol prints `afterok:3(unfulfilled):4(unfulfilled)`.
        let mut all: Vec<&str> = current
            .split(':')
            .map(|s| s.split('(').next().unwrap_or(""))
            .filter(|s| !s.is_empty())
            .collect();
        all.extend(jobs.iter().map(String::as_str));
        let dep = format!("afterok:{}", all.join(":"));
        run_cmd(
            Command::new("scontrol").args([
                "update",
                &format!("JobId={job}"),
                &format!("Dependency={dep}"),
            ]),
            None,
        )
        .map(|_| ())
    }
}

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
struct Record {
    job_id: u64,
    name: String,
    kind: String,
    array: bool,
    log_dir: String,
    /// Per task: (target, unit id).
    tasks: Vec<Vec<(String, String)>>,
    after_ok: Vec<String>,
}

impl Record {
    fn submitted(&self) -> Submitted {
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

fn write_record(ctx: &SubmitContext, rec: &Record) -> Result<(), SlurmError> {
    let path = ctx.jobs_dir().join(format!("{:012}.json", rec.job_id));
    let json = serde_json::to_vec_pretty(rec).map_err(|e| SlurmError::Record {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    crate::store::atomic::write_atomic(&path, &json)
        .map_err(|source| SlurmError::Io { path, source })
}

/// Earlier submissions, oldest first (file names are zero-padded job ids).
fn read_records(ctx: &SubmitContext) -> Result<Vec<Record>, SlurmError> {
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

/// What a submission did.
#[derive(Debug, Clone, Default)]
pub struct SubmitReport {
    /// (job id, job name, number of array tasks or 1, what it runs).
    pub submitted: Vec<(u64, String, usize, Vec<String>)>,
    pub decision: Decision,
}

impl SubmitReport {
    /// True when nothing was submitted.
    #[must_use]
    pub fn nothing_submitted(&self) -> bool {
        self.submitted.is_empty() && self.decision.extend_analysis.is_none()
    }
}

fn live_map(api: &mut dyn SlurmApi) -> Result<BTreeMap<String, LiveJob>, SlurmError> {
    Ok(decide::live_units(&api.squeue()?))
}

/// Submits what is neither done nor queued: the chains as one array, then
/// the analysis job waiting for every chain job, new or already queued.
///
/// # Errors
/// Bad options (before anything is submitted), or a Slurm command failing.
pub fn submit(
    work: &Work,
    ctx: &SubmitContext,
    api: &mut dyn SlurmApi,
) -> Result<SubmitReport, SlurmError> {
    let options = ctx.config.sbatch_options();
    script::validate(&options)?;
    let live = live_map(api)?;
    let decision = decide::decide(work, &live, ctx.config.bundle.unwrap_or(1));
    let mut report = SubmitReport {
        submitted: Vec::new(),
        decision: decision.clone(),
    };
    if decision.is_empty() {
        return Ok(report);
    }
    let log_dir = ctx.log_dir();
    std::fs::create_dir_all(&log_dir).map_err(|source| SlurmError::Io {
        path: log_dir.clone(),
        source,
    })?;
    let log_dir_s = log_dir.to_string_lossy().to_string();
    // Slurm's default MaxArraySize is 1001: larger campaigns go out as
    // several arrays, all of which the analysis waits for.
    let mut new_chain_jobs: Vec<String> = Vec::new();
    for group in decision.chain_tasks.chunks(MAX_ARRAY_TASKS) {
        let ids: Vec<Vec<&str>> = group
            .iter()
            .map(|t| t.iter().map(|u| u.id.as_str()).collect())
            .collect();
        let flat: Vec<&str> = ids.iter().flatten().copied().collect();
        let name = format!("jm-sim-{}", &unit_id(&flat)[..12]);
        let tasks: Vec<Vec<String>> = group
            .iter()
            .map(|t| t.iter().map(|u| u.target.clone()).collect())
            .collect();
        let text = script::render(&script::JobScript {
            name: &name,
            comment: &decide::comment("sim", &ids),
            log_dir: &log_dir_s,
            exec_argv: &ctx.exec_argv,
            tasks: &tasks,
            array: true,
            after_ok: &[],
            options: &options,
        })?;
        let id = api.sbatch(&text)?;
        write_record(
            ctx,
            &Record {
                job_id: id,
                name: name.clone(),
                kind: "sim".into(),
                array: true,
                log_dir: log_dir_s.clone(),
                tasks: group
                    .iter()
                    .map(|t| t.iter().map(|u| (u.target.clone(), u.id.clone())).collect())
                    .collect(),
                after_ok: Vec::new(),
            },
        )?;
        report
            .submitted
            .push((id, name, tasks.len(), tasks.concat()));
        new_chain_jobs.push(id.to_string());
    }
    if let Some(job) = &decision.extend_analysis
        && !new_chain_jobs.is_empty()
    {
        let current = api
            .show_job(job)?
            .first()
            .and_then(|r| r.get("Dependency").map(str::to_string))
            .unwrap_or_default();
        let current = current.strip_prefix("afterok:").unwrap_or("").to_string();
        api.add_dependency(job, &current, &new_chain_jobs)?;
    }
    if decision.submit_analysis {
        let a = &work.analysis;
        let name = format!("jm-ana-{}", &a.id[..12.min(a.id.len())]);
        let mut after = decision.wait_for.clone();
        after.extend(new_chain_jobs.iter().cloned());
        let tasks = vec![vec![a.target.clone()]];
        let text = script::render(&script::JobScript {
            name: &name,
            comment: &decide::comment("analysis", &[vec![a.id.as_str()]]),
            log_dir: &log_dir_s,
            exec_argv: &ctx.exec_argv,
            tasks: &tasks,
            array: false,
            after_ok: &after,
            options: &options,
        })?;
        let id = api.sbatch(&text)?;
        write_record(
            ctx,
            &Record {
                job_id: id,
                name: name.clone(),
                kind: "analysis".into(),
                array: false,
                log_dir: log_dir_s,
                tasks: vec![vec![(a.target.clone(), a.id.clone())]],
                after_ok: after,
            },
        )?;
        report.submitted.push((id, name, 1, vec![a.target.clone()]));
    }
    Ok(report)
}

/// Each unit's state: done (store), queued/running (squeue), failed with its
/// log (submission records + what Slurm still knows), lost, not submitted.
///
/// # Errors
/// A Slurm command failing, or an unreadable submission record.
pub fn status(
    work: &Work,
    ctx: &SubmitContext,
    api: &mut dyn SlurmApi,
) -> Result<Vec<(Unit, UnitState)>, SlurmError> {
    let live = live_map(api)?;
    let ledger: Vec<Submitted> = read_records(ctx)?.iter().map(Record::submitted).collect();
    let mut units = work.chains.clone();
    units.push(work.analysis.clone());
    let mut records = BTreeMap::new();
    for job in decide::jobs_to_look_up(&units, &live, &ledger) {
        // An array task is known to scontrol as `<array>_<task>`; one
        // record comes back for it.
        if let Some(r) = api.show_job(&job)?.into_iter().next() {
            records.insert(job, r);
        }
    }
    Ok(decide::unit_states(&units, &live, &ledger, &records))
}

/// Polls `squeue` until none of `jobs` is queued or running (no `sbatch
/// --wait`: the submitter may as well exit, and CI needs a bound).
///
/// # Errors
/// [`SlurmError::Timeout`] after `timeout`; a failing squeue.
pub fn wait_for(
    jobs: &[u64],
    timeout: Duration,
    poll: Duration,
    api: &mut dyn SlurmApi,
) -> Result<(), SlurmError> {
    let start = Instant::now();
    let wanted: Vec<String> = jobs.iter().map(u64::to_string).collect();
    loop {
        let q = api.squeue()?;
        let left: Vec<&str> = wanted
            .iter()
            .filter(|j| {
                q.iter()
                    .any(|e| e.state.is_live() && (&e.array_job_id == *j || &e.job_id == *j))
            })
            .map(String::as_str)
            .collect();
        if left.is_empty() {
            return Ok(());
        }
        if start.elapsed() >= timeout {
            return Err(SlurmError::Timeout {
                jobs: left.join(", "),
                secs: timeout.as_secs(),
            });
        }
        std::thread::sleep(poll);
    }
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
pub const ANALYSIS_UNIT: &str = "analysis";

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
            .filter(|i| unit.is_none_or(|u| i.unit == u))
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
        .filter(|u| {
            u.as_str() != ANALYSIS_UNIT && u.as_str() != crate::pipeline::stages::import::NAME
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

/// Polls `squeue` until no job covering a unit of `work` is queued or
/// running (no `sbatch --wait`: bounded, and it also waits for jobs that an
/// earlier submission queued).
///
/// # Errors
/// [`SlurmError::Timeout`] after `timeout`; a failing squeue.
pub fn wait_for_units(
    work: &Work,
    timeout: Duration,
    poll: Duration,
    api: &mut dyn SlurmApi,
) -> Result<(), SlurmError> {
    let start = Instant::now();
    let ids: Vec<&str> = work
        .chains
        .iter()
        .chain(std::iter::once(&work.analysis))
        .map(|u| u.id.as_str())
        .collect();
    loop {
        let live = live_map(api)?;
        let mut left: Vec<String> = ids
            .iter()
            .filter_map(|id| live.get(*id))
            .map(|j| j.job_id.clone())
            .collect();
        left.sort();
        left.dedup();
        if left.is_empty() {
            return Ok(());
        }
        if start.elapsed() >= timeout {
            return Err(SlurmError::Timeout {
                jobs: left.join(", "),
                secs: timeout.as_secs(),
            });
        }
        std::thread::sleep(poll);
    }
}

/// What `jamming run --executor slurm` did, for the CLI to print.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub report: SubmitReport,
    /// Each unit's state after `--wait`; `None` without it.
    pub after_wait: Option<Vec<(Unit, UnitState)>>,
}

/// The executor: submits the plan's missing units, and with `wait` polls
/// until they leave the queue and collects their states.
pub struct SlurmExecutor {
    pub ctx: SubmitContext,
    /// Campaign identity for the unit ids (see [`work_from_plan`]).
    pub identity: Vec<String>,
    pub wait: Option<Duration>,
    pub poll: Duration,
    outcome: std::sync::Mutex<Option<Outcome>>,
}

impl SlurmExecutor {
    #[must_use]
    pub fn new(ctx: SubmitContext, identity: Vec<String>, wait: Option<Duration>) -> Self {
        SlurmExecutor {
            ctx,
            identity,
            wait,
            poll: Duration::from_secs(2),
            outcome: std::sync::Mutex::new(None),
        }
    }

    /// The work of `plan` as this executor identifies it.
    #[must_use]
    pub fn work(&self, plan: &Plan) -> Work {
        let id: Vec<&str> = self.identity.iter().map(String::as_str).collect();
        work_from_plan(plan, &id)
    }

    /// Submits and, with `wait`, polls until the units leave the queue;
    /// `replan` then gives the plan as the store has it now, for the units'
    /// final states. Any [`SlurmApi`] (tests use a fake queue).
    ///
    /// # Errors
    /// As [`submit`], [`wait_for_units`] and [`status`]; `replan`'s error as
    /// [`SlurmError::Record`].
    pub fn run_with(
        &self,
        plan: &Plan,
        api: &mut dyn SlurmApi,
        replan: &dyn Fn() -> Result<Plan, String>,
    ) -> Result<Outcome, SlurmError> {
        let work = self.work(plan);
        let report = submit(&work, &self.ctx, api)?;
        let after_wait = match self.wait {
            Some(t) => {
                wait_for_units(&work, t, self.poll, api)?;
                let now = replan().map_err(|reason| SlurmError::Record {
                    path: self.ctx.store.clone(),
                    reason,
                })?;
                Some(status(&self.work(&now), &self.ctx, api)?)
            }
            None => None,
        };
        Ok(Outcome { report, after_wait })
    }

    /// The outcome of the last [`Executor::execute`].
    #[must_use]
    pub fn take_outcome(&self) -> Option<Outcome> {
        self.outcome.lock().ok().and_then(|mut o| o.take())
    }
}

impl super::Executor for SlurmExecutor {
    fn name(&self) -> &'static str {
        "slurm"
    }

    fn execute(&self, runner: &Runner<'_>, plan: &Plan) -> Result<Summary, PipelineError> {
        let t0 = Instant::now();
        let replan = || {
            runner
                .plan()
                .map_err(|e| format!("re-planning after the jobs ended: {e}"))
        };
        let out = self.run_with(plan, &mut SlurmCli, &replan).map_err(|e| {
            PipelineError::Stage(crate::pipeline::stages::StageError::Failed {
                stage: "slurm",
                reason: e.to_string(),
            })
        })?;
        let summary = Summary {
            ran: out.report.submitted.len(),
            reused: out.report.decision.done.len(),
            wall_s: t0.elapsed().as_secs_f64(),
        };
        if let Ok(mut o) = self.outcome.lock() {
            *o = Some(out);
        }
        Ok(summary)
    }
}

#[cfg(test)]
mod tests {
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
        let item = |unit: &str, status| PlanItem {
            unit: unit.into(),
            stage: "s".into(),
            label: String::new(),
            key: None,
            status,
            particle_steps: 0,
            params: toml::Value::Table(Default::default()),
            inputs: Vec::new(),
            reason: crate::pipeline::Reason::Cached,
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
            units: vec![
                "chain/a".into(),
                "chain/b".into(),
                "import".into(),
                "analysis".into(),
            ],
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
