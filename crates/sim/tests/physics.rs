//! Physics and engine invariants of `jamming-sim` (all fast; the slow
//! statistical check runs only with `JAMMING_SLOW_TESTS=1`).

use jamming_sim::{
    Configuration, Init, Length, Model, RunSpec, Simulation, StatePoint, TimeSeries,
};

fn spec(n: usize, phi: f64, gdot: f64, steps: u64, seed: u64) -> RunSpec {
    RunSpec::new(
        Model::default(),
        StatePoint { n, phi, gdot },
        Init::Random { seed },
        Length::Steps(steps),
    )
}

/// |a − b| ≤ rel·scale: differences judged against the magnitude of the terms
/// that were summed, not against a possibly cancelled total.
fn close(a: f64, b: f64, scale: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * scale
}

#[test]
fn close_rejects_a_wrong_value() {
    assert!(close(1.0, 1.0 + 1e-13, 1.0, 1e-12));
    assert!(!close(1.0, 1.0 + 1e-11, 1.0, 1e-12));
}

/// Two small disks collide head-on at γ̇ = 0. Reduced mass m_s/2, stiffness
/// k_e/d², damping k_d = 1 (Q = 1): ζ = k_d/(2√(k μ)) = 1/√2 and the
/// restitution is exp(−πζ/√(1−ζ²)) = e^{−π} ≈ 0.0432.
/// Measured (printed by the test): Δt = 0.001 gives +0.12 %, Δt = 0.1 gives
/// −8.2 % (e ≈ 0.0397), the Heun predictor's first-order contact-onset error.
fn restitution(dt: f64) -> f64 {
    let v0 = 0.05;
    let c = Configuration {
        l: 20.0,
        strain: 0.0,
        x: vec![9.4, 10.6],
        y: vec![10.0, 10.0],
        vx: vec![v0, -v0],
        vy: vec![0.0, 0.0],
        d: vec![1.0, 1.0],
    };
    let model = Model {
        dt,
        ..Model::default()
    };
    let phi = c.phi();
    // Approach (gap 0.2 at speed 0.1) takes 2, the contact ≈ π: stop at t = 10.
    let steps = (10.0 / dt).round() as u64;
    let spec = RunSpec::new(
        model,
        StatePoint {
            n: 2,
            phi,
            gdot: 0.0,
        },
        Init::From(c),
        Length::Steps(steps),
    );
    let mut sim = Simulation::new(spec).expect("valid two-disk run");
    while !sim.advance(1000) {}
    let end = sim.configuration();
    assert!(end.x[1] - end.x[0] > 1.0, "disks still in contact");
    // Incoming relative velocity v1 − v0 = −2v0; outgoing = +e·2v0.
    (end.vx[1] - end.vx[0]) / (2.0 * v0)
}

#[test]
fn two_disk_restitution_matches_damped_oscillator() {
    let exact = (-std::f64::consts::PI).exp();
    let fine = restitution(0.001);
    assert!(
        (fine / exact - 1.0).abs() < 0.01,
        "dt=0.001: e = {fine}, exact {exact}"
    );
    let coarse = restitution(0.1);
    eprintln!(
        "restitution: dt=0.001 {:+.3} %, dt=0.1 {:+.3} %",
        100.0 * (fine / exact - 1.0),
        100.0 * (coarse / exact - 1.0)
    );
    // Recorded, not a requirement: the Heun predictor keeps Δt = 0.1 within
    // ~10 % (plain velocity Verlet is ~22 % low).
    assert!(
        (coarse / exact - 1.0).abs() < 0.10,
        "dt=0.1: e = {coarse}, exact {exact}"
    );
}

