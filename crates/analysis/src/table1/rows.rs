//! This run's rows of Table I: the corrected fits' row by the selection
//! rule, the hard-core rows and the μ(γ̇) row, interleaved with the
//! paper's.

use crate::average::Observable;
use crate::fit::row::Estimate;
use crate::hardcore::{HardcoreFit, Quantity};
use crate::mu_at_phij::MuAtPhiJ;
use crate::outcome::Outcome;

use super::{
    NO_SYS, NO_WIDEN, NONE, Param, SYS_SIGNIFICANCE, Table1Row, Table1Settings, WindowFit, combine,
    combine_correlated, est, missing_paper_row, paper_rows,
};

/// The first of each set of windows that are the same fit (same observable
/// and [`WindowFit::identity`]), in input order; a stable duplicate marks
/// the kept one stable.
fn distinct(ws: Vec<&WindowFit>) -> Vec<&WindowFit> {
    let mut out: Vec<&WindowFit> = Vec::new();
    for w in ws {
        let same = |o: &&WindowFit| o.observable == w.observable && o.identity == w.identity;
        match out.iter().position(same) {
            Some(k) if w.stable && !out[k].stable => out[k] = w,
            Some(_) => {}
            None => out.push(w),
        }
    }
    out
}

/// The "this run (corrected fits)" row by the module rule.
#[must_use]
pub fn from_windows(windows: &[WindowFit], s: &Table1Settings) -> Table1Row {
    let usable: Vec<&WindowFit> = distinct(windows.iter().filter(|w| w.usable(s)).collect());
    let stable: Vec<&WindowFit> = usable.iter().copied().filter(|w| w.stable).collect();
    let (chosen, rule, outcome) = if !stable.is_empty() {
        (
            stable,
            format!(
                "stable windows of the audit, converged, ω/z resolved, χ²_dof <= {}; p and σ pooled; \
                 weighted mean",
                s.chi2_dof_max
            ),
            Outcome::Ok,
        )
    } else if !usable.is_empty() {
        // Smallest γ̇_max available per observable.
        let mut pick = Vec::new();
        for obs in Observable::ALL {
            let of: Vec<&WindowFit> = usable
                .iter()
                .copied()
                .filter(|w| w.observable == obs)
                .collect();
            if let Some(g) = of.iter().map(|w| w.gdot_max).min_by(f64::total_cmp) {
                pick.extend(
                    of.into_iter()
                        .filter(|w| w.gdot_max.to_bits() == g.to_bits()),
                );
            }
        }
        (
            pick,
            format!(
                "fallback: smallest-γ̇_max windows that converged with ω/z resolved and χ²_dof <= {}",
                s.chi2_dof_max
            ),
            Outcome::Provisional(format!(
                "no window judged stable by the audit ({} of {} windows usable otherwise): \
                 effective values, not a stable estimate",
                usable.len(),
                windows.len()
            )),
        )
    } else {
        return Table1Row {
            key: "corrected",
            source: "this run (corrected fits)".into(),
            values: [NONE; 7],
            sys: NO_SYS,
            widen: NO_WIDEN,
            n_windows: 0,
            rule: String::new(),
            outcome: Outcome::Empty(format!(
                "none of {} corrected-fit windows converged with ω/z resolved and χ²_dof <= {}",
                windows.len(),
                s.chi2_dof_max
            )),
        };
    };
    let mut values = [NONE; 7];
    let mut sys = NO_SYS;
    let correlated = chosen.iter().all(|w| w.responses.is_some());
    for p in Param::ALL {
        let c = correlated
            .then(|| combine_correlated(&chosen, p, s.p_sigma_corr))
            .flatten()
            .unwrap_or_else(|| combine(&chosen.iter().map(|w| w.get(p)).collect::<Vec<_>>()));
        values[p as usize] = c.stat;
        sys[p as usize] = c.sys;
    }
    let errors = if correlated {
        format!(
            "statistical error of the mean from the windows' responses to their shared points \
             (p–σ error correlation {:.3}); systematic: the windows' spread beyond the spread \
             statistics alone gives, where significant (> {}σ of that spread)",
            s.p_sigma_corr, SYS_SIGNIFICANCE
        )
    } else {
        "statistical error: the median window error (the windows' responses to their points \
         are not available); systematic: the windows' spread"
            .to_owned()
    };
    Table1Row {
        key: "corrected",
        source: "this run (corrected fits)".into(),
        values,
        sys,
        widen: NO_WIDEN,
        n_windows: chosen.len(),
        rule: format!("{rule}; {errors}"),
        outcome,
    }
}

/// The two hard-core rows from the hardcore stage's fits: I(φ) with μ(φ)
/// at the I fit's φ_J, and μ(φ) with φ_J free (the paper's own fit).
#[must_use]
pub fn from_hardcore(fits: &[HardcoreFit]) -> [Table1Row; 2] {
    let find = |q: Quantity| fits.iter().find(|f| f.quantity == q);
    let none = || Outcome::Empty("no fit".into());
    let i = find(Quantity::I).map_or((NONE, NONE, none()), |f| {
        (
            est(f.phi_j, f.phi_j_err),
            est(f.beta, f.beta_err),
            f.outcome.clone(),
        )
    });
    let mu = find(Quantity::Mu).map_or((NONE, none()), |f| {
        (est(f.exponent, f.exponent_err), f.outcome.clone())
    });
    let free = find(Quantity::MuFree).map_or((NONE, NONE, none()), |f| {
        (
            est(f.phi_j, f.phi_j_err),
            est(f.exponent, f.exponent_err),
            f.outcome.clone(),
        )
    });
    [
        hardcore_row(i.0, i.1, &i.2, mu.0, &mu.1),
        hardcore_free_row(free.0, free.1, &free.2),
    ]
}

