//! Pulls, bias and coverage over the synthetic campaigns.
//!
//! A campaign's pull of a quantity is (estimate − truth)/stated error. Over
//! M campaigns the bias is the mean pull with its standard error
//! sd/√n, and the coverage at kσ the fraction of campaigns with |pull| ≤ k,
//! with its binomial error √(c(1 − c)/n). Honest Gaussian errors give
//! mean pull 0 and coverages 0.683 and 0.954. A campaign enters a row only
//! where the row has a result: Table I's row with status `ok` or
//! `provisional`, a window with verdict `ok`; `n` says how many did.

use crate::analysis::fit::row::Estimate;

/// The coverage of honest Gaussian errors at 1σ and 2σ, erf(k/√2).
pub const GAUSS_COVER: [f64; 2] = [0.682_689_492_137_086, 0.954_499_736_103_642];

/// Bias and coverage of one quantity over the campaigns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PullStats {
    /// Campaigns with a result.
    pub n: usize,
    /// Mean pull.
    pub mean_pull: f64,
    /// Its standard error.
    pub mean_pull_err: f64,
    /// Standard deviation of the pulls (1 for honest errors).
    pub pull_sd: f64,
    /// Fraction with |pull| ≤ 1.
    pub cover1: f64,
    /// Its binomial error.
    pub cover1_err: f64,
    /// Fraction with |pull| ≤ 2.
    pub cover2: f64,
    /// Its binomial error.
    pub cover2_err: f64,
    /// Mean estimate.
    pub mean_value: f64,
    /// Standard deviation of the estimates over the campaigns: the realised
    /// scatter, to set beside the stated and the forecast errors.
    pub value_sd: f64,
    /// Median stated error.
    pub median_err: f64,
    /// The factor the stated errors must grow by for a 1σ coverage of
    /// 0.683: the 68.3 % quantile of |pull| (the smallest s with at least
    /// that fraction of |pull| ≤ s), at least 1 — errors that over-cover
    /// are not narrowed. NaN without campaigns.
    pub widen: f64,
}

/// Binomial standard error of a fraction `c` of `n` trials.
#[must_use]
pub fn binomial_err(c: f64, n: usize) -> f64 {
    if n == 0 {
        return f64::NAN;
    }
    (c * (1.0 - c) / n as f64).sqrt()
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 {
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        f64::NAN
    };
    (m, sd)
}

/// The statistics of `estimates` (one per campaign with a result, in
/// campaign order) against `truth`. Estimates without a finite value and a
/// finite positive error are skipped.
#[must_use]
pub fn pull_stats(estimates: &[Estimate], truth: f64) -> PullStats {
    let ok: Vec<&Estimate> = estimates
        .iter()
        .filter(|e| e.value.is_finite() && e.err.is_finite() && e.err > 0.0)
        .collect();
    let n = ok.len();
    let pulls: Vec<f64> = ok.iter().map(|e| (e.value - truth) / e.err).collect();
    let values: Vec<f64> = ok.iter().map(|e| e.value).collect();
    let (mean_pull, pull_sd) = mean_sd(&pulls);
    let (mean_value, value_sd) = mean_sd(&values);
    let frac = |k: f64| {
        if n == 0 {
            f64::NAN
        } else {
            pulls.iter().filter(|p| p.abs() <= k).count() as f64 / n as f64
        }
    };
    let (cover1, cover2) = (frac(1.0), frac(2.0));
    let mut errs: Vec<f64> = ok.iter().map(|e| e.err).collect();
    errs.sort_by(f64::total_cmp);
    let median_err = match errs.len() {
        0 => f64::NAN,
        m if m % 2 == 1 => errs[m / 2],
        m => 0.5 * (errs[m / 2 - 1] + errs[m / 2]),
    };
    let mut abs: Vec<f64> = pulls.iter().map(|p| p.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let widen = if n == 0 {
        f64::NAN
    } else {
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )]
        let k = ((GAUSS_COVER[0] * n as f64).ceil() as usize).clamp(1, n);
        abs[k - 1].max(1.0)
    };
    PullStats {
        n,
        widen,
        mean_pull,
        mean_pull_err: pull_sd / (n as f64).sqrt(),
        pull_sd,
        cover1,
        cover1_err: binomial_err(cover1, n),
        cover2,
        cover2_err: binomial_err(cover2, n),
        mean_value,
        value_sd,
        median_err,
    }
}

/// Whether coverage `c` of `n` campaigns is consistent with honest errors
/// at `k`σ (k = 1 or 2): within `z` binomial standard errors of the
/// Gaussian coverage, the errors taken at the Gaussian value (the
/// hypothesis tested), not at the observed fraction.
#[must_use]
pub fn within_band(c: f64, n: usize, k: usize, z: f64) -> bool {
    let p = GAUSS_COVER[k - 1];
    n > 0 && (c - p).abs() <= z * binomial_err(p, n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn est(value: f64, err: f64) -> Estimate {
        Estimate { value, err }
    }

    /// Hand-computed: pulls −2, −0.5, 0.5, 1, 3 about truth 1 with error 1.
    #[test]
    fn pulls_bias_and_coverage_by_hand() {
        let e: Vec<Estimate> = [-1.0, 0.5, 1.5, 2.0, 4.0]
            .iter()
            .map(|&v| est(v, 1.0))
            .chain([est(f64::NAN, 1.0), est(1.0, 0.0)])
            .collect();
        let s = pull_stats(&e, 1.0);
        assert_eq!(s.n, 5);
        // Exact binary fractions: 0.4 is the mean of −2, −0.5, 0.5, 1, 3.
        assert!((s.mean_pull - 0.4).abs() < 1e-12);
        assert!((s.cover1 - 0.6).abs() < 1e-12);
        assert!((s.cover2 - 0.8).abs() < 1e-12);
        assert!((s.cover1_err - (0.24f64 / 5.0).sqrt()).abs() < 1e-12);
        assert!((s.median_err - 1.0).abs() < 1e-12);
        // |pulls| sorted 0.5, 0.5, 1, 2, 3: the 4th (⌈0.683·5⌉) is 2, and
        // errors twice as large cover 4 of 5 ≥ 0.683.
        assert!((s.widen - 2.0).abs() < 1e-12, "{}", s.widen);
    }

    /// Over-covering errors are not narrowed (the deliberately wrong
    /// answer would be the 0.1 quantile itself).
    #[test]
    fn widen_is_at_least_one() {
        let e: Vec<Estimate> = (0..10)
            .map(|i| est(1.0 + 0.01 * f64::from(i), 1.0))
            .collect();
        let s = pull_stats(&e, 1.0);
        assert_eq!(s.widen.to_bits(), 1f64.to_bits());
        assert!(pull_stats(&[], 1.0).widen.is_nan());
    }

    /// The band accepts 0.68 of 100 and rejects 0.40 of 100 (2σ of the
    /// binomial at 0.683 is 0.093); the wrong input must fail.
    #[test]
    fn band_accepts_honest_and_rejects_halved() {
        assert!(within_band(0.68, 100, 1, 2.0));
        assert!(within_band(0.60, 100, 1, 2.0));
        assert!(!within_band(0.40, 100, 1, 2.0));
        assert!(!within_band(0.68, 0, 1, 2.0));
        assert!(within_band(0.95, 100, 2, 2.0));
        assert!(!within_band(0.80, 100, 2, 2.0));
    }
}
