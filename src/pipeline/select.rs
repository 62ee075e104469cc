//! Which part of a plan a run carries out: `--only STAGE`, `--until STAGE`,
//! `--chain LABEL` and `--keep-going`. A selection only decides which
//! stage runs are computed; every key is the one the full plan has, so a
//! selected run stores exactly what the whole campaign would.

use std::collections::BTreeSet;

use super::config::{Chain, Config};
use super::stages::{averages, import, simulate, trim};
use super::unit::Unit;

/// A selection that cannot be made: a stage or chain this campaign does
/// not have (bad input).
#[derive(Debug, thiserror::Error)]
pub enum SelectError {
    /// No stage of that name in this campaign.
    #[error("{flag} {name}: no such stage in this campaign; the stages are: {}", valid.join(", "))]
    UnknownStage {
        /// `--only` or `--until`.
        flag: &'static str,
        /// What was given.
        name: String,
        /// The campaign's stages, in the order they run.
        valid: Vec<String>,
    },
    /// A `--chain` label that is not `N=…/phi=…/seed=…` (or part of it).
    #[error(
        "--chain {label}: {reason}; a chain is named as in the plan, e.g. `{example}` (any of N, phi, seed may be left out)"
    )]
    BadChain {
        /// What was given.
        label: String,
        /// What is wrong with it.
        reason: String,
        /// A label of this campaign.
        example: String,
    },
    /// A `--chain` label no chain of the campaign matches.
    #[error(
        "--chain {label}: no chain of this campaign matches; its chains: {}",
        list(valid)
    )]
    NoChain {
        /// What was given.
        label: String,
        /// The campaign's chain labels.
        valid: Vec<String>,
    },
}

/// At most ten labels, then how many more.
fn list(labels: &[String]) -> String {
    const SHOWN: usize = 10;
    let mut s = labels
        .iter()
        .take(SHOWN)
        .cloned()
        .collect::<Vec<_>>()
        .join(", ");
    if labels.is_empty() {
        s = "none (the campaign imports its averages)".into();
    } else if labels.len() > SHOWN {
        s.push_str(&format!(
            " … and {} more (`jamming run --dry-run --json` lists every unit)",
            labels.len() - SHOWN
        ));
    }
    s
}

/// The part of a campaign a run carries out; [`Selection::default`] is
/// all of it.
#[derive(Debug, Clone, Default)]
pub struct Selection {
    /// The stages that run (`None`: every one).
    stages: Option<BTreeSet<String>>,
    /// The chains whose simulate and trim runs run (`None`: every one).
    chains: Option<BTreeSet<String>>,
    /// A failing unit does not stop the units that do not depend on it.
    pub keep_going: bool,
}

/// The stages of `config` in the order they run, each with the stages it
/// reads: simulate, trim and averages (or the import of `[source]`), then
/// the registry's.
fn stage_graph(config: &Config) -> Vec<(String, Vec<String>)> {
    let source = if config.source.is_some() {
        import::NAME
    } else {
        averages::NAME
    };
    let mut g: Vec<(String, Vec<String>)> = if config.source.is_some() {
        vec![(import::NAME.into(), vec![])]
    } else {
        vec![
            (simulate::NAME.into(), vec![]),
            (trim::NAME.into(), vec![simulate::NAME.into()]),
            (averages::NAME.into(), vec![trim::NAME.into()]),
        ]
    };
    for (st, _) in config.stages() {
        let inputs = st
            .inputs()
            .iter()
            // The registry stages read the import under the averages' name.
            .map(|i| {
                if *i == averages::NAME {
                    source.to_string()
                } else {
                    (*i).to_string()
                }
            })
            .collect();
        g.push((st.name().into(), inputs));
    }
    g
}

/// The stage `name` of `config` and every stage it reads, directly or
/// not (`--until`'s set; the closure's analysis runs the registry stages
/// of Table I's).
#[must_use]
pub fn upstream(config: &Config, name: &str) -> BTreeSet<String> {
    upstream_of(&stage_graph(config), name)
}

/// `name` and every stage it reads, directly or not.
fn upstream_of(graph: &[(String, Vec<String>)], name: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut todo = vec![name.to_string()];
    while let Some(s) = todo.pop() {
        if out.insert(s.clone())
            && let Some((_, inputs)) = graph.iter().find(|(n, _)| *n == s)
        {
            todo.extend(inputs.iter().cloned());
        }
    }
    out
}

