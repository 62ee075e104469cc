//! The tables the scaling fits share: the per-window table and its
//! covariances (`fits_plain`, `fits_corrected`), the reason of a table
//! without a result, and the plain fits read back as starts
//! (`fits_corrected`, `logcorr`).

use super::columns::{Cols, count};
use crate::analysis::average::Observable;
use crate::analysis::fit::model::{Plain, ScalingModel};
use crate::analysis::fit::row::{Estimate, FitRow};
use crate::analysis::fit::select::Window;
use crate::store::{Table, TableError};

/// A reason on the table when no window gave a result.
pub(crate) fn explain_if_empty(t: &mut Table, rows: &[FitRow], n_averages: usize) {
    if !rows.iter().any(FitRow::is_ok) {
        let mut by: std::collections::BTreeMap<&str, usize> = std::collections::BTreeMap::new();
        for r in rows {
            *by.entry(r.verdict().0.label()).or_default() += 1;
        }
        let counts = by
            .iter()
            .map(|(v, n)| format!("{n} {v}"))
            .collect::<Vec<_>>()
            .join(", ");
        t.set_reason(format!(
            "none of the {} windows is a result ({counts}; {n_averages} averages; first window: {})",
            rows.len(),
            rows.first().map_or_else(|| "no windows".to_owned(), FitRow::status)
        ));
    }
}

/// The plain fits' parameter vectors (`phiJ, q, inv_znu, a0..a5`) by
/// observable and window, read back from the `fits_plain` table by contract
/// column names: the starts of the `fits_corrected` and `logcorr` scans.
pub(crate) struct PlainStarts {
    /// (observable, γ̇_max bits, x_max bits, parameters).
    rows: Vec<(String, u64, u64, Vec<f64>)>,
}

impl PlainStarts {
    pub(crate) fn read(t: &Table) -> Result<Self, TableError> {
        let obs = t.str("observable")?;
        let g = t.f64("gdot_max")?;
        let x = t.f64("x_max")?;
        let cols: Vec<&[f64]> = Plain
            .param_names()
            .iter()
            .map(|n| t.f64(n))
            .collect::<Result<_, _>>()?;
        let rows = (0..t.n_rows())
            .map(|i| {
                (
                    obs[i].clone(),
                    g[i].to_bits(),
                    x[i].to_bits(),
                    cols.iter().map(|c| c[i]).collect(),
                )
            })
            .collect();
        Ok(PlainStarts { rows })
    }

    /// The plain fit of exactly this window (NaN vectors included: the
    /// caller's scan decides what a failed start means).
    pub(crate) fn exact(&self, obs: Observable, w: &Window) -> Option<Vec<f64>> {
        self.rows
            .iter()
            .find(|(o, g, x, _)| {
                o == obs.name() && *g == w.gdot_max.to_bits() && *x == w.x_max.to_bits()
            })
            .map(|(_, _, _, p)| p.clone())
    }

    /// The plain fit of the same window, or — the corrected grid being its
    /// own — of the plain window of the same x_max nearest in log γ̇_max
    /// (ties → the larger γ̇_max), or of the nearest x_max. NaN vectors
    /// (failed windows) are skipped; `None` → the scan starts from the guess.
    pub(crate) fn nearest(&self, obs: Observable, w: &Window) -> Option<Vec<f64>> {
        let dist = |g: u64, x: u64| {
            let (g, x) = (f64::from_bits(g), f64::from_bits(x));
            ((x / w.x_max).ln().abs(), (g / w.gdot_max).ln().abs(), -g)
        };
        self.rows
            .iter()
            .filter(|(o, _, _, p)| o == obs.name() && p.iter().all(|v| v.is_finite()))
            .min_by(|a, b| {
                let (da, db) = (dist(a.1, a.2), dist(b.1, b.2));
                da.0.total_cmp(&db.0)
                    .then(da.1.total_cmp(&db.1))
                    .then(da.2.total_cmp(&db.2))
            })
            .map(|r| r.3.clone())
    }
}

