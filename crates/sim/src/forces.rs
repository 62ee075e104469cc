//! Contact forces from the half neighbour list.
//!
//! Determinism without atomics: the force on particle i is the fixed sequence
//! 0 − f_{p₁} − f_{p₂} − … + f_{q₁} + f_{q₂} + …, where p₁ < p₂ < … are the
//! pairs (k, i) with k < i (in list order) and q₁, q₂, … the pairs of i's own
//! row. One thread gets exactly that sequence by walking the rows in order
//! and scattering −f to the partner j > i (whose sum is not finished yet).
//! Several threads split the rows into blocks (`neighbours::block_len`):
//! each block computes the forces of its rows' pairs and of its *incoming*
//! pairs (rows in an earlier block, partner in this one) and sums them in
//! that same order for its own particles (`block_forces`), so a block needs
//! nothing from the others but their positions; a pair across blocks (the
//! share `VerletList::cross_fraction`, printed by `jamming bench`) is
//! computed by both, unless the thread team finds the earlier block done
//! and its block reads the force that block left in the cross buffer.
//! Sampled steps, which also need the pair sums, take them in a pass of
//! their own on several threads (`pair_sums`). Every path computes a
//! pair with the same operations (`pair`, or four at a time in
//! `pair_forces_of`, tested bit for bit against it), so the forces are
//! bit-identical for any thread count. Global sums (stress, energy,
//! contacts) are formed per fixed chunk of rows ([`CHUNK`]) and the chunks
//! are added in index order, on both paths.
//!
//! For the pair (i, j) with minimum-image separation r_ij (Lees–Edwards offset
//! of the *same* step as the positions), on overlap r < d_ij:
//! f_el = (k_e/d_ij)(1 − r/d_ij)^(α−1) r̂, f_dis = −k_d[(ṽ_i − ṽ_j)·r̂]r̂.
//! The stresses of a sampled step come out of the very same loop, so they
//! cannot use a different offset than the forces.

use rayon::prelude::*;

use crate::integrator::Integrator;
use crate::lees_edwards::LeesEdwards;
use crate::neighbours::{CHUNK, VerletList, block_len};
use crate::potential::PairForce;

/// Pair sums of one evaluation, each pair counted from both sides (the
/// callers halve them).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairSums {
    /// Σ f_el ⊗ r: xx, yy, xy.
    pub el: [f64; 3],
    /// Σ f_dis ⊗ r: xx, yy, xy.
    pub dis: [f64; 3],
    /// Σ V.
    pub energy: f64,
    /// Number of (ordered) contacts.
    pub contacts: u64,
    /// Σ |f_ij|: the scale against which force round-off is judged.
    pub abs_force: f64,
}

impl PairSums {
    fn add(&mut self, o: &PairSums) {
        for k in 0..3 {
            self.el[k] += o.el[k];
            self.dis[k] += o.dis[k];
        }
        self.energy += o.energy;
        self.contacts += o.contacts;
        self.abs_force += o.abs_force;
    }

    /// From sums over unordered pairs to the both-sides convention
    /// (doubling is exact in floating point).
    fn doubled(mut self) -> Self {
        for k in 0..3 {
            self.el[k] *= 2.0;
            self.dis[k] *= 2.0;
        }
        self.energy *= 2.0;
        self.contacts *= 2;
        self.abs_force *= 2.0;
        self
    }
}

/// 1/m of a disk of diameter `d` (m = d², unit density).
#[inline(always)]
#[must_use]
pub(crate) fn inverse_mass(d: f64) -> f64 {
    1.0 / (d * d)
}

/// Read-only inputs of a force evaluation.
#[derive(Clone, Copy)]
pub(crate) struct Inputs<'a> {
    /// x, y, ṽ_x, ṽ_y per particle.
    pub xv: &'a [[f64; 4]],
    pub d: &'a [f64],
    pub bx: LeesEdwards,
    pub kd: f64,
}

