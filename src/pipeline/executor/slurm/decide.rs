//! What to submit, and what each unit's state is: pure functions of the
//! planner's view (which units are done in the store), the live queue
//! (`squeue`), and the record of earlier submissions. No Slurm commands run
//! here, so idempotency and failure reporting are unit-tested on fixtures.
//!
//! A *unit* is one `jamming exec --target` value: a simulation chain, or the
//! analysis (everything after the chains). Its id is stable across
//! submissions (a hash of the store, the campaign and the target), and every
//! job's comment lists the ids it covers, per array task:
//! `jamming:v1:<kind>:<task 0 ids>;<task 1 ids>;…` (ids joined by `,`), so a
//! second submission finds queued and running work in `squeue` and leaves it
//! alone, task by task.

use std::collections::{BTreeMap, BTreeSet};

use super::parse::{JobRecord, JobState, QueueEntry};

/// Comment prefix of every job we submit (versioned: a future layout change
/// must not misread old jobs).
pub const COMMENT_PREFIX: &str = "jamming:v1:";

/// One unit of cluster work.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unit {
    /// The `jamming exec --target` value (`chain:…` or `all`).
    pub target: String,
    /// Stable id (hex), unique to this store and campaign.
    pub id: String,
    /// All of its outputs are in the store.
    pub done: bool,
}

/// The campaign as the planner sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Work {
    pub chains: Vec<Unit>,
    pub analysis: Unit,
}

/// The comment of a job whose task `i` runs the units `tasks[i]`.
#[must_use]
pub fn comment(kind: &str, tasks: &[Vec<&str>]) -> String {
    let t: Vec<String> = tasks.iter().map(|ids| ids.join(",")).collect();
    format!("{COMMENT_PREFIX}{kind}:{}", t.join(";"))
}

/// The kind and per-task unit ids a job's comment names, or `None` for
/// someone else's job.
#[must_use]
pub fn comment_ids(comment: &str) -> Option<(&str, Vec<Vec<&str>>)> {
    let rest = comment.strip_prefix(COMMENT_PREFIX)?;
    let (kind, tasks) = rest.split_once(':')?;
    Some((
        kind,
        tasks
            .split(';')
            .map(|t| t.split(',').filter(|s| !s.is_empty()).collect())
            .collect(),
    ))
}

/// Expands squeue's `%K` (`3`, `1-2%1`, `0,4-6:2%3`) into task indices;
/// `None` for a plain job (`N/A`) or text it cannot read, which callers
/// treat as "every task".
#[must_use]
pub fn array_tasks(k: &str) -> Option<Vec<usize>> {
    let k = k
        .trim()
        .trim_start_matches('[')
        .split('%')
        .next()?
        .trim_end_matches(']');
    let mut out = Vec::new();
    for part in k.split(',') {
        let (range, step) = match part.split_once(':') {
            Some((r, s)) => (r, s.parse::<usize>().ok()?.max(1)),
            None => (part, 1),
        };
        match range.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (a.parse::<usize>().ok()?, b.parse::<usize>().ok()?);
                if b < a || b - a > 1_000_000 {
                    return None;
                }
                out.extend((a..=b).step_by(step));
            }
            None => out.push(range.parse().ok()?),
        }
    }
    Some(out)
}

/// A unit that is in the queue now.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LiveJob {
    /// What `afterok` names: the array job id for array tasks.
    pub dep_id: String,
    /// As squeue prints it (`12_3`).
    pub job_id: String,
    pub state: JobState,
    pub reason_or_nodes: String,
}

/// Unit id → the queue entry (task, or pending range of tasks) that runs it.
#[must_use]
pub fn live_units(queue: &[QueueEntry]) -> BTreeMap<String, LiveJob> {
    let mut out: BTreeMap<String, LiveJob> = BTreeMap::new();
    for e in queue.iter().filter(|e| e.state.is_live()) {
        let Some((_, tasks)) = comment_ids(&e.comment) else {
            continue;
        };
        let which = e.array_task.as_deref().and_then(array_tasks);
        let ids = tasks
            .iter()
            .enumerate()
            .filter(|(i, _)| which.as_ref().is_none_or(|w| w.contains(i)));
        for id in ids.flat_map(|(_, t)| t.iter()) {
            let job = LiveJob {
                dep_id: e.array_job_id.clone(),
                job_id: e.job_id.clone(),
                state: e.state.clone(),
                reason_or_nodes: e.reason_or_nodes.clone(),
            };
            // Prefer a running task over the array's pending remainder.
            match out.get(*id) {
                Some(prev) if prev.state == JobState::Running => {}
                _ => {
                    out.insert(id.to_string(), job);
                }
            }
        }
    }
    out
}

