//! Window grids: every (γ̇_max, x_max) fitted independently and in parallel
//! (rayon over windows; each window is sequential, so results do not depend
//! on the thread count), with the self-consistent selection and, for the
//! corrected model, several starts.

use argmin::core::{CostFunction, Error as ArgminError, Executor};
use argmin::solver::brent::BrentOpt;
use rayon::prelude::*;

use super::lm::{LmFit, LmSettings, weighted_lm};
use super::model::{Corrected, DataPoint, InitialGuess, Plain, Role, ScalingModel, plain_start};
use super::row::FitRow;
use super::select::{Attempt, Damping, Selection, Window, self_consistent, self_consistent_damped};
use crate::average::Observable;

/// Everything a window scan needs besides the data.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanSettings {
    /// γ̇_max values, one window column each.
    pub gdot_max: Vec<f64>,
    /// x_max values.
    pub x_max: Vec<f64>,
    /// Smallest φ used.
    pub phi_min: f64,
    /// Largest φ used.
    pub phi_max: f64,
    /// Starts for φ_J, q, 1/zν, ω/z (and optionally a₀).
    pub guess: InitialGuess,
    /// Optimiser controls.
    pub lm: LmSettings,
    /// Most fits in one self-consistent selection (the issue says 10).
    pub max_fits: usize,
    /// Extra ω/z starts for the corrected fit, beside the profile minimum.
    pub omega_starts: Vec<f64>,
    /// Bracket for the 1-D χ² profile over ω/z that seeds the corrected fit.
    pub omega_profile: (f64, f64),
    /// ω/z outside this range is flagged unresolved (local minima at 0 or 30+).
    pub omega_plausible: (f64, f64),
    /// Two starts agree when their χ² differ by at most this: 0.01 is a
    /// hundredth of the Δχ² = 1 one-σ contour, i.e. the same minimum.
    pub agree_chi2: f64,
    /// A window whose χ² p-value is below this is `poor_fit`
    /// ([`crate::gof`]).
    pub min_p_value: f64,
}

impl Default for ScanSettings {
    /// The paper's grid and φ window, its final exponents as starts.
    fn default() -> Self {
        ScanSettings {
            gdot_max: vec![1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6, 5e-7],
            x_max: vec![0.15, 0.2, 0.3, 0.4],
            phi_min: 0.838,
            phi_max: 0.846,
            guess: InitialGuess::default(),
            lm: LmSettings::default(),
            max_fits: 10,
            omega_starts: vec![0.15, 0.35, 0.7, 1.4],
            omega_profile: (0.05, 2.0),
            omega_plausible: (0.02, 5.0),
            agree_chi2: 0.01,
            min_p_value: crate::gof::DEFAULT_MIN_P_VALUE,
        }
    }
}

impl ScanSettings {
    /// The windows in table order: γ̇_max as listed, x_max inner.
    #[must_use]
    pub fn windows(&self) -> Vec<Window> {
        self.gdot_max
            .iter()
            .flat_map(|&g| {
                self.x_max.iter().map(move |&x| Window {
                    gdot_max: g,
                    x_max: x,
                    phi_min: self.phi_min,
                    phi_max: self.phi_max,
                })
            })
            .collect()
    }
}

/// Fits `model` to `points` (already one observable) from `start` with mask
/// `free`, by LM.
#[must_use]
pub fn fit_points<M: ScalingModel + ?Sized>(
    model: &M,
    points: &[DataPoint],
    start: &[f64],
    free: &[bool],
    lm: &LmSettings,
) -> LmFit {
    let y: Vec<f64> = points.iter().map(|p| p.y).collect();
    let err: Vec<f64> = points.iter().map(|p| p.err).collect();
    let f = |i: usize, th: &[f64], g: &mut [f64]| model.eval(th, points[i].phi, points[i].gdot, g);
    weighted_lm(&f, &y, &err, start, free, lm)
}

/// Evaluation budget per start while screening (`patience`, i.e. 30·(n+1)
/// evaluations): enough for a start in the right basin to converge, small
/// enough that starts lost on a plateau (ω/z → 30+) stop early. Only the
/// best start is then polished with the full settings.
pub const SCREEN_PATIENCE: usize = 30;

