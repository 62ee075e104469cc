//! The cell grid: particles binned into cells at least an interaction
//! range wide, in cell order (the engine's spatial sort), and the cells
//! that may hold a particle's partners under the sheared boundary.

use rayon::prelude::*;

use super::CHUNK;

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
    pub(super) fn for_candidates(
        &self,
        x: f64,
        y: f64,
        range: f64,
        offset: f64,
        mut visit: impl FnMut(u32),
    ) {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
