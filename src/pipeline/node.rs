//! What a stage run's key is computed from, and the one place a key is
//! computed: the planner and the runners build a [`Node`] the same way and
//! take its key from [`node_key`], so a plan's keys (and the Slurm
//! executor's "done" decisions made from them) are the keys the runs will
//! be stored under.

use std::collections::BTreeMap;

use super::PipelineError;
use super::source;
use super::stages::{DynStage, averages};
use crate::store::{InputHash, InputRef, Key, Params, ProgramId, RunRecord, key};

/// `program` as recorded in `stage`'s outputs: its source hash covers only
/// the code areas the stage depends on ([`source`]).
#[must_use]
pub fn program_for(program: &ProgramId, stage: &str) -> ProgramId {
    ProgramId {
        version: program.version.clone(),
        source_hash: source::stage_hash(stage),
    }
}

/// What a stage run's key is computed from: stage, version, parameters and
/// inputs (see the module docs).
#[derive(Debug, Clone)]
pub struct Node {
    /// Stage name.
    pub stage: &'static str,
    /// Stage version.
    pub version: &'static str,
    /// Key parameters.
    pub params: Params,
    /// Inputs; only their roles and content hashes enter the key.
    pub inputs: Vec<InputRef>,
}

impl Node {
    /// The run record of this node's output stored under `key`.
    pub(super) fn record(&self, key: &Key, wall_s: f64, threads: usize) -> RunRecord {
        RunRecord {
            stage: self.stage.into(),
            key: key.clone(),
            stage_version: self.version.into(),
            params: self.params.clone(),
            inputs: self.inputs.clone(),
            wall_s,
            threads,
        }
    }
}

/// The key of a stage run: the one place a key is computed. `label` names
/// the run in the error.
pub fn node_key(label: &str, node: &Node) -> Result<Key, PipelineError> {
    let ih: Vec<InputHash> = node.inputs.iter().map(InputHash::from).collect();
    key::key(node.stage, node.version, &node.params, &ih).map_err(|source| PipelineError::Key {
        label: label.to_string(),
        source,
    })
}

/// The stored run an input names (`label` names the run in the error): an
/// input recorded without one (the CSV of an import) cannot be read back.
pub(crate) fn upstream_key<'r>(label: &str, input: &'r InputRef) -> Result<&'r Key, PipelineError> {
    input.key.as_ref().ok_or_else(|| PipelineError::Sim {
        label: label.to_string(),
        reason: format!("input `{}` names no stored run", input.role),
    })
}

pub(super) fn no_params() -> Params {
    toml::Value::Table(Default::default())
}

/// The averages of the chains' trims (each run's averages input), in
/// chain order: the one builder the planner and the runner share.
pub(super) fn averages_node(inputs: Vec<InputRef>) -> Node {
    Node {
        stage: averages::NAME,
        version: averages::VERSION,
        params: no_params(),
        inputs,
    }
}

/// Registry stage `st` with `params`, given the (key, output hash) of
/// each finished upstream stage; `Err` names the first input not there.
pub(super) fn stage_node(
    st: &'static dyn DynStage,
    params: &Params,
    upstream: &BTreeMap<String, (Key, String)>,
) -> Result<Node, &'static str> {
    let inputs = st
        .inputs()
        .iter()
        .map(|i| {
            let (k, h) = upstream.get(*i).ok_or(*i)?;
            Ok(InputRef {
                role: (*i).to_string(),
                stage: (*i).to_string(),
                key: Some(k.clone()),
                content_hash: h.clone(),
            })
        })
        .collect::<Result<_, &'static str>>()?;
    Ok(Node {
        stage: st.name(),
        version: st.version(),
        params: params.clone(),
        inputs,
    })
}
