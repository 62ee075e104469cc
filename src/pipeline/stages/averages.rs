//! `averages`: one row per state point (φ, γ̇, N): mean p and σ with
//! block-averaging errors, μ = σ/p with a block-jackknife error, the Bagnold
//! coefficients B = p/γ̇² and σ/γ̇². Several seeds at one state point are
//! combined with equal weights. A row whose series is too short for a
//! blocking plateau has `plateau = false` (its errors are lower bounds).
//! Each kept series also gets the drift test (`stats::drift`: halves and
//! trend in strain for p and σ, against the blocking error): `drift` is the
//! worst |statistic| over p, σ and seeds, `steady = false` when it exceeds
//! `stats::DRIFT_LIMIT` — the run had not reached steady state after the
//! trim, and its mean is not the steady value the analysis assumes.

use super::names;
use std::collections::BTreeMap;

use crate::analysis::stats;
use crate::store::{Table, TableError};

/// Stage name; also the name of the table every analysis stage reads.
pub const NAME: &str = names::AVERAGES;
/// Version.
/// 1.1.0: `drift` and `steady` columns; with ≥ 3 seeds the error is the
/// seeds' scatter where it exceeds blocking (`p_scatter_ratio`).
pub const VERSION: &str = "1.1.0";

/// Fewest seeds at a state point for their scatter to count as an error.
pub const SCATTER_MIN_SEEDS: usize = 3;

/// One trimmed run and where it sits.
pub struct TrimmedRun<'a> {
    /// φ.
    pub phi: f64,
    /// γ̇.
    pub gdot: f64,
    /// N.
    pub n: u64,
    /// Strain of the whole run.
    pub strain: f64,
    /// The `trim` table.
    pub table: &'a Table,
}

struct Row {
    p: f64,
    p_err: f64,
    s: f64,
    s_err: f64,
    mu: f64,
    mu_err: f64,
    strain: f64,
    samples: u64,
    plateau: bool,
    drift: f64,
}

fn one(run: &TrimmedRun<'_>) -> Result<Row, TableError> {
    let p = run.table.f64("p")?;
    let s = run.table.f64("sigma")?;
    let bp = stats::blocking(p);
    let bs = stats::blocking(s);
    let block = 1usize << bp.level.max(bs.level);
    let (mu, mu_err) = stats::jackknife(s, p, block, |a, b| a / b);
    let strain = run.table.f64("strain")?;
    let dp = stats::drift(p, strain).worst();
    let ds = stats::drift(s, strain).worst();
    // NaN (too short to judge) propagates: such a run is not steady.
    let drift = if dp.is_nan() || ds.is_nan() {
        f64::NAN
    } else {
        dp.max(ds)
    };
    Ok(Row {
        p: bp.mean,
        p_err: bp.err,
        s: bs.mean,
        s_err: bs.err,
        mu,
        mu_err,
        strain: run.strain,
        samples: p.len() as u64,
        plateau: bp.plateau && bs.plateau,
        drift,
    })
}

