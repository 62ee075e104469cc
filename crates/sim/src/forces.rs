//! Contact forces, gathered per particle.
//!
//! Particle i sums f_ij over its own neighbour list in list order and writes
//! only its own acceleration (and velocity): no scatter, no atomics, so each
//! force is one fixed sequence of floating-point operations whatever the
//! thread count. Global sums (stress, energy, contacts) are formed per fixed
//! chunk of particles ([`CHUNK`]) and the chunks are added in index order.
//!
//! For the pair (i, j) with minimum-image separation r_ij (Lees–Edwards offset
//! of the *same* step as the positions), on overlap r < d_ij:
//! f_el = (k_e/d_ij)(1 − r/d_ij)^(α−1) r̂, f_dis = −k_d[(ṽ_i − ṽ_j)·r̂]r̂.
//! The stresses of a sampled step come out of the very same loop, so they
//! cannot use a different offset than the forces.

use rayon::prelude::*;

use crate::integrator::Integrator;
use crate::lees_edwards::LeesEdwards;
use crate::neighbours::{CHUNK, VerletList};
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

/// Total force on i from the partners `js`; pair sums into `sums` when
/// `STRESS`.
#[inline(always)]
fn gather_one<P: PairForce, const STRESS: bool>(
    pot: P,
    inp: &Inputs<'_>,
    i: usize,
    js: impl Iterator<Item = usize>,
    sums: &mut PairSums,
) -> [f64; 2] {
    let pi = inp.xv[i];
    let di = inp.d[i];
    let (mut fx, mut fy) = (0.0, 0.0);
    for j in js {
        debug_assert!(j < inp.xv.len() && j < inp.d.len());
        // SAFETY: j comes from the neighbour list or from 0..N; every list
        // entry is < N by construction (`neighbours::build`) or by the check
        // in `Simulation::resume`, and `xv`, `d` have N entries.
        let (pj, dj) = unsafe { (*inp.xv.get_unchecked(j), *inp.d.get_unchecked(j)) };
        let (dx, dy, dvx) = inp.bx.image(pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]);
        let dvy = pi[3] - pj[3];
        let dij = 0.5 * (di + dj);
        let r2 = dx * dx + dy * dy;
        if r2 >= dij * dij {
            continue;
        }
        let r = r2.sqrt();
        let inv_dr = 1.0 / (dij * r);
        let inv_r = dij * inv_dr;
        let (fel, v) = pot.force_energy(r, r * inv_dr);
        let fdis = -inp.kd * (dvx * dx + dvy * dy) * inv_r;
        let f = (fel + fdis) * inv_r;
        fx += f * dx;
        fy += f * dy;
        if STRESS {
            let el = fel * inv_r;
            let ds = fdis * inv_r;
            sums.el[0] += el * dx * dx;
            sums.el[1] += el * dy * dy;
            sums.el[2] += el * dx * dy;
            sums.dis[0] += ds * dx * dx;
            sums.dis[1] += ds * dy * dy;
            sums.dis[2] += ds * dx * dy;
            sums.energy += v;
            sums.contacts += 1;
            sums.abs_force += (fel + fdis).abs();
        }
    }
    [fx, fy]
}

/// New accelerations from the neighbour list. With `KICK`, also completes the
/// step: v ← kick(v, a_old, a_new); without, only sets a (the initial force).
pub(crate) fn evaluate<P: PairForce, I: Integrator, const KICK: bool, const STRESS: bool>(
    pot: P,
    integ: I,
    inp: Inputs<'_>,
    list: &VerletList,
    vel: &mut [[f64; 2]],
    acc: &mut [[f64; 2]],
    dt: f64,
) -> PairSums {
    let partial: Vec<PairSums> = vel
        .par_chunks_mut(CHUNK)
        .zip(acc.par_chunks_mut(CHUNK))
        .enumerate()
        .map(|(c, (vc, ac))| {
            let mut sums = PairSums::default();
            for (k, (v, a)) in vc.iter_mut().zip(ac.iter_mut()).enumerate() {
                let i = c * CHUNK + k;
                let f = gather_one::<P, STRESS>(
                    pot,
                    &inp,
                    i,
                    list.of(i).iter().map(|&j| j as usize),
                    &mut sums,
                );
                let im = inp.inv_m[i];
                let a_new = [f[0] * im, f[1] * im];
                if KICK {
                    *v = integ.kick(*v, *a, a_new, dt);
                }
                *a = a_new;
            }
            sums
        })
        .collect();
    let mut total = PairSums::default();
    for p in &partial {
        total.add(p);
    }
    total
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
    let mut sums = PairSums::default();
    let f = (0..n)
        .map(|i| {
            if brute {
                gather_one::<P, true>(pot, &inp, i, (0..n).filter(|&j| j != i), &mut sums)
            } else {
                gather_one::<P, true>(
                    pot,
                    &inp,
                    i,
                    list.of(i).iter().map(|&j| j as usize),
                    &mut sums,
                )
            }
        })
        .collect();
    (f, sums)
}
