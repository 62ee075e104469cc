//! The paper's Table I for this run, beside the paper's values.
//!
//! # Selection rule (the "this run" row)
//!
//! Candidates are corrected-scaling fit windows that
//! 1. converged (and are well conditioned),
//! 2. have χ²_dof ≤ `chi2_dof_max` (default 2; the paper calls ≲ 1.5
//!    reasonable),
//! 3. have ω/z resolved (finite, with error < value), and
//! 4. are **stable** by the stability audit: the stage marks a window stable
//!    when the audit's verdict for its (observable, x_max) is `stable` for φ_J,
//!    q and 1/zν and the window is one of the audited (smallest γ̇_max) ones.
//!
//! Only windows whose `verdict` is `ok` count as converged (a fit whose χ²
//! is improbable at its degrees of freedom is `poor_fit`, not `ok`), and a
//! window that selected the same points as an earlier one (`same_points_as`)
//! is that fit again and counts once.
//!
//! Windows of p and σ are pooled (the exponents are common to both; y too,
//! as the paper confirms). For each quantity the value is the
//! inverse-variance weighted mean over the candidates. Two errors are
//! stated beside it:
//! - **statistical** (`<p>_err`): the median single-window error, each
//!   window's error already scaled by √χ²_dof where that exceeds 1. Windows
//!   share most of their data, so their errors are not independent and
//!   averaging them must not shrink the error below one window's;
//! - **systematic** (`<p>_sys`): the standard deviation of the candidates'
//!   values — how much the answer moves with the window, which is what the
//!   paper's own Table I errors judge (NaN with a single window).
//!
//! Their combination in quadrature (`<p>_tot`, [`Table1Row::total`]) is what
//! the consistency table and the comparison with the paper use.
//!
//! When no window passes rule 4, the same combination over the windows that
//! pass 1–3 at the smallest γ̇_max available per observable is given with
//! status `provisional`; when none pass 1–3 the row is `empty`.
//!
//! The hard-core rows (φ_J and β = 2/a from I(φ) with ων from μ(φ) at that
//! φ_J; and μ(φ) with φ_J free, the paper's own fit) and the μ(γ̇) row (ω/z)
//! are independent estimates, each listed beside the paper's value of the same
//! analysis; the paper's Newtonian comparison row follows its Bagnoldian one.

use crate::average::Observable;
use crate::fit::row::Estimate;
use crate::hardcore::{HardcoreFit, Quantity};
use crate::mu_at_phij::MuAtPhiJ;
use crate::outcome::Outcome;
use crate::paper;

/// The quantities of Table I, in column order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    /// φ_J.
    PhiJ,
    /// q = y/zν.
    Q,
    /// 1/zν.
    InvZnu,
    /// β = (2 − q)zν.
    Beta,
    /// y = q zν.
    Y,
    /// ω/z.
    OmegaZ,
    /// ων.
    OmegaNu,
}

impl Param {
    /// Column order.
    pub const ALL: [Param; 7] = [
        Param::PhiJ,
        Param::Q,
        Param::InvZnu,
        Param::Beta,
        Param::Y,
        Param::OmegaZ,
        Param::OmegaNu,
    ];

    /// CSV column name (its error column is `<name>_err`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Param::PhiJ => "phiJ",
            Param::Q => "q",
            Param::InvZnu => "inv_znu",
            Param::Beta => "beta",
            Param::Y => "y",
            Param::OmegaZ => "omega_z",
            Param::OmegaNu => "omega_nu",
        }
    }

    /// Markdown header, as in the paper.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Param::PhiJ => "φ_J",
            Param::Q => "q",
            Param::InvZnu => "1/zν",
            Param::Beta => "β",
            Param::Y => "y",
            Param::OmegaZ => "ω/z",
            Param::OmegaNu => "ων",
        }
    }
}

const NONE: Estimate = Estimate {
    value: f64::NAN,
    err: f64::NAN,
};

/// One corrected-fit window as Table I needs it (read from
/// `fits_corrected.csv` and `stability.csv` by the stage).
#[derive(Debug, Clone, PartialEq)]
pub struct WindowFit {
    /// Observable fitted.
    pub observable: Observable,
    /// γ̇_max of the window.
    pub gdot_max: f64,
    /// x_max of the window.
    pub x_max: f64,
    /// Converged and well conditioned.
    pub converged: bool,
    /// χ²_dof.
    pub chi2_dof: f64,
    /// Judged stable by the audit (rule 4).
    pub stable: bool,
    /// (points, χ² bits): two windows of one observable with the same
    /// identity are the same fit (a cycle or a window whose edge selects no
    /// extra point); Table I counts it once.
    pub identity: (u64, u64),
    /// Values in [`Param::ALL`] order (NaN where missing).
    pub values: [Estimate; 7],
}

