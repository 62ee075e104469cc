//! The one pricing model of a campaign: the engine's throughput from the
//! store's `bench.json` when `jamming bench` measured one (per chain the
//! rate and Amdahl's serial share at the nearest measured N), else `[cost]`
//! of the campaign file, always labelled with which it is; what each chain
//! still costs at that price, on a cluster or on this machine's cores; and
//! the analysis' wall time from `[cost]`'s rates per sample and per state
//! point.

use std::collections::BTreeMap;

use super::chain::label_of;
use super::config::Config;
use super::plan::{Plan, Status};
use crate::store::{BenchRecord, Store};

/// Amdahl's speed-up on `p` cores with serial share `s` (`s = 0`: perfect
/// scaling).
#[must_use]
pub fn speedup(p: f64, s: f64) -> f64 {
    1.0 / (s + (1.0 - s) / p.max(1.0))
}

/// The rate a chain is priced at.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Price {
    /// One-thread particle-steps per core-second.
    pub rate: f64,
    /// Amdahl's serial share at that N, when measured.
    pub share: Option<f64>,
    /// The N the rate was measured at (`None`: `[cost]`).
    pub measured_n: Option<u64>,
}

/// A campaign's throughput and where it comes from.
#[derive(Debug, Clone)]
pub struct Pricing {
    /// Particle-steps per core-second for the campaign as a whole.
    pub rate: f64,
    /// In words: which figure `rate` is and why, so every cost printed says
    /// what it was priced with.
    pub basis: String,
    /// The measurement, when the store holds a usable one.
    pub bench: Option<BenchRecord>,
}

impl Pricing {
    /// The store's `bench.json` when it holds a usable measurement, else
    /// `[cost]` of `config` (a `bench.json` that does not parse says why in
    /// the basis).
    #[must_use]
    pub fn of(store: &Store, config: &Config) -> Pricing {
        let cost = config.cost.particle_steps_per_core_second;
        match store.read_bench() {
            Ok(Some(b)) => Pricing {
                rate: b.particle_steps_per_core_second,
                basis: format!(
                    "measured by `jamming bench` (1 thread, N = {}) in {}",
                    b.n,
                    store.bench_path().display()
                ),
                bench: Some(b),
            },
            Ok(None) => Pricing {
                rate: cost,
                basis: format!(
                    "[cost] of {} (no {}; run `jamming bench` to measure)",
                    config.path.display(),
                    store.bench_path().display()
                ),
                bench: None,
            },
            Err(e) => Pricing {
                rate: cost,
                basis: format!("[cost] of {} ({e})", config.path.display()),
                bench: None,
            },
        }
    }

    /// The price of a chain of `n` particles: the rate measured at the
    /// nearest N with its serial share, else the campaign's rate.
    #[must_use]
    pub fn at(&self, n: u64) -> Price {
        match &self.bench {
            Some(b) => {
                let m = b.nearest(n);
                Price {
                    rate: m.particle_steps_per_core_second,
                    share: m
                        .serial_share
                        .filter(|s| s.is_finite() && (0.0..=1.0).contains(s)),
                    measured_n: Some(m.n),
                }
            }
            None => Price {
                rate: self.rate,
                share: None,
                measured_n: None,
            },
        }
    }
}

/// What one chain still has to do, and its price.
#[derive(Debug, Clone, Default)]
pub struct ChainCost {
    /// Particles.
    pub n: u64,
    /// Packing fraction.
    pub phi: f64,
    /// Seed of its first run.
    pub seed: u64,
    /// Particle-steps of its runs still to do.
    pub particle_steps: u64,
    /// Samples those runs will store.
    pub samples: f64,
    /// The chain's unit id.
    pub label: String,
    /// Its price.
    pub price: Price,
    /// Expected wall seconds on the CPUs it is given.
    pub wall_s: f64,
}

impl ChainCost {
    /// `N=… φ=… seed=…` for printing.
    #[must_use]
    pub fn name(&self) -> String {
        format!("N={} φ={} seed={}", self.n, self.phi, self.seed)
    }
}

/// Every chain unit of `plan` with what it still has to do, priced by
/// `pricing` and its wall time on `cpus` CPUs; keyed by unit id.
#[must_use]
pub fn chain_costs(
    config: &Config,
    plan: &Plan,
    pricing: &Pricing,
    cpus: f64,
) -> BTreeMap<String, ChainCost> {
    let mut cost = BTreeMap::new();
    for ch in &config.chains {
        let id = ch.id();
        let mut c = ChainCost {
            n: ch.n,
            phi: ch.phi,
            seed: ch.seed,
            label: id.clone(),
            price: pricing.at(ch.n),
            ..ChainCost::default()
        };
        let todo: Vec<_> = plan
            .items
            .iter()
            .filter(|i| {
                i.unit.name() == id
                    && i.stage == super::stages::simulate::NAME
                    && matches!(i.status, Status::ToRun | Status::Pending)
            })
            .collect();
        c.particle_steps = todo.iter().map(|i| i.particle_steps).sum();
        for r in &ch.runs {
            let label = label_of(ch, r.gdot);
            if todo.iter().any(|i| i.label == label) {
                c.samples += r.strain / config.campaign.sample_every;
            }
        }
        c.wall_s =
            c.particle_steps as f64 / (c.price.rate * speedup(cpus, c.price.share.unwrap_or(0.0)));
        if plan.units.iter().any(|u| u.name() == id) {
            cost.insert(id, c);
        }
    }
    cost
}

