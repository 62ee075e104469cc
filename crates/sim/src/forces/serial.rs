//! The one-thread walk: rows in order, each pair's force added to its row
//! and subtracted from its partner, each particle finished as soon as its
//! sum is complete.

use super::{Inputs, PairSums, pair, pair_forces_of};
use crate::neighbours::{CHUNK, VerletList};
use crate::potential::PairForce;

/// Makes `force` N zeros. It is between walks (each walk resets every
/// particle's slot as it reads its sum), so only its first use writes
/// them: clearing the whole array every step was one more pass over 16
/// bytes a particle, beyond the caches at large N.
fn zeros(force: &mut Vec<[f64; 2]>, n: usize) {
    if force.len() != n {
        force.clear();
        force.resize(n, [0.0; 2]);
    }
    debug_assert!(
        force
            .iter()
            .all(|f| f[0].to_bits() == 0 && f[1].to_bits() == 0)
    );
}

/// [`serial`] without pair sums, for a cheap potential: per chunk of rows,
/// the pair forces first (vectorised, [`pair_forces_of`]) into `pf`, then
/// the rows in order summing them and scattering −f, exactly as `serial`
/// adds them: the same bits. (`block_forces` over all rows as block 0
/// gives the same bits too, but executed 7 % more instructions in a
/// 1-thread run, callgrind at N = 1024.)
pub(super) fn serial_lanes<P: PairForce>(
    pot: P,
    inp: &Inputs<'_>,
    list: &VerletList,
    force: &mut Vec<[f64; 2]>,
    pf: &mut Vec<[f64; 2]>,
    mut done: impl FnMut(usize, [f64; 2]),
) {
    let n = inp.xv.len();
    zeros(force, n);
    for lo in (0..n).step_by(CHUNK) {
        let hi = (lo + CHUNK).min(n);
        let base = list.start[lo] as usize;
        let end = list.start[hi] as usize;
        pf.resize(end - base, [0.0; 2]);
        pair_forces_of(pot, inp, list.rows_of(base..end), &list.j[base..end], pf);
        for i in lo..hi {
            // Read and reset: `force` is all zeros again after the walk.
            let mut acc = std::mem::take(&mut force[i]);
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
/// came in earlier rows). `force` is scratch of N entries, zeros between
/// walks.
pub(super) fn serial<P: PairForce, const STRESS: bool>(
    pot: P,
    inp: &Inputs<'_>,
    list: &VerletList,
    force: &mut Vec<[f64; 2]>,
    mut done: impl FnMut(usize, [f64; 2]),
) -> PairSums {
    let n = inp.xv.len();
    zeros(force, n);
    let mut total = PairSums::default();
    for lo in (0..n).step_by(CHUNK) {
        let mut sums = PairSums::default();
        for i in lo..(lo + CHUNK).min(n) {
            let (pi, di) = (inp.xv[i], inp.d[i]);
            // Read and reset: `force` is all zeros again after the walk.
            let mut acc = std::mem::take(&mut force[i]);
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