impl WindowFit {
    fn get(&self, p: Param) -> Estimate {
        self.values[p as usize]
    }

    fn usable(&self, s: &Table1Settings) -> bool {
        let w = self.get(Param::OmegaZ);
        self.converged
            && self.chi2_dof.is_finite()
            && self.chi2_dof <= s.chi2_dof_max
            && w.value.is_finite()
            && w.err.is_finite()
            && w.err < w.value
            && Param::ALL
                .iter()
                .all(|&p| self.get(p).value.is_finite() && self.get(p).err.is_finite())
    }
}

/// Settings of the selection rule.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1Settings {
    /// Largest acceptable χ²_dof (rule 2).
    pub chi2_dof_max: f64,
}

impl Default for Table1Settings {
    fn default() -> Self {
        Self { chi2_dof_max: 2.0 }
    }
}

/// One row of `table1.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1Row {
    /// Which fit the row is, as a stable identifier (the `row` column):
    /// `corrected`, `paper_bagnoldian`, `paper_newtonian`,
    /// `hardcore_phiJ_fixed`, `hardcore_phiJ_free`, `paper_hardcore_I`,
    /// `paper_hardcore_mu_phiJ_free`, `mu_gdot`, `paper_mu_gdot`.
    pub key: &'static str,
    /// Where the numbers come from, e.g. `this run (corrected fits)`.
    pub source: String,
    /// Values in [`Param::ALL`] order with their statistical errors; NaN
    /// where this source has none.
    pub values: [Estimate; 7],
    /// Systematic errors in [`Param::ALL`] order: the spread over the
    /// windows combined; NaN where not estimated (one fit, or a paper row,
    /// whose stated error is its authors' judgement of both).
    pub sys: [f64; 7],
    /// Factors on the total error, in [`Param::ALL`] order: what a closure
    /// test measured the stated total error to under-cover by (1: none).
    pub widen: [f64; 7],
    /// Windows combined (0 for single-fit and paper rows).
    pub n_windows: usize,
    /// Which rule produced the numbers, in words.
    pub rule: String,
    /// Status and reason.
    pub outcome: Outcome,
}

impl Table1Row {
    /// A quantity of the row with its statistical error.
    #[must_use]
    pub fn get(&self, p: Param) -> Estimate {
        self.values[p as usize]
    }

    /// A quantity with its total error: statistical and systematic in
    /// quadrature where a systematic one was estimated, times the row's
    /// closure widening.
    #[must_use]
    pub fn total(&self, p: Param) -> Estimate {
        let e = self.get(p);
        let sys = self.sys[p as usize];
        let quad = if sys.is_finite() {
            e.err.hypot(sys)
        } else {
            e.err
        };
        Estimate {
            value: e.value,
            err: quad * self.widen[p as usize],
        }
    }

    /// The row with its total errors widened by `factors` ([`Param::ALL`]
    /// order), as a closure test measured them.
    #[must_use]
    pub fn widened(mut self, factors: [f64; 7]) -> Self {
        self.widen = factors;
        self
    }
}

const NO_SYS: [f64; 7] = [f64::NAN; 7];
/// No widening.
pub const NO_WIDEN: [f64; 7] = [1.0; 7];

fn est(value: f64, err: f64) -> Estimate {
    Estimate { value, err }
}