/// k_d = 0, γ̇ = 0, a dense random packing relaxing from large overlaps.
/// Velocity Verlet is symplectic, so for smooth forces the energy error stays
/// bounded at O((ωΔt)²); the kink of the harmonic contact at r = d adds an
/// O(Δt²) error per contact event, so the drift is bounded but nonzero.
/// At Δt = 0.005, 20 000 steps (100 τ_e): bound 1e-4 of the initial energy;
/// measured ≈ 2e-6 (Δt = 0.01 gives ≈ 1.4e-5 plus rare single-step jumps of
/// 1e-4 when a fast pair starts a contact; checked against a brute-force
/// reference Verlet step, the engine agrees to 1e-17, so that is the scheme). Momentum: each pair force is computed bit-identically (and with
/// opposite sign) from both sides, so Σ m v changes only by round-off.
#[test]
fn energy_and_momentum_conserved_without_dissipation() {
    let model = Model {
        q: f64::INFINITY,
        dt: 0.005,
        ..Model::default()
    };
    let mut s = spec(256, 0.90, 0.0, 20_000, 7);
    s.model = model;
    let mut sim = Simulation::new(s).expect("valid");
    let (k0, v0) = sim.energies();
    let e0 = k0 + v0;
    assert!(v0 > 0.0 && k0 == 0.0, "starts at rest with overlaps");
    let mut worst: f64 = 0.0;
    while !sim.advance(1000) {
        let (k, v) = sim.energies();
        worst = worst.max(((k + v) - e0).abs() / e0);
        let c = sim.configuration();
        let (mut px, mut py, mut pabs) = (0.0, 0.0, 0.0);
        for i in 0..c.len() {
            let m = c.d[i] * c.d[i];
            px += m * c.vx[i];
            py += m * c.vy[i];
            pabs += m * (c.vx[i].abs() + c.vy[i].abs());
        }
        assert!(pabs > 0.0);
        // Round-off: ~√steps · ε per particle-step summed: 1e-12 of Σ m|v|.
        assert!(
            px.abs() < 1e-12 * pabs && py.abs() < 1e-12 * pabs,
            "P = ({px}, {py}), scale {pabs}"
        );
    }
    let (k, _) = sim.energies();
    assert!(k > 0.01 * e0, "energy went into motion: K = {k}, E0 = {e0}");
    assert!(worst < 1e-4, "relative energy error {worst}");
}

/// The neighbour-list forces and stresses equal an O(N²) minimum-image
/// computation with the Lees–Edwards offset, at many steps of a fast-sheared
/// run that passes several offset wraps (strain > 3) and many list rebuilds.
#[test]
fn neighbour_list_equals_brute_force_through_wraps_and_rebuilds() {
    for (n, phi, gdot) in [(128, 0.84, 0.01), (400, 0.80, 0.02)] {
        let mut sim = Simulation::new(spec(n, phi, gdot, 3500, 3)).expect("valid");
        let mut checks = 0;
        while !sim.advance(7) {
            let a = sim.check_forces(false);
            let b = sim.check_forces(true);
            assert_eq!(
                a.sums.contacts,
                b.sums.contacts,
                "a contact was missed at {:?}",
                sim.progress()
            );
            // Summation order differs between the two: errors ~ε per term, so
            // 1e-12 of the mean absolute pair-force sum per particle.
            let scale = b.sums.abs_force / n as f64;
            for (fa, fb) in a.force.iter().zip(&b.force) {
                assert!(
                    close(fa[0], fb[0], scale, 1e-12) && close(fa[1], fb[1], scale, 1e-12),
                    "{fa:?} vs {fb:?}"
                );
            }
            let s = b.sums.el[0].abs() + b.sums.el[1].abs();
            for k in 0..3 {
                assert!(
                    close(a.sums.el[k], b.sums.el[k], s, 1e-12),
                    "stress {k}: {:?} vs {:?}",
                    a.sums.el,
                    b.sums.el
                );
            }
            checks += 1;
        }
        let p = sim.progress();
        assert!(p.strain > 3.0, "strain {}", p.strain);
        assert!(sim.list_builds() > 20, "only {} builds", sim.list_builds());
        assert!(checks > 400);
    }
}

fn block_means(v: &[f64], blocks: usize) -> Vec<f64> {
    let m = v.len() / blocks;
    (0..blocks)
        .map(|b| v[b * m..(b + 1) * m].iter().sum::<f64>() / m as f64)
        .collect()
}

