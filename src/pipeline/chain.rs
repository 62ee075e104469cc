//! A chain's links as the planner and the chain driver both walk them: run
//! `i`'s simulate node (its `previous` input the configuration of run
//! `i − 1`), the stored run's configuration as the next run's input, and
//! the trim node of a stored run with the averages' input made from it.

use super::config::Chain;
use super::node::{Node, node_key};
use super::stages::{simulate, trim};
use super::{PipelineError, Runner};
use crate::store::{InputRef, Key, Params, StoreError};

/// The label of run `gdot` of chain `ch` in plans and the run log; the
/// log's "same stage run" is the same label.
#[must_use]
pub fn label_of(ch: &Chain, gdot: f64) -> String {
    format!("N={} phi={} gdot={:e} seed={}", ch.n, ch.phi, gdot, ch.seed)
}

/// What follows a stored simulate run along its chain.
pub(in crate::pipeline) struct Link {
    /// The next run's `previous` input (this run's final configuration).
    pub previous: InputRef,
    /// This run's trim.
    pub trim: Node,
    /// The trim's key.
    pub trim_key: Key,
}

impl Runner<'_> {
    /// The links after stored simulate run `sim_key` (run `label`): the
    /// next run's input and this run's trim, keyed from what is stored.
    pub(in crate::pipeline) fn walk_stored(
        &self,
        label: &str,
        sim_key: &Key,
    ) -> Result<Link, PipelineError> {
        let previous = self.previous_ref(sim_key)?;
        let trim = self.trim_node(sim_key)?;
        let trim_key = node_key(label, &trim)?;
        Ok(Link {
            previous,
            trim,
            trim_key,
        })
    }

    /// The settings run `i` of chain `ch` is keyed with.
    pub(in crate::pipeline) fn sim_params(&self, ch: &Chain, i: usize) -> Params {
        let run = &ch.runs[i];
        simulate::SimParams {
            model: &self.config.model_params,
            n: ch.n,
            phi: ch.phi,
            gdot: run.gdot,
            strain: run.strain,
            sample_every: self.config.campaign.sample_every,
            start: if i == 0 {
                simulate::Start::Random { seed: ch.seed }
            } else {
                simulate::Start::Previous
            },
        }
        .params()
    }

    /// The settings every trim is keyed with.
    pub(in crate::pipeline) fn trim_params(&self) -> Params {
        let mut t = toml::map::Map::new();
        t.insert(
            "fraction".into(),
            toml::Value::Float(self.config.trim.fraction),
        );
        toml::Value::Table(t)
    }

    /// Run `i` of chain `ch`; `prev` is the previous run's configuration
    /// ([`Runner::previous_ref`]), `None` for the first run.
    pub(in crate::pipeline) fn sim_node(
        &self,
        ch: &Chain,
        i: usize,
        prev: Option<&InputRef>,
    ) -> Node {
        Node {
            stage: simulate::NAME,
            version: simulate::VERSION,
            params: self.sim_params(ch, i),
            inputs: prev.into_iter().cloned().collect(),
        }
    }

    /// The next run's `previous` input: stored simulate run `sim_key`'s
    /// configuration.
    pub(in crate::pipeline) fn previous_ref(
        &self,
        sim_key: &Key,
    ) -> Result<InputRef, PipelineError> {
        Ok(InputRef {
            role: "previous".into(),
            stage: simulate::NAME.into(),
            key: Some(sim_key.clone()),
            content_hash: self.configuration_hash(sim_key)?,
        })
    }

    /// The trim of stored simulate run `sim_key`.
    pub(in crate::pipeline) fn trim_node(&self, sim_key: &Key) -> Result<Node, PipelineError> {
        let series = self.store.provenance(simulate::NAME, sim_key)?;
        Ok(Node {
            stage: trim::NAME,
            version: trim::VERSION,
            params: self.trim_params(),
            inputs: vec![InputRef {
                role: "series".into(),
                stage: simulate::NAME.into(),
                key: Some(sim_key.clone()),
                content_hash: series.content_hash,
            }],
        })
    }

    /// The averages' input for stored trim `trim_key` of run `label`.
    pub(in crate::pipeline) fn trim_ref(
        &self,
        label: &str,
        trim_key: &Key,
    ) -> Result<InputRef, PipelineError> {
        Ok(InputRef {
            role: format!("trim {label}"),
            stage: trim::NAME.into(),
            key: Some(trim_key.clone()),
            content_hash: self.store.provenance(trim::NAME, trim_key)?.output_hash,
        })
    }

    /// The configuration hash of a stored simulate run.
    fn configuration_hash(&self, key: &Key) -> Result<String, PipelineError> {
        let p = self
            .store
            .extra_path(simulate::NAME, key, simulate::CONFIGURATION);
        Ok(crate::store::parquet::read_provenance(&p)
            .map_err(StoreError::from)?
            .content_hash)
    }
}