/// Fits each start with a screening budget, keeps the lowest χ² (earliest
/// on ties) and polishes it with the full `lm` settings. `agreed` counts the
/// screened starts whose χ² is within `agree_chi2` of the best screened one,
/// i.e. that found the same minimum.
#[must_use]
pub fn multi_start<M: ScalingModel + ?Sized>(
    model: &M,
    points: &[DataPoint],
    starts: &[Vec<f64>],
    free: &[bool],
    lm: &LmSettings,
    agree_chi2: f64,
) -> Attempt {
    let screen = LmSettings {
        patience: lm.patience.min(SCREEN_PATIENCE),
        ..*lm
    };
    let fits: Vec<LmFit> = starts
        .iter()
        .map(|s| fit_points(model, points, s, free, &screen))
        .collect();
    let chi = |f: &LmFit| f.chi2().unwrap_or(f64::INFINITY);
    let mut best = 0;
    for (k, f) in fits.iter().enumerate() {
        if chi(f) < chi(&fits[best]) {
            best = k;
        }
    }
    let best_chi2 = fits.get(best).and_then(LmFit::chi2);
    let agreed = fits
        .iter()
        .filter(|f| match (f.chi2(), best_chi2) {
            (Some(c), Some(b)) => (c - b).abs() <= agree_chi2,
            _ => false,
        })
        .count();
    let starts_n = fits.len();
    let Some(screened) = fits.into_iter().nth(best) else {
        return Attempt {
            fit: LmFit {
                n_points: points.len(),
                n_free: free.iter().filter(|f| **f).count(),
                outcome: Err(super::lm::FitFailure::BadInput {
                    what: "no starts given",
                }),
            },
            starts: 0,
            agreed: 0,
        };
    };
    let fit = match &screened.outcome {
        Ok(s) => {
            let polished = fit_points(model, points, &s.params, free, lm);
            if polished.chi2().is_some_and(|c| c <= s.chi2) {
                polished
            } else {
                screened
            }
        }
        Err(_) => screened,
    };
    Attempt {
        fit,
        starts: starts_n,
        agreed,
    }
}

/// One window: self-consistent selection from `start`, a single LM start per
/// selection. The generic entry for any [`ScalingModel`] (log corrections
/// included); `free` holds parameters fixed where false.
#[must_use]
pub fn fit_window<M: ScalingModel + ?Sized>(
    model: &M,
    observable: Observable,
    points: &[DataPoint],
    window: &Window,
    start: &[f64],
    free: &[bool],
    settings: &ScanSettings,
) -> FitRow {
    let sc = self_consistent(
        model,
        points,
        window,
        start,
        settings.max_fits,
        |pts, st, _| Attempt::single(fit_points(model, pts, st, free, &settings.lm)),
    );
    make_row(model, observable, window, free, sc, points, settings)
}

/// Smallest and largest φ of the points `selected` (indices into `points`).
#[must_use]
pub fn phi_range(points: &[DataPoint], selected: &[usize]) -> (f64, f64) {
    let mut r = (f64::NAN, f64::NAN);
    for &i in selected {
        let phi = points[i].phi;
        r.0 = if r.0.is_nan() { phi } else { r.0.min(phi) };
        r.1 = if r.1.is_nan() { phi } else { r.1.max(phi) };
    }
    r
}

fn make_row<M: ScalingModel + ?Sized>(
    model: &M,
    observable: Observable,
    window: &Window,
    free: &[bool],
    sc: super::select::SelfConsistent,
    points: &[DataPoint],
    settings: &ScanSettings,
) -> FitRow {
    let phi_used = phi_range(points, &sc.selected);
    let omega_resolved = model
        .index(Role::OmegaZ)
        .map(|k| match &sc.attempt.fit.outcome {
            Ok(s) => {
                let (w, e) = (s.params[k], s.errors[k]);
                sc.attempt.fit.converged()
                    && w > settings.omega_plausible.0
                    && w < settings.omega_plausible.1
                    && e < w
            }
            Err(_) => false,
        });
    FitRow {
        model: model.name().to_owned(),
        observable,
        gdot_max: window.gdot_max,
        x_max: window.x_max,
        param_names: model.param_names().to_vec(),
        free: free.to_vec(),
        fit: sc.attempt.fit,
        selection: sc.selection,
        n_fits: sc.n_fits,
        starts: sc.attempt.starts,
        starts_agreed: sc.attempt.agreed,
        omega_resolved,
        cycle_spread: sc.cycle_spread,
        phi_used,
        selected: sc.selected,
        min_p_value: settings.min_p_value,
        same_points_as: None,
    }
}

