//! `simulate`: one run of a chain. Its artefact is the time series (primary
//! table, the columns of `store::timeseries`) plus the final
//! configuration (`configuration`, the next run's start). The key holds the
//! model, N, φ, γ̇, strain, sampling and either the seed (first run of a
//! chain) or the content hash of the previous run's configuration, whose
//! velocities the run moves to its own γ̇'s affine profile before starting.
//!
//! The chain driver ([`Runner::run_chain`]) lives here too: how a run is
//! started, chunked, checkpointed and handed to the next is part of what
//! the stage's outputs depend on, so it shares the stage's source area
//! ([`crate::pipeline::source`]).

use super::names;
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use crate::pipeline::config::Chain;
use crate::pipeline::{PipelineError, Runner, Unit, interrupt, label_of, node_key};
use crate::sim::{Configuration, Init, Length, RunSpec, Simulation, StatePoint, TimeSeries};
use crate::store::{InputRef, Key, Params, Table, TableError, timeseries};

/// Stage name (store directory).
pub const NAME: &str = names::SIMULATE;
/// Bump whenever the engine's output for given parameters could change.
/// 1.1.0: a chained run starts on its own rate's affine profile
/// (`Configuration::hand_off`), not the previous run's.
/// 1.2.0: the time series is written by the store's one conversion
/// (`store::timeseries`: column descriptions, units and layout version in
/// the metadata); every number as in 1.1.0.
pub const VERSION: &str = "1.2.0";
/// Name of the configuration table.
pub const CONFIGURATION: &str = "configuration";

/// The time series as the stage's primary table: the store's one record
/// type for it (`store::timeseries`, also `jamming sim --out`'s file),
/// under the stage's name.
pub fn series_table(ts: &TimeSeries) -> Result<Table, TableError> {
    timeseries::to_table(ts, NAME)
}

/// How a simulate run starts, as its key records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// The first run of a chain: random positions from `seed`.
    Random { seed: u64 },
    /// A later run: the previous run's final configuration (its content
    /// hash is the run's input, not a parameter).
    Previous,
}

/// What of one simulate run enters its key, as a type: the canonical bytes
/// of [`SimParams::params`] are every store's simulate keys, so the test
/// `simulate_key_bytes_are_unchanged` pins them.
#[derive(Debug, Clone, PartialEq)]
pub struct SimParams<'a> {
    /// The `[model]` table as configured (k_e, k_d, Δt, …).
    pub model: &'a Params,
    pub n: u64,
    pub phi: f64,
    pub gdot: f64,
    pub strain: f64,
    pub sample_every: f64,
    pub start: Start,
}

impl SimParams<'_> {
    /// The key's parameter tree.
    #[must_use]
    pub fn params(&self) -> Params {
        let f = toml::Value::Float;
        let int = |x: u64| toml::Value::Integer(i64::try_from(x).unwrap_or(i64::MAX));
        let mut t = toml::map::Map::new();
        t.insert("model".into(), self.model.clone());
        t.insert("n".into(), int(self.n));
        t.insert("phi".into(), f(self.phi));
        t.insert("gdot".into(), f(self.gdot));
        t.insert("strain".into(), f(self.strain));
        t.insert("sample_every".into(), f(self.sample_every));
        match self.start {
            Start::Random { seed } => {
                t.insert("init".into(), toml::Value::String("random".into()));
                t.insert("seed".into(), int(seed));
            }
            Start::Previous => {
                t.insert("init".into(), toml::Value::String("previous".into()));
            }
        }
        toml::Value::Table(t)
    }
}

/// The final configuration as a table (box side and strain in metadata,
/// written with `{:?}` so they read back bit-exactly).
pub fn configuration_table(c: &Configuration) -> Result<Table, TableError> {
    let t = Table::new(CONFIGURATION)
        .with_f64("x", "d_s", "position along the flow", c.x.clone())?
        .with_f64("y", "d_s", "position along the gradient", c.y.clone())?
        .with_f64("vx", "d_s/tau_e", "velocity x", c.vx.clone())?
        .with_f64("vy", "d_s/tau_e", "velocity y", c.vy.clone())?
        .with_f64("d", "d_s", "diameter", c.d.clone())?
        .with_meta("L", format!("{:?}", c.l))
        .with_meta("strain", format!("{:?}", c.strain));
    Ok(t)
}

