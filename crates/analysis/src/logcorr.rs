//! Logarithmic corrections to scaling (Appendix B, Eq. eA2):
//! p = γ̇^q |ln γ̇|^{c₁} f̃(x), x = (φ − φ_J)/(γ̇^{1/zν} |ln γ̇|^{c₂}),
//! f̃ = exp(Σ_{n=0..5} aₙxⁿ).
//!
//! Three variants over the same window grid as the plain fits: all exponents
//! free; q = 1/zν = 0.4 fixed (Otsuki–Hayakawa, β = 4, y = 1); q = 1/zν =
//! 2/(5.7 + 1) fixed (DeGiuli et al.'s β ≈ 5.7 with y = 1). The model plugs
//! into the fits engineer's `fit::select::self_consistent` and `fit::lm`, so
//! errors (unscaled covariance), χ²_dof and the self-consistent selection are
//! those of the plain and corrected fits (see [`fit_logcorr_window`] for the
//! one addition: a re-seeded second start at each selection).
//!
//! Selection, as the paper's appendix describes, by default: the window's
//! points are selected once, with the plain fit's φ_J and 1/zν and c₂ = 0,
//! and fitted without reselection (`selection = once`); iterating the
//! selection with the fitted c₂ is an option ([`scan_logcorr_mode`]).
//!
//! Starts, as the paper's appendix describes: at each window the plain fit of
//! the same window (φ_J, q, 1/zν, a₀…a₅) with c₁ = c₂ = 0. For the fixed
//! variants the pinned q and 1/zν change the scale of x, so a₀…a₅ are
//! re-seeded from the data by the log-space polynomial fit
//! (`fit::model::log_poly_seed`) at the pinned exponents; φ_J still comes from
//! the plain fit. Windows whose plain fit has no numbers start from the scan's
//! initial guess.

use rayon::prelude::*;

use crate::average::Observable;
use crate::fit::model::{DataPoint, Plain, Role, ScalingModel, log_poly_seed, sort_canonical};
use crate::fit::row::FitRow;
use crate::fit::scan::{ScanSettings, fit_points, multi_start};
use crate::fit::select::{Window, select, self_consistent};

/// Largest ln p the model returns: e^200 ≈ 10⁸⁷ is far above any stress,
/// and its squared residual over thousands of points still fits in an f64.
/// NaN (an overflowing x during a wild step) is treated as above the cap.
pub const LN_CAP: f64 = 200.0;

/// Below −700, e^{ln p} underflows to subnormal/zero.
pub const LN_FLOOR: f64 = 700.0;

/// Which exponents are pinned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Variant {
    /// φ_J, q, 1/zν, c₁, c₂ and a₀…a₅ all free.
    Free,
    /// q = 1/zν = 0.4 (Otsuki & Hayakawa).
    OtsukiHayakawa,
    /// q = 1/zν = 2/6.7 (DeGiuli et al., β = 5.7, y = 1).
    DeGiuli,
}

impl Variant {
    /// All three, in the appendix's order (Figs. fA1/fA2, fA3, fA4).
    pub const ALL: [Variant; 3] = [Variant::Free, Variant::OtsukiHayakawa, Variant::DeGiuli];

    /// The `variant` column of `logcorr.csv`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Variant::Free => "free",
            Variant::OtsukiHayakawa => "oh_fixed",
            Variant::DeGiuli => "degiuli_fixed",
        }
    }

    /// The pinned (q, 1/zν), if any.
    #[must_use]
    pub fn fixed(self) -> Option<(f64, f64)> {
        match self {
            Variant::Free => None,
            Variant::OtsukiHayakawa => Some((0.4, 0.4)),
            Variant::DeGiuli => Some((2.0 / 6.7, 2.0 / 6.7)),
        }
    }

    /// The free mask for [`LogCorr`]'s parameter vector.
    #[must_use]
    pub fn free_mask(self) -> Vec<bool> {
        let mut free = vec![true; LogCorr::NAMES.len()];
        if self.fixed().is_some() {
            free[LogCorr::Q] = false;
            free[LogCorr::INV_ZNU] = false;
        }
        free
    }
}

/// Eq. eA2 with f̃ = exp(5th-order polynomial). Parameters
/// `phiJ, q, inv_znu, c1, c2, a0..a5`. |ln γ̇| needs γ̇ ≠ 1 (γ̇ ≪ 1 always here).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogCorr {
    /// The variant (only its name differs in the model itself).
    pub variant: Variant,
}

