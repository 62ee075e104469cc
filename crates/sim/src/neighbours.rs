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

/// Particles per parallel work item. Fixed, so that the work split (and any
/// per-chunk partial sum) does not depend on the number of threads.
pub const CHUNK: usize = 512;

/// The half neighbour list in compressed rows: the neighbours of particle i
/// are `j[start[i]..start[i + 1]]`, every one with `i < j < start.len() - 1`
/// (the engine relies on that for unchecked indexing and for the order of
/// its sums; `Simulation::resume` verifies it).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VerletList {
    pub start: Vec<u32>,
    pub j: Vec<u32>,
    /// The row of each entry (`row[p] = i` for p in `start[i]..start[i + 1]`),
    /// so that the vectorised pair pass (`forces`) can walk the entries of
    /// many short rows (≈ 2.6 entries each) as one flat sequence. Derived.
    /// (Made per chunk of rows instead, into a buffer in the first-level
    /// cache, it saved 10 bytes a particle but cost 7 % more instructions
    /// and 10–17 % of the one-thread rate.)
    row: Vec<u32>,
    /// Pairs across blocks (see [`block_len`]): the row's block writes
    /// their forces to the cross buffer, the partner's block reads them
    /// there or computes them itself. Outgoing: block a's rows i whose
    /// partner j lies in a later block, in list order, have the cross
    /// buffer's slots `out_start[a]..out_start[a + 1]`. Incoming: for
    /// block c, the positions `inc_start[c]..inc_start[c + 1]` of `inc_i`,
    /// `inc_j` and `inc_slot` are the (i, j, slot) of the pairs with j in c
    /// whose row i lies in an earlier block, by j and then by list
    /// position. Derived from the rows.
    out_start: Vec<u32>,
    inc_start: Vec<u32>,
    inc_i: Vec<u32>,
    inc_j: Vec<u32>,
    inc_slot: Vec<u32>,
    /// The blocks whose rows each block's incoming pairs come from
    /// (`src[src_start[c]..src_start[c + 1]]`, ascending): a block may read
    /// those pairs' forces from the cross buffer instead of computing them
    /// once these blocks are done (`forces::Incoming::Ready`).
    src_start: Vec<u32>,
    src: Vec<u32>,
}

/// One block's incoming cross pairs: their i, j and slots.
type BlockIndex = (Vec<u32>, Vec<u32>, Vec<u32>);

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

impl VerletList {
    /// A list from its rows (as stored in a checkpoint), the derived index
    /// added.
    #[must_use]
    pub fn from_rows(start: Vec<u32>, j: Vec<u32>) -> Self {
        let mut l = VerletList {
            start,
            j,
            ..VerletList::default()
        };
        l.index();
        l
    }

