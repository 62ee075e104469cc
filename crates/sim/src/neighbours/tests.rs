//! Tests of the list build and its index.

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
