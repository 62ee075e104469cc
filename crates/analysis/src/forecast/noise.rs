//! The noise model: how large the blocking error of p and σ of one run will
//! be, before the run exists.
//!
//! A run's mean has relative error² = 2τ_int·var/(mean²·n): with the
//! correlation *strain* τ_c, n independent pieces ≈ γ_kept/τ_c, and each
//! piece averages over ≈ N/ξ^d independent regions, so
//! `(err/value)² = τ/(N·γ_kept)` with an effective τ(φ, γ̇) that carries the
//! correlation strain, the relative fluctuation and the correlation volume.
//! Near jamming these depend on (φ, γ̇) through the scaling variable
//! x = (φ − φ_J)/γ̇^{1/zν} and a power of γ̇, so the fitted form is
//!
//!   ln τ = c₀ + c₁ ln γ̇ + Σ_{k=1..d} c_{k+1} xᵏ,
//!
//! by least squares on ln τ of every run that is steady *and* whose blocking
//! reached a plateau ([`Run::reliable`]). A run that failed the drift test
//! is still relaxing: its blocking error contains the drift, not the noise
//! of the steady state. A run without a plateau has an error that is a lower
//! bound (the blocking curve was still rising), not a measurement of the
//! noise. Both are predicted, never fitted ([`Exclusions`] counts them).
//!
//! The residual scatter of ln τ is the model's own uncertainty per run; the
//! coefficient covariance adds the uncertainty of the mean prediction. The
//! scatter is not the same for every run: a blocking error estimated from
//! n_b independent blocks is itself uncertain by 1/√(2(n_b − 1)) relative,
//! and n_b ∝ γ_kept/τ_c, so var(ln err) ∝ 1/γ_kept. The calibration fixes
//! that exponent (measured on the laptop campaign: −1.4 ± 0.5 for p,
//! −0.9 ± 0.5 for σ, both consistent with −1) and fits the amplitude, so a
//! short run is predicted with a wider band than a long one.
//! Outside the calibrated x range the polynomial is frozen at the edge (a
//! polynomial extrapolates wildly) and the prediction is flagged.
//!
//! Measured on the committed laptop campaign (N = 512, γ̇ ≥ 5·10⁻⁶): ln N
//! as an extra regressor gets a coefficient −0.05…−0.09, i.e. the 1/N law
//! holds; ln γ_kept as one gets a coefficient far from significant, i.e. the
//! 1/γ_kept law holds. Both are therefore fixed, so scaling strains or N in
//! a what-if means exactly what the formula says.

use nalgebra::{DMatrix, DVector};

use super::{Exponents, ForecastError};
use crate::average::{Average, Observable};

/// Column-equilibrated condition number of XᵀX above which the calibration
/// is refused: the coefficients would carry no digits worth quoting.
const DEGENERATE: f64 = 1e12;

/// One measured state point as the calibration sees it: its averages row,
/// whose errors are the *blocking* errors (for a point pooled over seeds,
/// their blocking error of the mean: what the noise model predicts), and
/// what the calibration needs beyond the row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    /// φ, γ̇, N, p, σ with their blocking errors (μ unused here).
    pub average: Average,
    /// Strain averaged over (after the trim), summed over seeds.
    pub strain_kept: f64,
    /// Blocking reached a plateau for p and σ: the error is a measurement,
    /// not a lower bound.
    pub plateau: bool,
    /// The drift test after the trim passed: the run is in steady state.
    pub steady: bool,
    /// Seeds pooled into this row (1 for a single run).
    pub seeds: u32,
    /// The errors of p and σ the averages table states for the row, which
    /// may exceed the blocking errors above (the seeds' scatter, or a
    /// single run's blocking error times the campaign's scatter/blocking
    /// ratio): what a forecast of the stated errors scales by.
    pub stated: [f64; 2],
}

impl Run {
    /// Steady and with a blocking plateau: the error measures the noise of
    /// the steady state. Only these are fitted and validated against.
    #[must_use]
    pub fn reliable(&self) -> bool {
        self.plateau && self.steady
    }

    fn of(&self, obs: Observable) -> (f64, f64) {
        match obs {
            Observable::P => (self.average.p, self.average.p_err),
            Observable::Sigma => (self.average.sigma, self.average.sigma_err),
        }
    }

