//! Cell list and Verlet (neighbour) list under Lees–Edwards boundaries.
//!
//! The Verlet list is a *half* list: every pair (i, j) appears once, in the
//! row of i < j, so each pair force is computed once. The pairs whose
//! partner lies in a later block of rows (see [`block_len`]) are indexed
//! under that block too, so that each block can form its particles' sums in
//! the one-thread order on its own, which is what makes the forces
//! bit-identical for any thread count.
//!
//! # When to rebuild (proof sketch)
//!
//! Let t₀ be the last build, Δγ = γ̇(t − t₀), and write each particle's motion
//! relative to the affine flow, r_i(t) = r_i(t₀) + Δγ·(y_i(t₀) − L/2)·x̂ + Δu_i
//! (unwrapped coordinates). Then for any pair
//! r_ij(t) − r_ij(t₀) = Δγ·y_ij(t₀)·x̂ + Δu_i − Δu_j.
//! A pair across the y boundary is the same statement for the image of j: the
//! image sits at r_j + (δ, L), and since δ grows by Δγ·L the image follows the
//! affine flow at its own height y_j + L, so its affine-relative slip is the
//! offset change weighted by |y_ij|/L, not the full γ̇L(t − t₀).
//! A pair reaches contact only if |r_ij(t)| ≤ d_max, hence |y_ij(t)| ≤ d_max
//! and (the affine part has no y component) |y_ij(t₀)| ≤ d_max + 2·max|Δu|.
//! So its separation changed by at most 2·max|Δu| + Δγ·(d_max + 2·max|Δu|).
//! A pair left out of the list was farther than d_ij + skin at t₀; it cannot
//! be in contact while
//!     2·max|Δu| + Δγ·(d_max + 2·max|Δu|) < skin,
//! and the engine rebuilds as soon as this fails. With this bound a shear rate
//! only costs a rebuild per Δγ ≈ skin/d_max, where the plain "offset moved by
//! the skin" rule would rebuild every skin/(γ̇LΔt) steps (≈ 50 at N = 262144).

use rayon::prelude::*;

use crate::lees_edwards::LeesEdwards;

mod buffers;
mod cells;
mod list;
#[cfg(test)]
pub(crate) mod tests;

use buffers::concat;
pub(crate) use buffers::fit_len;
pub use cells::CellGrid;
pub use list::VerletList;

/// Particles per parallel work item. Fixed, so that the work split (and any
/// per-chunk partial sum) does not depend on the number of threads.
pub const CHUNK: usize = 512;

/// Rows per block, per √N (see [`block_len`]).
const BLOCK_ROWS_PER_SQRT_N: f64 = 4.0;

/// Rows per block of the multi-thread force evaluation and of the thread
/// team: a function of N alone, so neither the bits nor the work split can
/// depend on the thread count. 4·√N rows, a multiple of 64 (at least 64).
/// In spatial order a block is then about 4·√N / (N/L) ≈ 4.7 d_s high at
/// φ ≈ 0.84 whatever N, so the share of list pairs that cross a block
/// boundary (computed by both blocks where the later one does not find the
/// earlier one done, `forces::block_forces`) is about the
/// same at every N: ≈ 17 % measured by [`VerletList::cross_fraction`]
/// (printed by `jamming bench`). The number of blocks grows as √N/4: 16 at
/// N = 4096, 64 at 65536, 128 at 262144: enough for 64+ threads at the
/// largest N, and a member descheduled while holding one block delays its
/// phase by a small part of a step. Blocks twice as tall halve the
/// duplicated pairs but leave a 2-thread team idle at a phase's end for
/// longer (measured at N = 4096: 6 % idle with 8 blocks against 2–3 % with
/// 16; 15 % with 4), and would leave 64 threads at N = 262144 one block
/// each.
#[must_use]
pub fn block_len(n: usize) -> usize {
    let target = (BLOCK_ROWS_PER_SQRT_N * (n as f64).sqrt()).ceil() as usize;
    target.next_multiple_of(64).max(64)
}

/// Number of blocks of [`block_len`] rows at N (at least 1).
#[must_use]
pub fn blocks(n: usize) -> usize {
    n.div_ceil(block_len(n)).max(1)
}

/// Builds the half list of pairs closer than d_ij + `skin` (minimum image).
/// One pass: each fixed chunk of particles collects its rows into its own
/// buffer (and its rows' ends, counted from the chunk's first entry, into
/// `list.start`), and the buffers are concatenated in chunk order (the
/// list's content is independent of the thread count). The chunks'
/// buffers live only for the build: kept between builds they were ~20
/// bytes a particle (grown by doubling) resident for nothing.
pub fn build(
    list: &mut VerletList,
    grid: &mut Option<CellGrid>,
    xv: &[[f64; 4]],
    d: &[f64],
    bx: &LeesEdwards,
    skin: f64,
) {
    let n = xv.len();
    let d_max = d.par_iter().copied().reduce(|| 0.0, f64::max);
    let range = d_max + skin;
    if let Some(g) = grid.as_mut() {
        g.bin(xv);
    }
    let grid = grid.as_ref();
    // Room for the last list's entries per row and a quarter more, so
    // that a chunk's buffer rarely grows (by doubling) during the build.
    let per_row = list.j.len() as f64 / n.max(1) as f64;
    let room = |rows: usize| (1.25 * per_row * rows as f64) as usize + 16;
    list.start.clear();
    list.start.resize(n + 1, 0);
    let parts: Vec<Vec<u32>> = list.start[1..]
        .par_chunks_mut(CHUNK)
        .enumerate()
        .map(|(c, ends)| {
            let lo = c * CHUNK;
            let mut js = Vec::with_capacity(room(ends.len()));
            for (i, end) in (lo..).zip(ends.iter_mut()) {
                let (xi, yi, di) = (xv[i][0], xv[i][1], d[i]);
                let mut test = |j: u32| {
                    let ju = j as usize;
                    if ju <= i {
                        return;
                    }
                    let (dx, dy, _) = bx.image(xi - xv[ju][0], yi - xv[ju][1], 0.0);
                    let r = 0.5 * (di + d[ju]) + skin;
                    if dx * dx + dy * dy < r * r {
                        js.push(j);
                    }
                };
                match grid {
                    Some(g) => g.for_candidates(xi, yi, range, bx.offset, &mut test),
                    None => (0..n as u32).for_each(&mut test),
                }
                *end = js.len() as u32;
            }
            js
        })
        .collect();
    let mut offsets = Vec::new();
    concat(parts.iter().map(|p| &p[..]), &mut list.j, &mut offsets);
    drop(parts);
    list.start[1..]
        .par_chunks_mut(CHUNK)
        .zip(offsets.par_iter())
        .for_each(|(ends, &base)| {
            for e in ends {
                *e += base;
            }
        });
    list.index();
}
