//! The hard-core fits on the selected points: I(φ) with φ_J free, μ(φ)
//! at the I fit's φ_J and the μ(φ) cross-check with φ_J free.

use crate::average::Average;
use crate::fit::small::{Small, linreg, run_lm};
use crate::outcome::Outcome;
use crate::paper;

use super::{
    HardcoreError, HardcoreFit, HardcorePoint, HardcoreResult, HardcoreSettings, MAX_REFITS,
    Quantity, select,
};

/// Fits ln I = ln C + (1/a) ln(φ_J − φ). Parameters (φ_J, a, ln C).
fn fit_i(pts: &[&HardcorePoint], min_p: f64) -> Small {
    let phi: Vec<f64> = pts.iter().map(|p| p.phi).collect();
    let y: Vec<f64> = pts.iter().map(|p| p.i.ln()).collect();
    let e: Vec<f64> = pts.iter().map(|p| p.i_err / p.i).collect();
    let w: Vec<f64> = e.iter().map(|v| v.powi(-2)).collect();
    let phi_max = phi.iter().copied().fold(f64::MIN, f64::max);
    let phi_min = phi.iter().copied().fold(f64::MAX, f64::min);
    // Start: scan φ_J above the data, linear weighted regression of ln I on
    // ln(φ_J − φ) at each, keep the lowest χ². Robust, no guess needed.
    let span = (phi_max - phi_min).max(1e-4);
    let mut best = (f64::INFINITY, [phi_max + span, 0.5, 0.0]);
    // φ_J − φ_max from 10⁻³ to ~20 times the φ span, in 4 % steps.
    for k in 1..=250 {
        let pj = phi_max + span * 1e-3 * (1.04_f64).powi(k);
        let x: Vec<f64> = phi.iter().map(|f| (pj - f).ln()).collect();
        if let Some((b0, b1, chi2)) = linreg(&x, &y, &w)
            && chi2 < best.0
            && b1 > 0.0
        {
            best = (chi2, [pj, 1.0 / b1, b0]);
        }
    }
    // Below the data (φ_J ≤ φ) the law is undefined; clamping u gives a huge
    // residual, so MINPACK rejects such a step rather than seeing NaN.
    let model = |k: usize, p: &[f64], j: &mut [f64]| -> f64 {
        let (pj, a, lnc) = (p[0], p[1], p[2]);
        let u = (pj - phi[k]).max(1e-300);
        j[0] = 1.0 / (a * u);
        j[1] = -u.ln() / (a * a);
        j[2] = 1.0;
        lnc + u.ln() / a
    };
    at_wall(run_lm(&model, &y, &e, &best.1, min_p), 0, phi_max)
}

/// Fits μ = μ_J + C_μ (φ_J − φ)^{ων} at fixed φ_J. Parameters (μ_J, C_μ, ων).
fn fit_mu(pts: &[&HardcorePoint], phi_j: f64, min_p: f64) -> Small {
    let u: Vec<f64> = pts.iter().map(|p| (phi_j - p.phi).max(1e-300)).collect();
    let y: Vec<f64> = pts.iter().map(|p| p.mu).collect();
    let e: Vec<f64> = pts.iter().map(|p| p.mu_err).collect();
    let w: Vec<f64> = e.iter().map(|v| v.powi(-2)).collect();
    // Start: scan ων, μ_J and C_μ are linear given ων.
    let mut best = (f64::INFINITY, [y[0], 0.0, 1.0]);
    for k in 1..=120 {
        let on = 0.05 * f64::from(k);
        let x: Vec<f64> = u.iter().map(|v| v.powf(on)).collect();
        if let Some((b0, b1, chi2)) = linreg(&x, &y, &w)
            && chi2 < best.0
        {
            best = (chi2, [b0, b1, on]);
        }
    }
    let model = |k: usize, p: &[f64], j: &mut [f64]| -> f64 {
        let (muj, cmu, on) = (p[0], p[1], p[2]);
        let t = u[k].powf(on);
        j[0] = 1.0;
        j[1] = t;
        j[2] = cmu * t * u[k].ln();
        muj + cmu * t
    };
    run_lm(&model, &y, &e, &best.1, min_p)
}

