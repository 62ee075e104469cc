//! Every pair of estimates of one quantity that this run makes in two ways,
//! with their difference in combined standard errors: φ_J from the
//! hard-core I(φ) fit, from the corrected scaling fits and from the plain
//! fits at the smallest γ̇_max; ω/z from μ(γ̇) and from the fits; ων from
//! μ(φ) and from the fits; β from the hard-core 2/a and from the fits. Each
//! side's error is its total (statistical and systematic where both are
//! stated). A pair whose side is not a result is listed, labelled, with no
//! number. The φ at which μ(γ̇) was read is set against each φ_J estimate.

use crate::fit::row::Estimate;
use crate::table1::{Param, Table1Row};

/// One comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct Pair {
    /// `phiJ`, `omega_z`, `omega_nu`, `beta`, or `phi_mu_gdot - phiJ`.
    pub quantity: &'static str,
    /// The first estimate's source, in words.
    pub a_source: String,
    /// The first estimate (total error).
    pub a: Estimate,
    /// The second estimate's source.
    pub b_source: String,
    /// The second estimate (total error).
    pub b: Estimate,
    /// a − b with its error (the two in quadrature: independent analyses
    /// of shared data, so this overstates the error of the difference when
    /// they are positively correlated; the tension it shows is a lower bound).
    pub diff: Estimate,
    /// |a − b| / diff.err.
    pub n_sigma: f64,
    /// `ok`, or why there is no number (`a not a result: …`).
    pub status: String,
}

/// A labelled estimate: its source and, when it is not a result, why.
#[derive(Debug, Clone, PartialEq)]
pub struct Side {
    /// Source, in words.
    pub source: String,
    /// Value and total error.
    pub estimate: Estimate,
    /// `None` for a result; the status and reason otherwise.
    pub not_a_result: Option<String>,
}

impl Side {
    /// The quantity `p` of a Table I row, with its total error; not a result
    /// unless the row is `ok` (or `provisional`, which is named) and has a
    /// finite value.
    #[must_use]
    pub fn of_row(row: &Table1Row, p: Param) -> Self {
        let estimate = row.total(p);
        let status = row.outcome.status();
        // The status alone: the row's reason is in Table I.
        let not_a_result =
            (!(estimate.value.is_finite() && estimate.err.is_finite())).then(|| status.to_owned());
        let source = if status == "provisional" {
            format!("{} [provisional]", row.source)
        } else {
            row.source.clone()
        };
        Side {
            source,
            estimate,
            not_a_result,
        }
    }
}

/// The comparison of `a` and `b` for `quantity`.
#[must_use]
pub fn compare(quantity: &'static str, a: &Side, b: &Side) -> Pair {
    let nan = Estimate {
        value: f64::NAN,
        err: f64::NAN,
    };
    let status = match (&a.not_a_result, &b.not_a_result) {
        (None, None) => "ok".to_owned(),
        (Some(w), _) => format!("a is not a result ({w})"),
        (None, Some(w)) => format!("b is not a result ({w})"),
    };
    let diff = if status == "ok" {
        Estimate {
            value: a.estimate.value - b.estimate.value,
            err: a.estimate.err.hypot(b.estimate.err),
        }
    } else {
        nan
    };
    Pair {
        quantity,
        a_source: a.source.clone(),
        a: a.estimate,
        b_source: b.source.clone(),
        b: b.estimate,
        n_sigma: diff.value.abs() / diff.err,
        diff,
        status,
    }
}

/// The rows of `table1` by key.
fn row<'a>(rows: &'a [Table1Row], key: &str) -> Option<&'a Table1Row> {
    rows.iter().find(|r| r.key == key)
}

/// Every pair this run can compare. `plain_phi_j`: φ_J from the plain fits
/// at the smallest γ̇_max with a result (if any); `mu_phi`: the φ at which
/// μ(γ̇) was read (NaN when none).
#[must_use]
pub fn pairs(rows: &[Table1Row], plain_phi_j: Option<Side>, mu_phi: f64) -> Vec<Pair> {
    let side = |key: &str, p: Param| row(rows, key).map(|r| Side::of_row(r, p));
    let missing = |what: &str| Side {
        source: what.to_owned(),
        estimate: Estimate {
            value: f64::NAN,
            err: f64::NAN,
        },
        not_a_result: Some("absent".into()),
    };
    let get = |key: &str, p: Param, what: &str| side(key, p).unwrap_or_else(|| missing(what));
    let hc = get("hardcore_phiJ_fixed", Param::PhiJ, "hard-core I(φ)");
    let corr = get("corrected", Param::PhiJ, "corrected fits");
    let plain = plain_phi_j.unwrap_or_else(|| missing("plain fits, smallest γ̇_max"));
    let mut out = vec![
        compare("phiJ", &hc, &corr),
        compare("phiJ", &hc, &plain),
        compare("phiJ", &corr, &plain),
        compare(
            "omega_z",
            &get("mu_gdot", Param::OmegaZ, "μ(γ̇)"),
            &get("corrected", Param::OmegaZ, "corrected fits"),
        ),
        compare(
            "omega_nu",
            &get("hardcore_phiJ_fixed", Param::OmegaNu, "hard-core μ(φ)"),
            &get("corrected", Param::OmegaNu, "corrected fits"),
        ),
        compare(
            "beta",
            &get("hardcore_phiJ_fixed", Param::Beta, "hard-core 2/a"),
            &get("corrected", Param::Beta, "corrected fits"),
        ),
    ];
    // Where μ(γ̇) was read, against each φ_J: "at φ_J" is only as good as
    // this distance in units of φ_J's error.
    let at = Side {
        source: "φ of μ(γ̇)".into(),
        estimate: Estimate {
            value: mu_phi,
            err: 0.0,
        },
        not_a_result: (!mu_phi.is_finite()).then(|| "no μ(γ̇) fit".to_owned()),
    };
    for pj in [&hc, &corr, &plain] {
        out.push(compare("phi_mu_gdot - phiJ", &at, pj));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn side(v: f64, e: f64) -> Side {
        Side {
            source: "s".into(),
            estimate: Estimate { value: v, err: e },
            not_a_result: None,
        }
    }

    #[test]
    fn the_difference_is_in_combined_sigma() {
        // The laptop's two φ_J: 0.8396 ± 0.0007 and 0.8463 ± 0.0013.
        let p = compare("phiJ", &side(0.8396, 0.0007), &side(0.8463, 0.0013));
        assert_eq!(p.status, "ok");
        let want = 0.0067 / 0.0007f64.hypot(0.0013);
        // 4.5σ, to rounding of the inputs' last digit.
        assert!((p.n_sigma - want).abs() < 1e-9, "{}", p.n_sigma);
        assert!((p.n_sigma - 4.5).abs() < 0.05);
    }

    #[test]
    fn a_side_that_is_not_a_result_gives_no_number() {
        let mut b = side(0.84, 0.001);
        b.not_a_result = Some("poor_fit".into());
        let p = compare("phiJ", &side(0.8396, 0.0007), &b);
        assert!(p.n_sigma.is_nan());
        assert!(p.status.contains("not a result"), "{}", p.status);
    }
}