    /// ln τ = ln((err/value)²·N·γ_kept), if every factor is positive.
    #[must_use]
    pub fn ln_tau(&self, obs: Observable) -> Option<f64> {
        let (v, e) = self.of(obs);
        #[allow(clippy::cast_precision_loss)] // N ≪ 2^52
        let n = self.average.n as f64;
        let ok = |x: f64| x.is_finite() && x > 0.0;
        (ok(v)
            && ok(e)
            && ok(self.strain_kept)
            && ok(self.average.gdot)
            && self.average.phi.is_finite()
            && n > 0.0)
            .then(|| (2.0 * (e / v).ln()) + n.ln() + self.strain_kept.ln())
    }

    /// Measured relative error.
    #[must_use]
    pub fn rel_err(&self, obs: Observable) -> f64 {
        let (v, e) = self.of(obs);
        e / v
    }
}

/// The fitted τ(φ, γ̇) of one observable.
#[derive(Debug, Clone, PartialEq)]
pub struct TauModel {
    /// c₀ (constant), c₁ (ln γ̇), then the coefficients of x¹…x^d.
    pub coeffs: Vec<f64>,
    /// Covariance of `coeffs`, row-major, s²(XᵀX)⁻¹.
    pub cov: Vec<f64>,
    /// Residual standard deviation of ln τ about the fit for a run of kept
    /// strain `strain_ref`; a run of kept strain γ has
    /// `scatter·√(strain_ref/γ)` (see the module doc).
    pub scatter: f64,
    /// Kept strain at which `scatter` applies (geometric mean of the runs
    /// fitted).
    pub strain_ref: f64,
    /// Runs fitted.
    pub n_runs: usize,
    /// x range of the runs fitted (the polynomial is frozen outside).
    pub x_range: (f64, f64),
    /// γ̇ range of the runs fitted.
    pub gdot_range: (f64, f64),
    /// N range of the runs fitted.
    pub n_range: (u64, u64),
}

/// A predicted relative error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Predicted {
    /// Predicted err/value.
    pub rel: f64,
    /// One-σ uncertainty of ln(rel): run-to-run scatter and the fit's own
    /// uncertainty, combined.
    pub ln_sd: f64,
    /// Outside the calibrated x, γ̇ or N range.
    pub extrapolated: bool,
}

/// τ models for p and σ and the x they are written in.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseModel {
    /// φ_J of the x the polynomial is in.
    pub phi_j: f64,
    /// 1/zν of that x.
    pub inv_znu: f64,
    /// Degree d of the polynomial in x.
    pub degree: usize,
    /// τ of p.
    pub p: TauModel,
    /// τ of σ.
    pub sigma: TauModel,
}

/// The paper's exponents define x. Degree 5: on the 104 steady plateau runs
/// of the laptop campaign each added power up to x⁵ is significant (F-test
/// of degree d against d − 1: p 26, 53 and σ 25, 16 for d = 4, 5; the 1 %
/// point of F(1, 98) is 6.9), x⁶ is not (F < 0.5 for both); the residual
/// sd of ln(err) falls from 0.30 to 0.245 (p) and from 0.25 to 0.24 (σ).
pub const DEFAULT_DEGREE: usize = 5;

/// Exponent of the kept strain in the variance of a run's ln(err) about the
/// model: −1, the error of a blocking error with n_b ∝ γ_kept independent
/// blocks (module doc).
pub const SCATTER_STRAIN_EXPONENT: f64 = -1.0;

/// Relative uncertainty of a blocking error estimated from `n_blocks`
/// independent blocks, 1/√(2(n_b − 1)): the floor of any noise model's
/// scatter in ln(err) (`MIN_PLATEAU_BLOCKS` = 16 gives 0.183).
#[must_use]
pub fn blocking_error_scatter(n_blocks: usize) -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let n = n_blocks as f64;
    if n_blocks < 2 {
        f64::INFINITY
    } else {
        1.0 / (2.0 * (n - 1.0)).sqrt()
    }
}

/// Probability that a normal deviate with standard deviation `sd` lies
/// within ±`half_width`: erf(w/(√2·sd)), Abramowitz & Stegun 7.1.26
/// (absolute error < 1.5·10⁻⁷).
#[must_use]
pub fn within_probability(half_width: f64, sd: f64) -> f64 {
    if sd.is_nan() || half_width.is_nan() {
        return f64::NAN;
    }
    if sd <= 0.0 {
        return 1.0;
    }
    let z = half_width.abs() / (std::f64::consts::SQRT_2 * sd);
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    1.0 - poly * (-z * z).exp()
}

