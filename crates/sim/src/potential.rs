//! Pair potentials: the functional form only. The engine applies them on
//! overlap (r < d_ij) and nowhere else, so no cutoff wrapper is needed.

/// Elastic repulsion between overlapping disks, in units k_e = 1.
pub trait PairForce: Sync + Send + Copy {
    /// Radial force magnitude f = −dV/dr (> 0: repulsive) at separation
    /// `r < d_ij`, and the pair energy V. Takes 1/d_ij, not d_ij: the hot
    /// loop gets 1/d_ij and 1/r out of one division.
    fn force_energy(&self, r: f64, inv_d: f64) -> (f64, f64);
    /// Cheap enough to evaluate for every list entry and discard outside
    /// contact (no branch on the overlap test); `powf` is not.
    const CHEAP: bool = false;
}

/// α = 2: V = (1/2)(1 − r/d)², f = (1/d)(1 − r/d). The paper's choice, and
/// a separate type so the hot loop has no `powf`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Harmonic;

impl PairForce for Harmonic {
    const CHEAP: bool = true;

    #[inline(always)]
    fn force_energy(&self, r: f64, inv_d: f64) -> (f64, f64) {
        let delta = 1.0 - r * inv_d;
        (delta * inv_d, 0.5 * delta * delta)
    }
}

/// General α > 1: V = (1/α)(1 − r/d)^α, f = (1/d)(1 − r/d)^(α−1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PowerLaw {
    pub alpha: f64,
}

impl PairForce for PowerLaw {
    #[inline(always)]
    fn force_energy(&self, r: f64, inv_d: f64) -> (f64, f64) {
        let delta = 1.0 - r * inv_d;
        let dam1 = delta.powf(self.alpha - 1.0);
        (dam1 * inv_d, dam1 * delta / self.alpha)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central difference −(V(r+h) − V(r−h))/2h with h = 1e-4·(d − r), so
    /// the truncation error stays ~(h/δ)² ≈ 1e-8 relative even right at
    /// contact (α = 2.5 has a singular V'''), and rounding ε·r/h < 1e-8.
    fn fd_force<P: PairForce>(p: P, r: f64, d: f64) -> f64 {
        let h = 1e-4 * (d - r);
        -(p.force_energy(r + h, 1.0 / d).1 - p.force_energy(r - h, 1.0 / d).1) / (2.0 * h)
    }

    fn agrees(a: f64, b: f64) -> bool {
        // 1e-6 relative: well above the ~1e-8 finite-difference error, far
        // below any real mistake (a wrong exponent or a missing 1/d is O(1)).
        (a - b).abs() <= 1e-6 * b.abs()
    }

    #[test]
    fn force_is_minus_dv_dr() {
        for d in [1.0, 1.2, 1.4] {
            for frac in [0.5, 0.8, 0.95, 0.999] {
                let r = frac * d;
                let f = Harmonic.force_energy(r, 1.0 / d).0;
                assert!(agrees(f, fd_force(Harmonic, r, d)), "harmonic d={d} r={r}");
                for alpha in [2.0, 2.5] {
                    let p = PowerLaw { alpha };
                    let f = p.force_energy(r, 1.0 / d).0;
                    assert!(agrees(f, fd_force(p, r, d)), "alpha={alpha} d={d} r={r}");
                }
            }
        }
    }

    #[test]
    fn tolerance_helper_rejects_a_wrong_force() {
        // A force 1 % off must fail the comparison used above.
        let (r, d) = (0.9, 1.2);
        let f = Harmonic.force_energy(r, 1.0 / d).0;
        assert!(!agrees(1.01 * f, fd_force(Harmonic, r, d)));
    }

    #[test]
    fn power_law_at_two_is_harmonic() {
        let (a, b) = (
            PowerLaw { alpha: 2.0 }.force_energy(1.1, 1.2),
            Harmonic.force_energy(1.1, 1.2),
        );
        // powf(x, 1) is exact; only the division order differs: 1e-15.
        assert!((a.0 - b.0).abs() < 1e-15 && (a.1 - b.1).abs() < 1e-15);
    }
}
