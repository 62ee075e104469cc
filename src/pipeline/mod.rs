//! The DAG: stage definitions, the planner (cached / to run / stale), and the
//! executors (local thread pool; Slurm).
//!
//! ```text
//! simulate(φ, γ̇, N, seed) ─▶ trim ─▶ averages ─▶ registry stages (fits, hardcore, …, report)
//!    ▲ chained along γ̇                   ▲
//!    └── configuration of the larger γ̇   import(CSV) replaces the left part with `[source]`
//! ```
//!
//! A run's key needs the content hash of its inputs, so the plan knows the
//! keys of a chain only up to its first missing run; later ones are
//! `Pending` until that run has produced its configuration.
//!
//! **Invariant:** a stage runs only if no artefact exists for its key; a
//! code change without a version bump reruns nothing (it shows as
//! `stale` in the plan and in `jamming status`).

pub mod config;
pub mod executor;
pub mod interrupt;
pub mod source;
pub mod stages;
pub mod unit;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use config::{Chain, Config};
use stages::simulate::ChainOut;
use stages::{Context, DynStage, StageError, averages, import, simulate, trim};
pub use unit::Unit;

use crate::store::{
    Health, InputHash, InputRef, Key, KeyError, Params, ProgramId, Provenance, RunRecord, Store,
    StoreError, Table, TableError, key,
};