/// Reads a configuration table back.
pub fn configuration_of(t: &Table) -> Result<Configuration, String> {
    let meta = |k: &str| -> Result<f64, String> {
        t.meta(k)
            .ok_or_else(|| format!("configuration table lacks `{k}`"))?
            .parse()
            .map_err(|e| format!("configuration `{k}`: {e}"))
    };
    let col = |k: &str| t.f64(k).map(<[f64]>::to_vec).map_err(|e| e.to_string());
    Ok(Configuration {
        l: meta("L")?,
        strain: meta("strain")?,
        x: col("x")?,
        y: col("y")?,
        vx: col("vx")?,
        vy: col("vy")?,
        d: col("d")?,
    })
}

/// Series of p = (p_xx + p_yy)/2 and σ = −p_xy from the primary table.
pub fn p_sigma(t: &Table) -> Result<(Vec<f64>, Vec<f64>), TableError> {
    let (xx, yy, xy) = (t.f64("pel_xx")?, t.f64("pel_yy")?, t.f64("pel_xy")?);
    let p = xx.iter().zip(yy).map(|(a, b)| 0.5 * (a + b)).collect();
    let s = xy.iter().map(|v| -v).collect();
    Ok((p, s))
}

/// A chain's trim outputs: (averages input, γ̇, strain) per run.
pub(in crate::pipeline) type ChainOut = Vec<(InputRef, f64, f64)>;

