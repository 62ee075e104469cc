//! What a Slurm submission would cost, before anything is submitted: each
//! job array's task wall times against `--time` (and the requeues a task
//! that cannot finish in one allocation relies on), memory and disk per
//! task, the analysis job's wall time (at `[cost]`'s analysis rates, on its
//! own CPUs) and memory, the tasks that would outrun any time limit,
//! and the critical path. Every chain is priced by [`crate::pipeline::pricing`];
//! the memory and disk figures are labelled estimates from the constants
//! below. The CLI's dry run prints these; nothing here prints or writes.

use std::collections::BTreeMap;

use super::decide::Unit as WorkUnit;
use crate::pipeline::Unit;
use crate::pipeline::config::Config;
use crate::pipeline::plan::{Plan, Status};
use crate::pipeline::pricing::{AnalysisCost, ChainCost, analysis_cost, kept_samples};

/// Resident memory of one `jamming exec` beyond its particles: the program,
/// the thread pool, the store's buffers (measured RSS of a small run ≈ 20
/// MiB; doubled for headroom).
pub const BASE_MEM_BYTES: f64 = 40.0 * 1024.0 * 1024.0;
/// Engine memory per particle: positions, velocities, forces, cells, the
/// Verlet list and the checkpoint being encoded. `jamming bench` prints
/// the measured B/particle (≈ 300–500 on the development machine); 1 KiB
/// keeps the estimate on the safe side of a `--mem` request.
pub const MEM_BYTES_PER_PARTICLE: f64 = 1024.0;
/// Columns of a stored series (step, strain, energy, z, three pressure
/// tensors): its size per sample, uncompressed — an upper bound on disk.
pub const SERIES_BYTES_PER_SAMPLE: f64 = 16.0 * 8.0;
/// A stored configuration per particle (x, y, vx, vy, d); a checkpoint is
/// about the same again.
pub const CONFIG_BYTES_PER_PARTICLE: f64 = 5.0 * 8.0;

/// Seconds of a Slurm time limit (`MM`, `MM:SS`, `HH:MM:SS`, `D-HH`,
/// `D-HH:MM`, `D-HH:MM:SS`); `None` for `infinite` or an unreadable value.
#[must_use]
pub fn slurm_seconds(t: &str) -> Option<f64> {
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (d.parse::<f64>().ok()?, r),
        None => (0.0, t),
    };
    let parts: Vec<f64> = rest
        .split(':')
        .map(|p| p.parse::<f64>().ok())
        .collect::<Option<_>>()?;
    let s = match (t.contains('-'), parts.as_slice()) {
        (false, [m]) => m * 60.0,
        (false, [m, s]) => m * 60.0 + s,
        (_, [h, m, s]) => h * 3600.0 + m * 60.0 + s,
        (true, [h]) => h * 3600.0,
        (true, [h, m]) => h * 3600.0 + m * 60.0,
        _ => return None,
    };
    Some(days * 86400.0 + s)
}

/// Bytes of a Slurm memory value (`4G`, `500M`, `2T`, plain = MiB).
#[must_use]
pub fn slurm_bytes(m: &str) -> Option<f64> {
    let m = m.trim();
    let (num, unit) = match m.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((i, _)) => (&m[..i], &m[i..]),
        None => (m, "M"),
    };
    let x: f64 = num.parse().ok()?;
    let k = 1024.0_f64;
    let factor = match unit.to_ascii_uppercase().as_str() {
        "K" | "KB" => k,
        "M" | "MB" => k * k,
        "G" | "GB" => k * k * k,
        "T" | "TB" => k * k * k * k,
        _ => return None,
    };
    Some(x * factor)
}

/// One job array priced: each task runs its chains one after another.
#[derive(Debug, Clone)]
pub struct ArrayPrice<'c> {
    /// The chains of each task, priced.
    pub tasks: Vec<Vec<&'c ChainCost>>,
    /// Shortest and longest expected task wall time.
    pub wall_min: f64,
    /// See `wall_min`.
    pub wall_max: f64,
    /// Largest memory of a task (estimate).
    pub mem_max: f64,
    /// Largest disk of a task (upper bound).
    pub disk_max: f64,
    /// Disk of all tasks (upper bound).
    pub disk_sum: f64,
    /// Tasks that cannot finish within the time limit minus the signal lead.
    pub requeue_tasks: usize,
    /// The most requeues one of them relies on.
    pub requeues_max: u64,
}