/// Steady shear at φ = 0.80: the mean velocity profile (binned in y, averaged
/// over configurations after strain 1) is linear with slope γ̇.
#[test]
fn steady_shear_velocity_profile_is_linear() {
    let gdot = 1e-3;
    let steps_per_strain = (1.0 / (gdot * 0.1)) as u64;
    let mut sim = Simulation::new(spec(1024, 0.80, gdot, 2 * steps_per_strain, 11)).expect("valid");
    sim.advance(steps_per_strain);
    let bins = 8;
    let (mut sum, mut cnt) = (vec![0.0; bins], vec![0usize; bins]);
    let l = sim.box_side();
    while !sim.advance(steps_per_strain / 20) {
        let c = sim.configuration();
        for i in 0..c.len() {
            let b = ((c.y[i] / l * bins as f64) as usize).min(bins - 1);
            sum[b] += c.vx[i];
            cnt[b] += 1;
        }
    }
    let ys: Vec<f64> = (0..bins)
        .map(|b| (b as f64 + 0.5) * l / bins as f64)
        .collect();
    let vs: Vec<f64> = (0..bins).map(|b| sum[b] / cnt[b] as f64).collect();
    let (ym, vm) = (
        ys.iter().sum::<f64>() / bins as f64,
        vs.iter().sum::<f64>() / bins as f64,
    );
    let sxy: f64 = ys.iter().zip(&vs).map(|(y, v)| (y - ym) * (v - vm)).sum();
    let sxx: f64 = ys.iter().map(|y| (y - ym) * (y - ym)).sum();
    let slope = sxy / sxx;
    // 10 %: statistical scatter of 20 snapshots of 1024 disks; a profile that
    // is not sheared (slope 0) or sheared twice fails by far.
    assert!(
        (slope / gdot - 1.0).abs() < 0.1,
        "slope {slope}, profile {vs:?}"
    );
    // Linear: residuals small compared with the total velocity range γ̇L.
    for (y, v) in ys.iter().zip(&vs) {
        let fit = vm + slope * (y - ym);
        assert!(
            (v - fit).abs() < 0.1 * gdot * l,
            "bin at y={y}: {v} vs {fit}"
        );
    }
}

/// Above jamming (φ = 0.86) a positive shear rate gives a positive elastic
/// shear stress σ = −p_xy and pressure, in every block of the run.
#[test]
fn shear_stress_positive_above_jamming() {
    let gdot = 1e-3;
    let mut s = spec(256, 0.86, gdot, 10_000, 5);
    s.sample_every = 1e-3;
    let mut sim = Simulation::new(s).expect("valid");
    while !sim.advance(5000) {}
    let ts = sim.samples();
    assert_eq!(ts.len(), 1000);
    let sigma = ts.shear_stress();
    let p = ts.pressure();
    for (bs, bp) in block_means(&sigma[200..], 4)
        .iter()
        .zip(block_means(&p[200..], 4))
    {
        assert!(*bs > 0.0 && bp > 0.0, "sigma {bs}, p {bp}");
        assert!(*bs < bp, "mu = sigma/p must be below 1: {bs} vs {bp}");
    }
    assert!(ts.z.iter().all(|&z| z > 2.0), "dense packing has contacts");
}

fn bits(ts: &TimeSeries) -> Vec<u64> {
    let mut v: Vec<u64> = ts.step.clone();
    for (_, col) in ts.float_columns() {
        v.extend(col.iter().map(|x| x.to_bits()));
    }
    v
}

fn config_bits(c: &Configuration) -> Vec<u64> {
    [&c.x, &c.y, &c.vx, &c.vy, &c.d]
        .iter()
        .flat_map(|col| col.iter().map(|x| x.to_bits()))
        .chain([c.l.to_bits(), c.strain.to_bits()])
        .collect()
}

/// Same seed with 1, 2 and 3 threads: identical time series and final
/// state, bit for bit. N spans the four force blocks, and a sample every 10
/// steps makes the run alternate between the thread team (the stretches
/// between samples and list rebuilds), the sampled steps' pair-buffer path,
/// and rebuilds. (Teams larger than the machine's cores, which `advance`
/// never forms, are checked in `simulation`'s unit tests.)
#[test]
fn one_and_two_threads_are_bit_identical() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let mut s = spec(2048, 0.84, 1e-3, 3000, 9);
            s.sample_every = 1e-3;
            let mut sim = Simulation::new(s).expect("valid");
            // Uneven calls: a stretch may end mid-way between samples.
            while !sim.advance(777) {}
            (
                bits(sim.samples()),
                config_bits(&sim.configuration()),
                sim.list_builds(),
            )
        })
    };
    let a = run(1);
    let b = run(2);
    let c = run(3);
    assert!(a.0 == c.0 && a.1 == c.1, "3 threads differ");
    assert!(
        a.2 > RESORTS_AT_LEAST,
        "the run must re-sort at least once: {} builds",
        a.2
    );
    assert_eq!(a.0.len(), b.0.len());
    assert!(a.0 == b.0, "time series differ");
    assert!(a.1 == b.1, "final configurations differ");
}

const RESORTS_AT_LEAST: u64 = jamming_sim::simulation::RESORT_EVERY;

