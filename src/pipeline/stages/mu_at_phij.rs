//! Stage `mu_at_phiJ`: μ(γ̇) at φ ≈ φ_J and the fit μ = h₁ + h₂ γ̇^{ω/z}
//! (paper Eq. (38), Fig. sop-vs-gdot).
//!
//! Which φ: `[mu_at_phiJ] phi` when set (the paper used 0.8434), otherwise
//! the φ_J of the `hardcore` stage's I fit. That φ_J comes from the hard-core
//! data alone and sits somewhat below the scaling φ_J (the paper: 0.84314 vs
//! 0.84335), so campaigns that simulate φ on both sides of φ_J should set
//! `phi` explicitly; the table records which source was used.
//!
//! Tables: `mu_at_phiJ` (primary, one row: φ, h₁, h₂, ω/z with errors,
//! χ²_dof, status, reason) and `mu_at_phiJ_points` (γ̇, μ, μ_err at that φ).

use super::names;

use super::columns::{Cols, status_cols};
use crate::analysis::mu_at_phij::{self, MuAtPhiJ, MuAtPhiJSettings};
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::{Table, TableError};

/// The stage.
pub struct MuAtPhiJStage;

impl Stage for MuAtPhiJStage {
    /// `[mu_at_phiJ]` (`phi`, `gdot_max`, `n`: 0 = not set).
    type Settings = MuAtPhiJSettings;
    const NAME: &'static str = names::MU_AT_PHIJ;
    /// 3.0.0: `poor_fit`, errors scaled by √χ²_dof where it exceeds 1,
    /// only usable averages (the one exclusion rule).
    const VERSION: &'static str = "3.0.0";
    const SETTINGS: &'static str = "mu_at_phiJ";
    const INPUTS: &'static [&'static str] = &[names::AVERAGES, names::HARDCORE];

    fn validate(&self, s: &MuAtPhiJSettings) -> Result<(), String> {
        s.validate().map_err(|e| e.to_string())
    }

    fn run(&self, ctx: &Context<'_>, s: &MuAtPhiJSettings) -> Result<Vec<Table>, StageError> {
        let usable = ctx.usable_averages()?;
        let avgs = usable.rows.clone();
        let phi_j = fitted_phi_j(ctx.table(names::HARDCORE)?).map_err(|e| ctx.table_error(e))?;
        let r = mu_at_phij::analyse(&avgs, s, phi_j).map_err(|e| ctx.fail(e.to_string()))?;
        let mu_source = super::mu_err_source(ctx.table(names::AVERAGES)?);
        let mut main = row_table(&r).map_err(|e| ctx.table_error(e))?;
        main.set_meta("mu_err_source", mu_source.clone());
        usable.annotate(&mut main);
        if !r.outcome.is_ok() {
            main.set_reason(r.outcome.reason());
        }
        let pts = Cols::new("mu_at_phiJ_points")
            .f(
                "gdot",
                "1/tau_e",
                "strain rate",
                r.points.iter().map(|p| p.gdot).collect(),
            )
            .f(
                "mu",
                "1",
                "μ = σ/p",
                r.points.iter().map(|p| p.mu).collect(),
            )
            .f(
                "mu_err",
                "1",
                "standard error of μ (the averages' mu_err; see metadata mu_err_source)",
                r.points.iter().map(|p| p.mu_err).collect(),
            )
            .done()
            .map_err(|e| ctx.table_error(e))?
            .with_meta("phi", format!("{}", r.phi))
            .with_meta("mu_err_source", mu_source);
        Ok(vec![main, pts])
    }
}

/// φ_J of the hardcore stage's `I` row when its status is ok.
pub(crate) fn fitted_phi_j(t: &Table) -> Result<Option<f64>, TableError> {
    let q = t.str("quantity")?;
    let st = t.str("status")?;
    let pj = t.f64("phiJ")?;
    Ok((0..t.n_rows())
        .find(|&i| q[i] == "I" && st[i] == "ok")
        .map(|i| pj[i]))
}

fn row_table(r: &MuAtPhiJ) -> Result<Table, TableError> {
    let n_points = r.n_points as u64;
    let c = Cols::new("mu_at_phiJ")
        .f(
            "phi",
            "1",
            "simulated φ used (nearest the target)",
            vec![r.phi],
        )
        .f("phi_target", "1", "φ aimed at", vec![r.phi_target])
        .s(
            "phi_source",
            "settings or fitted_phiJ (hardcore I fit)",
            vec![r.phi_source.to_owned()],
        )
        .u("N", "system size", vec![r.n])
        .u("n_points", "γ̇ values fitted", vec![n_points])
        .f("h1", "1", "h₁ = μ(φ_J, γ̇ → 0)", vec![r.h1])
        .f("h1_err", "1", "standard error of h₁", vec![r.h1_err])
        .f("h2", "1", "h₂", vec![r.h2])
        .f("h2_err", "1", "standard error of h₂", vec![r.h2_err])
        .f("omega_z", "1", "ω/z", vec![r.omega_z])
        .f(
            "omega_z_err",
            "1",
            "standard error of ω/z",
            vec![r.omega_z_err],
        )
        .f(
            "chi2_dof",
            "1",
            "χ² per degree of freedom",
            vec![r.chi2_dof],
        );
    status_cols(c, &[&r.outcome]).done()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::stages::hardcore::Hardcore;
    use crate::pipeline::stages::test_support::{averages, run_stage};
    use std::collections::BTreeMap;

    #[test]
    fn without_a_phi_near_phij_the_row_explains_why() {
        // The hard-core averages have no φ within 1e-3 of φ_J with >= 4 γ̇.
        let avg = [averages(false)];
        let hc = run_stage(
            &Hardcore,
            BTreeMap::from([("averages".to_string(), &avg[..])]),
        );
        let out = run_stage(
            &MuAtPhiJStage,
            BTreeMap::from([
                ("averages".to_string(), &avg[..]),
                ("hardcore".to_string(), &hc[..]),
            ]),
        );
        let t = &out[0];
        assert_eq!(t.name(), "mu_at_phiJ");
        assert_eq!(t.str("status").expect("status"), ["empty"]);
        assert_eq!(t.str("phi_source").expect("source"), ["fitted_phiJ"]);
        assert!(
            t.reason().is_some_and(|r| r.contains("γ̇")),
            "{:?}",
            t.reason()
        );
        assert_eq!(out[1].n_rows(), 0);
    }
}
