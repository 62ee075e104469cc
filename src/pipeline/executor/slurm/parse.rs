//! Parsers for what the Slurm commands print: `sbatch --parsable`, `squeue`
//! with our fixed `--format`, `scontrol show job`, and `jobcomp/filetxt`
//! lines. Pure text in, typed records out, so every quirk seen on a real
//! cluster becomes a unit test on canned text.

use std::collections::BTreeMap;
use std::fmt;

/// The `squeue --format` the executor asks for: fields separated by `|`, which
/// cannot occur in our job names or comments (we write both).
/// Job id (`%i`, e.g. `12_3` or `12_[4-7%2]`), array job id (`%F`), array task
/// (`%K`), name (`%j`), state (`%T`), reason or node list (`%R`), comment (`%k`).
pub const SQUEUE_FORMAT: &str = "%i|%F|%K|%j|%T|%R|%k";

/// One line of `squeue -h -o SQUEUE_FORMAT`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QueueEntry {
    /// As squeue prints it: `12`, `12_3`, or `12_[4-7%2]` for pending tasks.
    pub job_id: String,
    /// The job id that dependencies name: the array's id for array tasks.
    pub array_job_id: String,
    /// Array task id(s) (`3`, `4-7%2`), or `None` for a plain job.
    pub array_task: Option<String>,
    pub name: String,
    pub state: JobState,
    /// The pending reason (`(Dependency)`) or the node list of a running job.
    pub reason_or_nodes: String,
    pub comment: String,
}

/// The job states the executor distinguishes, from Slurm's long names.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum JobState {
    Pending,
    Running,
    /// Requeued, completing, configuring, suspended, resizing: alive, not done.
    Other(String),
    Completed,
    Failed,
    Cancelled,
    Timeout,
    OutOfMemory,
    NodeFail,
}

impl JobState {
    /// Maps a Slurm state word (`PENDING`, `CANCELLED by 0`, `FAILED`, ...).
    #[must_use]
    pub fn parse(word: &str) -> JobState {
        let w = word
            .split_whitespace()
            .next()
            .unwrap_or("")
            .trim_end_matches('+');
        match w {
            "PENDING" | "PD" => JobState::Pending,
            "RUNNING" | "R" => JobState::Running,
            "COMPLETED" | "CD" => JobState::Completed,
            "FAILED" | "F" | "BOOT_FAIL" | "DEADLINE" => JobState::Failed,
            "CANCELLED" | "CA" => JobState::Cancelled,
            "TIMEOUT" | "TO" => JobState::Timeout,
            "OUT_OF_MEMORY" | "OOM" => JobState::OutOfMemory,
            "NODE_FAIL" | "NF" => JobState::NodeFail,
            other => JobState::Other(other.to_string()),
        }
    }

    /// Still in the queue: it may yet produce its outputs.
    #[must_use]
    pub fn is_live(&self) -> bool {
        matches!(
            self,
            JobState::Pending | JobState::Running | JobState::Other(_)
        )
    }

    /// Ended without success.
    #[must_use]
    pub fn is_failure(&self) -> bool {
        matches!(
            self,
            JobState::Failed
                | JobState::Cancelled
                | JobState::Timeout
                | JobState::OutOfMemory
                | JobState::NodeFail
        )
    }
}

impl fmt::Display for JobState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            JobState::Pending => "queued",
            JobState::Running => "running",
            JobState::Other(s) => return write!(f, "{}", s.to_lowercase()),
            JobState::Completed => "completed",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
            JobState::Timeout => "timeout",
            JobState::OutOfMemory => "out-of-memory",
            JobState::NodeFail => "node-fail",
        };
        f.write_str(s)
    }
}

/// A parse failure, with the offending text so the message can show it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParseError {
    pub what: &'static str,
    pub text: String,
    pub reason: String,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cannot parse {} {:?}: {}",
            self.what, self.text, self.reason
        )
    }
}

impl std::error::Error for ParseError {}

/// `sbatch --parsable` prints `<jobid>` or `<jobid>;<cluster>`.
///
/// # Errors
/// When the first line is not a decimal job id.
pub fn sbatch_job_id(stdout: &str) -> Result<u64, ParseError> {
    let line = stdout
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("");
    let id = line.split(';').next().unwrap_or("");
    id.parse::<u64>().map_err(|e| ParseError {
        what: "sbatch output",
        text: stdout.to_string(),
        reason: format!("expected a job id: {e}"),
    })
}

/// Parses `squeue -h -o SQUEUE_FORMAT` output (one job or task per line).
///
/// # Errors
/// When a non-empty line does not have the seven `|`-separated fields.
pub fn squeue(stdout: &str) -> Result<Vec<QueueEntry>, ParseError> {
    let mut out = Vec::new();
    for line in stdout.lines() {
        if line.trim().is_empty() {
            continue;
        }
        // The comment is last and the only free-text field: split at most 7 ways.
        let f: Vec<&str> = line.splitn(7, '|').collect();
        if f.len() != 7 {
            return Err(ParseError {
                what: "squeue line",
                text: line.to_string(),
                reason: format!("expected 7 '|'-separated fields, found {}", f.len()),
            });
        }
        let task = f[2].trim();
        out.push(QueueEntry {
            job_id: f[0].trim().to_string(),
            array_job_id: f[1].trim().to_string(),
            array_task: (!task.is_empty() && task != "N/A").then(|| task.to_string()),
            name: f[3].trim().to_string(),
            state: JobState::parse(f[4].trim()),
            reason_or_nodes: f[5].trim().to_string(),
            comment: if f[6].trim() == "(null)" {
                String::new()
            } else {
                f[6].trim().to_string()
            },
        });
    }
    Ok(out)
}