impl Runner<'_> {
    /// The simulation of run `k` resumed from its checkpoint, if one is
    /// there and usable. A damaged, foreign or unfitting checkpoint is moved
    /// to the quarantine with a warning, and the run starts again from its
    /// initial state (the previous run's configuration, itself checked):
    /// the last good state.
    fn resume_from_checkpoint(
        &self,
        k: &Key,
        label: &str,
        spec: &RunSpec,
    ) -> Result<Option<Simulation>, PipelineError> {
        let Some(bytes) = self.store.read_checkpoint(k)? else {
            return Ok(None);
        };
        let path = self.store.checkpoint_path(k);
        let why = match crate::store::checkpoint::decode(&bytes, &path.display().to_string()) {
            Err(e) => e.to_string(),
            Ok((_, tag)) if tag != k.as_str() => format!("it belongs to run {tag}, not {k}"),
            Ok((ck, _)) => match Simulation::resume(spec.clone(), ck) {
                Ok(sim) => return Ok(Some(sim)),
                Err(e) => format!("it does not fit this run: {e}"),
            },
        };
        let to = self
            .store
            .quarantine_file(&path, "checkpoints", Some(k), label, &why)?;
        self.observer.warning(&format!(
            "unusable checkpoint {}: {why}; moved to {}; {label} restarts from its initial state",
            path.display(),
            to.map_or_else(|| "(already gone)".into(), |t| t.display().to_string()),
        ));
        Ok(None)
    }

    /// Runs one chain (simulate, then [`Runner::run_trim`], per run) on the current rayon pool;
    /// returns its trim outputs as averages inputs, with (φ, γ̇, N, strain).
    pub(in crate::pipeline) fn run_chain(
        &self,
        ch: &Chain,
        threads: usize,
    ) -> Result<ChainOut, PipelineError> {
        let mut out = Vec::new();
        let mut prev: Option<InputRef> = None;
        let unit = Unit::Chain(ch.id());
        let (sim_on, trim_on) = (
            self.selection().wants(NAME, &unit),
            self.selection().wants(names::TRIM, &unit),
        );
        for (i, run) in ch.runs.iter().enumerate() {
            let label = label_of(ch, run.gdot);
            let node = self.sim_node(ch, i, prev.as_ref());
            let k = node_key(&label, &node)?;
            let start_strain;
            if !sim_on {
                // Not selected: the chain is followed as far as it is stored.
                if !self.stored(NAME, &k)? {
                    if trim_on {
                        let later = ch.runs.len() - i - 1;
                        self.note_not_run(
                            names::TRIM,
                            &label,
                            &if later == 0 {
                                "its simulate run is not stored".to_string()
                            } else {
                                format!(
                                    "its simulate run is not stored (nor those of the chain's {later} later runs)"
                                )
                            },
                        );
                    }
                    break;
                }
                start_strain = None;
            } else {
                let _lock = self.store.lock(&k)?;
                if self.present(NAME, &k, &label)? {
                    self.reuse(NAME, &k, &label)?;
                    start_strain = None;
                } else {
                    let t0 = Instant::now();
                    let init = match &prev {
                        None => Init::Random { seed: ch.seed },
                        Some(p) => {
                            let pk = crate::pipeline::upstream_key(&label, p)?;
                            let t = self.store.read_output(NAME, pk)?.0;
                            let ct =
                                t.iter()
                                    .find(|t| t.name() == CONFIGURATION)
                                    .ok_or_else(|| PipelineError::Sim {
                                        label: label.clone(),
                                        reason: format!("previous run {pk} has no configuration"),
                                    })?;
                            let mut c =
                                configuration_of(ct).map_err(|reason| PipelineError::Sim {
                                    label: label.clone(),
                                    reason,
                                })?;
                            // The bulk still flows at the previous run's rate:
                            // start on the new rate's affine profile.
                            c.hand_off(run.gdot);
                            Init::From(c)
                        }
                    };
                    let s0 = match &init {
                        Init::From(c) => c.strain,
                        Init::Random { .. } => 0.0,
                    };
                    let mut spec = RunSpec::new(
                        self.config.model,
                        StatePoint {
                            n: ch.n as usize,
                            phi: ch.phi,
                            gdot: run.gdot,
                        },
                        init,
                        Length::Strain(run.strain),
                    );
                    spec.sample_every = self.config.campaign.sample_every;
                    let sim_err = |e: crate::sim::SimError| PipelineError::Sim {
                        label: label.clone(),
                        reason: e.to_string(),
                    };
                    // Resume from this key's checkpoint when a killed run
                    // left one (bit-identical continuation, engine contract);
                    // an unusable one is quarantined and the run starts over.
                    let resumed = self.resume_from_checkpoint(&k, &label, &spec)?;
                    let mut sim = match resumed {
                        Some(sim) => {
                            self.store.log("resumed", NAME, &k, &label, 0.0)?;
                            sim
                        }
                        None => Simulation::new(spec).map_err(sim_err)?,
                    };
                    let total = sim.progress().total_steps;
                    let id = k.as_str()[..12].to_string();
                    self.observer.sim_started(&id, &label, total);
                    self.observer.sim_progress(&id, sim.progress().step);
                    // Chunks of ~2e6 particle-steps keep the bars lively
                    // without measurable overhead; chunking does not change
                    // results (engine contract). Checkpoints are taken
                    // between chunks by wall clock, which never touches the
                    // physics.
                    let chunk = (2_000_000 / ch.n.max(1)).max(10);
                    let every =
                        std::time::Duration::from_secs_f64(self.config.campaign.checkpoint_every_s);
                    let mut last = Instant::now();
                    while !sim.advance(chunk) {
                        self.observer.sim_progress(&id, sim.progress().step);
                        // A stop request (Slurm's time-limit signal, see
                        // executor::slurm) checkpoints at once and ends the run.
                        let stop = interrupt::stop_requested();
                        if stop || last.elapsed() >= every {
                            self.store.write_checkpoint(
                                &k,
                                &crate::store::checkpoint::encode(&sim.checkpoint(), k.as_str()),
                            )?;
                            last = Instant::now();
                            if stop {
                                return Err(PipelineError::Interrupted {
                                    label: label.clone(),
                                });
                            }
                        }
                    }
                    self.observer.sim_finished(&id);
                    let tables = vec![
                        series_table(sim.samples()).map_err(|source| PipelineError::Table {
                            label: label.clone(),
                            source,
                        })?,
                        configuration_table(&sim.configuration()).map_err(|source| {
                            PipelineError::Table {
                                label: label.clone(),
                                source,
                            }
                        })?,
                    ];
                    let rec = node.record(&k, t0.elapsed().as_secs_f64(), threads);
                    self.commit(&rec, &tables, &label)?;
                    self.store.remove_checkpoint(&k)?;
                    start_strain = Some(s0);
                }
            }
            let link = self.walk_stored(&label, &k)?;
            if trim_on {
                let trimmed = self.run_trim(&label, &k, &link, prev.as_ref(), start_strain)?;
                out.push((trimmed, run.gdot, run.strain));
            } else if self.stored(names::TRIM, &link.trim_key)? {
                out.push((self.trim_ref(&label, &link.trim_key)?, run.gdot, run.strain));
            }
            prev = Some(link.previous);
        }
        Ok(out)
    }

    /// Runs all chains, `threads` split between concurrently running chains
    /// (one rayon pool per chain worker, ⌊threads/workers⌋ threads each).
    /// Longest chains first (by particle-steps), so that the campaign does
    /// not end with one long chain on one core while the others idle; the
    /// order changes no result, and the output stays in `chains` order.
    pub(in crate::pipeline) fn run_chains(
        &self,
        chains: &[&Chain],
    ) -> Result<Vec<ChainOut>, PipelineError> {
        let total = self.opts.threads.max(1);
        let workers = total.min(chains.len()).max(1);
        let per = (total / workers).max(1);
        let cost = |c: &Chain| c.n as f64 * c.runs.iter().map(|r| r.strain / r.gdot).sum::<f64>();
        let mut order: Vec<usize> = (0..chains.len()).collect();
        order.sort_by(|&a, &b| cost(chains[b]).total_cmp(&cost(chains[a])).then(a.cmp(&b)));
        let next = AtomicUsize::new(0);
        let results: Mutex<BTreeMap<usize, Result<ChainOut, PipelineError>>> =
            Mutex::new(BTreeMap::new());
        std::thread::scope(|s| {
            for _ in 0..workers {
                s.spawn(|| {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(per).build();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&i) = order.get(k) else {
                            break;
                        };
                        let r = match &pool {
                            Ok(p) => p.install(|| self.run_chain(chains[i], per)),
                            Err(e) => Err(PipelineError::Sim {
                                label: chains[i].id(),
                                reason: format!("cannot start {per} threads: {e}"),
                            }),
                        };
                        // Under `--keep-going` only an interruption stops
                        // the other chains.
                        let stop = match &r {
                            Err(PipelineError::Interrupted { .. }) => true,
                            Err(_) => !self.selection().keep_going,
                            Ok(_) => false,
                        };
                        if let Ok(mut m) = results.lock() {
                            m.insert(i, r);
                        }
                        if stop {
                            // Stop taking new chains; running ones finish.
                            next.store(chains.len(), Ordering::Relaxed);
                        }
                    }
                });
            }
        });
        let m = results.into_inner().unwrap_or_default();
        let mut out = Vec::new();
        for (i, r) in m {
            match r {
                Ok(o) => out.push(o),
                Err(e) => {
                    // Kept going: the failed chain counts as stored nowhere.
                    self.keep_going(&chains[i].id(), e)?;
                    out.push(Vec::new());
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The canonical bytes of a simulate run's parameters, pinned on
    /// purpose: they are part of every stored simulate key, so a change
    /// here (a renamed field, an integer written as a float) silently
    /// reruns every user's campaign unless the stage version says so.
    #[test]
    fn simulate_key_bytes_are_unchanged() {
        let model: Params =
            toml::from_str("dt = 0.1\nk_d = 1.0\nk_e = 1.0\nalpha = 2.0").expect("model");
        let first = SimParams {
            model: &model,
            n: 512,
            phi: 0.8434,
            gdot: 1e-4,
            strain: 2.0,
            sample_every: 0.001,
            start: Start::Random { seed: 7 },
        };
        let later = SimParams {
            start: Start::Previous,
            gdot: 5e-5,
            ..first.clone()
        };
        let hex = |p: &SimParams| {
            blake3::hash(&crate::store::key::canonical_params(&p.params()).expect("bytes"))
                .to_hex()
                .to_string()
        };
        assert_eq!(
            hex(&first),
            "8798fe94ac978ae900f86e97ca3e6b299d9b22da3e1f3a6adc7d41d6adf31904"
        );
        assert_eq!(
            hex(&later),
            "924838e84553b48d74616e398e0db2a4ad184af03b5c6371a29ccd8741bd010d"
        );
        assert_ne!(
            hex(&first),
            hex(&SimParams {
                n: 514,
                ..first.clone()
            })
        );
    }

    #[test]
    fn configuration_round_trips_bit_exactly() {
        let c = Configuration {
            l: 10.0 / 3.0,
            strain: 0.1 + 0.2,
            x: vec![0.1, 1.0 / 7.0],
            y: vec![2.0, 3.0],
            vx: vec![-0.0, 1e-300],
            vy: vec![0.0, 0.0],
            d: vec![1.0, 1.4],
        };
        let back = configuration_of(&configuration_table(&c).expect("table")).expect("back");
        assert_eq!(back.l.to_bits(), c.l.to_bits());
        assert_eq!(back.strain.to_bits(), c.strain.to_bits());
        assert_eq!(back.x, c.x);
        assert_eq!(back.vx[0].to_bits(), c.vx[0].to_bits());
    }
}