impl<'c> ArrayPrice<'c> {
    /// Prices the tasks of one array from the chain costs; `limit`: the
    /// time limit in seconds, `lead`: the signal lead before it.
    #[must_use]
    pub fn of(
        group: &[Vec<WorkUnit>],
        cost: &'c BTreeMap<String, ChainCost>,
        limit: Option<f64>,
        lead: f64,
    ) -> Self {
        let mut price = ArrayPrice {
            tasks: Vec::new(),
            wall_min: f64::INFINITY,
            wall_max: 0.0,
            mem_max: 0.0,
            disk_max: 0.0,
            disk_sum: 0.0,
            requeue_tasks: 0,
            requeues_max: 0,
        };
        for task in group {
            let chains: Vec<&ChainCost> = task
                .iter()
                .filter_map(|u| cost.get(u.target.as_str()))
                .collect();
            // `jamming exec` runs a task's targets in order.
            let wall: f64 = chains.iter().map(|c| c.wall_s).sum();
            price.wall_min = price.wall_min.min(wall);
            price.wall_max = price.wall_max.max(wall);
            let n_max = chains.iter().map(|c| c.n).max().unwrap_or(0) as f64;
            price.mem_max = price
                .mem_max
                .max(BASE_MEM_BYTES + n_max * MEM_BYTES_PER_PARTICLE);
            let disk: f64 = chains
                .iter()
                .map(|c| {
                    2.0 * c.samples * SERIES_BYTES_PER_SAMPLE
                        + 2.0 * c.n as f64 * CONFIG_BYTES_PER_PARTICLE * 2.0
                })
                .sum();
            price.disk_max = price.disk_max.max(disk);
            price.disk_sum += disk;
            if let Some(t) = limit {
                let usable = (t - lead).max(1.0);
                if wall > usable {
                    price.requeue_tasks += 1;
                    price.requeues_max = price.requeues_max.max((wall / usable).ceil() as u64 - 1);
                }
            }
            price.tasks.push(chains);
        }
        price
    }
}

/// The analysis job priced: its stages still to run, their wall time at
/// `[cost]`'s analysis rates on the job's own CPUs
/// ([`crate::pipeline::pricing::analysis_cost`]), its memory from the series
/// the averages stage reads at once.
#[derive(Debug, Clone)]
pub struct AnalysisPrice {
    /// Stages of the analysis and import units still to run, in plan order.
    pub stages: Vec<String>,
    /// Their expected wall time, the rates and where they come from.
    pub cost: AnalysisCost,
    /// Memory estimate.
    pub mem_bytes: f64,
}

impl AnalysisPrice {
    /// The analysis job of `plan` on `cpus` CPUs.
    #[must_use]
    pub fn of(plan: &Plan, config: &Config, cpus: f64) -> Self {
        let mut stages: Vec<String> = Vec::new();
        for i in &plan.items {
            if matches!(i.unit, Unit::Analysis | Unit::Import)
                && matches!(i.status, Status::ToRun | Status::Pending)
                && !stages.contains(&i.stage)
            {
                stages.push(i.stage.clone());
            }
        }
        let cost = analysis_cost(config, &stages, cpus);
        AnalysisPrice {
            stages,
            cost,
            mem_bytes: BASE_MEM_BYTES + 2.0 * kept_samples(config) * SERIES_BYTES_PER_SAMPLE,
        }
    }
}

/// A task longer than this at its CPUs is beyond what clusters allow one
/// job (partitions commonly end jobs after one to seven days): without a
/// `--time` that makes it checkpoint and requeue, it would be killed.
pub const SANE_TASK_S: f64 = 7.0 * 86400.0;

/// The critical path: the longest task (its chains, particle-steps and
/// wall seconds) among those with work left; ties → more particle-steps,
/// then the first label.
#[must_use]
pub fn critical_path<'t, 'c>(
    tasks: &'t [Vec<&'c ChainCost>],
) -> Option<(&'t Vec<&'c ChainCost>, u64, f64)> {
    tasks
        .iter()
        .map(|t| {
            let ps: u64 = t.iter().map(|c| c.particle_steps).sum();
            let w: f64 = t.iter().map(|c| c.wall_s).sum();
            (t, ps, w)
        })
        .filter(|(_, ps, _)| *ps > 0)
        .max_by(|a, b| {
            a.2.total_cmp(&b.2)
                .then(a.1.cmp(&b.1))
                .then(b.0[0].label.cmp(&a.0[0].label))
        })
}

/// The campaign's particle-steps still to run and their core-hours at each
/// chain's rate.
#[must_use]
pub fn campaign_total(cost: &BTreeMap<String, ChainCost>) -> (u64, f64) {
    let total = cost.values().map(|c| c.particle_steps).sum();
    let core_h = cost
        .values()
        .map(|c| c.particle_steps as f64 / c.price.rate / 3600.0)
        .sum();
    (total, core_h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slurm_time_and_memory_formats() {
        assert_eq!(slurm_seconds("30"), Some(1800.0));
        assert_eq!(slurm_seconds("30:15"), Some(1815.0));
        assert_eq!(slurm_seconds("2:00:00"), Some(7200.0));
        assert_eq!(slurm_seconds("1-00:00:00"), Some(86400.0));
        assert_eq!(slurm_seconds("1-2"), Some(93600.0));
        assert_eq!(slurm_seconds("1-2:30"), Some(95400.0));
        assert_eq!(slurm_seconds("infinite"), None);
        assert_eq!(slurm_seconds("1:2:3:4"), None);
        assert_eq!(slurm_bytes("4G"), Some(4.0 * 1024.0 * 1024.0 * 1024.0));
        assert_eq!(slurm_bytes("500"), Some(500.0 * 1024.0 * 1024.0));
        assert_eq!(slurm_bytes("4Q"), None);
    }
}
