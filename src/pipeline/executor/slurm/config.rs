//! `[slurm]` of pipeline.toml and the command line over it: what every job
//! is submitted with.

use serde::Deserialize;

use super::SbatchOptions;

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
