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
/// 1.2.0: single-seed errors carry the campaign's measured scatter/blocking
/// ratio (`err_source`, `n_seeds`, the blocking errors alone); μ's error
/// too; B in units of m_s.
pub const VERSION: &str = "1.2.0";

/// Fewest multi-seed state points for the campaign's scatter/blocking ratio
/// to be applied to its single-seed points: with fewer, a median is one
/// or two noisy numbers.
pub const RATIO_MIN_POINTS: usize = 3;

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

/// One state point's seeds combined, before its errors are decided.
struct Point {
    n: u64,
    phi: f64,
    gdot: f64,
    seeds: usize,
    p: f64,
    s: f64,
    mu: f64,
    strain: f64,
    samples: u64,
    plateau: bool,
    drift: f64,
    /// Blocking (jackknife for μ) errors of the mean, seeds combined.
    p_blk: f64,
    s_blk: f64,
    mu_blk: f64,
    /// The seeds' scatter as an error of the mean (NaN below three seeds).
    p_sc: f64,
    s_sc: f64,
    mu_sc: f64,
}

impl Point {
    fn of(n: u64, phi: f64, gdot: f64, rows: &[Row]) -> Self {
        let k = rows.len() as f64;
        let m = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).sum::<f64>() / k;
        let e = |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| f(r).powi(2)).sum::<f64>().sqrt() / k;
        // Seeds are independent runs: their scatter measures the error of
        // the mean directly. From three seeds up (two degrees of freedom;
        // one would make max() a coin toss).
        let scatter = |f: &dyn Fn(&Row) -> f64, mean: f64| {
            if rows.len() < SCATTER_MIN_SEEDS {
                return f64::NAN;
            }
            let v = rows.iter().map(|r| (f(r) - mean).powi(2)).sum::<f64>() / (k - 1.0);
            (v / k).sqrt()
        };
        let (p, s, mu) = (m(&|r| r.p), m(&|r| r.s), m(&|r| r.mu));
        let drift = rows.iter().map(|r| r.drift).fold(0.0, |a: f64, d| {
            // NaN (too short to judge) propagates: such a point is not steady.
            if a.is_nan() || d.is_nan() {
                f64::NAN
            } else {
                a.max(d)
            }
        });
        Point {
            n,
            phi,
            gdot,
            seeds: rows.len(),
            p,
            s,
            mu,
            strain: m(&|r| r.strain),
            samples: rows.iter().map(|r| r.samples).sum(),
            plateau: rows.iter().all(|r| r.plateau),
            drift,
            p_blk: e(&|r| r.p_err),
            s_blk: e(&|r| r.s_err),
            mu_blk: e(&|r| r.mu_err),
            p_sc: scatter(&|r| r.p, p),
            s_sc: scatter(&|r| r.s, s),
            mu_sc: scatter(&|r| r.mu, mu),
        }
    }

    /// p, σ, μ errors and how they were obtained.
    fn errors(&self, r: &CampaignRatio) -> (f64, f64, f64, String) {
        let larger = |a: f64, b: f64| if a > b { a } else { b };
        if self.seeds >= SCATTER_MIN_SEEDS {
            (
                larger(self.p_sc, self.p_blk),
                larger(self.s_sc, self.s_blk),
                larger(self.mu_sc, self.mu_blk),
                "seed scatter".into(),
            )
        } else if let Some((rp, rs, rm)) = r.factors {
            (
                self.p_blk * rp,
                self.s_blk * rs,
                self.mu_blk * rm,
                format!("blocking x r (r = {rp:.2}, {rs:.2}, {rm:.2} for p, sigma, mu)"),
            )
        } else {
            (self.p_blk, self.s_blk, self.mu_blk, "blocking".into())
        }
    }
}

/// The campaign's median scatter/blocking ratios of p, σ, μ over its
/// multi-seed points, each at least 1 (errors are never shrunk); `None`
/// with fewer than [`RATIO_MIN_POINTS`] such points.
struct CampaignRatio {
    factors: Option<(f64, f64, f64)>,
    points: usize,
}

