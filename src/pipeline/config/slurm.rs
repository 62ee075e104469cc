//! `[slurm]` of pipeline.toml and the command line over it: what every job
//! is submitted with, and the checks its values pass before any script is
//! rendered (a value that would break a script line is bad input, named by
//! its field).

use serde::Deserialize;

use super::ConfigError;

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
    /// The analysis job's time limit (it does not take `time`: the
    /// simulations' limit says nothing of the analysis).
    pub analysis_time: Option<String>,
    /// The analysis job's CPUs (it does not take `cpus_per_task`).
    pub analysis_cpus_per_task: Option<u32>,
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
            analysis_time: over
                .analysis_time
                .clone()
                .or_else(|| self.analysis_time.clone()),
            analysis_cpus_per_task: over.analysis_cpus_per_task.or(self.analysis_cpus_per_task),
        }
    }

    /// The analysis job's sbatch options: the chains' partition, account,
    /// memory, extra flags and signal lead, but its own time limit and
    /// CPUs (the partition's defaults when not set).
    #[must_use]
    pub fn analysis_options(&self) -> SbatchOptions {
        SbatchOptions {
            time: self.analysis_time.clone(),
            cpus_per_task: self.analysis_cpus_per_task,
            ..self.sbatch_options()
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

/// The `sbatch` options a user sets (CLI, or `[slurm]` in pipeline.toml).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SbatchOptions {
    pub partition: Option<String>,
    pub account: Option<String>,
    /// Slurm's time format (`30`, `2:00:00`, `1-00:00:00`).
    pub time: Option<String>,
    pub cpus_per_task: Option<u32>,
    /// Slurm's memory format (`4G`, `500M`).
    pub mem: Option<String>,
    /// At most this many array tasks run at once (`--array=…%N`).
    pub array_throttle: Option<u32>,
    /// Verbatim extra flags, one `#SBATCH` line each (`--qos=long`).
    pub extra: Vec<String>,
    /// Seconds before the time limit at which the job checkpoints.
    pub signal_lead_s: u32,
}

/// A value that cannot go into a script line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScriptError {
    pub field: String,
    pub value: String,
    pub reason: &'static str,
}

impl std::fmt::Display for ScriptError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "slurm option `{}` = {:?}: {}",
            self.field, self.value, self.reason
        )
    }
}

impl std::error::Error for ScriptError {}

/// An `#SBATCH` value must be one line without control characters: a newline
/// would start a new script line (or end the `#SBATCH` block).
pub(crate) fn directive_value(field: &str, v: &str) -> Result<(), ScriptError> {
    let bad = |reason| ScriptError {
        field: field.to_string(),
        value: v.to_string(),
        reason,
    };
    if v.is_empty() {
        return Err(bad("is empty"));
    }
    if v.chars().any(char::is_control) {
        return Err(bad("contains a control character (newline?)"));
    }
    if v.chars().any(char::is_whitespace) && field != "extra" {
        return Err(bad("contains whitespace"));
    }
    Ok(())
}

/// Checks the options before anything is submitted, so bad input is reported
/// once, with its field, instead of as an sbatch error per job.
///
/// # Errors
/// The first field whose value would break the script.
pub fn validate(o: &SbatchOptions) -> Result<(), ScriptError> {
    for (f, v) in [
        ("partition", &o.partition),
        ("account", &o.account),
        ("time", &o.time),
        ("mem", &o.mem),
    ] {
        if let Some(v) = v {
            directive_value(f, v)?;
        }
    }
    if o.cpus_per_task == Some(0) {
        return Err(ScriptError {
            field: "cpus_per_task".into(),
            value: "0".into(),
            reason: "must be at least 1",
        });
    }
    if o.array_throttle == Some(0) {
        return Err(ScriptError {
            field: "array_throttle".into(),
            value: "0".into(),
            reason: "must be at least 1",
        });
    }
    for e in &o.extra {
        directive_value("extra", e)?;
        if !e.starts_with('-') {
            return Err(ScriptError {
                field: "extra".into(),
                value: e.clone(),
                reason: "an sbatch flag starts with '-'",
            });
        }
    }
    Ok(())
}

/// [`validate`] of the simulation jobs' options and of the analysis
/// job's, a bad analysis limit named by its own field.
///
/// # Errors
/// The first field whose value would break a script.
pub fn validate_both(cfg: &SlurmConfig) -> Result<(), ScriptError> {
    validate(&cfg.sbatch_options())?;
    validate(&cfg.analysis_options()).map_err(|mut e| {
        if e.field == "time" || e.field == "cpus_per_task" {
            e.field = format!("analysis_{}", e.field);
        }
        e
    })
}

/// `[slurm]` as its (deny-unknown) type, through the script checks, so a
/// bad value exits 2 at load, not at submission.
pub(super) fn slurm_of(
    v: &toml::Value,
    field: &dyn Fn(&str, String) -> ConfigError,
) -> Result<SlurmConfig, ConfigError> {
    let cfg: SlurmConfig = v
        .clone()
        .try_into()
        .map_err(|e: toml::de::Error| field("[slurm]", e.message().trim_end().to_string()))?;
    if let Err(e) = validate_both(&cfg) {
        return Err(field(
            &format!("[slurm].{}", e.field),
            format!("{:?}: {}", e.value, e.reason),
        ));
    }
    if cfg.bundle == Some(0) {
        return Err(field("[slurm].bundle", "must be at least 1".into()));
    }
    Ok(cfg)
}
