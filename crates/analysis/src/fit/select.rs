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
    /// The first fit produced no numbers, so no reselection was possible.
    Failed,
}

impl Selection {
    /// Whether the selection is self-consistent: converged, or a cycle
    /// whose members all satisfy the window under their own neighbours.
    #[must_use]
    pub fn is_self_consistent(&self) -> bool {
        matches!(self, Selection::Converged { .. } | Selection::Cycle { .. })
    }

    /// `converged`, `cycle(2)`, `max_iter`, `diverged`, `failed` — the table column.
    #[must_use]
    pub fn label(&self) -> String {
        match self {
            Selection::Converged { .. } => "converged".to_owned(),
            Selection::Cycle { len } => format!("cycle({len})"),
            Selection::MaxIter => "max_iter".to_owned(),
            Selection::Diverged => "diverged".to_owned(),
            Selection::Failed => "failed".to_owned(),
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
}

/// Runs select → fit → reselect, at most `max_fits` fits, starting from
/// `start`. `fitter(points, start, iteration)` fits one set; iteration 0 may
/// do a multi-start, later ones start from the previous fit.
///
/// Cycle rule (deterministic): among the members of the cycle that have
/// numbers, take the one with the most points; ties go to the lowest χ²_dof,
/// then to the earliest member. More points is preferred because the cycle
/// flips edge points the window admits under some member's own estimates.
pub fn self_consistent<M, F>(
    model: &M,
    points: &[DataPoint],
    window: &Window,
    start: &[f64],
    max_fits: usize,
    mut fitter: F,
) -> SelfConsistent
where
    M: ScalingModel + ?Sized,
    F: FnMut(&[DataPoint], &[f64], usize) -> Attempt,
{
    let mut params = start.to_vec();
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
                    };
                }
                return SelfConsistent {
                    attempt,
                    selected: sel,
                    selection: Selection::Failed,
                    n_fits: it + 1,
                };
            }
        };
        params = next;
        let new_sel = select(model, &params, points, window);
        history.push((sel, attempt));
        if new_sel == history[history.len() - 1].0 {
            let (selected, attempt) = history.pop().unwrap_or_else(unreachable_pair);
            return SelfConsistent {
                attempt,
                selected,
                selection: Selection::Converged { fits: it + 1 },
                n_fits: it + 1,
            };
        }
        if let Some(j) = history.iter().position(|(s, _)| *s == new_sel) {
            let len = history.len() - j;
            let n_fits = history.len();
            let members = history.split_off(j);
            let (selected, attempt) = choose_member(members);
            return SelfConsistent {
                attempt,
                selected,
                selection: Selection::Cycle { len },
                n_fits,
            };
        }
        sel = new_sel;
    }
    let n_fits = history.len();
    let (selected, attempt) = history.pop().unwrap_or_else(unreachable_pair);
    SelfConsistent {
        attempt,
        selected,
        selection: Selection::MaxIter,
        n_fits,
    }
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
