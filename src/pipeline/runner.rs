//! The local runner: runs (parts of) a plan against a store, committing each
//! output, reusing what is there, quarantining what is damaged, and
//! recording in the run log why each stage run ran or was reused.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use super::config::{Chain, Config};
use super::node::{averages_node, node_key, program_for, stage_node, upstream_key};
use super::plan::{Plan, Status};
use super::pricing::Pricing;
use super::reason::{Reason, log_label, reason_against};
use super::select::Selection;
use super::stages::simulate::ChainOut;
use super::stages::{Context, DynStage, StageError, StageSettings, averages, import, trim};
use super::{PipelineError, Unit, import_csv, import_key};
use crate::store::{Health, Key, ProgramId, RunRecord, Store, Table};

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
    /// The units that failed under `--keep-going`, each with its error.
    pub failed: Vec<String>,
    /// Selected stage runs that did not run because an input is not
    /// stored (or failed), each with what it waits for.
    pub not_run: Vec<String>,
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
    /// Which stage runs are computed ([`Runner::selecting`]).
    select: Selection,
    failed: Mutex<Vec<String>>,
    not_run: Mutex<Vec<String>>,
}

/// What the plan said of a stage run (see [`Runner::explaining`]).
#[derive(Debug, Clone)]
struct Planned {
    status: Status,
    reason: String,
    earlier: Option<Key>,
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
            select: Selection::default(),
            failed: Mutex::new(Vec::new()),
            not_run: Mutex::new(Vec::new()),
        }
    }

    /// This runner, computing only the stage runs `select` names; the
    /// others are read from the store where an input needs them.
    #[must_use]
    pub fn selecting(mut self, select: Selection) -> Self {
        self.select = select;
        self
    }

    /// The selection this runner computes.
    #[must_use]
    pub fn selection(&self) -> &Selection {
        &self.select
    }

    /// Notes that selected stage run `stage` (`label`) did not run, and why.
    pub(in crate::pipeline) fn note_not_run(&self, stage: &str, label: &str, why: &str) {
        let what = if label.is_empty() {
            stage.to_string()
        } else {
            format!("{stage} {label}")
        };
        if let Ok(mut v) = self.not_run.lock() {
            v.push(format!("{what}: {why}"));
        }
    }

    /// Under `--keep-going`, records `unit`'s failure and returns `Ok`;
    /// otherwise (or for an interruption, which stops everything) the error.
    pub(in crate::pipeline) fn keep_going(
        &self,
        unit: &str,
        e: PipelineError,
    ) -> Result<(), PipelineError> {
        if !self.select.keep_going || matches!(e, PipelineError::Interrupted { .. }) {
            return Err(e);
        }
        if let Ok(mut v) = self.failed.lock() {
            v.push(format!("{unit}: {e}"));
        }
        Ok(())
    }

    /// Whether `stage/key` is stored and good, without touching it: how a
    /// stage run outside the selection is found.
    pub(in crate::pipeline) fn stored(
        &self,
        stage: &str,
        key: &Key,
    ) -> Result<bool, PipelineError> {
        Ok(self.store.check_run(stage, key)? == Health::Good)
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
        let p = Pricing::of(self.store, self.config);
        (p.rate, p.basis)
    }

    /// Writes `tables` under `rec` unless another process did meanwhile,
    /// logs `ran`, and returns the output hash.
    pub(in crate::pipeline) fn commit(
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
    pub(in crate::pipeline) fn present(
        &self,
        stage: &str,
        key: &Key,
        label: &str,
    ) -> Result<bool, PipelineError> {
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

    pub(in crate::pipeline) fn reuse(
        &self,
        stage: &str,
        key: &Key,
        label: &str,
    ) -> Result<(), PipelineError> {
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
        settings: &StageSettings,
        outputs: &BTreeMap<String, (Key, String, Vec<Table>)>,
    ) -> Result<(Key, String, Vec<Table>), PipelineError> {
        let upstream: BTreeMap<String, (Key, String)> = outputs
            .iter()
            .map(|(name, (k, h, _))| (name.clone(), (k.clone(), h.clone())))
            .collect();
        let node =
            stage_node(st, settings.params(), &upstream).map_err(|i| StageError::MissingInput {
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
        let tables = st.run_dyn(&ctx, settings)?;
        let rec = node.record(&k, t0.elapsed().as_secs_f64(), self.opts.threads);
        let h = self.commit(&rec, &tables, "")?;
        Ok((k, h, tables))
    }

    /// Exports `tables` to the reports' `tables/`, only when the whole
    /// campaign runs: a selection leaves the reports as they are.
    fn export(&self, tables: &[Table]) -> Result<(), PipelineError> {
        if !self.select.is_everything() {
            return Ok(());
        }
        let dir = self.opts.reports.join("tables");
        for t in tables {
            Store::export_table(&dir, t)?;
        }
        Ok(())
    }

    /// The averages (from chains or CSV): key, output hash, table; `None`
    /// when they are not selected and not stored, or their inputs are not
    /// all stored (noted when selected).
    fn run_source(
        &self,
        chain_out: Option<Vec<ChainOut>>,
    ) -> Result<Option<(Key, String, Vec<Table>)>, PipelineError> {
        if let Some(csv) = &self.config.source {
            let (k, _) = import_key(&crate::store::csv::read_averages(csv)?)?;
            if !self.select.wants(import::NAME, &Unit::Import) {
                if !self.stored(import::NAME, &k)? {
                    return Ok(None);
                }
                let (tables, prov) = self.store.read_output(import::NAME, &k)?;
                return Ok(Some((k, prov.output_hash, tables)));
            }
            let imp = {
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
            return Ok(Some((imp.key, prov.output_hash, tables)));
        }
        let chain_out = match chain_out {
            Some(c) => c,
            None => {
                let chains: Vec<&Chain> = self.config.chains.iter().collect();
                self.run_chains(&chains)?
            }
        };
        let wanted = self.select.wants(averages::NAME, &Unit::Analysis);
        let (runs, trimmed): (usize, usize) = self
            .config
            .chains
            .iter()
            .zip(&chain_out)
            .fold((0, 0), |(r, t), (ch, out)| {
                (r + ch.runs.len(), t + out.len())
            });
        if trimmed < runs || chain_out.len() < self.config.chains.len() {
            if wanted {
                self.note_not_run(
                    averages::NAME,
                    "",
                    &format!("needs every run's trim; {trimmed} of {runs} are stored"),
                );
            }
            return Ok(None);
        }
        let node = averages_node(
            chain_out
                .iter()
                .flatten()
                .map(|(r, _, _)| r.clone())
                .collect(),
        );
        let k = node_key(averages::NAME, &node)?;
        if !wanted {
            if !self.stored(averages::NAME, &k)? {
                return Ok(None);
            }
            let (tables, prov) = self.store.read_output(averages::NAME, &k)?;
            return Ok(Some((k, prov.output_hash, tables)));
        }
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
        Ok(Some((k, prov.output_hash, tables)))
    }

    /// The stored output of registry stage `st` (not selected), when its
    /// inputs are in `outputs` and it is in the store.
    fn stored_stage(
        &self,
        st: &'static dyn DynStage,
        settings: &StageSettings,
        outputs: &BTreeMap<String, (Key, String, Vec<Table>)>,
    ) -> Result<Option<(Key, String, Vec<Table>)>, PipelineError> {
        let upstream: BTreeMap<String, (Key, String)> = outputs
            .iter()
            .map(|(name, (k, h, _))| (name.clone(), (k.clone(), h.clone())))
            .collect();
        let Ok(node) = stage_node(st, settings.params(), &upstream) else {
            return Ok(None);
        };
        let k = node_key(st.name(), &node)?;
        if !self.stored(st.name(), &k)? {
            return Ok(None);
        }
        let (tables, prov) = self.store.read_output(st.name(), &k)?;
        Ok(Some((k, prov.output_hash, tables)))
    }

    /// Averages plus every registry stage (those selected; the others read
    /// from the store where a selected one needs them); exports their
    /// tables. A selected stage whose input is not stored is noted, not
    /// run; under `--keep-going` a failing stage stops only its dependants.
    fn run_analysis(&self, chain_out: Option<Vec<ChainOut>>) -> Result<(), PipelineError> {
        let mut outputs = BTreeMap::new();
        let mut failed: Vec<&str> = Vec::new();
        let source = match self.run_source(chain_out) {
            Ok(s) => s,
            Err(e) => {
                let name = if self.config.source.is_some() {
                    import::NAME
                } else {
                    averages::NAME
                };
                self.keep_going(name, e)?;
                failed.push(averages::NAME);
                None
            }
        };
        if let Some(avg) = source {
            self.export(&avg.2)?;
            outputs.insert(averages::NAME.to_string(), avg);
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(self.opts.threads.max(1))
            .build()
            .map_err(|e| StageError::Failed {
                stage: "analysis",
                reason: format!("cannot start threads: {e}"),
            })?;
        for (st, settings) in self.config.stages() {
            if !self.select.wants(st.name(), &Unit::Analysis) {
                if let Some(out) = self.stored_stage(st, settings, &outputs)? {
                    outputs.insert(st.name().to_string(), out);
                }
                continue;
            }
            let missing: Vec<String> = st
                .inputs()
                .iter()
                .filter(|i| !outputs.contains_key(**i))
                .map(|i| {
                    let shown = if *i == averages::NAME && self.config.source.is_some() {
                        import::NAME
                    } else {
                        i
                    };
                    if failed.contains(i) {
                        format!("{shown} failed")
                    } else {
                        format!("{shown} is not stored")
                    }
                })
                .collect();
            if !missing.is_empty() {
                self.note_not_run(st.name(), "", &format!("input {}", missing.join(", ")));
                continue;
            }
            match pool.install(|| self.run_stage(st, settings, &outputs)) {
                Ok(out) => {
                    self.export(&out.2)?;
                    outputs.insert(st.name().to_string(), out);
                }
                Err(e) => {
                    self.keep_going(st.name(), e)?;
                    failed.push(st.name());
                }
            }
        }
        Ok(())
    }

    /// Runs the plan locally: every stage run, or those of the selection
    /// ([`Runner::selecting`]).
    pub fn run_all(&self) -> Result<Summary, PipelineError> {
        let t0 = Instant::now();
        let _held = self.hold_campaign()?;
        let analysis = self.select.wants_analysis();
        let chains = if self.config.source.is_none() {
            // The analysis needs every chain's stored trims, selected or not.
            let refs: Vec<&Chain> = self
                .config
                .chains
                .iter()
                .filter(|c| analysis || self.select.wants_chain(&c.id()))
                .collect();
            Some(self.run_chains(&refs)?)
        } else {
            None
        };
        if analysis {
            self.run_analysis(chains)?;
        }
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
            failed: self.failed.lock().map(|v| v.clone()).unwrap_or_default(),
            not_run: self.not_run.lock().map(|v| v.clone()).unwrap_or_default(),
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
