//! Stage `hardcore`: the paper's "Hard-core limit" section — the inverted
//! dilatancy law I(φ) and the friction law μ(φ) on the state points whose
//! B_p = p/γ̇² no longer depends on γ̇ (rule: `jamming::analysis::hardcore`).
//!
//! Tables:
//! - `hardcore` (primary, `hardcore.csv`): one row per law, `quantity` = `I`
//!   (exponent a; also C, β = 2/a) or `mu` (exponent ων; also μ_J, C_μ; φ_J
//!   fixed from the I fit, `phiJ_source` = `fixed_from_I`), then `mu_free`
//!   (the same law with φ_J free, the paper's own fit: a cross-check that is
//!   often `failed` because of the φ_J–μ_J degeneracy). Rows whose fit is
//!   empty or failed carry NaN numbers and `status`/`reason`; when neither law
//!   could be fitted the table's `reason` metadata says why as well. When no
//!   φ has a B_p plateau the table has no rows, its metadata `verdict` is
//!   "hard-core limit not reached" and `reason` says why. Metadata
//!   `mu_err_source` says where the μ errors come from (the averages'
//!   jackknife, or an import's uncorrelated propagation: an upper bound).
//! - `hardcore_points`: every φ of the chosen N with its verdict
//!   (`hardcore`: on a B_p plateau; `selected`; `reason`), the plateau
//!   (`gdot`…`gdot_hi`, `n_plateau`, `plateau_chi2`) and its weighted means
//!   B_p, I = B_p^{−1/2}, μ — the data of Figs. I-vs-phi and mu-vs-phi.

use super::names;

use crate::analysis::hardcore::{self, HardcoreFit, HardcorePoint, HardcoreSettings};
use crate::analysis::outcome::Outcome;
use crate::pipeline::stages::columns::{Cols, count, status_cols};
use crate::pipeline::stages::{Context, Stage, StageError, mu_err_source};
use crate::store::{Table, TableError};

/// The stage.
pub struct Hardcore;

impl Stage for Hardcore {
    /// `[hardcore]`; defaults are the paper's choices (I ≤ 10⁻² after
    /// Peyneau & Roux, a B_p plateau of >= 3 consecutive rates by a 2σ χ² test).
    type Settings = HardcoreSettings;
    const NAME: &'static str = names::HARDCORE;
    /// 3.0.0: `poor_fit` (χ² p-value below `min_p_value`), errors scaled
    /// by √χ²_dof where it exceeds 1, and only usable averages (the one
    /// exclusion rule).
    /// 3.1.0: the `I_paper_window` row (the I law on I ≤ 10⁻² only), each
    /// fit's I range (`I_min`, `I_max`), table `hardcore_paper` (pulls of
    /// the plateau points against the paper's law).
    /// 3.1.1: `Bp`, `Bp_err` in m_s, the units table's entry (they read
    /// k_e τ_e²/d_s², the same unit spelled otherwise).
    const VERSION: &'static str = "3.1.1";
    const SETTINGS: &'static str = "hardcore";
    const INPUTS: &'static [&'static str] = &[names::AVERAGES];

    fn validate(&self, s: &HardcoreSettings) -> Result<(), String> {
        s.validate().map_err(|e| e.to_string())
    }

    fn run(&self, ctx: &Context<'_>, s: &HardcoreSettings) -> Result<Vec<Table>, StageError> {
        let usable = ctx.usable_averages()?;
        let avgs = usable.rows.clone();
        let mu_source = mu_err_source(ctx.table(names::AVERAGES)?);
        let res = hardcore::analyse(&avgs, s).map_err(|e| ctx.fail(e.to_string()))?;
        let mut fits = fits_table(&res.fits).map_err(|e| ctx.table_error(e))?;
        fits.set_meta("mu_err_source", mu_source.clone());
        usable.annotate(&mut fits);
        if let Some(why) = &res.not_reached {
            fits.set_meta("verdict", hardcore::NOT_REACHED);
            fits.set_reason(format!("{}: {why}", hardcore::NOT_REACHED));
        } else if res.fits.iter().all(|f| !f.outcome.is_ok()) {
            let why: Vec<String> = res
                .fits
                .iter()
                .map(|f| format!("{}: {}", f.quantity.name(), f.outcome.reason()))
                .collect();
            fits.set_reason(why.join("; "));
        }
        let mut points = points_table(&res.points).map_err(|e| ctx.table_error(e))?;
        points.set_meta("mu_err_source", mu_source);
        let paper = paper_table(&res.paper_pulls()).map_err(|e| ctx.table_error(e))?;
        Ok(vec![fits, points, paper])
    }
}

