use super::*;
use crate::pipeline::stages::DynStage;
use crate::pipeline::stages::hardcore::Hardcore;
use crate::pipeline::stages::mu_at_phij::MuAtPhiJStage;
use crate::pipeline::stages::test_support::{averages, run_stage};
use std::collections::BTreeMap;

/// Two converged corrected windows, p and σ, at γ̇_max = 1e-5 and
/// x_max = 0.2: the columns before the values.
fn two_windows() -> Cols {
    let n = 2;
    Cols::new("fits_corrected")
        .s("model", "", vec!["corrected".into(); n])
        .s("observable", "", vec!["p".into(), "sigma".into()])
        .f("gdot_max", "1/tau_e", "", vec![1e-5, 1e-5])
        .f("x_max", "1", "", vec![0.2, 0.2])
        .f("chi2_dof", "1", "", vec![1.1, 1.2])
        .b("converged", "", vec![true, true])
}

/// The windows' values of `Param::ALL`, φ_J given (both windows alike).
fn window_values(phij: f64) -> [f64; 7] {
    [phij, 0.38, 0.32, 5.0, 1.19, 0.35, 1.1]
}

fn corrected(stable_phij: f64) -> Table {
    let mut t = two_windows();
    for (p, v) in Param::ALL.iter().zip(window_values(stable_phij)) {
        c_push(&mut t, p.name(), v);
    }
    t.done().expect("fits_corrected")
}

fn c_push(t: &mut Cols, name: &str, v: f64) {
    let old = std::mem::replace(t, Cols::new("x"));
    *t =
        old.f(name, "1", "", vec![v, v])
            .f(&format!("{name}_err"), "1", "", vec![0.1 * v, 0.1 * v]);
}

fn stability(verdict: &str) -> Table {
    let mut obs = Vec::new();
    let mut par = Vec::new();
    for o in ["p", "sigma"] {
        for p in ["phiJ", "q", "inv_znu"] {
            obs.push(o.to_owned());
            par.push(p.to_owned());
        }
    }
    let n = obs.len();
    Cols::new("stability")
        .s("model", "", vec!["corrected".into(); n])
        .s("observable", "", obs)
        .s("parameter", "", par)
        .f("x_max", "1", "", vec![0.2; n])
        .f("gdot_max_min", "1/tau_e", "", vec![5e-7; n])
        .f("gdot_max_max", "1/tau_e", "", vec![1e-5; n])
        .s("verdict", "", vec![verdict.to_owned(); n])
        .done()
        .expect("stability")
}

fn run(verdict: &str) -> Table {
    run_all(verdict).remove(0)
}

/// Both tables of the stage: `table1` and `consistency`.
fn run_all(verdict: &str) -> Vec<Table> {
    run_with(verdict, corrected(0.8434))
}

/// The stage's tables with `fits_corrected` given.
fn run_with(verdict: &str, fits_corrected: Table) -> Vec<Table> {
    let avg = [averages(false)];
    let hc = run_stage(
        &Hardcore,
        BTreeMap::from([("averages".to_string(), &avg[..])]),
    );
    let mu = run_stage(
        &MuAtPhiJStage,
        BTreeMap::from([
            ("averages".to_string(), &avg[..]),
            ("hardcore".to_string(), &hc[..]),
        ]),
    );
    let fc = [fits_corrected];
    let sb = [stability(verdict)];
    let fp = [plain()];
    let inputs = BTreeMap::from([
        ("fits_corrected".to_string(), &fc[..]),
        ("stability".to_string(), &sb[..]),
        ("hardcore".to_string(), &hc[..]),
        ("mu_at_phiJ".to_string(), &mu[..]),
        ("fits_plain".to_string(), &fp[..]),
        ("averages".to_string(), &avg[..]),
    ]);
    let st: &dyn DynStage = &Table1;
    run_stage(st, inputs)
}

/// Two plain windows at the smallest γ̇_max, ok, and a repeat of the
/// first's point set that must not count.
fn plain() -> Table {
    Cols::new("fits_plain")
        .f("gdot_max", "1/tau_e", "", vec![1e-5, 1e-5, 1e-5])
        .f("phiJ", "1", "", vec![0.8440, 0.8442, 0.9])
        .f("phiJ_err", "1", "", vec![0.0002, 0.0002, 0.0002])
        .s("verdict", "", vec!["ok".into(), "ok".into(), "ok".into()])
        .s(
            "same_points_as",
            "",
            vec![String::new(), String::new(), "1e-5/0.2".into()],
        )
        .done()
        .expect("fits_plain")
}

#[test]
fn the_consistency_table_compares_corrected_and_plain_phi_j() {
    let out = run_all("stable");
    let c = out
        .iter()
        .find(|t| t.name() == "consistency")
        .expect("consistency");
    let q = c.str("quantity").expect("quantity");
    let b_src = c.str("b_source").expect("b_source");
    let i = (0..c.n_rows())
        .find(|&i| {
            q[i] == "phiJ"
                && b_src[i].starts_with("plain fits")
                && !c.str("a_source").expect("a")[i].contains("hard-core")
        })
        .expect("corrected vs plain");
    // Plain: mean of 0.8440 and 0.8442 (the repeat at 0.9 is not
    // counted), so the difference from the corrected 0.8434 is
    // −0.0007 to rounding.
    let diff = c.f64("diff").expect("diff")[i];
    assert!((diff + 0.0007).abs() < 1e-9, "{diff}");
    assert_eq!(c.str("status").expect("status")[i], "ok");
    assert!(c.f64("n_sigma").expect("n_sigma")[i].is_finite());
}

