//! Self-consistent data selection: the window |x| ≤ x_max depends on the very
//! φ_J and 1/zν being fitted, so select → fit → reselect until the set stops
//! changing. The iteration often ends in a limit cycle (one edge point flips
//! in and out), which is detected and reported instead of being hidden.

use super::lm::{FitFailure, LmFit};
use super::model::{DataPoint, ScalingModel};

/// A fit window: φ range, γ̇ ≤ γ̇_max and |x| ≤ x_max.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Largest strain rate used.
    pub gdot_max: f64,
    /// Largest |x| used, x from the current parameters.
    pub x_max: f64,
    /// Smallest φ used.
    pub phi_min: f64,
    /// Largest φ used.
    pub phi_max: f64,
}

/// Indices (ascending) of the points inside `window` under `params`.
#[must_use]
pub fn select<M: ScalingModel + ?Sized>(
    model: &M,
    params: &[f64],
    points: &[DataPoint],
    window: &Window,
) -> Vec<usize> {
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            p.phi >= window.phi_min
                && p.phi <= window.phi_max
                && p.gdot <= window.gdot_max
                && model.scaling_x(params, p.phi, p.gdot).abs() <= window.x_max
        })
        .map(|(i, _)| i)
        .collect()
}

/// How the selection iteration ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Selection {
    /// The refitted parameters select the set they were fitted to.
    Converged {
        /// Fits it took.
        fits: usize,
    },
    /// The set returned to an earlier one: a cycle of `len` sets.
    Cycle {
        /// Number of distinct sets in the cycle.
        len: usize,
    },
    /// Still changing after the maximum number of fits; the last fit is reported.
    MaxIter,
    /// A refit's window lost so many points that the next fit failed (e.g.
    /// 1/zν running away: larger 1/zν → larger |x| → fewer points → looser
    /// 1/zν); the last fit with numbers is reported, flagged by this.
    Diverged,
    /// Even a step damped [`Damping::halvings`] times toward the new
    /// estimates would have moved 1/zν too far or left too few points: the
    /// window has no stable selection at this size. The last fit is
    /// reported, flagged by this.
    Unstable,
    /// The first fit produced no numbers, so no reselection was possible.
    Failed,
    /// Selected once, from another fit's parameters, and fitted without
    /// reselection: Appendix B's procedure (the window of the plain fit with
    /// c₁ = c₂ = 0). Consistent by construction, not by iteration.
    Once,
}

impl Selection {
    /// Whether the selection is self-consistent: converged, or a cycle
    /// whose members all satisfy the window under their own neighbours.
    #[must_use]
    pub fn is_self_consistent(&self) -> bool {
        matches!(
            self,
            Selection::Converged { .. } | Selection::Cycle { .. } | Selection::Once
        )
    }

    /// `converged`, `cycle(2)`, `max_iter`, `diverged`, `unstable`, `failed`, `once`
    /// — the table column.
    #[must_use]
    pub fn label(&self) -> String {
        match self {
            Selection::Converged { .. } => "converged".to_owned(),
            Selection::Cycle { len } => format!("cycle({len})"),
            Selection::MaxIter => "max_iter".to_owned(),
            Selection::Diverged => "diverged".to_owned(),
            Selection::Unstable => "unstable".to_owned(),
            Selection::Failed => "failed".to_owned(),
            Selection::Once => "once".to_owned(),
        }
    }
}

/// One fit of one selected set, with the multi-start bookkeeping.
#[derive(Debug, Clone, PartialEq)]
pub struct Attempt {
    /// The fit.
    pub fit: LmFit,
    /// Starts tried (1 for a single start).
    pub starts: usize,
    /// Starts that reached the same minimum as the best one.
    pub agreed: usize,
}

impl Attempt {
    /// A single-start attempt.
    #[must_use]
    pub fn single(fit: LmFit) -> Self {
        Attempt {
            fit,
            starts: 1,
            agreed: 1,
        }
    }
}