/// The paper's rows: Table I (Bagnoldian, and the Newtonian row of Ref.
/// OlssonTeitelScaling it compares with, where β = (1 − q)zν), the values its
/// text gives for the hard-core fits — I(φ): φ_J = 0.84314 and a = 0.526 ±
/// 0.006, so β = 2/a = 3.80 ± 0.04; μ(φ) with φ_J free: φ_J = 0.84308, ων =
/// 0.96 ± 0.19 — and μ(γ̇) at φ = 0.8434 (ω/z = 0.41 ± 0.01). The paper
/// quotes no error on the hard-core φ_J (NaN here). In the order of
/// [`assemble`]: Bagnoldian, Newtonian, hard-core I(φ), hard-core μ(φ), μ(γ̇).
#[must_use]
pub fn paper_rows() -> Vec<Table1Row> {
    let published = |v: &paper::Published| est(v.value, v.err);
    let (a, a_err) = (paper::HARDCORE_I_A.value, paper::HARDCORE_I_A.err);
    let mut hc_i = [NONE; 7];
    hc_i[Param::PhiJ as usize] = est(paper::HARDCORE_I_PHIJ, f64::NAN);
    hc_i[Param::Beta as usize] = est(2.0 / a, 2.0 * a_err / (a * a));
    let mut hc_mu = [NONE; 7];
    hc_mu[Param::PhiJ as usize] = est(paper::HARDCORE_MU_PHIJ, f64::NAN);
    hc_mu[Param::OmegaNu as usize] = published(&paper::HARDCORE_MU_OMEGA_NU);
    let mut mu = [NONE; 7];
    mu[Param::OmegaZ as usize] = published(&paper::MU_GDOT_OMEGA_Z);
    let row = |key, source: &str, values, rule: &str| Table1Row {
        key,
        source: source.into(),
        values,
        sys: NO_SYS,
        widen: NO_WIDEN,
        n_windows: 0,
        rule: rule.into(),
        outcome: Outcome::Ok,
    };
    vec![
        row(
            "paper_bagnoldian",
            "paper (Bagnoldian, Table I)",
            paper::BAGNOLDIAN.map(|v| published(&v)),
            "Vågberg, Olsson & Teitel, PRE 93, 052902 (2016), Table I",
        ),
        row(
            "paper_newtonian",
            "paper (Newtonian comparison, Table I)",
            paper::NEWTONIAN.map(|v| published(&v)),
            "paper, Table I, from Olsson & Teitel (Newtonian rheology, n = 1: β = (1 − q)zν)",
        ),
        row(
            "paper_hardcore_I",
            "paper (hard-core I(φ))",
            hc_i,
            "paper, section \"Hard-core limit\": I = C(φ_J − φ)^{1/a}",
        ),
        row(
            "paper_hardcore_mu_phiJ_free",
            "paper (hard-core μ(φ), φ_J free)",
            hc_mu,
            "paper, section \"Hard-core limit\": μ = μ_J + C_μ(φ_J − φ)^{ων} with φ_J free",
        ),
        row(
            "paper_mu_gdot",
            &format!("paper (μ(γ̇) at φ = {})", paper::MU_GDOT_PHI),
            mu,
            "paper, Eq. (38)",
        ),
    ]
}

/// Windows combined per the module rule: the weighted mean, its statistical
/// error (the median window error) and its systematic one (the spread).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Combined {
    /// Weighted mean and the median single-window error.
    pub stat: Estimate,
    /// Standard deviation of the windows' values (NaN for one window).
    pub sys: f64,
}