/// The averages table of a set of trimmed runs, sorted by (N, φ, γ̇).
pub fn averages(runs: &[TrimmedRun<'_>]) -> Result<Table, TableError> {
    let mut by_point: BTreeMap<(u64, u64, u64), Vec<Row>> = BTreeMap::new();
    let rows: Vec<Row> = runs.iter().map(one).collect::<Result<_, _>>()?;
    for (run, row) in runs.iter().zip(rows) {
        // Positive finite floats order like their bit patterns.
        by_point
            .entry((run.n, run.phi.to_bits(), run.gdot.to_bits()))
            .or_default()
            .push(row);
    }
    let mut c: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    let (mut ns, mut samples, mut plateau) = (Vec::new(), Vec::new(), Vec::new());
    let (mut drift, mut steady) = (Vec::new(), Vec::new());
    let mut scatter_ratio = Vec::new();
    for ((n, phi, gdot), rows) in &by_point {
        let (phi, gdot) = (f64::from_bits(*phi), f64::from_bits(*gdot));
        let k = rows.len() as f64;
        let m = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).sum::<f64>() / k;
        let e = |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| f(r).powi(2)).sum::<f64>().sqrt() / k;
        let (p, p_blk, s, s_blk) = (m(&|r| r.p), e(&|r| r.p_err), m(&|r| r.s), e(&|r| r.s_err));
        // Seeds are independent runs: their scatter measures the error of
        // the mean directly. Where it exceeds what blocking claims (a
        // blocking plateau not reached, correlations longer than the run),
        // the scatter is the error. From three seeds up (two degrees of
        // freedom; one would make max() a coin toss).
        let scatter = |f: &dyn Fn(&Row) -> f64, mean: f64| {
            if rows.len() < SCATTER_MIN_SEEDS {
                return f64::NAN;
            }
            let v = rows.iter().map(|r| (f(r) - mean).powi(2)).sum::<f64>() / (k - 1.0);
            (v / k).sqrt()
        };
        let (p_sc, s_sc) = (scatter(&|r| r.p, p), scatter(&|r| r.s, s));
        let p_err = if p_sc > p_blk { p_sc } else { p_blk };
        let s_err = if s_sc > s_blk { s_sc } else { s_blk };
        scatter_ratio.push(p_sc / p_blk);
        let g2 = gdot * gdot;
        for (name, v) in [
            ("phi", phi),
            ("gdot", gdot),
            ("p", p),
            ("p_err", p_err),
            ("sigma", s),
            ("sigma_err", s_err),
            ("mu", m(&|r| r.mu)),
            ("mu_err", e(&|r| r.mu_err)),
            ("Bp", p / g2),
            ("Bp_err", p_err / g2),
            ("Bs", s / g2),
            ("Bs_err", s_err / g2),
            ("strain", m(&|r| r.strain)),
        ] {
            c.entry(name).or_default().push(v);
        }
        ns.push(*n);
        samples.push(rows.iter().map(|r| r.samples).sum());
        plateau.push(rows.iter().all(|r| r.plateau));
        let worst = rows.iter().map(|r| r.drift).fold(0.0, |a: f64, d| {
            if a.is_nan() || d.is_nan() {
                f64::NAN
            } else {
                a.max(d)
            }
        });
        drift.push(worst);
        steady.push(worst <= stats::DRIFT_LIMIT);
    }
    let mut take = |k: &str| c.remove(k).unwrap_or_default();
    const ST: &str = "k_e/d_s^2";
    const B: &str = "m_s/d_s^2";
    Table::new(NAME)
        .with_f64("phi", "1", "packing fraction", take("phi"))?
        .with_f64("gdot", "1/tau_e", "shear strain rate", take("gdot"))?
        .with_u64("N", "", "number of particles", ns)?
        .with_f64("p", ST, "mean elastic pressure", take("p"))?
        .with_f64(
            "p_err",
            ST,
            "standard error of p (blocking, or the seeds' scatter where larger)",
            take("p_err"),
        )?
        .with_f64("sigma", ST, "mean elastic shear stress", take("sigma"))?
        .with_f64(
            "sigma_err",
            ST,
            "standard error of sigma (blocking)",
            take("sigma_err"),
        )?
        .with_f64("mu", "1", "macroscopic friction sigma/p", take("mu"))?
        .with_f64(
            "mu_err",
            "1",
            "standard error of mu (block jackknife)",
            take("mu_err"),
        )?
        .with_f64("Bp", B, "Bagnold coefficient p/gdot^2", take("Bp"))?
        .with_f64("Bp_err", B, "standard error of Bp", take("Bp_err"))?
        .with_f64("Bs", B, "Bagnold coefficient sigma/gdot^2", take("Bs"))?
        .with_f64("Bs_err", B, "standard error of Bs", take("Bs_err"))?
        .with_f64("strain", "1", "total strain of the run", take("strain"))?
        .with_u64("samples", "", "samples after the trim (all seeds)", samples)?
        .with_bool(
            "plateau",
            "",
            "blocking found an error plateau for p and sigma",
            plateau,
        )?
        .with_f64(
            "p_scatter_ratio",
            "1",
            "seeds' scatter / blocking error of p (NaN below 3 seeds; > 1: the scatter is p_err)",
            scatter_ratio,
        )?
        .with_f64(
            "drift",
            "1",
            "largest |drift|/error of the halves and trend tests (p, sigma, seeds)",
            drift,
        )?
        .with_bool(
            "steady",
            "",
            "drift within the limit: the kept series is in steady state",
            steady,
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A trim-like table: p and σ from a deterministic AR(1) around 1 and
    /// 0.1 (ρ = 0.9, 4096 samples), plus `excess`·e^{−strain/0.1} on p.
    fn run_table(seed: u64, excess: f64) -> Table {
        let n = 4096;
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        // xorshift64 uniforms → roughly normal by summing 12 of them.
        let mut normal = || {
            (0..12)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    (state >> 11) as f64 / (1u64 << 53) as f64
                })
                .sum::<f64>()
                - 6.0
        };
        let (mut a, mut b) = (0.0, 0.0);
        let (mut p, mut s, mut strain) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..n {
            a = 0.9 * a + 0.01 * normal();
            b = 0.9 * b + 0.001 * normal();
            let g = 0.2 + 1e-3 * i as f64;
            strain.push(g);
            p.push(1.0 + a + excess * (-(g - 0.2) / 0.1).exp());
            s.push(0.1 + b);
        }
        Table::new("trim")
            .with_f64("strain", "1", "", strain)
            .and_then(|t| t.with_f64("p", "", "", p))
            .and_then(|t| t.with_f64("sigma", "", "", s))
            .expect("table")
    }

    #[test]
    fn an_unfinished_transient_is_not_steady() {
        let steady = run_table(1, 0.0);
        // 0.5 above the mean at the start of the kept series: ~0.012 on
        // the first half's mean, about ten error bars (err ≈ 7e-4).
        let transient = run_table(2, 0.5);
        let runs = [
            TrimmedRun {
                phi: 0.80,
                gdot: 1e-4,
                n: 64,
                strain: 5.0,
                table: &steady,
            },
            TrimmedRun {
                phi: 0.81,
                gdot: 1e-4,
                n: 64,
                strain: 5.0,
                table: &transient,
            },
        ];
        let t = averages(&runs).expect("averages");
        let st = t.bool("steady").expect("steady");
        let d = t.f64("drift").expect("drift");
        assert_eq!(st, &[true, false], "drift {d:?}");
        assert!(d[0] <= stats::DRIFT_LIMIT && d[1] > stats::DRIFT_LIMIT);
    }

    /// Three seeds whose means differ by far more than their blocking
    /// errors (offsets 0, 0.1, 0.2 on p against errors ≈ 1e-3): p_err
    /// becomes the scatter's standard error, 0.1/√3; two seeds keep
    /// blocking.
    #[test]
    fn seed_scatter_beyond_blocking_becomes_the_error() {
        let shifted = |seed: u64, dp: f64| {
            let t = run_table(seed, 0.0);
            let p: Vec<f64> = t.f64("p").expect("p").iter().map(|v| v + dp).collect();
            Table::new("trim")
                .with_f64("strain", "1", "", t.f64("strain").expect("s").to_vec())
                .and_then(|x| x.with_f64("p", "", "", p))
                .and_then(|x| x.with_f64("sigma", "", "", t.f64("sigma").expect("σ").to_vec()))
                .expect("table")
        };
        let tables = [shifted(3, 0.0), shifted(4, 0.1), shifted(5, 0.2)];
        let runs: Vec<TrimmedRun<'_>> = tables
            .iter()
            .map(|t| TrimmedRun {
                phi: 0.80,
                gdot: 1e-4,
                n: 64,
                strain: 5.0,
                table: t,
            })
            .collect();
        let t = averages(&runs).expect("averages");
        let e = t.f64("p_err").expect("p_err")[0];
        // sd of (0, 0.1, 0.2) is 0.1 exactly; the AR(1) noise moves the
        // means by ~1e-3, i.e. ~1 % of the scatter.
        assert!((e - 0.1 / 3f64.sqrt()).abs() < 0.02 * e, "p_err {e}");
        assert!(t.f64("p_scatter_ratio").expect("ratio")[0] > 10.0);
        let two = averages(&runs[..2]).expect("averages");
        let e2 = two.f64("p_err").expect("p_err")[0];
        assert!(e2 < 0.01, "two seeds keep the blocking error: {e2}");
        assert!(two.f64("p_scatter_ratio").expect("ratio")[0].is_nan());
    }
}