/// Least squares with column equilibration: coefficients, (XᵀX)⁻¹ and the
/// equilibrated condition number.
fn lstsq(x: &DMatrix<f64>, y: &DVector<f64>) -> Option<(DVector<f64>, DMatrix<f64>, f64)> {
    let k = x.ncols();
    let mut xs = x.clone();
    let mut scale = vec![0.0; k];
    for (c, sc) in scale.iter_mut().enumerate() {
        let norm = x.column(c).norm();
        if !(norm.is_finite() && norm > 0.0) {
            return None;
        }
        *sc = 1.0 / norm;
        xs.column_mut(c).scale_mut(*sc);
    }
    let svd = xs.clone().svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u.as_ref(), svd.v_t.as_ref()) else {
        return None;
    };
    let s = &svd.singular_values;
    let (smax, smin) = (s.max(), s.min());
    let condition = if smin > 0.0 {
        (smax / smin).powi(2)
    } else {
        f64::INFINITY
    };
    if !condition.is_finite() {
        return None;
    }
    let uty = u.transpose() * y;
    let mut beta = DVector::zeros(k);
    let mut inv = DMatrix::zeros(k, k);
    for a in 0..k {
        let mut acc = 0.0;
        for j in 0..k {
            acc += v_t[(j, a)] * uty[j] / s[j];
        }
        beta[a] = acc * scale[a];
        for b in 0..k {
            let mut c = 0.0;
            for j in 0..k {
                c += v_t[(j, a)] * v_t[(j, b)] / (s[j] * s[j]);
            }
            inv[(a, b)] = c * scale[a] * scale[b];
        }
    }
    Some((beta, inv, condition))
}

impl NoiseModel {
    /// Regressors of one run: 1, ln γ̇, x, …, x^d (x frozen to `clamp`).
    fn features(&self, phi: f64, gdot: f64, clamp: Option<(f64, f64)>) -> Vec<f64> {
        features(self.phi_j, self.inv_znu, self.degree, phi, gdot, clamp)
    }

    /// The τ model of an observable.
    #[must_use]
    pub fn tau(&self, obs: Observable) -> &TauModel {
        match obs {
            Observable::P => &self.p,
            Observable::Sigma => &self.sigma,
        }
    }

    /// Fits τ(φ, γ̇) for p and σ to the reliable runs, x written with
    /// `x_exponents` (φ_J and 1/zν; the others are unused).
    ///
    /// # Errors
    /// Too few reliable runs, or runs that do not constrain the polynomial.
    pub fn calibrate(
        runs: &[Run],
        x_exponents: &Exponents,
        degree: usize,
    ) -> Result<NoiseModel, ForecastError> {
        if !(x_exponents.phi_j.is_finite()
            && x_exponents.inv_znu.is_finite()
            && x_exponents.inv_znu > 0.0)
        {
            return Err(ForecastError::BadInput {
                field: "x exponents",
                reason: "φ_J must be finite and 1/zν finite and > 0".into(),
            });
        }
        let fit = |obs: Observable| -> Result<TauModel, ForecastError> {
            let used: Vec<(&Run, f64)> = runs
                .iter()
                .filter(|r| r.reliable())
                .filter_map(|r| r.ln_tau(obs).map(|t| (r, t)))
                .collect();
            let k = degree + 2;
            if used.len() < k + 3 {
                return Err(ForecastError::TooFewRuns {
                    observable: obs.name(),
                    n: used.len(),
                    need: k,
                });
            }
            let m = used.len();
            let mut x = DMatrix::zeros(m, k);
            let mut y = DVector::zeros(m);
            let (mut xlo, mut xhi) = (f64::INFINITY, f64::NEG_INFINITY);
            let (mut glo, mut ghi) = (f64::INFINITY, f64::NEG_INFINITY);
            let (mut nlo, mut nhi) = (u64::MAX, 0);
            for (i, (r, t)) in used.iter().enumerate() {
                let f = features(
                    x_exponents.phi_j,
                    x_exponents.inv_znu,
                    degree,
                    r.average.phi,
                    r.average.gdot,
                    None,
                );
                for (c, v) in f.iter().enumerate() {
                    x[(i, c)] = *v;
                }
                y[i] = *t;
                let a = &r.average;
                let xv = x_exponents.x(a.phi, a.gdot);
                xlo = xlo.min(xv);
                xhi = xhi.max(xv);
                glo = glo.min(a.gdot);
                ghi = ghi.max(a.gdot);
                nlo = nlo.min(a.n);
                nhi = nhi.max(a.n);
            }
            let degenerate = |reason: String| ForecastError::Degenerate {
                observable: obs.name(),
                reason,
            };
            let (beta, inv, condition) =
                lstsq(&x, &y).ok_or_else(|| degenerate("a regressor is zero everywhere".into()))?;
            if condition > DEGENERATE {
                return Err(degenerate(format!(
                    "condition number {condition:.2e} of the regressors (runs at too few distinct x or γ̇)"
                )));
            }
            let resid = &y - &x * &beta;
            #[allow(clippy::cast_precision_loss)]
            let s2 = resid.norm_squared() / (m - k) as f64;
            // Per-run variance s²·(γ/γ_ref)^e with γ_ref the geometric mean
            // kept strain; the amplitude is such that the variances average
            // to the unbiased s² of the residuals.
            #[allow(clippy::cast_precision_loss)]
            let ln_ref = used.iter().map(|(r, _)| r.strain_kept.ln()).sum::<f64>() / m as f64;
            #[allow(clippy::cast_precision_loss)]
            let shape = used
                .iter()
                .map(|(r, _)| (SCATTER_STRAIN_EXPONENT * (r.strain_kept.ln() - ln_ref)).exp())
                .sum::<f64>()
                / m as f64;
            Ok(TauModel {
                coeffs: beta.iter().copied().collect(),
                cov: (inv * s2).iter().copied().collect::<Vec<f64>>(),
                scatter: (s2 / shape).sqrt(),
                strain_ref: ln_ref.exp(),
                n_runs: m,
                x_range: (xlo, xhi),
                gdot_range: (glo, ghi),
                n_range: (nlo, nhi),
            })
        };
        Ok(NoiseModel {
            phi_j: x_exponents.phi_j,
            inv_znu: x_exponents.inv_znu,
            degree,
            p: fit(Observable::P)?,
            sigma: fit(Observable::Sigma)?,
        })
    }

