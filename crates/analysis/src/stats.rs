//! Steady-state trim, block-averaging errors (Flyvbjerg–Petersen), jackknife.
//!
//! Time series from a sheared system are strongly correlated in time, so the
//! naive error of the mean is too small by √(2τ_int). Blocking (Flyvbjerg &
//! Petersen, J. Chem. Phys. 91, 461 (1989)) halves the series repeatedly by
//! averaging neighbours; the error estimate grows with block size and levels
//! off (the plateau) once blocks are longer than the correlation time. The
//! plateau is chosen automatically with Jonsson's M-test (Phys. Rev. E 98,
//! 043304 (2018)): the first level whose remaining levels look uncorrelated
//! at 99 % confidence. A series too short to reach that is *flagged*: the
//! reported error is then the largest level estimate, a lower bound.

/// Index of the first sample kept after discarding the first `fraction` of
/// a run by strain. The run covers strain `start..end` (start = the initial
/// configuration's strain, end = the last sample's), so the cut does not
/// depend on how samples are spaced.
#[must_use]
pub fn trim_start(strain: &[f64], start: f64, end: f64, fraction: f64) -> usize {
    let cut = start + fraction * (end - start);
    strain.partition_point(|&s| s < cut)
}

/// The blocking analysis of one series.
#[derive(Debug, Clone, PartialEq)]
pub struct Blocking {
    /// Mean of the series.
    pub mean: f64,
    /// Standard error of the mean at the chosen level.
    pub err: f64,
    /// Chosen level (block size 2^level).
    pub level: usize,
    /// Blocks at the chosen level.
    pub n_blocks: usize,
    /// True when the M-test found a plateau with at least
    /// [`MIN_PLATEAU_BLOCKS`] blocks; false = too short, `err` is the
    /// largest estimate over the levels (a lower bound), not a guess.
    pub plateau: bool,
    /// Error estimate at every level (for plots and audits).
    pub level_errs: Vec<f64>,
}

/// Fewest blocks at the chosen level for its error to count as a plateau
/// (the error of the error estimate is 1/√(2(n−1)), 18 % at 16 blocks).
pub const MIN_PLATEAU_BLOCKS: usize = 16;

/// Fewest samples for which blocking is attempted at all.
pub const MIN_SAMPLES: usize = 32;

