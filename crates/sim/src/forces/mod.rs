//! Contact forces from the half neighbour list.
//!
//! Determinism without atomics: the force on particle i is the fixed sequence
//! 0 − f_{p₁} − f_{p₂} − … + f_{q₁} + f_{q₂} + …, where p₁ < p₂ < … are the
//! pairs (k, i) with k < i (in list order) and q₁, q₂, … the pairs of i's own
//! row. One thread gets exactly that sequence by walking the rows in order
//! and scattering −f to the partner j > i (whose sum is not finished yet).
//! Several threads split the rows into blocks (`neighbours::block_len`):
//! each block computes the forces of its rows' pairs and of its *incoming*
//! pairs (rows in an earlier block, partner in this one) and sums them in
//! that same order for its own particles (`block_forces`), so a block needs
//! nothing from the others but their positions; a pair across blocks (the
//! share `VerletList::cross_fraction`, printed by `jamming bench`) is
//! computed by both, unless the thread team finds the earlier block done
//! and its block reads the force that block left in the cross buffer.
//! Sampled steps, which also need the pair sums, take them in a pass of
//! their own on several threads (`pair_sums`). Every path computes a
//! pair with the same operations (`pair`, or four at a time in
//! `pair_forces_of`, tested bit for bit against it), so the forces are
//! bit-identical for any thread count. Global sums (stress, energy,
//! contacts) are formed per fixed chunk of rows ([`CHUNK`](crate::neighbours::CHUNK)) and the chunks
//! are added in index order, on both paths.
//!
//! For the pair (i, j) with minimum-image separation r_ij (Lees–Edwards offset
//! of the *same* step as the positions), on overlap r < d_ij:
//! f_el = (k_e/d_ij)(1 − r/d_ij)^(α−1) r̂, f_dis = −k_d[(ṽ_i − ṽ_j)·r̂]r̂.
//! The stresses of a sampled step come out of the very same loop, so they
//! cannot use a different offset than the forces.

use crate::integrator::Integrator;
use crate::lees_edwards::LeesEdwards;
use crate::neighbours::VerletList;
use crate::potential::PairForce;

mod blocks;
mod pair;
mod serial;
#[cfg(test)]
mod tests;

pub(crate) use blocks::{Incoming, block_forces};
use blocks::{blocked, pair_sums};
use pair::pair;
pub(crate) use pair::pair_forces_of;
use serial::{serial, serial_lanes};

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

/// 1/m of a disk of diameter `d` (m = d², unit density).
#[inline(always)]
#[must_use]
pub(crate) fn inverse_mass(d: f64) -> f64 {
    1.0 / (d * d)
}

/// Read-only inputs of a force evaluation.
#[derive(Clone, Copy)]
pub(crate) struct Inputs<'a> {
    /// x, y, ṽ_x, ṽ_y per particle.
    pub xv: &'a [[f64; 4]],
    pub d: &'a [f64],
    pub bx: LeesEdwards,
    pub kd: f64,
}

/// Work buffers of [`evaluate`], kept between calls.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    /// Per-particle sums of the one-thread walk.
    pub(crate) local: Vec<[f64; 2]>,
    /// Per-pair forces (several threads, sampled steps; one chunk's in the
    /// vectorised one-thread walk).
    pub(crate) pf: Vec<[f64; 2]>,
    /// Forces of the cross pairs (several threads), one slot per
    /// `VerletList::cross_len`, each written by its row's block.
    pub(crate) xf: Vec<[f64; 2]>,
}

impl Scratch {
    /// The cross buffer sized for `list` (exactly: `Vec::resize` would
    /// double it on the first list a little longer than the last).
    pub(crate) fn cross_for(&mut self, list: &VerletList) -> &mut Vec<[f64; 2]> {
        let len = list.cross_len();
        crate::neighbours::fit_len(&mut self.xf, len);
        &mut self.xf
    }
}

/// a = F/m for particle i and, with `KICK`, the step's velocity update.
/// The mass is d² (unit density); 1/d² is formed here, from the diameter
/// the pair pass has just read, rather than streamed from an array of its
/// own (8 bytes a particle less to hold and to read each step).
pub(crate) fn finisher<'a, I: Integrator + 'a, const KICK: bool>(
    integ: I,
    d: &'a [f64],
    dt: f64,
) -> impl Fn(usize, [f64; 2], &mut [f64; 2], &mut [f64; 2]) + Sync + 'a {
    move |i: usize, f: [f64; 2], v: &mut [f64; 2], a: &mut [f64; 2]| {
        let im = inverse_mass(d[i]);
        let a_new = [f[0] * im, f[1] * im];
        if KICK {
            *v = integ.kick(*v, *a, a_new, dt);
        }
        *a = a_new;
    }
}

/// New accelerations from the neighbour list. With `KICK`, also completes the
/// step: v ← kick(v, a_old, a_new); without, only sets a (the initial force).
/// `scratch` holds the per-particle (one thread) or cross-pair (several)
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
    let finish = finisher::<I, KICK>(integ, inp.d, dt);
    if rayon::current_num_threads() == 1 {
        if P::CHEAP && !STRESS {
            serial_lanes(
                pot,
                &inp,
                list,
                &mut scratch.local,
                &mut scratch.pf,
                |i, f| {
                    finish(i, f, &mut vel[i], &mut acc[i]);
                },
            );
            return PairSums::default();
        }
        return serial::<P, STRESS>(pot, &inp, list, &mut scratch.local, |i, f| {
            finish(i, f, &mut vel[i], &mut acc[i]);
        });
    }
    let sums = if STRESS {
        pair_sums(pot, &inp, list)
    } else {
        PairSums::default()
    };
    blocked(pot, &inp, list, scratch, vel, acc, finish);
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
