use super::*;
use crate::report::frame::Column;

#[test]
fn fit_counts_read_the_verdict_column() {
    let t = Frame::new().with(
        "verdict",
        Column::Str(vec!["ok".into(), "implausible".into(), "ok".into()]),
    );
    assert_eq!(fits_line(&t), "2 of 3 distinct windows ok (1 implausible)");
    // A repeated point set is counted once, and named.
    let rep = Frame::new()
        .with(
            "verdict",
            Column::Str(vec!["ok".into(), "poor_fit".into(), "ok".into()]),
        )
        .with(
            "same_points_as",
            Column::Str(vec![String::new(), String::new(), "1e-4/0.6".into()]),
        );
    assert_eq!(
        fits_line(&rep),
        "1 of 2 distinct windows ok (1 poor fit, 1 repeat an earlier window's points)"
    );
    let none = Frame::new().with("verdict", Column::Str(vec!["not_self_consistent".into()]));
    assert_eq!(
        fits_line(&none),
        "no window gives a result (1 not self consistent)"
    );
    let old = Frame::new().with("converged", Column::Bool(vec![true, false]));
    assert!(fits_line(&old).contains("only convergence is known"));
    // Small data: windows that could not be fitted for want of points.
    let few = |status: [&str; 2]| {
        Frame::new()
            .with(
                "verdict",
                Column::Str(vec!["not_converged".into(), "not_converged".into()]),
            )
            .with("status", Column::Str(status.map(String::from).to_vec()))
    };
    let too_few = "failed: too few points: 1 points for 9 free parameters";
    assert_eq!(
        fits_line(&few([too_few, too_few])),
        "too few points: each of the 2 windows holds no more points than the fit has parameters"
    );
    assert_eq!(
        fits_line(&few([too_few, "failed: no convergence"])),
        "no window gives a result (1 not converged, 1 with too few points)"
    );
}

#[test]
fn finite_size_without_rows_or_without_misses_says_no_none() {
    let mut input = ReportInput::default();
    let empty = Frame::new()
        .with("N", Column::F64(vec![]))
        .with("has_plateau", Column::Bool(vec![]))
        .with_meta("reason", "only one N in the averages");
    input.tables.insert("finite_size".into(), empty);
    let v = verdicts(&input);
    let f = v
        .iter()
        .find(|v| v.analysis == "finite size")
        .expect("line");
    assert_eq!(f.text, "only one N in the averages");
    let all = Frame::new()
        .with("N", Column::F64(vec![64.0]))
        .with("has_plateau", Column::Bool(vec![true]));
    input.tables.insert("finite_size".into(), all);
    let v = verdicts(&input);
    let f = v
        .iter()
        .find(|v| v.analysis == "finite size")
        .expect("line");
    assert!(!f.text.contains("none for N"), "{}", f.text);
    assert!(f.text.ends_with("for N = 64 ()"), "{}", f.text);
}

#[test]
fn table1_of_too_few_points_says_so() {
    let mut input = ReportInput::default();
    input.tables.insert(
        "table1".into(),
        Frame::new()
            .with("source", Column::Str(vec!["this run (corrected)".into()]))
            .with("status", Column::Str(vec!["empty".into()]))
            .with(
                "reason",
                Column::Str(vec!["none of 2 windows converged".into()]),
            ),
    );
    let few = "failed: too few points: 1 points for 9 free parameters";
    input.tables.insert(
        "fits_corrected".into(),
        Frame::new()
            .with(
                "verdict",
                Column::Str(vec!["not_converged".into(), "not_converged".into()]),
            )
            .with("status", Column::Str(vec![few.into(), few.into()])),
    );
    let v = verdicts(&input);
    assert_eq!(
        v[0].text,
        "empty — too few points: each of the 2 corrected-fit windows holds no more points than the fit has parameters"
    );
    // One window that had the points but did not converge: the stage's words.
    input.tables.insert(
        "fits_corrected".into(),
        Frame::new()
            .with(
                "verdict",
                Column::Str(vec!["not_converged".into(), "not_converged".into()]),
            )
            .with(
                "status",
                Column::Str(vec![few.into(), "failed: no convergence".into()]),
            ),
    );
    assert_eq!(
        verdicts(&input)[0].text,
        "empty — none of 2 windows converged"
    );
}

