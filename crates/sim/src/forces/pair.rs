//! One pair's force: the scalar reference (`pair`, with the pair sums when
//! asked) and the pass over many pairs, four at a time where the CPU has
//! AVX, with the scalar bits.

use super::{Inputs, PairSums};
use crate::potential::PairForce;

/// Force on i from j (zero unless they overlap); pair sums into `sums` when
/// `STRESS`. For a cheap potential the overlap test is a select, not a
/// branch: about a third of the list entries do not touch, in no pattern the
/// branch predictor could learn, and computing them anyway is cheaper than
/// the mispredictions.
#[inline(always)]
pub(super) fn pair<P: PairForce, const STRESS: bool>(
    pot: P,
    inp: &Inputs<'_>,
    pi: [f64; 4],
    di: f64,
    j: usize,
    sums: &mut PairSums,
) -> [f64; 2] {
    debug_assert!(j < inp.xv.len() && j < inp.d.len());
    // SAFETY: j comes from the neighbour list or from 0..N; every list
    // entry is < N by construction (`neighbours::build`) or by the check
    // in `Simulation::resume`, and `xv`, `d` have N entries.
    let (pj, dj) = unsafe { (*inp.xv.get_unchecked(j), *inp.d.get_unchecked(j)) };
    let (dx, dy, dvx) = inp.bx.image(pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]);
    let dvy = pi[3] - pj[3];
    let dij = 0.5 * (di + dj);
    let r2 = dx * dx + dy * dy;
    let touch = r2 < dij * dij;
    if !P::CHEAP && !touch {
        return [0.0, 0.0];
    }
    let r = r2.sqrt();
    let inv_dr = 1.0 / (dij * r);
    let inv_r = dij * inv_dr;
    let (fel, v) = pot.force_energy(r, r * inv_dr);
    let fdis = -inp.kd * (dvx * dx + dvy * dy) * inv_r;
    // Outside contact the values above may be anything (even NaN for
    // coincident centres); the selects discard them.
    let f = if touch { (fel + fdis) * inv_r } else { 0.0 };
    if STRESS {
        let el = if touch { fel * inv_r } else { 0.0 };
        let ds = if touch { fdis * inv_r } else { 0.0 };
        sums.el[0] += el * dx * dx;
        sums.el[1] += el * dy * dy;
        sums.el[2] += el * dx * dy;
        sums.dis[0] += ds * dx * dx;
        sums.dis[1] += ds * dy * dy;
        sums.dis[2] += ds * dx * dy;
        sums.energy += if touch { v } else { 0.0 };
        sums.contacts += u64::from(touch);
        sums.abs_force += if touch { (fel + fdis).abs() } else { 0.0 };
    }
    [f * dx, f * dy]
}

/// Pairs per step of the vectorised pair pass: four f64, one AVX register.
pub(crate) const LANES: usize = 4;

/// The forces of the pairs (`is[k]`, `js[k]`) into `out[k]`, each with the bits
/// of `pair::<P, false>`: vectorised where the CPU has AVX (the
/// `x86_64::avx` kernel, four pairs at a time), else pair by pair. For
/// any potential (an expensive one is evaluated off contact too, and
/// discarded).
#[inline]
pub(crate) fn pair_forces_of<P: PairForce>(
    pot: P,
    inp: &Inputs<'_>,
    is: &[u32],
    js: &[u32],
    out: &mut [[f64; 2]],
) {
    assert!(is.len() == out.len() && js.len() == out.len());
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: AVX is present (checked just above); the indices are
        // list entries and rows, all < N (see `pair`).
        unsafe { avx::pair_forces(pot, inp, is, js, out) };
        return;
    }
    pair_forces_scalar(pot, inp, is, js, out);
}

/// [`pair_forces_of`] pair by pair: the reference the vector kernel is
/// tested against, and the kernel on CPUs without AVX.
fn pair_forces_scalar<P: PairForce>(
    pot: P,
    inp: &Inputs<'_>,
    is: &[u32],
    js: &[u32],
    out: &mut [[f64; 2]],
) {
    let mut none = PairSums::default();
    for ((o, &i), &j) in out.iter_mut().zip(is).zip(js) {
        let i = i as usize;
        *o = pair::<P, false>(pot, inp, inp.xv[i], inp.d[i], j as usize, &mut none);
    }
}

/// The AVX pair kernel. Lane by lane it performs the very operations of
/// `pair` and `LeesEdwards::image` in the same order, with the branches as
/// blends (the boundary tests as ordered comparisons, false for NaN as in
/// the scalar code), so every lane has `pair`'s bits: IEEE operations are
/// correctly rounded at any width, and Rust never fuses a multiply and an
/// add. The sqrt and division lines took ~17 % of a 1-thread step in the
/// scalar loop (perf); four lanes share them. The x fold of
/// `image` is two nested conditional shifts; here the same shift applied
/// twice, which agrees because after one shift by L a value cannot pass
/// the opposite bound (rounding is monotone and ±L/2 is exact).
#[cfg(target_arch = "x86_64")]
mod avx {
    use std::arch::x86_64::*;

