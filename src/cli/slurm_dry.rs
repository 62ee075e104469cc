//! `jamming run --executor slurm --dry-run`: what a submission would send,
//! priced so a cluster user can act on it — the job arrays and their sizes,
//! each task's expected wall time against `--time` (with a warning when a
//! task will rely on checkpoint-and-requeue, or outruns any partition's
//! limit), memory and disk per task, the analysis job's own CPUs and time
//! limit, its wall time (at `[cost]`'s analysis rates) and memory, labelled
//! estimates, the critical path (the longest array task: a task runs its
//! bundle's chains one after another), and with `--show-scripts` the sbatch
//! scripts themselves. The prices are the library's
//! (`pipeline::executor::slurm::price`, each chain at the `bench.json` rate
//! of the nearest measured N, else `[cost]`). Nothing is submitted and
//! nothing is written; this file only prints.

use std::collections::BTreeMap;

use jamming::pipeline::config::Config;
use jamming::pipeline::executor::slurm::price::{
    AnalysisPrice, ArrayPrice, SANE_TASK_S, campaign_total, critical_path, slurm_bytes,
    slurm_seconds,
};
use jamming::pipeline::executor::slurm::{self, MAX_ARRAY_TASKS, SlurmApi as _, SlurmCli, script};
use jamming::pipeline::pricing::{ChainCost, Pricing, chain_costs, speedup};
use jamming::pipeline::{Plan, Runner};

use super::Global;
use super::slurm::SlurmArgs;

/// `h:mm:ss` (days as hours).
#[must_use]
pub fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

fn mib(b: f64) -> String {
    if b >= 1024.0 * 1024.0 * 1024.0 {
        format!("{:.1} GiB", b / (1024.0 * 1024.0 * 1024.0))
    } else {
        format!("{:.0} MiB", (b / (1024.0 * 1024.0)).ceil())
    }
}

/// Each task's wall seconds (its chains one after another).
fn priced_walls<'a>(tasks: &'a [Vec<&ChainCost>]) -> impl Iterator<Item = f64> + 'a {
    tasks.iter().map(|t| t.iter().map(|c| c.wall_s).sum())
}