/// A run cut at a checkpoint and resumed from it (the original dropped)
/// finishes bit-identical to one that was never interrupted.
#[test]
fn checkpoint_resume_is_bit_identical() {
    let mk = || {
        let mut s = spec(512, 0.84, 5e-3, 4000, 21);
        s.sample_every = 5e-4;
        s
    };
    let mut straight = Simulation::new(mk()).expect("valid");
    while !straight.advance(4000) {}
    let mut first = Simulation::new(mk()).expect("valid");
    first.advance(1777);
    let ck = first.checkpoint();
    drop(first);
    let mut resumed = Simulation::resume(mk(), ck).expect("resumable");
    while !resumed.advance(500) {}
    assert!(straight.list_builds() > RESORTS_AT_LEAST);
    assert!(
        bits(straight.samples()) == bits(resumed.samples()),
        "time series differ"
    );
    assert!(config_bits(&straight.configuration()) == config_bits(&resumed.configuration()));
    // A checkpoint is refused by a different run.
    let ck = straight.checkpoint();
    let mut other = mk();
    other.point.gdot = 1e-3;
    let err = Simulation::resume(other, ck).expect_err("other gdot");
    assert!(err.to_string().contains("gdot"), "{err}");
}

/// A chained run starts from the previous run's configuration and accepts
/// it exactly; a configuration that disagrees with the state point is named.
#[test]
fn init_from_configuration_checks_the_state_point() {
    let mut sim = Simulation::new(spec(64, 0.5, 1e-3, 100, 1)).expect("valid");
    while !sim.advance(100) {}
    let c = sim.configuration();
    let next = RunSpec::new(
        Model::default(),
        StatePoint {
            n: 64,
            phi: 0.5,
            gdot: 1e-4,
        },
        Init::From(c.clone()),
        Length::Steps(10),
    );
    let s2 = Simulation::new(next.clone()).expect("chain accepted");
    assert!(
        config_bits(&s2.configuration()) == config_bits(&c),
        "the start state is the given configuration"
    );
    let mut wrong = next.clone();
    wrong.point.phi = 0.6;
    assert!(
        Simulation::new(wrong)
            .expect_err("phi")
            .to_string()
            .contains("phi")
    );
    let mut wrong = next;
    wrong.point.n = 62;
    assert!(
        Simulation::new(wrong)
            .expect_err("n")
            .to_string()
            .starts_with("n:")
    );
    let small = spec(4, 0.8, 0.0, 1, 1);
    assert!(
        Simulation::new(small)
            .expect_err("tiny box")
            .to_string()
            .contains("box side")
    );
}

/// Bagnold scaling below jamming and a yield stress above it (slow: set
/// JAMMING_SLOW_TESTS=1). Prints the numbers for the record.
#[test]
fn slow_bagnold_below_and_yield_stress_above_jamming() {
    if std::env::var("JAMMING_SLOW_TESTS").as_deref() != Ok("1") {
        return;
    }
    let mean_err = |v: &[f64]| {
        let kept = &v[v.len() / 5..];
        let blocks = block_means(kept, 16);
        let m = blocks.iter().sum::<f64>() / 16.0;
        let var = blocks.iter().map(|b| (b - m) * (b - m)).sum::<f64>() / 15.0;
        (m, (var / 16.0).sqrt())
    };
    let chain = |phi: f64, rates: &[(f64, f64)]| {
        let mut out = Vec::new();
        let mut init = Init::Random { seed: 1 };
        for &(gdot, strain) in rates {
            let s = RunSpec::new(
                Model::default(),
                StatePoint { n: 1024, phi, gdot },
                init.clone(),
                Length::Strain(strain),
            );
            let mut sim = Simulation::new(s).expect("valid");
            while !sim.advance(100_000) {}
            let (p, e) = mean_err(&sim.samples().pressure());
            eprintln!(
                "phi={phi} gdot={gdot}: p={p:.6e} ± {e:.1e}, p/gdot^2={:.4e} ± {:.1e}",
                p / (gdot * gdot),
                e / (gdot * gdot)
            );
            out.push((gdot, p, e));
            init = Init::From(sim.configuration());
        }
        out
    };
    let below = chain(0.80, &[(1e-4, 5.0), (3e-5, 3.0)]);
    let (b1, e1) = (below[0].1 / 1e-8, below[0].2 / 1e-8);
    let (b2, e2) = (below[1].1 / 9e-10, below[1].2 / 9e-10);
    assert!(
        (b1 - b2).abs() < 3.0 * (e1 * e1 + e2 * e2).sqrt(),
        "Bagnold: {b1} ± {e1} vs {b2} ± {e2}"
    );
    let above = chain(0.86, &[(1e-4, 3.0), (3e-5, 2.0)]);
    // Bagnold would divide p by 11 here; a yield stress keeps it within 2×.
    assert!(
        above[1].1 > 0.5 * above[0].1,
        "p fell like a fluid: {above:?}"
    );
}