/// Table `hardcore_paper`: every plateau point below the paper's φ_J against
/// the paper's law I = C(φ_J − φ)^{1/a} (a = 0.526 ± 0.006, φ_J = 0.84314,
/// pinned at its I_min ≈ 5·10⁻⁵ at φ = 0.8425).
fn paper_table(pulls: &[hardcore::PaperPull]) -> Result<Table, TableError> {
    let col = |g: fn(&hardcore::PaperPull) -> f64| pulls.iter().map(g).collect::<Vec<f64>>();
    Cols::new("hardcore_paper")
        .f("phi", "1", "packing fraction", col(|p| p.phi))
        .f(
            "I",
            "1",
            "this run's inertial number on the plateau",
            col(|p| p.i),
        )
        .f("I_err", "1", "its standard error", col(|p| p.i_err))
        .f(
            "I_paper",
            "1",
            "the paper's law at this φ (pinned at its I_min ≈ 5e-5 at φ = 0.8425)",
            col(|p| p.i_paper),
        )
        .f(
            "I_paper_err",
            "1",
            "its error from the paper's ± 0.006 on a alone",
            col(|p| p.i_paper_err),
        )
        .f(
            "pull",
            "1",
            "(I − I_paper)/√(I_err² + I_paper_err²)",
            col(|p| p.pull),
        )
        .b(
            "in_paper_window",
            "I ≤ 10⁻², the paper's fit window",
            pulls.iter().map(|p| p.in_paper_window).collect(),
        )
        .done()
}

fn fits_table(fits: &[HardcoreFit]) -> Result<Table, TableError> {
    let col = |g: fn(&HardcoreFit) -> f64| fits.iter().map(g).collect::<Vec<f64>>();
    let c = Cols::new("hardcore")
        .s(
            "quantity",
            "I: dilatancy law I = C(φ_J − φ)^{1/a}; mu: friction law μ = μ_J + C_μ(φ_J − φ)^{ων} at the I fit's φ_J; \
             mu_free: the same with φ_J free (cross-check); I_paper_window: the I law on the points with I ≤ 10⁻² only (the paper's window)",
            fits.iter().map(|f| f.quantity.name().to_owned()).collect(),
        )
        .f(
            "phiJ",
            "1",
            "φ_J (fitted for I, taken from the I fit for mu)",
            col(|f| f.phi_j),
        )
        .f(
            "phiJ_err",
            "1",
            "standard error of φ_J",
            col(|f| f.phi_j_err),
        )
        .f("exponent", "1", "a for I, ων for mu", col(|f| f.exponent))
        .f("I_min", "1", "smallest I of the points fitted", col(|f| f.i_used.0))
        .f("I_max", "1", "largest I of the points fitted", col(|f| f.i_used.1))
        .f(
            "exponent_err",
            "1",
            "standard error (mu: including the φ_J uncertainty)",
            col(|f| f.exponent_err),
        )
        .u(
            "n_points",
            "hard-core points fitted",
            fits.iter().map(|f| count(f.n_points)).collect(),
        )
        .f(
            "amplitude",
            "1",
            "C for I, C_μ for mu",
            col(|f| f.amplitude),
        )
        .f(
            "amplitude_err",
            "1",
            "standard error of the amplitude",
            col(|f| f.amplitude_err),
        )
        .f("mu_J", "1", "μ_J (mu only)", col(|f| f.mu_j))
        .f(
            "mu_J_err",
            "1",
            "standard error of μ_J, including the φ_J uncertainty",
            col(|f| f.mu_j_err),
        )
        .f("beta", "1", "β = 2/a (I only)", col(|f| f.beta))
        .f("beta_err", "1", "standard error of β", col(|f| f.beta_err))
        .f(
            "chi2_dof",
            "1",
            "χ² per degree of freedom (errors not rescaled)",
            col(|f| f.chi2_dof),
        )
        .f("phi_min", "1", "lowest φ fitted", col(|f| f.phi_min))
        .f("phi_max", "1", "highest φ fitted", col(|f| f.phi_max))
        .s(
            "phiJ_source",
            "free (fitted) or fixed_from_I",
            fits.iter().map(|f| f.phi_j_source.to_owned()).collect(),
        );
    let outcomes: Vec<&Outcome> = fits.iter().map(|f| &f.outcome).collect();
    status_cols(c, &outcomes).done()
}