/// Marks a converged fit whose exponent cannot be the law's as
/// [`Outcome::Implausible`] (the project's rule: an exponent of the wrong sign is never
/// a result): a ≤ 0 would make I grow towards φ_J instead of vanishing
/// there, ων ≤ 0 would keep μ from tending to μ_J there. φ_J above every fitted φ is
/// the law's own domain (φ < φ_J), not a defect: the I fit recovers φ_J
/// from points ending 0.017 below it (test
/// `hardcore_start_reaches_a_phij_far_above_the_data`), and a φ_J at the
/// highest fitted φ is a wall ([`at_wall`]) or dropped points.
pub(super) fn judge(fit: &mut HardcoreFit) {
    if fit.outcome.is_ok() && (fit.exponent.is_nan() || fit.exponent <= 0.0) {
        let (name, why) = match fit.quantity {
            Quantity::I | Quantity::IPaperWindow => {
                ("a", "I = C(φ_J − φ)^{1/a} would not vanish at φ_J")
            }
            Quantity::Mu | Quantity::MuFree => ("ων", "μ(φ) would not tend to μ_J at φ_J"),
        };
        fit.outcome = Outcome::Implausible(format!(
            "{name} = {:.3} has the wrong sign: {why}",
            fit.exponent
        ));
    }
}

/// A φ_J that ran onto the highest fitted φ sits on the clamp's wall (u ≈ 0
/// there), not at a minimum: its "converged" numbers and tiny errors are
/// meaningless, so the fit is reported as failed.
fn at_wall(mut fit: Small, k_phi_j: usize, phi_max: f64) -> Small {
    if fit.outcome.is_ok() && fit.params[k_phi_j] - phi_max <= 1e-9 {
        fit.outcome = Outcome::Failed(format!(
            "φ_J = {:.6} ran onto the highest fitted φ = {phi_max}: a boundary, not a minimum",
            fit.params[k_phi_j]
        ));
    }
    fit
}

/// Selection, I fit, μ fit: the whole hardcore stage on averages.
///
/// # Errors
/// Bad settings only; empty selections come back as [`Outcome::Empty`].
pub fn analyse(avgs: &[Average], s: &HardcoreSettings) -> Result<HardcoreResult, HardcoreError> {
    let mut points = select(avgs, s)?;
    if !points.iter().any(|p| p.hardcore) {
        let why = if points.is_empty() {
            "no state points".to_owned()
        } else {
            format!(
                "none of the {} φ has a B_p plateau over its lowest rates (χ² test, at least {} rates where available)",
                points.len(),
                s.min_plateau
            )
        };
        return Ok(HardcoreResult {
            points,
            fits: Vec::new(),
            not_reached: Some(why),
        });
    }
    let mut fit_row_i = HardcoreFit::empty(Quantity::I, Outcome::Empty(String::new()));
    let mut phi_j = f64::NAN;
    let mut phi_j_err = f64::NAN;
    for _ in 0..=MAX_REFITS {
        let used: Vec<&HardcorePoint> = points.iter().filter(|p| p.selected).collect();
        if used.len() < 4 {
            let why = empty_reason(&points, used.len());
            fit_row_i = HardcoreFit::empty(Quantity::I, Outcome::Empty(why));
            break;
        }
        let fit = fit_i(&used, s.min_p_value);
        fit_row_i = HardcoreFit::empty(Quantity::I, fit.outcome.clone());
        fill_range(&mut fit_row_i, &used);
        if !fit.outcome.is_ok() {
            break;
        }
        let pj = fit.params[0];
        phi_j = pj;
        phi_j_err = fit.errs[0];
        set_i_numbers(&mut fit_row_i, &fit);
        // Drop hard-core points at or above the fitted φ_J and refit.
        let mut dropped = false;
        for p in points.iter_mut().filter(|p| p.selected && p.phi >= pj) {
            p.selected = false;
            p.reason = format!("φ = {} at or above the fitted φ_J = {pj:.5}", p.phi);
            dropped = true;
        }
        if !dropped {
            break;
        }
    }
    judge(&mut fit_row_i);
    let used: Vec<&HardcorePoint> = points.iter().filter(|p| p.selected).collect();
    let mut fit_row_mu = if !fit_row_i.outcome.is_ok() {
        HardcoreFit::empty(
            Quantity::Mu,
            Outcome::Empty(format!(
                "no φ_J from the I fit: {}",
                fit_row_i.outcome.reason()
            )),
        )
    } else if used.len() < 4 {
        HardcoreFit::empty(
            Quantity::Mu,
            Outcome::Empty(empty_reason(&points, used.len())),
        )
    } else {
        mu_row(&used, phi_j, phi_j_err, s.min_p_value)
    };
    judge(&mut fit_row_mu);
    fill_range(&mut fit_row_mu, &used);
    let mut fit_row_free = if fit_row_mu.outcome.is_ok() && used.len() >= 5 {
        mu_free_row(&used, &fit_row_mu, s.min_p_value)
    } else {
        HardcoreFit::empty(
            Quantity::MuFree,
            Outcome::Empty(if fit_row_mu.outcome.is_ok() {
                format!("{} points: 4 parameters need >= 5", used.len())
            } else {
                format!(
                    "no fixed-φ_J μ fit to start from: {}",
                    fit_row_mu.outcome.reason()
                )
            }),
        )
    };
    judge(&mut fit_row_free);
    fill_range(&mut fit_row_free, &used);
    let paper_window = paper_window_row(&points, s.min_p_value);
    Ok(HardcoreResult {
        points,
        fits: vec![fit_row_i, fit_row_mu, fit_row_free, paper_window],
        not_reached: None,
    })
}

