//! `[fits]` of pipeline.toml, the one settings table of the three scaling
//! fits (`fits_plain`, and as their `fits` field `fits_corrected` and
//! `logcorr`), and the averages it selects for them: one system size, the
//! rows the one exclusion rule keeps.

use serde::{Deserialize, Serialize};

use super::names;
use crate::analysis::average::{Average, main_n};
use crate::analysis::fit::lm::LmSettings;
use crate::analysis::fit::model::InitialGuess;
use crate::analysis::fit::scan::ScanSettings;
use crate::pipeline::stages::{Context, StageError};
use crate::store::Table;

/// `[fits]` in pipeline.toml, shared by `fits_plain` and `fits_corrected`.
/// Defaults: the paper's grid and φ window, its final exponents as starts
/// (Table I), a₀ from the data, MINPACK's tolerances.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitsSettings {
    /// γ̇_max of the windows.
    pub gdot_max: Vec<f64>,
    /// x_max of the windows.
    pub x_max: Vec<f64>,
    /// Smallest φ fitted.
    pub phi_min: f64,
    /// Largest φ fitted.
    pub phi_max: f64,
    /// φ_J start.
    pub phi_j: f64,
    /// q start.
    pub q: f64,
    /// 1/zν start.
    pub inv_znu: f64,
    /// ω/z start of the corrected fit (one of its starts).
    pub omega_z: f64,
    /// a₀ start; absent = from the data (log-space polynomial fit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub a0: Option<f64>,
    /// Most fits in one self-consistent selection.
    pub max_fits: usize,
    /// Extra ω/z starts of the corrected fit.
    pub omega_starts: Vec<f64>,
    /// Bracket `[lo, hi]` of the χ² profile over ω/z that seeds one start.
    pub omega_profile: [f64; 2],
    /// ω/z outside `[lo, hi]` is flagged unresolved.
    pub omega_plausible: [f64; 2],
    /// Starts agree when their χ² differ by at most this.
    pub agree_chi2: f64,
    /// MINPACK `ftol`.
    pub ftol: f64,
    /// MINPACK `xtol`.
    pub xtol: f64,
    /// MINPACK `gtol`.
    pub gtol: f64,
    /// Evaluation budget factor: `patience·(n_free + 1)` evaluations.
    pub patience: usize,
    /// System size fitted; 0 = the campaign's main N (the one with the most
    /// state points, ties → the larger). The paper fits one N: other sizes
    /// belong to the finite-size stage, and at φ ≈ φ_J a small N is off by
    /// far more than the errors.
    pub n: u64,
    /// Fit the averages the exclusion rule leaves out (not steady, or no
    /// blocking plateau) as well. Off by default: a run still relaxing is
    /// not a steady-state point, and an error without a plateau is a lower
    /// bound.
    pub include_unsteady: bool,
    /// The narrower-φ-window check (paper l. 409): each result window is
    /// refitted with this fraction of the φ span cut from either end (0.25:
    /// the middle half); the `*_narrow` columns, audited by `stability`.
    pub narrow_phi_fraction: f64,
    /// A window whose χ² p-value at its degrees of freedom is below this
    /// is `poor_fit`: shown, never a result.
    pub min_p_value: f64,
}

impl Default for FitsSettings {
    fn default() -> Self {
        let d = ScanSettings::default();
        FitsSettings {
            gdot_max: d.gdot_max,
            x_max: d.x_max,
            phi_min: d.phi_min,
            phi_max: d.phi_max,
            phi_j: d.guess.phi_j,
            q: d.guess.q,
            inv_znu: d.guess.inv_znu,
            omega_z: d.guess.omega_z,
            a0: d.guess.a0,
            max_fits: d.max_fits,
            omega_starts: d.omega_starts,
            omega_profile: [d.omega_profile.0, d.omega_profile.1],
            omega_plausible: [d.omega_plausible.0, d.omega_plausible.1],
            agree_chi2: d.agree_chi2,
            ftol: d.lm.ftol,
            xtol: d.lm.xtol,
            gtol: d.lm.gtol,
            patience: d.lm.patience,
            n: 0,
            include_unsteady: false,
            narrow_phi_fraction: 0.25,
            min_p_value: d.min_p_value,
        }
    }
}

impl FitsSettings {
    /// The analysis crate's settings.
    #[must_use]
    pub fn scan(&self) -> ScanSettings {
        ScanSettings {
            gdot_max: self.gdot_max.clone(),
            x_max: self.x_max.clone(),
            phi_min: self.phi_min,
            phi_max: self.phi_max,
            guess: InitialGuess {
                phi_j: self.phi_j,
                q: self.q,
                inv_znu: self.inv_znu,
                omega_z: self.omega_z,
                a0: self.a0,
            },
            lm: LmSettings {
                ftol: self.ftol,
                xtol: self.xtol,
                gtol: self.gtol,
                patience: self.patience,
                ..LmSettings::default()
            },
            max_fits: self.max_fits,
            omega_starts: self.omega_starts.clone(),
            omega_profile: (self.omega_profile[0], self.omega_profile[1]),
            omega_plausible: (self.omega_plausible[0], self.omega_plausible[1]),
            agree_chi2: self.agree_chi2,
            min_p_value: self.min_p_value,
        }
    }