/// What one submission does.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Decision {
    /// Array tasks to submit: each a bundle of chain units.
    pub chain_tasks: Vec<Vec<Unit>>,
    /// Submit the analysis job.
    pub submit_analysis: bool,
    /// Live jobs the analysis job (new or queued) must wait for, besides the
    /// new array.
    pub wait_for: Vec<String>,
    /// Units skipped because they are done.
    pub done: Vec<String>,
    /// Units skipped because a job covering them is queued or running.
    pub already_queued: Vec<(String, String)>,
    /// A queued analysis job that must also wait for the new array.
    pub extend_analysis: Option<String>,
}

impl Decision {
    /// True when the submission submits nothing.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.chain_tasks.is_empty() && !self.submit_analysis && self.extend_analysis.is_none()
    }
}

/// Decides what to submit: chains that are neither done nor queued, bundled
/// `bundle` to an array task; the analysis unless done or queued.
#[must_use]
pub fn decide(work: &Work, live: &BTreeMap<String, LiveJob>, bundle: usize) -> Decision {
    let mut d = Decision::default();
    let mut pending = Vec::new();
    let mut waits = BTreeSet::new();
    for u in &work.chains {
        if u.done {
            d.done.push(u.target.clone());
        } else if let Some(j) = live.get(&u.id) {
            d.already_queued.push((u.target.clone(), j.job_id.clone()));
            waits.insert(j.dep_id.clone());
        } else {
            pending.push(u.clone());
        }
    }
    d.chain_tasks = pending
        .chunks(bundle.max(1))
        .map(<[Unit]>::to_vec)
        .collect();
    let a = &work.analysis;
    if a.done && d.chain_tasks.is_empty() && waits.is_empty() {
        d.done.push(a.target.clone());
    } else if let Some(j) = live.get(&a.id) {
        d.already_queued.push((a.target.clone(), j.job_id.clone()));
        if !d.chain_tasks.is_empty() {
            d.extend_analysis = Some(j.dep_id.clone());
        }
    } else {
        d.submit_analysis = true;
        d.wait_for = waits.into_iter().collect();
    }
    d
}

/// One earlier submission, as recorded by the submitter.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Submitted {
    pub job_id: u64,
    pub name: String,
    /// Per array task (one entry for a plain job): the unit ids it runs.
    pub tasks: Vec<Vec<String>>,
    pub array: bool,
    /// Slurm's `--output` pattern with `%x` filled in: `%A`, `%a`, `%j` left.
    pub log_dir: String,
}

impl Submitted {
    /// The log file of the task that runs `unit`, and its job reference.
    #[must_use]
    pub fn log_of(&self, unit: &str) -> Option<(String, String)> {
        let task = self
            .tasks
            .iter()
            .position(|t| t.iter().any(|u| u == unit))?;
        let dir = self.log_dir.trim_end_matches('/');
        Some(if self.array {
            (
                format!("{dir}/{}-{}_{task}.out", self.name, self.job_id),
                format!("{}_{task}", self.job_id),
            )
        } else {
            (
                format!("{dir}/{}-{}.out", self.name, self.job_id),
                self.job_id.to_string(),
            )
        })
    }
}

/// A unit's state, for `jamming status` and the end of `--wait`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum UnitState {
    Done,
    Queued {
        job: String,
        reason: String,
    },
    Running {
        job: String,
        node: String,
    },
    /// Ended without its outputs: failed, cancelled (a failed dependency),
    /// timed out; `state` is Slurm's word if it still knows the job.
    Failed {
        job: String,
        state: String,
        reason: String,
        log: String,
    },
    /// Submitted earlier, neither in the queue nor done, and Slurm no longer
    /// knows the job (older than MinJobAge, no accounting).
    Lost {
        job: String,
        log: String,
    },
    NotSubmitted,
}

impl UnitState {
    /// Short word for tables.
    #[must_use]
    pub fn word(&self) -> &'static str {
        match self {
            UnitState::Done => "done",
            UnitState::Queued { .. } => "queued",
            UnitState::Running { .. } => "running",
            // A dependent that Slurm cancelled because its dependency failed.
            UnitState::Failed { state, .. } if state == "cancelled" => "cancelled",
            UnitState::Failed { .. } => "failed",
            UnitState::Lost { .. } => "lost",
            UnitState::NotSubmitted => "not submitted",
        }
    }
}