fn points_table(pts: &[HardcorePoint]) -> Result<Table, TableError> {
    let col = |g: fn(&HardcorePoint) -> f64| pts.iter().map(g).collect::<Vec<f64>>();
    Cols::new("hardcore_points")
        .f("phi", "1", "packing fraction", col(|p| p.phi))
        .f(
            "gdot",
            "1/tau_e",
            "lowest γ̇ of the B_p plateau (without one: the lowest γ̇ at this φ)",
            col(|p| p.gdot),
        )
        .f(
            "gdot_hi",
            "1/tau_e",
            "highest γ̇ of the plateau (without one: gdot)",
            col(|p| p.gdot_hi),
        )
        .u("N", "system size", pts.iter().map(|p| p.n).collect())
        .u(
            "n_gdot",
            "strain rates simulated at this φ",
            pts.iter().map(|p| count(p.n_gdot)).collect(),
        )
        .u(
            "n_plateau",
            "consecutive rates on the B_p plateau (0: none)",
            pts.iter().map(|p| count(p.n_plateau)).collect(),
        )
        .f(
            "Bp",
            crate::store::units::BAGNOLD.store,
            "B_p = p/γ̇²: weighted mean over the plateau (without one: at gdot)",
            col(|p| p.bp),
        )
        .f(
            "plateau_chi2",
            "1",
            "χ² of the plateau's B_p about their mean (accepted when <= dof + agree_sigma·√(2 dof))",
            col(|p| p.plateau_chi2),
        )
        .f(
            "Bp_err",
            crate::store::units::BAGNOLD.store,
            "standard error of B_p",
            col(|p| p.bp_err),
        )
        .f(
            "I",
            "1",
            "inertial number γ̇/√p = B_p^(-1/2) (m_s = d_s = 1)",
            col(|p| p.i),
        )
        .f("I_err", "1", "standard error of I", col(|p| p.i_err))
        .f("mu", "1", "μ = σ/p", col(|p| p.mu))
        .f(
            "mu_err",
            "1",
            "standard error of μ (the averages' mu_err; see metadata mu_err_source)",
            col(|p| p.mu_err),
        )
        .b(
            "hardcore",
            "on a B_p plateau: the longest run of consecutive rates whose B_p agree by the χ² test",
            pts.iter().map(|p| p.hardcore).collect(),
        )
        .b(
            "selected",
            "hard-core, inside the I window and below φ_J: used in the fits",
            pts.iter().map(|p| p.selected).collect(),
        )
        .s(
            "reason",
            "why not hard-core or not selected (empty when selected)",
            pts.iter().map(|p| p.reason.clone()).collect(),
        )
        .done()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::stages::DynStage;
    use crate::pipeline::stages::test_support::{averages, run_stage};
    use std::collections::BTreeMap;

    #[test]
    fn hardcore_stage_writes_design_columns_and_points() {
        let avg = [averages(false)];
        let out = run_stage(
            &Hardcore,
            BTreeMap::from([("averages".to_string(), &avg[..])]),
        );
        assert_eq!(out.len(), 3);
        assert_eq!(out[2].name(), "hardcore_paper");
        let t = &out[0];
        assert_eq!(t.name(), "hardcore");
        for c in [
            "quantity",
            "phiJ",
            "phiJ_err",
            "exponent",
            "exponent_err",
            "n_points",
            "status",
            "reason",
        ] {
            assert!(t.has_column(c), "missing {c}");
        }
        let q = t.str("quantity").expect("quantity");
        assert_eq!(q, ["I", "mu", "mu_free", "I_paper_window"]);
        let st = t.str("status").expect("status");
        assert_eq!(st[..2], ["ok", "ok"], "{:?}", t.str("reason"));
        // Exact data: φ_J and a are recovered to far better than 1e-3.
        let phij = t.f64("phiJ").expect("phiJ");
        assert!((phij[0] - 0.84335).abs() < 1e-4, "{}", phij[0]);
        let a = t.f64("exponent").expect("a");
        assert!((a[0] - 0.5).abs() < 1e-2, "{}", a[0]);
        assert!(t.reason().is_none());
        assert_eq!(out[1].name(), "hardcore_points");
        assert_eq!(out[1].n_rows(), 12);
        for t in &out {
            assert_eq!(
                crate::store::units::mismatches(t),
                Vec::<String>::new(),
                "{}",
                t.name()
            );
        }
    }

    #[test]
    fn hardcore_stage_explains_an_empty_result() {
        let avg = [averages(true)];
        let out = run_stage(
            &Hardcore,
            BTreeMap::from([("averages".to_string(), &avg[..])]),
        );
        let t = &out[0];
        // No plateau anywhere: no fit rows, the verdict in the metadata.
        assert_eq!(t.n_rows(), 0);
        assert!(t.has_column("status"), "the columns stay");
        assert_eq!(t.meta("verdict"), Some("hard-core limit not reached"));
        let why = t.reason().expect("reason metadata");
        assert!(why.contains("no") && why.contains("plateau"), "{why}");
        // Every φ says why it is not hard-core.
        let pts = &out[1];
        assert!(pts.bool("hardcore").expect("hardcore").iter().all(|h| !h));
        assert!(
            pts.str("reason")
                .expect("reason")
                .iter()
                .all(|r| r.contains("varies"))
        );
    }

    #[test]
    fn hardcore_settings_reject_a_bad_window() {
        let e = Hardcore
            .settings(Some(&toml::from_str("i_max = -1.0").expect("toml")))
            .expect_err("bad i_max");
        assert!(e.to_string().contains("i_max"), "{e}");
        let e = Hardcore
            .settings(Some(&toml::from_str("imax = 1.0").expect("toml")))
            .expect_err("unknown field");
        assert!(e.to_string().contains("unknown field"), "{e}");
    }
}