/// Errors of planning or running; each names the stage run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A stage failed.
    #[error(transparent)]
    Stage(#[from] StageError),
    /// Parameters could not form a key.
    #[error("{label}: {source}")]
    Key {
        /// The run.
        label: String,
        /// Cause.
        #[source]
        source: KeyError,
    },
    /// The engine refused a run (bad parameters for this N, …).
    #[error("simulate {label}: {reason}")]
    Sim {
        /// The run.
        label: String,
        /// Engine message.
        reason: String,
    },
    /// A table was malformed.
    #[error("{label}: {source}")]
    Table {
        /// The run.
        label: String,
        /// Cause.
        #[source]
        source: TableError,
    },
    /// `jamming exec` was given a unit the plan does not have.
    #[error("no unit `{0}` in this plan (see `jamming run --dry-run`)")]
    UnknownUnit(String),
    /// A stop was requested ([`interrupt::request_stop`], on a
    /// cluster job's time-limit signal): the running simulation wrote its
    /// checkpoint; a rerun resumes from it.
    #[error("{label}: stopped on request after writing its checkpoint; rerun to resume")]
    Interrupted {
        /// The run that was checkpointed.
        label: String,
    },
    /// The averages CSV is bad (bad input).
    #[error(transparent)]
    Csv(#[from] crate::store::csv::CsvError),
}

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
    /// One word for tables and JSON (`cached`, `stale`, `new`, `removed`,
    /// `changed`, `upstream`, `identical`).
    #[must_use]
    pub fn word(&self) -> &'static str {
        match self {
            Reason::Cached => "cached",
            Reason::StaleByCode => "stale",
            Reason::New => "new",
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
fn reason_against(earlier: &Provenance, params: &Params, inputs: &[InputRef]) -> Reason {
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

/// `program` as recorded in `stage`'s outputs: its source hash covers only
/// the code areas the stage depends on ([`source`]).
#[must_use]
pub fn program_for(program: &ProgramId, stage: &str) -> ProgramId {
    ProgramId {
        version: program.version.clone(),
        source_hash: source::stage_hash(stage),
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
}

/// Progress events (the CLI draws bars from them; tests may ignore them).
pub trait Observer: Sync {
    /// A simulation started (`id` is unique while it runs).
    fn sim_started(&self, _id: &str, _label: &str, _total_steps: u64) {}
    /// It reached `step`.
    fn sim_progress(&self, _id: &str, _step: u64) {}
    /// It finished.
    fn sim_finished(&self, _id: &str) {}
    /// A stage run was decided: `ran` true if computed, false if reused.
    fn stage_done(&self, _stage: &str, _label: &str, _ran: bool) {}
    /// Something the user must hear about that did not stop the run (a
    /// damaged artefact moved to the quarantine and recomputed).
    fn warning(&self, _message: &str) {}
}

/// An observer that ignores everything.
pub struct Silent;
impl Observer for Silent {}

/// How a run is carried out.
#[derive(Debug, Clone)]
pub struct Options {
    /// Threads in all.
    pub threads: usize,
    /// Reports directory (tables are exported to `<reports>/tables`).
    pub reports: PathBuf,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Stage runs computed.
    pub ran: usize,
    /// Stage runs reused from the store.
    pub reused: usize,
    /// Seconds.
    pub wall_s: f64,
}

/// What a stage run's key is computed from: stage, version, parameters and
/// inputs. The planner and the runners build a node the same way (the
/// `*_node` builders of [`Runner`]) and take its key from [`node_key`], so a
/// plan's keys (and the Slurm executor's "done" decisions made from them)
/// are the keys the runs will be stored under.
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
    fn record(&self, key: &Key, wall_s: f64, threads: usize) -> RunRecord {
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

fn no_params() -> Params {
    toml::Value::Table(Default::default())
}

/// Runs (parts of) a plan against a store.
pub struct Runner<'a> {
    /// The store.
    pub store: &'a Store,
    /// The configuration.
    pub config: &'a Config,
    /// Options.
    pub opts: Options,
    /// Progress sink.
    pub observer: &'a dyn Observer,
    program: ProgramId,
    ran: AtomicUsize,
    reused: AtomicUsize,
    /// (stage, log label) → planned status, reason and the earlier output
    /// it was judged against, for the run log.
    why: BTreeMap<(String, String), Planned>,
}

/// What the plan said of a stage run (see [`Runner::explaining`]).
#[derive(Debug, Clone)]
struct Planned {
    status: Status,
    reason: String,
    earlier: Option<Key>,
}

fn f(x: f64) -> toml::Value {
    toml::Value::Float(x)
}

fn label_of(ch: &Chain, gdot: f64) -> String {
    format!("N={} phi={} gdot={:e} seed={}", ch.n, ch.phi, gdot, ch.seed)
}

impl<'a> Runner<'a> {
    /// A runner; nothing happens until a method is called.
    #[must_use]
    pub fn new(
        store: &'a Store,
        config: &'a Config,
        opts: Options,
        observer: &'a dyn Observer,
    ) -> Self {
        Runner {
            store,
            config,
            opts,
            observer,
            program: ProgramId::current(),
            ran: AtomicUsize::new(0),
            reused: AtomicUsize::new(0),
            why: BTreeMap::new(),
        }
    }

    /// This runner, recording in the run log why each stage run of `plan`
    /// ran or was reused.
    #[must_use]
    pub fn explaining(mut self, plan: &Plan) -> Self {
        self.why = plan
            .items
            .iter()
            .map(|i| {
                (
                    (i.stage.clone(), log_label(&i.stage, &i.label).to_string()),
                    Planned {
                        status: i.status,
                        reason: i.reason.to_string(),
                        earlier: i.earlier.clone(),
                    },
                )
            })
            .collect();
        self
    }

    fn sim_params(&self, ch: &Chain, i: usize) -> Params {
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

    fn trim_params(&self) -> Params {
        let mut t = toml::map::Map::new();
        t.insert("fraction".into(), f(self.config.trim.fraction));
        toml::Value::Table(t)
    }

    /// Run `i` of chain `ch`; `prev` is the previous run's configuration
    /// ([`Runner::previous_ref`]), `None` for the first run.
    fn sim_node(&self, ch: &Chain, i: usize, prev: Option<&InputRef>) -> Node {
        Node {
            stage: simulate::NAME,
            version: simulate::VERSION,
            params: self.sim_params(ch, i),
            inputs: prev.into_iter().cloned().collect(),
        }
    }

    /// The next run's `previous` input: stored simulate run `sim_key`'s
    /// configuration.
    fn previous_ref(&self, sim_key: &Key) -> Result<InputRef, PipelineError> {
        Ok(InputRef {
            role: "previous".into(),
            stage: simulate::NAME.into(),
            key: Some(sim_key.clone()),
            content_hash: self.configuration_hash(sim_key)?,
        })
    }

    /// The trim of stored simulate run `sim_key`.
    fn trim_node(&self, sim_key: &Key) -> Result<Node, PipelineError> {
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
    fn trim_ref(&self, label: &str, trim_key: &Key) -> Result<InputRef, PipelineError> {
        Ok(InputRef {
            role: format!("trim {label}"),
            stage: trim::NAME.into(),
            key: Some(trim_key.clone()),
            content_hash: self.store.provenance(trim::NAME, trim_key)?.output_hash,
        })
    }

    /// The averages of the chains' trims ([`Runner::trim_ref`]), in chain order.
    fn averages_node(inputs: Vec<InputRef>) -> Node {
        Node {
            stage: averages::NAME,
            version: averages::VERSION,
            params: no_params(),
            inputs,
        }
    }

    /// Registry stage `st` with `params`, given the (key, output hash) of
    /// each finished upstream stage; `Err` names the first input not there.
    fn stage_node(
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

    /// The configuration hash of a stored simulate run.
    fn configuration_hash(&self, key: &Key) -> Result<String, PipelineError> {
        let p = self
            .store
            .extra_path(simulate::NAME, key, simulate::CONFIGURATION);
        Ok(crate::store::parquet::read_provenance(&p)
            .map_err(StoreError::from)?
            .content_hash)
    }

    /// The plan: every stage run with its status.
    pub fn plan(&self) -> Result<Plan, PipelineError> {
        let mut plan = Plan {
            throughput: self.throughput(),
            ..Plan::default()
        };
        let mut trims: Vec<Option<InputRef>> = Vec::new();
        for ch in &self.config.chains {
            let unit = Unit::Chain(ch.id());
            plan.units.push(unit.clone());
            let mut prev: Option<InputRef> = None;
            let mut known = true;
            for (i, run) in ch.runs.iter().enumerate() {
                let label = label_of(ch, run.gdot);
                let steps = (run.strain / (run.gdot * self.config.model.dt)).round() as u64;
                let node = self.sim_node(ch, i, prev.as_ref());
                let mut item = PlanItem {
                    unit: unit.clone(),
                    stage: simulate::NAME.into(),
                    label: label.clone(),
                    key: None,
                    status: Status::Pending,
                    particle_steps: steps.saturating_mul(ch.n),
                    params: node.params.clone(),
                    inputs: Vec::new(),
                    reason: Reason::Cached,
                    earlier: None,
                };
                let mut trim_item = PlanItem {
                    particle_steps: 0,
                    stage: trim::NAME.into(),
                    params: self.trim_params(),
                    ..item.clone()
                };
                let mut trim_ref = None;
                if known && (i == 0 || prev.is_some()) {
                    let k = node_key(&label, &node)?;
                    item.inputs = node.inputs;
                    item.status = self.status_of(simulate::NAME, &k)?;
                    if item.status == Status::ToRun {
                        known = false;
                        prev = None;
                    } else {
                        prev = Some(self.previous_ref(&k)?);
                        let tn = self.trim_node(&k)?;
                        let tk = node_key(&label, &tn)?;
                        trim_item.status = self.status_of(trim::NAME, &tk)?;
                        trim_item.inputs = tn.inputs;
                        if trim_item.status != Status::ToRun {
                            trim_ref = Some(self.trim_ref(&label, &tk)?);
                        }
                        trim_item.key = Some(tk);
                    }
                    item.key = Some(k);
                }
                plan.items.push(item);
                plan.items.push(trim_item);
                trims.push(trim_ref);
            }
        }
        let source = if let Some(csv) = &self.config.source {
            plan.units.push(Unit::Import);
            let rows = crate::store::csv::read_averages(csv)?;
            let (k, _) = import_key(&rows)?;
            let status = self.status_of(import::NAME, &k)?;
            plan.items.push(PlanItem {
                unit: Unit::Import,
                stage: import::NAME.into(),
                label: csv.display().to_string(),
                key: Some(k.clone()),
                status,
                particle_steps: 0,
                params: toml::Value::Table(Default::default()),
                inputs: Vec::new(),
                reason: Reason::Cached,
                earlier: None,
            });
            (status != Status::ToRun)
                .then(|| {
                    self.store
                        .provenance(import::NAME, &k)
                        .map(|p| (k, p.output_hash))
                })
                .transpose()?
        } else {
            let all: Option<Vec<InputRef>> = trims.into_iter().collect();
            match all {
                Some(inputs) => {
                    let node = Self::averages_node(inputs);
                    let k = node_key(averages::NAME, &node)?;
                    let status = self.status_of(averages::NAME, &k)?;
                    plan.items.push(PlanItem {
                        unit: Unit::Analysis,
                        stage: averages::NAME.into(),
                        label: format!("{} runs", node.inputs.len()),
                        key: Some(k.clone()),
                        status,
                        particle_steps: 0,
                        params: node.params,
                        inputs: node.inputs,
                        reason: Reason::Cached,
                        earlier: None,
                    });
                    (status != Status::ToRun)
                        .then(|| {
                            self.store
                                .provenance(averages::NAME, &k)
                                .map(|p| (k, p.output_hash))
                        })
                        .transpose()?
                }
                None => {
                    plan.items.push(PlanItem {
                        unit: Unit::Analysis,
                        stage: averages::NAME.into(),
                        label: String::new(),
                        key: None,
                        status: Status::Pending,
                        particle_steps: 0,
                        params: toml::Value::Table(Default::default()),
                        inputs: Vec::new(),
                        reason: Reason::Cached,
                        earlier: None,
                    });
                    None
                }
            }
        };
        plan.units.push(Unit::Analysis);
        // Finished upstream stages: name → (key, output hash).
        let mut done: BTreeMap<String, (Key, String)> = BTreeMap::new();
        if let Some(kh) = source {
            done.insert(averages::NAME.into(), kh);
        }
        for (st, params) in self.config.stages() {
            let mut item = PlanItem {
                unit: Unit::Analysis,
                stage: st.name().into(),
                label: String::new(),
                key: None,
                status: Status::Pending,
                particle_steps: 0,
                params: params.clone(),
                inputs: Vec::new(),
                reason: Reason::Cached,
                earlier: None,
            };
            if let Ok(node) = Self::stage_node(st, params, &done) {
                let k = node_key(st.name(), &node)?;
                item.inputs = node.inputs;
                item.status = self.status_of(st.name(), &k)?;
                if item.status != Status::ToRun {
                    let h = self.store.provenance(st.name(), &k)?.output_hash;
                    done.insert(st.name().into(), (k.clone(), h));
                }
                item.key = Some(k);
            }
            plan.items.push(item);
        }
        self.explain(&mut plan)?;
        Ok(plan)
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
                    } else {
                        (Reason::New, None)
                    }
                }
            };
        }
        Ok(())
    }

    /// Particle-steps per core-second: the store's `bench.json` when
    /// `jamming bench` recorded one, else `[cost]`.
    #[must_use]
    pub fn throughput(&self) -> f64 {
        self.throughput_basis().0
    }

    /// [`Runner::throughput`] and, in words, which figure it is and why, so
    /// a dry run's cost says what it was priced with.
    #[must_use]
    pub fn throughput_basis(&self) -> (f64, String) {
        let cost = self.config.cost.particle_steps_per_core_second;
        match self.store.read_bench() {
            Ok(Some(b)) => (
                b.particle_steps_per_core_second,
                format!(
                    "measured by `jamming bench` (1 thread, N = {}) in {}",
                    b.n,
                    self.store.bench_path().display()
                ),
            ),
            Ok(None) => (
                cost,
                format!(
                    "[cost] of {} (no {}; run `jamming bench` to measure)",
                    self.config.path.display(),
                    self.store.bench_path().display()
                ),
            ),
            Err(e) => (
                cost,
                format!("[cost] of {} ({e})", self.config.path.display()),
            ),
        }
    }

    /// Writes `tables` under `rec` unless another process did meanwhile,
    /// logs `ran`, and returns the output hash.
    fn commit(
        &self,
        rec: &RunRecord,
        tables: &[Table],
        label: &str,
    ) -> Result<String, PipelineError> {
        let h = self
            .store
            .write_output(rec, tables, &program_for(&self.program, &rec.stage))?;
        let why = self
            .why
            .get(&(rec.stage.clone(), log_label(&rec.stage, label).to_string()))
            .map_or_else(String::new, |p| self.ran_because(p, rec));
        self.store
            .log_because("ran", &rec.stage, &rec.key, label, rec.wall_s, &why)?;
        self.ran.fetch_add(1, Ordering::Relaxed);
        self.observer.stage_done(&rec.stage, label, true);
        Ok(h)
    }

    /// Why `rec` ran, as the run log records it: the plan's reason, except
    /// for a run that was pending (its inputs unknown at plan time), which
    /// is compared with the earlier output again now that they are known,
    /// so the log names the input that changed rather than "waits for an
    /// upstream run".
    fn ran_because(&self, planned: &Planned, rec: &RunRecord) -> String {
        if planned.status != Status::Pending {
            return planned.reason.clone();
        }
        match planned
            .earlier
            .as_ref()
            .and_then(|k| self.store.provenance(&rec.stage, k).ok())
            .map(|prov| reason_against(&prov, &rec.params, &rec.inputs))
        {
            // Same settings and inputs as the earlier output, another key
            // (a version bump): the plan's words stand.
            Some(Reason::UpstreamChanged { roles }) if roles.is_empty() => planned.reason.clone(),
            Some(r) => r.to_string(),
            None => planned.reason.clone(),
        }
    }

    /// True when `stage/key` is in the store and every file of it is what
    /// was written. A damaged run is moved to the quarantine (run-log line,
    /// warning naming the file and what was wrong) and reported absent, so
    /// the caller recomputes it; by early cutoff nothing downstream reruns
    /// when the recomputed content is the same. A good run written before
    /// manifests gets one here.
    fn present(&self, stage: &str, key: &Key, label: &str) -> Result<bool, PipelineError> {
        match self.store.check_run(stage, key)? {
            Health::Missing => Ok(false),
            Health::Good => {
                self.store.adopt(stage, key);
                Ok(true)
            }
            Health::Damaged(damages) => {
                let moved = self.store.quarantine(stage, key, label, &damages)?;
                let what: Vec<String> = damages.iter().map(ToString::to_string).collect();
                self.observer.warning(&format!(
                    "damaged artefact {}; moved the run's {} files to {}; recomputing {stage} {}",
                    what.join("; "),
                    moved.len(),
                    self.store.root().join("quarantine").join(stage).display(),
                    if label.is_empty() {
                        key.as_str()
                    } else {
                        label
                    },
                ));
                Ok(false)
            }
        }
    }

    /// Holds the plan's keys against `gc` for as long as the value lives.
    fn hold_campaign(&self) -> Result<crate::store::CampaignLock, PipelineError> {
        let plan = self.plan()?;
        let keys: std::collections::BTreeSet<Key> =
            plan.items.iter().filter_map(|i| i.key.clone()).collect();
        Ok(self.store.campaign_lock(&keys)?)
    }

    fn reuse(&self, stage: &str, key: &Key, label: &str) -> Result<(), PipelineError> {
        let why = match self
            .why
            .get(&(stage.to_string(), log_label(stage, label).to_string()))
        {
            Some(p) if p.status == Status::Pending => Reason::ReusedIdentical.to_string(),
            Some(p) if p.status == Status::ToRun => {
                "reused: written meanwhile by another run".to_string()
            }
            Some(p) => p.reason.clone(),
            None => String::new(),
        };
        self.store
            .log_because("reused", stage, key, label, 0.0, &why)?;
        self.reused.fetch_add(1, Ordering::Relaxed);
        self.observer.stage_done(stage, label, false);
        Ok(())
    }

    fn run_stage(
        &self,
        st: &'static dyn DynStage,
        params: &Params,
        outputs: &BTreeMap<String, (Key, String, Vec<Table>)>,
    ) -> Result<(Key, String, Vec<Table>), PipelineError> {
        let upstream: BTreeMap<String, (Key, String)> = outputs
            .iter()
            .map(|(name, (k, h, _))| (name.clone(), (k.clone(), h.clone())))
            .collect();
        let node =
            Self::stage_node(st, params, &upstream).map_err(|i| StageError::MissingInput {
                stage: st.name(),
                input: i.to_string(),
            })?;
        let map: BTreeMap<String, &[Table]> = st
            .inputs()
            .iter()
            .filter_map(|i| {
                outputs
                    .get(*i)
                    .map(|(_, _, t)| ((*i).to_string(), t.as_slice()))
            })
            .collect();
        let k = node_key(st.name(), &node)?;
        let _lock = self.store.lock(&k)?;
        if self.present(st.name(), &k, "")? {
            self.reuse(st.name(), &k, "")?;
            let (tables, prov) = self.store.read_output(st.name(), &k)?;
            return Ok((k, prov.output_hash, tables));
        }
        let t0 = Instant::now();
        let ctx = Context::new(st.name(), map, self.opts.threads, &self.opts.reports);
        let tables = st.run_dyn(&ctx, params)?;
        let rec = node.record(&k, t0.elapsed().as_secs_f64(), self.opts.threads);
        let h = self.commit(&rec, &tables, "")?;
        Ok((k, h, tables))
    }

    fn export(&self, tables: &[Table]) -> Result<(), PipelineError> {
        let dir = self.opts.reports.join("tables");
        for t in tables {
            Store::export_table(&dir, t)?;
        }
        Ok(())
    }

    /// The averages (from chains or CSV): key, output hash, table.
    fn run_source(
        &self,
        chain_out: Option<Vec<ChainOut>>,
    ) -> Result<(Key, String, Vec<Table>), PipelineError> {
        if let Some(csv) = &self.config.source {
            let imp = {
                let (k, _) = import_key(&crate::store::csv::read_averages(csv)?)?;
                let _lock = self.store.lock(&k)?;
                // A damaged import is quarantined here (with a warning) and
                // imported again from the CSV.
                self.present(import::NAME, &k, &csv.display().to_string())?;
                import_csv(self.store, csv)?
            };
            if imp.new {
                self.ran.fetch_add(1, Ordering::Relaxed);
            } else {
                self.reused.fetch_add(1, Ordering::Relaxed);
            }
            self.observer
                .stage_done(import::NAME, &csv.display().to_string(), imp.new);
            let (tables, prov) = self.store.read_output(import::NAME, &imp.key)?;
            return Ok((imp.key, prov.output_hash, tables));
        }
        let chain_out = match chain_out {
            Some(c) => c,
            None => {
                let chains: Vec<&Chain> = self.config.chains.iter().collect();
                self.run_chains(&chains)?
            }
        };
        let node = Self::averages_node(
            chain_out
                .iter()
                .flatten()
                .map(|(r, _, _)| r.clone())
                .collect(),
        );
        let k = node_key(averages::NAME, &node)?;
        let _lock = self.store.lock(&k)?;
        if self.present(averages::NAME, &k, "")? {
            self.reuse(averages::NAME, &k, "")?;
        } else {
            let t0 = Instant::now();
            let mut loaded = Vec::new();
            for (ch, runs) in self.config.chains.iter().zip(&chain_out) {
                for (r, gdot, strain) in runs {
                    loaded.push((
                        ch,
                        *gdot,
                        *strain,
                        self.store
                            .read_primary(trim::NAME, upstream_key(averages::NAME, r)?)?,
                    ));
                }
            }
            let runs: Vec<averages::TrimmedRun<'_>> = loaded
                .iter()
                .map(|(ch, gdot, strain, t)| averages::TrimmedRun {
                    phi: ch.phi,
                    gdot: *gdot,
                    n: ch.n,
                    strain: *strain,
                    table: t,
                })
                .collect();
            let t = averages::averages(&runs).map_err(|source| PipelineError::Table {
                label: averages::NAME.into(),
                source,
            })?;
            self.commit(&node.record(&k, t0.elapsed().as_secs_f64(), 1), &[t], "")?;
        }
        let (tables, prov) = self.store.read_output(averages::NAME, &k)?;
        Ok((k, prov.output_hash, tables))
    }

    /// Averages plus every registry stage; exports their tables.
    fn run_analysis(&self, chain_out: Option<Vec<ChainOut>>) -> Result<(), PipelineError> {
        let avg = self.run_source(chain_out)?;
        self.export(&avg.2)?;
        let mut outputs = BTreeMap::new();
        outputs.insert(averages::NAME.to_string(), avg);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(self.opts.threads.max(1))
            .build()
            .map_err(|e| StageError::Failed {
                stage: "analysis",
                reason: format!("cannot start threads: {e}"),
            })?;
        for (st, params) in self.config.stages() {
            let out = pool.install(|| self.run_stage(st, params, &outputs))?;
            self.export(&out.2)?;
            outputs.insert(st.name().to_string(), out);
        }
        Ok(())
    }

    /// Runs everything locally.
    pub fn run_all(&self) -> Result<Summary, PipelineError> {
        let t0 = Instant::now();
        let _held = self.hold_campaign()?;
        let chains = if self.config.source.is_none() {
            let refs: Vec<&Chain> = self.config.chains.iter().collect();
            Some(self.run_chains(&refs)?)
        } else {
            None
        };
        self.run_analysis(chains)?;
        Ok(self.summary(t0))
    }

    /// Runs one unit of the plan: a chain id (its runs), `import`, or
    /// `analysis` (averages and every registry stage; upstream chains that
    /// are missing run first). Used by `jamming exec` on cluster nodes.
    pub fn run_unit(&self, unit: &str) -> Result<Summary, PipelineError> {
        let t0 = Instant::now();
        let _held = self.hold_campaign()?;
        if let Some(ch) = self.config.chains.iter().find(|c| c.id() == unit) {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(self.opts.threads.max(1))
                .build()
                .map_err(|e| PipelineError::Sim {
                    label: unit.into(),
                    reason: e.to_string(),
                })?;
            pool.install(|| self.run_chain(ch, self.opts.threads.max(1)))?;
        } else if unit == Unit::Analysis.name()
            || (unit == Unit::Import.name() && self.config.source.is_some())
        {
            self.run_analysis(None)?;
        } else {
            return Err(PipelineError::UnknownUnit(unit.to_string()));
        }
        Ok(self.summary(t0))
    }

    fn summary(&self, t0: Instant) -> Summary {
        Summary {
            ran: self.ran.load(Ordering::Relaxed),
            reused: self.reused.load(Ordering::Relaxed),
            wall_s: t0.elapsed().as_secs_f64(),
        }
    }
}

/// Entry point for `jamming exec UNIT` on a cluster node: runs one unit of
/// the plan of `config` against `store` (see [`Runner::run_unit`]).
pub fn execute_key(
    store: &Store,
    config: &Config,
    unit: &str,
    opts: Options,
) -> Result<Summary, PipelineError> {
    Runner::new(store, config, opts, &Silent).run_unit(unit)
}

/// The `import` artefact of validated rows: its key and table.
pub fn import_key(
    rows: &[crate::analysis::average::Average],
) -> Result<(Key, Table), PipelineError> {
    let t = import::table(rows).map_err(|source| PipelineError::Table {
        label: "import".into(),
        source,
    })?;
    let k = node_key("import", &import_node(&t))?;
    Ok((k, t))
}

/// The import of averages table `t` (its content is the only input).
fn import_node(t: &Table) -> Node {
    Node {
        stage: import::NAME,
        version: import::VERSION,
        params: no_params(),
        inputs: vec![InputRef {
            role: "csv".into(),
            stage: "csv".into(),
            key: None,
            content_hash: t.content_hash(),
        }],
    }
}

/// What `jamming import` did.
#[derive(Debug, Clone)]
pub struct Imported {
    /// The artefact's key.
    pub key: Key,
    /// Rows.
    pub rows: usize,
    /// False when the same content was already in the store.
    pub new: bool,
    /// The averages table.
    pub table: Table,
}

/// Validates `csv` and stores it as an `import` artefact (nothing is
/// written if any row is bad).
pub fn import_csv(store: &Store, csv: &std::path::Path) -> Result<Imported, PipelineError> {
    let rows = crate::store::csv::read_averages(csv)?;
    let (k, t) = import_key(&rows)?;
    let label = csv.display().to_string();
    // A damaged import is quarantined and imported again from the CSV.
    let new = match store.check_run(import::NAME, &k)? {
        Health::Good => false,
        Health::Missing => true,
        Health::Damaged(d) => {
            store.quarantine(import::NAME, &k, &label, &d)?;
            true
        }
    };
    if new {
        let rec = import_node(&t).record(&k, 0.0, 1);
        store.write_output(
            &rec,
            std::slice::from_ref(&t),
            &program_for(&ProgramId::current(), import::NAME),
        )?;
        store.log("ran", import::NAME, &k, &label, 0.0)?;
    } else {
        store.log("reused", import::NAME, &k, &label, 0.0)?;
    }
    Ok(Imported {
        key: k,
        rows: rows.len(),
        new,
        table: t,
    })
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
