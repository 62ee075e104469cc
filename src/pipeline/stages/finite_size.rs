//! Stage `finite_size` (Appendix A, Fig. finitesize): p and σ versus γ̇ for
//! every N at φ = 0.8433 (`[finite_size] phi`), the low-γ̇ plateau per N, and
//! whether the two largest N agree (rules: `jamming::analysis::finite_size`).
//!
//! Tables:
//! - `finite_size` (primary): per N and observable, `has_plateau`, the plateau
//!   value and error, γ̇* (largest γ̇ on the plateau) and the reason.
//! - `finite_size_points`: N, φ, γ̇, p, σ with errors — the figure's data.
//! - `finite_size_compare`: the two largest N at their common γ̇, χ² against
//!   its 95 % point, `agree`.
//!
//! Fewer than two N at the study φ: the tables keep what there is and the
//! primary's `reason` metadata explains it.

use super::names;

use super::columns::{Cols, count};
use crate::analysis::finite_size::{self, FiniteSizeSettings};
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::Table;

/// The stage.
pub struct FiniteSize;

impl Stage for FiniteSize {
    /// `[finite_size]`; defaults: the paper's φ = 0.8433.
    type Settings = FiniteSizeSettings;
    const NAME: &'static str = names::FINITE_SIZE;
    /// 1.1.0: only usable averages (the one exclusion rule).
    const VERSION: &'static str = "1.1.0";
    const SETTINGS: &'static str = "finite_size";
    const INPUTS: &'static [&'static str] = &[names::AVERAGES];

    fn validate(&self, s: &FiniteSizeSettings) -> Result<(), String> {
        s.validate().map_err(|e| e.to_string())
    }

    fn run(&self, ctx: &Context<'_>, s: &FiniteSizeSettings) -> Result<Vec<Table>, StageError> {
        let usable = ctx.usable_averages()?;
        let avgs = usable.rows.clone();
        let r = finite_size::analyse(&avgs, s).map_err(|e| ctx.fail(e.to_string()))?;
        let pl = &r.plateaus;
        let mut main = Cols::new("finite_size")
            .u("N", "system size", pl.iter().map(|p| p.n).collect())
            .s(
                "observable",
                "p or sigma",
                pl.iter().map(|p| p.observable.name().to_owned()).collect(),
            )
            .b(
                "has_plateau",
                "a low-γ̇ plateau (L ~ ξ) was found",
                pl.iter().map(|p| p.has_plateau).collect(),
            )
            .f(
                "plateau",
                "k_e/d_s^2",
                "plateau value p* or σ*",
                pl.iter().map(|p| p.value).collect(),
            )
            .f(
                "plateau_err",
                "k_e/d_s^2",
                "standard error of the plateau",
                pl.iter().map(|p| p.value_err).collect(),
            )
            .f(
                "gdot_star",
                "1/tau_e",
                "largest γ̇ on the plateau",
                pl.iter().map(|p| p.gdot_star).collect(),
            )
            .u(
                "n_plateau",
                "points on the plateau",
                pl.iter().map(|p| count(p.n_plateau)).collect(),
            )
            .u(
                "n_points",
                "points of this N",
                pl.iter().map(|p| count(p.n_points)).collect(),
            )
            .s(
                "reason",
                "why there is or is not a plateau",
                pl.iter().map(|p| p.reason.clone()).collect(),
            )
            .done()
            .map_err(|e| ctx.table_error(e))?
            .with_meta("phi", format!("{}", r.phi));
        usable.annotate(&mut main);
        if !r.outcome.is_ok() {
            main.set_reason(r.outcome.reason());
        }
        let p = &r.points;
        let points = Cols::new("finite_size_points")
            .u("N", "system size", p.iter().map(|x| x.n).collect())
            .f(
                "phi",
                "1",
                "simulated φ used for this N",
                p.iter().map(|x| x.phi).collect(),
            )
            .f(
                "gdot",
                "1/tau_e",
                "strain rate",
                p.iter().map(|x| x.gdot).collect(),
            )
            .f(
                "p",
                "k_e/d_s^2",
                "pressure",
                p.iter().map(|x| x.p).collect(),
            )
            .f(
                "p_err",
                "k_e/d_s^2",
                "standard error of p",
                p.iter().map(|x| x.p_err).collect(),
            )
            .f(
                "sigma",
                "k_e/d_s^2",
                "shear stress",
                p.iter().map(|x| x.sigma).collect(),
            )
            .f(
                "sigma_err",
                "k_e/d_s^2",
                "standard error of σ",
                p.iter().map(|x| x.sigma_err).collect(),
            )
            .done()
            .map_err(|e| ctx.table_error(e))?;
        let c = &r.comparisons;
        let compare = Cols::new("finite_size_compare")
            .s(
                "observable",
                "p or sigma",
                c.iter().map(|x| x.observable.name().to_owned()).collect(),
            )
            .u("N_a", "second-largest N", c.iter().map(|x| x.n_a).collect())
            .u("N_b", "largest N", c.iter().map(|x| x.n_b).collect())
            .u(
                "n_common",
                "common γ̇ compared",
                c.iter().map(|x| count(x.n_common)).collect(),
            )
            .f(
                "max_dev_sigma",
                "1",
                "largest |y_a − y_b| in combined σ",
                c.iter().map(|x| x.max_dev_sigma).collect(),
            )
            .f(
                "chi2",
                "1",
                "Σ of squared deviations in combined σ",
                c.iter().map(|x| x.chi2).collect(),
            )
            .f(
                "chi2_95",
                "1",
                "95 % point of χ²(n_common)",
                c.iter().map(|x| x.chi2_95).collect(),
            )
            .b(
                "agree",
                "chi2 <= chi2_95: no size dependence within errors",
                c.iter().map(|x| x.agree).collect(),
            )
            .done()
            .map_err(|e| ctx.table_error(e))?;
        Ok(vec![main, points, compare])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::stages::test_support::{averages, run_stage};
    use std::collections::BTreeMap;

    #[test]
    fn finite_size_stage_explains_a_missing_study_phi() {
        let avg = [averages(false)];
        let out = run_stage(
            &FiniteSize,
            BTreeMap::from([("averages".to_string(), &avg[..])]),
        );
        assert_eq!(out.len(), 3);
        assert_eq!(out[0].n_rows(), 0);
        assert!(
            out[0].reason().is_some_and(|r| r.contains("0.8433")),
            "{:?}",
            out[0].reason()
        );
        assert!(out[0].has_column("plateau") && out[2].has_column("agree"));
    }
}
