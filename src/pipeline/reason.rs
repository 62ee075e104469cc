//! Why a planned stage run runs or not: the reason `--explain` prints and
//! the run log records, judged against the earlier output of the same
//! stage run.

use std::collections::BTreeMap;

use super::stages::{import, simulate, trim};
use crate::store::{InputRef, Params, Provenance};

/// One setting that differs from the earlier output of the same stage run.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Change {
    /// Dotted parameter name (`strain`, `model.dt`, `phi_min`).
    pub key: String,
    /// Its value in the earlier output (`-` when absent).
    pub old: String,
    /// Its value now (`-` when absent).
    pub new: String,
}

/// Why a planned stage run runs (or does not): what `--explain` prints and
/// the run log records. "Earlier output of the same stage run" is the
/// latest output the store's log records for the same stage and label
/// (simulate and trim: N, φ, γ̇, seed; analysis stages: the stage).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Reason {
    /// In the store, made by this program's source.
    #[default]
    Cached,
    /// In the store, made by other source: kept, not rerun.
    StaleByCode,
    /// No earlier output of this stage run in the store's log.
    New,
    /// A simulation with no output yet whose checkpoint is in the store:
    /// it continues from there, it does not start anew.
    Resumes,
    /// Its output was in the store under this very key and was removed.
    Removed,
    /// Settings differ from the earlier output's.
    ChangedSetting {
        /// The settings that differ.
        changes: Vec<Change>,
    },
    /// Same settings as the earlier output, other inputs: an upstream
    /// output changed (`roles` names which), or, while pending, an upstream
    /// run must finish first.
    UpstreamChanged {
        /// The input roles whose content differs (empty while pending).
        roles: Vec<String>,
    },
    /// Planned to run after an upstream run, but the recomputed input came
    /// out identical, so its key was in the store already (known only while
    /// running).
    ReusedIdentical,
}

impl Reason {
    /// One word for tables and JSON (`cached`, `stale`, `new`, `resumes`,
    /// `removed`, `changed`, `upstream`, `identical`).
    #[must_use]
    pub fn word(&self) -> &'static str {
        match self {
            Reason::Cached => "cached",
            Reason::StaleByCode => "stale",
            Reason::New => "new",
            Reason::Resumes => "resumes",
            Reason::Removed => "removed",
            Reason::ChangedSetting { .. } => "changed",
            Reason::UpstreamChanged { .. } => "upstream",
            Reason::ReusedIdentical => "identical",
        }
    }
}

/// The changed inputs an `upstream changed` reason names before it counts.
const MAX_ROLES_SHOWN: usize = 4;

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Reason::Cached => write!(f, "cached"),
            Reason::StaleByCode => {
                write!(f, "stale by code: made by other source; kept, not rerun")
            }
            Reason::New => write!(f, "new: no earlier output of this run in the store"),
            Reason::Resumes => write!(
                f,
                "resumes: interrupted earlier; continues from its checkpoint in the store"
            ),
            Reason::Removed => write!(f, "removed: its output was in the store and is gone"),
            Reason::ChangedSetting { changes } => {
                write!(f, "changed setting: ")?;
                for (i, c) in changes.iter().enumerate() {
                    let sep = if i == 0 { "" } else { ", " };
                    write!(f, "{sep}{} {} -> {}", c.key, c.old, c.new)?;
                }
                Ok(())
            }
            Reason::UpstreamChanged { roles } if roles.is_empty() => {
                write!(f, "upstream changed: waits for an upstream run")
            }
            // A campaign-wide edit changes hundreds of trims: the first few
            // and a count (the JSON's `detail` keeps them all).
            Reason::UpstreamChanged { roles } if roles.len() > MAX_ROLES_SHOWN => write!(
                f,
                "upstream changed: {} and {} more",
                roles[..MAX_ROLES_SHOWN].join(", "),
                roles.len() - MAX_ROLES_SHOWN
            ),
            Reason::UpstreamChanged { roles } => {
                write!(f, "upstream changed: {}", roles.join(", "))
            }
            Reason::ReusedIdentical => write!(
                f,
                "reused: its recomputed input came out identical, so its output was already stored"
            ),
        }
    }
}

/// The label a stage run carries in the store's log: the run's label for
/// simulate, trim and import; empty for averages and the registry stages
/// (one run each per campaign).
#[must_use]
pub fn log_label<'s>(stage: &str, label: &'s str) -> &'s str {
    if stage == simulate::NAME || stage == trim::NAME || stage == import::NAME {
        label
    } else {
        ""
    }
}

/// Leaves of a JSON value as dotted names → compact text.
fn flatten(prefix: &str, v: &serde_json::Value, out: &mut BTreeMap<String, String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                let name = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&name, x, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// The settings that differ between two parameter sets.
fn changes(old: &serde_json::Value, new: &serde_json::Value) -> Vec<Change> {
    let (mut a, mut b) = (BTreeMap::new(), BTreeMap::new());
    flatten("", old, &mut a);
    flatten("", new, &mut b);
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| Change {
            key: k.clone(),
            old: a.get(k).cloned().unwrap_or_else(|| "-".into()),
            new: b.get(k).cloned().unwrap_or_else(|| "-".into()),
        })
        .collect()
}

/// Why a stage run with `params` and `inputs` runs, given the provenance of
/// the earlier output of the same stage run: the settings that differ, or
/// else the input roles whose content differs (none while the inputs are
/// unknown: a pending run, which waits for an upstream run).
pub(super) fn reason_against(earlier: &Provenance, params: &Params, inputs: &[InputRef]) -> Reason {
    let now = serde_json::to_value(params).unwrap_or_default();
    let changed = changes(&earlier.params, &now);
    if !changed.is_empty() {
        return Reason::ChangedSetting { changes: changed };
    }
    let mut roles: Vec<String> = inputs
        .iter()
        .filter(|i| {
            !earlier
                .inputs
                .iter()
                .any(|o| o.role == i.role && o.content_hash == i.content_hash)
        })
        .map(|i| i.role.clone())
        .collect();
    roles.dedup();
    Reason::UpstreamChanged { roles }
}

#[cfg(test)]
mod tests {
    use super::Reason;

    #[test]
    fn upstream_changed_names_its_roles_and_counts_beyond_four() {
        let r = |n: usize| Reason::UpstreamChanged {
            roles: (1..=n).map(|i| format!("trim {i}")).collect(),
        };
        assert_eq!(
            r(0).to_string(),
            "upstream changed: waits for an upstream run"
        );
        assert_eq!(r(1).to_string(), "upstream changed: trim 1");
        assert_eq!(
            r(4).to_string(),
            "upstream changed: trim 1, trim 2, trim 3, trim 4"
        );
        assert_eq!(
            r(6).to_string(),
            "upstream changed: trim 1, trim 2, trim 3, trim 4 and 2 more"
        );
    }
}