    /// Neighbours j > i of particle `i`.
    #[inline(always)]
    #[must_use]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.j[self.start[i] as usize..self.start[i + 1] as usize]
    }

    /// The rows of the entries `p` (see the field).
    #[inline(always)]
    #[must_use]
    pub fn rows_of(&self, p: std::ops::Range<usize>) -> &[u32] {
        &self.row[p]
    }

    /// Buffer slots of the outgoing cross pairs of block `a`.
    #[inline(always)]
    #[must_use]
    pub fn out_range(&self, a: usize) -> std::ops::Range<usize> {
        self.out_start[a] as usize..self.out_start[a + 1] as usize
    }

    /// Cross pairs in all (the size of the cross and incoming buffers).
    #[must_use]
    pub fn cross_len(&self) -> usize {
        self.out_start.last().map_or(0, |&k| k as usize)
    }

    /// The cross-buffer slots of block `c`'s incoming cross pairs, in
    /// [`Self::incoming_pairs`] order.
    #[inline(always)]
    #[must_use]
    pub fn inc_slots(&self, c: usize) -> &[u32] {
        &self.inc_slot[self.inc_range(c)]
    }

    /// Positions of block `c`'s incoming cross pairs among all blocks'
    /// (by block, then j, then list position).
    #[inline(always)]
    #[must_use]
    pub fn inc_range(&self, c: usize) -> std::ops::Range<usize> {
        self.inc_start[c] as usize..self.inc_start[c + 1] as usize
    }

    /// The incoming cross pairs of block `c` as (i, j), by j and then list
    /// position: the rows i (in earlier blocks) and the partners j (in c).
    #[inline(always)]
    #[must_use]
    pub fn incoming_pairs(&self, c: usize) -> (&[u32], &[u32]) {
        let r = self.inc_range(c);
        (&self.inc_i[r.clone()], &self.inc_j[r])
    }

    /// The blocks (ascending) whose rows hold block `c`'s incoming pairs.
    #[inline(always)]
    #[must_use]
    pub fn sources_of(&self, c: usize) -> &[u32] {
        &self.src[self.src_start[c] as usize..self.src_start[c + 1] as usize]
    }

    /// Heap bytes held, by part (capacities, not lengths).
    #[must_use]
    pub fn heap_bytes(&self) -> Vec<(&'static str, usize)> {
        fn b<T>(v: &Vec<T>) -> usize {
            v.capacity() * std::mem::size_of::<T>()
        }
        vec![
            ("list rows", b(&self.start) + b(&self.j)),
            ("list row of entry", b(&self.row)),
            (
                "list cross",
                b(&self.out_start)
                    + b(&self.inc_start)
                    + b(&self.inc_i)
                    + b(&self.inc_j)
                    + b(&self.inc_slot)
                    + b(&self.src_start)
                    + b(&self.src),
            ),
        ]
    }

    /// Share of the list's pairs that cross a block boundary (0 for an
    /// empty list).
    #[must_use]
    pub fn cross_fraction(&self) -> f64 {
        if self.j.is_empty() {
            0.0
        } else {
            self.cross_len() as f64 / self.j.len() as f64
        }
    }

    /// Builds the cross pairs' index, one block per work item: the result
    /// does not depend on the thread count (each block's part is its own,
    /// and the parts are joined in block order).
    fn index(&mut self) {
        let n = self.start.len().saturating_sub(1);
        let (b, nb) = (block_len(n), blocks(n));
        let (start, j) = (&self.start, &self.j);
        let rows = |a: usize| (a * b).min(n)..((a + 1) * b).min(n);
        // Per block: its rows' pairs (i, j) into later blocks, in list
        // order.
        let outs: Vec<Vec<[u32; 2]>> = (0..nb)
            .into_par_iter()
            .map(|a| {
                let hi = rows(a).end;
                let mut o = Vec::new();
                for i in rows(a) {
                    for &jj in &j[start[i] as usize..start[i + 1] as usize] {
                        if jj as usize >= hi {
                            o.push([i as u32, jj]);
                        }
                    }
                }
                o
            })
            .collect();
        // The blocks each block's pairs reach (a few: the spatial sort
        // keeps partners near), and from those the sources of each block.
        let reach: Vec<Vec<usize>> = outs
            .par_iter()
            .map(|o| {
                let mut t: Vec<usize> = o.iter().map(|e| e[1] as usize / b).collect();
                t.sort_unstable();
                t.dedup();
                t
            })
            .collect();
        let (sources, slot0) = crate::profile::serial(|| {
            let mut sources: Vec<Vec<u32>> = vec![Vec::new(); nb];
            for (a, t) in reach.iter().enumerate() {
                for &c in t {
                    sources[c].push(a as u32);
                }
            }
            let mut slot0 = Vec::with_capacity(nb + 1);
            slot0.push(0usize);
            for o in &outs {
                slot0.push(slot0[slot0.len() - 1] + o.len());
            }
            (sources, slot0)
        });
        // Per block c: its incoming pairs by j, then list position.
        let parts: Vec<BlockIndex> = (0..nb)
            .into_par_iter()
            .map(|c| {
                // (j, slot, i), gathered by source block and list position
                // ascending: a stable sort by j leaves the positions
                // ascending within each j.
                let mut inc: Vec<(u32, u32, u32)> = Vec::new();
                for &a in &sources[c] {
                    let a = a as usize;
                    for (k, e) in outs[a].iter().enumerate() {
                        if e[1] as usize / b == c {
                            inc.push((e[1], (slot0[a] + k) as u32, e[0]));
                        }
                    }
                }
                inc.sort_by_key(|e| e.0);
                let mut part = (
                    Vec::with_capacity(inc.len()),
                    Vec::with_capacity(inc.len()),
                    Vec::with_capacity(inc.len()),
                );
                for (jj, slot, i) in inc {
                    part.0.push(i);
                    part.1.push(jj);
                    part.2.push(slot);
                }
                part
            })
            .collect();
        self.out_start.clear();
        self.out_start.extend(slot0.iter().map(|&s| s as u32));
        concat(
            sources.iter().map(|v| &v[..]),
            &mut self.src,
            &mut self.src_start,
        );
        concat(
            parts.iter().map(|p| &p.0[..]),
            &mut self.inc_i,
            &mut self.inc_start,
        );
        // The same offsets again (one j and one slot per incoming pair).
        let mut again = Vec::new();
        concat(parts.iter().map(|p| &p.1[..]), &mut self.inc_j, &mut again);
        debug_assert_eq!(again, self.inc_start);
        concat(
            parts.iter().map(|p| &p.2[..]),
            &mut self.inc_slot,
            &mut again,
        );
        debug_assert_eq!(again, self.inc_start);
        drop((outs, parts));
        fit(&mut self.row, self.j.len());
        self.row.resize(self.j.len(), 0);
        let start = &self.start;
        let row = crate::team::Shared::new(&mut self.row);
        (0..n.div_ceil(CHUNK)).into_par_iter().for_each(|c| {
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                let r = start[i] as usize..start[i + 1] as usize;
                // SAFETY: the rows' entry ranges are disjoint and within
                // `row` (start is ascending and ends at j.len()).
                unsafe { row.part(r) }.fill(i as u32);
            }
        });
    }
}