/// Upper 99 % quantile of χ² with `k` degrees of freedom
/// (Wilson–Hilferty; within 1 % of the exact value for k ≥ 1).
fn chi2_q99(k: usize) -> f64 {
    let k = k as f64;
    let z = 2.326_347_874_040_841;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// Flyvbjerg–Petersen blocking with the M-test plateau choice.
#[must_use]
pub fn blocking(x: &[f64]) -> Blocking {
    let n = x.len();
    let mean_x = mean(x);
    if n < MIN_SAMPLES {
        let err = if n > 1 {
            (variance(x) / (n - 1) as f64).sqrt()
        } else {
            f64::NAN
        };
        return Blocking {
            mean: mean_x,
            err,
            level: 0,
            n_blocks: n,
            plateau: false,
            level_errs: vec![err],
        };
    }
    // Levels while at least 2 blocks remain; each halving drops an odd tail.
    let mut levels: Vec<Vec<f64>> = vec![x.to_vec()];
    while levels.last().is_some_and(|l| l.len() >= 4) {
        let prev = levels.last().map_or(&[][..], Vec::as_slice);
        let next: Vec<f64> = prev.chunks_exact(2).map(|c| 0.5 * (c[0] + c[1])).collect();
        levels.push(next);
    }
    let mut s2 = Vec::with_capacity(levels.len());
    let mut gamma = Vec::with_capacity(levels.len());
    let mut level_errs = Vec::with_capacity(levels.len());
    for l in &levels {
        let m = mean(l);
        let nk = l.len() as f64;
        let v = l.iter().map(|y| (y - m) * (y - m)).sum::<f64>() / nk;
        let g = l.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>() / nk;
        s2.push(v);
        gamma.push(g);
        level_errs.push((v / (nk - 1.0)).sqrt());
    }
    let d = levels.len();
    // M_j = Σ_{k≥j} n_k [((n_k−1)/n_k² σ_k² + γ_k) / σ_k²]², χ²(d−j) under
    // the hypothesis that levels ≥ j are uncorrelated.
    let terms: Vec<f64> = (0..d)
        .map(|k| {
            let nk = levels[k].len() as f64;
            if s2[k] > 0.0 {
                let t = ((nk - 1.0) / (nk * nk) * s2[k] + gamma[k]) / s2[k];
                nk * t * t
            } else {
                0.0
            }
        })
        .collect();
    let mut chosen = None;
    for j in 0..d {
        let m: f64 = terms[j..].iter().sum();
        if m <= chi2_q99(d - j) {
            chosen = Some(j);
            break;
        }
    }
    // The M-test has little power when few blocks remain; also demand that
    // no later level (≥ 4 blocks) lies above the chosen one by more than two
    // of its own standard errors (the error estimate at n blocks is
    // uncertain by 1/√(2(n−1)) relative): a still-rising curve is no plateau.
    let flat = |j: usize| {
        (j + 1..d).all(|k| {
            let nk = levels[k].len() as f64;
            nk < 4.0 || level_errs[k] <= level_errs[j] * (1.0 + 2.0 / (2.0 * (nk - 1.0)).sqrt())
        })
    };
    let chosen = chosen.and_then(|j0| (j0..d).find(|&j| flat(j)));
    // The largest estimate over levels with ≥ 4 blocks (level 0 always has).
    let j_max = (0..d)
        .filter(|&k| levels[k].len() >= 4)
        .max_by(|&a, &b| level_errs[a].total_cmp(&level_errs[b]))
        .unwrap_or(0);
    match chosen {
        Some(j) if levels[j].len() >= MIN_PLATEAU_BLOCKS => Blocking {
            mean: mean_x,
            err: level_errs[j],
            level: j,
            n_blocks: levels[j].len(),
            plateau: true,
            level_errs,
        },
        _ => {
            let j = j_max;
            Blocking {
                mean: mean_x,
                err: level_errs[j],
                level: j,
                n_blocks: levels[j].len(),
                plateau: false,
                level_errs,
            }
        }
    }
}

/// Mean (NaN for an empty slice).
#[must_use]
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.iter().sum::<f64>() / x.len() as f64
}

/// Median of the finite values (NaN without any): the middle one, or the
/// mean of the two middle ones.
#[must_use]
pub fn median(values: impl IntoIterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        m if m % 2 == 1 => v[m / 2],
        m => 0.5 * (v[m / 2 - 1] + v[m / 2]),
    }
}

/// Biased (1/n) variance.
fn variance(x: &[f64]) -> f64 {
    let m = mean(x);
    x.iter().map(|y| (y - m) * (y - m)).sum::<f64>() / x.len() as f64
}

/// Jackknife estimate and error of f(mean(a), mean(b)) over blocks of
/// `block` samples: the estimate is f of the full means, the error from the
/// leave-one-block-out values. Use the larger of the two series' blocking
/// levels so the blocks are uncorrelated. Returns (NaN, NaN) with fewer than
/// two blocks.
#[must_use]
pub fn jackknife<F: Fn(f64, f64) -> f64>(a: &[f64], b: &[f64], block: usize, f: F) -> (f64, f64) {
    let n = a.len().min(b.len());
    let block = block.max(1);
    let nb = n / block;
    if nb < 2 {
        return (f64::NAN, f64::NAN);
    }
    let used = nb * block;
    let sums = |x: &[f64]| -> Vec<f64> {
        x[..used]
            .chunks_exact(block)
            .map(|c| c.iter().sum())
            .collect()
    };
    let (sa, sb) = (sums(a), sums(b));
    let (ta, tb): (f64, f64) = (sa.iter().sum(), sb.iter().sum());
    let full = f(ta / used as f64, tb / used as f64);
    let m = (used - block) as f64;
    let loo: Vec<f64> = (0..nb)
        .map(|i| f((ta - sa[i]) / m, (tb - sb[i]) / m))
        .collect();
    let lm = mean(&loo);
    let var = (nb - 1) as f64 / nb as f64 * loo.iter().map(|v| (v - lm) * (v - lm)).sum::<f64>();
    (full, var.sqrt())
}

