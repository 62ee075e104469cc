//! Which state points are in the hard-core limit: a B_p plateau over γ̇
//! per φ of the chosen N (the module's selection rule).

use crate::average::{Average, main_n, mu_with_err};
use std::collections::BTreeMap;

use super::{HardcoreError, HardcorePoint, HardcoreSettings};

/// Groups the chosen N's averages by φ (exact bit pattern; φ comes from a
/// config or a CSV, never from arithmetic), each group sorted by ascending γ̇.
fn by_phi(avgs: &[Average], n: u64) -> Vec<Vec<Average>> {
    let mut groups: BTreeMap<u64, Vec<Average>> = BTreeMap::new();
    for a in avgs.iter().filter(|a| a.n == n) {
        // Ordered key for positive finite floats: the bit pattern.
        groups.entry(a.phi.to_bits()).or_default().push(*a);
    }
    let mut out: Vec<Vec<Average>> = groups.into_values().collect();
    for g in &mut out {
        g.sort_by(|x, y| x.gdot.total_cmp(&y.gdot));
    }
    out.sort_by(|x, y| x[0].phi.total_cmp(&y[0].phi));
    out
}

fn usable(a: &Average) -> bool {
    a.phi.is_finite()
        && a.gdot.is_finite()
        && a.gdot > 0.0
        && a.p.is_finite()
        && a.p > 0.0
        && a.p_err.is_finite()
        && a.p_err > 0.0
        && a.sigma.is_finite()
        && a.sigma_err.is_finite()
        && a.sigma_err >= 0.0
}

/// B_p = p/γ̇² and its error at one state point.
fn bp_of(a: &Average) -> (f64, f64) {
    (a.p / (a.gdot * a.gdot), a.p_err / (a.gdot * a.gdot))
}

/// Weighted mean of `v ± e`, its error and χ² about it.
fn weighted_mean(v: &[(f64, f64)]) -> (f64, f64, f64) {
    let sw: f64 = v.iter().map(|(_, e)| e.powi(-2)).sum();
    let mean = v.iter().map(|(x, e)| x * e.powi(-2)).sum::<f64>() / sw;
    let chi2 = v.iter().map(|(x, e)| ((x - mean) / e).powi(2)).sum();
    (mean, sw.sqrt().recip(), chi2)
}

/// The χ² acceptance bound for `dof` degrees of freedom: dof + z·√(2 dof),
/// the normal approximation to the χ² distribution. For z = 2 it is the 95 %
/// quantile to within 3.5 % for dof = 1…10 (3.83 vs 3.84 at dof 1, 18.9 vs
/// 18.3 at dof 10), with no special function to carry.
#[must_use]
pub fn chi2_bound(dof: usize, z: f64) -> f64 {
    #[allow(clippy::cast_precision_loss)] // a handful of rates
    let d = dof as f64;
    d + z * (2.0 * d).sqrt()
}

/// A plateau found at one φ: indices `[lo, hi]` into its rates (ascending γ̇).
#[derive(Debug, Clone, Copy)]
struct Plateau {
    lo: usize,
    hi: usize,
    bp: f64,
    bp_err: f64,
    chi2: f64,
}

/// The longest run of consecutive rates (ascending γ̇, at least `min_len`)
/// whose B_p agree by the χ² test; ties go to the run at the lower γ̇ (the
/// closer to the hard-core limit). A contaminated lowest rate (the shortest
/// run, the most exposed to its chain's start-up) fails the test with its
/// neighbours and leaves the run to the rates above it.
fn plateau(good: &[Average], min_len: usize, z: f64) -> Option<Plateau> {
    let n = good.len();
    for len in (min_len.max(2)..=n).rev() {
        for lo in 0..=n - len {
            let v: Vec<(f64, f64)> = good[lo..lo + len].iter().map(bp_of).collect();
            let (bp, bp_err, chi2) = weighted_mean(&v);
            if chi2 <= chi2_bound(len - 1, z) {
                return Some(Plateau {
                    lo,
                    hi: lo + len - 1,
                    bp,
                    bp_err,
                    chi2,
                });
            }
        }
    }
    None
}

