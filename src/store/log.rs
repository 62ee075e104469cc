//! The run log `<store>/log.jsonl`: one JSON object per `ran`, `reused`,
//! `resumed` or `quarantined` event, each appended with one `O_APPEND`
//! write so concurrent writers never interleave a line.

use std::fs::{self, OpenOptions};
use std::io::Write;

use super::{Key, Store, StoreError, io, unix_now};

/// One event of the run log.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LogEvent {
    /// `ran`, `reused`, or `resumed` (a simulation restarted from its checkpoint).
    pub event: String,
    /// Stage.
    pub stage: String,
    /// Key (text: the log is a record kept across versions, and a
    /// quarantined file whose name is not a key is logged with an empty one).
    pub key: String,
    /// Human label (e.g. `phi=0.84 gdot=1e-5 N=64 seed=1`).
    #[serde(default)]
    pub label: String,
    /// Seconds (0 for `reused`).
    #[serde(default)]
    pub wall_s: f64,
    /// Writer process id.
    #[serde(default)]
    pub pid: u32,
    /// Unix seconds.
    #[serde(default)]
    pub t: u64,
    /// Why it ran or was reused (`jamming run --explain`'s reason); absent
    /// in older logs.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
    /// For `quarantined`: what was wrong and where the files went.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
}

impl Store {
    /// Appends one event to the run log. One `write` per line on an
    /// `O_APPEND` file: concurrent processes interleave whole lines.
    pub fn log(
        &self,
        event: &str,
        stage: &str,
        key: &Key,
        label: &str,
        wall_s: f64,
    ) -> Result<(), StoreError> {
        self.log_full(event, stage, key.as_str(), label, wall_s, "", "")
    }

    /// [`Store::log`] with the reason the planner gave (empty: none).
    pub fn log_because(
        &self,
        event: &str,
        stage: &str,
        key: &Key,
        label: &str,
        wall_s: f64,
        reason: &str,
    ) -> Result<(), StoreError> {
        self.log_full(event, stage, key.as_str(), label, wall_s, reason, "")
    }

    /// [`Store::log`] with a detail (what a quarantine found).
    pub fn log_detail(
        &self,
        event: &str,
        stage: &str,
        key: &Key,
        label: &str,
        wall_s: f64,
        detail: &str,
    ) -> Result<(), StoreError> {
        self.log_full(event, stage, key.as_str(), label, wall_s, "", detail)
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn log_full(
        &self,
        event: &str,
        stage: &str,
        key: &str,
        label: &str,
        wall_s: f64,
        reason: &str,
        detail: &str,
    ) -> Result<(), StoreError> {
        fs::create_dir_all(&self.root).map_err(io("cannot create", &self.root))?;
        let p = self.root.join("log.jsonl");
        let ev = LogEvent {
            event: event.to_string(),
            stage: stage.to_string(),
            key: key.to_string(),
            label: label.to_string(),
            wall_s,
            pid: std::process::id(),
            t: unix_now(),
            reason: reason.to_string(),
            detail: detail.to_string(),
        };
        let mut line = serde_json::to_string(&ev).map_err(|e| StoreError::Output {
            stage: stage.to_string(),
            reason: e.to_string(),
        })?;
        line.push('\n');
        let mut f = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .map_err(io("cannot open", &p))?;
        f.write_all(line.as_bytes())
            .map_err(io("cannot append to", &p))
    }

    /// The run log. A line cut by a kill or a full disk is skipped; the
    /// whole line appended after it (glued to the cut one, with no newline
    /// between) is recovered.
    pub fn read_log(&self) -> Result<Vec<LogEvent>, StoreError> {
        let p = self.root.join("log.jsonl");
        match fs::read_to_string(&p) {
            Ok(s) => Ok(s
                .lines()
                .filter_map(|l| {
                    serde_json::from_str(l).ok().or_else(|| {
                        let at = l.rfind("{\"event\":").filter(|&i| i > 0)?;
                        serde_json::from_str(&l[at..]).ok()
                    })
                })
                .collect()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
            Err(e) => Err(io("cannot read", &p)(e)),
        }
    }
}
