//! Contact forces from the half neighbour list, each pair computed once.
//!
//! Determinism without atomics: the force on particle i is the fixed sequence
//! 0 − f_{p₁} − f_{p₂} − … + f_{q₁} + f_{q₂} + …, where p₁ < p₂ < … are the
//! pairs (k, i) with k < i (in list order) and q₁, q₂, … the pairs of i's own
//! row. One thread gets exactly that sequence by walking the rows in order
//! and scattering −f to the partner j > i (whose sum is not finished yet);
//! several threads compute every pair force into a per-pair buffer, in fixed
//! chunks, and then gather each particle's sum in the same order through the
//! reverse index of the list. Both paths run the same pair function, so the
//! forces are bit-identical for any thread count. Global sums (stress,
//! energy, contacts) are formed per fixed chunk of rows ([`CHUNK`]) and the
//! chunks are added in index order, on both paths.
//!
//! For the pair (i, j) with minimum-image separation r_ij (Lees–Edwards offset
//! of the *same* step as the positions), on overlap r < d_ij:
//! f_el = (k_e/d_ij)(1 − r/d_ij)^(α−1) r̂, f_dis = −k_d[(ṽ_i − ṽ_j)·r̂]r̂.
//! The stresses of a sampled step come out of the very same loop, so they
//! cannot use a different offset than the forces.

use rayon::prelude::*;

use crate::integrator::Integrator;
use crate::lees_edwards::LeesEdwards;
use crate::neighbours::{CHUNK, VerletList, block_len, blocks};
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

/// Read-only inputs of a force evaluation.
#[derive(Clone, Copy)]
pub(crate) struct Inputs<'a> {
    /// x, y, ṽ_x, ṽ_y per particle.
    pub xv: &'a [[f64; 4]],
    pub d: &'a [f64],
    pub inv_m: &'a [f64],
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