#[test]
fn table1_stage_uses_stable_windows_and_lists_the_paper() {
    let t = run("stable");
    assert_eq!(t.n_rows(), 9);
    let key = t.str("row").expect("row");
    assert_eq!(
        key,
        [
            "corrected",
            "paper_bagnoldian",
            "paper_newtonian",
            "hardcore_phiJ_fixed",
            "paper_hardcore_I",
            "hardcore_phiJ_free",
            "paper_hardcore_mu_phiJ_free",
            "mu_gdot",
            "paper_mu_gdot"
        ]
    );
    let src = t.str("source").expect("source");
    assert_eq!(src[0], "this run (corrected fits)");
    assert_eq!(src[1], "paper (Bagnoldian, Table I)");
    assert!(src[2].contains("Newtonian"), "{}", src[2]);
    assert!(src[3].contains("φ_J fixed from I(φ)"), "{}", src[3]);
    assert!(src[5].contains("φ_J free"), "{}", src[5]);
    let st = t.str("status").expect("status");
    assert_eq!(st[0], "ok");
    assert_eq!(t.u64("n_windows").expect("n")[0], 2);
    let phij = t.f64("phiJ").expect("phiJ");
    assert!((phij[0] - 0.8434).abs() < 1e-12);
    // Hard-core row from the hardcore stage: φ_J near the synthetic 0.84335.
    assert!((phij[3] - 0.84335).abs() < 1e-4);
    // The paper's rows: Newtonian β = 2.8, μ(φ) with φ_J free 0.84308,
    // ων = 0.96 ± 0.19 (exact copies of the paper's numbers).
    assert_eq!(t.f64("beta").expect("beta")[2].to_bits(), 2.8_f64.to_bits());
    assert_eq!(phij[6].to_bits(), 0.84308_f64.to_bits());
    let on = t.f64("omega_nu").expect("omega_nu");
    let one = t.f64("omega_nu_err").expect("err");
    assert_eq!(
        (on[6].to_bits(), one[6].to_bits()),
        (0.96_f64.to_bits(), 0.19_f64.to_bits())
    );
    // μ(γ̇) row: the synthetic averages have no φ near φ_J: empty, explained.
    assert_eq!(st[7], "empty");
    assert!(
        t.meta("markdown")
            .is_some_and(|m| m.contains("0.84335 ± 0.00010"))
    );
}

#[test]
fn a_window_whose_omega_z_the_fits_call_unresolved_is_not_pooled() {
    // The σ window sits at the corrected form's degenerate end: ω/z = 0.002
    // with an error below its value (so `verdict` says ok), outside the
    // fits' plausible range, `omega_resolved` false. Pooled, its error
    // (1e-4, 200× smaller than the p window's) would set ω/z alone.
    let with = |resolved: Vec<bool>| {
        let mut t = two_windows().b("omega_resolved", "", resolved);
        for (p, v) in Param::ALL.iter().zip(window_values(0.8434)) {
            if *p == Param::OmegaZ {
                t = t.f(p.name(), "1", "", vec![0.35, 0.002]).f(
                    &format!("{}_err", p.name()),
                    "1",
                    "",
                    vec![0.02, 1e-4],
                );
            } else {
                c_push(&mut t, p.name(), v);
            }
        }
        run_with("stable", t.done().expect("fits_corrected")).remove(0)
    };
    let t1 = with(vec![true, false]);
    assert_eq!(t1.u64("n_windows").expect("n")[0], 1);
    let w = t1.f64("omega_z").expect("omega_z")[0];
    // One window pooled: its own value, to the rounding of weights that
    // sum to 1 (1e-12 is far above that and far below any other window's).
    assert!((w - 0.35).abs() < 1e-12, "{w}");
    // The deliberately wrong reading, both windows taken as resolved: the
    // degenerate window's ω/z wins the pooled value.
    let t2 = with(vec![true, true]);
    assert_eq!(t2.u64("n_windows").expect("n")[0], 2);
    let w = t2.f64("omega_z").expect("omega_z")[0];
    assert!(w < 0.01, "{w}");
}

#[test]
fn table1_stage_explains_a_hardcore_limit_not_reached() {
    // A hardcore table with no fit rows: both hard-core rows empty, with
    // the verdict as their reason.
    let mut hc = Cols::new("hardcore")
        .s("quantity", "", vec![])
        .done()
        .expect("hardcore");
    hc.set_meta("verdict", "hard-core limit not reached");
    hc.set_reason("hard-core limit not reached: none of the 3 φ has a B_p plateau");
    let rows = hardcore_rows(&hc).expect("rows");
    for r in &rows {
        assert_eq!(r.outcome.status(), "empty");
        assert!(
            r.outcome.reason().contains("not reached"),
            "{}",
            r.outcome.reason()
        );
    }
}

#[test]
fn table1_stage_without_stable_windows_is_provisional() {
    let t = run("drifting");
    assert_eq!(t.str("status").expect("status")[0], "provisional");
}

#[test]
fn windows_without_their_coefficients_fall_back_to_the_median_rule_and_say_so() {
    // The fixture's fits_corrected has neither χ² nor a₀…b₃ columns: no
    // window can be traced to its points.
    let t = run("stable");
    let rule = &t.str("rule").expect("rule")[0];
    assert!(rule.contains("median window error"), "{rule}");
    assert!(rule.contains("no window traced"), "{rule}");
}