/// The hard-core row from its numbers (as read back from `hardcore.csv`):
/// φ_J and β from I(φ), ων from μ(φ) with φ_J fixed at the I fit's.
#[must_use]
pub fn hardcore_row(
    phi_j: Estimate,
    beta: Estimate,
    i_outcome: &Outcome,
    omega_nu: Estimate,
    mu_outcome: &Outcome,
) -> Table1Row {
    let mut values = [NONE; 7];
    let mut reasons = Vec::new();
    if i_outcome.is_ok() {
        values[Param::PhiJ as usize] = phi_j;
        values[Param::Beta as usize] = beta;
    } else {
        reasons.push(format!("I fit: {}", i_outcome.reason()));
    }
    if mu_outcome.is_ok() {
        values[Param::OmegaNu as usize] = omega_nu;
    } else {
        reasons.push(format!("μ fit: {}", mu_outcome.reason()));
    }
    let any = values.iter().any(|e| e.value.is_finite());
    Table1Row {
        key: "hardcore_phiJ_fixed",
        source: "this run (hard-core I(φ); μ(φ) with φ_J fixed from I(φ))".into(),
        values,
        sys: NO_SYS,
        widen: NO_WIDEN,
        n_windows: 0,
        rule: "φ_J and β = 2/a from I = C(φ_J − φ)^{1/a}; ων from μ = μ_J + C_μ(φ_J − φ)^{ων} at that φ_J".into(),
        outcome: match (any, reasons.is_empty()) {
            (_, true) => Outcome::Ok,
            (true, false) => Outcome::Provisional(reasons.join("; ")),
            (false, false) => Outcome::Empty(reasons.join("; ")),
        },
    }
}

/// The hard-core μ(φ) fit with φ_J free, beside the paper's (its φ_J and ων).
#[must_use]
pub fn hardcore_free_row(phi_j: Estimate, omega_nu: Estimate, outcome: &Outcome) -> Table1Row {
    let mut values = [NONE; 7];
    if outcome.is_ok() {
        values[Param::PhiJ as usize] = phi_j;
        values[Param::OmegaNu as usize] = omega_nu;
    }
    Table1Row {
        key: "hardcore_phiJ_free",
        source: "this run (hard-core μ(φ), φ_J free)".into(),
        values,
        sys: NO_SYS,
        widen: NO_WIDEN,
        n_windows: 0,
        rule: "φ_J and ων from μ = μ_J + C_μ(φ_J − φ)^{ων} with φ_J free (degenerate with μ_J near ων ≈ 1)".into(),
        outcome: outcome.clone(),
    }
}

/// The "this run (μ(γ̇) at φ ≈ φ_J)" row.
#[must_use]
pub fn from_mu_at_phij(m: &MuAtPhiJ) -> Table1Row {
    mu_row(m.phi, est(m.omega_z, m.omega_z_err), &m.outcome)
}

/// The μ(γ̇) row from its numbers (as read back from `mu_at_phiJ.csv`).
#[must_use]
pub fn mu_row(phi: f64, omega_z: Estimate, outcome: &Outcome) -> Table1Row {
    let mut values = [NONE; 7];
    if outcome.is_ok() {
        values[Param::OmegaZ as usize] = omega_z;
    }
    Table1Row {
        key: "mu_gdot",
        source: if phi.is_finite() {
            format!("this run (μ(γ̇) at φ = {phi})")
        } else {
            "this run (μ(γ̇) at φ ≈ φ_J)".into()
        },
        values,
        sys: NO_SYS,
        widen: NO_WIDEN,
        n_windows: 0,
        rule: "ω/z from μ = h₁ + h₂ γ̇^{ω/z}".into(),
        outcome: outcome.clone(),
    }
}

/// The whole table: this run's rows, each followed by the paper's row of the
/// same analysis.
#[must_use]
pub fn build(
    windows: &[WindowFit],
    hardcore: &[HardcoreFit],
    mu: Option<&MuAtPhiJ>,
    s: &Table1Settings,
) -> Vec<Table1Row> {
    let mu = mu.map_or_else(
        || {
            mu_row(
                f64::NAN,
                NONE,
                &Outcome::Empty("no mu_at_phiJ result".into()),
            )
        },
        from_mu_at_phij,
    );
    assemble(from_windows(windows, s), from_hardcore(hardcore), mu)
}

/// Interleaves this run's rows with the paper's: corrected fits, the paper's
/// Bagnoldian and Newtonian rows; hard-core with φ_J fixed from I(φ), the
/// paper's I(φ); hard-core μ(φ) with φ_J free, the paper's; μ(γ̇), the paper's.
#[must_use]
pub fn assemble(corrected: Table1Row, hardcore: [Table1Row; 2], mu: Table1Row) -> Vec<Table1Row> {
    let mut paper = paper_rows().into_iter();
    let mut next = || paper.next().unwrap_or_else(missing_paper_row);
    let [fixed, free] = hardcore;
    let (bag, newt, hc_i, hc_mu, mu_p) = (next(), next(), next(), next(), next());
    vec![corrected, bag, newt, fixed, hc_i, free, hc_mu, mu, mu_p]
}
