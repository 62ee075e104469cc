//! The engine against itself: thread counts, checkpoints, memory.

use super::*;
use crate::configuration::Init;
use crate::neighbours;

/// A random start at φ = 0.84, γ̇ = 1e-3, seed 5.
fn spec(n: usize, steps: u64) -> RunSpec {
    RunSpec::new(
        Model::default(),
        StatePoint {
            n,
            phi: 0.84,
            gdot: 1e-3,
        },
        Init::Random { seed: 5 },
        Length::Steps(steps),
    )
}

/// Pools and teams of 2, 3, 8, 16 and 64 threads (more than this
/// machine's cores, which `advance` would not form, and more than the
/// 11 blocks at N = 2048) give the bits of the 1-thread run, and so
/// does one thread on the team's path (a team of one). Samples
/// every 10 steps, so the run alternates between the team, sampled
/// steps (the pair sums' own pass), list rebuilds and the rayon
/// blocked path.
#[test]
fn team_size_does_not_change_the_bits() {
    let run = |team: usize, team_path: bool| {
        let mut spec = spec(2048, 1500);
        spec.sample_every = 1e-3;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(team)
            .build()
            .expect("pool");
        pool.install(|| {
            let mut sim = Simulation::new(spec).expect("valid");
            sim.team_path_always(team_path);
            while !sim.advance_with_team(333, team) {}
            let c = sim.configuration();
            let bits: Vec<u64> = [&c.x, &c.y, &c.vx, &c.vy]
                .iter()
                .flat_map(|col| col.iter().map(|v| v.to_bits()))
                .chain(
                    sim.samples()
                        .float_columns()
                        .iter()
                        .flat_map(|(_, col)| col.iter().map(|v| v.to_bits())),
                )
                .collect();
            (bits, sim.list_builds())
        })
    };
    let alone = run(1, false);
    assert!(alone.1 > 3, "the run must rebuild its list: {}", alone.1);
    assert!(
        run(1, true) == alone,
        "the team path with one member differs"
    );
    assert!(neighbours::blocks(2048) > 3);
    for team in [2, 3, 8, 16, 64] {
        assert!(run(team, false) == alone, "team of {team} differs");
    }
}

/// What the engine holds after a run on the team's path with sampled
/// steps and rebuilds (every buffer of either path allocated): at most
/// 190 bytes a particle. The state is 124 (positions twice, velocities,
/// accelerations, displacements, diameters, ids), the list ≈ 12 a
/// pair at ≈ 2.4 pairs a particle, the one-thread walk's sums 16, the
/// cross buffer and the cells ≈ 12; a list-sized buffer of any kind
/// (16 bytes a pair, ≈ 39 a particle) would break the bound.
#[test]
fn engine_heap_is_bounded_per_particle() {
    let n = 16_384;
    let mut spec = spec(n, 400);
    spec.sample_every = 1e-2;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("pool");
    let sim = pool.install(|| {
        let mut sim = Simulation::new(spec).expect("valid");
        sim.advance_with_team(200, 2);
        // One thread's walk too (its per-particle sums).
        rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .expect("pool")
            .install(|| sim.advance(200));
        sim
    });
    assert!(sim.list_builds() > 2, "{}", sim.list_builds());
    assert!(sim.samples().len() >= 2, "{}", sim.samples().len());
    let heap = sim.heap_bytes();
    let part = |what: &str| heap.iter().find(|h| h.0 == what).map_or(0, |h| h.1);
    assert!(part("positions next") > 0 && part("force sums") > 0);
    let per = heap.iter().map(|h| h.1).sum::<usize>() as f64 / n as f64;
    assert!(per <= 190.0, "{per:.1} B a particle: {heap:?}");
    // The cheap views agree with the copies they replace.
    assert_eq!(sim.n(), sim.configuration().len());
    assert_eq!(sim.phi().to_bits(), sim.checkpoint().phi.to_bits());
}

/// A checkpoint whose list is full (every pair in both rows, as written
/// by engines before the half list) is refused, not resumed with every
/// force doubled; the same checkpoint with its half list resumes.
#[test]
fn resume_refuses_a_full_neighbour_list() {
    let spec = spec(256, 40);
    let mut sim = Simulation::new(spec.clone()).expect("valid");
    sim.advance(20);
    let ck = sim.checkpoint();
    assert!(Simulation::resume(spec.clone(), ck.clone()).is_ok());
    let n = ck.n as usize;
    let mut rows = vec![Vec::new(); n];
    for i in 0..n {
        for &j in sim.list.of(i) {
            rows[i].push(j);
            rows[j as usize].push(i as u32);
        }
    }
    let mut full = ck;
    full.list_start = vec![0];
    full.list_j.clear();
    for r in &rows {
        full.list_j.extend_from_slice(r);
        full.list_start.push(full.list_j.len() as u32);
    }
    let err = Simulation::resume(spec, full).expect_err("a full list must be refused");
    assert!(
        matches!(
            err,
            SimError::Mismatch {
                field: "arrays",
                ..
            }
        ),
        "{err}"
    );
}