    /// Range checks; messages name the field.
    pub fn check(&self) -> Result<(), String> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if self.gdot_max.is_empty() || !self.gdot_max.iter().all(|g| pos(*g)) {
            return Err("gdot_max: need at least one value, each finite and > 0".into());
        }
        if self.x_max.is_empty() || !self.x_max.iter().all(|x| pos(*x)) {
            return Err("x_max: need at least one value, each finite and > 0".into());
        }
        if !(self.phi_min.is_finite() && self.phi_max.is_finite() && self.phi_min < self.phi_max) {
            return Err(format!(
                "phi_min = {} must be < phi_max = {}",
                self.phi_min, self.phi_max
            ));
        }
        for (name, v) in [
            ("phi_j", self.phi_j),
            ("q", self.q),
            ("inv_znu", self.inv_znu),
            ("omega_z", self.omega_z),
        ] {
            if !v.is_finite() {
                return Err(format!("{name} = {v} must be finite"));
            }
        }
        if !pos(self.inv_znu) {
            return Err(format!("inv_znu = {} must be > 0", self.inv_znu));
        }
        if self.a0.is_some_and(|a| !a.is_finite()) {
            return Err("a0 must be finite".into());
        }
        if self.max_fits == 0 {
            return Err("max_fits must be >= 1".into());
        }
        if !self.omega_starts.iter().all(|w| w.is_finite()) {
            return Err("omega_starts: every value must be finite".into());
        }
        for (name, [lo, hi]) in [
            ("omega_profile", self.omega_profile),
            ("omega_plausible", self.omega_plausible),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(format!("{name} = [{lo}, {hi}] must be finite with lo < hi"));
            }
        }
        if !(self.narrow_phi_fraction.is_finite()
            && self.narrow_phi_fraction > 0.0
            && self.narrow_phi_fraction < 0.5)
        {
            return Err(format!(
                "narrow_phi_fraction = {} must lie in (0, 0.5)",
                self.narrow_phi_fraction
            ));
        }
        if !crate::analysis::gof::valid_min_p(self.min_p_value) {
            return Err(format!(
                "min_p_value = {} must be a probability in (0, 1)",
                self.min_p_value
            ));
        }
        if !(self.agree_chi2.is_finite() && self.agree_chi2 >= 0.0) {
            return Err(format!(
                "agree_chi2 = {} must be finite and >= 0",
                self.agree_chi2
            ));
        }
        self.scan().lm.validate().map_err(|e| e.to_string())
    }
}

/// The averages a scaling fit sees: one system size, the rows the one
/// exclusion rule keeps (unless `include_unsteady`), with what was left out
/// for the metadata.
pub(crate) struct FitData {
    /// The rows fitted.
    pub(crate) rows: Vec<Average>,
    /// Their N (0 when there are no averages).
    pub(crate) n: u64,
    /// Rows of other N left out.
    pub(crate) other_n: usize,
    /// Rows of this N left out as not steady.
    pub(crate) unsteady: usize,
    /// Rows of this N left out for want of a blocking plateau.
    pub(crate) no_plateau: usize,
}

impl FitData {
    /// Reads `averages` and keeps N = `s.n` (0: the main N) and, unless
    /// `s.include_unsteady`, the rows the exclusion rule keeps.
    pub(crate) fn read(ctx: &Context<'_>, s: &FitsSettings) -> Result<Self, StageError> {
        let t = ctx.table(names::AVERAGES)?;
        let all = ctx.averages()?;
        let flags = super::usable_flags(t).map_err(|e| ctx.table_error(e))?;
        Ok(Self::select(&all, &flags, s.n, s.include_unsteady))
    }

    /// The selection of [`FitData::read`] on rows already parsed.
    pub(crate) fn select(
        all: &[Average],
        flags: &[Option<crate::analysis::average::Exclusion>],
        n: u64,
        include_unsteady: bool,
    ) -> Self {
        use crate::analysis::average::Exclusion;
        let n = if n > 0 { n } else { main_n(all).unwrap_or(0) };
        let mut out = FitData {
            rows: Vec::new(),
            n,
            other_n: 0,
            unsteady: 0,
            no_plateau: 0,
        };
        for (a, f) in all.iter().zip(flags) {
            if a.n != n {
                out.other_n += 1;
                continue;
            }
            match f {
                Some(Exclusion::Unsteady) if !include_unsteady => out.unsteady += 1,
                Some(Exclusion::NoPlateau) if !include_unsteady => out.no_plateau += 1,
                _ => out.rows.push(*a),
            }
        }
        out
    }

    /// Records N and the rows left out in the table's metadata (`N`,
    /// `rows_other_N`, `rows_unsteady`, `rows_no_plateau`).
    pub(crate) fn annotate(&self, t: &mut Table) {
        t.set_meta("N", self.n.to_string());
        t.set_meta("rows_other_N", self.other_n.to_string());
        t.set_meta("rows_unsteady", self.unsteady.to_string());
        t.set_meta("rows_no_plateau", self.no_plateau.to_string());
    }
}
