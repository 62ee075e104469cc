//! The averages of one state point: the data every analysis stage consumes,
//! and the per-point quantities several analyses read off them (μ with its
//! error, the main N of a campaign).

use std::collections::BTreeMap;

/// Steady-state averages at one state point (φ, γ̇, N), in simulation units.
///
/// This is the contract between `averages` (or `import`) and every analysis
/// stage: columns `phi,gdot,N,p,p_err,sigma,sigma_err` of `averages.csv`,
/// and optionally `mu,mu_err`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Average {
    /// Packing fraction φ.
    pub phi: f64,
    /// Shear strain rate γ̇.
    pub gdot: f64,
    /// Number of particles N.
    pub n: u64,
    /// Elastic pressure p = (p_xx + p_yy)/2.
    pub p: f64,
    /// One standard error of `p`.
    pub p_err: f64,
    /// Elastic shear stress σ = −p_xy.
    pub sigma: f64,
    /// One standard error of `sigma`.
    pub sigma_err: f64,
    /// μ = σ/p from the time series (NaN when the source has no `mu`).
    pub mu: f64,
    /// Its block-jackknife error, which keeps the strong p–σ correlation
    /// (NaN when absent: μ errors then fall back to uncorrelated
    /// propagation, an upper bound).
    pub mu_err: f64,
}

/// Which observable a fit or a figure is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Observable {
    /// Pressure p.
    P,
    /// Shear stress σ.
    Sigma,
}

impl Observable {
    /// Both, in the paper's order (p left, σ right).
    pub const ALL: [Observable; 2] = [Observable::P, Observable::Sigma];

    /// Name as written in tables: `p` or `sigma`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Observable::P => "p",
            Observable::Sigma => "sigma",
        }
    }

    /// Value and error of this observable at a state point.
    #[must_use]
    pub fn of(self, a: &Average) -> (f64, f64) {
        match self {
            Observable::P => (a.p, a.p_err),
            Observable::Sigma => (a.sigma, a.sigma_err),
        }
    }
}

/// The N with the most state points (ties → larger N); `None` if no data.
#[must_use]
pub fn main_n(avgs: &[Average]) -> Option<u64> {
    main_n_of(avgs.iter().map(|a| a.n))
}

/// [`main_n`] over the system sizes of any list of state points (one N
/// per point: planned points, stored runs), so that every part of the
/// program picks the same N.
#[must_use]
pub fn main_n_of(sizes: impl IntoIterator<Item = u64>) -> Option<u64> {
    let mut count: BTreeMap<u64, usize> = BTreeMap::new();
    for n in sizes {
        *count.entry(n).or_default() += 1;
    }
    // BTreeMap iterates ascending N; `max_by_key` keeps the last maximum.
    count.into_iter().max_by_key(|&(_, c)| c).map(|(n, _)| n)
}

/// μ = σ/p and its error, propagated as uncorrelated (see module docs).
#[must_use]
pub fn mu_of(a: &Average) -> (f64, f64) {
    let mu = a.sigma / a.p;
    let rel = ((a.sigma_err / a.sigma).powi(2) + (a.p_err / a.p).powi(2)).sqrt();
    (mu, (mu * rel).abs())
}

/// μ and its error at one state point: the jackknife `mu_err` of the
/// averages when present, else [`mu_of`]'s uncorrelated upper bound.
#[must_use]
pub fn mu_with_err(a: &Average) -> (f64, f64) {
    if a.mu.is_finite() && a.mu_err.is_finite() && a.mu_err > 0.0 {
        (a.mu, a.mu_err)
    } else {
        mu_of(a)
    }
}

/// The correlation of a state point's p and σ errors, read off its
/// errors: the jackknife error of μ = σ/p keeps the correlation, so
/// (δμ/μ)² = r_p² + r_σ² − 2ρ r_p r_σ (r the relative errors) gives ρ,
/// clamped to [−1, 1] (a poorly estimated μ error can leave the range).
/// `None` without a finite, positive μ error.
#[must_use]
pub fn p_sigma_corr(a: &Average) -> Option<f64> {
    let rp = a.p_err / a.p;
    let rs = a.sigma_err / a.sigma;
    let rm = a.mu_err / a.mu;
    let ok = |v: f64| v.is_finite() && v > 0.0;
    (ok(rp) && ok(rs) && ok(rm))
        .then(|| ((rp * rp + rs * rs - rm * rm) / (2.0 * rp * rs)).clamp(-1.0, 1.0))
}

/// Why a state point is left out of every analysis: the one exclusion rule,
/// applied by every stage that reads averages and drawn the same way (hollow)
/// in every figure. A point that is usable but outside one fit's range (an I
/// above a hard-core fit's I window, say) is not excluded: that is the
/// fit's own selection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exclusion {
    /// The kept series still drifts (`steady = false`): its mean is not
    /// the steady-state value every analysis assumes.
    Unsteady,
    /// Blocking found no error plateau for p or σ (`plateau = false`): the
    /// stated error is a lower bound, correlations outlast the run.
    NoPlateau,
}

impl Exclusion {
    /// The label used in metadata and legends.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Exclusion::Unsteady => "not steady",
            Exclusion::NoPlateau => "no blocking plateau",
        }
    }
}

/// The one exclusion rule: from a point's `steady` and `plateau` flags
/// (`None` where the source has no such column, as an import of another
/// code's averages: then nothing is known against it).
#[must_use]
pub fn exclusion(steady: Option<bool>, plateau: Option<bool>) -> Option<Exclusion> {
    if steady == Some(false) {
        Some(Exclusion::Unsteady)
    } else if plateau == Some(false) {
        Some(Exclusion::NoPlateau)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn main_n_is_the_most_frequent_size_and_ties_go_to_the_larger() {
        assert_eq!(main_n_of([64, 128, 128, 64, 256]), Some(128));
        // A tie between 64 and 128 (two points each): the larger.
        assert_eq!(main_n_of([128, 64, 64, 128]), Some(128));
        assert_eq!(main_n_of([]), None);
    }

    #[test]
    fn the_exclusion_rule_names_the_first_reason() {
        assert_eq!(exclusion(Some(true), Some(true)), None);
        assert_eq!(exclusion(None, None), None, "an import is usable");
        assert_eq!(
            exclusion(Some(false), Some(true)),
            Some(Exclusion::Unsteady)
        );
        assert_eq!(
            exclusion(Some(true), Some(false)),
            Some(Exclusion::NoPlateau)
        );
        assert_eq!(
            exclusion(Some(false), Some(false)),
            Some(Exclusion::Unsteady)
        );
        assert_eq!(exclusion(None, Some(false)), Some(Exclusion::NoPlateau));
    }
}