/// Windows that selected the same points are one fit: the optimiser's path
/// from each window's start must not give one data set several verdicts.
/// Among the windows (with numbers) that share a point set, the fit with
/// the lowest χ² (converged fits first, the earliest on ties) is taken by
/// every window whose own selection rule, applied with that fit's φ_J and
/// 1/zν, picks the same set again (so the fit is self-consistent there
/// too); the first such window in table order is the one counted, the
/// others name it in `same_points_as`. A window whose selection would
/// change keeps its own fit.
#[must_use]
pub fn share_point_sets<M: ScalingModel + ?Sized>(
    model: &M,
    pts: &[DataPoint],
    mut rows: Vec<FitRow>,
    settings: &ScanSettings,
) -> Vec<FitRow> {
    let n = rows.len();
    let mut seen = vec![false; n];
    for i in 0..n {
        if seen[i] || !has_numbers(&rows[i]) || rows[i].selected.is_empty() {
            continue;
        }
        let group: Vec<usize> = (i..n)
            .filter(|&j| !seen[j] && has_numbers(&rows[j]) && rows[j].selected == rows[i].selected)
            .collect();
        for &j in &group {
            seen[j] = true;
        }
        if group.len() < 2 {
            continue;
        }
        let rank = |k: usize| {
            let r = &rows[k];
            let chi2 = r.fit.chi2().unwrap_or(f64::INFINITY);
            (!r.converged(), chi2)
        };
        let mut best = group[0];
        for &k in &group[1..] {
            let ((nb, xb), (nk, xk)) = (rank(best), rank(k));
            // Converged before not converged, then the lower χ²; the
            // earlier window keeps ties.
            if (nk, xk) < (nb, xb) {
                best = k;
            }
        }
        let Ok(sol) = rows[best].fit.outcome.as_ref() else {
            continue;
        };
        let params = sol.params.clone();
        let shared = rows[best].clone();
        let mut first: Option<(f64, f64)> = None;
        for &j in &group {
            let w = Window {
                gdot_max: rows[j].gdot_max,
                x_max: rows[j].x_max,
                phi_min: settings.phi_min,
                phi_max: settings.phi_max,
            };
            if super::select::select(model, &params, pts, &w) != rows[j].selected {
                continue;
            }
            let mut r = shared.clone();
            r.gdot_max = w.gdot_max;
            r.x_max = w.x_max;
            r.same_points_as = first;
            if first.is_none() {
                first = Some((w.gdot_max, w.x_max));
            }
            rows[j] = r;
        }
    }
    rows
}

/// The plain model over the whole grid. `averages`-order independent: points
/// are sorted canonically first.
#[must_use]
pub fn scan_plain(
    points: &[DataPoint],
    observable: Observable,
    settings: &ScanSettings,
) -> Vec<FitRow> {
    let mut pts = points.to_vec();
    super::model::sort_canonical(&mut pts);
    let free = vec![true; Plain.n_params()];
    let rows = settings
        .windows()
        .par_iter()
        .map(|w| {
            // Seed the polynomial from the points the initial guess selects.
            let mut guess_params = vec![0.0; Plain.n_params()];
            guess_params[0] = settings.guess.phi_j;
            guess_params[2] = settings.guess.inv_znu;
            let sel = super::select::select(&Plain, &guess_params, &pts, w);
            let subset: Vec<DataPoint> = sel.iter().map(|&i| pts[i]).collect();
            let start = plain_start(&settings.guess, &subset);
            fit_window(&Plain, observable, &pts, w, &start, &free, settings)
        })
        .collect();
    share_point_sets(&Plain, &pts, rows, settings)
}

/// b₀ that best explains what the leading term misses, y/γ̇^q − E₁(x) ≈
/// b₀ γ̇^{ω/z}, by weighted linear least squares (b₁…b₃ = 0): a start on the
/// right scale whatever the units of the data.
fn seed_b0(points: &[DataPoint], theta: &[f64]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    let mut t = theta.to_vec();
    t[Corrected::B0] = 0.0;
    let mut g = vec![0.0; t.len()];
    for p in points {
        let lead = Corrected.eval(&t, p.phi, p.gdot, &mut g);
        // ∂f/∂b₀ = γ̇^{q+ω/z} exp(Σ bₙxⁿ): the model is linear in b₀.
        let basis = g[Corrected::B0];
        let w = 1.0 / (p.err * p.err);
        num += w * basis * (p.y - lead);
        den += w * basis * basis;
    }
    if den > 0.0 && (num / den).is_finite() {
        num / den
    } else {
        0.0
    }
}

