//! The plan: every stage run of a campaign with its status (cached, stale,
//! to run, pending) and its reason. A run's key needs the content hash of
//! its inputs, so the plan knows the keys of a chain only up to its first
//! missing run; later ones are `Pending` until that run has produced its
//! configuration.

use std::collections::BTreeMap;

use super::chain::label_of;
use super::config::Chain;
use super::node::{averages_node, no_params, node_key, stage_node};
use super::reason::{Reason, log_label, reason_against};
use super::stages::{averages, import, simulate, trim};
use super::{PipelineError, Runner, Unit, import_key, source};
use crate::store::{Health, InputRef, Key, Params};

/// Where a planned stage run stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Status {
    /// In the store, made by this program's source.
    Cached,
    /// In the store, made by other source (reported; not rerun).
    Stale,
    /// Key known, not in the store.
    ToRun,
    /// Key unknown until an upstream run finishes.
    Pending,
}

impl Status {
    /// Lower-case name for tables and logs.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Status::Cached => "cached",
            Status::Stale => "stale",
            Status::ToRun => "to run",
            Status::Pending => "pending",
        }
    }
}

/// One stage run of the plan.
#[derive(Debug, Clone)]
pub struct PlanItem {
    /// Unit it belongs to.
    pub unit: Unit,
    /// Stage.
    pub stage: String,
    /// Human label.
    pub label: String,
    /// Key, when known.
    pub key: Option<Key>,
    /// Status.
    pub status: Status,
    /// N × steps (simulate runs only).
    pub particle_steps: u64,
    /// The parameters the key is (or will be) computed from.
    pub params: Params,
    /// The inputs the key was computed from (empty while `Pending`).
    pub inputs: Vec<InputRef>,
    /// Why it runs or not (see [`Reason`]); set by [`Runner::plan`].
    pub reason: Reason,
    /// The key of the earlier output of the same stage run that `reason`
    /// compares with (`None` when cached, stale, new or removed). A pending
    /// run is compared with it again when it runs, its inputs known.
    pub earlier: Option<Key>,
}

impl PlanItem {
    /// An item of `stage` whose key is not known yet: pending, no inputs.
    fn pending(unit: &Unit, stage: &str, label: &str, params: Params) -> PlanItem {
        PlanItem {
            unit: unit.clone(),
            stage: stage.into(),
            label: label.into(),
            key: None,
            status: Status::Pending,
            particle_steps: 0,
            params,
            inputs: Vec::new(),
            reason: Reason::Cached,
            earlier: None,
        }
    }
}

/// What `jamming run` would do.
#[derive(Debug, Clone, Default)]
pub struct Plan {
    /// Every stage run, in execution order per unit.
    pub items: Vec<PlanItem>,
    /// The execution units: chains, then the import or nothing, then the analysis.
    pub units: Vec<Unit>,
    /// Particle-steps per core-second used for cost estimates.
    pub throughput: f64,
}

impl Plan {
    /// Counts by (stage, status).
    #[must_use]
    pub fn counts(&self) -> BTreeMap<(String, Status), usize> {
        let mut m = BTreeMap::new();
        for i in &self.items {
            *m.entry((i.stage.clone(), i.status)).or_insert(0) += 1;
        }
        m
    }

    /// Particle-steps of the runs still to do.
    #[must_use]
    pub fn particle_steps_to_run(&self) -> u64 {
        self.items
            .iter()
            .filter(|i| matches!(i.status, Status::ToRun | Status::Pending))
            .map(|i| i.particle_steps)
            .sum()
    }

    /// Core-hours for [`Plan::particle_steps_to_run`].
    #[must_use]
    pub fn core_hours_to_run(&self) -> f64 {
        self.particle_steps_to_run() as f64 / self.throughput / 3600.0
    }

    /// The items `select` computes (every unit kept): what a run with
    /// `--only`, `--until` or `--chain` does of this plan.
    #[must_use]
    pub fn selected(&self, select: &super::Selection) -> Plan {
        Plan {
            items: self
                .items
                .iter()
                .filter(|i| select.wants(&i.stage, &i.unit))
                .cloned()
                .collect(),
            units: self.units.clone(),
            throughput: self.throughput,
        }
    }
}

