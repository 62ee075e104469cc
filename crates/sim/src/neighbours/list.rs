//! The half neighbour list and its derived index: each entry's row, and
//! the pairs across blocks of rows, by the block that writes their forces
//! and by the block that reads them.

use rayon::prelude::*;

use super::buffers::{concat, fit};
use super::{CHUNK, block_len, blocks};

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
    pub(super) fn index(&mut self) {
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