    /// Predicted relative error of `obs` for a run at (φ, γ̇, N) averaged over
    /// `strain_kept`.
    #[must_use]
    pub fn predict(
        &self,
        obs: Observable,
        phi: f64,
        gdot: f64,
        n: u64,
        strain_kept: f64,
    ) -> Predicted {
        let t = self.tau(obs);
        let f = self.features(phi, gdot, Some(t.x_range));
        let k = f.len();
        let ln_tau: f64 = f.iter().zip(&t.coeffs).map(|(a, b)| a * b).sum();
        let mut var_mean = 0.0;
        for a in 0..k {
            for b in 0..k {
                var_mean += f[a] * t.cov[a * k + b] * f[b];
            }
        }
        #[allow(clippy::cast_precision_loss)]
        let nf = n as f64;
        let rel = (0.5 * (ln_tau - nf.ln() - strain_kept.ln())).exp();
        let x = self.x(phi, gdot);
        // Relative slack of 1e-9: planned γ̇ equal to a calibrated one up to
        // the last digits of a parsed decimal is inside the range.
        let inside =
            |v: f64, (lo, hi): (f64, f64)| v >= lo - 1e-9 * lo.abs() && v <= hi + 1e-9 * hi.abs();
        let extrapolated = !(inside(x, t.x_range)
            && inside(gdot, t.gdot_range)
            && n >= t.n_range.0
            && n <= t.n_range.1);
        let run_var = t.scatter
            * t.scatter
            * (SCATTER_STRAIN_EXPONENT * (strain_kept / t.strain_ref).ln()).exp();
        Predicted {
            rel,
            ln_sd: 0.5 * (run_var + var_mean.max(0.0)).sqrt(),
            extrapolated,
        }
    }

    /// x of this model.
    #[must_use]
    pub fn x(&self, phi: f64, gdot: f64) -> f64 {
        (phi - self.phi_j) * (-self.inv_znu * gdot.ln()).exp()
    }
}

fn features(
    phi_j: f64,
    inv_znu: f64,
    degree: usize,
    phi: f64,
    gdot: f64,
    clamp: Option<(f64, f64)>,
) -> Vec<f64> {
    let mut x = (phi - phi_j) * (-inv_znu * gdot.ln()).exp();
    if let Some((lo, hi)) = clamp {
        x = x.clamp(lo, hi);
    }
    let mut f = Vec::with_capacity(degree + 2);
    f.push(1.0);
    f.push(gdot.ln());
    let mut xn = 1.0;
    for _ in 0..degree {
        xn *= x;
        f.push(xn);
    }
    f
}

