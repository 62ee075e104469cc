//! μ(γ̇) at φ ≈ φ_J: μ = h₁ + h₂ γ̇^{ω/z} (paper Eq. (38), Fig.
//! sop-vs-gdot).
//!
//! # Which φ
//!
//! The target φ is [`MuAtPhiJSettings::phi`] when set (the paper used 0.8434),
//! otherwise the fitted φ_J the stage passes in. Of the chosen N (settings, or
//! the N with the most state points), the simulated φ nearest the target is
//! used if it lies within `max_dphi` of it and has at least
//! [`MIN_POINTS`] usable γ̇ (≤ `gdot_max` when set); otherwise the result is
//! an explained empty one. Ties in distance go to the lower φ.
//!
//! # Fit
//!
//! All three of h₁, h₂, ω/z are free; the start scans ω/z on a grid with h₁, h₂
//! from the linear least-squares solution at each ω/z, so no guess is needed.
//! μ errors are the averages' jackknife `mu_err`, which keeps the strong
//! p–σ correlation; without it they are propagated as if uncorrelated
//! ([`crate::average::mu_of`]), an upper bound.

use crate::average::Average;
use crate::average::{main_n, mu_with_err};
use crate::fit::small::{Small, linreg, run_lm};
use crate::outcome::Outcome;

/// Three parameters and at least one degree of freedom.
pub const MIN_POINTS: usize = 4;

/// Bad settings: the only error of this module.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MuAtPhiJError {
    /// A settings field out of range.
    #[error("mu_at_phiJ settings: field `{field}` = {value}: {reason}")]
    Settings {
        /// Field name as in the `[mu_at_phiJ]` table.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// Why.
        reason: &'static str,
    },
}

/// Settings; `Default` follows the paper (φ nearest the fitted φ_J).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct MuAtPhiJSettings {
    /// Fixed target φ; `None` (0 in a config file) = the fitted φ_J given to
    /// [`analyse`].
    #[cfg_attr(feature = "serde", serde(with = "crate::settings_serde::zero_is_none"))]
    pub phi: Option<f64>,
    /// Largest |φ − target| accepted.
    pub max_dphi: f64,
    /// Only γ̇ ≤ this; `None` (0 in a config file) = all.
    #[cfg_attr(feature = "serde", serde(with = "crate::settings_serde::zero_is_none"))]
    pub gdot_max: Option<f64>,
    /// System size; `None` (0 in a config file) = the N with the most state
    /// points.
    #[cfg_attr(feature = "serde", serde(with = "crate::settings_serde::zero_is_none"))]
    pub n: Option<u64>,
    /// Smallest χ² p-value of a result ([`crate::gof`]).
    pub min_p_value: f64,
}

impl Default for MuAtPhiJSettings {
    fn default() -> Self {
        Self {
            phi: None,
            max_dphi: 1e-3,
            gdot_max: None,
            n: None,
            min_p_value: crate::gof::DEFAULT_MIN_P_VALUE,
        }
    }
}

impl MuAtPhiJSettings {
    /// # Errors
    /// [`MuAtPhiJError::Settings`] naming the field.
    pub fn validate(&self) -> Result<(), MuAtPhiJError> {
        let bad = |field, value, reason| {
            Err(MuAtPhiJError::Settings {
                field,
                value,
                reason,
            })
        };
        if let Some(phi) = self.phi
            && !(phi.is_finite() && phi > 0.0 && phi < 1.0)
        {
            return bad("phi", phi, "must be in (0, 1)");
        }
        if !(self.max_dphi.is_finite() && self.max_dphi >= 0.0) {
            return bad("max_dphi", self.max_dphi, "must be finite and >= 0");
        }
        if !crate::gof::valid_min_p(self.min_p_value) {
            return bad(
                "min_p_value",
                self.min_p_value,
                "must be a probability in (0, 1)",
            );
        }
        if let Some(g) = self.gdot_max
            && !(g.is_finite() && g > 0.0)
        {
            return bad("gdot_max", g, "must be finite and > 0");
        }
        Ok(())
    }
}

/// One μ(γ̇) point of the chosen φ (the figure's data).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuPoint {
    /// Strain rate.
    pub gdot: f64,
    /// μ = σ/p.
    pub mu: f64,
    /// Its standard error.
    pub mu_err: f64,
}

/// The row of `mu_at_phiJ.csv` plus the points. Numbers NaN unless ok.
#[derive(Debug, Clone, PartialEq)]
pub struct MuAtPhiJ {
    /// The φ aimed at.
    pub phi_target: f64,
    /// `settings` or `fitted_phiJ`.
    pub phi_source: &'static str,
    /// The simulated φ used (NaN if none).
    pub phi: f64,
    /// System size used (0 if none).
    pub n: u64,
    /// h₁ = μ(φ_J, γ̇ → 0).
    pub h1: f64,
    /// Its standard error.
    pub h1_err: f64,
    /// h₂.
    pub h2: f64,
    /// Its standard error.
    pub h2_err: f64,
    /// ω/z.
    pub omega_z: f64,
    /// Its standard error.
    pub omega_z_err: f64,
    /// χ² per degree of freedom.
    pub chi2_dof: f64,
    /// Points fitted.
    pub n_points: usize,
    /// μ(γ̇) at `phi`, ascending γ̇.
    pub points: Vec<MuPoint>,
    /// Status and reason.
    pub outcome: Outcome,
}