/// Result of the self-consistent loop.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfConsistent {
    /// The chosen fit.
    pub attempt: Attempt,
    /// Indices of the points it used.
    pub selected: Vec<usize>,
    /// How the loop ended.
    pub selection: Selection,
    /// Fits performed.
    pub n_fits: usize,
    /// For a cycle: the largest disagreement between two of its members'
    /// fits, max over φ_J, q, 1/zν of |a − b|/√(σ_a² + σ_b²). A cycle whose
    /// members agree within their errors (≤ 1) flips edge points that do not
    /// matter; one that disagrees has no self-consistent answer. `None`
    /// otherwise (or when fewer than two members have numbers).
    pub cycle_spread: Option<f64>,
}

/// Runs select → fit → reselect, at most `max_fits` fits, starting from
/// `start`, without damping: [`self_consistent_damped`] with
/// [`Damping::NONE`]. `fitter(points, start, iteration)` fits one set;
/// iteration 0 may do a multi-start, later ones start from the previous fit.
pub fn self_consistent<M, F>(
    model: &M,
    points: &[DataPoint],
    window: &Window,
    start: &[f64],
    max_fits: usize,
    fitter: F,
) -> SelfConsistent
where
    M: ScalingModel + ?Sized,
    F: FnMut(&[DataPoint], &[f64], usize) -> Attempt,
{
    self_consistent_damped(
        model,
        points,
        window,
        start,
        max_fits,
        &Damping::NONE,
        fitter,
    )
}

/// When a reselection is damped. The corrected fit needs it: its 1/zν is
/// loose on small windows, a larger 1/zν selects fewer points (|x| grows),
/// which loosens 1/zν further, and the undamped loop runs away to a window
/// too small to fit. A damped step selects with parameters part of the way
/// from the previous selection's toward the new estimates. Damping changes
/// only the path, never the end test: a window is `converged` only when its
/// fit's *own* estimates select the set it was fitted to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damping {
    /// A reselection with fewer than `min_points_per_param · n_free` points
    /// is damped.
    pub min_points_per_param: f64,
    /// A reselection whose 1/zν differs from the one that selected the
    /// current set by more than this many of the fit's standard errors of
    /// 1/zν is damped.
    pub max_step_sigma: f64,
    /// From this fit on (0-based) every step starts at half the way
    /// (under-relaxation), which damps a selection that keeps flipping
    /// between sets; `usize::MAX` never.
    pub relax_after: usize,
    /// Halvings of the step tried before giving up with
    /// [`Selection::Unstable`]; 0 disables damping.
    pub halvings: usize,
}

impl Damping {
    /// No damping: every reselection uses the new estimates as they are.
    pub const NONE: Damping = Damping {
        min_points_per_param: 0.0,
        max_step_sigma: f64::INFINITY,
        relax_after: usize::MAX,
        halvings: 0,
    };
}

/// Whether selecting with `sel_params` is an acceptable step from `prev`
/// (the parameters that selected the current set) given the fit `sol`.
fn step_ok<M: ScalingModel + ?Sized>(
    model: &M,
    damping: &Damping,
    prev: &[f64],
    sel_params: &[f64],
    sol: &super::lm::LmSolution,
    n_free: usize,
    n_new: usize,
) -> bool {
    let enough = n_new as f64 >= damping.min_points_per_param * n_free as f64;
    let small = model.index(super::model::Role::InvZnu).is_none_or(|k| {
        let e = sol.errors[k];
        !(e.is_finite() && e > 0.0) || (sel_params[k] - prev[k]).abs() <= damping.max_step_sigma * e
    });
    enough && small
}

/// Most stalls (a damped step that selects the current set again, so the
/// selection parameters move without a refit) before giving up: each moves
/// at least 2^−halvings of the remaining way, so 20 cover the step.
const MAX_STALLS: usize = 20;

