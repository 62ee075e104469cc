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

use crate::average::Observable;
use crate::fit::influence::quantity_responses;
use crate::fit::model::{Corrected, DataPoint, ScalingModel};
use crate::fit::row::Estimate;
use crate::fit::select::{Window, select};
use crate::forecast::fisher::FisherFailure;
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

/// Windows combined: the weighted mean, its statistical error and its
/// systematic one (module rule).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Combined {
    /// Weighted mean and its statistical error.
    pub stat: Estimate,
    /// Systematic error (NaN for one window).
    pub sys: f64,
    /// The standard deviation the windows' values would show from
    /// statistics alone, √E₀[s²] (NaN for one window, or without the
    /// windows' responses).
    pub expected_spread: f64,
    /// The standard deviation of the windows' sample variance s² from
    /// statistics alone, √Var₀[s²]: the yardstick of the significance rule
    /// (NaN where `expected_spread` is).
    pub spread_sd: f64,
}

/// Combines windows whose responses to their points are not known: the
/// weighted mean, the median single-window error (windows sharing points
/// must not shrink it) and the raw standard deviation of the values.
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
            expected_spread: f64::NAN,
            spread_sd: f64::NAN,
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
        expected_spread: f64::NAN,
        spread_sd: f64::NAN,
    }
}

/// Combines windows by the module rule from their responses to the points
/// they share: the weighted mean, its standard error, and the spread beyond
/// the one statistics alone gives. `rho` is the correlation of a state
/// point's p and σ errors. `None` when a window with a value lacks its
/// responses.
#[must_use]
pub fn combine_correlated(windows: &[&WindowFit], p: Param, rho: f64) -> Option<Combined> {
    let k = p as usize;
    let good: Vec<&WindowFit> = windows
        .iter()
        .copied()
        .filter(|w| {
            let e = w.get(p);
            e.value.is_finite() && e.err.is_finite() && e.err > 0.0
        })
        .collect();
    if good.is_empty() {
        return Some(Combined {
            stat: NONE,
            sys: f64::NAN,
            expected_spread: f64::NAN,
            spread_sd: f64::NAN,
        });
    }
    let sw: f64 = good.iter().map(|w| w.get(p).err.powi(-2)).sum();
    let c: Vec<f64> = good.iter().map(|w| w.get(p).err.powi(-2) / sw).collect();
    let mean: f64 = good.iter().zip(&c).map(|(w, c)| c * w.get(p).value).sum();
    // Per state point, each window's response to its p and to its σ (a
    // window fits one observable: the other is 0).
    let m = good.len();
    let mut by_point: std::collections::BTreeMap<usize, Vec<[f64; 2]>> =
        std::collections::BTreeMap::new();
    for (j, w) in good.iter().enumerate() {
        let off = usize::from(w.observable != Observable::P);
        for r in w.responses.as_ref()? {
            by_point.entry(r.point).or_insert_with(|| vec![[0.0; 2]; m])[j][off] += r.d[k];
        }
    }
    // The windows' covariance from statistics alone, C = Σ over points of
    // uᵀ Σᵢ v with Σᵢ = [[1, ρ], [ρ, 1]] (the responses are standardised).
    let bilinear =
        |a: [f64; 2], b: [f64; 2]| a[0] * b[0] + a[1] * b[1] + rho * (a[0] * b[1] + a[1] * b[0]);
    let mut cov = vec![0.0; m * m];
    for d in by_point.values() {
        for i in 0..m {
            for j in 0..=i {
                let v = bilinear(d[i], d[j]);
                cov[i * m + j] += v;
                if i != j {
                    cov[j * m + i] += v;
                }
            }
        }
    }
    let var: f64 = (0..m)
        .flat_map(|i| (0..m).map(move |j| (i, j)))
        .map(|(i, j)| c[i] * c[j] * cov[i * m + j])
        .sum();
    let (sys, expected_spread, spread_sd) = if m > 1 {
        let mf = m as f64;
        let avg = good.iter().map(|w| w.get(p).value).sum::<f64>() / mf;
        let s2 = good
            .iter()
            .map(|w| (w.get(p).value - avg).powi(2))
            .sum::<f64>()
            / (mf - 1.0);
        let null = spread_null(&cov, m);
        (systematic(s2, null), null.mean.sqrt(), null.var.sqrt())
    } else {
        (f64::NAN, f64::NAN, f64::NAN)
    };
    Some(Combined {
        stat: est(mean, var.max(0.0).sqrt()),
        sys,
        expected_spread,
        spread_sd,
    })
}

