//! Physics controls in the laptop campaign's own conditions: the Δt = 0.1
//! bias and the N = 512 finite-size effect of p, σ and μ = σ/p at the
//! state points the fits use, from chained steady runs with many seeds.
//!
//! The runs are an ordinary campaign (`reports/validation/controls/
//! controls.toml`, one preset per Δt and ladder); this module reads what
//! the store holds of it through the planner, so a run counts only once
//! its trimmed series is stored and verified, and a run shared by two
//! presets (the same key) counts once.
//!
//! Per state point (N, φ, γ̇) and Δt the seeds are independent chains:
//! their scatter is the error of the mean (the fits take the blocking
//! error where it is larger, see [`Point::fit_err`]), and its ratio to the
//! mean blocking error says whether one run's blocking error (all the
//! laptop campaign has) covers the run-to-run scatter. The Δt → 0 limit is a
//! weighted straight line in Δt (the leading error of the integrator is
//! first order), with a curvature term where the line's χ² is improbable
//! and a fourth Δt allows it. μ's error comes from the per-seed μ, so the
//! p–σ correlation is in it; the per-seed correlations are tabled too.
//!
//! Reading the store is [`collect`]; everything after it is pure.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use crate::analysis::finite_size::chi2_quantile_95;
use crate::analysis::fit::lm::{LmSettings, weighted_lm};
use crate::analysis::fit::small::weighted_line;
use crate::analysis::stats;
use crate::pipeline::config::Config;
use crate::pipeline::stages::names;
use crate::pipeline::{Options, PipelineError, Runner, Silent, Status};
use crate::report::plot::{Axis, Dash, Figure, LegendAt, Line, Panel, Pt, Series};
use crate::report::style;
use crate::store::{Store, Table, TableError};

use super::{DtLine, RunMeans, Series2, combine};

/// p, σ, μ: the order of every per-quantity array here.
pub const QUANT: [&str; 3] = ["p", "sigma", "mu"];

/// Fewest seeds whose scatter is taken as the error of their mean (two
/// degrees of freedom; with two seeds the scatter is a coin toss).
pub const MIN_SEEDS: usize = 3;

/// The production time step whose bias is measured.
pub const DT_PRODUCTION: f64 = 0.1;

/// The laptop campaign's main size, compared with larger N.
pub const N_MAIN: u64 = 512;

/// One stored, trimmed run of the controls campaign.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    pub n: u64,
    pub phi: f64,
    pub gdot: f64,
    pub dt: f64,
    pub seed: u64,
    /// Means and blocking errors of the kept series.
    pub means: RunMeans,
    /// The kept series passes the drift test (`stats::drift`).
    pub steady: bool,
}

/// What the store holds of the campaign.
#[derive(Debug, Clone, Default)]
pub struct Collected {
    /// Every stored run once, in (N, φ, γ̇, Δt, seed) order.
    pub runs: Vec<Run>,
    /// Particle-steps of the stored simulate runs (each key once).
    pub particle_steps_done: u64,
    /// Particle-steps of the planned runs not stored yet.
    pub particle_steps_missing: u64,
    /// Planned runs not stored yet.
    pub runs_missing: usize,
}

/// Means, blocking errors and steadiness of one trimmed series (`p`,
/// `sigma`, `strain` columns), as the averages stage computes them.
///
/// # Errors
/// A missing column.
pub fn run_means(t: &Table) -> Result<(RunMeans, bool), TableError> {
    let p = t.f64("p")?;
    let s = t.f64("sigma")?;
    let strain = t.f64("strain")?;
    let means = Series2 {
        p: p.to_vec(),
        sigma: s.to_vec(),
    }
    .means();
    let dp = stats::drift(p, strain).worst();
    let ds = stats::drift(s, strain).worst();
    // NaN (too short to judge) is not steady.
    let steady = dp <= stats::DRIFT_LIMIT && ds <= stats::DRIFT_LIMIT;
    Ok((means, steady))
}

/// Reads every stored run of `configs` (the presets of one campaign file)
/// from `store`, through each preset's plan: a run is read when its trim
/// is stored (cached, or stale by code: the engine is unchanged by what
/// marks it stale), and skipped, counted as missing, otherwise.
///
/// # Errors
/// The store or a stored table failed to read.
pub fn collect(store: &Store, configs: &[Config]) -> Result<Collected, PipelineError> {
    let mut out = Collected::default();
    let mut seen_sim = BTreeSet::new();
    let mut seen_trim = BTreeSet::new();
    let mut missing = BTreeSet::new();
    let mut runs: BTreeMap<(u64, u64, u64, u64, u64), Run> = BTreeMap::new();
    let stored = |s: Status| matches!(s, Status::Cached | Status::Stale);
    for config in configs {
        let opts = Options {
            threads: 1,
            reports: std::path::PathBuf::new(),
        };
        let plan = Runner::new(store, config, opts, &Silent).plan()?;
        // The plan lists each chain's runs in order, simulate then trim.
        let mut items = plan
            .items
            .iter()
            .filter(|i| i.stage == names::SIMULATE || i.stage == names::TRIM);
        for ch in &config.chains {
            for run in &ch.runs {
                let (Some(sim), Some(trim)) = (items.next(), items.next()) else {
                    return Err(PipelineError::UnknownUnit(format!(
                        "{}: the plan has fewer runs than the chain",
                        ch.id()
                    )));
                };
                let id = (
                    ch.n,
                    ch.phi.to_bits(),
                    run.gdot.to_bits(),
                    config.model.dt.to_bits(),
                    ch.seed,
                );
                if !(stored(sim.status) && stored(trim.status)) {
                    if missing.insert(id) {
                        out.particle_steps_missing += sim.particle_steps;
                    }
                    continue;
                }
                let (Some(sk), Some(tk)) = (&sim.key, &trim.key) else {
                    continue;
                };
                if seen_sim.insert(sk.clone()) {
                    out.particle_steps_done += sim.particle_steps;
                }
                if !seen_trim.insert(tk.clone()) {
                    continue;
                }
                let table = store.read_primary(names::TRIM, tk)?;
                let (means, steady) = run_means(&table).map_err(|source| PipelineError::Table {
                    label: trim.label.clone(),
                    source,
                })?;
                runs.insert(
                    id,
                    Run {
                        n: ch.n,
                        phi: ch.phi,
                        gdot: run.gdot,
                        dt: config.model.dt,
                        seed: ch.seed,
                        means,
                        steady,
                    },
                );
            }
        }
    }
    // A run listed as missing by one preset and stored by another (a chain
    // still running under a longer ladder) is stored.
    let stored_ids: BTreeSet<_> = runs.keys().copied().collect();
    out.runs_missing = missing.difference(&stored_ids).count();
    out.runs = runs.into_values().collect();
    Ok(out)
}