/// Empties `v` and gives it room for `len` elements and at most an eighth
/// more: a rebuild's list is a little longer or shorter than the last one,
/// and `Vec`'s amortised growth would double the buffer on the first entry
/// beyond its capacity (the list's buffers are most of the engine's memory
/// after the particles' state: up to 30 bytes a particle more at N =
/// 262144). A new buffer is allocated only after the old one is freed.
fn fit<T>(v: &mut Vec<T>, len: usize) {
    v.clear();
    if v.capacity() < len || v.capacity() - len > len / 8 {
        *v = Vec::new();
        v.reserve_exact(len);
    }
}

/// `v` with `len` elements (their values unspecified: every caller
/// overwrites them) and, as [`fit`], room for at most an eighth more.
pub(crate) fn fit_len<T: Copy + Default>(v: &mut Vec<T>, len: usize) {
    if v.capacity() < len || v.capacity() - len > len / 8 {
        *v = Vec::new();
        v.reserve_exact(len);
    }
    v.resize(len, T::default());
}

/// Joins `parts` in order into `all` (in parallel: each part is copied
/// into its own place), with `start[k]` the offset of part k and a final
/// entry for the end.
fn concat<'a, T: Copy + Send + Sync + 'a>(
    parts: impl Iterator<Item = &'a [T]>,
    all: &mut Vec<T>,
    start: &mut Vec<u32>,
) {
    let t = std::time::Instant::now();
    let parts: Vec<&[T]> = parts.collect();
    start.clear();
    start.push(0);
    for p in &parts {
        start.push(start[start.len() - 1] + p.len() as u32);
    }
    let total = start[start.len() - 1] as usize;
    fit(all, total);
    let mut dst = Vec::with_capacity(parts.len());
    let mut rest = &mut all.spare_capacity_mut()[..total];
    for p in &parts {
        let (a, r) = rest.split_at_mut(p.len());
        dst.push(a);
        rest = r;
    }
    crate::profile::add_serial(t);
    dst.into_par_iter().zip(parts).for_each(|(d, p)| {
        for (d, &v) in d.iter_mut().zip(p) {
            d.write(v);
        }
    });
    // SAFETY: the capacity was reserved and all `total` elements were
    // initialised above (the parts tile 0..total).
    unsafe { all.set_len(total) };
}

/// A square grid of cells at least `range` wide; `None` from [`CellGrid::new`]
/// when fewer than three cells fit per side (then pairs are found by brute
/// force, which only happens for tiny systems).
#[derive(Debug, Clone)]
pub struct CellGrid {
    nc: usize,
    cell_size: f64,
    cell_start: Vec<u32>,
    members: Vec<u32>,
    /// Scratch of `bin` (empty between calls): each particle's cell, and
    /// the particles by row.
    cell: Vec<u32>,
    by_row: Vec<u32>,
}