    use super::{Inputs, LANES, PairForce, pair_forces_scalar};

    /// v − by where `up`, v + by where `down` (never both), else v.
    #[inline(always)]
    unsafe fn across(v: __m256d, by: __m256d, up: __m256d, down: __m256d) -> __m256d {
        unsafe {
            let t = _mm256_blendv_pd(v, _mm256_add_pd(v, by), down);
            _mm256_blendv_pd(t, _mm256_sub_pd(v, by), up)
        }
    }

    /// One conditional shift by ±L into [−L/2, L/2].
    #[inline(always)]
    unsafe fn fold(v: __m256d, l: __m256d, h: __m256d, neg_h: __m256d) -> __m256d {
        unsafe {
            let t = _mm256_blendv_pd(
                v,
                _mm256_add_pd(v, l),
                _mm256_cmp_pd::<_CMP_LT_OQ>(v, neg_h),
            );
            _mm256_blendv_pd(t, _mm256_sub_pd(v, l), _mm256_cmp_pd::<_CMP_GT_OQ>(v, h))
        }
    }

    /// x, y, ṽ_x, ṽ_y of four particles, one register each (a 4 × 4
    /// transpose of their records).
    #[inline(always)]
    unsafe fn records(xv: &[[f64; 4]], k: [usize; LANES]) -> [__m256d; 4] {
        unsafe {
            let p = |i: usize| _mm256_loadu_pd(xv.as_ptr().add(i).cast::<f64>());
            let (a0, a1, a2, a3) = (p(k[0]), p(k[1]), p(k[2]), p(k[3]));
            let t0 = _mm256_unpacklo_pd(a0, a1);
            let t1 = _mm256_unpackhi_pd(a0, a1);
            let t2 = _mm256_unpacklo_pd(a2, a3);
            let t3 = _mm256_unpackhi_pd(a2, a3);
            [
                _mm256_permute2f128_pd::<0x20>(t0, t2),
                _mm256_permute2f128_pd::<0x20>(t1, t3),
                _mm256_permute2f128_pd::<0x31>(t0, t2),
                _mm256_permute2f128_pd::<0x31>(t1, t3),
            ]
        }
    }