/// One job record from `scontrol show job` or a `jobcomp/filetxt` line: the
/// `Key=Value` pairs as printed.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct JobRecord {
    pub fields: BTreeMap<String, String>,
}

impl JobRecord {
    #[must_use]
    pub fn get(&self, key: &str) -> Option<&str> {
        self.fields
            .get(key)
            .map(String::as_str)
            .filter(|v| *v != "(null)")
    }

    /// `JobState` (scontrol and jobcomp both use it).
    #[must_use]
    pub fn state(&self) -> Option<JobState> {
        self.get("JobState").map(JobState::parse)
    }

    /// `JobId` as a number.
    #[must_use]
    pub fn job_id(&self) -> Option<u64> {
        self.get("JobId").and_then(|v| v.parse().ok())
    }

    /// `ExitCode=3:0` → `(3, 0)`: the exit status and the terminating signal.
    #[must_use]
    pub fn exit_code(&self) -> Option<(i32, i32)> {
        let v = self.get("ExitCode")?;
        let (a, b) = v.split_once(':')?;
        Some((a.parse().ok()?, b.parse().ok()?))
    }

    /// The job name (`JobName` in scontrol, `Name` in jobcomp).
    #[must_use]
    pub fn name(&self) -> Option<&str> {
        self.get("JobName").or_else(|| self.get("Name"))
    }
}

/// Splits `Key=Value Key=Value ...` text into fields. Values never contain
/// spaces in the fields we read, except where Slurm prints a free-text field
/// last on its line (`Comment=`, `Command=`, `StdOut=`, `Reason=`): a token
/// without `=` is appended to the value before it.
fn fields_into(text: &str, fields: &mut BTreeMap<String, String>) {
    for line in text.lines() {
        let mut last: Option<String> = None;
        for tok in line.split_whitespace() {
            match tok.split_once('=') {
                Some((k, v))
                    if !k.is_empty()
                        && k.chars()
                            .all(|c| c.is_ascii_alphanumeric() || "/:_-".contains(c)) =>
                {
                    // `ReqB:S:C:T=0:0:*:*` and `MinCPUsNode=1` alike: keep as is.
                    fields.insert(k.to_string(), v.to_string());
                    last = Some(k.to_string());
                }
                _ => {
                    if let Some(k) = &last
                        && let Some(v) = fields.get_mut(k)
                    {
                        v.push(' ');
                        v.push_str(tok);
                    }
                }
            }
        }
    }
}

/// Parses `scontrol show job [ID]` output: records are separated by blank
/// lines; an array job prints one record per task.
#[must_use]
pub fn scontrol_jobs(stdout: &str) -> Vec<JobRecord> {
    let mut out = Vec::new();
    for block in stdout.split("\n\n") {
        if block.trim().is_empty() {
            continue;
        }
        let mut rec = JobRecord::default();
        fields_into(block, &mut rec.fields);
        if rec.fields.contains_key("JobId") {
            out.push(rec);
        }
    }
    out
}

/// Parses a `jobcomp/filetxt` file: one `Key=Value ...` record per line.
#[must_use]
pub fn jobcomp(text: &str) -> Vec<JobRecord> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .filter_map(|l| {
            let mut rec = JobRecord::default();
            fields_into(l, &mut rec.fields);
            rec.fields.contains_key("JobId").then_some(rec)
        })
        .collect()
}