/// How far above its statistical expectation the windows' sample variance
/// must lie, in standard deviations of that variance under statistics
/// alone, before the excess counts as a systematic error. A consistency
/// check that passes adds nothing (Barlow, "Systematic errors: facts and
/// fictions", hep-ex/0207026): without the threshold the excess
/// max(0, s² − E₀) is positive in half of all campaigns whose windows agree
/// exactly, and the closure test on the paper's design measured the
/// resulting over-coverage of 1/zν (0.83). Two standard deviations of this
/// skewed quadratic form pass about 95–97 % of agreeing campaigns.
pub const SYS_SIGNIFICANCE: f64 = 2.0;

/// Mean and variance of the windows' sample variance s² when their values
/// scatter by statistics alone, from their covariance `cov` (m × m, row
/// major): s² = yᵀAy/(m − 1) with A = I − 11ᵀ/m, so for Gaussian values
/// E₀[s²] = tr(AC)/(m − 1) and Var₀[s²] = 2 tr(ACAC)/(m − 1)².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpreadNull {
    /// E₀[s²].
    pub mean: f64,
    /// Var₀[s²].
    pub var: f64,
}

/// [`SpreadNull`] of a covariance matrix (needs m ≥ 2).
#[must_use]
pub fn spread_null(cov: &[f64], m: usize) -> SpreadNull {
    let mf = m as f64;
    let row_mean: Vec<f64> = (0..m)
        .map(|i| cov[i * m..(i + 1) * m].iter().sum::<f64>() / mf)
        .collect();
    let grand = row_mean.iter().sum::<f64>() / mf;
    // (AC A)ᵢⱼ = Cᵢⱼ − r̄ᵢ − r̄ⱼ + ḡ for a symmetric C; tr(ACAC) is the sum
    // of the squares of A C A (A is idempotent and symmetric).
    let centred = |i: usize, j: usize| cov[i * m + j] - row_mean[i] - row_mean[j] + grand;
    let trace: f64 = (0..m).map(|i| centred(i, i)).sum();
    let frob: f64 = (0..m)
        .flat_map(|i| (0..m).map(move |j| (i, j)))
        .map(|(i, j)| centred(i, j).powi(2))
        .sum();
    SpreadNull {
        mean: (trace / (mf - 1.0)).max(0.0),
        var: (2.0 * frob / (mf - 1.0).powi(2)).max(0.0),
    }
}

/// The systematic error from the windows' sample variance `s2`: √(s² − E₀)
/// where the excess is significant ([`SYS_SIGNIFICANCE`]), else 0.
#[must_use]
pub fn systematic(s2: f64, null: SpreadNull) -> f64 {
    let excess = s2 - null.mean;
    if excess > SYS_SIGNIFICANCE * null.var.sqrt() {
        excess.sqrt()
    } else {
        0.0
    }
}

/// A window's responses, and whether they are those of the very set the
/// fit used.
#[derive(Debug, Clone, PartialEq)]
pub struct Traced {
    /// One per point of the set.
    pub responses: Vec<PointResponse>,
    /// The set's χ² under the fitted parameters is the fit's: the set is
    /// the fitted one. `false`: the `n_points` points of smallest |x| are
    /// not it either (a cycle member's set that no |x| cut under its own
    /// parameters gives), and the responses are those of that nearest set.
    pub exact: bool,
}

/// Relative agreement of a recomputed χ² with the fit's on the same
/// points: the same sum in another order, ~n·ε ≈ 10⁻¹³ apart, while one
/// point more or less moves it by about 1/n.
const CHI2_SAME_SET: f64 = 1e-9;