/// Each unit's state. `ledger` is in submission order (latest last);
/// `records` maps a job reference (`12`, `12_3`) to what `scontrol show job`
/// (or jobcomp) still says about it.
#[must_use]
pub fn unit_states(
    units: &[Unit],
    live: &BTreeMap<String, LiveJob>,
    ledger: &[Submitted],
    records: &BTreeMap<String, JobRecord>,
) -> Vec<(Unit, UnitState)> {
    units
        .iter()
        .map(|u| {
            let st = if u.done {
                UnitState::Done
            } else if let Some(j) = live.get(&u.id) {
                match j.state {
                    JobState::Running => UnitState::Running {
                        job: j.job_id.clone(),
                        node: j.reason_or_nodes.clone(),
                    },
                    _ => UnitState::Queued {
                        job: j.job_id.clone(),
                        reason: j.reason_or_nodes.clone(),
                    },
                }
            } else if let Some((log, job)) = ledger.iter().rev().find_map(|s| s.log_of(&u.id)) {
                match records.get(&job) {
                    Some(r) => UnitState::Failed {
                        state: r
                            .state()
                            .map_or_else(|| "unknown".to_string(), |s| s.to_string()),
                        reason: r.get("Reason").unwrap_or("").to_string(),
                        log: r.get("StdOut").map_or(log, str::to_string),
                        job,
                    },
                    None => UnitState::Lost { job, log },
                }
            } else {
                UnitState::NotSubmitted
            };
            (u.clone(), st)
        })
        .collect()
}