/// Corrected start from a parameter vector of the plain model.
fn corrected_from_plain(plain: &[f64], omega_z: f64) -> Vec<f64> {
    let mut t = vec![0.0; Corrected.n_params()];
    t[0..3].copy_from_slice(&plain[0..3]);
    t[3] = omega_z;
    t[Corrected::A0..Corrected::A0 + 5].copy_from_slice(&plain[3..8]);
    t
}

/// χ² of the corrected model with ω/z held at a value and everything else
/// fitted: the profile that argmin's Brent minimiser searches.
struct OmegaProfile<'a> {
    points: &'a [DataPoint],
    base: &'a [f64],
    lm: &'a LmSettings,
    /// The last profile solution: each Brent step starts from the optimum
    /// of the previous ω/z (b₀ re-seeded), which takes far fewer LM steps
    /// than starting from `base` every time. Deterministic: Brent's sequence
    /// of ω/z is.
    warm: std::cell::RefCell<Option<Vec<f64>>>,
}

impl OmegaProfile<'_> {
    fn new<'a>(points: &'a [DataPoint], base: &'a [f64], lm: &'a LmSettings) -> OmegaProfile<'a> {
        OmegaProfile {
            points,
            base,
            lm,
            warm: std::cell::RefCell::new(None),
        }
    }

    fn fit_at(&self, w: f64) -> LmFit {
        let mut t = self
            .warm
            .borrow()
            .clone()
            .unwrap_or_else(|| self.base.to_vec());
        t[3] = w;
        t[Corrected::B0] = seed_b0(self.points, &t);
        let mut free = vec![true; t.len()];
        free[3] = false;
        let fit = fit_points(&Corrected, self.points, &t, &free, self.lm);
        if let Ok(s) = &fit.outcome {
            *self.warm.borrow_mut() = Some(s.params.clone());
        }
        fit
    }
}

impl CostFunction for OmegaProfile<'_> {
    type Param = f64;
    type Output = f64;
    fn cost(&self, w: &f64) -> Result<f64, ArgminError> {
        // A failed profile point is a wall, not an error: Brent moves away.
        Ok(self
            .fit_at(*w)
            .chi2()
            .filter(|c| c.is_finite())
            .unwrap_or(1e300))
    }
}

/// ω/z minimising the profile χ² inside the bracket. argmin's Brent is used
/// because LM alone, started at one ω/z, falls into whichever local minimum is
/// nearest (ω/z → 0 or → 30+ are common); a 1-D derivative-free search over the
/// profile puts one start in the right basin, and the grid starts check it.
fn profile_omega(points: &[DataPoint], base: &[f64], settings: &ScanSettings) -> Option<f64> {
    let (lo, hi) = settings.omega_profile;
    // The profile only seeds the starts, so it is searched coarsely: ω/z to
    // ~0.03 in at most 10 Brent steps, each profile point fitted to 1e-6
    // relative in χ² with a small evaluation budget. The grid starts cover
    // the other basins.
    let lm = LmSettings {
        ftol: 1e-6,
        xtol: 1e-6,
        patience: 30,
        ..settings.lm
    };
    let problem = OmegaProfile::new(points, base, &lm);
    let solver = BrentOpt::new(lo, hi).set_tolerance(1e-2, 3e-2);
    let res = Executor::new(problem, solver)
        .configure(|s| s.max_iters(10))
        .run()
        .ok()?;
    res.state().best_param.filter(|w| w.is_finite())
}

/// The multi-start fit of the corrected model on one selected set: starts at
/// the profile minimum and at each `omega_starts`, each first fitted with ω/z
/// held (so the other parameters adapt to it) and then with all free.
fn corrected_multi_start(points: &[DataPoint], base: &[f64], settings: &ScanSettings) -> Attempt {
    let mut omegas: Vec<f64> = Vec::new();
    if let Some(w) = profile_omega(points, base, settings) {
        omegas.push(w);
    }
    omegas.extend(settings.omega_starts.iter().copied());
    let prefit = LmSettings {
        patience: settings.lm.patience.min(SCREEN_PATIENCE),
        ..settings.lm
    };
    // Each start's prefit begins cold from `base`, so the starts stay
    // independent of one another.
    let starts: Vec<Vec<f64>> = omegas
        .iter()
        .map(
            |&w| match OmegaProfile::new(points, base, &prefit).fit_at(w).outcome {
                Ok(s) => s.params,
                Err(_) => {
                    let mut t = base.to_vec();
                    t[3] = w;
                    t[Corrected::B0] = seed_b0(points, &t);
                    t
                }
            },
        )
        .collect();
    let free = vec![true; Corrected.n_params()];
    multi_start(
        &Corrected,
        points,
        &starts,
        &free,
        &settings.lm,
        settings.agree_chi2,
    )
}