/// Largest |drift|/error for which a kept series still counts as steady.
/// Each statistic is ≈ N(0, 1) in a steady series; with two tests on each of
/// p and σ, 3 flags a steady run by chance about 1 % of the time, while a
/// transient worth one error bar over the kept series shows as ≳ 3.
pub const DRIFT_LIMIT: f64 = 3.0;

/// The steady-state check of one kept (trimmed) series. Both statistics
/// are judged against one noise scale: the blocking error `e₂` of the
/// second half's mean, taken about that half's own least-squares line. The
/// second half is the part a run's protocol presumes steady; taking the
/// error there, detrended, keeps the drift being tested for out of the
/// error it is tested against (a drift inflates the blocking error of the
/// raw series in proportion, so a ramp of any size would read as ≈ 1.5
/// errors, and a transient at the start of the series would hide itself).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drift {
    /// (second-half mean − first-half mean) / (√2·e₂).
    pub halves: f64,
    /// Change over the kept strain of the least-squares line in strain,
    /// divided by its error √12·e₂/√2 (for uncorrelated blocks the slope's
    /// variance is 12·Var(mean)/S² over a span S, and Var(mean) of the
    /// whole series is e₂²/2).
    pub trend: f64,
}

impl Drift {
    /// The larger of |halves| and |trend| (NaN if either is NaN).
    #[must_use]
    pub fn worst(&self) -> f64 {
        if self.halves.is_nan() || self.trend.is_nan() {
            return f64::NAN;
        }
        self.halves.abs().max(self.trend.abs())
    }

    /// True when both statistics lie within [`DRIFT_LIMIT`]; a NaN (too
    /// short a series, no fluctuations) is not steady.
    #[must_use]
    pub fn steady(&self) -> bool {
        self.worst() <= DRIFT_LIMIT
    }
}

/// Least-squares slope of `x` against `t` (NaN when `t` does not vary).
fn slope(t: &[f64], x: &[f64]) -> f64 {
    let (mt, mx) = (mean(t), mean(x));
    let stt: f64 = t.iter().map(|s| (s - mt) * (s - mt)).sum();
    let stx: f64 = t.iter().zip(x).map(|(s, v)| (s - mt) * (v - mx)).sum();
    if stt > 0.0 { stx / stt } else { f64::NAN }
}