/// Picks the φ, fits μ(γ̇). `fitted_phi_j` is used when settings give no φ.
///
/// # Errors
/// Bad settings only; missing data give [`Outcome::Empty`].
pub fn analyse(
    avgs: &[Average],
    s: &MuAtPhiJSettings,
    fitted_phi_j: Option<f64>,
) -> Result<MuAtPhiJ, MuAtPhiJError> {
    s.validate()?;
    let (target, source) = match (s.phi, fitted_phi_j) {
        (Some(p), _) => (p, "settings"),
        (None, Some(p)) if p.is_finite() => (p, "fitted_phiJ"),
        _ => (f64::NAN, "fitted_phiJ"),
    };
    let mut out = MuAtPhiJ {
        phi_target: target,
        phi_source: source,
        phi: f64::NAN,
        n: 0,
        h1: f64::NAN,
        h1_err: f64::NAN,
        h2: f64::NAN,
        h2_err: f64::NAN,
        omega_z: f64::NAN,
        omega_z_err: f64::NAN,
        chi2_dof: f64::NAN,
        n_points: 0,
        points: Vec::new(),
        outcome: Outcome::Ok,
    };
    if !target.is_finite() {
        out.outcome = Outcome::Empty("no φ set in settings and no fitted φ_J available".into());
        return Ok(out);
    }
    let Some(n) = s.n.or_else(|| main_n(avgs)) else {
        out.outcome = Outcome::Empty("no state points".into());
        return Ok(out);
    };
    out.n = n;
    let usable = |a: &&Average| {
        a.n == n
            && a.gdot.is_finite()
            && a.gdot > 0.0
            && s.gdot_max.is_none_or(|g| a.gdot <= g)
            && a.p > 0.0
            && a.p_err > 0.0
            && a.sigma.is_finite()
            && a.sigma_err > 0.0
            && a.phi.is_finite()
    };
    // Nearest φ among those with enough points; ties → lower φ.
    let mut phis: Vec<f64> = avgs.iter().filter(usable).map(|a| a.phi).collect();
    phis.sort_by(f64::total_cmp);
    phis.dedup();
    let count = |phi: f64| {
        avgs.iter()
            .filter(usable)
            .filter(|a| a.phi.to_bits() == phi.to_bits())
            .count()
    };
    let nearest = phis
        .iter()
        .copied()
        .filter(|&p| count(p) >= MIN_POINTS)
        .min_by(|a, b| (a - target).abs().total_cmp(&(b - target).abs()));
    let Some(phi) = nearest else {
        out.outcome = Outcome::Empty(format!(
            "no φ of N = {n} has >= {MIN_POINTS} usable γ̇{}",
            s.gdot_max.map(|g| format!(" <= {g}")).unwrap_or_default()
        ));
        return Ok(out);
    };
    if (phi - target).abs() > s.max_dphi {
        out.outcome = Outcome::Empty(format!(
            "nearest φ with >= {MIN_POINTS} γ̇ is {phi}, |φ − {target:.5}| = {:.2e} > max_dphi {}",
            (phi - target).abs(),
            s.max_dphi
        ));
        return Ok(out);
    }
    out.phi = phi;
    let mut rows: Vec<&Average> = avgs
        .iter()
        .filter(usable)
        .filter(|a| a.phi.to_bits() == phi.to_bits())
        .collect();
    rows.sort_by(|a, b| a.gdot.total_cmp(&b.gdot));
    out.points = rows
        .iter()
        .map(|a| {
            let (mu, mu_err) = mu_with_err(a);
            MuPoint {
                gdot: a.gdot,
                mu,
                mu_err,
            }
        })
        .collect();
    out.n_points = out.points.len();
    let fit = fit_mu_gdot(&out.points, s.min_p_value);
    out.outcome = fit.outcome.clone();
    if fit.outcome.is_ok() {
        out.h1 = fit.params[0];
        out.h1_err = fit.errs[0];
        out.h2 = fit.params[1];
        out.h2_err = fit.errs[1];
        out.omega_z = fit.params[2];
        out.omega_z_err = fit.errs[2];
        out.chi2_dof = fit.chi2_dof;
    }
    Ok(out)
}

/// μ = h₁ + h₂ γ̇^{ω/z}; parameters (h₁, h₂, ω/z).
fn fit_mu_gdot(pts: &[MuPoint], min_p: f64) -> Small {
    let lg: Vec<f64> = pts.iter().map(|p| p.gdot.ln()).collect();
    let y: Vec<f64> = pts.iter().map(|p| p.mu).collect();
    let e: Vec<f64> = pts.iter().map(|p| p.mu_err).collect();
    let w: Vec<f64> = e.iter().map(|v| v.powi(-2)).collect();
    let mut best = (f64::INFINITY, [y[0], 0.0, 0.35]);
    for k in 1..=150 {
        let wz = 0.01 * f64::from(k);
        let x: Vec<f64> = lg.iter().map(|l| (wz * l).exp()).collect();
        if let Some((b0, b1, chi2)) = linreg(&x, &y, &w)
            && chi2 < best.0
        {
            best = (chi2, [b0, b1, wz]);
        }
    }
    let model = |k: usize, p: &[f64], j: &mut [f64]| -> f64 {
        let t = (p[2] * lg[k]).exp();
        j[0] = 1.0;
        j[1] = t;
        j[2] = p[1] * t * lg[k];
        p[0] + p[1] * t
    };
    run_lm(&model, &y, &e, &best.1, min_p)
}