impl CellGrid {
    /// A grid for a box of side `l` whose cells are at least `range` wide.
    #[must_use]
    pub fn new(l: f64, range: f64) -> Option<Self> {
        let nc = (l / range).floor();
        if nc.is_nan() || nc < 3.0 {
            return None;
        }
        let nc = nc as usize;
        Some(CellGrid {
            nc,
            cell_size: l / nc as f64,
            cell_start: vec![0; nc * nc + 1],
            members: Vec::new(),
            cell: Vec::new(),
            by_row: Vec::new(),
        })
    }

    #[inline(always)]
    fn coord(&self, v: f64) -> usize {
        ((v / self.cell_size) as usize).min(self.nc - 1)
    }

    /// Counting sort of the particles into cells (stable: within a cell,
    /// by particle index), in parallel: first by cell row over fixed
    /// chunks of particles (each chunk's share of a row goes to its own
    /// place, chunks in order), then each row by column. The chunks depend
    /// on N alone, and the result is the one serial counting sort's.
    pub fn bin(&mut self, xv: &[[f64; 4]]) {
        let nc = self.nc;
        let n = xv.len();
        // At most 64 chunks: the row histograms take 64·nc counters.
        let chunk = n.div_ceil(64).max(CHUNK);
        let (cell, members) = (&mut self.cell, &mut self.members);
        cell.resize(n, 0);
        let size = self.cell_size;
        let coord = |v: f64| ((v / size) as usize).min(nc - 1);
        cell.par_chunks_mut(CHUNK)
            .zip(xv.par_chunks(CHUNK))
            .for_each(|(c, p)| {
                for (c, p) in c.iter_mut().zip(p) {
                    *c = (coord(p[1]) * nc + coord(p[0])) as u32;
                }
            });
        let cell = &*cell;
        let hist: Vec<Vec<u32>> = cell
            .par_chunks(chunk)
            .map(|cs| {
                let mut h = vec![0u32; nc];
                for &c in cs {
                    h[c as usize / nc] += 1;
                }
                h
            })
            .collect();
        // Where chunk k's particles of row r go: rows in order, and within
        // a row the chunks in order.
        let (mut at, row_start) = crate::profile::serial(|| {
            let mut at = vec![vec![0u32; nc]; hist.len()];
            let mut row_start = vec![0u32; nc + 1];
            let mut total = 0u32;
            for r in 0..nc {
                row_start[r] = total;
                for (k, h) in hist.iter().enumerate() {
                    at[k][r] = total;
                    total += h[r];
                }
            }
            row_start[nc] = total;
            (at, row_start)
        });
        let by_row = &mut self.by_row;
        by_row.resize(n, 0);
        let out = crate::team::Shared::new(by_row);
        cell.par_chunks(chunk)
            .zip(at.par_iter_mut())
            .enumerate()
            .for_each(|(k, (cs, at))| {
                for (q, &c) in cs.iter().enumerate() {
                    let r = c as usize / nc;
                    // SAFETY: slot at[r] lies in chunk k's own range of row
                    // r, which no other chunk writes; `by_row` outlives
                    // this loop.
                    unsafe {
                        out.part(at[r] as usize..at[r] as usize + 1)[0] = (k * chunk + q) as u32
                    };
                    at[r] += 1;
                }
            });
        let by_row = &*by_row;
        self.cell_start.resize(nc * nc + 1, 0);
        members.resize(n, 0);
        let t = std::time::Instant::now();
        let mut dst = Vec::with_capacity(nc);
        let mut rest = members.as_mut_slice();
        for r in 0..nc {
            let (a, b) = rest.split_at_mut((row_start[r + 1] - row_start[r]) as usize);
            dst.push(a);
            rest = b;
        }
        crate::profile::add_serial(t);
        self.cell_start[..nc * nc]
            .par_chunks_mut(nc)
            .zip(dst)
            .enumerate()
            .for_each(|(r, (cs, m))| {
                let base = row_start[r];
                let src = &by_row[base as usize..row_start[r + 1] as usize];
                let mut count = vec![0u32; nc + 1];
                for &i in src {
                    count[cell[i as usize] as usize % nc + 1] += 1;
                }
                for x in 0..nc {
                    count[x + 1] += count[x];
                }
                for x in 0..nc {
                    cs[x] = base + count[x];
                }
                for &i in src {
                    let f = &mut count[cell[i as usize] as usize % nc];
                    m[*f as usize] = i;
                    *f += 1;
                }
            });
        self.cell_start[nc * nc] = n as u32;
        // The sort's scratch is not needed until the next binning: freed
        // now, it is not resident beside the list build's and the
        // permutation's buffers (8 bytes a particle).
        self.cell = Vec::new();
        self.by_row = Vec::new();
    }

