//! What the points say: the Δt = 0.1 bias per state point (and pooled
//! over φ), the finite-size effect against N = 512, and the
//! scatter/blocking ratios.

use std::collections::BTreeMap;

use crate::analysis::stats;

use super::{DT_PRODUCTION, DtLimit, MIN_SEEDS, N_MAIN, Point, dt_limit};

/// Relative difference a/b − 1 of two independent estimates and its error
/// (first order).
#[must_use]
pub fn rel_diff(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let r = a.0 / b.0;
    let err = r * ((a.1 / a.0).powi(2) + (b.1 / b.0).powi(2)).sqrt();
    (r - 1.0, err.abs())
}

/// Whether a bias matters for the laptop preset: larger than twice its own
/// error and larger than the relative error of one laptop run there.
#[must_use]
pub fn bias_matters(bias: f64, bias_err: f64, one_run_rel: f64) -> bool {
    bias.abs() > 2.0 * bias_err && bias.abs() > one_run_rel
}

/// One state point (N, φ, γ̇) and quantity: its Δt limit and bias.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasRow {
    pub n: u64,
    pub phi: f64,
    pub gdot: f64,
    pub q: usize,
    /// Seeds at each Δt fitted, Δt descending.
    pub seeds: Vec<(f64, usize)>,
    pub fit: Option<DtLimit>,
    /// Relative error of one Δt = 0.1 run (the laptop point's own error).
    pub one_run_rel: f64,
    /// Seed mean at Δt = 0.1 / the smallest Δt − 1, with its error: the
    /// model-free reading beside the fit.
    pub vs_smallest: (f64, f64),
}

/// State points with their Δt points, Δt descending.
pub(super) fn by_state(points: &[Point]) -> BTreeMap<(u64, u64, u64), Vec<&Point>> {
    let mut m: BTreeMap<(u64, u64, u64), Vec<&Point>> = BTreeMap::new();
    for p in points {
        m.entry((p.n, p.phi.to_bits(), p.gdot.to_bits()))
            .or_default()
            .push(p);
    }
    for v in m.values_mut() {
        v.sort_by(|a, b| b.dt.total_cmp(&a.dt));
    }
    m
}

/// The Δt bias of p, σ, μ at every state point with Δt = 0.1 and at least
/// one other Δt, each with [`MIN_SEEDS`] seeds or more.
#[must_use]
pub fn biases(points: &[Point]) -> Vec<BiasRow> {
    let mut out = Vec::new();
    for pts in by_state(points).into_values() {
        let usable: Vec<&Point> = pts
            .iter()
            .copied()
            .filter(|p| p.seeds.len() >= MIN_SEEDS)
            .collect();
        let Some(prod) = usable
            .iter()
            .find(|p| p.dt.to_bits() == DT_PRODUCTION.to_bits())
        else {
            continue;
        };
        if usable.len() < 2 {
            continue;
        }
        let smallest = usable[usable.len() - 1];
        for q in 0..3 {
            let xy: Vec<(f64, f64, f64)> = usable
                .iter()
                .map(|p| (p.dt, p.mean[q], p.fit_err(q)))
                .collect();
            out.push(BiasRow {
                n: prod.n,
                phi: prod.phi,
                gdot: prod.gdot,
                q,
                seeds: usable.iter().map(|p| (p.dt, p.seeds.len())).collect(),
                fit: dt_limit(&xy, DT_PRODUCTION),
                one_run_rel: prod.one_run_rel[q],
                vs_smallest: rel_diff(
                    (prod.mean[q], prod.fit_err(q)),
                    (smallest.mean[q], smallest.fit_err(q)),
                ),
            });
        }
    }
    out
}

/// N against [`N_MAIN`] at one (φ, γ̇, Δt) and quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct SizeRow {
    pub phi: f64,
    pub gdot: f64,
    pub dt: f64,
    pub n: u64,
    pub q: usize,
    pub seeds: (usize, usize),
    /// mean(N) / mean(512) − 1 and its error.
    pub diff: (f64, f64),
    pub one_run_rel: f64,
    /// How the larger N's error was obtained: `seed scatter` (the fit
    /// error of [`MIN_SEEDS`] seeds or more) or `blocking x r` (fewer
    /// seeds: their blocking error times the median scatter/blocking ratio
    /// of the N = 512 points, at least 1 — the averages stage's rule for a
    /// single-seed point).
    pub err_source: &'static str,
}

/// The median scatter/blocking ratio of quantity `q` over the N = 512
/// points with [`MIN_SEEDS`] seeds or more, at least 1 (1 without any).
fn main_ratio(points: &[Point], q: usize) -> f64 {
    let med = crate::analysis::stats::median(
        points
            .iter()
            .filter(|p| p.n == N_MAIN && p.seeds.len() >= MIN_SEEDS)
            .map(|p| p.ratio(q)),
    );
    // NaN (no such point) fails the comparison: 1.
    if med > 1.0 { med } else { 1.0 }
}