/// Damping of the corrected fit's reselection (see [`Damping`]). A step
/// that leaves fewer than 4 points per free parameter (52 for 13) is halved
/// up to 3 times, else the window is `unstable`: on the paper-like synthetic
/// grid the runaway windows failed below ~60 points. From the fourth fit on
/// steps go half way, which settles windows whose set keeps flipping. The
/// 1/zν step test is off: at 3σ it made small steps that ran into
/// `max_fits` (self-consistent windows of the default grid, both
/// observables: 55/64 undamped, 52 with it, 57 with this setting).
pub const CORRECTED_DAMPING: Damping = Damping {
    min_points_per_param: 4.0,
    max_step_sigma: f64::INFINITY,
    relax_after: 3,
    halvings: 3,
};

/// The corrected model over the grid, each window started from the plain fit
/// at the same window (`plain`, as returned by [`scan_plain`] for the same
/// observable; windows without a usable plain fit start from the guess).
#[must_use]
pub fn scan_corrected(
    points: &[DataPoint],
    observable: Observable,
    plain: &[FitRow],
    settings: &ScanSettings,
) -> Vec<FitRow> {
    let lookup = |w: &Window| {
        plain
            .iter()
            .find(|r| {
                r.gdot_max.to_bits() == w.gdot_max.to_bits()
                    && r.x_max.to_bits() == w.x_max.to_bits()
            })
            .and_then(|r| r.fit.outcome.as_ref().ok().map(|s| s.params.clone()))
    };
    scan_corrected_from(points, observable, &lookup, settings)
}

/// As [`scan_corrected`], with the plain-model parameter vector of each
/// window (`phiJ, q, inv_znu, a0..a5`) supplied by `plain_params` — e.g. read
/// back from a stored `fits_plain` table. `None` → start from the guess.
#[must_use]
pub fn scan_corrected_from(
    points: &[DataPoint],
    observable: Observable,
    plain_params: &(dyn Fn(&Window) -> Option<Vec<f64>> + Sync),
    settings: &ScanSettings,
) -> Vec<FitRow> {
    let mut pts = points.to_vec();
    super::model::sort_canonical(&mut pts);
    let free = vec![true; Corrected.n_params()];
    let first_pass: Vec<FitRow> = settings
        .windows()
        .par_iter()
        .map(|w| {
            let plain_params = plain_params(w)
                .filter(|p| p.len() == Plain.n_params() && p.iter().all(|v| v.is_finite()))
                .unwrap_or_else(|| {
                    let mut g = vec![0.0; Plain.n_params()];
                    g[0] = settings.guess.phi_j;
                    g[2] = settings.guess.inv_znu;
                    let sel = super::select::select(&Plain, &g, &pts, w);
                    let subset: Vec<DataPoint> = sel.iter().map(|&i| pts[i]).collect();
                    plain_start(&settings.guess, &subset)
                });
            let base = corrected_from_plain(&plain_params, settings.guess.omega_z);
            // The multi-start runs on the first selection; its counts are
            // what the row reports, whichever later refit is chosen.
            let mut first = None;
            let mut sc = self_consistent_damped(
                &Corrected,
                &pts,
                w,
                &base,
                settings.max_fits,
                &CORRECTED_DAMPING,
                |sub, st, it| {
                    if it == 0 {
                        let a = corrected_multi_start(sub, st, settings);
                        first = Some((a.starts, a.agreed));
                        a
                    } else {
                        Attempt::single(fit_points(&Corrected, sub, st, &free, &settings.lm))
                    }
                },
            );
            if let Some((starts, agreed)) = first {
                sc.attempt.starts = starts;
                sc.attempt.agreed = agreed;
            }
            make_row(&Corrected, observable, w, &free, sc, &pts, settings)
        })
        .collect();
    let rows = continuation(&pts, observable, first_pass, settings);
    share_point_sets(&Corrected, &pts, rows, settings)
}

