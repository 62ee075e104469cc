//! The paper's hard-core law I(φ), and this run's plateau points against it.

use crate::paper;

use super::HardcorePoint;

/// One hard-core point against the paper's law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperPull {
    /// Packing fraction.
    pub phi: f64,
    /// This run's I on its plateau, with its error.
    pub i: f64,
    /// Its standard error.
    pub i_err: f64,
    /// The paper's law there ([`paper_law_i`]).
    pub i_paper: f64,
    /// Its error from the paper's error on a alone.
    pub i_paper_err: f64,
    /// (I − I_paper)/√(err² + err_paper²).
    pub pull: f64,
    /// Inside the paper's I window (I ≤ 10⁻²).
    pub in_paper_window: bool,
}

/// The paper's hard-core law I(φ) = I₀ ((φ_J − φ)/(φ_J − φ₀))^{1/a}, pinned
/// at its anchor (φ₀, I₀) = [`paper::HARDCORE_I_ANCHOR`], with its error
/// from a's alone (the anchor's "≈" is not propagated; the caption says
/// so). NaN at or above the paper's φ_J.
#[must_use]
pub fn paper_law_i(phi: f64) -> (f64, f64) {
    let (phi0, i0) = paper::HARDCORE_I_ANCHOR;
    let (pj, a, da) = (
        paper::HARDCORE_I_PHIJ,
        paper::HARDCORE_I_A.value,
        paper::HARDCORE_I_A.err,
    );
    if phi >= pj {
        return (f64::NAN, f64::NAN);
    }
    let ln_ratio = ((pj - phi) / (pj - phi0)).ln();
    let i = i0 * (ln_ratio / a).exp();
    // d ln I / d a = −ln_ratio / a².
    (i, i * (ln_ratio / (a * a)).abs() * da)
}

/// Every hard-core (plateau) point below the paper's φ_J against the
/// paper's law.
#[must_use]
pub fn paper_pulls(points: &[HardcorePoint]) -> Vec<PaperPull> {
    points
        .iter()
        .filter(|p| p.hardcore && p.phi < paper::HARDCORE_I_PHIJ)
        .map(|p| {
            let (ip, ipe) = paper_law_i(p.phi);
            PaperPull {
                phi: p.phi,
                i: p.i,
                i_err: p.i_err,
                i_paper: ip,
                i_paper_err: ipe,
                pull: (p.i - ip) / p.i_err.hypot(ipe),
                in_paper_window: p.i <= paper::HARDCORE_I_MAX,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_law_passes_its_anchor_and_predicts_the_referees_numbers() {
        let (i0, _) = paper_law_i(paper::HARDCORE_I_ANCHOR.0);
        // At the anchor the ratio is 1: I₀ to rounding.
        assert!((i0 / 5e-5 - 1.0).abs() < 1e-12, "{i0}");
        // I(0.832) ≈ 0.011 and I(0.828) ≈ 0.020 (2 digits).
        let (a, ea) = paper_law_i(0.832);
        assert!((a - 0.0114).abs() < 0.0005, "{a}");
        assert!(ea > 0.0 && ea < 0.2 * a, "{ea}");
        let (b, _) = paper_law_i(0.828);
        assert!((b - 0.0205).abs() < 0.001, "{b}");
        // No law at or above its φ_J.
        assert!(paper_law_i(0.8432).0.is_nan());
    }

    #[test]
    fn a_point_on_the_law_pulls_zero_and_one_off_it_does_not() {
        let (ip, _) = paper_law_i(0.832);
        let pt = |i: f64| HardcorePoint {
            phi: 0.832,
            gdot: 1e-5,
            gdot_hi: 1e-4,
            n: 512,
            n_gdot: 5,
            n_plateau: 3,
            bp: i.powi(-2),
            bp_err: 0.0,
            plateau_chi2: 1.0,
            i,
            i_err: 0.01 * i,
            mu: 0.1,
            mu_err: 0.001,
            hardcore: true,
            selected: true,
            reason: String::new(),
        };
        let on = paper_pulls(&[pt(ip)]);
        assert!(on[0].pull.abs() < 1e-12, "{:?}", on[0]);
        let off = paper_pulls(&[pt(2.0 * ip)]);
        assert!(off[0].pull > 3.0, "{:?}", off[0]);
        assert!(!off[0].in_paper_window, "2 × 0.0114 > 10⁻²");
    }
}