impl LogCorr {
    /// Parameter names in vector order.
    pub const NAMES: [&'static str; 11] = [
        "phiJ", "q", "inv_znu", "c1", "c2", "a0", "a1", "a2", "a3", "a4", "a5",
    ];
    /// Index of q.
    pub const Q: usize = 1;
    /// Index of 1/zν.
    pub const INV_ZNU: usize = 2;
    /// Index of c₁.
    pub const C1: usize = 3;
    /// Index of c₂.
    pub const C2: usize = 4;
    /// Index of a₀.
    pub const A0: usize = 5;

    /// ln γ̇ and ln|ln γ̇|.
    fn logs(gdot: f64) -> (f64, f64) {
        let l = gdot.ln();
        (l, l.abs().max(f64::MIN_POSITIVE).ln())
    }
}

impl ScalingModel for LogCorr {
    fn name(&self) -> &'static str {
        match self.variant {
            Variant::Free => "logcorr_free",
            Variant::OtsukiHayakawa => "logcorr_oh_fixed",
            Variant::DeGiuli => "logcorr_degiuli_fixed",
        }
    }
    fn param_names(&self) -> &[&'static str] {
        &Self::NAMES
    }
    fn index(&self, role: Role) -> Option<usize> {
        match role {
            Role::PhiJ => Some(0),
            Role::Q => Some(Self::Q),
            Role::InvZnu => Some(Self::INV_ZNU),
            Role::OmegaZ => None,
        }
    }
    fn eval(&self, params: &[f64], phi: f64, gdot: f64, grad: &mut [f64]) -> f64 {
        let (phij, q, s, c1, c2) = (params[0], params[1], params[2], params[3], params[4]);
        let (l, ll) = Self::logs(gdot);
        // g = 1/(γ̇^{1/zν} |ln γ̇|^{c₂}), x = (φ − φ_J) g
        let g = (-s * l - c2 * ll).exp();
        let x = (phi - phij) * g;
        let mut a = 0.0;
        let mut da = 0.0;
        for &c in params[Self::A0..].iter().rev() {
            da = da * x + a;
            a = a * x + c;
        }
        let lnf = q * l + c1 * ll + a;
        if lnf < -LN_FLOOR {
            // Underflow: f = 0 exactly and so is its gradient (avoids 0·∞).
            grad.iter_mut().for_each(|g| *g = 0.0);
            return 0.0;
        }
        if lnf.is_nan() || lnf > LN_CAP || !x.is_finite() {
            // Capped: a huge but finite residual that MINPACK rejects, not a
            // NaN (inf·0) that would abort the self-consistent selection when
            // a wild intermediate polynomial meets newly selected points.
            grad.iter_mut().for_each(|g| *g = 0.0);
            return LN_CAP.exp();
        }
        let f = lnf.exp();
        let fdx = f * da;
        grad[0] = -fdx * g;
        grad[1] = f * l;
        grad[2] = -fdx * x * l;
        grad[3] = f * ll;
        grad[4] = -fdx * x * ll;
        let mut xn = 1.0;
        for gr in &mut grad[Self::A0..] {
            *gr = f * xn;
            xn *= x;
        }
        f
    }
    fn scaling_x(&self, params: &[f64], phi: f64, gdot: f64) -> f64 {
        let (l, ll) = Self::logs(gdot);
        (phi - params[0]) * (-params[2] * l - params[4] * ll).exp()
    }
}