    /// Heap bytes held.
    #[must_use]
    pub fn heap_bytes(&self) -> usize {
        4 * (self.cell_start.capacity()
            + self.members.capacity()
            + self.cell.capacity()
            + self.by_row.capacity())
    }

    /// Particle indices in cell order (row-major): the spatial sort order.
    #[must_use]
    pub fn order(&self) -> &[u32] {
        &self.members
    }

    /// Calls `visit(j)` for every particle j in the cells that can hold a
    /// partner of a particle at (x, y) within `range` (which must not exceed
    /// the cell size), including across the sheared boundary.
    #[inline]
    fn for_candidates(&self, x: f64, y: f64, range: f64, offset: f64, mut visit: impl FnMut(u32)) {
        let nc = self.nc as i64;
        let cy = self.coord(y) as i64;
        for dr in -1..=1 {
            let mut ry = cy + dr;
            // j's row seen through the boundary: its image is displaced by
            // (∓δ, ∓L), so search its row at x shifted by ±δ.
            let mut shift = 0.0;
            if ry < 0 {
                ry += nc;
                shift = offset;
            } else if ry >= nc {
                ry -= nc;
                shift = -offset;
            }
            let lo = floor_i64((x + shift - range) / self.cell_size);
            let hi = floor_i64((x + shift + range) / self.cell_size);
            for cx in lo..=hi {
                let c = (ry * nc + cx.rem_euclid(nc)) as usize;
                for &j in
                    &self.members[self.cell_start[c] as usize..self.cell_start[c + 1] as usize]
                {
                    visit(j);
                }
            }
        }
    }
}

