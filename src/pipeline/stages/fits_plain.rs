//! Stage `fits_plain` (paper, "Without corrections-to-scaling", Eq.
//! escalfun): p, σ = γ̇^q exp(Σ_{n=0..5} aₙxⁿ), x = (φ − φ_J)/γ̇^{1/zν}, fitted
//! to p and to σ separately over the window grid of `[fits]`, each window
//! with the self-consistent selection of `analysis::fit::select`.
//!
//! Table `fits_plain` (`fits_plain.csv`), one row per (observable, γ̇_max,
//! x_max), observable-major: the contract columns
//! `observable,gdot_max,x_max,n_points,chi2_dof,converged,phiJ,phiJ_err,q,q_err,
//! inv_znu,inv_znu_err,beta,beta_err,y,y_err`, then `status` (the LM outcome),
//! `selection` (`converged`, `cycle(k)`, `max_iter`, `diverged`, `unstable` (corrected fit: no damped step kept enough points), `failed`),
//! `verdict` (`ok`, `not_self_consistent`, `implausible`, `not_converged`:
//! only `ok` windows are results) and `verdict_reason`, `cycle_spread`,
//! `n_fits`, `starts`, `starts_agreed`, `condition` (column-equilibrated
//! condition number of JᵀWJ), `chi2`, and every remaining parameter with its
//! error (`a0`, `a0_err`, …). A window without numbers has NaN values and
//! `converged = false`; `converged` is true only for a converged,
//! well-conditioned fit with a self-consistent selection.
//!
//! After the main columns, `<param>_narrow`: each `ok` window refitted on the
//! middle of the φ range (the paper's narrower-φ-window check), NaN unless
//! that refit is itself a result; `narrow_verdict` its verdict. Only the
//! campaign's main N (`[fits] n`) is fitted, and `steady == false` averages
//! are left out unless `include_unsteady`; metadata `N`, `rows_other_N`,
//! `rows_unsteady` say what was fitted.
//!
//! Table `fits_plain_covariance`: the full covariance (JᵀWJ)⁻¹ of every
//! window with numbers, long format `observable,gdot_max,x_max,row,col,cov`
//! (parameter names in `row`/`col`), not rescaled by χ²_dof.
use super::fits_settings::{FitData, FitsSettings};
use super::fits_table::{covariance_table, explain_if_empty, fit_table};
use super::names;
use crate::analysis::average::Observable;
use crate::analysis::fit::model::DataPoint;
use crate::analysis::fit::scan::{narrow_refits, scan_plain};
use crate::pipeline::stages::{Context, Stage, StageError};
use crate::store::Table;

/// The stage.
pub struct FitsPlain;