/// Force on i from j (zero unless they overlap); pair sums into `sums` when
/// `STRESS`. For a cheap potential the overlap test is a select, not a
/// branch: about a third of the list entries do not touch, in no pattern the
/// branch predictor could learn, and computing them anyway is cheaper than
/// the mispredictions.
#[inline(always)]
fn pair<P: PairForce, const STRESS: bool>(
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

/// [`serial`] without pair sums, for a cheap potential: per chunk of rows,
/// the pair forces first (vectorised, [`pair_forces_of`]) into `pf`, then
/// the rows in order summing them and scattering −f, exactly as `serial`
/// adds them: the same bits. (`block_forces` over all rows as block 0
/// gives the same bits too, but executed 7 % more instructions in a
/// 1-thread run, callgrind at N = 1024.)
fn serial_lanes<P: PairForce>(
    pot: P,
    inp: &Inputs<'_>,
    list: &VerletList,
    force: &mut Vec<[f64; 2]>,
    pf: &mut Vec<[f64; 2]>,
    mut done: impl FnMut(usize, [f64; 2]),
) {
    let n = inp.xv.len();
    force.clear();
    force.resize(n, [0.0; 2]);
    for lo in (0..n).step_by(CHUNK) {
        let hi = (lo + CHUNK).min(n);
        let base = list.start[lo] as usize;
        let end = list.start[hi] as usize;
        pf.resize(end - base, [0.0; 2]);
        pair_forces_of(pot, inp, list.rows_of(base..end), &list.j[base..end], pf);
        for i in lo..hi {
            let mut acc = force[i];
            let s = list.start[i] as usize - base;
            for (f, &j) in pf[s..].iter().zip(list.of(i)) {
                acc[0] += f[0];
                acc[1] += f[1];
                debug_assert!(j as usize > i && (j as usize) < n);
                // SAFETY: list entries are < N (see `pair`) and `force` has N.
                let fj = unsafe { force.get_unchecked_mut(j as usize) };
                fj[0] -= f[0];
                fj[1] -= f[1];
            }
            done(i, acc);
        }
    }
}

/// One thread: rows in order, −f scattered to the partner, and `done(i, F_i)`
/// called as soon as particle i's sum is complete (all its pairs with k < i
/// came in earlier rows). `force` is scratch of N entries.
fn serial<P: PairForce, const STRESS: bool>(
    pot: P,
    inp: &Inputs<'_>,
    list: &VerletList,
    force: &mut Vec<[f64; 2]>,
    mut done: impl FnMut(usize, [f64; 2]),
) -> PairSums {
    let n = inp.xv.len();
    force.clear();
    force.resize(n, [0.0; 2]);
    let mut total = PairSums::default();
    for lo in (0..n).step_by(CHUNK) {
        let mut sums = PairSums::default();
        for i in lo..(lo + CHUNK).min(n) {
            let (pi, di) = (inp.xv[i], inp.d[i]);
            let mut acc = force[i];
            for &j in list.of(i) {
                let j = j as usize;
                let f = pair::<P, STRESS>(pot, inp, pi, di, j, &mut sums);
                acc[0] += f[0];
                acc[1] += f[1];
                debug_assert!(j > i && j < n);
                // SAFETY: list entries are < N (see `pair`) and `force` has N.
                let fj = unsafe { force.get_unchecked_mut(j) };
                fj[0] -= f[0];
                fj[1] -= f[1];
            }
            done(i, acc);
        }
        total.add(&sums);
    }
    total.doubled()
}

/// Several threads, a sampled step: the pair sums alone (no force is
/// stored), per fixed chunk of rows with `serial`'s operations, the chunks'
/// sums added in order, so they have `serial`'s bits; the forces then come
/// from [`blocked`]. (A per-pair force buffer gathered through a reverse
/// index did both in one pass but held 16 bytes a list entry and the index
/// 4 more, ≈ 53 bytes a particle at φ ≈ 0.84.)
fn pair_sums<P: PairForce>(pot: P, inp: &Inputs<'_>, list: &VerletList) -> PairSums {
    let n = inp.xv.len();
    let partial: Vec<PairSums> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut sums = PairSums::default();
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                let (pi, di) = (inp.xv[i], inp.d[i]);
                for &j in list.of(i) {
                    pair::<P, true>(pot, inp, pi, di, j as usize, &mut sums);
                }
            }
            sums
        })
        .collect();
    crate::profile::serial(|| {
        let mut total = PairSums::default();
        for p in &partial {
            total.add(p);
        }
        total.doubled()
    })
}

/// Work buffers of [`evaluate`], kept between calls.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    /// Per-particle sums of the one-thread walk.
    pub(crate) local: Vec<[f64; 2]>,
    /// Per-pair forces (several threads, sampled steps; one chunk's in the
    /// vectorised one-thread walk).
    pub(crate) pf: Vec<[f64; 2]>,
    /// Forces of the cross pairs (several threads), one slot per
    /// `VerletList::cross_len`, each written by its row's block.
    pub(crate) xf: Vec<[f64; 2]>,
}

