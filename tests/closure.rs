//! The closure test proves it can fail: on a small design, honest errors
//! give a 1σ coverage inside its binomial band and errors deliberately
//! halved give one outside it; the campaigns are the same for any thread
//! count; and the in-memory analysis is the pipeline's own (a scratch store
//! run of one campaign gives the same Table I, byte for byte).

use std::path::Path;

use jamming::analysis::table1::Param;
use jamming::closure::{self, Design, Estimates, Noise, Settings, summary};
use jamming::forecast::Calibration;
use jamming::pipeline::config::Config;

/// A small design: 10 φ across φ_J, four rates, one fit window of each
/// model and observable (|x| ≤ 1 takes every point at γ̇ ≤ 10⁻⁴). N =
/// 65536 makes the point errors small enough for the corrected fit of σ to
/// be linear over them (at N = 1024 its Fisher errors under-cover: 1σ
/// coverage ≈ 0.55, the realised scatter twice the stated error), so honest
/// errors must close there.
const PRESET: &str = r#"
[preset.closure_test.campaign]
sample_every = 2e-3

[preset.closure_test.campaign.strain]
phi_j = 0.8433
reference_gdot = 1e-5
far = 2.0
near = 4.0
exponent = 0.3
width = 0.004
min = 1.0
max = 8.0
first_min = 2.0

[[preset.closure_test.campaign.group]]
n = [65536]
phi_linspace = [0.834, 0.852, 10]
gdot = [1e-4, 4e-5, 1e-5, 4e-6]

[preset.closure_test.fits]
gdot_max = [1e-4]
x_max = [1.0]
phi_min = 0.834
phi_max = 0.852
"#;

fn config() -> Config {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipeline.toml");
    let text = std::fs::read_to_string(&root).expect("pipeline.toml") + PRESET;
    Config::from_str(&text, &root, Some("closure_test")).expect("test preset")
}

fn design(config: &Config) -> Design {
    Design::new(config, &Calibration::shipped().expect("calibration")).expect("design")
}

fn settings(campaigns: usize) -> Settings {
    Settings {
        campaigns,
        seed: 5,
        noise: Noise {
            // Honest: the drawn noise is the stated error.
            scatter_ratio: 1.0,
            p_sigma_corr: 0.88,
            stated_scale: 1.0,
        },
    }
}

/// The campaigns' estimates with every error of every estimate multiplied
/// by `k` (the stated errors deliberately wrong; the fits are the same).
fn scaled(c: &[Estimates], k: f64) -> Vec<Estimates> {
    c.iter()
        .map(|e| {
            let mut e = e.clone();
            for v in e.table1.values.iter_mut() {
                v.err *= k;
            }
            for w in &mut e.windows {
                for v in w.values.iter_mut() {
                    v.err *= k;
                }
            }
            e
        })
        .collect()
}

fn window_row<'r>(rows: &'r [closure::Row], obs: &str, param: Param) -> &'r closure::Row {
    rows.iter()
        .find(|r| {
            r.scope == "window" && r.model == "corrected" && r.observable == obs && r.param == param
        })
        .expect("window row")
}

/// 60 campaigns: the binomial standard error of a 1σ coverage at 0.683 is
/// 0.060, so the band (±2 of them, 0.56–0.80) holds honest errors with
/// 95 % probability per quantity, and a halved error (expected coverage
/// P(|z| ≤ ½) = 0.38) falls outside it with probability > 0.99. The
/// corrected window of σ, φ_J, q and 1/zν: the quantities Table I's
/// exponents rest on. (The corrected fit of p on this design stops at a
/// local minimum, ω/z ≈ 0.2 with a χ² above the truth's: a finding the
/// closure reports, not the closure's own test.) The seed is fixed, so the
/// outcome is too; the margins say it is not luck of that seed.
#[test]
fn honest_errors_cover_and_halved_errors_do_not() {
    let cfg = config();
    let d = design(&cfg);
    let s = settings(60);
    let campaigns = closure::run(&cfg, &d, &s).expect("closure");
    let honest = closure::summarise(&d, &campaigns);
    let halved = closure::summarise(&d, &scaled(&campaigns, 0.5));
    for obs in ["sigma"] {
        for param in [Param::PhiJ, Param::Q, Param::InvZnu] {
            let h = window_row(&honest, obs, param);
            assert!(
                h.stats.n >= 50,
                "{obs} {param:?}: only {} ok windows",
                h.stats.n
            );
            assert!(
                summary::within_band(h.stats.cover1, h.stats.n, 1, 2.0),
                "{obs} {param:?}: honest 1σ coverage {} of {} outside the band",
                h.stats.cover1,
                h.stats.n
            );
            let w = window_row(&halved, obs, param);
            assert!(
                !summary::within_band(w.stats.cover1, w.stats.n, 1, 2.0),
                "{obs} {param:?}: halved errors still cover ({})",
                w.stats.cover1
            );
            // The realised scatter agrees with the forecast's Fisher error
            // to the precision 60 campaigns give an sd (±9 %) plus the
            // fits' nonlinearity: within a factor 1.5.
            let ratio = h.stats.value_sd / h.forecast_err;
            assert!(
                (0.67..1.5).contains(&ratio),
                "{obs} {param:?}: scatter/forecast {ratio}"
            );
        }
    }
}