impl Stage for FitsPlain {
    type Settings = FitsSettings;
    const NAME: &'static str = names::FITS_PLAIN;
    /// 3.0.0: verdict `poor_fit` (χ² p-value below `min_p_value`), every
    /// error scaled by √χ²_dof where it exceeds 1 (`err_scale`), `dof`,
    /// `p_value`, and windows with one point set sharing one fit
    /// (`same_points_as`).
    const VERSION: &'static str = "3.0.0";
    const SETTINGS: &'static str = "fits";
    const INPUTS: &'static [&'static str] = &[names::AVERAGES];

    fn validate(&self, s: &FitsSettings) -> Result<(), String> {
        s.check()
    }

    fn run(&self, ctx: &Context<'_>, s: &FitsSettings) -> Result<Vec<Table>, StageError> {
        let data = FitData::read(ctx, s)?;
        let avgs = &data.rows;
        let scan = s.scan();
        let mut rows = Vec::new();
        let mut narrow = Vec::new();
        for obs in Observable::ALL {
            let pts = DataPoint::from_averages(avgs, obs);
            let r = scan_plain(&pts, obs, &scan);
            narrow.extend(narrow_refits(false, &pts, &r, s.narrow_phi_fraction, &scan));
            rows.extend(r);
        }
        let mut t =
            fit_table(Self::NAME, &rows, false, Some(&narrow)).map_err(|e| ctx.table_error(e))?;
        explain_if_empty(&mut t, &rows, avgs.len());
        data.annotate(&mut t);
        let cov = covariance_table(&format!("{}_covariance", Self::NAME), &rows)
            .map_err(|e| ctx.table_error(e))?;
        Ok(vec![t, cov])
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::path::Path;

    use super::*;
    use crate::analysis::fit::row::FitRow;
    use crate::pipeline::stages::DynStage;
    use crate::pipeline::stages::stability::tests::averages;

    const GRID: &str = "gdot_max = [1e-5, 2e-6]\nx_max = [0.3]\nphi_min = 0.842\nphi_max = 0.846";

    fn run(avg: Table, extra: &str) -> Table {
        let params = FitsPlain
            .settings(Some(
                &toml::from_str(&format!("{GRID}\n{extra}")).expect("toml"),
            ))
            .expect("settings");
        let inputs = [avg];
        let ctx = Context::new(
            "fits_plain",
            BTreeMap::from([("averages".to_owned(), &inputs[..])]),
            1,
            Path::new("reports"),
        );
        FitsPlain
            .run_dyn(&ctx, &params)
            .expect("fits_plain")
            .remove(0)
    }

    /// The averages with rows appended: `n` copies of the first `k` rows at
    /// another N, pressure and stress 1.7× (a small system off at φ_J).
    fn with_other_n(t: &Table, n: u64, k: usize) -> Table {
        let rows = crate::pipeline::stages::averages_rows(t).expect("rows");
        let mut cols: [Vec<f64>; 6] = Default::default();
        for a in &rows {
            for (c, v) in cols
                .iter_mut()
                .zip([a.phi, a.gdot, a.p, a.p_err, a.sigma, a.sigma_err])
            {
                c.push(v);
            }
        }
        let main = rows.len();
        for a in rows.iter().take(k) {
            for (c, v) in cols.iter_mut().zip([
                a.phi,
                a.gdot,
                1.7 * a.p,
                a.p_err,
                1.7 * a.sigma,
                a.sigma_err,
            ]) {
                c.push(v);
            }
        }
        let ns: Vec<u64> = (0..main + k)
            .map(|i| if i < main { 1024 } else { n })
            .collect();
        // The helper writes one N for every row: rebuild with per-row N.
        let t = crate::pipeline::stages::test_support::averages_table(cols, 1024);
        let mut out = Table::new("averages");
        for c in ["phi", "gdot"] {
            out = out
                .with_f64(c, "1", "", t.f64(c).expect("col").to_vec())
                .expect("col");
        }
        out = out.with_u64("N", "", "", ns).expect("N");
        for c in ["p", "p_err", "sigma", "sigma_err"] {
            out = out
                .with_f64(c, "1", "", t.f64(c).expect("col").to_vec())
                .expect("col");
        }
        out
    }

    fn numbers(t: &Table) -> Vec<u64> {
        let mut v: Vec<u64> = t.u64("n_points").expect("n").to_vec();
        for c in ["phiJ", "q", "inv_znu", "chi2"] {
            v.extend(t.f64(c).expect("col").iter().map(|x| x.to_bits()));
        }
        v
    }

    /// A narrower-φ refit is written only where it is itself a result: the
    /// same refit with its φ_J moved outside its points (implausible) gives
    /// NaN in every `*_narrow` column and says `implausible`.
    #[test]
    fn an_implausible_narrow_refit_gives_no_numbers_and_says_so() {
        let avgs = crate::pipeline::stages::averages_rows(&averages(false)).expect("rows");
        let pts = DataPoint::from_averages(&avgs, Observable::P);
        let s: FitsSettings = toml::from_str(GRID).expect("settings");
        let scan = s.scan();
        let rows = scan_plain(&pts, Observable::P, &scan);
        let narrow = narrow_refits(false, &pts, &rows, s.narrow_phi_fraction, &scan);
        let k = narrow
            .iter()
            .position(|n| n.as_ref().is_some_and(FitRow::is_ok))
            .expect("a narrow refit that is a result");
        let ok = fit_table("fits_plain", &rows, false, Some(&narrow)).expect("table");
        assert_eq!(ok.str("narrow_verdict").expect("col")[k], "ok");
        assert!(ok.f64("phiJ_narrow").expect("col")[k].is_finite());
        let mut bad = narrow.clone();
        if let Some(r) = bad[k].as_mut()
            && let Ok(sol) = r.fit.outcome.as_mut()
        {
            sol.params[0] = 0.9; // φ_J far above the points' φ ≤ 0.846
        }
        assert!(bad[k].as_ref().is_some_and(|r| !r.is_ok()));
        let t = fit_table("fits_plain", &rows, false, Some(&bad)).expect("table");
        assert_eq!(t.str("narrow_verdict").expect("col")[k], "implausible");
        for c in ["phiJ", "q", "inv_znu", "beta", "y"] {
            let v = t.f64(&format!("{c}_narrow")).expect("col")[k];
            assert!(v.is_nan(), "{c}_narrow = {v} from an implausible refit");
        }
    }

    #[test]
    fn adding_another_system_size_changes_no_fit() {
        let base = averages(false);
        let a = run(base.clone(), "");
        // 40 rows of N = 128 (the main N keeps the most rows).
        let b = run(with_other_n(&base, 128, 40), "");
        assert!(a.str("verdict").expect("verdict").iter().any(|v| v == "ok"));
        assert_eq!(numbers(&a), numbers(&b), "another N's rows entered a fit");
        assert_eq!(b.meta("N"), Some("1024"));
        assert_eq!(b.meta("rows_other_N"), Some("40"));
        // Asking for the other N fits it instead (and finds far fewer points).
        let c = run(with_other_n(&base, 128, 40), "n = 128");
        assert_eq!(c.meta("N"), Some("128"));
        assert_ne!(numbers(&a), numbers(&c));
    }

    #[test]
    fn unsteady_rows_are_left_out_unless_asked_for() {
        let base = averages(false);
        let n = base.n_rows();
        // Mark one row in ten unsteady and make those rows wrong by 50 %.
        let steady: Vec<bool> = (0..n).map(|i| i % 10 != 3).collect();
        let p: Vec<f64> = base
            .f64("p")
            .expect("p")
            .iter()
            .zip(&steady)
            .map(|(v, s)| if *s { *v } else { 1.5 * v })
            .collect();
        let mut t = Table::new("averages");
        for c in ["phi", "gdot"] {
            t = t
                .with_f64(c, "1", "", base.f64(c).expect("c").to_vec())
                .expect("c");
        }
        t = t
            .with_u64("N", "", "", base.u64("N").expect("N").to_vec())
            .expect("N");
        t = t.with_f64("p", "1", "", p).expect("p");
        for c in ["p_err", "sigma", "sigma_err"] {
            t = t
                .with_f64(c, "1", "", base.f64(c).expect("c").to_vec())
                .expect("c");
        }
        let unsteady = steady.iter().filter(|s| !**s).count();
        let t = t.with_bool("steady", "", "", steady).expect("steady");
        let clean = run(base, "");
        let def = run(t.clone(), "");
        assert_eq!(
            def.meta("rows_unsteady"),
            Some(unsteady.to_string().as_str())
        );
        // Leaving rows out can only shrink a window.
        let pts = |t: &Table| t.u64("n_points").expect("n").to_vec();
        assert!(pts(&def).iter().zip(pts(&clean)).all(|(a, b)| *a <= b));
        let inc = run(t, "include_unsteady = true");
        assert_eq!(inc.meta("rows_unsteady"), Some("0"));
        // With the wrong rows in, the p fits differ from the clean ones.
        assert_ne!(numbers(&inc), numbers(&clean));
    }
}