/// The finite-size effect: every N ≠ 512 point against N = 512 at the same
/// (φ, γ̇, Δt), the N = 512 side with [`MIN_SEEDS`] seeds or more. The
/// larger N costs four times as much per run, so it may have fewer seeds:
/// then its error is its blocking error scaled as the campaign scales a
/// single run's ([`SizeRow::err_source`]).
#[must_use]
pub fn sizes(points: &[Point]) -> Vec<SizeRow> {
    let key = |p: &Point| (p.phi.to_bits(), p.gdot.to_bits(), p.dt.to_bits());
    let main: BTreeMap<_, &Point> = points
        .iter()
        .filter(|p| p.n == N_MAIN && p.seeds.len() >= MIN_SEEDS)
        .map(|p| (key(p), p))
        .collect();
    let ratio = [0, 1, 2].map(|q| main_ratio(points, q));
    let mut out = Vec::new();
    for p in points
        .iter()
        .filter(|p| p.n != N_MAIN && !p.seeds.is_empty())
    {
        let Some(m) = main.get(&key(p)) else {
            continue;
        };
        let pooled = p.seeds.len() >= MIN_SEEDS;
        for (q, r) in ratio.iter().enumerate() {
            let err = if pooled {
                p.fit_err(q)
            } else {
                p.blocking[q] * r
            };
            out.push(SizeRow {
                phi: p.phi,
                gdot: p.gdot,
                dt: p.dt,
                n: p.n,
                q,
                seeds: (m.seeds.len(), p.seeds.len()),
                diff: rel_diff((p.mean[q], err), (m.mean[q], m.fit_err(q))),
                one_run_rel: m.one_run_rel[q],
                err_source: if pooled {
                    "seed scatter"
                } else {
                    "blocking x r"
                },
            });
        }
    }
    out
}

/// The Δt = 0.1 biases of one γ̇ and quantity pooled over φ: (γ̇, q,
/// weighted mean, its error, χ² about it, dof), γ̇ descending; only rates
/// with two or more fitted points.
#[must_use]
pub fn pooled_bias(rows: &[BiasRow]) -> Vec<(f64, usize, f64, f64, f64, usize)> {
    let mut rates: Vec<f64> = rows.iter().map(|r| r.gdot).collect();
    rates.sort_by(|a, b| b.total_cmp(a));
    rates.dedup_by(|a, b| a.to_bits() == b.to_bits());
    let mut out = Vec::new();
    for g in rates {
        for q in 0..3 {
            let v: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.gdot.to_bits() == g.to_bits() && r.q == q)
                .filter_map(|r| r.fit.map(|f| (f.bias, f.bias_err)))
                .filter(|(b, e)| b.is_finite() && e.is_finite() && *e > 0.0)
                .collect();
            if v.len() < 2 {
                continue;
            }
            let sw: f64 = v.iter().map(|(_, e)| e.powi(-2)).sum();
            let m = v.iter().map(|(b, e)| b * e.powi(-2)).sum::<f64>() / sw;
            let chi2 = v.iter().map(|(b, e)| ((b - m) / e).powi(2)).sum();
            out.push((g, q, m, sw.sqrt().recip(), chi2, v.len() - 1));
        }
    }
    out
}

/// Scatter/blocking ratios pooled over the points of one γ̇ (and over all
/// rates: `gdot` NaN), each point with [`MIN_SEEDS`] seeds or more.
#[derive(Debug, Clone, PartialEq)]
pub struct RatioRow {
    pub gdot: f64,
    pub points: usize,
    pub min_seeds: usize,
    pub mean: [f64; 3],
    /// √(mean of ratio²).
    pub rms: [f64; 3],
    pub max: [f64; 3],
}

/// The [`RatioRow`]s of `points`, γ̇ descending, then all rates.
#[must_use]
pub fn ratio_summary(points: &[Point]) -> Vec<RatioRow> {
    let usable: Vec<&Point> = points
        .iter()
        .filter(|p| p.seeds.len() >= MIN_SEEDS)
        .collect();
    let mut rates: Vec<f64> = usable.iter().map(|p| p.gdot).collect();
    rates.sort_by(|a, b| b.total_cmp(a));
    rates.dedup_by(|a, b| a.to_bits() == b.to_bits());
    let row = |gdot: f64, sel: Vec<&Point>| -> Option<RatioRow> {
        if sel.is_empty() {
            return None;
        }
        let mut r = RatioRow {
            gdot,
            points: sel.len(),
            min_seeds: sel.iter().map(|p| p.seeds.len()).min().unwrap_or(0),
            mean: [f64::NAN; 3],
            rms: [f64::NAN; 3],
            max: [f64::NAN; 3],
        };
        for q in 0..3 {
            let v: Vec<f64> = sel
                .iter()
                .map(|p| p.ratio(q))
                .filter(|x| x.is_finite())
                .collect();
            let sq: Vec<f64> = v.iter().map(|x| x * x).collect();
            r.mean[q] = stats::mean(&v);
            r.rms[q] = stats::mean(&sq).sqrt();
            r.max[q] = v.iter().copied().fold(f64::NAN, f64::max);
        }
        Some(r)
    };
    let mut out: Vec<RatioRow> = rates
        .iter()
        .filter_map(|&g| {
            row(
                g,
                usable
                    .iter()
                    .copied()
                    .filter(|p| p.gdot.to_bits() == g.to_bits())
                    .collect(),
            )
        })
        .collect();
    if rates.len() > 1
        && let Some(all) = row(f64::NAN, usable.clone())
    {
        out.push(all);
    }
    out
}