/// The responses ([`PointResponse`]) of a corrected window with fitted
/// parameters `theta` (the [`Corrected`] vector) to its points, each times
/// `err_scale`. `points` are one observable's, in the fits' canonical
/// order, `index[i]` the state point of `points[i]`; `fitted` the fit's
/// point count and χ².
///
/// The set: of the points inside the window's φ and γ̇ range, the
/// `n_points` of smallest |x| under `theta`. For a converged selection
/// that is the |x| ≤ x_max set itself; a selection that ended in a cycle
/// reports the member fitted on the set the *previous* member's
/// parameters selected, which under its own parameters is that cut plus
/// or minus the points nearest the edge. The χ² on the set says whether
/// it is the fitted one ([`Traced::exact`]).
///
/// # Errors
/// Too few points or JᵀWJ singular.
pub fn window_responses(
    theta: &[f64],
    points: &[DataPoint],
    index: &[usize],
    window: &Window,
    fitted: (usize, f64),
    err_scale: f64,
) -> Result<Traced, FisherFailure> {
    let (n_points, chi2) = fitted;
    let model = Corrected;
    let wide = Window {
        x_max: f64::INFINITY,
        ..*window
    };
    let mut by_x: Vec<(f64, usize)> = select(&model, theta, points, &wide)
        .into_iter()
        .map(|i| {
            (
                model.scaling_x(theta, points[i].phi, points[i].gdot).abs(),
                i,
            )
        })
        .collect();
    // Ties in |x| broken by the canonical order, so the set is unique.
    by_x.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut sel: Vec<usize> = by_x.iter().take(n_points).map(|&(_, i)| i).collect();
    sel.sort_unstable();
    let pts: Vec<DataPoint> = sel.iter().map(|&i| points[i]).collect();
    let mut grad = vec![0.0; model.n_params()];
    let found: f64 = pts
        .iter()
        .map(|p| ((p.y - model.eval(theta, p.phi, p.gdot, &mut grad)) / p.err).powi(2))
        .sum();
    // Written so that NaN is not exact.
    let exact = sel.len() == n_points && (found - chi2).abs() <= CHI2_SAME_SET * chi2.abs();
    let r = quantity_responses(&model, theta, &pts)?;
    Ok(Traced {
        responses: sel
            .iter()
            .zip(r)
            .map(|(&i, d)| PointResponse {
                point: index[i],
                d: d.map(|v| v * err_scale),
            })
            .collect(),
        exact,
    })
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
    fn window_responses_are_traced_only_to_the_fitted_set() {
        let m = Corrected;
        let theta = [
            0.84335, 0.38, 0.32, 0.35, -1.0, 2.0, -0.5, 0.1, 0.0, 0.3, 0.5, 0.0, 0.0,
        ];
        let mut g = vec![0.0; m.n_params()];
        let mut pts = Vec::new();
        for i in 0..9 {
            let phi = 0.836 + 0.002 * f64::from(i);
            for (j, gdot) in [1e-4, 4e-5, 1e-5, 4e-6, 1e-6].into_iter().enumerate() {
                let y = m.eval(&theta, phi, gdot, &mut g);
                // Deterministic 1 % scatter so that χ² is not zero.
                let wiggle = 0.01 * (f64::from(i) * 1.3 + j as f64 * 0.7).sin();
                pts.push(DataPoint {
                    phi,
                    gdot,
                    y: y * (1.0 + wiggle),
                    err: 0.01 * y,
                });
            }
        }
        let index: Vec<usize> = (100..100 + pts.len()).collect();
        // γ̇ ≤ 4e-5 and |x| ≤ 0.3: a subset of the 36 points at those rates.
        let window = Window {
            gdot_max: 4e-5,
            x_max: 0.3,
            phi_min: 0.83,
            phi_max: 0.86,
        };
        let chi2_of = |set: &[usize]| -> f64 {
            let mut g = vec![0.0; m.n_params()];
            set.iter()
                .map(|&i| {
                    let p = pts[i];
                    ((p.y - m.eval(&theta, p.phi, p.gdot, &mut g)) / p.err).powi(2)
                })
                .sum()
        };
        let inside = select(&m, &theta, &pts, &window);
        let n = inside.len();
        assert!(n > 14 && n < 36, "{n} points inside");
        let t = window_responses(&theta, &pts, &index, &window, (n, chi2_of(&inside)), 2.0)
            .expect("responses");
        assert!(t.exact);
        assert_eq!(t.responses.len(), n);
        // Traced to the shared state-point indices, not positions.
        assert!(t.responses.iter().all(|x| x.point >= 100));
        let chosen: Vec<DataPoint> = inside.iter().map(|&i| pts[i]).collect();
        let f = crate::forecast::fisher::fisher(&m, &theta, &chosen).expect("fisher");
        let var: f64 = t.responses.iter().map(|x| x.d[0] * x.d[0]).sum();
        // Scale 2: the variance is 4·(JᵀWJ)⁻¹₀₀; 1e-9 relative is rounding.
        assert!((var / (4.0 * f.cov(0, 0)) - 1.0).abs() < 1e-9, "{var}");
        // A cycle member fitted one edge point more: the nearest point
        // outside the cut completes the set exactly.
        let wide = Window {
            x_max: f64::INFINITY,
            ..window
        };
        let edge = select(&m, &theta, &pts, &wide)
            .into_iter()
            .filter(|i| !inside.contains(i))
            .min_by(|&a, &b| {
                let x = |i: usize| m.scaling_x(&theta, pts[i].phi, pts[i].gdot).abs();
                x(a).total_cmp(&x(b))
            })
            .expect("a point outside");
        let mut plus = inside.clone();
        plus.push(edge);
        let t = window_responses(&theta, &pts, &index, &window, (n + 1, chi2_of(&plus)), 1.0)
            .expect("responses");
        assert!(t.exact);
        assert!(t.responses.iter().any(|r| r.point == index[edge]));
        // Deliberately wrong: a χ² off by 10⁻⁶ relative is not the set.
        let off = window_responses(
            &theta,
            &pts,
            &index,
            &window,
            (n, chi2_of(&inside) * (1.0 + 1e-6)),
            1.0,
        )
        .expect("responses");
        assert!(!off.exact);
    }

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