/// The chains of `config` that `label` names: `chain/N=64/phi=0.84/seed=1`
/// as the plan's units are written, or `N=64 phi=0.84 seed=1`; a field
/// left out matches every value, φ is compared as a number.
fn chains_matching(config: &Config, label: &str) -> Result<Vec<String>, SelectError> {
    let example = config
        .chains
        .first()
        .map_or_else(|| "chain/N=64/phi=0.84/seed=1".into(), Chain::id);
    let bad = |reason: String| SelectError::BadChain {
        label: label.to_string(),
        reason,
        example: example.clone(),
    };
    let (mut n, mut phi, mut seed) = (None, None, None);
    for token in label
        .split(|c: char| c == '/' || c == ',' || c.is_whitespace())
        .filter(|t| !t.is_empty() && *t != "chain")
    {
        let Some((field, value)) = token.split_once('=') else {
            return Err(bad(format!("`{token}` is not FIELD=VALUE")));
        };
        let number = || bad(format!("`{token}`: `{value}` is not a number"));
        match field {
            "N" | "n" => n = Some(value.parse::<u64>().map_err(|_| number())?),
            "phi" => phi = Some(value.parse::<f64>().map_err(|_| number())?),
            "seed" => seed = Some(value.parse::<u64>().map_err(|_| number())?),
            "gdot" => {
                return Err(bad(
                    "a chain runs every γ̇ of its (N, phi, seed); leave gdot out".into(),
                ));
            }
            other => return Err(bad(format!("unknown field `{other}`"))),
        }
    }
    if (n, phi, seed) == (None, None, None) {
        return Err(bad("no field given".into()));
    }
    // Campaign φ are spaced by 1e-4 or more; 1e-9 relative finds a
    // linspace's round-off and never a neighbour.
    let same_phi = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(f64::MIN_POSITIVE);
    let found: Vec<String> = config
        .chains
        .iter()
        .filter(|c| n.is_none_or(|n| c.n == n))
        .filter(|c| phi.is_none_or(|p| same_phi(c.phi, p)))
        .filter(|c| seed.is_none_or(|s| c.seed == s))
        .map(Chain::id)
        .collect();
    if found.is_empty() {
        return Err(SelectError::NoChain {
            label: label.to_string(),
            valid: config.chains.iter().map(Chain::id).collect(),
        });
    }
    Ok(found)
}

impl Selection {
    /// The selection of `config` that the flags name: `only` a stage,
    /// everything `until` a stage, the `chains` named (their simulate and
    /// trim runs, and downstream of them only what `only`/`until` asks).
    pub fn new(
        config: &Config,
        only: Option<&str>,
        until: Option<&str>,
        chains: &[String],
        keep_going: bool,
    ) -> Result<Selection, SelectError> {
        let graph = stage_graph(config);
        let known = |flag: &'static str, name: &str| {
            if graph.iter().any(|(n, _)| n == name) {
                Ok(())
            } else {
                Err(SelectError::UnknownStage {
                    flag,
                    name: name.to_string(),
                    valid: graph.iter().map(|(n, _)| n.clone()).collect(),
                })
            }
        };
        let mut stages = None;
        if let Some(s) = only {
            known("--only", s)?;
            stages = Some(BTreeSet::from([s.to_string()]));
        }
        if let Some(s) = until {
            known("--until", s)?;
            stages = Some(upstream_of(&graph, s));
        }
        let chains = if chains.is_empty() {
            None
        } else {
            let mut set = BTreeSet::new();
            for label in chains {
                set.extend(chains_matching(config, label)?);
            }
            if stages.is_none() {
                stages = Some(BTreeSet::from([
                    simulate::NAME.to_string(),
                    trim::NAME.to_string(),
                ]));
            }
            Some(set)
        };
        Ok(Selection {
            stages,
            chains,
            keep_going,
        })
    }

    /// True when every stage run of the plan is selected (`--keep-going`
    /// alone selects everything).
    #[must_use]
    pub fn is_everything(&self) -> bool {
        self.stages.is_none() && self.chains.is_none()
    }

    /// Whether the runs of `stage` in `unit` are computed.
    #[must_use]
    pub fn wants(&self, stage: &str, unit: &Unit) -> bool {
        let stage_ok = self.stages.as_ref().is_none_or(|s| s.contains(stage));
        let unit_ok = match unit {
            Unit::Chain(id) => self.chains.as_ref().is_none_or(|c| c.contains(id)),
            Unit::Import | Unit::Analysis => true,
        };
        stage_ok && unit_ok
    }

    /// Whether any stage after the chains (averages, the import, the
    /// registry's) is computed.
    #[must_use]
    pub fn wants_analysis(&self) -> bool {
        self.stages.as_ref().is_none_or(|s| {
            s.iter()
                .any(|n| n.as_str() != simulate::NAME && n.as_str() != trim::NAME)
        })
    }

    /// Whether chain `id` has a selected stage run.
    #[must_use]
    pub fn wants_chain(&self, id: &str) -> bool {
        let unit = Unit::Chain(id.to_string());
        self.wants(simulate::NAME, &unit) || self.wants(trim::NAME, &unit)
    }

    /// The selection as JSON, for `--dry-run --json` (`null`: everything):
    /// the stages and chains that run (`null`: every one) and `--keep-going`.
    #[must_use]
    pub fn to_json(&self) -> serde_json::Value {
        if self.is_everything() && !self.keep_going {
            return serde_json::Value::Null;
        }
        serde_json::json!({
            "stages": self.stages,
            "chains": self.chains,
            "keep_going": self.keep_going,
        })
    }

    /// The selection in words, for the plan's header (`None`: everything).
    #[must_use]
    pub fn describe(&self) -> Option<String> {
        if self.is_everything() {
            return None;
        }
        let stages = self.stages.as_ref().map_or_else(
            || "every stage".to_string(),
            |s| s.iter().cloned().collect::<Vec<_>>().join(", "),
        );
        Some(match &self.chains {
            None => format!("stages {stages}"),
            Some(c) => format!(
                "stages {stages}; {} chain{} ({})",
                c.len(),
                if c.len() == 1 { "" } else { "s" },
                list(&c.iter().cloned().collect::<Vec<_>>())
            ),
        })
    }
}
