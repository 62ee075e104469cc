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
//! - **statistical** (`<p>_err`): the standard error of that weighted mean.
//!   The windows share most of their points, so their estimates are
//!   correlated: with each window's response to every point it fitted
//!   ([`crate::fit::influence`], times the window's √χ²_dof scale where that
//!   exceeds 1), the mean's response to point i is Σ_w c_w ∂θ_w/∂yᵢ (c_w
//!   its weights) and its variance Σ over state points of the p and σ
//!   responses with the points' errors and their p–σ correlation ρ. One
//!   window gives its own error. Without the responses (a table written
//!   without the points) the error is the median single-window error, a
//!   bound that does not shrink with the number of windows, and the rule
//!   says so;
//! - **systematic** (`<p>_sys`): how much more the candidates' values
//!   scatter than statistics alone makes them: s² is the sample variance of
//!   the windows' values and E₀[s²] = (tr C − 1ᵀC1/m)/(m − 1) its
//!   expectation from the windows' covariance C alone (m windows), and
//!   sys = √(s² − E₀[s²]) where that excess is significant, more than
//!   [`SYS_SIGNIFICANCE`] standard deviations of s² under statistics alone
//!   (√Var₀[s²], Var₀[s²] = 2 tr(ACAC)/(m − 1)², A the centring matrix),
//!   else 0. Windows that agree to within their shared noise have no
//!   systematic error; the raw spread would count that noise twice, once
//!   in each term. NaN with a single window; the raw spread where the
//!   responses are missing.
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
//!
//! The files: this one holds the table's types and the paper's rows;
//! `pooled` combines windows into one value with its statistical and
//! systematic errors, `rows` builds this run's rows and interleaves them
//! with the paper's, `markdown` writes the table.

mod markdown;
mod pooled;
mod rows;
#[cfg(test)]
mod tests;

pub use markdown::*;
pub use pooled::*;
pub use rows::*;

use crate::average::Observable;
use crate::fit::row::Estimate;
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
    /// ω/z inside the fits' plausible range and larger than its error: the
    /// fits stage's `omega_resolved`, the rule the audit applies to ω/z. A
    /// window at the corrected form's degenerate end (ω/z → 0, where
    /// γ̇^{ω/z} is a constant the amplitude absorbs) has a small, meaningless
    /// error there and would dominate the pooled values.
    pub omega_resolved: bool,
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
    /// How the values respond to the points the window fitted, each point
    /// once; `None` where the points were not available (the pooled error
    /// then falls back to the median window error).
    pub responses: Option<Vec<PointResponse>>,
}

/// One fitted point's pull on a window's quantities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointResponse {
    /// The state point, as an index shared by every window of the table
    /// (a p and a σ window with the same index fitted the same run's p and
    /// σ).
    pub point: usize,
    /// σᵢ ∂θ_k/∂yᵢ for each quantity in [`Param::ALL`] order, times the
    /// window's error scale (√χ²_dof where > 1): Σᵢ of the squares is the
    /// square of the window's stated error.
    pub d: [f64; 7],
}

impl WindowFit {
    fn get(&self, p: Param) -> Estimate {
        self.values[p as usize]
    }

    fn usable(&self, s: &Table1Settings) -> bool {
        let w = self.get(Param::OmegaZ);
        self.converged
            && self.omega_resolved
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

/// Settings of the selection rule, and what the pooled error needs to
/// know of the data.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1Settings {
    /// Largest acceptable χ²_dof (rule 2).
    pub chi2_dof_max: f64,
    /// Correlation of a state point's p and σ errors (they come from the
    /// same runs): read off the averages by the stage, not a choice. The
    /// default 1 (fully correlated) is what to assume without them.
    pub p_sigma_corr: f64,
}

impl Default for Table1Settings {
    fn default() -> Self {
        Self {
            chi2_dof_max: 2.0,
            p_sigma_corr: 1.0,
        }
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
