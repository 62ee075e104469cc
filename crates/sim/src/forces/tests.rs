//! The force paths against each other.

use super::*;
use crate::integrator::HeunVerlet;
use crate::neighbours::{CellGrid, build};
use crate::potential::Harmonic;

/// One step's kick from a dense random packing, evaluated on pools of 1,
/// 2, 3, 8 and 64 threads (16 blocks at N = 4096), with and without pair
/// sums: the one-thread walk (vectorised without pair sums, pair by pair
/// with them) and the blocked path (with the pair sums' own pass beside it
/// on a sampled step) give the same bits, and the same pair sums.
#[test]
fn all_paths_give_identical_bits() {
    let n = 4096;
    let l = (n as f64 * std::f64::consts::PI * 0.74 / (2.0 * 0.84)).sqrt();
    let bx = LeesEdwards::new(l, 0.31, 1e-3);
    let mut next = crate::neighbours::tests::uniforms(99);
    let xv: Vec<[f64; 4]> = (0..n)
        .map(|_| [l * next(), l * next(), next() - 0.5, next() - 0.5])
        .collect();
    let d: Vec<f64> = (0..n).map(|i| if i < n / 2 { 1.0 } else { 1.4 }).collect();
    let mut list = VerletList::default();
    let mut grid = CellGrid::new(l, 1.6);
    build(&mut list, &mut grid, &xv, &d, &bx, 0.2);
    assert!(list.j.len() > n, "too few pairs: {}", list.j.len());
    let inp = Inputs {
        xv: &xv,
        d: &d,
        bx,
        kd: 1.0,
    };
    let run = |threads: usize, stress: bool| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let mut vel: Vec<[f64; 2]> = xv.iter().map(|p| [p[2], p[3]]).collect();
            let mut acc = vec![[0.25, -0.5]; n];
            let mut sc = Scratch::default();
            let f = if stress {
                evaluate::<_, _, true, true>
            } else {
                evaluate::<_, _, true, false>
            };
            let sums = f(
                Harmonic, HeunVerlet, inp, &list, &mut vel, &mut acc, &mut sc, 0.1,
            );
            let bits: Vec<u64> = vel
                .iter()
                .chain(&acc)
                .flat_map(|v| [v[0].to_bits(), v[1].to_bits()])
                .collect();
            (bits, sums)
        })
    };
    let one = run(1, false);
    assert!(one.0.iter().any(|&b| f64::from_bits(b).abs() > 1e-3));
    assert!(run(2, false).0 == one.0, "blocked path differs");
    for t in [3, 8, 64] {
        assert!(
            run(t, false).0 == one.0,
            "blocked path, {t} threads, differs"
        );
    }
    let one_s = run(1, true);
    assert!(one_s.0 == one.0, "pair sums changed the forces");
    let two_s = run(2, true);
    assert!(two_s.0 == one.0, "sampled blocked path differs");
    assert_eq!(two_s.1, one_s.1);
    assert!(one_s.1.contacts > 0);
}