/// μ = μ_J + C_μ (φ_J − φ)^{ων} with (μ_J, C_μ, ων, φ_J) all free, started
/// from the fixed-φ_J fit.
fn mu_free_row(used: &[&HardcorePoint], fixed: &HardcoreFit, min_p: f64) -> HardcoreFit {
    let phi: Vec<f64> = used.iter().map(|p| p.phi).collect();
    let y: Vec<f64> = used.iter().map(|p| p.mu).collect();
    let e: Vec<f64> = used.iter().map(|p| p.mu_err).collect();
    let model = |k: usize, p: &[f64], j: &mut [f64]| -> f64 {
        let (muj, cmu, on, pj) = (p[0], p[1], p[2], p[3]);
        // Clamped as in the I fit: φ_J below a point is a wall, not a NaN.
        let u = (pj - phi[k]).max(1e-300);
        let t = u.powf(on);
        j[0] = 1.0;
        j[1] = t;
        j[2] = cmu * t * u.ln();
        j[3] = cmu * on * t / u;
        muj + cmu * t
    };
    let start = [fixed.mu_j, fixed.amplitude, fixed.exponent, fixed.phi_j];
    let phi_max = phi.iter().copied().fold(f64::MIN, f64::max);
    let fit = at_wall(run_lm(&model, &y, &e, &start, min_p), 3, phi_max);
    let mut row = HardcoreFit::empty(Quantity::MuFree, fit.outcome.clone());
    if fit.outcome.is_ok() {
        row.mu_j = fit.params[0];
        row.mu_j_err = fit.errs[0];
        row.amplitude = fit.params[1];
        row.amplitude_err = fit.errs[1];
        row.exponent = fit.params[2];
        row.exponent_err = fit.errs[2];
        row.phi_j = fit.params[3];
        row.phi_j_err = fit.errs[3];
        row.chi2_dof = fit.chi2_dof;
    }
    row
}

fn fill_range(row: &mut HardcoreFit, used: &[&HardcorePoint]) {
    row.n_points = used.len();
    if !used.is_empty() {
        row.phi_min = used.iter().map(|p| p.phi).fold(f64::MAX, f64::min);
        row.phi_max = used.iter().map(|p| p.phi).fold(f64::MIN, f64::max);
        row.i_used = (
            used.iter().map(|p| p.i).fold(f64::MAX, f64::min),
            used.iter().map(|p| p.i).fold(f64::MIN, f64::max),
        );
    }
}

