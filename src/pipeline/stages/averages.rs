//! `averages`: one row per state point (φ, γ̇, N): mean p and σ with
//! block-averaging errors, μ = σ/p with a block-jackknife error, the Bagnold
//! coefficients B = p/γ̇² and σ/γ̇². Several seeds at one state point are
//! combined with equal weights. A row whose series is too short for a
//! blocking plateau has `plateau = false` (its errors are lower bounds).

use std::collections::BTreeMap;

use crate::analysis::stats;
use crate::store::{Table, TableError};

/// Stage name; also the name of the table every analysis stage reads.
pub const NAME: &str = "averages";
/// Version.
pub const VERSION: &str = "1.0.0";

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
}

fn one(run: &TrimmedRun<'_>) -> Result<Row, TableError> {
    let p = run.table.f64("p")?;
    let s = run.table.f64("sigma")?;
    let bp = stats::blocking(p);
    let bs = stats::blocking(s);
    let block = 1usize << bp.level.max(bs.level);
    let (mu, mu_err) = stats::jackknife(s, p, block, |a, b| a / b);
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
        )
}