/// Applies the selection rule of the module docs to every φ of the chosen N.
/// `selected` is provisional here (hard-core and inside the I window); the
/// φ < φ_J condition is applied by [`analyse`].
///
/// # Errors
/// Bad settings.
pub fn select(avgs: &[Average], s: &HardcoreSettings) -> Result<Vec<HardcorePoint>, HardcoreError> {
    s.validate()?;
    let Some(n) = s.n.or_else(|| main_n(avgs)) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for group in by_phi(avgs, n) {
        let good: Vec<Average> = group.iter().copied().filter(usable).collect();
        let Some(lowest) = good.first().copied().or(group.first().copied()) else {
            continue;
        };
        let mut reason = String::new();
        if good.len() < group.len() {
            reason = format!(
                "{} of {} γ̇ unusable (non-positive or non-finite p or errors)",
                group.len() - good.len(),
                group.len()
            );
        }
        // At least three rates where the campaign has them, two otherwise.
        let min_len = s.min_plateau.min(good.len()).max(2);
        let found = if good.len() < 2 {
            if reason.is_empty() {
                reason = "only one γ̇ at this φ: cannot test γ̇-independence of B_p".into();
            }
            None
        } else {
            match plateau(&good, min_len, s.agree_sigma) {
                None => {
                    let v: Vec<(f64, f64)> = good[..min_len].iter().map(bp_of).collect();
                    let (_, _, chi2) = weighted_mean(&v);
                    reason = format!(
                        "B_p varies with γ̇: no {min_len} consecutive rates agree (lowest {min_len}: χ² = {chi2:.1} > {:.1})",
                        chi2_bound(min_len - 1, s.agree_sigma)
                    );
                    None
                }
                Some(pl) if pl.bp_err / pl.bp > s.max_rel_err => {
                    reason = format!(
                        "B_p plateau relative error {:.2} above max_rel_err {}",
                        pl.bp_err / pl.bp,
                        s.max_rel_err
                    );
                    None
                }
                Some(pl) => {
                    reason.clear();
                    Some(pl)
                }
            }
        };
        // The value used: the plateau's weighted means (B_p, μ), or the
        // lowest rate's own values where there is no plateau (for the figure).
        let (gdot, gdot_hi, n_plateau, bp, bp_err, chi2, mu, mu_err) = match found {
            Some(pl) => {
                let run = &good[pl.lo..=pl.hi];
                let m: Vec<(f64, f64)> = run.iter().map(mu_with_err).collect();
                let (mu, mu_err, _) = weighted_mean(&m);
                (
                    run[0].gdot,
                    run[run.len() - 1].gdot,
                    run.len(),
                    pl.bp,
                    pl.bp_err,
                    pl.chi2,
                    mu,
                    mu_err,
                )
            }
            None => {
                let (b, e) = bp_of(&lowest);
                let (mu, mu_err) = mu_with_err(&lowest);
                (lowest.gdot, lowest.gdot, 0, b, e, f64::NAN, mu, mu_err)
            }
        };
        // In the hard-core limit p = B_p γ̇², so I = γ̇/√p = B_p^{−1/2}.
        let i = bp.sqrt().recip();
        let i_err = i * bp_err / (2.0 * bp);
        let hardcore = found.is_some();
        let in_window = i >= s.i_min && i <= s.i_max;
        if hardcore && !in_window {
            reason = format!("I = {i:.3e} outside [{}, {}]", s.i_min, s.i_max);
        }
        out.push(HardcorePoint {
            phi: lowest.phi,
            gdot,
            gdot_hi,
            n,
            n_gdot: group.len(),
            n_plateau,
            bp,
            bp_err,
            plateau_chi2: chi2,
            i,
            i_err,
            mu,
            mu_err,
            hardcore,
            selected: hardcore && in_window,
            reason,
        });
    }
    Ok(out)
}