/// Several threads, phase 1: every pair force into `pf` (one entry per list
/// entry), per fixed chunk of rows; returns the per-chunk pair sums in order.
fn pair_forces<P: PairForce, const STRESS: bool>(
    pot: P,
    inp: &Inputs<'_>,
    list: &VerletList,
    pf: &mut Vec<[f64; 2]>,
) -> PairSums {
    let n = inp.xv.len();
    // Every entry is overwritten below: resize without clearing, so a step
    // does not pay a memset of the buffer.
    pf.resize(list.j.len(), [0.0; 2]);
    let mut slices = Vec::with_capacity(n.div_ceil(CHUNK));
    let mut rest = pf.as_mut_slice();
    for lo in (0..n).step_by(CHUNK) {
        let hi = (lo + CHUNK).min(n);
        let len = (list.start[hi] - list.start[lo]) as usize;
        let (a, b) = rest.split_at_mut(len);
        slices.push((lo, a));
        rest = b;
    }
    let partial: Vec<PairSums> = slices
        .into_par_iter()
        .map(|(lo, out)| {
            let mut sums = PairSums::default();
            let base = list.start[lo] as usize;
            for i in lo..(lo + CHUNK).min(n) {
                let (pi, di) = (inp.xv[i], inp.d[i]);
                let s = list.start[i] as usize - base;
                for (k, &j) in list.of(i).iter().enumerate() {
                    out[s + k] = pair::<P, STRESS>(pot, inp, pi, di, j as usize, &mut sums);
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
    /// Per-particle sums (one thread, and the blocks of several).
    pub(crate) local: Vec<[f64; 2]>,
    /// Per-pair forces (several threads, sampled steps).
    pf: Vec<[f64; 2]>,
    /// Forces of the pairs across blocks (several threads, the other
    /// steps), one slot per `VerletList::out_of` entry.
    pub(crate) xf: Vec<[f64; 2]>,
}

/// Several threads, no pair sums: the forces of the pairs across blocks
/// into the cross buffer, then each block of rows runs the one-thread walk
/// on its own particles (see [`block`]); two parallel loops, no pair
/// computed twice.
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
    let (b, nb) = (block_len(n), blocks(n));
    scratch.xf.resize(list.cross_len(), [0.0; 2]);
    let mut parts = Vec::with_capacity(nb);
    let mut rest = scratch.xf.as_mut_slice();
    for a in 0..nb {
        let (x, r) = rest.split_at_mut(list.out_range(a).len());
        parts.push((a, x));
        rest = r;
    }
    parts
        .into_par_iter()
        .for_each(|(a, x)| cross_forces(pot, inp, list, a, x));
    let xf = &scratch.xf[..];
    let local = &mut scratch.local;
    local.resize(n, [0.0; 2]);
    local
        .par_chunks_mut(b)
        .zip(vel.par_chunks_mut(b).zip(acc.par_chunks_mut(b)))
        .enumerate()
        .for_each(|(c, (loc, (vc, ac)))| {
            block(pot, inp, list, xf, c * b, c, loc, vc, ac, &finish);
        });
}

/// The forces of block `a`'s outgoing cross pairs into `x` (its part of the
/// cross buffer), each from the same inputs as in the one-thread walk.
#[inline(always)]
pub(crate) fn cross_forces<P: PairForce>(
    pot: P,
    inp: &Inputs<'_>,
    list: &VerletList,
    a: usize,
    x: &mut [[f64; 2]],
) {
    let mut none = PairSums::default();
    for (f, &[i, j]) in x.iter_mut().zip(list.out_of(a)) {
        let i = i as usize;
        *f = pair::<P, false>(pot, inp, inp.xv[i], inp.d[i], j as usize, &mut none);
    }
}

/// Block `c` of [`blocked`], particles `lo..lo + loc.len()`: `loc` is its
/// scratch, `vc`, `ac` its velocities and accelerations, `xf` the whole
/// cross buffer (complete). Reads the positions of every block, writes only
/// its own particles. Every particle still sees the one-thread sequence
/// 0 − (pairs from earlier blocks, ascending) − (its own block's,
/// ascending) + (its row): the incoming cross pairs are subtracted first,
/// in list order, and a row takes its outgoing pairs' forces from the
/// buffer where it would have computed them, with the same bits.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn block<P: PairForce>(
    pot: P,
    inp: &Inputs<'_>,
    list: &VerletList,
    xf: &[[f64; 2]],
    lo: usize,
    c: usize,
    loc: &mut [[f64; 2]],
    vc: &mut [[f64; 2]],
    ac: &mut [[f64; 2]],
    finish: &impl Fn(usize, [f64; 2], &mut [f64; 2], &mut [f64; 2]),
) {
    let hi = lo + loc.len();
    let mut none = PairSums::default();
    loc.fill([0.0; 2]);
    for &[j, k] in list.inc_of(c) {
        let f = xf[k as usize];
        let l = &mut loc[j as usize - lo];
        l[0] -= f[0];
        l[1] -= f[1];
    }
    let mine = &xf[list.out_range(c)];
    let mut next = 0;
    for i in lo..hi {
        let (pi, di) = (inp.xv[i], inp.d[i]);
        let mut a = loc[i - lo];
        for &j in list.of(i) {
            let j = j as usize;
            if j < hi {
                let f = pair::<P, false>(pot, inp, pi, di, j, &mut none);
                a[0] += f[0];
                a[1] += f[1];
                debug_assert!(j > i && i >= lo);
                // SAFETY: lo <= i < j < hi = lo + loc.len().
                let fj = unsafe { loc.get_unchecked_mut(j - lo) };
                fj[0] -= f[0];
                fj[1] -= f[1];
            } else {
                let f = mine[next];
                next += 1;
                a[0] += f[0];
                a[1] += f[1];
            }
        }
        finish(i, a, &mut vc[i - lo], &mut ac[i - lo]);
    }
    debug_assert_eq!(next, mine.len());
}

/// a = F/m for particle i and, with `KICK`, the step's velocity update.
pub(crate) fn finisher<'a, I: Integrator + 'a, const KICK: bool>(
    integ: I,
    inv_m: &'a [f64],
    dt: f64,
) -> impl Fn(usize, [f64; 2], &mut [f64; 2], &mut [f64; 2]) + Sync + 'a {
    move |i: usize, f: [f64; 2], v: &mut [f64; 2], a: &mut [f64; 2]| {
        let im = inv_m[i];
        let a_new = [f[0] * im, f[1] * im];
        if KICK {
            *v = integ.kick(*v, *a, a_new, dt);
        }
        *a = a_new;
    }
}

/// Phase 2: particle i's sum from the pair buffer, in the serial order.
#[inline(always)]
fn gathered(list: &VerletList, pf: &[[f64; 2]], i: usize) -> [f64; 2] {
    let mut s = [0.0; 2];
    for &p in list.reverse_of(i) {
        let f = pf[p as usize];
        s[0] -= f[0];
        s[1] -= f[1];
    }
    let row = list.start[i] as usize..list.start[i + 1] as usize;
    for f in &pf[row] {
        s[0] += f[0];
        s[1] += f[1];
    }
    s
}

/// New accelerations from the neighbour list. With `KICK`, also completes the
/// step: v ← kick(v, a_old, a_new); without, only sets a (the initial force).
/// `scratch` holds the per-particle (one thread) or per-pair (several)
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
    let finish = finisher::<I, KICK>(integ, inp.inv_m, dt);
    if rayon::current_num_threads() == 1 {
        return serial::<P, STRESS>(pot, &inp, list, &mut scratch.local, |i, f| {
            finish(i, f, &mut vel[i], &mut acc[i]);
        });
    }
    if !STRESS {
        blocked(pot, &inp, list, scratch, vel, acc, finish);
        return PairSums::default();
    }
    let sums = pair_forces::<P, STRESS>(pot, &inp, list, &mut scratch.pf);
    let pf = &scratch.pf[..];
    vel.par_chunks_mut(CHUNK)
        .zip(acc.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(c, (vc, ac))| {
            for (k, (v, a)) in vc.iter_mut().zip(ac.iter_mut()).enumerate() {
                let i = c * CHUNK + k;
                finish(i, gathered(list, pf, i), v, a);
            }
        });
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
    use crate::potential::Harmonic;

    /// One step's kick from a dense random packing, evaluated on pools of 1,
    /// 2, 3, 8 and 64 threads (16 blocks at N = 4096), with and without pair sums: the one-thread walk, the
    /// blocked path and the pair-buffer path give the same bits.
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
        let inv_m: Vec<f64> = d.iter().map(|d| 1.0 / (d * d)).collect();
        let mut list = VerletList::default();
        let mut grid = CellGrid::new(l, 1.6);
        build(&mut list, &mut grid, &mut Vec::new(), &xv, &d, &bx, 0.2);
        assert!(list.j.len() > n, "too few pairs: {}", list.j.len());
        let inp = Inputs {
            xv: &xv,
            d: &d,
            inv_m: &inv_m,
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