impl CampaignRatio {
    fn of(points: &[Point]) -> Self {
        let multi: Vec<&Point> = points
            .iter()
            .filter(|p| p.seeds >= SCATTER_MIN_SEEDS)
            .collect();
        let median = |f: &dyn Fn(&Point) -> f64| {
            let mut v: Vec<f64> = multi
                .iter()
                .map(|p| f(p))
                .filter(|x| x.is_finite())
                .collect();
            v.sort_by(f64::total_cmp);
            let m = v.len();
            if m == 0 {
                return f64::NAN;
            }
            let med = if m % 2 == 1 {
                v[m / 2]
            } else {
                0.5 * (v[m / 2 - 1] + v[m / 2])
            };
            med.max(1.0)
        };
        let factors = (multi.len() >= RATIO_MIN_POINTS).then(|| {
            (
                median(&|p| p.p_sc / p.p_blk),
                median(&|p| p.s_sc / p.s_blk),
                median(&|p| p.mu_sc / p.mu_blk),
            )
        });
        CampaignRatio {
            factors: factors.filter(|(a, b, c)| a.is_finite() && b.is_finite() && c.is_finite()),
            points: multi.len(),
        }
    }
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
    // First pass: each point's means, blocking errors and, from three seeds
    // up, the seeds' scatter (the error of the mean measured directly).
    let points: Vec<Point> = by_point
        .iter()
        .map(|(&(n, phi, gdot), rows)| {
            Point::of(n, f64::from_bits(phi), f64::from_bits(gdot), rows)
        })
        .collect();
    // The campaign's scatter/blocking ratio, from its multi-seed points: the
    // error a single-seed point's blocking misses, measured where it can be.
    let ratio = CampaignRatio::of(&points);
    let mut c: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    let (mut ns, mut samples, mut plateau) = (Vec::new(), Vec::new(), Vec::new());
    let (mut drift, mut steady) = (Vec::new(), Vec::new());
    let (mut seeds, mut source) = (Vec::new(), Vec::new());
    let mut scatter_ratio = Vec::new();
    let mut s_scatter_ratio = Vec::new();
    for pt in &points {
        let (p_err, s_err, mu_err, src) = pt.errors(&ratio);
        let g2 = pt.gdot * pt.gdot;
        for (name, v) in [
            ("phi", pt.phi),
            ("gdot", pt.gdot),
            ("p", pt.p),
            ("p_err", p_err),
            ("sigma", pt.s),
            ("sigma_err", s_err),
            ("mu", pt.mu),
            ("mu_err", mu_err),
            ("Bp", pt.p / g2),
            ("Bp_err", p_err / g2),
            ("Bs", pt.s / g2),
            ("Bs_err", s_err / g2),
            ("strain", pt.strain),
            ("p_blocking_err", pt.p_blk),
            ("sigma_blocking_err", pt.s_blk),
        ] {
            c.entry(name).or_default().push(v);
        }
        ns.push(pt.n);
        samples.push(pt.samples);
        plateau.push(pt.plateau);
        drift.push(pt.drift);
        steady.push(pt.drift <= stats::DRIFT_LIMIT);
        seeds.push(pt.seeds as u64);
        source.push(src);
        scatter_ratio.push(pt.p_sc / pt.p_blk);
        s_scatter_ratio.push(pt.s_sc / pt.s_blk);
    }
    let mut take = |k: &str| c.remove(k).unwrap_or_default();
    // B = p/γ̇²: stress (k_e/d_s²) times τ_e², which is m_s in 2D.
    const ST: &str = crate::store::units::STRESS.store;
    const B: &str = crate::store::units::BAGNOLD.store;
    Table::new(NAME)
        .with_f64("phi", "1", "packing fraction", take("phi"))?
        .with_f64("gdot", "1/tau_e", "shear strain rate", take("gdot"))?
        .with_u64("N", "", "number of particles", ns)?
        .with_f64("p", ST, "mean elastic pressure", take("p"))?
        .with_f64(
            "p_err",
            ST,
            "standard error of p (err_source says how: blocking, the seeds' scatter where larger, or blocking times the campaign's scatter ratio)",
            take("p_err"),
        )?
        .with_f64("sigma", ST, "mean elastic shear stress", take("sigma"))?
        .with_f64(
            "sigma_err",
            ST,
            "standard error of sigma (as p_err)",
            take("sigma_err"),
        )?
        .with_f64("mu", "1", "macroscopic friction sigma/p", take("mu"))?
        .with_f64(
            "mu_err",
            "1",
            "standard error of mu (block jackknife; as p_err)",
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
            "sigma_scatter_ratio",
            "1",
            "seeds' scatter / blocking error of sigma (NaN below 3 seeds)",
            s_scatter_ratio,
        )?
        .with_u64("n_seeds", "", "independent runs (seeds) averaged", seeds)?
        .with_f64(
            "p_blocking_err",
            ST,
            "blocking error of the mean of p alone",
            take("p_blocking_err"),
        )?
        .with_f64(
            "sigma_blocking_err",
            ST,
            "blocking error of the mean of sigma alone",
            take("sigma_blocking_err"),
        )?
        .with_str(
            "err_source",
            "",
            "how p_err, sigma_err, mu_err were obtained: `seed scatter` (>= 3 seeds, the larger of scatter and blocking), `blocking x r` (one seed: blocking times the campaign's median scatter/blocking ratio r, measured at its multi-seed points), `blocking` (neither)",
            source,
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
        .map(|t| {
            let f = |i: usize| {
                ratio
                    .factors
                    .map_or_else(|| "NaN".to_owned(), |r| format!("{}", [r.0, r.1, r.2][i]))
            };
            t.with_meta("scatter_ratio_p", f(0))
                .with_meta("scatter_ratio_sigma", f(1))
                .with_meta("scatter_ratio_mu", f(2))
                .with_meta("scatter_ratio_points", ratio.points.to_string())
        })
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
        assert_eq!(crate::store::units::mismatches(&t), Vec::<String>::new());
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

    /// Three multi-seed points measure the campaign's scatter/blocking
    /// ratio; a single-seed point's errors are its blocking errors times it.
    /// With two multi-seed points the ratio is not applied.
    #[test]
    fn a_single_seed_point_carries_the_campaigns_measured_ratio() {
        let shifted = |seed: u64, dp: f64| {
            let t = run_table(seed, 0.0);
            let p: Vec<f64> = t.f64("p").expect("p").iter().map(|v| v + dp).collect();
            Table::new("trim")
                .with_f64("strain", "1", "", t.f64("strain").expect("s").to_vec())
                .and_then(|x| x.with_f64("p", "", "", p))
                .and_then(|x| x.with_f64("sigma", "", "", t.f64("sigma").expect("σ").to_vec()))
                .expect("table")
        };
        let mut tables = Vec::new();
        for k in 0..3u64 {
            for (j, dp) in [0.0, 0.01, 0.02].into_iter().enumerate() {
                tables.push((0.80 + 0.01 * k as f64, shifted(10 * k + j as u64, dp)));
            }
        }
        let single = &run_table(99, 0.0);
        fn run(phi: f64, table: &Table) -> TrimmedRun<'_> {
            TrimmedRun {
                phi,
                gdot: 1e-4,
                n: 64,
                strain: 5.0,
                table,
            }
        }
        let mut runs: Vec<TrimmedRun<'_>> = tables.iter().map(|(phi, t)| run(*phi, t)).collect();
        runs.push(run(0.90, single));
        let t = averages(&runs).expect("averages");
        let phi = t.f64("phi").expect("phi");
        let last = phi
            .iter()
            .position(|&x| (x - 0.90).abs() < 1e-12)
            .expect("single");
        let ratio: f64 = t
            .meta("scatter_ratio_p")
            .expect("meta")
            .parse()
            .expect("number");
        // The three points' seeds differ by 0.01 on errors of ~7e-4: ratio ≫ 1.
        assert!(ratio > 3.0, "{ratio}");
        let blk = t.f64("p_blocking_err").expect("blk")[last];
        let err = t.f64("p_err").expect("p_err")[last];
        // Exact product, up to rounding.
        assert!(
            (err / (blk * ratio) - 1.0).abs() < 1e-12,
            "{err} vs {blk} x {ratio}"
        );
        assert!(t.str("err_source").expect("src")[last].starts_with("blocking x r"));
        assert_eq!(t.u64("n_seeds").expect("seeds")[last], 1);
        // Two multi-seed points are too few to measure a campaign ratio.
        let mut few: Vec<TrimmedRun<'_>> =
            tables[..6].iter().map(|(phi, t)| run(*phi, t)).collect();
        few.push(run(0.90, single));
        let t2 = averages(&few).expect("averages");
        let last2 = t2.n_rows() - 1;
        assert_eq!(t2.str("err_source").expect("src")[last2], "blocking");
        let e2 = t2.f64("p_err").expect("p_err")[last2];
        assert!((e2 - blk).abs() < 1e-15 * blk.max(1.0), "{e2} vs {blk}");
    }
}