impl Scratch {
    /// The cross buffer sized for `list` (exactly: `Vec::resize` would
    /// double it on the first list a little longer than the last).
    pub(crate) fn cross_for(&mut self, list: &VerletList) -> &mut Vec<[f64; 2]> {
        let len = list.cross_len();
        crate::neighbours::fit_len(&mut self.xf, len);
        &mut self.xf
    }
}

/// Several threads, no pair sums: each block of rows computes its own
/// forces and kicks its particles ([`block_forces`]), one
/// parallel loop.
fn blocked<P: PairForce>(
    pot: P,
    inp: &Inputs<'_>,
    list: &VerletList,
    scratch: &mut Scratch,
    vel: &mut [[f64; 2]],
    acc: &mut [[f64; 2]],
    finish: impl Fn(usize, [f64; 2], &mut [f64; 2], &mut [f64; 2]) + Sync,
) {
    let n = inp.xv.len();
    let b = block_len(n);
    let xf = crate::team::Shared::new(scratch.cross_for(list));
    vel.par_chunks_mut(b)
        .zip(acc.par_chunks_mut(b))
        .enumerate()
        .for_each(|(c, (vc, ac))| {
            // SAFETY: block c's cross slots are its own (disjoint ranges);
            // the buffer outlives the loop.
            let out = unsafe { xf.part(list.out_range(c)) };
            block_forces(
                pot,
                inp,
                list,
                c * b,
                c,
                out,
                Incoming::Compute,
                vc,
                ac,
                &finish,
            );
        });
}

/// Where a block of [`block_forces`] gets the forces of its incoming cross
/// pairs (rows in earlier blocks, partners in this one).
pub(crate) enum Incoming {
    /// Computes them (into the thread's own buffer): ≈
    /// [`VerletList::cross_fraction`] of the pairs computed a second time,
    /// with the same bits.
    Compute,
    /// Reads them from the cross buffer (one slot per cross pair), where
    /// the blocks they come from (`VerletList::sources_of`) have all left
    /// them: the thread team's case when the block before was done first,
    /// usually by the same member (its home segment is contiguous).
    ///
    /// The caller guarantees that the source blocks' slots are complete
    /// and that nothing writes them while this block reads.
    Ready(crate::team::Shared<[f64; 2]>),
}

/// A thread's work buffers for [`block_forces`], reused block after block.
struct BlockBufs {
    /// One chunk of rows' entry forces: a block reuses the same ~20 kB,
    /// which stay in the first-level cache, instead of writing a
    /// list-sized buffer (42 bytes a particle a step more memory traffic,
    /// which at N = 262144 two threads share).
    pf: Vec<[f64; 2]>,
    /// The block's partial sums, its rows only (every sum a block makes is
    /// for one of its own particles): 16 bytes a row (16 kB at N = 65536)
    /// that stay in cache from block to block. The block's part of an
    /// N-sized buffer would be memory last touched a step ago, 16 bytes a
    /// particle a step cleared and written back.
    sums: Vec<[f64; 2]>,
    /// The forces of the block's incoming cross pairs where it computes
    /// them ([`Incoming::Compute`]): read back at once, by this thread only.
    inc: Vec<[f64; 2]>,
}

thread_local! {
    static BLOCK_BUFS: std::cell::RefCell<BlockBufs> = const {
        std::cell::RefCell::new(BlockBufs { pf: Vec::new(), sums: Vec::new(), inc: Vec::new() })
    };
}

