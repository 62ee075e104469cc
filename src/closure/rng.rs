//! The closure's random numbers: one SplitMix64 stream per synthetic
//! campaign, seeded from (`--seed`, campaign index) alone, so campaign k is
//! the same draw whatever the thread count or the number of campaigns run.

/// SplitMix64 (Steele, Lea & Flood 2014): 64 bits of state, every output a
/// bijective mix of a Weyl sequence. Statistically more than enough for
/// Gaussian noise on a few hundred points, and small enough to need no
/// dependency.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl SplitMix64 {
    /// The stream of campaign `index` under `seed`: both enter through the
    /// mixer, so neighbouring seeds or indices give unrelated streams.
    #[must_use]
    pub fn for_campaign(seed: u64, index: u64) -> Self {
        SplitMix64 {
            state: mix(seed ^ mix(index.wrapping_add(GOLDEN))),
        }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        mix(self.state)
    }

    /// Uniform in (0, 1): the top 53 bits, offset by half a step so that
    /// neither end is reached (the logarithm below needs u > 0).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Two independent standard normal deviates (Box–Muller).
    pub fn normal_pair(&mut self) -> (f64, f64) {
        let r = (-2.0 * self.uniform().ln()).sqrt();
        let t = std::f64::consts::TAU * self.uniform();
        (r * t.cos(), r * t.sin())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Mean, variance and correlation of 200 000 deviates against N(0, 1):
    /// the standard error of a mean is 1/√n = 0.0022 and that of a variance
    /// √(2/n) = 0.0032, so 0.01 is more than four of either; a wrong
    /// transform (e.g. a missing factor 2 under the root) misses by far more.
    #[test]
    fn normals_have_unit_variance_and_are_uncorrelated() {
        let mut r = SplitMix64::for_campaign(7, 3);
        let n = 100_000;
        let (mut s1, mut s2, mut q1, mut q2, mut c) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for _ in 0..n {
            let (a, b) = r.normal_pair();
            s1 += a;
            s2 += b;
            q1 += a * a;
            q2 += b * b;
            c += a * b;
        }
        let nf = f64::from(n);
        for m in [s1 / nf, s2 / nf, c / nf] {
            assert!(m.abs() < 0.01, "mean or correlation {m}");
        }
        for v in [q1 / nf, q2 / nf] {
            assert!((v - 1.0).abs() < 0.01, "variance {v}");
        }
    }

    #[test]
    fn streams_depend_on_seed_and_index_only() {
        let a: Vec<u64> = {
            let mut r = SplitMix64::for_campaign(1, 5);
            (0..4).map(|_| r.next_u64()).collect()
        };
        let mut again = SplitMix64::for_campaign(1, 5);
        assert!(a.iter().all(|&v| v == again.next_u64()));
        let mut other = SplitMix64::for_campaign(1, 6);
        assert_ne!(a[0], other.next_u64());
        let mut other_seed = SplitMix64::for_campaign(2, 5);
        assert_ne!(a[0], other_seed.next_u64());
    }
}