    /// # Safety
    /// The CPU has AVX; every index is < `inp.xv.len()` = `inp.d.len()`.
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn pair_forces<P: PairForce>(
        pot: P,
        inp: &Inputs<'_>,
        is: &[u32],
        js: &[u32],
        out: &mut [[f64; 2]],
    ) {
        let (xv, d) = (inp.xv, inp.d);
        let l = _mm256_set1_pd(inp.bx.l);
        let h = _mm256_set1_pd(0.5 * inp.bx.l);
        let neg_h = _mm256_set1_pd(-(0.5 * inp.bx.l));
        let offset = _mm256_set1_pd(inp.bx.offset);
        let shear = _mm256_set1_pd(inp.bx.shear_velocity);
        let half = _mm256_set1_pd(0.5);
        let one = _mm256_set1_pd(1.0);
        let neg_kd = _mm256_set1_pd(-inp.kd);
        let full = out.len() / LANES * LANES;
        for q in (0..full).step_by(LANES) {
            let i: [usize; LANES] = std::array::from_fn(|k| is[q + k] as usize);
            let j: [usize; LANES] = std::array::from_fn(|k| js[q + k] as usize);
            debug_assert!((0..LANES).all(|k| i[k] < xv.len() && j[k] < xv.len()));
            // SAFETY: indices < N = xv.len() = d.len() (the caller's
            // promise); `out` has `full` ≥ q + LANES entries.
            unsafe {
                let [xi, yi, vxi, vyi] = records(xv, i);
                let [xj, yj, vxj, vyj] = records(xv, j);
                let dv = |k: [usize; LANES]| {
                    _mm256_set_pd(
                        *d.get_unchecked(k[3]),
                        *d.get_unchecked(k[2]),
                        *d.get_unchecked(k[1]),
                        *d.get_unchecked(k[0]),
                    )
                };
                let (di, dj) = (dv(i), dv(j));
                let dy = _mm256_sub_pd(yi, yj);
                let up = _mm256_cmp_pd::<_CMP_GT_OQ>(dy, h);
                let down = _mm256_cmp_pd::<_CMP_LT_OQ>(dy, neg_h);
                let dx = across(_mm256_sub_pd(xi, xj), offset, up, down);
                let dvx = across(_mm256_sub_pd(vxi, vxj), shear, up, down);
                let dy = across(dy, l, up, down);
                let dvy = _mm256_sub_pd(vyi, vyj);
                let dx = fold(fold(dx, l, h, neg_h), l, h, neg_h);
                let dij = _mm256_mul_pd(half, _mm256_add_pd(di, dj));
                let r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
                let touch = _mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_mul_pd(dij, dij));
                let r = _mm256_sqrt_pd(r2);
                let inv_dr = _mm256_div_pd(one, _mm256_mul_pd(dij, r));
                let inv_r = _mm256_mul_pd(dij, inv_dr);
                let inv_d = _mm256_mul_pd(r, inv_dr);
                let (mut ra, mut ia) = ([0.0; LANES], [0.0; LANES]);
                _mm256_storeu_pd(ra.as_mut_ptr(), r);
                _mm256_storeu_pd(ia.as_mut_ptr(), inv_d);
                let fe: [f64; LANES] = std::array::from_fn(|k| pot.force_energy(ra[k], ia[k]).0);
                let fel = _mm256_loadu_pd(fe.as_ptr());
                let vr = _mm256_add_pd(_mm256_mul_pd(dvx, dx), _mm256_mul_pd(dvy, dy));
                let fdis = _mm256_mul_pd(_mm256_mul_pd(neg_kd, vr), inv_r);
                // and with the all-ones lanes of `touch`: +0.0 elsewhere,
                // as the scalar select.
                let f = _mm256_and_pd(touch, _mm256_mul_pd(_mm256_add_pd(fel, fdis), inv_r));
                let (mut fx, mut fy) = (_mm256_mul_pd(f, dx), _mm256_mul_pd(f, dy));
                if !P::CHEAP {
                    // `pair` returns +0.0 outright off contact for such a
                    // potential, not 0 · dx (−0.0 for dx < 0).
                    fx = _mm256_and_pd(touch, fx);
                    fy = _mm256_and_pd(touch, fy);
                }
                let lo = _mm256_unpacklo_pd(fx, fy);
                let hi = _mm256_unpackhi_pd(fx, fy);
                let o = out.as_mut_ptr().add(q).cast::<f64>();
                _mm256_storeu_pd(o, _mm256_permute2f128_pd::<0x20>(lo, hi));
                _mm256_storeu_pd(o.add(4), _mm256_permute2f128_pd::<0x31>(lo, hi));
            }
        }
        pair_forces_scalar(pot, inp, &is[full..], &js[full..], &mut out[full..]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lees_edwards::LeesEdwards;
    use crate::potential::{Harmonic, PowerLaw};

    /// The vector kernel gives `pair`'s bits for every pair of a dense
    /// random box (every i < j, most not touching), at offsets that make
    /// pairs cross the sheared boundary up and down and fold x twice, for
    /// both potentials, with the remainder lanes (N(N−1)/2 is not a
    /// multiple of four) done one by one.
    #[test]
    fn vector_kernel_has_the_scalar_bits() {
        #[cfg(target_arch = "x86_64")]
        if !std::is_x86_feature_detected!("avx") {
            assert!(
                std::env::var_os("CI").is_none(),
                "no AVX on the CI machine: the vector kernel goes untested"
            );
            eprintln!("SKIP: no AVX here; only the scalar path runs");
        }
        let (n, l) = (61, 6.0);
        let mut next = crate::neighbours::tests::uniforms(5);
        let xv: Vec<[f64; 4]> = (0..n)
            .map(|_| [l * next(), l * next(), next() - 0.5, next() - 0.5])
            .collect();
        let d: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 1.0 } else { 1.4 }).collect();
        let (mut is, mut js) = (Vec::new(), Vec::new());
        for i in 0..n as u32 {
            for j in i + 1..n as u32 {
                is.push(i);
                js.push(j);
            }
        }
        assert_ne!(is.len() % LANES, 0);
        let mut touching = 0;
        for strain in [0.0, 0.37, 0.999_999] {
            let bx = LeesEdwards::new(l, strain, 0.3);
            let inp = Inputs {
                xv: &xv,
                d: &d,
                bx,
                kd: 0.7,
            };
            let check = |got: &[[f64; 2]], want: &[[f64; 2]], what: &str| {
                for (k, (g, w)) in got.iter().zip(want).enumerate() {
                    assert!(
                        g[0].to_bits() == w[0].to_bits() && g[1].to_bits() == w[1].to_bits(),
                        "{what}, strain {strain}, pair {k}: {g:?} against {w:?}"
                    );
                }
            };
            let mut want = vec![[0.0; 2]; is.len()];
            let mut got = vec![[1.0; 2]; is.len()];
            pair_forces_scalar(Harmonic, &inp, &is, &js, &mut want);
            pair_forces_of(Harmonic, &inp, &is, &js, &mut got);
            check(&got, &want, "harmonic");
            touching += want.iter().filter(|f| f[0] != 0.0).count();
            let p = PowerLaw { alpha: 2.5 };
            pair_forces_scalar(p, &inp, &is, &js, &mut want);
            pair_forces_of(p, &inp, &is, &js, &mut got);
            check(&got, &want, "alpha 2.5");
        }
        // Enough of the pairs touch, and some across the boundary (a box
        // of side 6 at this density has partners across every edge).
        assert!(touching > 100, "{touching}");
        let across = (0..is.len())
            .filter(|&k| (xv[is[k] as usize][1] - xv[js[k] as usize][1]).abs() > 0.5 * l)
            .count();
        assert!(across > 100, "{across}");
    }
}
