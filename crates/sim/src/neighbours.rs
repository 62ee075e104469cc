//! Cell list and Verlet (neighbour) list under Lees–Edwards boundaries.
//!
//! The Verlet list is a *half* list: every pair (i, j) appears once, in the
//! row of i < j, so each pair force is computed once. A reverse index (for
//! each j, the list entries naming it, ascending) lets `forces` gather each
//! particle's sum in a fixed order on several threads, which is what makes
//! the forces bit-identical for any thread count.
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
    /// Reverse index: entries `rev[rev_start[j]..rev_start[j + 1]]` are the
    /// positions p (ascending) with `self.j[p] == j`. Derived from the rows.
    rev_start: Vec<u32>,
    rev: Vec<u32>,
    /// Pairs across blocks (see [`BLOCKS`]): for block b, the entries
    /// `cross[cross_start[b]..cross_start[b + 1]]` are (j, i) with j in b and
    /// i in an earlier block, by j and then by list position ascending.
    /// Derived from the rows, so a step need not scan the reverse index.
    cross_start: Vec<u32>,
    cross: Vec<[u32; 2]>,
}

/// Blocks of rows for the force evaluation on several threads: a fixed
/// number (never a function of the thread count, so the bits cannot depend
/// on it). Each pair reaching into a later block is computed twice (once by
/// each side), so few, large blocks keep that duplicate work at the pairs
/// across one cell row per boundary; four (not two) so that more than two
/// threads still have work to share.
pub const BLOCKS: usize = 4;

/// Rows per block: about N/[`BLOCKS`], a whole number of [`CHUNK`]s.
#[must_use]
pub fn block_len(n: usize) -> usize {
    n.div_ceil(BLOCKS).next_multiple_of(CHUNK).max(CHUNK)
}

impl VerletList {
    /// A list from its rows (as stored in a checkpoint), reverse index added.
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

    /// Positions in `j` of the pairs (k, i) with k < i, ascending.
    #[inline(always)]
    #[must_use]
    pub fn reverse_of(&self, i: usize) -> &[u32] {
        &self.rev[self.rev_start[i] as usize..self.rev_start[i + 1] as usize]
    }

    /// The pairs (j, i) of block `b` whose row i lies in an earlier block.
    #[inline(always)]
    #[must_use]
    pub fn cross_of(&self, b: usize) -> &[[u32; 2]] {
        &self.cross[self.cross_start[b] as usize..self.cross_start[b + 1] as usize]
    }

    /// Builds the reverse index (counting sort; ascending by construction)
    /// and the cross-block pairs.
    fn index(&mut self) {
        let n = self.start.len().saturating_sub(1);
        self.rev_start.clear();
        self.rev_start.resize(n + 1, 0);
        for &j in &self.j {
            self.rev_start[j as usize + 1] += 1;
        }
        for k in 0..n {
            self.rev_start[k + 1] += self.rev_start[k];
        }
        self.rev.clear();
        self.rev.resize(self.j.len(), 0);
        let mut fill = self.rev_start.clone();
        for (p, &j) in self.j.iter().enumerate() {
            self.rev[fill[j as usize] as usize] = p as u32;
            fill[j as usize] += 1;
        }
        self.cross.clear();
        self.cross_start.clear();
        self.cross_start.push(0);
        let b = block_len(n);
        for lo in (0..n).step_by(b) {
            let first = self.start[lo];
            for j in lo..(lo + b).min(n) {
                let rev = &self.rev[self.rev_start[j] as usize..self.rev_start[j + 1] as usize];
                for &p in rev.iter().take_while(|&&p| p < first) {
                    // The row holding entry p: the last i with start[i] <= p.
                    let i = self.start[..lo].partition_point(|&st| st <= p) - 1;
                    self.cross.push([j as u32, i as u32]);
                }
            }
            self.cross_start.push(self.cross.len() as u32);
        }
    }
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
        })
    }

    #[inline(always)]
    fn coord(&self, v: f64) -> usize {
        ((v / self.cell_size) as usize).min(self.nc - 1)
    }

    /// Counting sort of the particles into cells (stable: within a cell,
    /// by particle index).
    pub fn bin(&mut self, xv: &[[f64; 4]]) {
        let nc = self.nc;
        self.cell_start.iter_mut().for_each(|c| *c = 0);
        for p in xv {
            let c = self.coord(p[1]) * nc + self.coord(p[0]);
            self.cell_start[c + 1] += 1;
        }
        for c in 0..nc * nc {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.members.resize(xv.len(), 0);
        let mut fill = self.cell_start.clone();
        for (i, p) in xv.iter().enumerate() {
            let c = self.coord(p[1]) * nc + self.coord(p[0]);
            self.members[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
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

/// Per-chunk row buffers of [`build`], kept between builds so that a build
/// allocates nothing once the buffers have grown (repeated large
/// allocations fragment the heap and made the resident memory creep up).
pub type BuildScratch = Vec<(Vec<u32>, Vec<u32>)>;

/// Builds the half list of pairs closer than d_ij + `skin` (minimum image).
/// One pass: each fixed chunk of particles collects its rows into its own
/// buffer, and the buffers are concatenated in chunk order (the list's
/// content is independent of the thread count).
pub fn build(
    list: &mut VerletList,
    grid: &mut Option<CellGrid>,
    scratch: &mut BuildScratch,
    xv: &[[f64; 4]],
    d: &[f64],
    bx: &LeesEdwards,
    skin: f64,
) {
    let n = xv.len();
    let d_max = d.iter().copied().fold(0.0, f64::max);
    let range = d_max + skin;
    if let Some(g) = grid.as_mut() {
        g.bin(xv);
    }
    let grid = grid.as_ref();
    scratch.resize_with(n.div_ceil(CHUNK), Default::default);
    scratch
        .par_iter_mut()
        .enumerate()
        .for_each(|(c, (counts, js))| {
            let lo = c * CHUNK;
            let hi = (lo + CHUNK).min(n);
            counts.clear();
            js.clear();
            for i in lo..hi {
                let before = js.len();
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
                counts.push((js.len() - before) as u32);
            }
        });
    list.start.clear();
    list.start.reserve(n + 1);
    list.start.push(0);
    list.j.clear();
    list.j.reserve(scratch.iter().map(|c| c.1.len()).sum());
    let mut total = 0u32;
    for (counts, js) in scratch.iter() {
        for &k in counts {
            total += k;
            list.start.push(total);
        }
        list.j.extend_from_slice(js);
    }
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
    /// the smaller index, and the reverse index lists each entry under its
    /// partner, ascending.
    #[test]
    fn half_list_has_each_pair_once_and_reverse_index_matches() {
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
        build(&mut list, &mut grid, &mut Vec::new(), &xv, &d, &bx, skin);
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
        for j in 0..n {
            let rev = list.reverse_of(j);
            assert!(rev.windows(2).all(|w| w[0] < w[1]));
            assert!(rev.iter().all(|&p| list.j[p as usize] as usize == j));
            assert_eq!(rev.len(), want.iter().filter(|w| w.1 == j).count());
        }
    }
}
