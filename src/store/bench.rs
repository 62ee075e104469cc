//! `<store>/bench.json`: the engine throughput that `jamming bench`
//! measured on this machine, which cost estimates prefer over `[cost]` so a
//! campaign is priced with the hardware it will run on.

use std::fs;
use std::path::PathBuf;

use super::{Store, StoreError, atomic, io, unix_now};

/// `<store>/bench.json`: the engine throughput that `jamming bench` measured
/// on this machine, which `jamming run --dry-run` prefers over `[cost]` so
/// the cost of a campaign is priced with the hardware it will run on.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchRecord {
    /// One-thread particle-steps per CPU-second at `n`.
    pub particle_steps_per_core_second: f64,
    /// The largest N measured (the rate that best predicts large runs).
    pub n: u64,
    /// Packing fraction and shear rate of the measurement.
    pub phi: f64,
    /// Shear rate of the measurement.
    pub gdot: f64,
    /// Program version that measured it.
    pub program_version: String,
    /// Unix seconds.
    pub created_at: u64,
    /// Fraction of the 1-thread wall time at `n` spent in serial sections
    /// (Amdahl's s): a run on p threads is at most 1/(s + (1 − s)/p) times
    /// faster. Absent in records of engines that did not measure it.
    #[serde(default)]
    pub serial_share: Option<f64>,
    /// Every N measured, smallest first (the top-level fields repeat the
    /// largest). Empty in records written before `jamming bench` kept one
    /// rate per N: then the top-level fields are the only measurement.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rates: Vec<BenchRate>,
}

/// One N of a [`BenchRecord`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchRate {
    /// The system size.
    pub n: u64,
    /// One-thread particle-steps per CPU-second at `n`.
    pub particle_steps_per_core_second: f64,
    /// Serial share of the 1-thread wall time at `n` (see
    /// [`BenchRecord::serial_share`]).
    #[serde(default)]
    pub serial_share: Option<f64>,
}

impl BenchRecord {
    /// The measurements, one per N, smallest N first (a record of the old
    /// format: its one measurement).
    #[must_use]
    pub fn measured(&self) -> Vec<BenchRate> {
        if self.rates.is_empty() {
            vec![BenchRate {
                n: self.n,
                particle_steps_per_core_second: self.particle_steps_per_core_second,
                serial_share: self.serial_share,
            }]
        } else {
            let mut r = self.rates.clone();
            r.sort_by_key(|x| x.n);
            r
        }
    }

    /// The measurement at the measured N nearest to `n`, nearest by ratio
    /// (|ln(N/n)|: the cost per particle-step changes with the decade of N,
    /// not with its difference); a tie goes to the larger N.
    #[must_use]
    pub fn nearest(&self, n: u64) -> BenchRate {
        // max/min of the two: exact for powers of two, so ties are ties.
        let d = |m: u64| {
            let (a, b) = (m.max(1) as f64, n.max(1) as f64);
            a.max(b) / a.min(b)
        };
        let all = self.measured();
        let mut best = all[0].clone();
        for r in &all[1..] {
            if d(r.n) <= d(best.n) {
                best = r.clone();
            }
        }
        best
    }
}

impl Store {
    /// Where [`BenchRecord`] lives.
    #[must_use]
    pub fn bench_path(&self) -> PathBuf {
        self.root.join("bench.json")
    }

    /// Records a throughput measurement atomically, stamping version and time.
    pub fn write_bench(&self, rec: &BenchRecord) -> Result<(), StoreError> {
        let p = self.bench_path();
        let mut rec = rec.clone();
        rec.program_version = env!("CARGO_PKG_VERSION").to_string();
        rec.created_at = unix_now();
        let mut text = serde_json::to_string_pretty(&rec).map_err(|e| StoreError::Bench {
            path: p.clone(),
            reason: e.to_string(),
        })?;
        text.push('\n');
        atomic::write_atomic(&p, text.as_bytes()).map_err(io("cannot write", &p))
    }