/// The next (set, selection parameters) from the current ones toward the
/// fit's estimates `target` (whose own set is `own`), or `None` when no
/// tried step is acceptable.
#[allow(clippy::too_many_arguments)] // one call site; a struct would only rename them
fn damped_step<M: ScalingModel + ?Sized>(
    model: &M,
    points: &[DataPoint],
    window: &Window,
    damping: &Damping,
    current: (&[usize], &[f64]),
    (own, target): (Vec<usize>, &[f64]),
    sol: &super::lm::LmSolution,
    n_free: usize,
    it: usize,
) -> Option<(Vec<usize>, Vec<f64>)> {
    let (sel, mut from) = (current.0, current.1.to_vec());
    let toward = |from: &[f64], lambda: f64| -> (Vec<usize>, Vec<f64>) {
        let p: Vec<f64> = from
            .iter()
            .zip(target)
            .map(|(a, b)| a + lambda * (b - a))
            .collect();
        (select(model, &p, points, window), p)
    };
    let lambda0 = if it >= damping.relax_after { 0.5 } else { 1.0 };
    let mut cand = if lambda0 < 1.0 {
        toward(&from, lambda0)
    } else {
        (own, target.to_vec())
    };
    let mut lambda_start = lambda0;
    for _ in 0..MAX_STALLS {
        let mut lambda = lambda_start;
        let mut tries = 0;
        while !step_ok(model, damping, &from, &cand.1, sol, n_free, cand.0.len()) {
            if tries == damping.halvings {
                return None;
            }
            tries += 1;
            lambda *= 0.5;
            cand = toward(&from, lambda);
        }
        if cand.0 != sel {
            return Some(cand);
        }
        // The accepted step selects the current set again: move the
        // selection parameters there and step on without a refit, first
        // with the full step (a half step could creep towards a boundary
        // it never crosses).
        from = cand.1;
        cand = (select(model, target, points, window), target.to_vec());
        lambda_start = 1.0;
    }
    None
}

/// [`self_consistent`] with damped reselection (see [`Damping`]).
///
/// After each fit: if its estimates select the set it was fitted to, the
/// loop has converged. Otherwise the next set is selected with the new
/// estimates, or — when that step is too large or leaves too few points —
/// with parameters moved 1/2, 1/4, … of the way there from the ones that
/// selected the current set; if no tried step is acceptable the loop stops
/// as [`Selection::Unstable`]. The next fit always starts from the last
/// fitted estimates.
///
/// Cycle rule (deterministic): among the members of the cycle that have
/// numbers, take the one with the most points; ties go to the lowest χ²_dof,
/// then to the earliest member. More points is preferred because the cycle
/// flips edge points the window admits under some member's own estimates.
pub fn self_consistent_damped<M, F>(
    model: &M,
    points: &[DataPoint],
    window: &Window,
    start: &[f64],
    max_fits: usize,
    damping: &Damping,
    mut fitter: F,
) -> SelfConsistent
where
    M: ScalingModel + ?Sized,
    F: FnMut(&[DataPoint], &[f64], usize) -> Attempt,
{
    let mut params = start.to_vec();
    // The parameters that selected the current set (for the damping test).
    let mut sel_params = start.to_vec();
    let mut sel = select(model, &params, points, window);
    let mut history: Vec<(Vec<usize>, Attempt)> = Vec::new();
    let max_fits = max_fits.max(1);
    for it in 0..max_fits {
        let subset: Vec<DataPoint> = sel.iter().map(|&i| points[i]).collect();
        let attempt = fitter(&subset, &params, it);
        let next = match &attempt.fit.outcome {
            Ok(s) => s.params.clone(),
            Err(_) => {
                if let Some((selected, previous)) = history.pop() {
                    return SelfConsistent {
                        attempt: previous,
                        selected,
                        selection: Selection::Diverged,
                        n_fits: it + 1,
                        cycle_spread: None,
                    };
                }
                return SelfConsistent {
                    attempt,
                    selected: sel,
                    selection: Selection::Failed,
                    n_fits: it + 1,
                    cycle_spread: None,
                };
            }
        };
        params = next;
        let own_sel = select(model, &params, points, window);
        if own_sel == sel {
            return SelfConsistent {
                attempt,
                selected: sel,
                selection: Selection::Converged { fits: it + 1 },
                n_fits: it + 1,
                cycle_spread: None,
            };
        }
        let (new_sel, new_sel_params) = if damping.halvings > 0 {
            let step = attempt.fit.outcome.as_ref().ok().and_then(|sol| {
                damped_step(
                    model,
                    points,
                    window,
                    damping,
                    (&sel, &sel_params),
                    (own_sel, &params),
                    sol,
                    attempt.fit.n_free,
                    it,
                )
            });
            let Some(step) = step else {
                return SelfConsistent {
                    attempt,
                    selected: sel,
                    selection: Selection::Unstable,
                    n_fits: it + 1,
                    cycle_spread: None,
                };
            };
            step
        } else {
            (own_sel, params.clone())
        };
        history.push((sel, attempt));
        if let Some(j) = history.iter().position(|(s, _)| *s == new_sel) {
            let len = history.len() - j;
            let n_fits = history.len();
            let members = history.split_off(j);
            let cycle_spread = spread(model, &members);
            let (selected, attempt) = choose_member(members);
            return SelfConsistent {
                attempt,
                selected,
                selection: Selection::Cycle { len },
                n_fits,
                cycle_spread,
            };
        }
        sel = new_sel;
        sel_params = new_sel_params;
    }
    let n_fits = history.len();
    let (selected, attempt) = history.pop().unwrap_or_else(unreachable_pair);
    SelfConsistent {
        attempt,
        selected,
        selection: Selection::MaxIter,
        n_fits,
        cycle_spread: None,
    }
}