/// The trimmed samples the averages stage reads: every run's strain over
/// the sampling interval, less the trimmed transient.
#[must_use]
pub fn kept_samples(config: &Config) -> f64 {
    config
        .chains
        .iter()
        .flat_map(|c| &c.runs)
        .map(|r| r.strain / config.campaign.sample_every * (1.0 - config.trim.fraction))
        .sum()
}

/// The state points the analysis fits: the distinct (φ, γ̇, N) of the
/// chains' runs (seeds are pooled into one averages row), or the rows of
/// the imported CSV.
#[must_use]
pub fn state_points(config: &Config) -> usize {
    if let Some(csv) = &config.source {
        return crate::store::csv::read_averages(csv).map_or(0, |rows| rows.len());
    }
    let mut points: Vec<(u64, u64, u64)> = config
        .chains
        .iter()
        .flat_map(|c| {
            c.runs
                .iter()
                .map(|r| (c.phi.to_bits(), r.gdot.to_bits(), c.n))
        })
        .collect();
    points.sort_unstable();
    points.dedup();
    points.len()
}

/// The analysis priced: a rate per kept sample for the averages and per
/// state point for the stages after them, so that its wall time grows
/// with the campaign and not with whatever ran last in a store.
#[derive(Debug, Clone, PartialEq)]
pub struct AnalysisCost {
    /// Expected wall seconds of the stages still to run.
    pub wall_s: f64,
    /// Kept samples the averages read (0 when they are stored).
    pub samples: f64,
    /// State points the later stages fit (0 when every one is stored).
    pub points: usize,
    /// In words: the rates and where they come from.
    pub basis: String,
}

/// What the analysis of `config` still costs on `cpus` CPUs: `averages`
/// (or the import) when `to_run` names it, the other stages when it names
/// any of them. The averages read serially; the fits run their windows in
/// parallel (perfect scaling assumed).
#[must_use]
pub fn analysis_cost(config: &Config, to_run: &[String], cpus: f64) -> AnalysisCost {
    let c = &config.cost;
    let source = [super::stages::averages::NAME, super::stages::import::NAME];
    let samples = if config.source.is_none() && to_run.iter().any(|s| s == source[0]) {
        kept_samples(config)
    } else {
        0.0
    };
    let points = if to_run.iter().any(|s| !source.contains(&s.as_str())) {
        state_points(config)
    } else {
        0
    };
    AnalysisCost {
        wall_s: samples / c.analysis_samples_per_core_second
            + points as f64 * c.analysis_core_seconds_per_point / cpus.max(1.0),
        samples,
        points,
        basis: format!(
            "[cost] of {}: {:.2e} kept samples/core-s for the averages, {} core-s per state point for the later stages (`jamming bench` measures the engine only)",
            config.path.display(),
            c.analysis_samples_per_core_second,
            c.analysis_core_seconds_per_point
        ),
    }
}

/// Expected wall seconds of the chains in `cost` run on this machine's
/// `cores`: the local runner gives each of up to `cores` chains at once
/// its share of the threads, so the campaign takes its core-seconds over
/// the cores, or its longest chain on its threads, whichever is longer.
#[must_use]
pub fn local_wall(cost: &BTreeMap<String, ChainCost>, cores: usize) -> f64 {
    let todo: Vec<&ChainCost> = cost.values().filter(|c| c.particle_steps > 0).collect();
    if todo.is_empty() {
        return 0.0;
    }
    let cores = cores.max(1);
    let per = (cores / todo.len().min(cores)).max(1) as f64;
    let core_s = |c: &ChainCost| c.particle_steps as f64 / c.price.rate;
    let total: f64 = todo.iter().map(|c| core_s(c)).sum();
    let longest = todo
        .iter()
        .map(|c| core_s(c) / speedup(per, c.price.share.unwrap_or(0.0)))
        .fold(0.0, f64::max);
    (total / cores as f64).max(longest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn amdahl_speedup() {
        // Exact in binary: 1/(0 + 1/4) and 1/(0.5 + 0.5/4) = 1/0.625.
        assert_eq!(speedup(4.0, 0.0).to_bits(), 4.0f64.to_bits());
        assert_eq!(speedup(4.0, 0.5).to_bits(), 1.6f64.to_bits());
        assert_eq!(speedup(16.0, 1.0).to_bits(), 1.0f64.to_bits());
    }

    fn chain(steps: u64, rate: f64) -> ChainCost {
        ChainCost {
            particle_steps: steps,
            price: Price {
                rate,
                share: None,
                measured_n: None,
            },
            ..ChainCost::default()
        }
    }

    #[test]
    fn local_wall_is_the_core_seconds_over_the_cores_or_the_longest_chain() {
        let m = |v: Vec<ChainCost>| {
            v.into_iter()
                .enumerate()
                .map(|(i, c)| (i.to_string(), c))
                .collect::<BTreeMap<_, _>>()
        };
        // Four chains of 100 core-s on 2 cores: 200 s (exact in binary).
        let four = m((0..4).map(|_| chain(100, 1.0)).collect());
        assert_eq!(local_wall(&four, 2).to_bits(), 200.0f64.to_bits());
        // One chain of 300 s and one of 10 s: the long one on its core.
        let two = m(vec![chain(300, 1.0), chain(10, 1.0)]);
        assert_eq!(local_wall(&two, 2).to_bits(), 300.0f64.to_bits());
        // One chain alone gets both cores (perfect scaling when no share).
        let one = m(vec![chain(300, 1.0), chain(0, 1.0)]);
        assert_eq!(local_wall(&one, 2).to_bits(), 150.0f64.to_bits());
        assert_eq!(local_wall(&m(vec![]), 2).to_bits(), 0.0f64.to_bits());
    }
}