    /// The recorded measurement; `None` when there is none. A file that does
    /// not parse, or whose rate is not a positive finite number, is an error
    /// so the caller can say why it fell back.
    pub fn read_bench(&self) -> Result<Option<BenchRecord>, StoreError> {
        let p = self.bench_path();
        let text = match fs::read_to_string(&p) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io("cannot read", &p)(e)),
        };
        let bad = |reason: String| StoreError::Bench {
            path: p.clone(),
            reason,
        };
        let rec: BenchRecord = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let r = rec.particle_steps_per_core_second;
        if !(r.is_finite() && r > 0.0) {
            return Err(bad(format!(
                "particle_steps_per_core_second = {r}: must be finite and > 0"
            )));
        }
        for (i, x) in rec.rates.iter().enumerate() {
            let r = x.particle_steps_per_core_second;
            if !(r.is_finite() && r > 0.0) {
                return Err(bad(format!(
                    "rates[{i}] (N = {}): particle_steps_per_core_second = {r}: must be finite and > 0",
                    x.n
                )));
            }
        }
        Ok(Some(rec))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_record_round_trips_and_bad_ones_are_refused() {
        let dir = std::env::temp_dir().join(format!("jamming-bench-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let store = Store::open(&dir);
        assert!(store.read_bench().expect("absent is fine").is_none());
        let rec = BenchRecord {
            particle_steps_per_core_second: 3.25e7,
            n: 4096,
            phi: 0.8434,
            gdot: 1e-4,
            program_version: String::new(),
            created_at: 0,
            serial_share: Some(0.03),
            rates: Vec::new(),
        };
        store.write_bench(&rec).expect("write");
        let back = store.read_bench().expect("read").expect("present");
        // JSON with float_roundtrip: the exact bits come back.
        assert_eq!(
            back.particle_steps_per_core_second.to_bits(),
            rec.particle_steps_per_core_second.to_bits()
        );
        assert_eq!(back.n, 4096);
        assert_eq!(back.serial_share, Some(0.03));
        assert_eq!(back.program_version, env!("CARGO_PKG_VERSION"));
        assert!(back.created_at > 0);
        // A record written before `serial_share` existed still parses.
        fs::write(
            store.bench_path(),
            r#"{"particle_steps_per_core_second": 1.0, "n": 1, "phi": 0.8, "gdot": 1e-4, "program_version": "x", "created_at": 1}"#,
        )
        .expect("write old");
        let old = store.read_bench().expect("old parses").expect("present");
        assert_eq!(old.serial_share, None);
        // The old format is its one measurement, whatever N is asked.
        assert_eq!(old.nearest(4096).n, 1);
        assert_eq!(old.measured().len(), 1);
        for bad in [
            "{",
            r#"{"particle_steps_per_core_second": -1.0, "n": 1, "phi": 0.8, "gdot": 1e-4, "program_version": "x", "created_at": 1}"#,
            r#"{"particle_steps_per_core_second": 1.0, "n": 1, "phi": 0.8, "gdot": 1e-4, "program_version": "x", "created_at": 1, "extra": 2}"#,
            r#"{"particle_steps_per_core_second": 1.0, "n": 1, "phi": 0.8, "gdot": 1e-4, "program_version": "x", "created_at": 1, "rates": [{"n": 1, "particle_steps_per_core_second": 0.0}]}"#,
        ] {
            fs::write(store.bench_path(), bad).expect("write bad");
            let e = store.read_bench().expect_err(bad);
            assert!(e.to_string().contains("bench.json"), "{e}");
        }
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn bench_rates_per_n_round_trip_and_the_nearest_n_is_by_ratio() {
        let dir = std::env::temp_dir().join(format!("jamming-bench-n-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let store = Store::open(&dir);
        let rate = |n: u64, r: f64| BenchRate {
            n,
            particle_steps_per_core_second: r,
            serial_share: Some(0.01),
        };
        let rec = BenchRecord {
            particle_steps_per_core_second: 1e6,
            n: 16384,
            phi: 0.8434,
            gdot: 1e-4,
            program_version: String::new(),
            created_at: 0,
            serial_share: Some(0.01),
            rates: vec![rate(16384, 1e6), rate(1024, 4e6)],
        };
        store.write_bench(&rec).expect("write");
        let back = store.read_bench().expect("read").expect("present");
        assert_eq!(back.rates, rec.rates);
        assert_eq!(
            back.measured().iter().map(|r| r.n).collect::<Vec<_>>(),
            [1024, 16384]
        );
        // 6000 is nearer 16384 by ratio (2.7x vs 5.9x) but nearer 1024 by
        // difference.
        assert_eq!(back.nearest(3000).n, 1024);
        assert_eq!(back.nearest(6000).n, 16384);
        // √(1024 · 16384) = 4096: a tie, which goes to the larger N.
        assert_eq!(back.nearest(4096).n, 16384);
        assert_eq!(back.nearest(1).n, 1024);
        let _ = fs::remove_dir_all(&dir);
    }
}