/// Combines windows per the module rule.
#[must_use]
pub fn combine(values: &[Estimate]) -> Combined {
    let good: Vec<Estimate> = values
        .iter()
        .copied()
        .filter(|e| e.value.is_finite() && e.err.is_finite() && e.err > 0.0)
        .collect();
    if good.is_empty() {
        return Combined {
            stat: NONE,
            sys: f64::NAN,
        };
    }
    let sw: f64 = good.iter().map(|e| e.err.powi(-2)).sum();
    let mean = good.iter().map(|e| e.value * e.err.powi(-2)).sum::<f64>() / sw;
    let mut errs: Vec<f64> = good.iter().map(|e| e.err).collect();
    errs.sort_by(f64::total_cmp);
    let m = errs.len();
    let median = if m % 2 == 1 {
        errs[m / 2]
    } else {
        0.5 * (errs[m / 2 - 1] + errs[m / 2])
    };
    let sys = if m > 1 {
        let mf = m as f64;
        let avg = good.iter().map(|e| e.value).sum::<f64>() / mf;
        (good.iter().map(|e| (e.value - avg).powi(2)).sum::<f64>() / (mf - 1.0)).sqrt()
    } else {
        f64::NAN
    };
    Combined {
        stat: est(mean, median),
        sys,
    }
}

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
                 weighted mean, error max(median window error, spread)",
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
    for p in Param::ALL {
        let v: Vec<Estimate> = chosen.iter().map(|w| w.get(p)).collect();
        let c = combine(&v);
        values[p as usize] = c.stat;
        sys[p as usize] = c.sys;
    }
    Table1Row {
        key: "corrected",
        source: "this run (corrected fits)".into(),
        values,
        sys,
        widen: NO_WIDEN,
        n_windows: chosen.len(),
        rule,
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

/// `paper_rows` always has five rows; this keeps `assemble` panic-free anyway.
fn missing_paper_row() -> Table1Row {
    Table1Row {
        key: "missing",
        source: String::new(),
        values: [NONE; 7],
        sys: NO_SYS,
        widen: NO_WIDEN,
        n_windows: 0,
        rule: String::new(),
        outcome: Outcome::Empty("internal: paper rows missing".into()),
    }
}

/// "0.84335 ± 0.00010", "5.0 ± 0.4": the error to one significant digit, two
/// when its leading digit is 1 (so rounding loses at most ~25 % of it), and the
/// value to the same decimal place — the paper's Table I convention. "—" when
/// missing, the bare value when the error is.
#[must_use]
pub fn format_estimate(e: Estimate) -> String {
    if !e.value.is_finite() {
        return "—".into();
    }
    if !(e.err.is_finite() && e.err > 0.0) {
        return format!("{}", e.value);
    }
    let mag = e.err.log10().floor();
    let lead = e.err / 10f64.powf(mag);
    let digits = (-(mag as i32) + i32::from(lead < 2.0)).clamp(0, 12);
    let d = digits as usize;
    format!("{:.d$} ± {:.d$}", e.value, e.err)
}

/// `value ± stat ± sys (sys)` with the digits of the smaller of the two
/// errors, or [`format_estimate`] where no systematic error was estimated.
#[must_use]
pub fn format_stat_sys(e: Estimate, sys: f64) -> String {
    if !(e.value.is_finite() && e.err.is_finite() && e.err > 0.0 && sys.is_finite() && sys > 0.0) {
        return format_estimate(e);
    }
    let small = e.err.min(sys);
    let mag = small.log10().floor();
    let lead = small / 10f64.powf(mag);
    let d = (-(mag as i32) + i32::from(lead < 2.0)).clamp(0, 12) as usize;
    format!("{:.d$} ± {:.d$} ± {:.d$} (sys)", e.value, e.err, sys)
}

/// The Markdown version of `table1.csv`: `value ± statistical ±
/// systematic (sys)` where a systematic error was estimated.
#[must_use]
pub fn to_markdown(rows: &[Table1Row]) -> String {
    let mut s = String::from("| source |");
    for p in Param::ALL {
        s.push_str(&format!(" {} |", p.label()));
    }
    s.push_str(" windows | status |\n|---|");
    for _ in Param::ALL {
        s.push_str("---|");
    }
    s.push_str("---|---|\n");
    for r in rows {
        s.push_str(&format!("| {} |", r.source));
        for p in Param::ALL {
            s.push_str(&format!(
                " {} |",
                format_stat_sys(r.get(p), r.sys[p as usize])
            ));
        }
        let status = if r.outcome.is_ok() {
            "ok".to_owned()
        } else {
            format!("{}: {}", r.outcome.status(), r.outcome.reason())
        };
        s.push_str(&format!(
            " {} | {} |\n",
            r.n_windows,
            status.replace('|', "/")
        ));
    }
    for r in rows {
        let w: Vec<String> = Param::ALL
            .iter()
            // Exactly the default (NO_WIDEN) is "not widened".
            .filter(|&&p| r.widen[p as usize].to_bits() != 1f64.to_bits())
            .map(|&p| format!("{} ×{:.2}", p.label(), r.widen[p as usize]))
            .collect();
        if !w.is_empty() {
            s.push_str(&format!(
                "\n{}: the total errors (statistical and systematic in quadrature, `_tot`) are widened by the factors a closure test measured: {}.\n",
                r.source,
                w.join(", ")
            ));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widening_multiplies_the_total_error_only() {
        let mut r = missing_paper_row();
        r.values[Param::Q as usize] = Estimate {
            value: 0.4,
            err: 0.03,
        };
        r.sys[Param::Q as usize] = 0.04;
        // hypot(0.03, 0.04) = 0.05 exactly in decimal; 1e-15 is rounding.
        assert!((r.total(Param::Q).err - 0.05).abs() < 1e-15);
        let mut f = NO_WIDEN;
        f[Param::Q as usize] = 1.5;
        let w = r.widened(f);
        assert!((w.total(Param::Q).err - 0.075).abs() < 1e-15);
        // The statistical and systematic parts stay what they were, and the
        // report says the total was widened.
        assert_eq!(w.get(Param::Q).err.to_bits(), 0.03f64.to_bits());
        assert!(to_markdown(&[w]).contains("q ×1.50"));
        assert!(!to_markdown(&[missing_paper_row()]).contains("widened"));
    }

    #[test]
    fn stat_and_sys_are_both_printed_at_the_smaller_errors_digits() {
        let e = Estimate {
            value: 0.843_21,
            err: 0.000_4,
        };
        assert_eq!(format_stat_sys(e, 0.002), "0.8432 ± 0.0004 ± 0.0020 (sys)");
        // No systematic estimate: the plain form.
        assert_eq!(format_stat_sys(e, f64::NAN), format_estimate(e));
        assert_ne!(format_stat_sys(e, 0.002), format_estimate(e));
    }
}