impl Runner<'_> {
    /// Where stored run `stage/key` stands: to run unless its files are
    /// good, else cached or stale by its stage's source hash.
    fn status_of(&self, stage: &str, key: &Key) -> Result<Status, PipelineError> {
        // Planning only reads: a damaged run is simply "to run" here; the
        // runner quarantines it when it gets there (`present`).
        if self.store.check_run(stage, key)? != Health::Good {
            return Ok(Status::ToRun);
        }
        let prov = self.store.provenance(stage, key)?;
        Ok(if prov.source_hash == source::stage_hash(stage) {
            Status::Cached
        } else {
            Status::Stale
        })
    }

    /// The plan: every stage run with its status.
    pub fn plan(&self) -> Result<Plan, PipelineError> {
        let mut plan = Plan {
            throughput: self.throughput(),
            ..Plan::default()
        };
        let mut trims: Vec<Option<InputRef>> = Vec::new();
        for ch in &self.config.chains {
            plan.units.push(Unit::Chain(ch.id()));
            trims.extend(self.plan_chain(ch, &mut plan.items)?);
        }
        let source = self.plan_source(trims, &mut plan)?;
        plan.units.push(Unit::Analysis);
        self.plan_stages(source, &mut plan.items)?;
        self.explain(&mut plan)?;
        Ok(plan)
    }

    /// The simulate and trim items of chain `ch`, keyed along the chain as
    /// far as its runs are stored ([`Runner::walk_stored`]); returns each
    /// run's averages input where its trim is stored.
    fn plan_chain(
        &self,
        ch: &Chain,
        items: &mut Vec<PlanItem>,
    ) -> Result<Vec<Option<InputRef>>, PipelineError> {
        let unit = Unit::Chain(ch.id());
        let mut trims = Vec::new();
        // The previous run's configuration while the chain is keyed; `None`
        // once a run is missing (every later key is then pending).
        let mut prev: Option<InputRef> = None;
        let mut known = true;
        for (i, run) in ch.runs.iter().enumerate() {
            let label = label_of(ch, run.gdot);
            let steps = (run.strain / (run.gdot * self.config.model.dt)).round() as u64;
            let node = self.sim_node(ch, i, prev.as_ref());
            let mut item = PlanItem::pending(&unit, simulate::NAME, &label, node.params.clone());
            item.particle_steps = steps.saturating_mul(ch.n);
            let mut trim_item = PlanItem::pending(&unit, trim::NAME, &label, self.trim_params());
            let mut trim_ref = None;
            if known && (i == 0 || prev.is_some()) {
                let k = node_key(&label, &node)?;
                item.inputs = node.inputs;
                item.status = self.status_of(simulate::NAME, &k)?;
                if item.status == Status::ToRun {
                    known = false;
                    prev = None;
                } else {
                    let link = self.walk_stored(&label, &k)?;
                    prev = Some(link.previous);
                    trim_item.status = self.status_of(trim::NAME, &link.trim_key)?;
                    trim_item.inputs = link.trim.inputs;
                    if trim_item.status != Status::ToRun {
                        trim_ref = Some(self.trim_ref(&label, &link.trim_key)?);
                    }
                    trim_item.key = Some(link.trim_key);
                }
                item.key = Some(k);
            }
            items.push(item);
            items.push(trim_item);
            trims.push(trim_ref);
        }
        Ok(trims)
    }

    /// The averages' item: the import of `[source]`, or the averages of
    /// every chain's trims (pending unless all of them are stored). Returns
    /// the averages' (key, output hash) when it is stored.
    fn plan_source(
        &self,
        trims: Vec<Option<InputRef>>,
        plan: &mut Plan,
    ) -> Result<Option<(Key, String)>, PipelineError> {
        let (stage, item) = if let Some(csv) = &self.config.source {
            plan.units.push(Unit::Import);
            let rows = crate::store::csv::read_averages(csv)?;
            let (k, _) = import_key(&rows)?;
            let label = csv.display().to_string();
            let mut item = PlanItem::pending(&Unit::Import, import::NAME, &label, no_params());
            item.status = self.status_of(import::NAME, &k)?;
            item.key = Some(k);
            (import::NAME, item)
        } else if let Some(inputs) = trims.into_iter().collect::<Option<Vec<InputRef>>>() {
            let node = averages_node(inputs);
            let k = node_key(averages::NAME, &node)?;
            let label = format!("{} runs", node.inputs.len());
            let mut item = PlanItem::pending(&Unit::Analysis, averages::NAME, &label, node.params);
            item.status = self.status_of(averages::NAME, &k)?;
            item.inputs = node.inputs;
            item.key = Some(k);
            (averages::NAME, item)
        } else {
            let item = PlanItem::pending(&Unit::Analysis, averages::NAME, "", no_params());
            (averages::NAME, item)
        };
        let stored = match (&item.key, item.status) {
            (Some(k), status) if status != Status::ToRun => {
                Some((k.clone(), self.store.provenance(stage, k)?.output_hash))
            }
            _ => None,
        };
        plan.items.push(item);
        Ok(stored)
    }

    /// The registry stages' items, each keyed once every input it reads is
    /// stored; `source` is the averages' (key, output hash) when stored.
    fn plan_stages(
        &self,
        source: Option<(Key, String)>,
        items: &mut Vec<PlanItem>,
    ) -> Result<(), PipelineError> {
        // Finished upstream stages: name → (key, output hash).
        let mut done: BTreeMap<String, (Key, String)> = BTreeMap::new();
        if let Some(kh) = source {
            done.insert(averages::NAME.into(), kh);
        }
        for (st, settings) in self.config.stages() {
            let params = settings.params();
            let mut item = PlanItem::pending(&Unit::Analysis, st.name(), "", params.clone());
            if let Ok(node) = stage_node(st, params, &done) {
                let k = node_key(st.name(), &node)?;
                item.inputs = node.inputs;
                item.status = self.status_of(st.name(), &k)?;
                if item.status != Status::ToRun {
                    let h = self.store.provenance(st.name(), &k)?.output_hash;
                    done.insert(st.name().into(), (k.clone(), h));
                }
                item.key = Some(k);
            }
            items.push(item);
        }
        Ok(())
    }

    /// Sets each item's [`Reason`] from the store's log and the earlier
    /// output's recorded parameters and inputs.
    fn explain(&self, plan: &mut Plan) -> Result<(), PipelineError> {
        // (stage, label) → keys logged, oldest first, each once.
        let mut history: BTreeMap<(String, String), Vec<Key>> = BTreeMap::new();
        for ev in self.store.read_log()? {
            if ev.event == "ran" || ev.event == "reused" {
                // A line whose key does not parse names no stored run, so
                // it explains nothing.
                let Ok(key) = Key::parse(&ev.key, "run log") else {
                    continue;
                };
                let keys = history.entry((ev.stage, ev.label)).or_default();
                keys.retain(|k| *k != key);
                keys.push(key);
            }
        }
        for item in &mut plan.items {
            (item.reason, item.earlier) = match item.status {
                Status::Cached => (Reason::Cached, None),
                Status::Stale => (Reason::StaleByCode, None),
                Status::ToRun | Status::Pending => {
                    let id = (
                        item.stage.clone(),
                        log_label(&item.stage, &item.label).to_string(),
                    );
                    let keys = history.get(&id).map_or(&[][..], Vec::as_slice);
                    let current = item.key.as_ref();
                    let earlier = keys
                        .iter()
                        .rev()
                        .filter(|k| Some(*k) != current)
                        .find(|k| self.store.exists(&item.stage, k));
                    if current.is_some_and(|c| keys.iter().any(|k| k == c)) {
                        (Reason::Removed, None)
                    } else if let Some((k, prov)) = earlier
                        // An explanation never fails a plan: an earlier output
                        // that cannot be read (damaged; the run quarantines
                        // it when it gets there) explains nothing.
                        .and_then(|k| self.store.provenance(&item.stage, k).ok().map(|p| (k, p)))
                    {
                        (
                            reason_against(&prov, &item.params, &item.inputs),
                            Some(k.clone()),
                        )
                    } else if item.stage == simulate::NAME
                        && item
                            .key
                            .as_ref()
                            .is_some_and(|k| self.store.has_checkpoint(k))
                    {
                        (Reason::Resumes, None)
                    } else {
                        (Reason::New, None)
                    }
                }
            };
        }
        Ok(())
    }
}
