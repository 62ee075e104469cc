//! The speed target: the default window grid (8 γ̇_max × 4 x_max),
//! both models, both observables, in under 10 s on 2 cores. Input: synthetic
//! averages from the corrected model with 1 % noise on a paper-like grid
//! (γ̇ 1e-4 … 2e-8, φ 0.838 … 0.846, fine near φ_J), generated
//! deterministically here so every run measures the same work.

use criterion::{Criterion, criterion_group, criterion_main};
use jamming_analysis::average::Observable;
use jamming_analysis::fit::model::{Corrected, DataPoint, ScalingModel};
use jamming_analysis::fit::scan::{ScanSettings, scan_corrected, scan_plain};

const TRUTH: [f64; 13] = [
    0.8434, 0.38, 0.32, 0.35, 0.5, 3.0, 1.0, -0.5, 0.2, 10.0, 1.0, 0.5, 0.1,
];
const GDOTS: [f64; 12] = [
    1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6, 5e-7, 2e-7, 1e-7, 5e-8, 2e-8,
];

fn data(seed: u64, scale: f64) -> Vec<DataPoint> {
    let mut state = seed;
    let mut uniform = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (((z ^ (z >> 31)) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let mut phis: Vec<f64> = (0..=16).map(|k| 0.838 + 0.0005 * f64::from(k)).collect();
    phis.extend((0..=30).map(|k| 0.842 + 0.0001 * f64::from(k)));
    phis.sort_by(f64::total_cmp);
    phis.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let mut g = vec![0.0; TRUTH.len()];
    let mut out = Vec::new();
    for &gdot in &GDOTS {
        for &phi in &phis {
            if Corrected.scaling_x(&TRUTH, phi, gdot).abs() > 1.0 {
                continue;
            }
            let f = Corrected.eval(&TRUTH, phi, gdot, &mut g) * scale;
            let n = (-2.0 * uniform().ln()).sqrt() * (2.0 * std::f64::consts::PI * uniform()).cos();
            out.push(DataPoint {
                phi,
                gdot,
                y: f * (1.0 + 0.01 * n),
                err: 0.01 * f,
            });
        }
    }
    out
}

fn full_grid(c: &mut Criterion) {
    let settings = ScanSettings::default();
    // σ is p scaled down, as μ ≈ 0.1 in the paper.
    let sets = [
        (Observable::P, data(1, 1.0)),
        (Observable::Sigma, data(2, 0.1)),
    ];
    let mut group = c.benchmark_group("fits");
    group.sample_size(10);
    group.bench_function("plain_only_default_grid_both_observables", |b| {
        b.iter(|| {
            for (obs, pts) in &sets {
                std::hint::black_box(scan_plain(pts, *obs, &settings));
            }
        });
    });
    group.bench_function("plain_and_corrected_default_grid_both_observables", |b| {
        b.iter(|| {
            for (obs, pts) in &sets {
                let plain = scan_plain(pts, *obs, &settings);
                std::hint::black_box(scan_corrected(pts, *obs, &plain, &settings));
            }
        });
    });
    group.finish();
}

criterion_group!(benches, full_grid);
criterion_main!(benches);