/// Second pass over the corrected grid: a window whose selection did not
/// converge (a cycle, max_iter, diverged, unstable) is started again from
/// each neighbour on the grid (adjacent γ̇_max at the same x_max, then
/// adjacent x_max at the same γ̇_max) whose selection converged, with one
/// start per selection; the first restart that converges replaces it. The
/// pass reads only first-pass rows, so the order of work never matters.
fn continuation(
    pts: &[DataPoint],
    observable: Observable,
    first: Vec<FitRow>,
    settings: &ScanSettings,
) -> Vec<FitRow> {
    let (ng, nx) = (settings.gdot_max.len(), settings.x_max.len());
    let windows = settings.windows();
    let free = vec![true; Corrected.n_params()];
    let converged = |r: &FitRow| matches!(r.selection, Selection::Converged { .. });
    (0..first.len())
        .into_par_iter()
        .map(|k| {
            let row = &first[k];
            if converged(row) || row.fit.outcome.is_err() && row.selection == Selection::Failed {
                return row.clone();
            }
            let (g, x) = (k / nx, k % nx);
            let mut neighbours = Vec::new();
            for (gg, xx) in [
                (g.wrapping_sub(1), x),
                (g + 1, x),
                (g, x.wrapping_sub(1)),
                (g, x + 1),
            ] {
                if gg < ng && xx < nx {
                    neighbours.push(gg * nx + xx);
                }
            }
            for j in neighbours {
                let n = &first[j];
                let Ok(sol) = &n.fit.outcome else { continue };
                if !converged(n) {
                    continue;
                }
                let sc = self_consistent_damped(
                    &Corrected,
                    pts,
                    &windows[k],
                    &sol.params,
                    settings.max_fits,
                    &CORRECTED_DAMPING,
                    |sub, st, _| {
                        Attempt::single(fit_points(&Corrected, sub, st, &free, &settings.lm))
                    },
                );
                if matches!(sc.selection, Selection::Converged { .. }) && sc.attempt.fit.converged()
                {
                    let mut r = make_row(
                        &Corrected,
                        observable,
                        &windows[k],
                        &free,
                        sc,
                        pts,
                        settings,
                    );
                    r.starts = row.starts;
                    r.starts_agreed = row.starts_agreed;
                    return r;
                }
            }
            row.clone()
        })
        .collect()
}

/// Whether a row's selection ended in a way that yields a fit to report.
#[must_use]
pub fn has_numbers(row: &FitRow) -> bool {
    row.fit.outcome.is_ok() && row.selection != Selection::Failed
}

/// The paper's check that a narrower φ window leaves the parameters
/// unchanged (l. 409: "restricting the data to a narrower window in φ does
/// not change our results"): each `ok` row refitted on the middle of its φ
/// range, `fraction` of the span cut from either end (0.25: the middle
/// half), with its own self-consistent selection started from the row's
/// parameters (one start; the corrected model with its damping). `None` for
/// rows that are not results or whose refit has no numbers. Rayon over rows,
/// each sequential: thread-count independent.
#[must_use]
pub fn narrow_refits(
    corrected: bool,
    points: &[DataPoint],
    rows: &[FitRow],
    fraction: f64,
    settings: &ScanSettings,
) -> Vec<Option<FitRow>> {
    let mut pts = points.to_vec();
    super::model::sort_canonical(&mut pts);
    rows.par_iter()
        .map(|row| {
            if !row.is_ok() {
                return None;
            }
            let start = row.fit.outcome.as_ref().ok()?.params.clone();
            let span = settings.phi_max - settings.phi_min;
            let w = Window {
                gdot_max: row.gdot_max,
                x_max: row.x_max,
                phi_min: settings.phi_min + fraction * span,
                phi_max: settings.phi_max - fraction * span,
            };
            let r = if corrected {
                let free = vec![true; Corrected.n_params()];
                let sc = self_consistent_damped(
                    &Corrected,
                    &pts,
                    &w,
                    &start,
                    settings.max_fits,
                    &CORRECTED_DAMPING,
                    |sub, st, _| {
                        Attempt::single(fit_points(&Corrected, sub, st, &free, &settings.lm))
                    },
                );
                make_row(&Corrected, row.observable, &w, &free, sc, &pts, settings)
            } else {
                let free = vec![true; Plain.n_params()];
                fit_window(&Plain, row.observable, &pts, &w, &start, &free, settings)
            };
            r.fit.outcome.is_ok().then_some(r)
        })
        .collect()
}
