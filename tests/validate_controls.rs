//! `jamming validate --controls`: a toy controls campaign (two Δt presets,
//! three seeds) run through `jamming exec` as `run.sh` does, then read
//! back into the tables, figure and README; and its bad inputs.

// The shared harness has helpers this file does not need.
mod common;

use std::process::Output;

use common::{BIN, env};

fn jam(args: &[&str]) -> Output {
    std::process::Command::new(BIN)
        .args(args)
        .output()
        .expect("run jamming")
}

fn ok(args: &[&str]) -> Output {
    let o = jam(args);
    assert!(
        o.status.success(),
        "jamming {args:?}: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

const CAMPAIGN: &str = "\
[campaign]
seeds = [1, 2, 3]
sample_every = 2e-3
[campaign.strain]
reference_gdot = 1e-2
far = 0.2
near = 0.2
exponent = 0.0
min = 0.1
max = 0.2
first_min = 0.2
# The default fit window lies below these rates: the config refuses it.
[fits]
phi_min = 0.83
phi_max = 0.85
gdot_max = [2e-2]
[preset.dt0p1.model]
dt = 0.1
[[preset.dt0p1.campaign.group]]
n = [16]
phi = [0.84]
gdot = [2e-2, 1e-2]
[preset.dt0p05.model]
dt = 0.05
[[preset.dt0p05.campaign.group]]
n = [16]
phi = [0.84]
gdot = [2e-2, 1e-2]
";

#[test]
fn controls_tables_from_a_toy_campaign_and_a_kept_hand_written_reading() {
    let e = env();
    let config = e.dir.join("controls.toml");
    std::fs::write(&config, CAMPAIGN).expect("write config");
    let (c, st) = (
        config.to_str().expect("utf-8"),
        e.store.to_str().expect("utf-8"),
    );
    for preset in ["dt0p1", "dt0p05"] {
        let mut args = vec![
            "--threads",
            "1",
            "--store",
            st,
            "exec",
            "--config",
            c,
            "--preset",
            preset,
        ];
        let targets: Vec<String> = (1..=3)
            .map(|s| format!("chain/N=16/phi=0.84/seed={s}"))
            .collect();
        for t in &targets {
            args.extend(["--target", t.as_str()]);
        }
        ok(&args);
    }
    let out = e.dir.join("out");
    let o = out.to_str().expect("utf-8");
    let args = [
        "validate",
        "--controls",
        st,
        "--controls-config",
        c,
        "--out",
        o,
    ];
    let stdout = String::from_utf8_lossy(&ok(&args).stdout).to_string();
    // 2 γ̇ × 2 Δt × 3 seeds, all stored.
    assert!(stdout.contains("12 stored runs"), "{stdout}");
    assert!(stdout.contains("0 still to run"), "{stdout}");
    let points = std::fs::read_to_string(out.join("controls.csv")).expect("points");
    assert_eq!(points.lines().count(), 1 + 4, "{points}");
    let head: Vec<&str> = points.lines().next().expect("header").split(',').collect();
    for col in ["seeds", "p_err", "p_ratio", "mu_ratio", "corr_p_sigma"] {
        assert!(head.contains(&col), "{col} missing: {head:?}");
    }
    let seeds = head.iter().position(|h| *h == "seeds").expect("seeds");
    assert!(
        points
            .lines()
            .skip(1)
            .all(|l| l.split(',').nth(seeds) == Some("3")),
        "{points}"
    );
    // Two state points × (p, σ, μ), each with Δt = 0.1 and 0.05.
    let bias = std::fs::read_to_string(out.join("controls_dt_bias.csv")).expect("bias");
    assert_eq!(bias.lines().count(), 1 + 6, "{bias}");
    assert!(out.join("controls.svg").is_file() && out.join("controls.png").is_file());
    assert!(out.join("controls_size.svg").is_file() && out.join("controls_size.png").is_file());
    let readme = out.join("README.md");
    let text = std::fs::read_to_string(&readme).expect("readme");
    assert!(text.contains("## Reading (generated)"), "{text}");
    assert!(text.contains("- N = 16, φ = 0.84, γ̇ = 1e-2: p "), "{text}");
    // No machine path of this test in the README: the store is STORE.
    assert!(!text.contains(st), "{text}");
    // What is written below the marker survives a regeneration.
    std::fs::write(&readme, format!("{text}\nHand-written line.\n")).expect("append");
    ok(&args);
    let again = std::fs::read_to_string(&readme).expect("readme");
    assert!(again.ends_with("\nHand-written line.\n"), "{again}");
    assert_eq!(again.matches("Hand-written line.").count(), 1);
}

#[test]
fn controls_bad_inputs_exit_2_and_name_what_is_wrong() {
    let e = env();
    let missing = e.dir.join("no-such-store");
    let config = e.dir.join("controls.toml");
    std::fs::write(&config, CAMPAIGN).expect("write config");
    let c = config.to_str().expect("utf-8");
    let o = jam(&[
        "validate",
        "--controls",
        missing.to_str().expect("utf-8"),
        "--controls-config",
        c,
        "--out",
        e.dir.join("out").to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--controls") && err.contains("no-such-store"),
        "{err}"
    );
    // A campaign file without presets.
    std::fs::write(&config, "[campaign]\nseeds = [1]\n").expect("write");
    std::fs::create_dir_all(&e.store).expect("store dir");
    let o = jam(&[
        "validate",
        "--controls",
        e.store.to_str().expect("utf-8"),
        "--controls-config",
        c,
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("controls.toml") && err.contains("no presets"),
        "{err}"
    );
}
