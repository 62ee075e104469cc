//! Submission: what is neither done nor queued goes out, the chains as job
//! arrays, the analysis as one job waiting for them.

use super::api::live_map;
use super::decide::{self, Decision, Work};
use super::records::{Record, write_record};
use super::{SlurmApi, SlurmError, SubmitContext, script, unit_id};

/// Most tasks per job array (Slurm's default `MaxArraySize` is 1001).
pub const MAX_ARRAY_TASKS: usize = 1000;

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
    let analysis_options = ctx.config.analysis_options();
    script::validate(&analysis_options)?;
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
        let id = submit_job(
            ctx,
            api,
            &script::JobScript {
                name: &name,
                comment: &decide::comment("sim", &ids),
                log_dir: &log_dir_s,
                exec_argv: &ctx.exec_argv,
                tasks: &tasks,
                array: true,
                after_ok: &[],
                options: &options,
            },
            "sim",
            group
                .iter()
                .map(|t| t.iter().map(|u| (u.target.clone(), u.id.clone())).collect())
                .collect(),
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
        let argv = analysis_argv(&ctx.exec_argv, analysis_options.cpus_per_task);
        let id = submit_job(
            ctx,
            api,
            &script::JobScript {
                name: &name,
                comment: &decide::comment("analysis", &[vec![a.id.as_str()]]),
                log_dir: &log_dir_s,
                exec_argv: &argv,
                tasks: &tasks,
                array: false,
                after_ok: &after,
                options: &analysis_options,
            },
            "analysis",
            vec![vec![(a.target.clone(), a.id.clone())]],
        )?;
        report.submitted.push((id, name, 1, vec![a.target.clone()]));
    }
    Ok(report)
}

/// The analysis job's command: the chains' with its own thread count
/// (`--threads` follows the job's CPUs; 1 when it asks for none).
#[must_use]
pub fn analysis_argv(exec_argv: &[String], cpus: Option<u32>) -> Vec<String> {
    let mut v = exec_argv.to_vec();
    if let Some(i) = v.iter().position(|a| a == "--threads")
        && let Some(n) = v.get_mut(i + 1)
    {
        *n = cpus.unwrap_or(1).to_string();
    }
    v
}

/// Renders `job`, submits it and records the submission (`kind`, and per
/// task its (target, unit id) pairs) so that a later status or resubmission
/// finds it; returns the job id. One path for the chain arrays and the
/// analysis job, so their records cannot differ in what they keep.
fn submit_job(
    ctx: &SubmitContext,
    api: &mut dyn SlurmApi,
    job: &script::JobScript<'_>,
    kind: &str,
    tasks: Vec<Vec<(String, String)>>,
) -> Result<u64, SlurmError> {
    let id = api.sbatch(&script::render(job)?)?;
    write_record(
        ctx,
        &Record {
            job_id: id,
            name: job.name.to_string(),
            kind: kind.into(),
            array: job.array,
            log_dir: job.log_dir.to_string(),
            tasks,
            after_ok: job.after_ok.to_vec(),
        },
    )?;
    Ok(id)
}