/// The seeds of one state point (N, φ, γ̇) at one Δt.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    pub n: u64,
    pub phi: f64,
    pub gdot: f64,
    pub dt: f64,
    pub seeds: Vec<u64>,
    /// Seed means of p, σ, μ (μ: the mean of each seed's σ/p).
    pub mean: [f64; 3],
    /// Standard error of each mean from the scatter over seeds (NaN below
    /// [`MIN_SEEDS`]).
    pub err: [f64; 3],
    /// The seeds' blocking errors combined as for independent runs,
    /// √Σe²/k: what the error of the mean would be if blocking were right.
    pub blocking: [f64; 3],
    /// Relative error of one run (mean of blocking error / value over the
    /// seeds): the error a one-seed campaign point carries.
    pub one_run_rel: [f64; 3],
    /// Per-seed correlations of (p, σ), (p, μ), (σ, μ) (NaN below 3 seeds).
    pub corr: [f64; 3],
    /// Seeds whose kept series passes the drift test.
    pub steady: usize,
}

impl Point {
    /// Scatter / blocking error of quantity `q`: > 1 where one run's
    /// blocking error understates the run-to-run scatter.
    #[must_use]
    pub fn ratio(&self, q: usize) -> f64 {
        self.err[q] / self.blocking[q]
    }

    /// The error the fits use: the seeds' scatter, or the blocking error
    /// where that is larger. Three to eight seeds can scatter less than
    /// they should by chance (the scatter of 3 seeds is uncertain by 50 %),
    /// and an error that small would make a chance agreement look like a
    /// precise one; the averages stage combines seeds by the same rule.
    /// NaN below [`MIN_SEEDS`].
    #[must_use]
    pub fn fit_err(&self, q: usize) -> f64 {
        if self.err[q].is_nan() {
            f64::NAN
        } else {
            self.err[q].max(self.blocking[q])
        }
    }
}

/// Pearson correlation of two equally long samples; NaN below 3 values or
/// where one does not vary.
#[must_use]
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let k = a.len();
    if k < 3 || b.len() != k {
        return f64::NAN;
    }
    let (ma, mb) = (stats::mean(a), stats::mean(b));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    let d = (saa * sbb).sqrt();
    if d > 0.0 { sab / d } else { f64::NAN }
}

/// Groups runs by (N, φ, γ̇, Δt) and combines their seeds.
#[must_use]
pub fn points(runs: &[Run]) -> Vec<Point> {
    let mut by: BTreeMap<(u64, u64, u64, u64), Vec<&Run>> = BTreeMap::new();
    for r in runs {
        by.entry((r.n, r.phi.to_bits(), r.gdot.to_bits(), r.dt.to_bits()))
            .or_default()
            .push(r);
    }
    by.into_values()
        .map(|rs| {
            let means: Vec<RunMeans> = rs.iter().map(|r| r.means).collect();
            let row = combine(&means);
            let k = means.len();
            let vals = |f: fn(&RunMeans) -> f64| means.iter().map(f).collect::<Vec<f64>>();
            let (p, s, mu) = (vals(|m| m.p), vals(|m| m.sigma), vals(|m| m.mu));
            let rel = |v: fn(&RunMeans) -> f64, e: fn(&RunMeans) -> f64| {
                means.iter().map(|m| e(m) / v(m).abs()).sum::<f64>() / k as f64
            };
            let mut err = row.scatter;
            if k < MIN_SEEDS {
                err = [f64::NAN; 3];
            }
            Point {
                n: rs[0].n,
                phi: rs[0].phi,
                gdot: rs[0].gdot,
                dt: rs[0].dt,
                seeds: rs.iter().map(|r| r.seed).collect(),
                mean: row.mean,
                err,
                blocking: row.blocking,
                one_run_rel: [
                    rel(|m| m.p, |m| m.p_blk),
                    rel(|m| m.sigma, |m| m.sigma_blk),
                    rel(|m| m.mu, |m| m.mu_blk),
                ],
                corr: [pearson(&p, &s), pearson(&p, &mu), pearson(&s, &mu)],
                steady: rs.iter().filter(|r| r.steady).count(),
            }
        })
        .collect()
}

/// Which Δt model gave a limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DtModel {
    /// y = a + bΔt.
    Line,
    /// y = a + bΔt + cΔt², where the line's χ² was improbable.
    Curved,
    /// The line's χ² was improbable and too few Δt for a curvature term:
    /// the line's numbers, not to be trusted.
    LineRejected,
}

impl DtModel {
    /// Name in tables.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            DtModel::Line => "line",
            DtModel::Curved => "curved",
            DtModel::LineRejected => "line_rejected",
        }
    }
}

/// The Δt → 0 limit of one quantity at one state point and the relative
/// bias of Δt = `at` against it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DtLimit {
    pub model: DtModel,
    /// Δt values fitted.
    pub n_dt: usize,
    /// The straight line's χ² and degrees of freedom (the test that chose
    /// the model).
    pub line_chi2: f64,
    pub line_dof: usize,
    /// √(χ²/dof) of the model used where it exceeds 1 (the errors below
    /// are scaled by it), else 1.
    pub scale: f64,
    pub limit: f64,
    pub limit_err: f64,
    /// (y(at) − limit)/limit from the model, and its error (delta method
    /// with the fit's covariance).
    pub bias: f64,
    pub bias_err: f64,
    /// The model's coefficients (a, b, c) of a + bΔt + cΔt² (c = 0 for a
    /// line), for drawing it.
    pub coef: [f64; 3],
}

impl DtLimit {
    /// The model at `dt`.
    #[must_use]
    pub fn at(&self, dt: f64) -> f64 {
        let [a, b, c] = self.coef;
        a + b * dt + c * dt * dt
    }
}