/// Largest pairwise disagreement of the members' φ_J, q and 1/zν in combined
/// standard errors (see [`SelfConsistent::cycle_spread`]).
fn spread<M: ScalingModel + ?Sized>(model: &M, members: &[(Vec<usize>, Attempt)]) -> Option<f64> {
    let sols: Vec<&super::lm::LmSolution> = members
        .iter()
        .filter_map(|(_, a)| a.fit.outcome.as_ref().ok())
        .collect();
    if sols.len() < 2 {
        return None;
    }
    let roles = [
        super::model::Role::PhiJ,
        super::model::Role::Q,
        super::model::Role::InvZnu,
    ];
    let mut worst: f64 = 0.0;
    for (i, a) in sols.iter().enumerate() {
        for b in &sols[i + 1..] {
            for k in roles.iter().filter_map(|&r| model.index(r)) {
                let d = (a.params[k] - b.params[k]).abs();
                let e = a.errors[k].hypot(b.errors[k]);
                // A parameter held fixed has error 0 in both and no difference.
                if d > 0.0 {
                    worst = worst.max(if e > 0.0 { d / e } else { f64::INFINITY });
                }
            }
        }
    }
    Some(worst)
}

/// Placeholder for branches the loop structure rules out (history is never
/// empty after a push); returns a reported failure instead of panicking.
fn unreachable_pair() -> (Vec<usize>, Attempt) {
    (
        Vec::new(),
        Attempt::single(LmFit {
            n_points: 0,
            n_free: 0,
            outcome: Err(FitFailure::BadInput {
                what: "empty selection history",
            }),
        }),
    )
}

fn choose_member(members: Vec<(Vec<usize>, Attempt)>) -> (Vec<usize>, Attempt) {
    let mut best: Option<(Vec<usize>, Attempt)> = None;
    for m in members {
        let Ok(s) = &m.1.fit.outcome else { continue };
        let better = match &best {
            None => true,
            Some((bs, ba)) => {
                let bchi = ba
                    .fit
                    .outcome
                    .as_ref()
                    .map_or(f64::INFINITY, |b| b.chi2_dof);
                m.0.len() > bs.len() || (m.0.len() == bs.len() && s.chi2_dof < bchi)
            }
        };
        if better {
            best = Some(m);
        }
    }
    best.unwrap_or_else(unreachable_pair)
}