/// Sizes as `16, 64`.
fn join(ns: &[u64]) -> String {
    ns.iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// How the wall times of `chains` scale with `cpus`, in words: each
/// distinct measurement once, naming its N when there are several.
fn scaling(chains: &[&ChainCost], cpus: f64) -> String {
    let mut seen: Vec<(Option<u64>, Option<u64>)> = Vec::new();
    for c in chains {
        let k = (c.price.share.map(f64::to_bits), c.price.measured_n);
        if !seen.contains(&k) {
            seen.push(k);
        }
    }
    let several = seen.len() > 1;
    seen.iter()
        .map(|&(s, n)| match (s.map(f64::from_bits), n) {
            (Some(s), Some(n)) => format!(
                "Amdahl with serial share {s:.3} (bench.json, N = {n}): {:.2}x on {cpus} CPUs",
                speedup(cpus, s)
            ),
            (_, Some(n)) if several => format!(
                "perfect scaling assumed at N = {n} ({cpus}x on {cpus} CPUs): bench.json has no serial_share there"
            ),
            _ => format!(
                "perfect scaling assumed ({cpus}x on {cpus} CPUs): the store's bench.json has no serial_share"
            ),
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// `jamming run --executor slurm --dry-run`: the jobs, their sizes, wall
/// times and the critical path (`show_scripts`: and their sbatch scripts;
/// `json`: as one JSON object).
pub fn run(
    global: &Global,
    slurm_args: &SlurmArgs,
    show_scripts: bool,
    json: bool,
    config: &Config,
    planner: &Runner<'_>,
    plan: &Plan,
) -> anyhow::Result<()> {
    let settings = super::slurm::settings(config, slurm_args)?;
    let campaign = super::slurm::Campaign::of(global, config)?;
    let ctx = campaign.context(settings.clone())?;
    let options = settings.sbatch_options();
    let identity = campaign.identity();
    let id: Vec<&str> = identity.iter().map(String::as_str).collect();
    let work = slurm::work_from_plan(plan, &id);
    // The queue, when this machine can read it: queued units are not
    // submitted twice.
    let (live, queue_note) = match SlurmCli.squeue() {
        Ok(q) => (
            slurm::decide::live_units(&q),
            "the queue was read".to_string(),
        ),
        // One line however many lines squeue printed (a client without a
        // configured cluster prints four): the plan's layout stays intact.
        Err(e) => (
            BTreeMap::new(),
            format!(
                "the queue could not be read ({}); assuming nothing is queued",
                e.to_string()
                    .lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty())
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
        ),
    };
    let bundle = settings.bundle.unwrap_or(1);
    let decision = slurm::decide::decide(&work, &live, bundle);

    let cpus = f64::from(settings.cpus_per_task.unwrap_or(1));
    let pricing = Pricing::of(planner.store, config);
    let (rate, basis) = (pricing.rate, pricing.basis.clone());
    let cost = chain_costs(config, plan, &pricing, cpus);
    let bench = pricing.bench;
    let limit = options.time.as_deref().and_then(slurm_seconds);
    let lead = f64::from(options.signal_lead_s);
    let mem_limit = options.mem.as_deref().and_then(slurm_bytes);

    let mut json_jobs = Vec::new();
    let mut text: Vec<String> = Vec::new();
    text.push(format!(
        "slurm dry run: nothing submitted ({queue_note}); bundle {bundle}, --cpus-per-task {}, --time {}, --mem {}",
        cpus,
        options.time.as_deref().unwrap_or("(partition default)"),
        options.mem.as_deref().unwrap_or("(partition default)")
    ));
    let mut warnings = Vec::new();
    let mut scripts = Vec::new();
    let log_dir = ctx.log_dir().display().to_string();
    let mut array_names = Vec::new();
    // Every array task to submit: its chains, run one after another.
    let mut all_tasks: Vec<Vec<&ChainCost>> = Vec::new();
    for (ai, group) in decision.chain_tasks.chunks(MAX_ARRAY_TASKS).enumerate() {
        let ids: Vec<Vec<&str>> = group
            .iter()
            .map(|t| t.iter().map(|u| u.id.as_str()).collect())
            .collect();
        let flat: Vec<&str> = ids.iter().flatten().copied().collect();
        let name = format!("jm-sim-{}", &slurm::unit_id(&flat)[..12]);
        let ArrayPrice {
            tasks: priced,
            wall_min: wmin,
            wall_max: wmax,
            mem_max,
            disk_max,
            disk_sum,
            requeue_tasks,
            requeues_max,
        } = ArrayPrice::of(group, &cost, limit, lead);
        all_tasks.extend(priced);
        text.push(format!(
            "  job array {} ({}): {} tasks of {} chain(s) each{}",
            ai + 1,
            name,
            group.len(),
            bundle,
            options
                .array_throttle
                .map_or(String::new(), |t| format!(", at most {t} at once"))
        ));
        text.push(format!(
            "    expected wall per task: {} .. {} (limit {}); memory per task ≈ {} (estimate); disk per task ≤ {}, all tasks ≤ {}",
            hms(wmin),
            hms(wmax),
            options.time.as_deref().unwrap_or("partition default"),
            mib(mem_max),
            mib(disk_max),
            mib(disk_sum)
        ));
        if requeue_tasks > 0 {
            let w = format!(
                "warning: {requeue_tasks} of {} tasks of {name} cannot finish within --time {} (minus the {lead} s signal lead): they checkpoint and rely on requeues (up to {requeues_max} each, ~2 min in the queue per requeue); raise --time or --cpus-per-task",
                group.len(),
                options.time.as_deref().unwrap_or("")
            );
            text.push(format!("    {w}"));
            warnings.push(w);
        }
        // No limit given: the partition's applies, which no cluster sets
        // beyond a few days.
        if limit.is_none() && wmax > SANE_TASK_S {
            let long = priced_walls(&all_tasks[all_tasks.len() - group.len()..])
                .filter(|w| *w > SANE_TASK_S)
                .count();
            let w = format!(
                "warning: {long} of {} tasks of {name} need more than {} at {cpus} CPUs (the longest ≈ {}) and no --time is given: partitions end jobs after one to seven days; give --time (a task then checkpoints and requeues) and more --cpus-per-task",
                group.len(),
                hms(SANE_TASK_S),
                hms(wmax)
            );
            text.push(format!("    {w}"));
            warnings.push(w);
        }
        if let Some(m) = mem_limit
            && mem_max > m
        {
            let w = format!(
                "warning: {name}: a task may need ≈ {} but --mem is {}",
                mib(mem_max),
                options.mem.as_deref().unwrap_or("")
            );
            text.push(format!("    {w}"));
            warnings.push(w);
        }
        let tasks: Vec<Vec<String>> = group
            .iter()
            .map(|t| t.iter().map(|u| u.target.clone()).collect())
            .collect();
        if show_scripts {
            scripts.push(script::render(&script::JobScript {
                name: &name,
                comment: &slurm::decide::comment("sim", &ids),
                log_dir: &log_dir,
                exec_argv: &ctx.exec_argv,
                tasks: &tasks,
                array: true,
                after_ok: &[],
                options: &options,
            })?);
        }
        json_jobs.push(serde_json::json!({
            "name": name, "kind": "sim", "tasks": group.len(),
            "wall_s_min": wmin, "wall_s_max": wmax,
            "requeue_tasks": requeue_tasks, "mem_bytes": mem_max, "disk_bytes_max": disk_max,
            "targets": tasks,
        }));
        array_names.push(name);
    }
    // The analysis job: its stages still to run, priced at `[cost]`'s
    // rates per sample and per state point on its own CPUs; its memory
    // from the series the averages stage reads at once.
    let ana_options = settings.analysis_options();
    let ana_cpus = f64::from(ana_options.cpus_per_task.unwrap_or(1));
    let ana_limit = ana_options.time.as_deref().and_then(slurm_seconds);
    let AnalysisPrice {
        stages: ana_stages,
        cost: ana_cost,
        mem_bytes: ana_mem,
    } = AnalysisPrice::of(plan, config, ana_cpus);
    let ana_wall = ana_cost.wall_s;
    if decision.submit_analysis {
        let a = &work.analysis;
        let name = format!("jm-ana-{}", &a.id[..12.min(a.id.len())]);
        let mut after = decision.wait_for.clone();
        after.extend(array_names.iter().cloned());
        text.push(format!(
            "  job {name}: the analysis (averages, fits, report tables), after {}; --cpus-per-task {}, --time {} (its own: --analysis-cpus-per-task, --analysis-time)",
            if after.is_empty() {
                "nothing (every chain is done)".to_string()
            } else {
                format!("afterok:{}", after.join(":"))
            },
            ana_options
                .cpus_per_task
                .map_or_else(|| "(partition default)".to_string(), |c| c.to_string()),
            ana_options.time.as_deref().unwrap_or("(partition default)")
        ));
        let wall_text = if ana_stages.is_empty() {
            "expected wall: 0 (every stage is stored)".to_string()
        } else {
            format!(
                "expected wall ≈ {} at {ana_cpus} CPUs (estimate: {} stages to run, {:.3e} kept samples, {} state points; {})",
                hms(ana_wall),
                ana_stages.len(),
                ana_cost.samples,
                ana_cost.points,
                ana_cost.basis
            )
        };
        text.push(format!(
            "    {wall_text}; memory ≈ {} (estimate: the program plus every run's trimmed series, twice for decoding)",
            mib(ana_mem)
        ));
        if let Some(t) = ana_limit
            && ana_wall > (t - lead).max(1.0)
        {
            let w = format!(
                "warning: {name}: the analysis may need ≈ {} but --analysis-time is {} (it does not checkpoint; a resubmission skips its finished stages)",
                hms(ana_wall),
                ana_options.time.as_deref().unwrap_or("")
            );
            text.push(format!("    {w}"));
            warnings.push(w);
        }
        if show_scripts {
            let tasks = vec![vec![a.target.clone()]];
            // The array job ids are known only after sbatch: the script
            // shows the arrays' names in their place.
            scripts.push(script::render(&script::JobScript {
                name: &name,
                comment: &slurm::decide::comment("analysis", &[vec![a.id.as_str()]]),
                log_dir: &log_dir,
                exec_argv: &slurm::analysis_argv(&ctx.exec_argv, ana_options.cpus_per_task),
                tasks: &tasks,
                array: false,
                after_ok: &after,
                options: &ana_options,
            })?);
        }
        json_jobs.push(serde_json::json!({
            "name": name, "kind": "analysis", "tasks": 1, "after_ok": after,
            "wall_s_estimate": ana_wall,
            "cpus_per_task": ana_options.cpus_per_task,
            "time": ana_options.time,
            "stages_to_run": ana_stages,
            "kept_samples": ana_cost.samples,
            "state_points": ana_cost.points,
            "basis": ana_cost.basis,
            "mem_bytes": ana_mem,
        }));
    }
    if decision.is_empty() {
        text.push("  nothing to submit".to_string());
    }
    text.push(format!(
        "  done in the store: {} units; already queued: {}",
        decision.done.len(),
        decision.already_queued.len()
    ));
    // The critical path: the longest array task still to run (a task runs
    // its chains one after another, each chain's runs in sequence, each
    // starting from the previous one's configuration); a chain already
    // queued counts as a task of its own.
    for (target, _) in &decision.already_queued {
        if let Some(c) = cost.get(target.as_str())
            && !all_tasks.iter().flatten().any(|x| x.label == c.label)
        {
            all_tasks.push(vec![c]);
        }
    }
    let crit = critical_path(&all_tasks);
    let (total_ps, core_h) = campaign_total(&cost);
    let then = if ana_stages.is_empty() {
        "then the analysis job".to_string()
    } else {
        format!("then the analysis job (≈ {}, estimate)", hms(ana_wall))
    };
    match &crit {
        Some((t, ps, w)) if t.len() == 1 => text.push(format!(
            "critical path: chain {}: {:.3e} particle-steps ≈ {} wall at {} CPUs ({}), {then}",
            t[0].name(),
            *ps as f64,
            hms(*w),
            cpus,
            scaling(t, cpus)
        )),
        Some((t, ps, w)) => text.push(format!(
            "critical path: an array task of {} chains run one after another (bundle {bundle}), {}: {:.3e} particle-steps ≈ {} wall at {} CPUs ({}), {then}",
            t.len(),
            t.iter().map(|c| c.name()).collect::<Vec<_>>().join(" + "),
            *ps as f64,
            hms(*w),
            cpus,
            scaling(t, cpus)
        )),
        None => text.push("critical path: no simulation left to run".to_string()),
    }
    let measured: Vec<u64> = bench
        .as_ref()
        .map(|b| b.measured().iter().map(|r| r.n).collect())
        .unwrap_or_default();
    text.push(format!(
        "campaign: {:.3e} particle-steps ≈ {} core-hours; throughput {rate:.2e} particle-steps/core-s, {basis}{}",
        total_ps as f64,
        super::plan::core_hours(core_h),
        if measured.len() > 1 {
            format!(
                "; each chain at the rate of the nearest measured N (N = {})",
                join(&measured)
            )
        } else {
            String::new()
        }
    ));
    let mut campaign_n: Vec<u64> = config.chains.iter().map(|c| c.n).collect();
    campaign_n.sort_unstable();
    campaign_n.dedup();
    let missing: Vec<u64> = campaign_n
        .iter()
        .copied()
        .filter(|n| !measured.contains(n))
        .collect();
    if let Some(&n_max) = campaign_n.last()
        && !missing.is_empty()
    {
        let w = format!(
            "note: the rate was not measured at the campaign's {}{}; run `jamming bench --config {}{}` on a compute node for a price that holds",
            if missing.contains(&n_max) {
                format!("largest N = {n_max}")
            } else {
                format!("N = {}", join(&missing))
            },
            if measured.is_empty() {
                String::new()
            } else {
                format!(
                    " (bench.json: N = {}; each chain is priced at the nearest measured N)",
                    join(&measured)
                )
            },
            config.path.display(),
            if config.preset.is_empty() {
                String::new()
            } else {
                format!(" --preset {}", config.preset)
            }
        );
        text.push(w.clone());
        warnings.push(w);
    }
    for sc in &scripts {
        text.push(format!("---- sbatch script ----\n{sc}"));
    }
    if json {
        outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "jobs": json_jobs,
                "critical_path": crit.map(|(t, ps, w)| serde_json::json!({
                    "chains": t.iter().map(|c| serde_json::json!({
                        "n": c.n, "phi": c.phi, "seed": c.seed,
                        "particle_steps": c.particle_steps,
                        "wall_s": c.wall_s,
                        "rate_measured_at_n": c.price.measured_n,
                    })).collect::<Vec<_>>(),
                    "particle_steps": ps,
                    "wall_s": w,
                })),
                "bundle": bundle,
                "cpus_per_task": cpus,
                "serial_share": bench.as_ref().and_then(|b| b.serial_share),
                "warnings": warnings,
                "scripts": scripts,
            }))?
        );
    } else {
        for l in &text {
            outln!("{l}");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use jamming::pipeline::pricing::Price;

    #[test]
    fn hms_rounds_to_the_second_and_counts_days_as_hours() {
        assert_eq!(hms(3725.4), "1:02:05");
        assert_eq!(hms(90000.0), "25:00:00");
    }

    #[test]
    fn scaling_names_each_measurement_once_and_its_n_when_several() {
        let chain = |share: Option<f64>, n: u64| ChainCost {
            price: Price {
                rate: 1.0,
                share,
                measured_n: Some(n),
            },
            ..ChainCost::default()
        };
        let (a, b, c) = (chain(Some(0.5), 16), chain(Some(0.5), 16), chain(None, 64));
        assert_eq!(
            scaling(&[&a, &b], 4.0),
            "Amdahl with serial share 0.500 (bench.json, N = 16): 1.60x on 4 CPUs"
        );
        assert_eq!(
            scaling(&[&a, &c, &b], 4.0),
            "Amdahl with serial share 0.500 (bench.json, N = 16): 1.60x on 4 CPUs; perfect scaling assumed at N = 64 (4x on 4 CPUs): bench.json has no serial_share there"
        );
        assert_eq!(
            scaling(&[&c], 4.0),
            "perfect scaling assumed (4x on 4 CPUs): the store's bench.json has no serial_share"
        );
    }
}