/// The fit of [`dt_limit`] through (Δt, y, error) points: a weighted line,
/// replaced by a line with a curvature term where the line's χ² exceeds
/// its 95 % quantile and there are four or more Δt (a curvature fit of
/// three points has no χ² left to judge it by). Errors are scaled by
/// √(χ²/dof) where that exceeds 1. `None` with fewer than two points or a
/// degenerate design.
#[must_use]
pub fn dt_limit(points: &[(f64, f64, f64)], at: f64) -> Option<DtLimit> {
    let ok: Vec<(f64, f64, f64)> = points
        .iter()
        .copied()
        .filter(|p| p.1.is_finite() && p.2.is_finite() && p.2 > 0.0)
        .collect();
    if ok.len() < 2 {
        return None;
    }
    let x: Vec<f64> = ok.iter().map(|p| p.0).collect();
    let y: Vec<f64> = ok.iter().map(|p| p.1).collect();
    let e: Vec<f64> = ok.iter().map(|p| p.2).collect();
    let w: Vec<f64> = e.iter().map(|v| 1.0 / (v * v)).collect();
    let l = weighted_line(&x, &y, &w)?;
    let dof = ok.len() - 2;
    let rejected = dof > 0 && l.chi2 > chi2_quantile_95(dof);
    if rejected && ok.len() >= 4 {
        let model = |i: usize, th: &[f64], g: &mut [f64]| {
            let xi = x[i];
            g[0] = 1.0;
            g[1] = xi;
            g[2] = xi * xi;
            th[0] + th[1] * xi + th[2] * xi * xi
        };
        let fit = weighted_lm(
            &model,
            &y,
            &e,
            &[l.b0, l.b1, 0.0],
            &[true; 3],
            &LmSettings::default(),
        );
        if let (true, Ok(s)) = (fit.converged(), &fit.outcome) {
            let scale = s.chi2_dof.sqrt().max(1.0);
            let (a, b, c) = (s.params[0], s.params[1], s.params[2]);
            let bias = (b * at + c * at * at) / a;
            // ∂bias/∂(a, b, c).
            let grad = [-bias / a, at / a, at * at / a];
            let (_, bias_err) = s.propagate(bias, &grad);
            return Some(DtLimit {
                model: DtModel::Curved,
                n_dt: ok.len(),
                line_chi2: l.chi2,
                line_dof: dof,
                scale,
                limit: a,
                limit_err: s.errors[0] * scale,
                bias,
                bias_err: bias_err * scale,
                coef: [a, b, c],
            });
        }
    }
    let scale = if dof > 0 {
        (l.chi2 / dof as f64).sqrt().max(1.0)
    } else {
        1.0
    };
    let line = DtLine {
        a: l.b0,
        a_err: l.var_b0.sqrt() * scale,
        b: l.b1,
        b_err: l.var_b1.sqrt() * scale,
        cov_ab: l.cov * scale * scale,
    };
    let (bias, bias_err) = line.bias(at);
    Some(DtLimit {
        model: if rejected {
            DtModel::LineRejected
        } else {
            DtModel::Line
        },
        n_dt: ok.len(),
        line_chi2: l.chi2,
        line_dof: dof,
        scale,
        limit: line.a,
        limit_err: line.a_err,
        bias,
        bias_err,
        coef: [line.a, line.b, 0.0],
    })
}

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
fn by_state(points: &[Point]) -> BTreeMap<(u64, u64, u64), Vec<&Point>> {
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

const ST: &str = "k_e/d_s^2";

fn unit_of(q: usize) -> &'static str {
    if q == 2 { "1" } else { ST }
}

/// The per-(N, φ, γ̇, Δt) table: seed means, errors from the scatter,
/// blocking errors, their ratio, and the per-seed correlations.
///
/// # Errors
/// Column lengths (a bug).
pub fn points_table(points: &[Point]) -> Result<Table, TableError> {
    let col = |f: &dyn Fn(&Point) -> f64| points.iter().map(f).collect::<Vec<f64>>();
    let mut t = Table::new("controls")
        .with_u64(
            "N",
            "",
            "number of particles",
            points.iter().map(|p| p.n).collect(),
        )?
        .with_f64("phi", "1", "packing fraction", col(&|p| p.phi))?
        .with_f64("gdot", "1/tau_e", "shear strain rate", col(&|p| p.gdot))?
        .with_f64("dt", "tau_e", "time step", col(&|p| p.dt))?
        .with_u64(
            "seeds",
            "",
            "independent chains (random starts)",
            points.iter().map(|p| p.seeds.len() as u64).collect(),
        )?
        .with_u64(
            "steady",
            "",
            "seeds whose kept series passes the drift test",
            points.iter().map(|p| p.steady as u64).collect(),
        )?;
    for (q, name) in QUANT.iter().enumerate() {
        t = t
            .with_f64(name, unit_of(q), "mean over seeds", col(&|p| p.mean[q]))?
            .with_f64(
                &format!("{name}_err"),
                unit_of(q),
                "standard error of the mean from the seeds' scatter (NaN below 3 seeds)",
                col(&|p| p.err[q]),
            )?
            .with_f64(
                &format!("{name}_blocking"),
                unit_of(q),
                "the seeds' blocking errors combined, sqrt(sum e^2)/k",
                col(&|p| p.blocking[q]),
            )?
            .with_f64(
                &format!("{name}_fit_err"),
                unit_of(q),
                "error used in the fits: max(scatter, blocking)",
                col(&|p| p.fit_err(q)),
            )?
            .with_f64(
                &format!("{name}_ratio"),
                "1",
                "scatter / blocking error (> 1: one run's blocking error understates the scatter)",
                col(&|p| p.ratio(q)),
            )?
            .with_f64(
                &format!("{name}_one_run_rel"),
                "1",
                "relative blocking error of one run (a one-seed campaign point)",
                col(&|p| p.one_run_rel[q]),
            )?;
    }
    for (i, name) in ["corr_p_sigma", "corr_p_mu", "corr_sigma_mu"]
        .iter()
        .enumerate()
    {
        t = t.with_f64(
            name,
            "1",
            "correlation of the per-seed means (NaN below 3 seeds)",
            col(&|p| p.corr[i]),
        )?;
    }
    Ok(t)
}