/// ⌊v⌋ for |v| < 2⁶³, inline: `f64::floor` is a libm call on baseline
/// x86-64 (no SSE4.1 `roundsd`); perf put it at ~4 % of the run time at
/// N = 262144 early in a run, when the list is rebuilt every few steps.
#[inline(always)]
fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    t - i64::from((t as f64) > v)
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Uniforms in [0, 1) from a 64-bit LCG: a fixed, dependency-free
    /// stream for the random packings of the unit tests.
    pub(crate) fn uniforms(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The inline floor agrees with `f64::floor` on negatives, integers,
    /// values just off integers and zero of either sign.
    #[test]
    fn floor_i64_is_floor() {
        for v in [
            -3.5,
            -3.0,
            -2.999_999_999,
            -1e-300,
            -0.0,
            0.0,
            1e-300,
            0.5,
            2.0,
            2.000_000_001,
            7.999_999_999_999_999,
            -1e15 - 0.5,
        ] {
            assert_eq!(floor_i64(v), v.floor() as i64, "{v}");
        }
    }

    /// Every pair closer than d_ij + skin appears exactly once, in the row of
    /// the smaller index, and the row index names each entry's row.
    #[test]
    fn half_list_has_each_pair_once_and_row_index_matches() {
        let l = 12.0;
        let bx = LeesEdwards::new(l, 0.37, 1e-2);
        let mut next = crate::neighbours::tests::uniforms(12345);
        let n = 150;
        let xv: Vec<[f64; 4]> = (0..n).map(|_| [l * next(), l * next(), 0.0, 0.0]).collect();
        let d: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 1.0 } else { 1.4 }).collect();
        let skin = 0.2;
        let mut list = VerletList::default();
        let mut grid = CellGrid::new(l, 1.4 + skin);
        assert!(grid.is_some());
        build(&mut list, &mut grid, &xv, &d, &bx, skin);
        let mut want = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let (dx, dy, _) = bx.image(xv[i][0] - xv[j][0], xv[i][1] - xv[j][1], 0.0);
                let r = 0.5 * (d[i] + d[j]) + skin;
                if dx * dx + dy * dy < r * r {
                    want.push((i, j));
                }
            }
        }
        let mut got: Vec<(usize, usize)> = (0..n)
            .flat_map(|i| list.of(i).iter().map(move |&j| (i, j as usize)))
            .collect();
        got.sort_unstable();
        assert!(!want.is_empty());
        assert_eq!(got, want);
        for i in 0..n {
            let r = list.start[i] as usize..list.start[i + 1] as usize;
            assert!(list.rows_of(r).iter().all(|&k| k as usize == i), "row {i}");
        }
    }

    /// A random packing at φ ≈ 0.84 in a sheared box, N particles.
    fn packing(n: usize, seed: u64) -> (Vec<[f64; 4]>, Vec<f64>, LeesEdwards) {
        let l = (n as f64 * std::f64::consts::PI * 0.74 / (2.0 * 0.84)).sqrt();
        let mut next = uniforms(seed);
        let xv = (0..n).map(|_| [l * next(), l * next(), 0.0, 0.0]).collect();
        let d = (0..n).map(|i| if i < n / 2 { 1.0 } else { 1.4 }).collect();
        (xv, d, LeesEdwards::new(l, 0.21, 1e-3))
    }

    /// The work split is a function of N alone: the list (rows, row
    /// index, cross pairs) built on pools of 1, 2 and 7 threads is the same,
    /// and the blocks are fine enough for 64 threads at N = 262144.
    #[test]
    fn split_does_not_depend_on_the_thread_count() {
        let n = 3000;
        let (xv, d, bx) = packing(n, 7);
        let lists: Vec<VerletList> = [1, 2, 7]
            .iter()
            .map(|&t| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .expect("pool");
                pool.install(|| {
                    let mut list = VerletList::default();
                    let mut grid = CellGrid::new(bx.l, 1.6);
                    build(&mut list, &mut grid, &xv, &d, &bx, 0.2);
                    list
                })
            })
            .collect();
        assert!(lists[0].cross_len() > 0);
        assert!(lists[1] == lists[0] && lists[2] == lists[0]);
        assert!(blocks(262_144) >= 128, "{}", blocks(262_144));
        assert!(blocks(4096) >= 8, "{}", blocks(4096));
        for n in [1, 63, 64, 65, 1000, 4096, 1 << 20] {
            assert!(blocks(n) * block_len(n) >= n && (blocks(n) - 1) * block_len(n) < n);
        }
    }

    /// The cross pairs are exactly the list pairs whose rows lie in an
    /// earlier block than their partner: each once among the outgoing pairs
    /// of its row's block in list order, and once among the incoming pairs
    /// of its partner's block, by partner and list position, naming its
    /// slot.
    #[test]
    fn cross_pairs_are_the_pairs_across_blocks() {
        let n = 3000;
        let (xv, d, bx) = packing(n, 11);
        let mut list = VerletList::default();
        build(&mut list, &mut CellGrid::new(bx.l, 1.6), &xv, &d, &bx, 0.2);
        let b = block_len(n);
        let mut want_out = Vec::new();
        for i in 0..n {
            for (p, &j) in list.of(i).iter().enumerate() {
                if j as usize / b > i / b {
                    want_out.push((i / b, [i as u32, j], list.start[i] as usize + p));
                }
            }
        }
        // Block a's slots are its outgoing pairs', in list order: the
        // slots of all blocks tile 0..cross_len in block order.
        assert!(!want_out.is_empty());
        assert_eq!(list.cross_len(), want_out.len());
        for a in 0..blocks(n) {
            let want: Vec<usize> = (0..want_out.len())
                .filter(|&k| want_out[k].0 == a)
                .collect();
            assert_eq!(list.out_range(a).collect::<Vec<_>>(), want, "block {a}");
        }
        for c in 0..blocks(n) {
            let (inc_i, inc_j) = list.incoming_pairs(c);
            let got: Vec<(u32, usize)> = inc_j
                .iter()
                .zip(list.inc_slots(c))
                .zip(inc_i)
                .map(|((&j, &k), &i)| {
                    assert_eq!(want_out[k as usize].1[0], i, "slot {k} is not i's");
                    assert_eq!(want_out[k as usize].1[1], j, "slot {k} is not j's");
                    (j, want_out[k as usize].2)
                })
                .collect();
            let mut want: Vec<(u32, usize)> = want_out
                .iter()
                .filter(|w| w.1[1] as usize / b == c)
                .map(|w| (w.1[1], w.2))
                .collect();
            want.sort_unstable();
            assert_eq!(got, want, "block {c}");
        }
        let f = list.cross_fraction();
        assert!(f > 0.0 && f < 1.0, "{f}");
    }
}