/// The `I` law fitted on the selected points with I ≤ the paper's 10⁻²
/// only (one pass: φ_J from this fit is not fed back into the selection);
/// empty, with the count and the smallest I, when fewer than four points
/// lie there.
fn paper_window_row(points: &[HardcorePoint], min_p: f64) -> HardcoreFit {
    let used: Vec<&HardcorePoint> = points
        .iter()
        .filter(|p| p.selected && p.i <= paper::HARDCORE_I_MAX)
        .collect();
    if used.len() < 4 {
        let smallest = points
            .iter()
            .filter(|p| p.hardcore)
            .map(|p| p.i)
            .fold(f64::NAN, f64::min);
        let mut row = HardcoreFit::empty(
            Quantity::IPaperWindow,
            Outcome::Empty(format!(
                "{} hard-core point{} with I ≤ {} (need >= 4); the smallest I on a plateau is {smallest:.3}",
                used.len(),
                if used.len() == 1 { "" } else { "s" },
                paper::HARDCORE_I_MAX
            )),
        );
        fill_range(&mut row, &used);
        return row;
    }
    let fit = fit_i(&used, min_p);
    let mut row = HardcoreFit::empty(Quantity::IPaperWindow, fit.outcome.clone());
    fill_range(&mut row, &used);
    if fit.outcome.is_ok() {
        set_i_numbers(&mut row, &fit);
    }
    judge(&mut row);
    row
}

/// An I-law row's numbers from its fit (φ_J, a, ln C): β = 2/a and C = e^{ln C}
/// with their errors.
fn set_i_numbers(row: &mut HardcoreFit, fit: &Small) {
    let (pj, a, lnc) = (fit.params[0], fit.params[1], fit.params[2]);
    row.phi_j = pj;
    row.phi_j_err = fit.errs[0];
    row.exponent = a;
    row.exponent_err = fit.errs[1];
    row.amplitude = lnc.exp();
    row.amplitude_err = lnc.exp() * fit.errs[2];
    row.beta = 2.0 / a;
    row.beta_err = 2.0 * fit.errs[1] / (a * a);
    row.chi2_dof = fit.chi2_dof;
}

fn mu_row(used: &[&HardcorePoint], phi_j: f64, phi_j_err: f64, min_p: f64) -> HardcoreFit {
    let fit = fit_mu(used, phi_j, min_p);
    let mut row = HardcoreFit::empty(Quantity::Mu, fit.outcome.clone());
    if !fit.outcome.is_ok() {
        return row;
    }
    // φ_J uncertainty: refit at φ_J ± σ and take the central difference.
    let (mut d_on, mut d_muj) = (0.0, 0.0);
    if phi_j_err.is_finite() && phi_j_err > 0.0 {
        let up = fit_mu(used, phi_j + phi_j_err, min_p);
        let dn = fit_mu(
            used,
            (phi_j - phi_j_err).max(used.iter().map(|p| p.phi).fold(f64::MIN, f64::max) + 1e-12),
            min_p,
        );
        if up.outcome.is_ok() && dn.outcome.is_ok() {
            d_on = 0.5 * (up.params[2] - dn.params[2]);
            d_muj = 0.5 * (up.params[0] - dn.params[0]);
        }
    }
    row.phi_j = phi_j;
    row.phi_j_err = phi_j_err;
    row.mu_j = fit.params[0];
    row.mu_j_err = fit.errs[0].hypot(d_muj);
    row.amplitude = fit.params[1];
    row.amplitude_err = fit.errs[1];
    row.exponent = fit.params[2];
    row.exponent_err = fit.errs[2].hypot(d_on);
    row.chi2_dof = fit.chi2_dof;
    row
}

fn empty_reason(points: &[HardcorePoint], n_used: usize) -> String {
    if points.is_empty() {
        return "no state points".into();
    }
    let hc = points.iter().filter(|p| p.hardcore).count();
    format!(
        "{n_used} usable hard-core points (need >= 4 for 3 parameters + 1 dof): \
         {hc} of {} φ pass the B_p γ̇-independence rule, {n_used} inside the I window and below φ_J",
        points.len()
    )
}
