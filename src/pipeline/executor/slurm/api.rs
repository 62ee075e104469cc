//! The Slurm commands, behind a trait: the executor only ever talks to a
//! [`SlurmApi`], so tests drive it with a fake queue and the real client
//! commands ([`SlurmCli`]) stay in one place.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::process::{Command, Stdio};

use super::SlurmError;
use super::decide::{self, LiveJob};
use super::parse::{self, JobRecord, QueueEntry};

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

/// Units queued or running, by unit id (from the jobs' comments).
pub(super) fn live_map(api: &mut dyn SlurmApi) -> Result<BTreeMap<String, LiveJob>, SlurmError> {
    Ok(decide::live_units(&api.squeue()?))
}
