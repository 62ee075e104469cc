//! The chain hand-off in the hard-core regime (slow: set
//! JAMMING_SLOW_TESTS=1; ≈ 1.1e9 particle-steps, under a minute on one
//! idle core). Prints the numbers for the record.

use jamming_sim::{Configuration, Init, Length, Model, RunSpec, Simulation, StatePoint};

/// Mean and standard error of p/γ̇² over the last 80 % of a run, from 8
/// block means (each block ≥ 0.1 strain, longer than the correlation
/// strain of p at φ = 0.80, so the blocks are close to independent).
fn bagnold(c: Configuration, gdot: f64, strain: f64) -> (f64, f64, Configuration) {
    let spec = RunSpec::new(
        Model::default(),
        StatePoint {
            n: 512,
            phi: 0.80,
            gdot,
        },
        Init::From(c),
        Length::Strain(strain),
    );
    let mut sim = Simulation::new(spec).expect("valid");
    while !sim.advance(1_000_000) {}
    let p = sim.samples().pressure();
    let kept = &p[p.len() / 5..];
    let m = kept.len() / 8;
    let b: Vec<f64> = (0..8)
        .map(|k| kept[k * m..(k + 1) * m].iter().sum::<f64>() / m as f64 / (gdot * gdot))
        .collect();
    let mean = b.iter().sum::<f64>() / 8.0;
    let var = b.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / 7.0;
    (mean, (var / 8.0).sqrt(), sim.configuration())
}

/// B_p = p/γ̇² at φ = 0.80, N = 512 (hard-core regime: B_p does not depend
/// on γ̇) is the same at 1e-4 and, chained, at 1e-5 after a strain-1 run
/// (the laptop's), within 3 combined errors. Handed on with the old
/// profile, the 1e-5 run is still far from it: without the hand-off the
/// issue measured 234 against ≈ 80.
#[test]
fn slow_bagnold_is_flat_across_a_chained_rate_drop() {
    if std::env::var("JAMMING_SLOW_TESTS").as_deref() != Ok("1") {
        return;
    }
    let first = RunSpec::new(
        Model::default(),
        StatePoint {
            n: 512,
            phi: 0.80,
            gdot: 1e-4,
        },
        Init::Random { seed: 2 },
        Length::Steps(0),
    );
    let start = Simulation::new(first).expect("valid").configuration();
    let (b1, e1, end) = bagnold(start, 1e-4, 2.0);
    let mut handed = end.clone();
    handed.hand_off(1e-5);
    let (b2, e2, _) = bagnold(handed, 1e-5, 1.0);
    let (b_raw, e_raw, _) = bagnold(end, 1e-5, 1.0);
    eprintln!(
        "B_p: 1e-4 {b1:.1} ± {e1:.1}; 1e-5 handed on {b2:.1} ± {e2:.1}; as is {b_raw:.1} ± {e_raw:.1}"
    );
    let comb = (e1 * e1 + e2 * e2).sqrt();
    assert!(
        (b1 - b2).abs() < 3.0 * comb,
        "hand-off: {b1} ± {e1} vs {b2} ± {e2}"
    );
    assert!(
        b_raw - b1 > 3.0 * (e1 * e1 + e_raw * e_raw).sqrt(),
        "without the hand-off the transient should show: {b_raw} ± {e_raw} vs {b1} ± {e1}"
    );
}