/// How well a calibration predicts runs it did not see.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Validation {
    /// Predictions compared (runs × observables).
    pub compared: usize,
    /// Of those, within `factor` of the measured error.
    pub within: usize,
    /// `within / compared`.
    pub fraction: f64,
    /// The factor.
    pub factor: f64,
    /// Median of |ln(predicted/measured)|.
    pub median_abs_ln: f64,
    /// The fraction the model's own per-run uncertainty (`ln_sd`) expects
    /// within the factor, averaged over the predictions compared: equal to
    /// `fraction` up to counting noise when the stated uncertainty is
    /// honest.
    pub expected: f64,
}

/// Compares predictions to measured errors for both observables of `runs`
/// (`reliable_only`: only steady runs with a plateau, whose error is a
/// measurement).
#[must_use]
pub fn validate(model: &NoiseModel, runs: &[Run], factor: f64, reliable_only: bool) -> Validation {
    validate_observables(model, runs, factor, reliable_only, &Observable::ALL)
}

/// [`validate`] for the observables `which` only.
#[must_use]
pub fn validate_observables(
    model: &NoiseModel,
    runs: &[Run],
    factor: f64,
    reliable_only: bool,
    which: &[Observable],
) -> Validation {
    let mut ln_ratios = Vec::new();
    let mut expected = 0.0;
    for r in runs.iter().filter(|r| r.reliable() || !reliable_only) {
        for &obs in which {
            if r.ln_tau(obs).is_none() {
                continue;
            }
            let p = model.predict(
                obs,
                r.average.phi,
                r.average.gdot,
                r.average.n,
                r.strain_kept,
            );
            ln_ratios.push((p.rel / r.rel_err(obs)).ln().abs());
            expected += within_probability(factor.ln(), p.ln_sd);
        }
    }
    ln_ratios.sort_by(f64::total_cmp);
    let within = ln_ratios.iter().filter(|v| **v <= factor.ln()).count();
    let compared = ln_ratios.len();
    #[allow(clippy::cast_precision_loss)]
    let per = |v: f64| {
        if compared == 0 {
            f64::NAN
        } else {
            v / compared as f64
        }
    };
    #[allow(clippy::cast_precision_loss)]
    Validation {
        compared,
        within,
        fraction: per(within as f64),
        factor,
        median_abs_ln: ln_ratios.get(compared / 2).copied().unwrap_or(f64::NAN),
        expected: per(expected),
    }
}

/// The out-of-sample check of the point errors: runs held out of a
/// calibration and predicted by it, beside the same runs predicted by a
/// calibration that included them (in sample), per observable (p, σ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldOut {
    /// Reliable runs the held-out calibration was fitted to.
    pub calibrated_on: usize,
    /// Reliable runs held out (and predicted).
    pub held: usize,
    /// The held-out runs predicted by the calibration on every run, [p, σ].
    pub in_sample: [Validation; 2],
    /// The held-out runs predicted by the calibration without them, [p, σ].
    pub out_of_sample: [Validation; 2],
}

/// Calibrates on every run and on the runs not `held`, and predicts the
/// reliable `held` runs with both (errors within `factor`).
///
/// # Errors
/// Either calibration failing (too few runs left, degenerate data).
pub fn held_out(
    runs: &[Run],
    x_exponents: &Exponents,
    degree: usize,
    factor: f64,
    held: impl Fn(&Run) -> bool,
) -> Result<HeldOut, ForecastError> {
    let (out, kept): (Vec<Run>, Vec<Run>) = runs.iter().partition(|r| held(r));
    let every = NoiseModel::calibrate(runs, x_exponents, degree)?;
    let without = NoiseModel::calibrate(&kept, x_exponents, degree)?;
    let each =
        |m: &NoiseModel| Observable::ALL.map(|o| validate_observables(m, &out, factor, true, &[o]));
    Ok(HeldOut {
        calibrated_on: kept.iter().filter(|r| r.reliable()).count(),
        held: out.iter().filter(|r| r.reliable()).count(),
        in_sample: each(&every),
        out_of_sample: each(&without),
    })
}

/// Runs left out of a calibration, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exclusions {
    /// Runs offered.
    pub runs: usize,
    /// Failed the drift test (still relaxing after the trim).
    pub not_steady: usize,
    /// Blocking without a plateau (the error is a lower bound).
    pub no_plateau: usize,
    /// Both of the above (counted in each).
    pub both: usize,
    /// Runs left to fit.
    pub fitted: usize,
}

