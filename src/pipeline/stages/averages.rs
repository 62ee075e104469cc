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

use std::collections::BTreeMap;

use crate::analysis::stats;
use crate::store::{Table, TableError};

/// Stage name; also the name of the table every analysis stage reads.
pub const NAME: &str = "averages";
/// Version.
/// 1.1.0: `drift` and `steady` columns.
pub const VERSION: &str = "1.1.0";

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
    for ((n, phi, gdot), rows) in &by_point {
        let (phi, gdot) = (f64::from_bits(*phi), f64::from_bits(*gdot));
        let k = rows.len() as f64;
        let m = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).sum::<f64>() / k;
        let e = |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| f(r).powi(2)).sum::<f64>().sqrt() / k;
        let (p, p_err, s, s_err) = (m(&|r| r.p), e(&|r| r.p_err), m(&|r| r.s), e(&|r| r.s_err));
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
        .with_f64("p_err", ST, "standard error of p (blocking)", take("p_err"))?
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
}
