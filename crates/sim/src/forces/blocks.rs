//! Several threads: blocks of rows, each forming its own particles' sums
//! in the one-thread order (`block_forces`), and the pair sums of a
//! sampled step in a pass of their own.

use rayon::prelude::*;

use super::{Inputs, PairSums, Scratch, pair, pair_forces_of};
use crate::neighbours::{CHUNK, VerletList, block_len};
use crate::potential::PairForce;

/// Several threads, a sampled step: the pair sums alone (no force is
/// stored), per fixed chunk of rows with `serial`'s operations, the chunks'
/// sums added in order, so they have `serial`'s bits; the forces then come
/// from [`blocked`]. (A per-pair force buffer gathered through a reverse
/// index did both in one pass but held 16 bytes a list entry and the index
/// 4 more, ≈ 53 bytes a particle at φ ≈ 0.84.)
pub(super) fn pair_sums<P: PairForce>(pot: P, inp: &Inputs<'_>, list: &VerletList) -> PairSums {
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

/// Several threads, no pair sums: each block of rows computes its own
/// forces and kicks its particles ([`block_forces`]), one
/// parallel loop.
pub(super) fn blocked<P: PairForce>(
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