/// The Δt bias table, one row per (N, φ, γ̇, quantity).
///
/// # Errors
/// Column lengths (a bug).
pub fn bias_table(rows: &[BiasRow]) -> Result<Table, TableError> {
    let col = |f: &dyn Fn(&BiasRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let fit = |f: &dyn Fn(&DtLimit) -> f64| {
        rows.iter()
            .map(|r| r.fit.as_ref().map_or(f64::NAN, f))
            .collect::<Vec<f64>>()
    };
    Table::new("controls_dt_bias")
        .with_u64("N", "", "number of particles", rows.iter().map(|r| r.n).collect())?
        .with_f64("phi", "1", "packing fraction", col(&|r| r.phi))?
        .with_f64("gdot", "1/tau_e", "shear strain rate", col(&|r| r.gdot))?
        .with_str(
            "quantity",
            "",
            "p, sigma or mu",
            rows.iter().map(|r| QUANT[r.q].to_string()).collect(),
        )?
        .with_str(
            "seeds_per_dt",
            "",
            "dt:seeds of the points fitted",
            rows.iter()
                .map(|r| {
                    r.seeds
                        .iter()
                        .map(|(dt, k)| format!("{dt}:{k}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                })
                .collect(),
        )?
        .with_str(
            "model",
            "",
            "line; curved (line's chi2 beyond its 95 % quantile); line_rejected (too few dt for curvature)",
            rows.iter()
                .map(|r| r.fit.map_or("none", |f| f.model.name()).to_string())
                .collect(),
        )?
        .with_f64("line_chi2", "1", "the straight line's chi2", fit(&|f| f.line_chi2))?
        .with_f64(
            "line_dof",
            "1",
            "its degrees of freedom",
            fit(&|f| f.line_dof as f64),
        )?
        .with_f64(
            "err_scale",
            "1",
            "sqrt(chi2/dof) of the model used where > 1 (errors scaled by it)",
            fit(&|f| f.scale),
        )?
        .with_f64("limit", "", "dt -> 0 limit", fit(&|f| f.limit))?
        .with_f64("limit_err", "", "its error", fit(&|f| f.limit_err))?
        .with_f64(
            "bias_dt01",
            "1",
            "model at dt = 0.1 / limit - 1",
            fit(&|f| f.bias),
        )?
        .with_f64(
            "bias_dt01_err",
            "1",
            "its error (delta method with the fit's covariance)",
            fit(&|f| f.bias_err),
        )?
        .with_f64(
            "dt01_vs_smallest",
            "1",
            "seed mean at dt = 0.1 / at the smallest dt - 1",
            col(&|r| r.vs_smallest.0),
        )?
        .with_f64(
            "dt01_vs_smallest_err",
            "1",
            "its error",
            col(&|r| r.vs_smallest.1),
        )?
        .with_f64(
            "one_run_rel",
            "1",
            "relative error of one dt = 0.1 run (the laptop point's own)",
            col(&|r| r.one_run_rel),
        )?
        .with_bool(
            "matters",
            "",
            "|bias| > 2 bias_err and > one_run_rel",
            rows.iter()
                .map(|r| {
                    r.fit
                        .is_some_and(|f| bias_matters(f.bias, f.bias_err, r.one_run_rel))
                })
                .collect(),
        )
}

/// The finite-size table, one row per (φ, γ̇, Δt, N, quantity).
///
/// # Errors
/// Column lengths (a bug).
pub fn size_table(rows: &[SizeRow]) -> Result<Table, TableError> {
    let col = |f: &dyn Fn(&SizeRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    Table::new("controls_size")
        .with_f64("phi", "1", "packing fraction", col(&|r| r.phi))?
        .with_f64("gdot", "1/tau_e", "shear strain rate", col(&|r| r.gdot))?
        .with_f64("dt", "tau_e", "time step", col(&|r| r.dt))?
        .with_u64(
            "N",
            "",
            "the larger size",
            rows.iter().map(|r| r.n).collect(),
        )?
        .with_str(
            "quantity",
            "",
            "p, sigma or mu",
            rows.iter().map(|r| QUANT[r.q].to_string()).collect(),
        )?
        .with_str(
            "seeds",
            "",
            "seeds at N = 512 / at N",
            rows.iter()
                .map(|r| format!("{}/{}", r.seeds.0, r.seeds.1))
                .collect(),
        )?
        .with_str(
            "err_source",
            "",
            "the larger N's error: seed scatter (3 seeds or more) or blocking x r (the N = 512 points' median scatter/blocking ratio, at least 1)",
            rows.iter().map(|r| r.err_source.to_string()).collect(),
        )?
        .with_f64(
            "diff",
            "1",
            "mean at N / mean at N = 512 - 1",
            col(&|r| r.diff.0),
        )?
        .with_f64("diff_err", "1", "its error", col(&|r| r.diff.1))?
        .with_f64(
            "one_run_rel",
            "1",
            "relative error of one N = 512 run",
            col(&|r| r.one_run_rel),
        )?
        .with_bool(
            "matters",
            "",
            "|diff| > 2 diff_err and > one_run_rel",
            rows.iter()
                .map(|r| bias_matters(r.diff.0, r.diff.1, r.one_run_rel))
                .collect(),
        )
}

fn pct((v, e): (f64, f64)) -> String {
    if v.is_finite() && e.is_finite() {
        format!("{:+.1} ± {:.1} %", 100.0 * v, 100.0 * e)
    } else if v.is_finite() {
        format!("{:+.1} % (no error)", 100.0 * v)
    } else {
        "—".to_owned()
    }
}

fn state(n: u64, phi: f64, gdot: f64) -> String {
    format!("N = {n}, φ = {phi}, γ̇ = {gdot:e}")
}

/// The reading in words: per state point the Δt = 0.1 bias of p, σ, μ with
/// errors and which of them matter for the laptop preset; the finite-size
/// effect likewise; the scatter/blocking ratios.
#[must_use]
pub fn reading(points: &[Point], bias: &[BiasRow], size: &[SizeRow]) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "### Δt = 0.1 against Δt → 0\n");
    if bias.is_empty() {
        let _ = writeln!(
            t,
            "No state point has Δt = 0.1 and a smaller Δt with {MIN_SEEDS} seeds or more yet.\n"
        );
    }
    let mut matters = Vec::new();
    for chunk in bias.chunks(3) {
        let r0 = &chunk[0];
        let parts: Vec<String> = chunk
            .iter()
            .map(|r| {
                let Some(f) = r.fit else {
                    return format!("{} —", QUANT[r.q]);
                };
                let mark = match f.model {
                    DtModel::Line => String::new(),
                    DtModel::Curved => " (curved fit)".into(),
                    DtModel::LineRejected => format!(
                        " (line rejected, χ² = {:.1} on {} dof; no fourth Δt for a curvature term)",
                        f.line_chi2, f.line_dof
                    ),
                };
                if bias_matters(f.bias, f.bias_err, r.one_run_rel) {
                    matters.push(format!(
                        "{} at {}: {} (one run's error {:.1} %)",
                        QUANT[r.q],
                        state(r.n, r.phi, r.gdot),
                        pct((f.bias, f.bias_err)),
                        100.0 * r.one_run_rel
                    ));
                }
                format!("{} {}{mark}", QUANT[r.q], pct((f.bias, f.bias_err)))
            })
            .collect();
        let seeds: Vec<String> = r0
            .seeds
            .iter()
            .map(|(dt, k)| format!("{k} at Δt = {dt}"))
            .collect();
        let _ = writeln!(
            t,
            "- {}: {} (seeds: {})",
            state(r0.n, r0.phi, r0.gdot),
            parts.join(", "),
            seeds.join(", ")
        );
    }
    if !bias.is_empty() {
        let _ = writeln!(t);
        if matters.is_empty() {
            let _ = writeln!(
                t,
                "No Δt = 0.1 bias exceeds both twice its error and the relative error of one laptop run at its point: \
                 at these points Δt = 0.1 stands for the laptop preset, to within the errors stated.\n"
            );
        } else {
            let _ = writeln!(
                t,
                "Biases larger than twice their error and than one laptop run's error there: {}.\n",
                matters.join("; ")
            );
        }
    }
    let pooled = pooled_bias(bias);
    if !pooled.is_empty() {
        let _ = writeln!(
            t,
            "Pooled over φ (weighted mean of the biases above, χ² about it at its dof):\n"
        );
        for (gdot, q, m, e, chi2, dof) in pooled {
            let _ = writeln!(
                t,
                "- γ̇ = {gdot:e}, {}: {} (χ² = {chi2:.1} on {dof})",
                QUANT[q],
                pct((m, e))
            );
        }
        let _ = writeln!(t);
    }
    let _ = writeln!(t, "### N = 512 against larger N\n");
    if size.is_empty() {
        let _ = writeln!(
            t,
            "No larger-N point with {MIN_SEEDS} seeds or more beside an N = 512 one yet.\n"
        );
    } else {
        let mut big = Vec::new();
        for chunk in size.chunks(3) {
            let r0 = &chunk[0];
            let parts: Vec<String> = chunk
                .iter()
                .map(|r| {
                    if bias_matters(r.diff.0, r.diff.1, r.one_run_rel) {
                        big.push(format!(
                            "{} at φ = {}, γ̇ = {:e}: {}",
                            QUANT[r.q],
                            r.phi,
                            r.gdot,
                            pct(r.diff)
                        ));
                    }
                    format!("{} {}", QUANT[r.q], pct(r.diff))
                })
                .collect();
            let _ = writeln!(
                t,
                "- φ = {}, γ̇ = {:e}, Δt = {}: N = {} vs 512: {} (seeds {}/{})",
                r0.phi,
                r0.gdot,
                r0.dt,
                r0.n,
                parts.join(", "),
                r0.seeds.0,
                r0.seeds.1
            );
        }
        let _ = writeln!(t);
        if big.is_empty() {
            let _ = writeln!(
                t,
                "No size effect exceeds both twice its error and one N = 512 run's error.\n"
            );
        } else {
            let _ = writeln!(t, "Size effects that matter: {}.\n", big.join("; "));
        }
    }
    let _ = writeln!(t, "### Seed scatter against blocking error\n");
    let rows = ratio_summary(points);
    if rows.is_empty() {
        let _ = writeln!(t, "No point with {MIN_SEEDS} seeds or more yet.");
    } else {
        for r in &rows {
            let which = if r.gdot.is_nan() {
                "all rates".to_owned()
            } else {
                format!("γ̇ = {:e}", r.gdot)
            };
            let parts: Vec<String> = (0..3)
                .map(|q| {
                    format!(
                        "{} mean {:.2}, rms {:.2}, largest {:.2}",
                        QUANT[q], r.mean[q], r.rms[q], r.max[q]
                    )
                })
                .collect();
            let _ = writeln!(
                t,
                "- {which} ({} points (φ, Δt), {} seeds or more each): {}",
                r.points,
                r.min_seeds,
                parts.join("; ")
            );
        }
        let _ = writeln!(
            t,
            "\nThe rms ratio estimates √(true variance / blocking variance) of one run's mean. \
             With k seeds one point's scatter is itself uncertain by about 1/√(2(k − 1)) (50 % at 3 seeds, \
             27 % at 8): single ratios between 0.5 and 1.5 are no evidence either way; the mean over points is."
        );
    }
    t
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

/// The scatter/blocking summary table.
///
/// # Errors
/// Column lengths (a bug).
pub fn ratio_table(rows: &[RatioRow]) -> Result<Table, TableError> {
    let col = |f: &dyn Fn(&RatioRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let mut t = Table::new("controls_scatter_ratio")
        .with_f64(
            "gdot",
            "1/tau_e",
            "shear strain rate (NaN: all rates)",
            col(&|r| r.gdot),
        )?
        .with_u64(
            "points",
            "",
            "(N, phi, dt) points pooled",
            rows.iter().map(|r| r.points as u64).collect(),
        )?
        .with_u64(
            "min_seeds",
            "",
            "fewest seeds at a pooled point",
            rows.iter().map(|r| r.min_seeds as u64).collect(),
        )?;
    for (q, name) in QUANT.iter().enumerate() {
        t = t
            .with_f64(
                &format!("{name}_mean"),
                "1",
                "mean of scatter/blocking",
                col(&|r| r.mean[q]),
            )?
            .with_f64(
                &format!("{name}_rms"),
                "1",
                "sqrt(mean of (scatter/blocking)^2)",
                col(&|r| r.rms[q]),
            )?
            .with_f64(
                &format!("{name}_max"),
                "1",
                "largest scatter/blocking",
                col(&|r| r.max[q]),
            )?;
    }
    Ok(t)
}

/// The figure's axis labels of p, σ, μ.
const AXIS: [&str; 3] = ["p", "σ", "μ = σ/p"];

/// Largest γ̇ drawn in the figure: the fits' low-rate end (the tables
/// have every rate).
pub const FIGURE_GDOT_MAX: f64 = 1e-4;

/// p, σ and μ against Δt: one row of three panels per state point (N, φ,
/// γ̇ ≤ [`FIGURE_GDOT_MAX`]) with two Δt or more, error bars from the
/// seeds' scatter, and the fitted Δt model (dashed) down to Δt = 0.
#[must_use]
pub fn figure(points: &[Point]) -> Figure {
    let mut panels = Vec::new();
    let low: Vec<Point> = points
        .iter()
        .filter(|p| p.gdot <= FIGURE_GDOT_MAX * (1.0 + 1e-9))
        .cloned()
        .collect();
    for pts in by_state(&low).into_values() {
        let usable: Vec<&Point> = pts
            .iter()
            .copied()
            .filter(|p| p.seeds.len() >= MIN_SEEDS)
            .collect();
        if usable.len() < 2 {
            continue;
        }
        let p0 = usable[0];
        let xmax = usable.iter().map(|p| p.dt).fold(0.0, f64::max);
        for (q, axis) in AXIS.iter().enumerate() {
            let title = format!("{}: N = {}, φ = {}, γ̇ = {:e}", axis, p0.n, p0.phi, p0.gdot);
            let mut panel = Panel::new(&title, Axis::lin("Δt"), Axis::lin(axis));
            panel.x.range = Some((0.0, xmax * 1.1));
            let mark = style::mark(q);
            let pts: Vec<Pt> = usable
                .iter()
                .map(|p| Pt {
                    x: p.dt,
                    y: p.mean[q],
                    yerr: Some(p.fit_err(q)),
                })
                .collect();
            let xy: Vec<(f64, f64, f64)> = pts
                .iter()
                .map(|p| (p.x, p.y, p.yerr.unwrap_or(f64::NAN)))
                .collect();
            if let Some(f) = dt_limit(&xy, DT_PRODUCTION) {
                // The model from its limit to the largest Δt.
                let line_pts: Vec<(f64, f64)> = (0..=20)
                    .map(|i| {
                        let dt = xmax * f64::from(i) / 20.0;
                        (dt, f.at(dt))
                    })
                    .collect();
                panel.lines.push(Line {
                    label: None,
                    color: mark.color,
                    dash: Dash::Dashed,
                    points: line_pts,
                });
                panel
                    .notes
                    .push(format!("Δt = 0.1 bias {}", pct((f.bias, f.bias_err))));
            }
            panel.series.push(Series {
                label: format!(
                    "{} seeds",
                    usable.iter().map(|p| p.seeds.len()).min().unwrap_or(0)
                ),
                mark,
                points: pts,
                connect: false,
            });
            panel.legend = LegendAt::UpperRight;
            panels.push(panel);
        }
    }
    if panels.is_empty() {
        panels.push(Panel::empty(
            "controls",
            Axis::lin("Δt"),
            Axis::lin("p"),
            "no state point with two Δt of 3 seeds or more yet",
        ));
    }
    Figure {
        name: "controls".into(),
        caption: "p, σ and μ = σ/p against the time step at the laptop campaign's state points with γ̇ ≤ 1e-4 (chained steady runs), \
                  seed means with errors from the scatter over seeds; dashed: the fitted Δt model from Δt → 0 to Δt = 0.1. \
                  The tables have every rate."
            .into(),
        columns: 3,
        panels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn means(p: f64, s: f64, e: f64) -> RunMeans {
        RunMeans {
            p,
            p_blk: e * p,
            sigma: s,
            sigma_blk: e * s,
            mu: s / p,
            mu_blk: e * s / p,
        }
    }

    /// A straight line through exact points gives its own intercept and
    /// the bias b·0.1/a; a wrong slope reads as a different bias.
    #[test]
    fn line_limit_and_bias_on_exact_data() {
        // y = 2 (1 + 0.5 Δt): bias at 0.1 is +5 %.
        let pts: Vec<(f64, f64, f64)> = [0.1, 0.05, 0.025]
            .iter()
            .map(|&dt| (dt, 2.0 * (1.0 + 0.5 * dt), 0.01))
            .collect();
        let f = dt_limit(&pts, 0.1).expect("fit");
        assert_eq!(f.model, DtModel::Line);
        // Exact data: round-off only (a few ulps of sums of order 1e5).
        assert!((f.limit - 2.0).abs() < 1e-10, "{}", f.limit);
        assert!((f.bias - 0.05).abs() < 1e-10, "{}", f.bias);
        assert!(f.line_chi2 < 1e-16);
        // χ² = 0: no scaling, exactly.
        assert_eq!(f.scale.to_bits(), 1.0f64.to_bits());
        // The bias error follows from errors 0.01 on y ≈ 2: of order 1 %.
        assert!(f.bias_err > 0.002 && f.bias_err < 0.05, "{}", f.bias_err);
        // Deliberately wrong: data with slope 1.0 are not a 5 % bias.
        let wrong: Vec<(f64, f64, f64)> = pts
            .iter()
            .map(|&(dt, _, e)| (dt, 2.0 * (1.0 + dt), e))
            .collect();
        let g = dt_limit(&wrong, 0.1).expect("fit");
        assert!((g.bias - 0.05).abs() > 0.04, "{}", g.bias);
    }

    /// Curved data: the line is rejected by its χ²; with four Δt the
    /// curvature fit recovers the limit, with three it is flagged.
    #[test]
    fn curvature_where_the_line_fails() {
        let truth = |dt: f64| 1.0 + 2.0 * dt + 40.0 * dt * dt;
        let four: Vec<(f64, f64, f64)> = [0.1, 0.05, 0.025, 0.0125]
            .iter()
            .map(|&dt| (dt, truth(dt), 0.002))
            .collect();
        let f = dt_limit(&four, 0.1).expect("fit");
        assert_eq!(f.model, DtModel::Curved, "{f:?}");
        assert!(f.line_chi2 > chi2_quantile_95(2));
        // Exact quadratic data: LM converges to round-off.
        assert!((f.limit - 1.0).abs() < 1e-6, "{}", f.limit);
        assert!((f.bias - truth(0.1) + 1.0).abs() < 1e-6, "{}", f.bias);
        let three = &four[..3];
        let g = dt_limit(three, 0.1).expect("fit");
        assert_eq!(g.model, DtModel::LineRejected);
        // The line's intercept misses the true limit by far more than
        // its (scaled) error claims to cover... or its error is huge:
        // either way it is flagged, not trusted.
        assert!(g.limit < 0.99, "{}", g.limit);
    }

    /// χ²/dof > 1 scales the errors by its square root; a single point or
    /// non-finite errors give no fit.
    #[test]
    fn scale_and_degenerate_inputs() {
        // Offsets (0.6, −1.2, 0.6)σ about y = 1 + Δt: χ² = 2.08 on 1 dof
        // (below the 95 % quantile 3.84): kept, errors scaled by √2.08.
        let e = 0.01;
        let pts = [
            (0.1, 1.1 + 0.6 * e, e),
            (0.05, 1.05 - 1.2 * e, e),
            (0.025, 1.025 + 0.6 * e, e),
        ];
        let f = dt_limit(&pts, 0.1).expect("fit");
        assert_eq!(f.model, DtModel::Line);
        assert!((f.line_chi2 - 2.0829).abs() < 1e-3, "{}", f.line_chi2);
        assert!(f.scale > 1.0);
        assert!(
            (f.scale - (f.line_chi2 / 1.0).sqrt()).abs() < 1e-12,
            "{f:?}"
        );
        assert!(dt_limit(&pts[..1], 0.1).is_none());
        assert!(dt_limit(&[(0.1, 1.0, f64::NAN), (0.05, 1.0, 0.1)], 0.1).is_none());
    }

    /// rel_diff: exact on exact inputs; the error adds relative errors in
    /// quadrature. Deliberately wrong: an error that adds linearly is off.
    #[test]
    fn relative_difference() {
        let (d, e) = rel_diff((1.1, 0.011), (1.0, 0.01));
        assert!((d - 0.1).abs() < 1e-12);
        // 1.1 · √(0.01² + 0.01²) = 0.015556.
        assert!((e - 1.1 * 0.02f64.sqrt() * 0.1).abs() < 1e-12, "{e}");
        assert!((e - 1.1 * 0.02).abs() > 1e-3, "not linear addition");
    }

    #[test]
    fn bias_matters_needs_both_conditions() {
        assert!(bias_matters(0.10, 0.03, 0.05));
        // Within 2σ of zero.
        assert!(!bias_matters(0.10, 0.06, 0.05));
        // Significant but below one run's own error.
        assert!(!bias_matters(0.03, 0.01, 0.05));
        assert!(bias_matters(-0.10, 0.03, 0.05), "sign does not matter");
    }

    #[test]
    fn pearson_correlation() {
        let a = [1.0, 2.0, 3.0, 4.0];
        assert!((pearson(&a, &[2.0, 4.0, 6.0, 8.0]) - 1.0).abs() < 1e-12);
        assert!((pearson(&a, &[8.0, 6.0, 4.0, 2.0]) + 1.0).abs() < 1e-12);
        assert!(pearson(&a[..2], &[1.0, 2.0]).is_nan(), "two values");
        assert!(pearson(&a, &[1.0; 4]).is_nan(), "constant");
    }

    fn run(n: u64, phi: f64, dt: f64, seed: u64, m: RunMeans) -> Run {
        Run {
            n,
            phi,
            gdot: 1e-4,
            dt,
            seed,
            means: m,
            steady: true,
        }
    }

    /// Synthetic seeds on p = 1 + 2Δt (σ = 0.1 p): the pipeline from runs
    /// to biases gives +20 % for p and σ and 0 for μ, scatter errors from
    /// the seeds, and the size comparison finds a planted 10 % effect.
    #[test]
    fn runs_to_points_to_biases_and_sizes() {
        let mut runs = Vec::new();
        // Seed offsets with mean 0 and sample sd 0.01·√(5/4)… (symmetric).
        let off = [-0.02, -0.01, 0.0, 0.01, 0.02];
        for &dt in &[0.1, 0.05, 0.025] {
            for (i, o) in off.iter().enumerate() {
                let p = (1.0 + 2.0 * dt) * (1.0 + o);
                runs.push(run(512, 0.84, dt, i as u64 + 1, means(p, 0.1 * p, 0.005)));
            }
        }
        for (i, o) in off.iter().enumerate() {
            let p = 1.1 * (1.0 + 2.0 * 0.1) * (1.0 + o);
            runs.push(run(2048, 0.84, 0.1, i as u64 + 1, means(p, 0.1 * p, 0.005)));
        }
        let pts = points(&runs);
        assert_eq!(pts.len(), 4);
        let p01 = pts
            .iter()
            .find(|p| p.n == 512 && p.dt.to_bits() == 0.1f64.to_bits())
            .expect("point");
        assert_eq!(p01.seeds.len(), 5);
        // Mean of a symmetric offset set: exact up to round-off.
        assert!((p01.mean[0] - 1.2).abs() < 1e-12);
        // sd of the offsets: √(0.001/4) = 0.0158; error of the mean /√5.
        let want = 1.2 * (0.001f64 / 4.0).sqrt() / 5f64.sqrt();
        assert!((p01.err[0] - want).abs() < 1e-9, "{} vs {want}", p01.err[0]);
        // μ does not scatter: σ/p is the same for every seed.
        assert!(p01.err[2] < 1e-12);
        // Blocking: 0.005 relative per run, √Σe²/5 with Σ(1 + o)² = 5.001.
        let blk = 0.005 * 1.2 * 5.001f64.sqrt() / 5.0;
        assert!((p01.blocking[0] - blk).abs() < 1e-12, "{}", p01.blocking[0]);
        assert!((p01.corr[0] - 1.0).abs() < 1e-9, "p and σ move together");
        let b = biases(&pts);
        assert_eq!(b.len(), 3);
        let fp = b[0].fit.expect("fit p");
        assert!((fp.bias - 0.2).abs() < 1e-9, "{}", fp.bias);
        assert!((b[1].fit.expect("fit σ").bias - 0.2).abs() < 1e-9);
        // μ: constant data with zero scatter has no usable errors: no fit.
        assert!(b[2].fit.is_none() || b[2].fit.expect("μ").bias.abs() < 1e-9);
        let s = sizes(&pts);
        assert_eq!(s.len(), 3);
        assert!((s[0].diff.0 - 0.1).abs() < 1e-9, "{:?}", s[0].diff);
        assert_eq!(s[0].err_source, "seed scatter");
        // Two seeds are too few: the point is listed without an error and
        // takes no part in a fit.
        let two: Vec<Run> = runs.iter().copied().filter(|r| r.seed <= 2).collect();
        let pts2 = points(&two);
        assert!(pts2.iter().all(|p| p.err[0].is_nan()));
        assert!(biases(&pts2).is_empty());
        // One seed at N = 2048 against five at 512: compared with its
        // blocking error times the 512 points' scatter/blocking ratio (the
        // same 3.2 at every Δt here: the offsets scale with the mean).
        let one: Vec<Run> = runs
            .iter()
            .copied()
            .filter(|r| r.n == 512 || r.seed == 1)
            .collect();
        let s1 = sizes(&points(&one));
        assert_eq!(s1.len(), 3);
        assert_eq!(s1[0].err_source, "blocking x r");
        let p2048 = points(&one)
            .into_iter()
            .find(|p| p.n == 2048)
            .expect("2048");
        let m = p01;
        let r = m.ratio(0);
        assert!(r > 3.0, "{r}");
        let want = (p2048.mean[0] / m.mean[0])
            * ((r * p2048.blocking[0] / p2048.mean[0]).powi(2)
                + (m.fit_err(0) / m.mean[0]).powi(2))
            .sqrt();
        assert!(
            (s1[0].diff.1 - want).abs() < 1e-12 * want.max(1.0),
            "{:?} vs {want}",
            s1[0].diff
        );
    }

    /// Ratios pool per γ̇ and over all rates; √(mean r²) is not the mean
    /// (deliberately wrong: the plain mean of 1 and 3 is 2, the rms √5).
    #[test]
    fn ratio_summary_pools_per_rate() {
        let pt = |gdot: f64, ratio: f64| Point {
            n: 512,
            phi: 0.84,
            gdot,
            dt: 0.1,
            seeds: vec![1, 2, 3],
            mean: [1.0; 3],
            err: [ratio * 0.01; 3],
            blocking: [0.01; 3],
            one_run_rel: [0.02; 3],
            corr: [f64::NAN; 3],
            steady: 3,
        };
        let pts = [pt(1e-3, 1.0), pt(1e-3, 3.0), pt(1e-4, 2.0)];
        let r = ratio_summary(&pts);
        assert_eq!(r.len(), 3, "two rates and all");
        assert_eq!(r[0].points, 2);
        // Ratios from err/blocking: round-off of one division each.
        assert!((r[0].mean[0] - 2.0).abs() < 1e-12);
        assert!((r[0].rms[0] - 5f64.sqrt()).abs() < 1e-12);
        assert!((r[0].rms[0] - r[0].mean[0]).abs() > 0.2);
        assert!((r[0].max[0] - 3.0).abs() < 1e-12);
        assert!(r[2].gdot.is_nan() && r[2].points == 3);
        assert!((r[2].mean[0] - 2.0).abs() < 1e-12);
        assert_eq!(ratio_table(&r).expect("table").n_rows(), 3);
        assert!(ratio_summary(&[]).is_empty());
    }

    /// Pooling: the weighted mean of +10 ± 2 % and 0 ± 2 % is +5 ± 1.41 %
    /// with χ² = 12.5 on 1 dof (deliberately wrong: not the plain mean's
    /// error 5 %).
    #[test]
    fn pooled_bias_is_the_weighted_mean() {
        let row = |phi: f64, bias: f64| BiasRow {
            n: 512,
            phi,
            gdot: 1e-4,
            q: 0,
            seeds: vec![(0.1, 3), (0.05, 3)],
            fit: Some(DtLimit {
                model: DtModel::Line,
                n_dt: 2,
                line_chi2: 0.0,
                line_dof: 0,
                scale: 1.0,
                limit: 1.0,
                limit_err: 0.01,
                bias,
                bias_err: 0.02,
                coef: [1.0, 0.0, 0.0],
            }),
            one_run_rel: 0.03,
            vs_smallest: (0.0, 0.0),
        };
        let p = pooled_bias(&[row(0.82, 0.10), row(0.84, 0.0)]);
        assert_eq!(p.len(), 1, "one rate, one quantity");
        let (g, q, m, e, chi2, dof) = p[0];
        assert!((g - 1e-4).abs() < 1e-18 && q == 0 && dof == 1);
        // Round-off of a few operations on numbers of order 1e3.
        assert!((m - 0.05).abs() < 1e-12, "{m}");
        assert!((e - 0.02 / 2f64.sqrt()).abs() < 1e-12, "{e}");
        assert!((e - 0.05).abs() > 0.03, "not the plain mean's error");
        assert!((chi2 - 12.5).abs() < 1e-9, "{chi2}");
        assert!(pooled_bias(&[row(0.82, 0.1)]).is_empty(), "one point");
    }

    /// fit_err is the larger of scatter and blocking, NaN below three
    /// seeds (deliberately wrong: a scatter below blocking is not used).
    #[test]
    fn fit_error_is_the_larger_of_scatter_and_blocking() {
        let mut p = Point {
            n: 512,
            phi: 0.84,
            gdot: 1e-4,
            dt: 0.1,
            seeds: vec![1, 2, 3],
            mean: [1.0; 3],
            err: [0.005, 0.02, f64::NAN],
            blocking: [0.01; 3],
            one_run_rel: [0.02; 3],
            corr: [f64::NAN; 3],
            steady: 3,
        };
        assert_eq!(p.fit_err(0).to_bits(), 0.01f64.to_bits());
        assert_eq!(p.fit_err(1).to_bits(), 0.02f64.to_bits());
        assert!(p.fit_err(2).is_nan());
        assert!((p.fit_err(0) - p.err[0]).abs() > 1e-3, "not the scatter");
        p.err = [f64::NAN; 3];
        assert!(p.fit_err(0).is_nan());
    }

    /// The tables and the reading are built from the same rows (no panic
    /// on empty inputs, NaN where nothing is known).
    #[test]
    fn tables_and_reading_on_empty_and_small_inputs() {
        assert_eq!(points_table(&[]).expect("t").n_rows(), 0);
        assert_eq!(bias_table(&[]).expect("t").n_rows(), 0);
        assert_eq!(size_table(&[]).expect("t").n_rows(), 0);
        let r = reading(&[], &[], &[]);
        assert!(r.contains("No state point"), "{r}");
        let f = figure(&[]);
        assert_eq!(f.panels.len(), 1);
    }
}