/// Drift of series `x` sampled at `strain` ([`Drift`]): a level that still
/// moves between the halves, or a slope in strain.
#[must_use]
pub fn drift(x: &[f64], strain: &[f64]) -> Drift {
    let n = x.len().min(strain.len());
    let nan = Drift {
        halves: f64::NAN,
        trend: f64::NAN,
    };
    if n < 2 * MIN_SAMPLES {
        return nan;
    }
    let (x, strain) = (&x[..n], &strain[..n]);
    let h = n / 2;
    let (x2, s2) = (&x[h..], &strain[h..]);
    let b2 = slope(s2, x2);
    let (ms2, mx2) = (mean(s2), mean(x2));
    let resid: Vec<f64> = x2
        .iter()
        .zip(s2)
        .map(|(v, s)| v - mx2 - b2 * (s - ms2))
        .collect();
    let e2 = blocking(&resid).err;
    let b = slope(strain, x);
    let span = strain[n - 1] - strain[0];
    if !(e2 > 0.0 && b.is_finite() && span > 0.0) {
        return nan;
    }
    Drift {
        halves: (mean(x2) - mean(&x[..h])) / (2f64.sqrt() * e2),
        trend: b * span / (6f64.sqrt() * e2),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_non_finite_values() {
        assert_eq!(median([3.0, 1.0, 2.0]).to_bits(), 2f64.to_bits());
        assert_eq!(median([4.0, 1.0, 3.0, 2.0]).to_bits(), 2.5f64.to_bits());
        // NaN and infinities are not values: dropped, not sorted to an end
        // (the deliberately wrong answer would be 3 here).
        assert_eq!(
            median([f64::NAN, 1.0, f64::INFINITY, 2.0, 3.0]).to_bits(),
            2f64.to_bits()
        );
        assert!(median([f64::NAN]).is_nan());
    }
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// Standard normal by Box–Muller (enough for tests).
    fn normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
        let u: f64 = rng.random::<f64>().max(1e-300);
        let v: f64 = rng.random();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    fn ar1(rho: f64, n: usize, seed: u64) -> Vec<f64> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut x = normal(&mut rng) / (1.0 - rho * rho).sqrt();
        (0..n)
            .map(|_| {
                x = rho * x + normal(&mut rng);
                x
            })
            .collect()
    }

    /// Exact standard error of the mean of n AR(1) samples with unit
    /// innovations, from the exact variance of the sum (finite-n form).
    fn ar1_exact_err(rho: f64, n: usize) -> f64 {
        let var_x = 1.0 / (1.0 - rho * rho);
        let nf = n as f64;
        // Var(mean) = var_x/n [1 + 2 Σ_{k=1}^{n-1} (1 − k/n) ρ^k]
        let s = (1.0 + rho) / (1.0 - rho)
            - 2.0 * rho * (1.0 - rho.powf(nf)) / (nf * (1.0 - rho).powi(2));
        (var_x * s / nf).sqrt()
    }

    /// Relative difference; a helper the AR(1) tests lean on.
    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn rel_helper_rejects_a_wrong_value() {
        // 1.2 vs 1.0 is 20 %, which a 10 % tolerance must reject.
        assert!(rel(1.2, 1.0) > 0.1);
        assert!(rel(1.05, 1.0) < 0.1);
    }

    #[test]
    fn blocking_matches_exact_ar1_error_within_10_percent() {
        // τ_int = (1+ρ)/(2(1−ρ)): 0.5 (white), 4.5, 19.5.
        for (rho, seed) in [
            (0.0, 1),
            (0.8, 2),
            (0.95, 3),
            (0.0, 4),
            (0.8, 5),
            (0.95, 6),
            (0.9, 7),
            (0.9, 8),
        ] {
            let n = 1 << 18;
            let x = ar1(rho, n, seed);
            let b = blocking(&x);
            let exact = ar1_exact_err(rho, n);
            assert!(
                b.plateau,
                "rho {rho}: no plateau in {n} samples: {:?}",
                b.level_errs
            );
            // The estimate's own statistical error at ≥ 256 blocks is ≲ 5 %;
            // 10 % is the bound.
            assert!(
                rel(b.err, exact) < 0.10,
                "rho {rho}: blocking {} vs exact {exact} (level {}, levels {:?})",
                b.err,
                b.level,
                b.level_errs
            );
            let naive = (variance(&x) / (n - 1) as f64).sqrt();
            if rho > 0.5 {
                assert!(b.err > 2.5 * naive, "correlation must enlarge the error");
            }
        }
    }

    #[test]
    fn too_short_series_is_flagged_not_guessed() {
        // 200 samples with τ_int ≈ 100: no plateau can exist.
        let x = ar1(0.99, 200, 7);
        let b = blocking(&x);
        assert!(!b.plateau, "must be flagged: {b:?}");
        let x = ar1(0.5, 20, 8);
        assert!(!blocking(&x).plateau, "fewer than MIN_SAMPLES");
    }

    #[test]
    fn trim_cuts_by_strain() {
        let strain: Vec<f64> = (1..=10).map(f64::from).collect();
        // Run from 0 to 10: the first 20 % is strain < 2.
        assert_eq!(trim_start(&strain, 0.0, 10.0, 0.2), 1);
        assert_eq!(trim_start(&strain, 0.0, 10.0, 0.0), 0);
        // A run that started at strain 5 (a chain continuation): cut at 6.
        let strain: Vec<f64> = (6..=15).map(f64::from).collect();
        assert_eq!(trim_start(&strain, 5.0, 15.0, 0.2), 1);
    }

    #[test]
    fn jackknife_ratio_matches_propagation_for_independent_blocks() {
        // Independent a ~ 10 + N(0,1), b ~ 2 + N(0,1): err(a/b)² ≈
        // (1/b̄)² err_a² + (ā/b̄²)² err_b² (first-order propagation).
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let n = 40_000;
        let a: Vec<f64> = (0..n).map(|_| 10.0 + normal(&mut rng)).collect();
        let b: Vec<f64> = (0..n).map(|_| 2.0 + normal(&mut rng)).collect();
        let (r, e) = jackknife(&a, &b, 100, |x, y| x / y);
        let (ma, mb) = (mean(&a), mean(&b));
        assert!(rel(r, ma / mb) < 1e-12, "estimate is f of the means");
        let ea = 1.0 / (n as f64).sqrt();
        let prop = ((ea / mb).powi(2) + (ma * ea / (mb * mb)).powi(2)).sqrt();
        // 400 blocks: the jackknife error is itself uncertain by ~4 %.
        assert!(rel(e, prop) < 0.15, "jackknife {e} vs propagated {prop}");
        assert!(jackknife(&a[..1], &b[..1], 1, |x, y| x / y).1.is_nan());
    }

    #[test]
    fn steady_ar1_passes_the_drift_test() {
        // Eight steady AR(1) series (τ_int up to 19.5 samples, 2^15 samples):
        // each statistic is ≈ N(0, 1), so all must stay within the limit
        // (chance of a false flag ≈ 0.5 % per series).
        for seed in 20..28 {
            let x = ar1(0.95, 1 << 15, seed);
            let strain: Vec<f64> = (0..x.len()).map(|i| 1.0 + 1e-3 * i as f64).collect();
            let d = drift(&x, &strain);
            assert!(d.steady(), "seed {seed}: {d:?}");
        }
    }

    #[test]
    fn a_transient_or_a_trend_is_flagged() {
        let x = ar1(0.95, 1 << 15, 30);
        let n = x.len();
        let strain: Vec<f64> = (0..n).map(|i| 1e-3 * i as f64).collect();
        let err = blocking(&x).err;
        // A linear ramp worth 16 error bars of the mean over the series:
        // the trend statistic is ≈ 16/√12 ≈ 4.6, the halves one ≈ 8/2 = 4.
        let ramp: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, v)| v + 16.0 * err * i as f64 / n as f64)
            .collect();
        let d = drift(&ramp, &strain);
        assert!(!d.steady() && d.trend > DRIFT_LIMIT, "{d:?}");
        // An exponential relaxation from 30 errors above, decaying over the
        // first tenth of the series (an unfinished transient): ≈ 6 errors
        // on the first half's mean, ≈ 3 on the halves statistic, more on
        // the trend.
        let relax: Vec<f64> = x
            .iter()
            .zip(&strain)
            .map(|(v, s)| v + 30.0 * err * (-s / (0.1 * strain[n - 1])).exp())
            .collect();
        let d = drift(&relax, &strain);
        assert!(
            !d.steady() && d.halves < 0.0 && d.trend < -DRIFT_LIMIT,
            "{d:?}"
        );
        // Too short or constant: not steady, not a number.
        assert!(!drift(&x[..40], &strain[..40]).steady());
        assert!(drift(&vec![1.0; 128], &strain[..128]).worst().is_nan());
    }
}
