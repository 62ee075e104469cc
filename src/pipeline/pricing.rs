//! The one pricing model of a campaign: the engine's throughput from the
//! store's `bench.json` when `jamming bench` measured one (per chain the
//! rate and Amdahl's serial share at the nearest measured N), else `[cost]`
//! of the campaign file, always labelled with which it is; what each chain
//! still costs at that price; and the analysis' wall time from the run log.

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

/// The analysis' expected wall seconds: the last recorded `ran` of each of
/// `stages` in the store's log, summed; with how many of them had one.
#[must_use]
pub fn analysis_wall(store: &Store, stages: &[String]) -> (f64, usize) {
    let log = store.read_log().unwrap_or_default();
    let mut wall = 0.0;
    let mut known = 0;
    for st in stages {
        if let Some(e) = log
            .iter()
            .rev()
            .find(|e| e.event == "ran" && &e.stage == st)
        {
            wall += e.wall_s;
            known += 1;
        }
    }
    (wall, known)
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
}