/// The per-window table shared by `fits_plain` and `fits_corrected`.
/// `narrow`: the narrower-φ-window refits aligned with `rows` (columns
/// `<param>_narrow` for φ_J, q, 1/zν, β, y, and ω/z, ων when corrected).
pub(crate) fn fit_table(
    name: &str,
    rows: &[FitRow],
    corrected: bool,
    narrow: Option<&[Option<FitRow>]>,
) -> Result<Table, TableError> {
    let nan = Estimate {
        value: f64::NAN,
        err: f64::NAN,
    };
    let est = |f: &dyn Fn(&FitRow) -> Option<Estimate>| -> Vec<Estimate> {
        rows.iter().map(|r| f(r).unwrap_or(nan)).collect()
    };
    let verdicts: Vec<_> = rows.iter().map(FitRow::verdict).collect();
    let mut c = Cols::new(name)
        .s(
            "observable",
            "p or sigma",
            rows.iter()
                .map(|r| r.observable.name().to_owned())
                .collect(),
        )
        .f(
            "gdot_max",
            "1/tau_e",
            "window: γ̇ ≤ gdot_max",
            rows.iter().map(|r| r.gdot_max).collect(),
        )
        .f(
            "x_max",
            "1",
            "window: |x| ≤ x_max under the fitted φ_J, 1/zν",
            rows.iter().map(|r| r.x_max).collect(),
        )
        .u(
            "n_points",
            "points in the chosen fit",
            rows.iter().map(|r| count(r.n_points())).collect(),
        )
        .f(
            "chi2_dof",
            "1",
            "χ²/(n_points − n_params)",
            rows.iter()
                .map(|r| r.chi2_dof().unwrap_or(f64::NAN))
                .collect(),
        )
        .b(
            "converged",
            "LM converged, JᵀWJ well conditioned, selection self-consistent",
            rows.iter().map(FitRow::converged).collect(),
        );
    let mut main: Vec<(&str, &str, Vec<Estimate>)> = vec![
        ("phiJ", "φ_J", est(&|r| r.param("phiJ"))),
        ("q", "q = y/zν", est(&|r| r.param("q"))),
        ("inv_znu", "1/zν", est(&|r| r.param("inv_znu"))),
        ("beta", "β = (2 − q)/(1/zν)", est(&FitRow::beta)),
        ("y", "y = q/(1/zν)", est(&FitRow::y)),
    ];
    if corrected {
        main.push((
            "omega_z",
            "ω/z, correction-to-scaling exponent",
            est(&|r| r.param("omega_z")),
        ));
        main.push(("omega_nu", "ων = (ω/z)/(1/zν)", est(&FitRow::omega_nu)));
    }
    for (col, desc, e) in &main {
        c = c.f(col, "1", desc, e.iter().map(|e| e.value).collect()).f(
            &format!("{col}_err"),
            "1",
            "standard error from (JᵀWJ)⁻¹ (full covariance for derived exponents), times err_scale",
            e.iter().map(|e| e.err).collect(),
        );
    }
    if let Some(nr) = narrow {
        // A refit is judged like any window: only a result gives numbers,
        // so an implausible refit (φ_J outside its narrower window, a
        // negative exponent) never stands in the table as a plain value nor
        // enters the audit's narrow check; `narrow_verdict` says which.
        let ne = |f: &dyn Fn(&FitRow) -> Option<Estimate>| -> Vec<f64> {
            nr.iter()
                .map(|r| {
                    r.as_ref()
                        .filter(|r| r.is_ok())
                        .and_then(f)
                        .map_or(f64::NAN, |e| e.value)
                })
                .collect()
        };
        let mut cols: Vec<(&str, Vec<f64>)> = vec![
            ("phiJ", ne(&|r| r.param("phiJ"))),
            ("q", ne(&|r| r.param("q"))),
            ("inv_znu", ne(&|r| r.param("inv_znu"))),
            ("beta", ne(&FitRow::beta)),
            ("y", ne(&FitRow::y)),
        ];
        if corrected {
            cols.push(("omega_z", ne(&|r| r.param("omega_z"))));
            cols.push(("omega_nu", ne(&FitRow::omega_nu)));
        }
        for (col, v) in cols {
            c = c.f(
                &format!("{col}_narrow"),
                "1",
                "the same window refitted on the middle of the φ range (narrow_phi_fraction cut from each end); NaN when not a result",
                v,
            );
        }
        c = c.s(
            "narrow_verdict",
            "the narrower-φ refit's verdict (as `verdict`); `none` where the window is not a result or the refit has no numbers",
            nr.iter()
                .map(|r| r.as_ref().map_or("none", |r| r.verdict().0.label()).to_owned())
                .collect(),
        );
    }
    c = c
        .s("status", "LM outcome: converged(reason), not_converged(reason), ill_conditioned(cond), failed: why", rows.iter().map(FitRow::status).collect())
        .s(
            "selection",
            "self-consistent selection: converged, cycle(k) (member with most points, then lowest χ²_dof), max_iter, diverged, unstable (damped corrected reselection found no acceptable step), failed",
            rows.iter().map(|r| r.selection.label()).collect(),
        )
        .s(
            "verdict",
            "ok (a result), not_self_consistent (the selection cycles between sets whose fits differ beyond their errors), \
             implausible (φ_J outside its points' φ, an exponent of the wrong sign or with error above its value), \
             poor_fit (χ² improbable at its dof: p_value < min_p_value), not_converged",
            verdicts.iter().map(|v| v.0.label().to_owned()).collect(),
        )
        .s(
            "verdict_reason",
            "why the verdict is not ok (empty for ok)",
            verdicts.iter().map(|v| v.1.clone()).collect(),
        )
        .f(
            "cycle_spread",
            "1",
            "cycle selections: largest disagreement of the members' φ_J, q, 1/zν in combined errors (NaN otherwise)",
            rows.iter().map(|r| r.cycle_spread.unwrap_or(f64::NAN)).collect(),
        )
        .u("n_fits", "fits in the selection loop", rows.iter().map(|r| count(r.n_fits)).collect())
        .u("starts", "starts tried on the first selection", rows.iter().map(|r| count(r.starts)).collect())
        .u("starts_agreed", "starts that reached the best χ² (within agree_chi2)", rows.iter().map(|r| count(r.starts_agreed)).collect())
        .f(
            "condition",
            "1",
            "condition number of JᵀWJ with parameters scaled to unit column norm",
            rows.iter().map(|r| r.fit.outcome.as_ref().map_or(f64::NAN, |s| s.condition)).collect(),
        )
        .f("chi2", "1", "χ² at the minimum", rows.iter().map(|r| r.fit.chi2().unwrap_or(f64::NAN)).collect())
        .u("dof", "degrees of freedom: n_points − free parameters", rows.iter().map(|r| count(r.dof())).collect())
        .f("p_value", "1", "P(χ² ≥ chi2) at dof: below min_p_value the verdict is poor_fit", rows.iter().map(FitRow::p_value).collect())
        .f("err_scale", "1", "factor every *_err of the row carries: √chi2_dof where > 1 (PDG), else 1", rows.iter().map(FitRow::err_scale).collect())
        .s(
            "same_points_as",
            "`gdot_max/x_max` of the earlier window that selected the same points (this row repeats its fit and is not counted again); empty when none",
            rows.iter()
                .map(|r| r.same_points_as.map_or(String::new(), |(g, x)| format!("{g}/{x}")))
                .collect(),
        );
    if corrected {
        c = c.b(
            "omega_resolved",
            "ω/z inside omega_plausible and larger than its error",
            rows.iter()
                .map(|r| r.omega_resolved == Some(true))
                .collect(),
        );
    }
    let names: Vec<&'static str> = rows
        .first()
        .map(|r| r.param_names.clone())
        .unwrap_or_default();
    for n in names
        .iter()
        .filter(|n| !matches!(**n, "phiJ" | "q" | "inv_znu" | "omega_z"))
    {
        let e = est(&|r| r.param(n));
        c = c
            .f(
                n,
                "1",
                "scaling-function coefficient",
                e.iter().map(|e| e.value).collect(),
            )
            .f(
                &format!("{n}_err"),
                "1",
                "its standard error",
                e.iter().map(|e| e.err).collect(),
            );
    }
    c.done()
}

/// Long-format covariance of every window that has numbers.
pub(crate) fn covariance_table(name: &str, rows: &[FitRow]) -> Result<Table, TableError> {
    let (mut obs, mut g, mut x, mut ri, mut ci, mut v) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    for r in rows {
        let Ok(s) = &r.fit.outcome else { continue };
        for (i, a) in r.param_names.iter().enumerate() {
            for (j, b) in r.param_names.iter().enumerate() {
                obs.push(r.observable.name().to_owned());
                g.push(r.gdot_max);
                x.push(r.x_max);
                ri.push((*a).to_owned());
                ci.push((*b).to_owned());
                v.push(s.cov(i, j));
            }
        }
    }
    Cols::new(name)
        .s("observable", "p or sigma", obs)
        .f("gdot_max", "1/tau_e", "window γ̇_max", g)
        .f("x_max", "1", "window x_max", x)
        .s("row", "parameter of the row", ri)
        .s("col", "parameter of the column", ci)
        .f(
            "cov",
            "1",
            "(JᵀWJ)⁻¹ element, not rescaled by χ²_dof; 0 for held parameters",
            v,
        )
        .done()
}