/// Block `c`'s forces and kick, particles `lo..lo + vc.len()`; the forces
/// of its outgoing cross pairs (partners in later blocks) into `out`, its
/// slots of the cross buffer (`VerletList::out_range`). A block needs
/// nothing from the others but their positions (and, with
/// [`Incoming::Ready`], forces already computed), so a thread team's step
/// is one phase. The sums are in the one-thread order, for each particle
/// 0 − (incoming pairs, list order) − (its own block's, list order) + (its
/// row), so the bits are the one-thread walk's whatever the team. The
/// entries' forces are computed ([`pair_forces_of`]) and summed [`CHUNK`]
/// rows at a time, while they are in the first-level cache. Writes only
/// its own rows (`vc`, `ac`: rows `lo..lo + vc.len()`) and buffers.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn block_forces<P: PairForce>(
    pot: P,
    inp: &Inputs<'_>,
    list: &VerletList,
    lo: usize,
    c: usize,
    out: &mut [[f64; 2]],
    incoming: Incoming,
    vc: &mut [[f64; 2]],
    ac: &mut [[f64; 2]],
    finish: &impl Fn(usize, [f64; 2], &mut [f64; 2], &mut [f64; 2]),
) {
    BLOCK_BUFS.with_borrow_mut(|bufs| {
        let BlockBufs { pf, sums: loc, inc } = bufs;
        loc.clear();
        loc.resize(vc.len(), [0.0; 2]);
        let hi = lo + loc.len();
        let (ii, ij) = list.incoming_pairs(c);
        let mut sub = |f: [f64; 2], j: u32| {
            let l = &mut loc[j as usize - lo];
            l[0] -= f[0];
            l[1] -= f[1];
        };
        match incoming {
            Incoming::Compute => {
                inc.resize(ii.len(), [0.0; 2]);
                pair_forces_of(pot, inp, ii, ij, inc);
                for (&f, &j) in inc.iter().zip(ij) {
                    sub(f, j);
                }
            }
            Incoming::Ready(xf) => {
                for (&j, &slot) in ij.iter().zip(list.inc_slots(c)) {
                    // SAFETY: `slot` belongs to a source block, complete and not
                    // written meanwhile (the caller's promise for `Ready`).
                    sub(unsafe { xf.get(slot as usize) }, j);
                }
            }
        }
        let mut next = 0;
        for rows in (lo..hi).step_by(CHUNK) {
            let rows = rows..(rows + CHUNK).min(hi);
            let e = list.start[rows.start] as usize..list.start[rows.end] as usize;
            pf.resize(e.len(), [0.0; 2]);
            pair_forces_of(pot, inp, list.rows_of(e.clone()), &list.j[e.clone()], pf);
            for i in rows {
                let mut a = loc[i - lo];
                let s = list.start[i] as usize - e.start;
                for (&f, &j) in pf[s..].iter().zip(list.of(i)) {
                    a[0] += f[0];
                    a[1] += f[1];
                    let j = j as usize;
                    debug_assert!(j > i && i >= lo);
                    if j < hi {
                        // SAFETY: lo <= i < j < hi = lo + loc.len().
                        let fj = unsafe { loc.get_unchecked_mut(j - lo) };
                        fj[0] -= f[0];
                        fj[1] -= f[1];
                    } else {
                        // A partner in a later block: that block subtracts
                        // it (as an incoming pair), from this slot or by
                        // computing it again.
                        out[next] = f;
                        next += 1;
                    }
                }
                finish(i, a, &mut vc[i - lo], &mut ac[i - lo]);
            }
        }
        debug_assert_eq!(next, out.len());
    });
}

/// a = F/m for particle i and, with `KICK`, the step's velocity update.
/// The mass is d² (unit density); 1/d² is formed here, from the diameter
/// the pair pass has just read, rather than streamed from an array of its
/// own (8 bytes a particle less to hold and to read each step).
pub(crate) fn finisher<'a, I: Integrator + 'a, const KICK: bool>(
    integ: I,
    d: &'a [f64],
    dt: f64,
) -> impl Fn(usize, [f64; 2], &mut [f64; 2], &mut [f64; 2]) + Sync + 'a {
    move |i: usize, f: [f64; 2], v: &mut [f64; 2], a: &mut [f64; 2]| {
        let im = inverse_mass(d[i]);
        let a_new = [f[0] * im, f[1] * im];
        if KICK {
            *v = integ.kick(*v, *a, a_new, dt);
        }
        *a = a_new;
    }
}

/// New accelerations from the neighbour list. With `KICK`, also completes the
/// step: v ← kick(v, a_old, a_new); without, only sets a (the initial force).
/// `scratch` holds the per-particle (one thread) or cross-pair (several)
/// partial forces between calls.
#[allow(clippy::too_many_arguments)]
pub(crate) fn evaluate<P: PairForce, I: Integrator, const KICK: bool, const STRESS: bool>(
    pot: P,
    integ: I,
    inp: Inputs<'_>,
    list: &VerletList,
    vel: &mut [[f64; 2]],
    acc: &mut [[f64; 2]],
    scratch: &mut Scratch,
    dt: f64,
) -> PairSums {
    let finish = finisher::<I, KICK>(integ, inp.d, dt);
    if rayon::current_num_threads() == 1 {
        if P::CHEAP && !STRESS {
            serial_lanes(
                pot,
                &inp,
                list,
                &mut scratch.local,
                &mut scratch.pf,
                |i, f| {
                    finish(i, f, &mut vel[i], &mut acc[i]);
                },
            );
            return PairSums::default();
        }
        return serial::<P, STRESS>(pot, &inp, list, &mut scratch.local, |i, f| {
            finish(i, f, &mut vel[i], &mut acc[i]);
        });
    }
    let sums = if STRESS {
        pair_sums(pot, &inp, list)
    } else {
        PairSums::default()
    };
    blocked(pot, &inp, list, scratch, vel, acc, finish);
    sums
}

