//! Cell list and Verlet (neighbour) list under Lees–Edwards boundaries.
//!
//! The Verlet list is *full*: every pair appears once in the list of each of
//! its two particles. That costs twice the pair evaluations of a half list
//! but lets each particle gather its own force with no scatter and no atomics,
//! in an order fixed by the list alone, which is what makes the forces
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

/// The full neighbour list in compressed rows: the neighbours of particle i
/// are `j[start[i]..start[i + 1]]`, every `j < start.len() - 1` (the engine
/// relies on that for unchecked indexing; `Simulation::resume` verifies it).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VerletList {
    pub start: Vec<u32>,
    pub j: Vec<u32>,
}

impl VerletList {
    /// Neighbours of particle `i`.
    #[inline(always)]
    #[must_use]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.j[self.start[i] as usize..self.start[i + 1] as usize]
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
            let lo = ((x + shift - range) / self.cell_size).floor() as i64;
            let hi = ((x + shift + range) / self.cell_size).floor() as i64;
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

/// Per-chunk row buffers of [`build`], kept between builds so that a build
/// allocates nothing once the buffers have grown (repeated large
/// allocations fragment the heap and made the resident memory creep up).
pub type BuildScratch = Vec<(Vec<u32>, Vec<u32>)>;

/// Builds the full list of pairs closer than d_ij + `skin` (minimum image).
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
                    if ju == i {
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
}