/// Counts the runs [`NoiseModel::calibrate`] leaves out and why.
#[must_use]
pub fn exclusions(runs: &[Run]) -> Exclusions {
    Exclusions {
        runs: runs.len(),
        not_steady: runs.iter().filter(|r| !r.steady).count(),
        no_plateau: runs.iter().filter(|r| !r.plateau).count(),
        both: runs.iter().filter(|r| !r.steady && !r.plateau).count(),
        fitted: runs.iter().filter(|r| r.reliable()).count(),
    }
}

/// Runs sorted by (φ, γ̇, N) and dealt alternately into two halves: every φ
/// and every γ̇ lands in both, and the split is the same for any input order.
#[must_use]
pub fn halves(runs: &[Run]) -> (Vec<Run>, Vec<Run>) {
    let mut sorted = runs.to_vec();
    sorted.sort_by(|a, b| {
        let (a, b) = (&a.average, &b.average);
        a.phi
            .total_cmp(&b.phi)
            .then(a.gdot.total_cmp(&b.gdot))
            .then(a.n.cmp(&b.n))
    });
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for (i, r) in sorted.into_iter().enumerate() {
        if i % 2 == 0 { a.push(r) } else { b.push(r) }
    }
    (a, b)
}

/// The reliable runs ([`Run::reliable`]) halved by [`halves`]: the
/// deterministic held-out check (calibrate on one, predict the other).
#[must_use]
pub fn reliable_halves(runs: &[Run]) -> (Vec<Run>, Vec<Run>) {
    let reliable: Vec<Run> = runs.iter().filter(|r| r.reliable()).copied().collect();
    halves(&reliable)
}

/// The distribution of the held-out fraction within a factor over random
/// halvings of the reliable runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalvingSpread {
    /// Halvings made.
    pub splits: usize,
    /// Mean fraction within.
    pub mean: f64,
    /// Smallest.
    pub min: f64,
    /// 10th percentile.
    pub p10: f64,
    /// Median.
    pub median: f64,
    /// 90th percentile.
    pub p90: f64,
    /// Largest.
    pub max: f64,
    /// Mean of the fraction the models' own uncertainties expect
    /// ([`Validation::expected`]).
    pub expected_mean: f64,
}

/// `splits` random halvings (seeded, deterministic) of the reliable runs:
/// calibrate on one half, predict the other; the split of
/// [`reliable_halves`] is one draw of this distribution.
///
/// # Errors
/// When a half cannot be calibrated.
pub fn random_halves(
    runs: &[Run],
    x_exponents: &Exponents,
    degree: usize,
    factor: f64,
    splits: usize,
    seed: u64,
) -> Result<HalvingSpread, ForecastError> {
    use rand::SeedableRng;
    use rand::seq::SliceRandom;
    let reliable: Vec<Run> = runs.iter().filter(|r| r.reliable()).copied().collect();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut fr = Vec::with_capacity(splits);
    let mut expected = 0.0;
    let mut idx: Vec<usize> = (0..reliable.len()).collect();
    for _ in 0..splits {
        idx.shuffle(&mut rng);
        let (a, b) = idx.split_at(reliable.len() / 2);
        let cal: Vec<Run> = a.iter().map(|&i| reliable[i]).collect();
        let val: Vec<Run> = b.iter().map(|&i| reliable[i]).collect();
        let m = NoiseModel::calibrate(&cal, x_exponents, degree)?;
        let v = validate(&m, &val, factor, true);
        fr.push(v.fraction);
        expected += v.expected;
    }
    fr.sort_by(f64::total_cmp);
    #[allow(clippy::cast_precision_loss)]
    let n = fr.len().max(1) as f64;
    let q = |p: f64| {
        #[allow(
            clippy::cast_precision_loss,
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss
        )]
        let i = ((fr.len().saturating_sub(1)) as f64 * p).round() as usize;
        fr.get(i).copied().unwrap_or(f64::NAN)
    };
    Ok(HalvingSpread {
        splits,
        mean: fr.iter().sum::<f64>() / n,
        min: q(0.0),
        p10: q(0.1),
        median: q(0.5),
        p90: q(0.9),
        max: q(1.0),
        expected_mean: expected / n,
    })
}

#[cfg(test)]
mod tests;
