//! Goodness of fit, one rule for every fit of the analysis: a fit whose χ²
//! is improbable at its degrees of freedom is a poor fit (shown, never a
//! result), and the errors of a fit that is used are scaled by √(χ²/dof)
//! where that exceeds 1 (the Particle Data Group's rule: the scatter the
//! data show, not only the errors they were given, sets the uncertainty).

use statrs::distribution::{ChiSquared, ContinuousCDF};

/// The default smallest p-value of an acceptable fit: a fit this
/// improbable is rejected at 99.9 % confidence.
pub const DEFAULT_MIN_P_VALUE: f64 = 1e-3;

/// P(χ²_dof ≥ `chi2`): the probability that a correct model with honest
/// errors fits at least this badly. NaN for a non-finite χ², a negative
/// χ² or no degrees of freedom (nothing to judge).
#[must_use]
pub fn p_value(chi2: f64, dof: usize) -> f64 {
    if dof == 0 || !chi2.is_finite() || chi2 < 0.0 {
        return f64::NAN;
    }
    ChiSquared::new(dof as f64).map_or(f64::NAN, |d| d.sf(chi2))
}

/// The factor errors are multiplied by: √(χ²/dof) where it exceeds 1, else
/// 1 (errors are never shrunk by a fit that happens to go through its
/// points). A NaN χ²/dof (no degrees of freedom) leaves the errors as they
/// are.
#[must_use]
pub fn error_scale(chi2_dof: f64) -> f64 {
    if chi2_dof.is_finite() && chi2_dof > 1.0 {
        chi2_dof.sqrt()
    } else {
        1.0
    }
}

/// Why a fit is poor under the threshold `min_p`, or `None` if it is
/// acceptable (or cannot be judged: no degrees of freedom). The reason
/// names χ², dof and p so that a table row explains itself.
#[must_use]
pub fn poor_fit(chi2: f64, dof: usize, min_p: f64) -> Option<String> {
    let p = p_value(chi2, dof);
    // NaN p: no degrees of freedom, nothing to reject.
    (p < min_p).then(|| {
        format!(
            "χ² = {chi2:.1} at {dof} dof (χ²/dof = {:.2}) has p = {p:.1e} < {min_p:.0e}: the model does not describe these points within their errors",
            chi2 / dof as f64
        )
    })
}

/// A valid threshold: a probability in (0, 1).
#[must_use]
pub fn valid_min_p(min_p: f64) -> bool {
    min_p > 0.0 && min_p < 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Relative agreement for tabulated quantiles: the tables give 4–5
    /// significant digits.
    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn the_closeness_helper_rejects_a_wrong_value() {
        assert!(close(1.0001, 1.0, 1e-3));
        assert!(!close(1.01, 1.0, 1e-3));
    }

    #[test]
    fn p_values_match_tabulated_quantiles() {
        // χ² quantiles (Abramowitz & Stegun, table 26.8): P(χ²_k ≥ x) = p.
        assert!(close(p_value(3.841, 1), 0.05, 1e-3));
        assert!(close(p_value(18.307, 10), 0.05, 1e-3));
        assert!(close(p_value(29.588, 10), 0.001, 2e-3));
        // The mean of χ²_k is k: for large k the p-value there is near ½.
        assert!((p_value(1000.0, 1000) - 0.5).abs() < 0.01);
    }

    #[test]
    fn nothing_to_judge_is_nan_not_a_verdict() {
        assert!(p_value(1.0, 0).is_nan());
        assert!(p_value(f64::NAN, 5).is_nan());
        assert!(p_value(-1.0, 5).is_nan());
        assert_eq!(poor_fit(f64::NAN, 5, 1e-3), None);
        assert_eq!(poor_fit(3.0, 0, 1e-3), None);
    }

    #[test]
    fn the_laptop_fits_that_were_called_ok_are_poor() {
        // χ²/dof = 19.0 on 25 − 8 = 17 dof and 11.3 on 5 dof: p ≪ 10⁻³.
        assert!(poor_fit(19.0 * 17.0, 17, DEFAULT_MIN_P_VALUE).is_some());
        assert!(poor_fit(11.3 * 5.0, 5, DEFAULT_MIN_P_VALUE).is_some());
        // χ²/dof = 1.2 on 30 dof (p ≈ 0.2) is a good fit.
        assert_eq!(poor_fit(36.0, 30, DEFAULT_MIN_P_VALUE), None);
        let why = poor_fit(323.0, 17, 1e-3).expect("poor");
        assert!(why.contains("17 dof"), "{why}");
    }

    #[test]
    fn errors_grow_with_excess_chi2_and_never_shrink() {
        assert!((error_scale(4.0) - 2.0).abs() < 1e-15);
        assert!((error_scale(0.3) - 1.0).abs() < 1e-15);
        assert!((error_scale(f64::NAN) - 1.0).abs() < 1e-15);
        assert!((error_scale(f64::INFINITY) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn thresholds_are_probabilities() {
        assert!(valid_min_p(1e-3));
        assert!(!valid_min_p(0.0));
        assert!(!valid_min_p(1.0));
        assert!(!valid_min_p(f64::NAN));
    }
}