/// Forces (not accelerations) and pair sums from the list or, with `brute`,
/// from all N² pairs: the reference the list is checked against.
pub(crate) fn diagnose<P: PairForce>(
    pot: P,
    inp: Inputs<'_>,
    list: &VerletList,
    brute: bool,
) -> (Vec<[f64; 2]>, PairSums) {
    let n = inp.xv.len();
    let mut f = vec![[0.0; 2]; n];
    if brute {
        let mut sums = PairSums::default();
        for (i, fi) in f.iter_mut().enumerate() {
            let (pi, di) = (inp.xv[i], inp.d[i]);
            for j in (0..n).filter(|&j| j != i) {
                let fij = pair::<P, true>(pot, &inp, pi, di, j, &mut sums);
                fi[0] += fij[0];
                fi[1] += fij[1];
            }
        }
        return (f, sums);
    }
    let sums = serial::<P, true>(pot, &inp, list, &mut Vec::new(), |i, fi| f[i] = fi);
    (f, sums)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrator::HeunVerlet;
    use crate::neighbours::{CellGrid, build};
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

    /// One step's kick from a dense random packing, evaluated on pools of 1,
    /// 2, 3, 8 and 64 threads (16 blocks at N = 4096), with and without pair
    /// sums: the one-thread walk (vectorised without pair sums, pair by pair
    /// with them), the blocked path and the pair-buffer path give the same
    /// bits.
    #[test]
    fn all_paths_give_identical_bits() {
        let n = 4096;
        let l = (n as f64 * std::f64::consts::PI * 0.74 / (2.0 * 0.84)).sqrt();
        let bx = LeesEdwards::new(l, 0.31, 1e-3);
        let mut next = crate::neighbours::tests::uniforms(99);
        let xv: Vec<[f64; 4]> = (0..n)
            .map(|_| [l * next(), l * next(), next() - 0.5, next() - 0.5])
            .collect();
        let d: Vec<f64> = (0..n).map(|i| if i < n / 2 { 1.0 } else { 1.4 }).collect();
        let mut list = VerletList::default();
        let mut grid = CellGrid::new(l, 1.6);
        build(&mut list, &mut grid, &xv, &d, &bx, 0.2);
        assert!(list.j.len() > n, "too few pairs: {}", list.j.len());
        let inp = Inputs {
            xv: &xv,
            d: &d,
            bx,
            kd: 1.0,
        };
        let run = |threads: usize, stress: bool| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            pool.install(|| {
                let mut vel: Vec<[f64; 2]> = xv.iter().map(|p| [p[2], p[3]]).collect();
                let mut acc = vec![[0.25, -0.5]; n];
                let mut sc = Scratch::default();
                let f = if stress {
                    evaluate::<_, _, true, true>
                } else {
                    evaluate::<_, _, true, false>
                };
                let sums = f(
                    Harmonic, HeunVerlet, inp, &list, &mut vel, &mut acc, &mut sc, 0.1,
                );
                let bits: Vec<u64> = vel
                    .iter()
                    .chain(&acc)
                    .flat_map(|v| [v[0].to_bits(), v[1].to_bits()])
                    .collect();
                (bits, sums)
            })
        };
        let one = run(1, false);
        assert!(one.0.iter().any(|&b| f64::from_bits(b).abs() > 1e-3));
        assert!(run(2, false).0 == one.0, "blocked path differs");
        for t in [3, 8, 64] {
            assert!(
                run(t, false).0 == one.0,
                "blocked path, {t} threads, differs"
            );
        }
        let one_s = run(1, true);
        assert!(one_s.0 == one.0, "pair sums changed the forces");
        let two_s = run(2, true);
        assert!(two_s.0 == one.0, "pair-buffer path differs");
        assert_eq!(two_s.1, one_s.1);
        assert!(one_s.1.contacts > 0);
    }
}