/// The start of one window (module docs): from the plain fit's parameter
/// vector when there is one, else from the scan's guess.
#[must_use]
pub fn start_from_plain(
    variant: Variant,
    plain: Option<&[f64]>,
    points: &[DataPoint],
    window: &Window,
    settings: &ScanSettings,
) -> Vec<f64> {
    let mut t = vec![0.0; LogCorr::NAMES.len()];
    let g = &settings.guess;
    match plain {
        Some(p) => {
            t[0..3].copy_from_slice(&p[0..3]);
            t[LogCorr::A0..].copy_from_slice(&p[3..9]);
        }
        None => {
            t[0] = g.phi_j;
            t[1] = g.q;
            t[2] = g.inv_znu;
        }
    }
    let reseed = plain.is_none() || variant.fixed().is_some();
    if let Some((q, s)) = variant.fixed() {
        t[1] = q;
        t[2] = s;
    }
    if reseed {
        let model = LogCorr { variant };
        let sel = select(&model, &t, points, window);
        let sub: Vec<DataPoint> = sel.iter().map(|&i| points[i]).collect();
        t = reseed_poly(&model, &sub, &t);
    }
    if variant.fixed().is_some() {
        // Pinned exponents move x far from the plain fit's: fit φ_J and the
        // polynomial first with c₁ = c₂ = 0 held, so the full fit starts in
        // the right basin instead of from a polynomial that only the selected
        // points' narrow x range constrains.
        let model = LogCorr { variant };
        let sel = select(&model, &t, points, window);
        let sub: Vec<DataPoint> = sel.iter().map(|&i| points[i]).collect();
        let mut free = variant.free_mask();
        free[LogCorr::C1] = false;
        free[LogCorr::C2] = false;
        if let Ok(sol) = fit_points(&model, &sub, &t, &free, &settings.lm).outcome {
            t = sol.params;
        }
    }
    t
}

/// `theta` with a₀…a₅ replaced by the log-space polynomial fit to `points`
/// at theta's φ_J, q, 1/zν, c₁, c₂ (degree lowered when points are few;
/// unchanged when even a constant cannot be fitted).
#[must_use]
pub fn reseed_poly(model: &LogCorr, points: &[DataPoint], theta: &[f64]) -> Vec<f64> {
    let mut t = theta.to_vec();
    let xs: Vec<f64> = points
        .iter()
        .map(|d| model.scaling_x(&t, d.phi, d.gdot))
        .collect();
    let shift: Vec<f64> = points
        .iter()
        .map(|d| {
            let (l, ll) = LogCorr::logs(d.gdot);
            t[LogCorr::Q] * l + t[LogCorr::C1] * ll
        })
        .collect();
    for degree in (0..=Plain::DEGREE).rev() {
        if let Some(c) = log_poly_seed(points, &xs, &shift, degree) {
            t[LogCorr::A0..].iter_mut().for_each(|v| *v = 0.0);
            t[LogCorr::A0..LogCorr::A0 + c.len()].copy_from_slice(&c);
            break;
        }
    }
    t
}

/// One window: the fits engineer's self-consistent selection
/// (`fit::select::self_consistent`, same cycle rule, same `max_fits`), with a
/// two-start fitter at every selection: the previous fit's parameters, and
/// the same with the polynomial re-seeded on the new set. A polynomial fitted
/// on a narrow x range extrapolates wildly onto points a re-selection adds
/// (and can underflow every one of them: a singular Jacobian), so the second
/// start keeps the loop going; the better fit (converged first, then lower χ²)
/// is kept and `starts_agreed` says whether both reached it.
#[must_use]
pub fn fit_logcorr_window(
    variant: Variant,
    observable: Observable,
    points: &[DataPoint],
    window: &Window,
    start: &[f64],
    settings: &ScanSettings,
) -> FitRow {
    fit_logcorr_window_with(variant, observable, points, window, start, None, settings)
}

/// [`fit_logcorr_window`], or — with `once = Some(plain)` — the paper's
/// procedure: the window's points selected once, with the plain fit's φ_J
/// and 1/zν and c₂ = 0 (x = (φ − φ_J)/γ̇^{1/zν}), then fitted without
/// reselection (selection `once`). Iterating the selection with the fitted
/// c₂ is a feedback the appendix does not have.
#[must_use]
pub fn fit_logcorr_window_with(
    variant: Variant,
    observable: Observable,
    points: &[DataPoint],
    window: &Window,
    start: &[f64],
    once: Option<&[f64]>,
    settings: &ScanSettings,
) -> FitRow {
    let model = LogCorr { variant };
    let free = variant.free_mask();
    let fitter = |sub: &[DataPoint], st: &[f64], _: usize| {
        let starts = [st.to_vec(), reseed_poly(&model, sub, st)];
        multi_start(
            &model,
            sub,
            &starts,
            &free,
            &settings.lm,
            settings.agree_chi2,
        )
    };
    let sc = match once {
        Some(plain) => {
            let selected = select(&Plain, plain, points, window);
            let sub: Vec<DataPoint> = selected.iter().map(|&i| points[i]).collect();
            let attempt = fitter(&sub, start, 0);
            let failed = attempt.fit.outcome.is_err();
            crate::fit::select::SelfConsistent {
                attempt,
                selected,
                selection: if failed {
                    crate::fit::select::Selection::Failed
                } else {
                    crate::fit::select::Selection::Once
                },
                n_fits: 1,
                cycle_spread: None,
            }
        }
        None => self_consistent(&model, points, window, start, settings.max_fits, fitter),
    };
    FitRow {
        model: model.name().to_owned(),
        observable,
        gdot_max: window.gdot_max,
        x_max: window.x_max,
        param_names: model.param_names().to_vec(),
        free,
        fit: sc.attempt.fit,
        selection: sc.selection,
        n_fits: sc.n_fits,
        starts: sc.attempt.starts,
        starts_agreed: sc.attempt.agreed,
        omega_resolved: None,
        cycle_spread: sc.cycle_spread,
        phi_used: crate::fit::scan::phi_range(points, &sc.selected),
        selected: sc.selected,
        min_p_value: settings.min_p_value,
        same_points_as: None,
    }
}