/// Job references whose final state `unit_states` wants: the latest job of
/// every unit that is neither done nor live.
#[must_use]
pub fn jobs_to_look_up(
    units: &[Unit],
    live: &BTreeMap<String, LiveJob>,
    ledger: &[Submitted],
) -> Vec<String> {
    let mut out = BTreeSet::new();
    for u in units
        .iter()
        .filter(|u| !u.done && !live.contains_key(&u.id))
    {
        if let Some((_, job)) = ledger.iter().rev().find_map(|s| s.log_of(&u.id)) {
            out.insert(job);
        }
    }
    out.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::super::parse::squeue;
    use super::*;

    fn unit(t: &str, done: bool) -> Unit {
        Unit {
            target: t.to_string(),
            id: format!("id-{t}"),
            done,
        }
    }

    fn work(chains: &[(&str, bool)], analysis_done: bool) -> Work {
        Work {
            chains: chains.iter().map(|(t, d)| unit(t, *d)).collect(),
            analysis: unit("all", analysis_done),
        }
    }

    #[test]
    fn comment_round_trip_and_foreign_jobs() {
        let c = comment("sim", &[vec!["a", "b"], vec!["c"]]);
        assert_eq!(c, "jamming:v1:sim:a,b;c");
        assert_eq!(
            comment_ids(&c),
            Some(("sim", vec![vec!["a", "b"], vec!["c"]]))
        );
        assert_eq!(comment_ids("someone else's job"), None);
        assert_eq!(comment_ids("jamming:v0:sim:a"), None);
    }

    #[test]
    fn array_task_ranges() {
        assert_eq!(array_tasks("3"), Some(vec![3]));
        assert_eq!(array_tasks("1-2%1"), Some(vec![1, 2]));
        assert_eq!(array_tasks("[0,4-8:2]%3"), Some(vec![0, 4, 6, 8]));
        assert_eq!(array_tasks("N/A"), None);
        assert_eq!(array_tasks("5-2"), None);
    }

    #[test]
    fn a_pending_range_holds_only_its_own_tasks() {
        // Task 0 ended (failed); tasks 1-2 are pending: only c1, c2 are live.
        let q = squeue("5_[1-2%1]|5|1-2%1|jm-sim-x|PENDING|(JobArrayTaskLimit)|jamming:v1:sim:id-c0;id-c1;id-c2\n")
            .expect("parses");
        let live = live_units(&q);
        assert_eq!(
            live.keys().cloned().collect::<Vec<_>>(),
            vec!["id-c1".to_string(), "id-c2".to_string()]
        );
        assert_eq!(live["id-c1"].dep_id, "5");
    }

    #[test]
    fn first_submission_submits_everything_bundled() {
        let w = work(&[("c0", false), ("c1", false), ("c2", false)], false);
        let d = decide(&w, &BTreeMap::new(), 2);
        assert_eq!(d.chain_tasks.len(), 2);
        assert_eq!(d.chain_tasks[0].len(), 2);
        assert_eq!(d.chain_tasks[1][0].target, "c2");
        assert!(d.submit_analysis);
        assert!(d.wait_for.is_empty());
    }

    #[test]
    fn second_submission_while_queued_submits_nothing() {
        let w = work(&[("c0", false), ("c1", true)], false);
        let q = squeue(
            "5_[0]|5|0|jm-sim-x|PENDING|(Priority)|jamming:v1:sim:id-c0\n\
             6|6|N/A|jm-ana-y|PENDING|(Dependency)|jamming:v1:analysis:id-all\n",
        )
        .expect("parses");
        let d = decide(&w, &live_units(&q), 1);
        assert!(d.is_empty(), "{d:?}");
        assert_eq!(d.done, vec!["c1".to_string()]);
        assert_eq!(d.already_queued.len(), 2);
    }

    #[test]
    fn everything_done_submits_nothing() {
        let w = work(&[("c0", true), ("c1", true)], true);
        let d = decide(&w, &BTreeMap::new(), 1);
        assert!(d.is_empty(), "{d:?}");
        assert_eq!(d.done.len(), 3);
    }

    #[test]
    fn rerun_after_a_failure_resubmits_only_the_failed_chain_and_waits_for_the_live_one() {
        // c0 done, c1 failed (not live, not done), c2 still running.
        let w = work(&[("c0", true), ("c1", false), ("c2", false)], false);
        let q = squeue("9_2|9|2|jm-sim-x|RUNNING|vm|jamming:v1:sim:id-c0;id-c1;id-c2\n")
            .expect("parses");
        let live = live_units(&q);
        let d = decide(&w, &live, 4);
        assert_eq!(d.chain_tasks, vec![vec![unit("c1", false)]]);
        assert!(d.submit_analysis);
        assert_eq!(d.wait_for, vec!["9".to_string()]);
    }

    #[test]
    fn queued_analysis_is_extended_when_a_chain_is_resubmitted() {
        let w = work(&[("c0", false)], false);
        let q = squeue("6|6|N/A|jm-ana-y|PENDING|(Dependency)|jamming:v1:analysis:id-all\n")
            .expect("parses");
        let d = decide(&w, &live_units(&q), 1);
        assert_eq!(d.chain_tasks.len(), 1);
        assert!(!d.submit_analysis);
        assert_eq!(d.extend_analysis.as_deref(), Some("6"));
    }

    #[test]
    fn states_from_store_queue_and_ledger() {
        let units = vec![
            unit("c0", true),
            unit("c1", false),
            unit("c2", false),
            unit("all", false),
            unit("c3", false),
        ];
        let q = squeue("9_2|9|2|jm-sim-x|RUNNING|vm|jamming:v1:sim:id-c0;id-c1;id-c2\n")
            .expect("parses");
        let live = live_units(&q);
        let ledger = vec![
            Submitted {
                job_id: 9,
                name: "jm-sim-x".into(),
                tasks: vec![
                    vec!["id-c0".into()],
                    vec!["id-c1".into()],
                    vec!["id-c2".into()],
                ],
                array: true,
                log_dir: "/s/slurm/logs".into(),
            },
            Submitted {
                job_id: 10,
                name: "jm-ana-y".into(),
                tasks: vec![vec!["id-all".into()]],
                array: false,
                log_dir: "/s/slurm/logs/".into(),
            },
        ];
        assert_eq!(
            jobs_to_look_up(&units, &live, &ledger),
            vec!["10".to_string(), "9_1".to_string()]
        );
        let mut records = BTreeMap::new();
        records.insert(
            "9_1".to_string(),
            super::super::parse::scontrol_jobs(
                "JobId=11 ArrayJobId=9 ArrayTaskId=1 JobState=FAILED Reason=NonZeroExitCode\n",
            )
            .remove(0),
        );
        let st = unit_states(&units, &live, &ledger, &records);
        assert_eq!(st[0].1, UnitState::Done);
        assert_eq!(
            st[1].1,
            UnitState::Failed {
                job: "9_1".into(),
                state: "failed".into(),
                reason: "NonZeroExitCode".into(),
                log: "/s/slurm/logs/jm-sim-x-9_1.out".into()
            }
        );
        assert_eq!(
            st[2].1,
            UnitState::Running {
                job: "9_2".into(),
                node: "vm".into()
            }
        );
        assert_eq!(
            st[3].1,
            UnitState::Lost {
                job: "10".into(),
                log: "/s/slurm/logs/jm-ana-y-10.out".into()
            }
        );
        assert_eq!(st[4].1, UnitState::NotSubmitted);
    }
}