/// The same campaigns on one thread and on two: bit-identical estimates.
#[test]
fn campaigns_do_not_depend_on_the_thread_count() {
    let cfg = config();
    let d = design(&cfg);
    let s = settings(3);
    let on = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("pool")
            .install(|| closure::run(&cfg, &d, &s).expect("closure"))
    };
    let one = on(1);
    let two = on(2);
    assert_eq!(format!("{one:?}"), format!("{two:?}"));
    // And a different seed gives different campaigns.
    let other = closure::run(&cfg, &d, &Settings { seed: 6, ..s }).expect("closure");
    assert_ne!(format!("{one:?}"), format!("{other:?}"));
}

/// One campaign through `jamming run`'s own path (its averages as a CSV
/// `[source]`, imported into a scratch store, every stage run by the
/// runner) gives the Table I and the fit tables the in-memory analysis
/// gives, byte for byte.
#[test]
fn in_memory_analysis_is_the_pipeline_run() {
    use jamming::pipeline::{Options, Runner, Silent};
    let cfg = config();
    let d = design(&cfg);
    let rows = closure::synth::draw(&d.points, &settings(1).noise, 5, 0);
    let mem = closure::analyse::stage_tables(&cfg, &rows).expect("analysis");
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("averages.csv");
    let avg = &mem["averages"][0];
    std::fs::write(&csv, avg.to_csv()).expect("csv");
    let mut store_cfg = cfg.clone();
    store_cfg.chains.clear();
    store_cfg.source = Some(csv);
    let store = jamming::store::Store::open(dir.path().join("store"));
    let reports = dir.path().join("reports");
    let opts = Options {
        threads: 2,
        reports: reports.clone(),
    };
    Runner::new(&store, &store_cfg, opts, &Silent)
        .run_all()
        .expect("pipeline run");
    for stage in ["fits_plain", "fits_corrected", "stability", "table1"] {
        let file = std::fs::read_to_string(reports.join("tables").join(format!("{stage}.csv")))
            .expect("exported table");
        assert_eq!(file, mem[stage][0].to_csv(), "{stage} differs");
    }
    // Every window Table I pooled was traced to the points it fitted, so
    // its error is the pooled mean's, not the median-window fallback.
    let t1 = &mem["table1"][0];
    let rule = &t1.str("rule").expect("rule")[0];
    assert!(rule.contains("shared points"), "{rule}");
    assert!(!rule.contains("median window error"), "{rule}");
}

#[test]
fn a_presets_widening_is_known_to_its_closure() {
    // The closure test preset with a widening of its own: the design reads
    // the factors back (what the closure's widening section multiplies its
    // measured factors by), 1 where none is given.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipeline.toml");
    let text = std::fs::read_to_string(&root).expect("pipeline.toml")
        + PRESET
        + "\n[preset.closure_test.table1]\nclosure_widen = { q = 1.25 }\n";
    let widened = Config::from_str(&text, &root, Some("closure_test")).expect("preset");
    let d = design(&widened);
    assert_eq!(
        d.applied_widen[Param::Q as usize].to_bits(),
        1.25f64.to_bits()
    );
    assert_eq!(
        d.applied_widen[Param::PhiJ as usize].to_bits(),
        1f64.to_bits()
    );
    // Deliberately without: every factor 1.
    assert!(
        design(&config())
            .applied_widen
            .iter()
            .all(|w| w.to_bits() == 1f64.to_bits())
    );
}