/// One variant over the whole grid for one observable. `plain` = the plain
/// scan's rows for the same observable (matched by window, bit-exact).
/// Row order: the grid's (γ̇_max outer, x_max inner); rayon over windows,
/// each window sequential, so the result does not depend on thread count.
#[must_use]
pub fn scan_logcorr(
    variant: Variant,
    points: &[DataPoint],
    observable: Observable,
    plain: &[FitRow],
    settings: &ScanSettings,
) -> Vec<FitRow> {
    let lookup = |w: &Window| {
        plain
            .iter()
            .find(|r| {
                r.observable == observable
                    && r.gdot_max.to_bits() == w.gdot_max.to_bits()
                    && r.x_max.to_bits() == w.x_max.to_bits()
            })
            .and_then(|r| r.fit.outcome.as_ref().ok().map(|s| s.params.clone()))
    };
    scan_logcorr_with(variant, points, observable, &lookup, settings)
}

/// [`scan_logcorr`] with the plain fit's parameter vector (`phiJ, q,
/// inv_znu, a0..a5`) of each window supplied by `plain_params` — e.g. read
/// back from the `fits_plain` table; `None` (or any non-finite entry) = start
/// from the scan's guess.
#[must_use]
pub fn scan_logcorr_with<F>(
    variant: Variant,
    points: &[DataPoint],
    observable: Observable,
    plain_params: &F,
    settings: &ScanSettings,
) -> Vec<FitRow>
where
    F: Fn(&Window) -> Option<Vec<f64>> + Sync,
{
    scan_logcorr_mode(variant, points, observable, plain_params, false, settings)
}

/// [`scan_logcorr_with`] with the selection mode: `iterate = false` is the
/// paper's single selection from the plain fit's window (windows without a
/// plain fit select once from the start instead); `true` iterates the
/// selection with the fitted parameters.
#[must_use]
pub fn scan_logcorr_mode<F>(
    variant: Variant,
    points: &[DataPoint],
    observable: Observable,
    plain_params: &F,
    iterate: bool,
    settings: &ScanSettings,
) -> Vec<FitRow>
where
    F: Fn(&Window) -> Option<Vec<f64>> + Sync,
{
    let mut pts = points.to_vec();
    sort_canonical(&mut pts);
    settings
        .windows()
        .par_iter()
        .map(|w| {
            let plain = plain_params(w).filter(|p| p.len() == 9 && p.iter().all(|v| v.is_finite()));
            let start = start_from_plain(variant, plain.as_deref(), &pts, w, settings);
            if iterate {
                return fit_logcorr_window(variant, observable, &pts, w, &start, settings);
            }
            // The selection parameters: the plain fit's (or the guess), c₂ = 0.
            let sel = plain.unwrap_or_else(|| {
                let mut g = vec![0.0; Plain.n_params()];
                g[0] = settings.guess.phi_j;
                g[2] = settings.guess.inv_znu;
                g
            });
            fit_logcorr_window_with(variant, observable, &pts, w, &start, Some(&sel), settings)
        })
        .collect()
}

/// All three variants, variant-major, for one observable.
#[must_use]
pub fn scan_all(
    points: &[DataPoint],
    observable: Observable,
    plain: &[FitRow],
    settings: &ScanSettings,
) -> Vec<(Variant, FitRow)> {
    Variant::ALL
        .iter()
        .flat_map(|&v| {
            scan_logcorr(v, points, observable, plain, settings)
                .into_iter()
                .map(move |r| (v, r))
        })
        .collect()
}