#[test]
fn an_unfitted_hard_core_line_gives_the_stages_count_of_usable_points() {
    let mut input = ReportInput::default();
    let why = "0 usable hard-core points (need >= 4 for 3 parameters + 1 dof)";
    input.tables.insert(
        "hardcore".into(),
        Frame::new()
            .with("quantity", Column::Str(vec!["I".into()]))
            .with("phiJ", Column::F64(vec![f64::NAN]))
            .with("n_points", Column::F64(vec![0.0]))
            .with("status", Column::Str(vec!["empty".into()]))
            .with("reason", Column::Str(vec![why.into()])),
    );
    assert_eq!(hardcore_line(&input), format!("empty: {why}"));
    // Fitted but rejected: how many points, and why.
    input.tables.insert(
        "hardcore".into(),
        Frame::new()
            .with("quantity", Column::Str(vec!["I".into()]))
            .with("n_points", Column::F64(vec![6.0]))
            .with("status", Column::Str(vec!["poor_fit".into()]))
            .with("reason", Column::Str(vec!["p = 4.9e-6 < 1e-3".into()])),
    );
    assert_eq!(
        hardcore_line(&input),
        "poor_fit from 6 points: p = 4.9e-6 < 1e-3"
    );
}

fn hardcore_i(phi_j: f64, phi_max: f64, status: &str) -> ReportInput {
    let mut input = ReportInput::default();
    input.tables.insert(
        "hardcore".into(),
        Frame::new()
            .with("quantity", Column::Str(vec!["I".into(), "mu".into()]))
            .with("phiJ", Column::F64(vec![phi_j, phi_j]))
            .with("phi_max", Column::F64(vec![phi_max, 0.5]))
            .with("status", Column::Str(vec![status.into(), "ok".into()])),
    );
    input
}

#[test]
fn a_hard_core_gap_wider_than_the_paper_is_a_departure() {
    // This laptop campaign: points to 0.832, φ_J = 0.83955.
    let dep = departures(&hardcore_i(0.83955, 0.832, "ok"));
    let line = dep.iter().find(|l| l.starts_with("Hard-core points reach"));
    let line = line.unwrap_or_else(|| panic!("no gap line in {dep:?}"));
    assert!(line.contains("φ = 0.832, 0.0076 below"), "{line}");
    assert!(line.contains("0.0006 below its"), "{line}");
    // The paper's own gap, or a smaller one, is not a departure; nor is
    // the gap of a fit that is not a result.
    for input in [
        hardcore_i(0.84314, 0.8425, "ok"),
        hardcore_i(0.8433, 0.8430, "ok"),
        hardcore_i(0.83955, 0.832, "failed"),
    ] {
        let dep = departures(&input);
        assert!(
            !dep.iter().any(|l| l.starts_with("Hard-core points reach")),
            "{dep:?}"
        );
    }
}

/// The campaign's declared departures (`[report].departures`) are
/// listed, after those read off the tables, each once.
#[test]
fn declared_departures_are_listed_after_the_read_ones() {
    let mut input = hardcore_i(0.83955, 0.832, "ok");
    let read = departures(&input);
    input.declared_departures = vec!["N = 512 against N = 2048: p lower by 11.8 %".into()];
    let dep = departures(&input);
    assert_eq!(dep.len(), read.len() + 1, "{dep:?}");
    assert_eq!(dep[..read.len()], read[..]);
    assert_eq!(
        dep.last().map(String::as_str),
        Some("N = 512 against N = 2048: p lower by 11.8 %")
    );
}

#[test]
fn hardcore_verdict_from_metadata_wins() {
    let mut input = ReportInput::default();
    input.tables.insert(
        "hardcore".into(),
        Frame::new().with_meta("verdict", "hard-core limit not reached"),
    );
    let v = verdicts(&input);
    let h = v
        .iter()
        .find(|v| v.analysis == "hard-core")
        .expect("a line");
    assert_eq!(h.text, "hard-core limit not reached");
}

/// The χ² trend is read, not asserted: rising as γ̇_max falls is named
/// the opposite of the paper with the smallest window's p-values, a
/// falling trend is the paper's, a non-monotonic one neither.
#[test]
fn the_chi2_trend_states_its_direction_and_significance() {
    use super::super::frame::Column;
    let table = |chi: [f64; 6]| {
        Frame::new()
            .with(
                "gdot_max",
                Column::F64(vec![1e-3, 1e-3, 1e-4, 1e-4, 1e-5, 1e-5]),
            )
            .with("chi2_dof", Column::F64(chi.to_vec()))
            .with("p_value", Column::F64(vec![0.5, 0.4, 0.1, 0.1, 1e-9, 2e-8]))
            .with("verdict", Column::Str(vec!["ok".into(); 6]))
    };
    let up = chi2_trend(&table([1.0, 1.2, 3.0, 3.4, 9.0, 11.0])).expect("a trend");
    assert!(up.contains("1.10, 3.20, 10.00"), "{up}");
    assert!(
        up.contains("rising") && up.contains("1.0e-9–2.0e-8"),
        "{up}"
    );
    let down = chi2_trend(&table([9.0, 11.0, 3.0, 3.4, 1.0, 1.2])).expect("a trend");
    assert!(down.contains("as in the paper"), "{down}");
    let zig = chi2_trend(&table([1.0, 1.2, 9.0, 11.0, 3.0, 3.4])).expect("a trend");
    assert!(zig.contains("not monotonic"), "{zig}");
}