/// Parses `sacct -n -P -X --format=JobID,State,ExitCode` (one `|`-separated
/// line per job or array task) into records with the scontrol field names.
#[must_use]
pub fn sacct(stdout: &str) -> Vec<JobRecord> {
    stdout
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.trim().split('|').collect();
            let [id, state, exit] = f.as_slice() else {
                return None;
            };
            let mut rec = JobRecord::default();
            rec.fields.insert("JobId".into(), (*id).to_string());
            rec.fields.insert("JobState".into(), (*state).to_string());
            rec.fields.insert("ExitCode".into(), (*exit).to_string());
            Some(rec)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sbatch_parsable_with_and_without_cluster() {
        assert_eq!(sbatch_job_id("42\n"), Ok(42));
        assert_eq!(sbatch_job_id("1234;ci\n"), Ok(1234));
        let err = sbatch_job_id("sbatch: error: Batch job submission failed")
            .expect_err("must be refused");
        assert!(err.to_string().contains("expected a job id"), "{err}");
    }

    // Captured on the CI cluster (Slurm 22.05.8): a throttled array with one
    // running task, the pending remainder folded into one line, and a job
    // whose comment is unset.
    const SQUEUE: &str = "\
1_[1-2%1]|1|1-2%1|jm-sim-abc|PENDING|(JobArrayTaskLimit)|jamming:v1:sim:aa,bb
1_0|1|0|jm-sim-abc|RUNNING|vm|jamming:v1:sim:aa,bb
4|4|N/A|dep|PENDING|(Dependency)|(null)
";

    #[test]
    fn squeue_lines_become_entries() {
        let q = squeue(SQUEUE).expect("parses");
        assert_eq!(q.len(), 3);
        assert_eq!(q[0].array_job_id, "1");
        assert_eq!(q[0].array_task.as_deref(), Some("1-2%1"));
        assert_eq!(q[0].state, JobState::Pending);
        assert_eq!(q[1].state, JobState::Running);
        assert_eq!(q[1].reason_or_nodes, "vm");
        assert_eq!(q[1].comment, "jamming:v1:sim:aa,bb");
        assert_eq!(q[2].array_task, None);
        assert_eq!(q[2].comment, "");
    }

    #[test]
    fn squeue_rejects_a_short_line() {
        let err = squeue("1|1|N/A|x|PENDING\n").expect_err("must be refused");
        assert!(err.reason.contains("found 5"), "{err}");
    }

    #[test]
    fn states_map_and_classify() {
        assert_eq!(JobState::parse("CANCELLED by 0"), JobState::Cancelled);
        assert_eq!(JobState::parse("CANCELLED+"), JobState::Cancelled);
        assert!(JobState::parse("COMPLETING").is_live());
        assert!(JobState::parse("REQUEUED").is_live());
        assert!(!JobState::Completed.is_live());
        assert!(JobState::Timeout.is_failure());
        assert!(!JobState::Completed.is_failure());
        assert!(!JobState::Pending.is_failure());
    }

    // Captured on the CI cluster: a failed job and its dependent, cancelled by
    // DependencyParameters=kill_invalid_depend.
    const SCONTROL: &str = "JobId=3 JobName=failer
   UserId=root(0) GroupId=root(0) MCS_label=N/A
   JobState=FAILED Reason=NonZeroExitCode Dependency=(null)
   Requeue=1 Restarts=0 BatchFlag=1 Reboot=0 ExitCode=3:0
   Socks/Node=* NtasksPerN:B:S:C=0:0:*:* CoreSpec=*
   Comment=jamming:v1:analysis:ff 
   StdOut=/tmp/my logs/f.out

JobId=4 JobName=dep
   JobState=CANCELLED Reason=DependencyNeverSatisfied Dependency=afterok:3(failed)
   ExitCode=0:0
   StdOut=/tmp/jt/d.out

";

    #[test]
    fn scontrol_records_split_and_read() {
        let jobs = scontrol_jobs(SCONTROL);
        assert_eq!(jobs.len(), 2);
        assert_eq!(jobs[0].job_id(), Some(3));
        assert_eq!(jobs[0].name(), Some("failer"));
        assert_eq!(jobs[0].state(), Some(JobState::Failed));
        assert_eq!(jobs[0].exit_code(), Some((3, 0)));
        assert_eq!(jobs[0].get("Dependency"), None, "(null) reads as absent");
        assert_eq!(jobs[0].get("Comment"), Some("jamming:v1:analysis:ff"));
        assert_eq!(
            jobs[0].get("StdOut"),
            Some("/tmp/my logs/f.out"),
            "a space in a path survives"
        );
        assert_eq!(jobs[1].state(), Some(JobState::Cancelled));
        assert_eq!(jobs[1].get("Reason"), Some("DependencyNeverSatisfied"));
    }

    #[test]
    fn sacct_lines() {
        // `sacct -n -P -X -j 12_3 --format=JobID,State,ExitCode` on a cluster
        // with accounting; a line with a missing field is skipped.
        let recs = sacct("12_3|CANCELLED by 0|0:0\n13|TIMEOUT|0:15\nbad|line\n");
        assert_eq!(recs.len(), 2);
        assert_eq!(recs[0].get("JobId"), Some("12_3"));
        assert_eq!(recs[0].state(), Some(JobState::Cancelled));
        assert_eq!(recs[1].state(), Some(JobState::Timeout));
        assert_eq!(recs[1].exit_code(), Some((0, 15)));
    }

    #[test]
    fn jobcomp_lines() {
        let text = "JobId=3 UserId=root(0) GroupId=root(0) Name=failer JobState=FAILED Partition=debug ExitCode=3:0 \n\
JobId=2 UserId=root(0) Name=jm-sim-abc JobState=COMPLETED ArrayJobId=1 ArrayTaskId=0 DerivedExitCode=0:0 ExitCode=0:0 \n";
        let recs = jobcomp(text);
        assert_eq!(recs.len(), 2);
        assert_eq!(recs[0].name(), Some("failer"));
        assert_eq!(recs[0].exit_code(), Some((3, 0)));
        assert_eq!(recs[1].get("ArrayJobId"), Some("1"));
        assert_eq!(recs[1].state(), Some(JobState::Completed));
    }
}
