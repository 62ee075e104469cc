//! The chain hand-off in the hard-core regime (slow: set
//! JAMMING_SLOW_TESTS=1; ≈ 1.1e9 particle-steps, under a minute on one
//! idle core). Prints the numbers for the record.

use jamming_sim::{Configuration, Init, Length, Model, RunSpec, Simulation, StatePoint};

/// Mean and standard error of p/γ̇² over the last 80 % of a run, from 8
/// block means (each block ≥ 0.1 strain, longer than the correlation
/// strain of p at φ = 0.80, so the blocks are close to independent), the
/// mean over the first 20 % (the transient the trim drops), and the end.
fn bagnold(c: Configuration, gdot: f64, strain: f64) -> (f64, f64, f64, Configuration) {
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
    let (head, kept) = p.split_at(p.len() / 5);
    let head = head.iter().sum::<f64>() / head.len() as f64 / (gdot * gdot);
    let m = kept.len() / 8;
    let b: Vec<f64> = (0..8)
        .map(|k| kept[k * m..(k + 1) * m].iter().sum::<f64>() / m as f64 / (gdot * gdot))
        .collect();
    let mean = b.iter().sum::<f64>() / 8.0;
    let var = b.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / 7.0;
    (mean, (var / 8.0).sqrt(), head, sim.configuration())
}

/// B_p = p/γ̇² at φ = 0.80, N = 512 (hard-core regime: B_p does not depend
/// on γ̇) along a chain 1e-3 → 1e-4 → 1e-5 (strains 1, 2, 1; the laptop's
/// strain at 1e-5): the kept parts at 1e-4 and 1e-5 agree within 3
/// combined errors. Handed on with the old profile instead, the first 20 %
/// of the 1e-5 run sits far above (measured along the laptop chain: ≈ 1500
/// against ≈ 130 handed on), the transient the hand-off removes.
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
            gdot: 1e-3,
        },
        Init::Random { seed: 2 },
        Length::Steps(0),
    );
    let start = Simulation::new(first).expect("valid").configuration();
    let (_, _, _, mut c) = bagnold(start, 1e-3, 1.0);
    c.hand_off(1e-4);
    let (b1, e1, _, end) = bagnold(c, 1e-4, 2.0);
    let mut handed = end.clone();
    handed.hand_off(1e-5);
    let (b2, e2, head2, _) = bagnold(handed, 1e-5, 1.0);
    let (_, _, head_raw, _) = bagnold(end, 1e-5, 0.2);
    eprintln!(
        "B_p: 1e-4 {b1:.1} ± {e1:.1}; 1e-5 handed on {b2:.1} ± {e2:.1} (first 20 %: {head2:.0}, as is: {head_raw:.0})"
    );
    let comb = (e1 * e1 + e2 * e2).sqrt();
    assert!(
        (b1 - b2).abs() < 3.0 * comb,
        "hand-off: {b1} ± {e1} vs {b2} ± {e2}"
    );
    assert!(
        head_raw > 3.0 * head2,
        "without the hand-off the transient should show: {head_raw} vs {head2}"
    );
}
