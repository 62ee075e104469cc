//! The user's workflow at the command line (issue 15): `--explain` with its
//! reasons, in the plan and in the run log; `--json`, `--quiet`; `presets`;
//! `status` and `store` from the store alone; `store ls` columns and a
//! closed stdout; the Slurm dry run; `init`. Exact outputs are asserted,
//! with runs of whitespace collapsed where a column is padded.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use jamming::store::Store;

mod common;
use common::{BIN, Env, env, good, root};

/// Runs of whitespace as one space, per line, trimmed.
fn squash(s: &str) -> Vec<String> {
    s.lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>().join(" "))
        .collect()
}

/// The first of `lines` that starts with `prefix`; a failure names it and
/// shows the whole output `out`.
fn line_starting(lines: &[String], prefix: &str, out: &str) -> String {
    lines
        .iter()
        .find(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("no line starting `{prefix}` in:\n{out}"))
        .clone()
}

impl Env {
    fn cmd(&self, args: &[&str]) -> Command {
        let mut c = Command::new(BIN);
        c.arg("--store")
            .arg(&self.store)
            .arg("--reports")
            .arg(&self.reports)
            .args(args)
            .current_dir(&self.dir)
            .stdin(Stdio::null());
        c
    }

    fn jam(&self, args: &[&str]) -> Output {
        self.cmd(args).output().expect("run jamming")
    }

    fn ok(&self, args: &[&str]) -> String {
        let o = self.jam(args);
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(
            o.status.success(),
            "jamming {args:?} failed ({:?}):\n{out}\n{}",
            o.status.code(),
            String::from_utf8_lossy(&o.stderr)
        );
        out
    }

    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.dir.join(name);
        std::fs::write(&p, text).expect("write config");
        p
    }
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8")
}

fn tiny() -> String {
    std::fs::read_to_string(good("tiny.toml")).expect("tiny.toml")
}

#[test]
fn explain_says_new_changed_setting_upstream_removed_and_identical() {
    let e = env();
    let c0 = e.write("c0.toml", &tiny());
    // A fresh store: every run is new; later runs of a chain wait.
    let dry = squash(&e.ok(&["run", "--config", s(&c0), "--dry-run", "--explain"]));
    assert!(
        dry.contains(&"explain: 0 cached stage runs reused; the others:".to_string()),
        "{dry:?}"
    );
    assert!(
        dry.contains(&"to run simulate N=16 phi=0.82 gdot=1e-3 seed=1 new: no earlier output of this run in the store".to_string()),
        "{dry:?}"
    );
    assert!(
        dry.contains(&"pending simulate N=16 phi=0.84 gdot=1e-4 seed=1 new: no earlier output of this run in the store".to_string()),
        "{dry:?}"
    );
    e.ok(&["run", "--config", s(&c0)]);

    // One strain changed: that run says which setting, its dependents wait.
    let c1 = e.write(
        "c1.toml",
        &format!(
            "{}\n[[campaign.override]]\nphi = 0.82\ngdot = 3e-4\nstrain = 0.35\n",
            tiny()
        ),
    );
    let dry = squash(&e.ok(&["run", "--config", s(&c1), "--dry-run", "--explain"]));
    let want = [
        "to run simulate N=16 phi=0.82 gdot=3e-4 seed=1 changed setting: strain 0.3 -> 0.35",
        "pending trim N=16 phi=0.82 gdot=3e-4 seed=1 upstream changed: waits for an upstream run",
        "pending simulate N=16 phi=0.82 gdot=1e-4 seed=1 upstream changed: waits for an upstream run",
        "pending averages - upstream changed: waits for an upstream run",
    ];
    for w in want {
        assert!(dry.contains(&w.to_string()), "`{w}` not in {dry:#?}");
    }
    // 2 + 1 simulate and trim runs cached on the other chain and before.
    assert!(
        dry.contains(&"explain: 8 cached stage runs reused; the others:".to_string()),
        "{dry:#?}"
    );
    // The run: what ran and why, in the output and in the run log.
    let log0 = Store::open(&e.store).read_log().expect("log").len();
    let out = squash(&e.ok(&["run", "--config", s(&c1), "--explain"]));
    assert!(
        out.contains(
            &"ran simulate N=16 phi=0.82 gdot=3e-4 seed=1 changed setting: strain 0.3 -> 0.35"
                .to_string()
        ),
        "{out:#?}"
    );
    let log = Store::open(&e.store).read_log().expect("log");
    let ev = log[log0..]
        .iter()
        .find(|x| x.event == "ran" && x.stage == "simulate")
        .expect("a simulate ran");
    assert_eq!(ev.label, "N=16 phi=0.82 gdot=3e-4 seed=1");
    assert_eq!(ev.reason, "changed setting: strain 0.3 -> 0.35");

    // A removed trim output: recomputed bit-identically, so everything
    // downstream is reused after an identical recomputation.
    let store = Store::open(&e.store);
    let trim = store
        .list()
        .expect("ls")
        .into_iter()
        .find(|x| {
            x.stage == "trim"
                && store.provenance("trim", &x.key).is_ok_and(|p| {
                    p.inputs.iter().any(|i| {
                        i.key.as_ref().is_some_and(|ik| {
                            store.provenance("simulate", ik).is_ok_and(|sp| {
                                sp.params.get("phi").and_then(serde_json::Value::as_f64)
                                    == Some(0.84)
                                    && sp.params.get("gdot").and_then(serde_json::Value::as_f64)
                                        == Some(1e-4)
                            })
                        })
                    })
                })
        })
        .expect("the trim of phi=0.84 gdot=1e-4");
    std::fs::remove_file(&trim.path).expect("rm");
    let dry = squash(&e.ok(&["run", "--config", s(&c1), "--dry-run", "--explain"]));
    assert!(
        dry.contains(&"to run trim N=16 phi=0.84 gdot=1e-4 seed=1 removed: its output was in the store and is gone".to_string()),
        "{dry:#?}"
    );
    let out = squash(&e.ok(&["run", "--config", s(&c1), "--explain"]));
    let stages = out
        .iter()
        .filter(|l| l.starts_with("reused ") && l.ends_with("reused: its recomputed input came out identical, so its output was already stored"))
        .count();
    // averages and every registry stage downstream of it.
    let registry = out
        .iter()
        .find(|l| l.starts_with("ran 1 stage runs; "))
        .unwrap_or_else(|| panic!("no summary in {out:#?}"));
    assert_eq!(
        registry,
        &format!("ran 1 stage runs; {stages} skipped after an identical recomputation:"),
        "{out:#?}"
    );
    assert!(stages >= 5, "{out:#?}");
    assert!(
        out.contains(&"ran trim N=16 phi=0.84 gdot=1e-4 seed=1 removed: its output was in the store and is gone".to_string()),
        "{out:#?}"
    );
    assert!(
        out.contains(&"reused averages - reused: its recomputed input came out identical, so its output was already stored".to_string()),
        "{out:#?}"
    );
}

#[test]
fn a_pending_run_names_the_input_that_changed_when_it_runs() {
    let e = env();
    let c0 = e.write("c0.toml", &tiny());
    e.ok(&["run", "--config", s(&c0)]);
    // One strain of the φ = 0.84 chain changed: at plan time its
    // dependents can only wait; when they run, their inputs are known and
    // the output and the run log name the one that changed.
    let c1 = e.write(
        "c1.toml",
        &format!(
            "{}\n[[campaign.override]]\nphi = 0.84\ngdot = 3e-4\nstrain = 0.35\n",
            tiny()
        ),
    );
    let log0 = Store::open(&e.store).read_log().expect("log").len();
    let out = squash(&e.ok(&["run", "--config", s(&c1), "--explain"]));
    let want = [
        // The plan, before the run.
        "pending trim N=16 phi=0.84 gdot=3e-4 seed=1 upstream changed: waits for an upstream run",
        "pending averages - upstream changed: waits for an upstream run",
        // What ran, after it.
        "ran simulate N=16 phi=0.84 gdot=3e-4 seed=1 changed setting: strain 0.3 -> 0.35",
        "ran trim N=16 phi=0.84 gdot=3e-4 seed=1 upstream changed: series",
        "ran simulate N=16 phi=0.84 gdot=1e-4 seed=1 upstream changed: previous",
        "ran trim N=16 phi=0.84 gdot=1e-4 seed=1 upstream changed: series",
        "ran averages - upstream changed: trim N=16 phi=0.84 gdot=3e-4 seed=1, trim N=16 phi=0.84 gdot=1e-4 seed=1",
        "ran fits_plain - upstream changed: averages",
    ];
    for w in want {
        assert!(out.contains(&w.to_string()), "`{w}` not in {out:#?}");
    }
    assert!(
        !out.iter()
            .any(|l| l.starts_with("ran ") && l.ends_with("waits for an upstream run")),
        "{out:#?}"
    );
    let log = Store::open(&e.store).read_log().expect("log");
    let reason = |stage: &str, label: &str| {
        log[log0..]
            .iter()
            .find(|x| x.event == "ran" && x.stage == stage && x.label == label)
            .map(|x| x.reason.clone())
            .unwrap_or_else(|| panic!("no `ran {stage} {label}` in the log"))
    };
    assert_eq!(
        reason("trim", "N=16 phi=0.84 gdot=1e-4 seed=1"),
        "upstream changed: series"
    );
    assert_eq!(
        reason("simulate", "N=16 phi=0.84 gdot=1e-4 seed=1"),
        "upstream changed: previous"
    );
    assert_eq!(reason("fits_plain", ""), "upstream changed: averages");
}

#[test]
fn a_stale_by_code_output_is_explained_in_the_dry_run() {
    let e = env();
    let c0 = good("tiny.toml");
    e.ok(&["run", "--config", s(&c0)]);
    let store = Store::open(&e.store);
    let entry = store
        .list()
        .expect("ls")
        .into_iter()
        .find(|x| x.stage == "averages")
        .expect("averages");
    // Another build's output: same content, other source hash, no manifest
    // (the store checks such a file by decoding it).
    let (table, mut prov) = jamming::store::parquet::read(&entry.path).expect("read");
    prov.source_hash = "0000000000000000".into();
    let bytes = jamming::store::parquet::encode(&table, &prov).expect("encode");
    jamming::store::atomic::write_atomic(&entry.path, &bytes).expect("write");
    std::fs::remove_file(store.manifest_path(&entry.stage, &entry.key)).expect("rm manifest");
    let dry = squash(&e.ok(&["run", "--config", s(&c0), "--dry-run", "--explain"]));
    let explained: Vec<&String> = dry
        .iter()
        .skip_while(|l| !l.starts_with("explain: "))
        .collect();
    // 6 simulate + 6 trim + 8 registry stages cached; only averages is not.
    assert_eq!(
        explained[..2],
        [
            "explain: 20 cached stage runs reused; the others:",
            "stale averages 6 runs stale by code: made by other source; kept, not rerun",
        ],
        "{dry:#?}"
    );
    assert!(explained[2].starts_with("throughput: "), "{dry:#?}");
}

#[test]
fn an_analysis_setting_names_its_key_and_quiet_prints_nothing() {
    let e = env();
    let c0 = e.write("c0.toml", &tiny());
    let quiet = e.jam(&["run", "--config", s(&c0), "--quiet"]);
    assert!(quiet.status.success());
    assert_eq!(
        String::from_utf8_lossy(&quiet.stdout),
        "",
        "--quiet printed"
    );
    let c1 = e.write("c1.toml", &format!("{}\n[trim]\nfraction = 0.3\n", tiny()));
    let dry = squash(&e.ok(&["run", "--config", s(&c1), "--dry-run", "--explain"]));
    assert!(
        dry.contains(
            &"to run trim N=16 phi=0.84 gdot=3e-4 seed=1 changed setting: fraction 0.2 -> 0.3"
                .to_string()
        ),
        "{dry:#?}"
    );
}

#[test]
fn json_for_the_dry_run_status_and_store_ls() {
    let e = env();
    let c0 = good("tiny.toml");
    let plan: serde_json::Value =
        serde_json::from_str(&e.ok(&["run", "--config", s(&c0), "--dry-run", "--json"]))
            .expect("dry-run JSON");
    assert_eq!(plan["counts"]["simulate"]["to_run"], 2);
    assert_eq!(plan["counts"]["simulate"]["pending"], 4);
    // 2 chains × (3000 + 10000 + 30000 steps) × N = 16.
    assert_eq!(plan["particle_steps_to_run"], 2 * 43_000 * 16);
    assert_eq!(plan["items"][0]["reason"], "new");
    assert_eq!(plan["items"][0]["label"], "N=16 phi=0.82 gdot=1e-3 seed=1");
    e.ok(&["run", "--config", s(&c0), "--quiet"]);
    let st: serde_json::Value =
        serde_json::from_str(&e.ok(&["status", "--config", s(&c0), "--json"])).expect("status");
    assert_eq!(st["plan"]["counts"]["simulate"]["cached"], 6);
    assert_eq!(st["store"]["stages"]["simulate"]["artefacts"], 6);
    let ls: serde_json::Value =
        serde_json::from_str(&e.ok(&["store", "ls", "--stage", "trim", "--json"])).expect("ls");
    let rows = ls.as_array().expect("array");
    assert_eq!(rows.len(), 6, "{ls}");
    let mut points: Vec<(f64, f64, u64, f64)> = rows
        .iter()
        .map(|r| {
            assert_eq!(r["stage"], "trim");
            (
                r["phi"].as_f64().expect("phi"),
                r["gdot"].as_f64().expect("gdot"),
                r["N"].as_u64().expect("N"),
                r["strain"].as_f64().expect("strain"),
            )
        })
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut want = Vec::new();
    for phi in [0.82, 0.84] {
        for gdot in [1e-4, 3e-4, 1e-3] {
            want.push((phi, gdot, 16, 0.3));
        }
    }
    // Parsed back from the recorded parameters: the config's literals.
    assert_eq!(format!("{points:?}"), format!("{want:?}"));
    // Text: the same columns; an unknown stage lists nothing and says so.
    let text = e.ok(&["store", "ls", "--stage", "simulate"]);
    // A header, then two files per run (series, configuration), in key
    // order.
    assert_eq!(text.lines().count(), 1 + 12, "{text}");
    assert!(text.starts_with("stage "), "{text}");
    let cols: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert!(
        cols.iter().all(|c| c[0] == "simulate" && c.len() == 8),
        "{text}"
    );
    let hits = cols
        .iter()
        .filter(|c| c[2..6] == ["0.82", "1e-3", "16", "0.3000"])
        .count();
    assert_eq!(hits, 2, "{text}");
    let none = e.jam(&["store", "ls", "--stage", "simulat"]);
    assert!(none.status.success());
    assert_eq!(String::from_utf8_lossy(&none.stdout), "");
    assert!(
        String::from_utf8_lossy(&none.stderr).contains("no artefacts of stage `simulat` in")
            && String::from_utf8_lossy(&none.stderr).contains("(it has: averages, "),
        "{}",
        String::from_utf8_lossy(&none.stderr)
    );
}

#[test]
fn a_closed_stdout_ends_every_printing_command_quietly() {
    let e = env();
    let c0 = good("tiny.toml");
    e.ok(&["run", "--config", s(&c0), "--quiet"]);
    let pipeline = root().join("pipeline.toml");
    let commands: Vec<Vec<&str>> = vec![
        vec!["store", "ls"],
        vec!["store", "ls", "--json"],
        vec!["store", "verify"],
        vec!["status", "--config", s(&c0)],
        vec!["run", "--config", s(&c0), "--dry-run", "--explain"],
        vec!["presets", "--config", s(&pipeline)],
        vec!["report", "--config", s(&c0)],
    ];
    for args in commands {
        let mut child = e
            .cmd(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        // The reader goes away before the first line, as `| head -0` would.
        drop(child.stdout.take());
        let mut err = String::new();
        child
            .stderr
            .take()
            .expect("stderr")
            .read_to_string(&mut err)
            .expect("read stderr");
        let status = child.wait().expect("wait");
        assert_eq!(status.code(), Some(0), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn status_and_store_work_from_the_store_alone() {
    let e = env();
    e.ok(&["run", "--config", s(&good("tiny.toml")), "--quiet"]);
    // The working directory (e.dir) has no pipeline.toml.
    let out = e.ok(&["status"]);
    let lines = squash(&out);
    assert_eq!(
        lines[0],
        "no pipeline.toml here (give --config for the plan): the store alone"
    );
    assert!(
        lines.contains(&"simulate 6 artefacts, 0 stale by code".to_string()),
        "{out}"
    );
    let st: serde_json::Value = serde_json::from_str(&e.ok(&["status", "--json"])).expect("json");
    assert_eq!(st["plan"], serde_json::Value::Null);
    assert_eq!(st["store"]["stages"]["trim"]["artefacts"], 6);
    let o = e.jam(&["status", "--preset", "smoke"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--preset needs a campaign file"));
    // An explicit file that is missing is an error, not the store view.
    let o = e.jam(&["status", "--config", "nowhere.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nowhere.toml: no such file"));
    assert!(e.ok(&["store", "verify"]).ends_with("problems\n"));
}

#[test]
fn presets_lists_the_shipped_presets_with_their_size() {
    let e = env();
    let p = root().join("pipeline.toml");
    let v: serde_json::Value =
        serde_json::from_str(&e.ok(&["presets", "--config", s(&p), "--json"])).expect("json");
    let got: Vec<(String, u64, u64, bool)> = v
        .as_array()
        .expect("array")
        .iter()
        .map(|r| {
            (
                r["name"].as_str().expect("name").to_string(),
                r["chains"].as_u64().expect("chains"),
                r["runs"].as_u64().expect("runs"),
                r["default"].as_bool().expect("default"),
            )
        })
        .collect();
    // laptop: 16 φ × 5 γ̇ + 3 φ × 6 γ̇ × 3 seeds + 5 N × 5 = 159 runs in
    // 16 + 9 + 5 chains (README); smoke:
    // 11 × 5 + 3 × 5 + 5 × 3; paper: the main grid inside the window
    // |φ − φ_J| ≤ x_cover·γ̇^{1/zν} (143 runs in 17 chains) + 6 × 12 at φ_J +
    // 4 × 10 finite size + 6 hard-core chains (33 runs).
    assert_eq!(
        got,
        vec![
            ("laptop".to_string(), 30, 159, true),
            ("paper".to_string(), 33, 288, false),
            ("smoke".to_string(), 19, 85, false),
        ]
    );
    let text = squash(&e.ok(&["presets", "--config", s(&p)]));
    assert_eq!(
        text[0],
        "preset chains runs N part-steps core-hours description"
    );
    assert!(text[1].starts_with("laptop* 30 159 128–2048 "), "{text:#?}");
    // The first sentence of each preset's comment, whole (the laptop's
    // spans two comment lines), never cut at a line end.
    assert!(
        text[1].ends_with("plus sizes 128…2048 at φ = 0.8433."),
        "{text:#?}"
    );
    assert!(
        text[3].ends_with("smoke: every stage runs, in seconds."),
        "{text:#?}"
    );
}

#[test]
fn init_writes_a_campaign_that_loads_and_never_overwrites() {
    let e = env();
    let dir = e.dir.join("mine");
    let out = e.ok(&["init", s(&dir)]);
    let file = dir.join("pipeline.toml");
    assert_eq!(
        out,
        format!(
            "wrote {}\nnext: cd {} && jamming presets && jamming run --preset small\n",
            file.display(),
            dir.display()
        )
    );
    let written = std::fs::read_to_string(&file).expect("written");
    let template = std::fs::read_to_string(root().join("src/cli/init.toml")).expect("template");
    assert_eq!(written, template);
    let v: serde_json::Value =
        serde_json::from_str(&e.ok(&["presets", "--config", s(&file), "--json"])).expect("json");
    assert_eq!(v[0]["name"], "small");
    assert_eq!(v[0]["chains"], 19);
    // The base campaign and the preset both plan.
    for args in [
        vec!["run", "--config", s(&file), "--dry-run"],
        vec![
            "run",
            "--config",
            s(&file),
            "--preset",
            "small",
            "--dry-run",
        ],
    ] {
        e.ok(&args);
    }
    let again = e.jam(&["init", s(&dir)]);
    assert_eq!(again.status.code(), Some(2));
    // The helper passes --store and --reports to every command: `init`
    // says it ignores them, then the one error.
    assert_eq!(
        String::from_utf8_lossy(&again.stderr),
        format!(
            "warning: --store has no effect on `jamming init` (ignored)\n\
             warning: --reports has no effect on `jamming init` (ignored)\n\
             error: {}: already exists; `jamming init` does not overwrite (remove it or choose another DIR)\n",
            file.display()
        )
    );
    assert_eq!(std::fs::read_to_string(&file).expect("kept"), template);
}

#[test]
fn slurm_dry_run_prices_jobs_requeues_and_the_critical_path() {
    let e = env();
    std::fs::create_dir_all(&e.store).expect("store");
    // 1e4 particle-steps per core-second at the campaign's N = 16.
    std::fs::write(
        e.store.join("bench.json"),
        r#"{"particle_steps_per_core_second": 1e4, "n": 16, "phi": 0.84, "gdot": 1e-4, "program_version": "", "created_at": 0}"#,
    )
    .expect("bench");
    let c0 = good("tiny.toml");
    let args = [
        "run",
        "--config",
        s(&c0),
        "--executor",
        "slurm",
        "--dry-run",
        "--time",
        "0:00:30",
        "--signal-lead",
        "10",
        "--cpus-per-task",
        "2",
        "--mem",
        "1G",
    ];
    let out = e.ok(&args);
    let lines = squash(&out);
    let at = lines
        .iter()
        .position(|l| l.starts_with("slurm dry run: nothing submitted ("))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        lines[at].ends_with("bundle 1, --cpus-per-task 2, --time 0:00:30, --mem 1G"),
        "{out}"
    );
    assert!(lines[at + 1].starts_with("job array 1 (jm-sim-"), "{out}");
    assert!(
        lines[at + 1].ends_with("): 2 tasks of 1 chain(s) each"),
        "{out}"
    );
    // Each chain: 43 000 steps × 16 = 688 000 particle-steps at 2 × 1e4/s
    // = 34.4 s; 40 MiB + 16 KiB memory; 2 × 450 samples × 128 B + 2 × 16
    // × 40 B × 2 ≤ 1 MiB of disk.
    assert_eq!(
        lines[at + 2],
        "expected wall per task: 0:00:34 .. 0:00:34 (limit 0:00:30); memory per task ≈ 41 MiB (estimate); disk per task ≤ 1 MiB, all tasks ≤ 1 MiB"
    );
    // 30 s − 10 s lead = 20 s usable: one requeue each.
    assert!(
        lines[at + 3].starts_with("warning: 2 of 2 tasks of jm-sim-"),
        "{out}"
    );
    assert!(
        lines[at + 3].ends_with("cannot finish within --time 0:00:30 (minus the 10 s signal lead): they checkpoint and rely on requeues (up to 1 each, ~2 min in the queue per requeue); raise --time or --cpus-per-task"),
        "{out}"
    );
    assert!(lines[at + 4].starts_with("job jm-ana-"), "{out}");
    assert!(lines[at + 4].contains("after afterok:jm-sim-"), "{out}");
    // 6 state points × 0.5 core-s + 720 kept samples at 1e5/s, on the
    // analysis job's 1 CPU (not the chains' 2).
    assert!(
        lines[at + 5].starts_with(
            "expected wall ≈ 0:00:03 at 1 CPUs (estimate: 9 stages to run, 7.200e2 kept samples, 6 state points;"
        ),
        "{out}"
    );
    assert_eq!(
        lines[at + 6],
        "done in the store: 0 units; already queued: 0"
    );
    assert_eq!(
        lines[at + 7],
        "critical path: chain N=16 φ=0.82 seed=1: 6.880e5 particle-steps ≈ 0:00:34 wall at 2 CPUs (perfect scaling assumed (2x on 2 CPUs): the store's bench.json has no serial_share), then the analysis job (≈ 0:00:03, estimate)"
    );
    // The scripts, and the same as JSON.
    let mut with = args.to_vec();
    with.push("--show-scripts");
    let out = e.ok(&with);
    assert_eq!(out.matches("---- sbatch script ----").count(), 2, "{out}");
    assert!(out.contains("#SBATCH --time=0:00:30"), "{out}");
    assert!(out.contains("#SBATCH --array=0-1"), "{out}");
    let mut js = args.to_vec();
    js.push("--json");
    let v: serde_json::Value = serde_json::from_str(&e.ok(&js)).expect("json");
    assert_eq!(v["jobs"][0]["tasks"], 2);
    assert_eq!(v["jobs"][0]["requeue_tasks"], 2);
    assert_eq!(v["jobs"][1]["kind"], "analysis");
    assert_eq!(v["critical_path"]["particle_steps"], 688_000);
    // Measured at the campaign's N: no note.
    assert!(!out.contains("note: the rate was not measured"), "{out}");
    // Measured at another N only: priced with it, and said so.
    std::fs::write(
        e.store.join("bench.json"),
        r#"{"particle_steps_per_core_second": 1e4, "n": 64, "phi": 0.84, "gdot": 1e-4, "program_version": "", "created_at": 0}"#,
    )
    .expect("bench");
    let lines = squash(&e.ok(&args));
    assert_eq!(
        lines.last().map(String::as_str),
        Some(
            format!(
                "note: the rate was not measured at the campaign's largest N = 16 (bench.json: N = 64; each chain is priced at the nearest measured N); run `jamming bench --config {}` on a compute node for a price that holds",
                c0.display()
            )
            .as_str()
        ),
        "{lines:#?}"
    );
    assert_eq!(v["serial_share"], serde_json::Value::Null);
    assert_eq!(v["warnings"].as_array().map(Vec::len), Some(1));
    // Nothing was submitted or written.
    assert!(!e.store.join("slurm").exists());
}

/// Sets every recorded `ran` of an analysis stage (not simulate or trim) in
/// the store's log to `wall_s` seconds: a known history to price with.
fn set_analysis_walls(store: &Path, wall_s: f64) {
    let path = store.join("log.jsonl");
    let text = std::fs::read_to_string(&path).expect("log");
    let mut out = String::new();
    for l in text.lines() {
        let mut v: serde_json::Value = serde_json::from_str(l).expect("log line");
        if v["event"] == "ran" && v["stage"] != "simulate" && v["stage"] != "trim" {
            v["wall_s"] = serde_json::json!(wall_s);
        }
        out.push_str(&v.to_string());
        out.push('\n');
    }
    std::fs::write(&path, out).expect("write log");
}

#[test]
fn slurm_dry_run_prices_each_n_at_its_nearest_rate_bundles_and_the_analysis() {
    let e = env();
    std::fs::create_dir_all(&e.store).expect("store");
    // Rates at N = 16 and 64; the campaign has N = 16 and 48 (nearer 64
    // by ratio: 1.33x against 3x).
    std::fs::write(
        e.store.join("bench.json"),
        r#"{"particle_steps_per_core_second": 5e3, "n": 64, "phi": 0.84, "gdot": 1e-4, "program_version": "", "created_at": 0,
            "rates": [{"n": 16, "particle_steps_per_core_second": 1e4}, {"n": 64, "particle_steps_per_core_second": 5e3}]}"#,
    )
    .expect("bench");
    let c0 = e.write("c0.toml", &tiny().replace("n = [16]", "n = [16, 48]"));
    let args = [
        "run",
        "--config",
        s(&c0),
        "--executor",
        "slurm",
        "--dry-run",
        "--cpus-per-task",
        "2",
        "--bundle",
        "2",
    ];
    let out = e.ok(&args);
    let lines = squash(&out);
    let at = lines
        .iter()
        .position(|l| l.starts_with("slurm dry run: nothing submitted ("))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        lines[at + 1].ends_with("): 2 tasks of 2 chain(s) each"),
        "{out}"
    );
    // N = 16: 688 000 particle-steps at 2 × 1e4/s = 34.4 s a chain, two
    // in a task: 68.8 s. N = 48: 2 064 000 at 2 × 5e3/s = 206.4 s a
    // chain, 412.8 s a task.
    assert!(
        lines[at + 2]
            .starts_with("expected wall per task: 0:01:09 .. 0:06:53 (limit partition default);"),
        "{out}"
    );
    // The analysis job: not the chains' --cpus-per-task, priced at
    // [cost]'s rates: 12 state points (2 φ × 3 γ̇ × 2 N) × 0.5 core-s on
    // 1 CPU, plus 4 chains × 3 runs × 150 samples × 0.8 kept = 1440
    // samples at 1e5/s: 6.01 s. Its memory: 40 MiB + 2 × 1440 × 128 B.
    assert!(lines[at + 3].starts_with("job jm-ana-"), "{out}");
    assert!(
        lines[at + 3].ends_with("; --cpus-per-task (partition default), --time (partition default) (its own: --analysis-cpus-per-task, --analysis-time)"),
        "{out}"
    );
    assert_eq!(
        lines[at + 4],
        format!(
            "expected wall ≈ 0:00:06 at 1 CPUs (estimate: 9 stages to run, 1.440e3 kept samples, 12 state points; [cost] of {}: 1.00e5 kept samples/core-s for the averages, 0.5 core-s per state point for the later stages (`jamming bench` measures the engine only)); memory ≈ 41 MiB (estimate: the program plus every run's trimmed series, twice for decoding)",
            c0.display()
        ),
        "{out}"
    );
    // The longest task, not the longest chain (206.4 s).
    assert_eq!(
        lines[at + 6],
        "critical path: an array task of 2 chains run one after another (bundle 2), N=48 φ=0.82 seed=1 + N=48 φ=0.84 seed=1: 4.128e6 particle-steps ≈ 0:06:53 wall at 2 CPUs (perfect scaling assumed (2x on 2 CPUs): the store's bench.json has no serial_share), then the analysis job (≈ 0:00:06, estimate)",
        "{out}"
    );
    assert!(
        lines[at + 7].ends_with("; each chain at the rate of the nearest measured N (N = 16, 64)"),
        "{out}"
    );
    assert_eq!(
        lines[at + 8],
        format!(
            "note: the rate was not measured at the campaign's largest N = 48 (bench.json: N = 16, 64; each chain is priced at the nearest measured N); run `jamming bench --config {}` on a compute node for a price that holds",
            c0.display()
        ),
        "{out}"
    );
    let mut js = args.to_vec();
    js.push("--json");
    let v: serde_json::Value = serde_json::from_str(&e.ok(&js)).expect("json");
    let crit = &v["critical_path"];
    assert_eq!(crit["particle_steps"], 4_128_000);
    assert_eq!(crit["chains"][0]["n"], 48);
    assert_eq!(crit["chains"][0]["rate_measured_at_n"], 64);
    assert_eq!(crit["chains"][1]["phi"], 0.84);
    assert_eq!(v["bundle"], 2);
    // 1440 × (0.3 / 2e-3) round-off: 1e-9 s is far below it and far above
    // the float error of a sum of 12 terms.
    let wall = v["jobs"][1]["wall_s_estimate"].as_f64().expect("wall");
    assert!((wall - 6.0144).abs() < 1e-9, "{wall}");
    assert_eq!(v["jobs"][1]["cpus_per_task"], serde_json::Value::Null);
    assert_eq!(v["jobs"][1]["time"], serde_json::Value::Null);

    // After a local run of the campaign, with 10 s recorded for each
    // analysis stage, one changed strain: the analysis reruns, priced by
    // the campaign's size whatever the log says, on its own 4 CPUs and
    // against its own time limit: 0.0148 s for 1480 kept samples (two runs
    // now 175 samples long) + 12 × 0.5 / 4 s.
    e.ok(&["run", "--config", s(&c0)]);
    set_analysis_walls(&e.store, 10.0);
    let c1 = e.write(
        "c1.toml",
        &format!(
            "{}\n[[campaign.override]]\nphi = 0.82\ngdot = 3e-4\nstrain = 0.35\n",
            tiny().replace("n = [16]", "n = [16, 48]")
        ),
    );
    let mut a1 = args.to_vec();
    a1[2] = s(&c1);
    a1.extend([
        "--time",
        "0:01:00",
        "--analysis-time",
        "0:00:01",
        "--analysis-cpus-per-task",
        "4",
        "--signal-lead",
        "0",
    ]);
    let out = e.ok(&a1);
    let lines = squash(&out);
    let ana = lines
        .iter()
        .position(|l| l.starts_with("job jm-ana-"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        lines[ana].ends_with("; --cpus-per-task 4, --time 0:00:01 (its own: --analysis-cpus-per-task, --analysis-time)"),
        "{out}"
    );
    assert!(
        lines[ana + 1].starts_with("expected wall ≈ 0:00:02 at 4 CPUs (estimate: 9 stages to run, 1.480e3 kept samples, 12 state points;"),
        "{out}"
    );
    assert!(
        lines[ana + 2].starts_with("warning: jm-ana-")
            && lines[ana + 2].ends_with(": the analysis may need ≈ 0:00:02 but --analysis-time is 0:00:01 (it does not checkpoint; a resubmission skips its finished stages)"),
        "{out}"
    );
    assert!(
        lines.iter().any(|l| l.starts_with("critical path: ")
            && l.ends_with(", then the analysis job (≈ 0:00:02, estimate)")),
        "{out}"
    );
    // The analysis job's script has its own limits, not the chains'.
    a1.push("--show-scripts");
    let out = e.ok(&a1);
    let ana_script = out
        .split("---- sbatch script ----")
        .find(|sc| sc.contains("--job-name=jm-ana-"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        ana_script.contains("#SBATCH --time=0:00:01\n"),
        "{ana_script}"
    );
    assert!(
        ana_script.contains("#SBATCH --cpus-per-task=4\n"),
        "{ana_script}"
    );
    assert!(!ana_script.contains("--time=0:01:00"), "{ana_script}");
    // And runs `jamming exec` on its own CPUs' threads.
    assert!(ana_script.contains(" --threads 4 exec "), "{ana_script}");
    let sim_script = out
        .split("---- sbatch script ----")
        .find(|sc| sc.contains("--job-name=jm-sim-"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(sim_script.contains(" --threads 2 exec "), "{sim_script}");
}

#[test]
fn a_cluster_sized_campaign_warns_on_its_tasks_and_its_local_wall_time() {
    let e = env();
    let paper = root().join("pipeline.toml");
    let slurm = squash(&e.ok(&[
        "run",
        "--config",
        s(&paper),
        "--preset",
        "paper",
        "--executor",
        "slurm",
        "--dry-run",
    ]));
    // 31 of the 33 chains need more than a week on 1 CPU; no --time given.
    assert!(
        slurm.iter().any(|l| l.starts_with("warning: 31 of 33 tasks of jm-sim-")
            && l.contains(" need more than 168:00:00 at 1 CPUs (the longest ≈ ")
            && l.ends_with(" and no --time is given: partitions end jobs after one to seven days; give --time (a task then checkpoints and requeues) and more --cpus-per-task")),
        "{slurm:#?}"
    );
    let local = squash(&e.ok(&[
        "--threads",
        "2",
        "run",
        "--config",
        s(&paper),
        "--preset",
        "paper",
        "--dry-run",
    ]));
    assert!(
        local.iter().any(|l| l.starts_with("wall time here: ≈ ")
            && l.ends_with(" on this machine's 2 cores (estimate: chains side by side at the rates above, then the analysis)")),
        "{local:#?}"
    );
    assert!(
        local.iter().any(|l| l.starts_with("hint: ≈ ") && l.ends_with(&format!(
            " days here; this is a campaign for a cluster: `jamming run --config {} --preset paper --executor slurm --dry-run` prices it as Slurm jobs",
            paper.display()
        ))),
        "{local:#?}"
    );
    // The smoke preset: a wall time, no hint.
    let smoke = squash(&e.ok(&[
        "--threads",
        "2",
        "run",
        "--config",
        s(&paper),
        "--preset",
        "smoke",
        "--dry-run",
    ]));
    assert!(
        smoke
            .iter()
            .any(|l| l.starts_with("wall time here: ≈ 0:00:")),
        "{smoke:#?}"
    );
    assert!(!smoke.iter().any(|l| l.starts_with("hint: ")), "{smoke:#?}");
}

#[test]
fn bench_measures_exactly_the_campaign_n() {
    let e = env();
    let c0 = e.write("c0.toml", &tiny().replace("n = [16]", "n = [16, 20]"));
    let out = e.ok(&[
        "--threads",
        "1",
        "bench",
        "--config",
        s(&c0),
        "--steps",
        "100000",
        "--warmup",
        "10",
        "--repeats",
        "1",
    ]);
    assert!(
        out.starts_with(&format!("the N of {}: 16, 20\n", c0.display())),
        "{out}"
    );
    let rec = Store::open(&e.store)
        .read_bench()
        .expect("bench.json parses")
        .expect("bench.json written");
    assert_eq!(
        rec.measured().iter().map(|r| r.n).collect::<Vec<_>>(),
        [16, 20],
        "{out}"
    );
    assert_eq!(rec.n, 20);
    assert_eq!(
        rec.particle_steps_per_core_second.to_bits(),
        rec.rates[1].particle_steps_per_core_second.to_bits()
    );
    // A campaign without simulations has no N to measure.
    let o = e.jam(&[
        "bench",
        "--config",
        s(&good("source_only.toml")),
        "--no-record",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        format!(
            "error: {}: the campaign has no simulations (its averages come from `[source]`): no N to measure; use --sizes\n",
            good("source_only.toml").display()
        )
    );
}

/// `jamming bench --interleave` times every N in alternating rounds and
/// prints, for each N but the smallest, its cost over the smallest N's per
/// round (median and range); it records nothing, and it cannot be combined
/// with `--under-load`.
#[test]
fn bench_interleave_prints_per_round_ratios_and_records_nothing() {
    let e = env();
    let out = e.ok(&[
        "bench",
        "--interleave",
        "--sizes",
        "128,64",
        "--steps",
        "50",
        "--warmup",
        "10",
        "--repeats",
        "3",
        "--min-cpu-seconds",
        "0",
    ]);
    let lines = squash(&out);
    assert!(lines[0].contains("1 thread, 3 interleaved rounds"), "{out}");
    let row = |n: &str| line_starting(&lines, &format!("{n} "), &out);
    // Sorted by N; only the larger N has a ratio.
    assert!(!row("64").contains('x'), "{out}");
    assert!(row("128").contains("x ("), "{out}");
    assert!(
        lines.iter().position(|l| l.starts_with("64 "))
            < lines.iter().position(|l| l.starts_with("128 ")),
        "{out}"
    );
    assert!(
        Store::open(&e.store).read_bench().expect("reads").is_none(),
        "--interleave wrote bench.json:\n{out}"
    );
    let o = e.jam(&["bench", "--interleave", "--under-load", "--sizes", "64"]);
    assert_eq!(o.status.code(), Some(2));
}

/// `jamming bench --under-load` (issue 18 item 2) starts its own busy
/// processes, times 1 and 2 threads with and without them, and ends every
/// one by its PID before it exits: none of the PIDs it prints is still a
/// busy process afterwards (each would otherwise spin for a minute).
#[test]
fn bench_under_load_ends_its_busy_processes() {
    let e = env();
    let out = e.ok(&[
        "--threads",
        "2",
        "bench",
        "--under-load",
        "--sizes",
        "64",
        "--steps",
        "200",
        "--warmup",
        "20",
        "--repeats",
        "1",
        "--load",
        "2",
    ]);
    let lines = squash(&out);
    assert!(
        lines[0].contains("without and then with 2 busy processes;"),
        "{out}"
    );
    // One row per thread count; only the 2-thread row has a speed-up.
    let row = |t: &str| line_starting(&lines, &format!("64 {t} "), &out);
    assert!(!row("1").contains('x'), "{out}");
    assert!(row("2").contains("x ("), "{out}");
    let pids = lines
        .iter()
        .find_map(|l| l.strip_prefix("load: PIDs [")?.strip_suffix("], ended"))
        .unwrap_or_else(|| panic!("no PID line:\n{out}"));
    let pids: Vec<u32> = pids
        .split(", ")
        .map(|p| p.parse().expect("a PID"))
        .collect();
    assert_eq!(pids.len(), 2, "{out}");
    for pid in pids {
        // Reaped: the PID is gone, or already reused by another program.
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        assert!(
            !String::from_utf8_lossy(&cmdline).contains("--burn"),
            "busy process {pid} still runs after bench --under-load:\n{out}"
        );
    }
}

#[test]
fn a_bad_executor_is_refused_with_the_choices() {
    let e = env();
    let o = e.jam(&["run", "--executor", "pbs", "--dry-run"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("invalid value 'pbs' for '--executor <EXECUTOR>'")
            && err.contains("[possible values: local, slurm]"),
        "{err}"
    );
}

/// `jamming validate --no-lammps` at a toy size: our engine's Δt table,
/// the limits table with each code's Δt = 0.1 bias and its error, and the
/// README with its reading in words; LAMMPS' columns are empty (NaN).
#[test]
fn validate_without_lammps_writes_the_dt_tables_and_their_reading() {
    let e = env();
    let out = e.dir.join("val");
    e.ok(&[
        "validate",
        "--no-lammps",
        "--n",
        "16",
        "--strain",
        "0.05",
        "--seeds",
        "1,2",
        "--out",
        s(&out),
        "--work",
        s(&e.dir.join("work")),
    ]);
    let limits = std::fs::read_to_string(out.join("validation_limits.csv")).expect("limits");
    let head: Vec<&str> = limits.lines().next().expect("header").split(',').collect();
    for col in [
        "ours_bias_dt01",
        "ours_bias_dt01_err",
        "lammps_bias_dt01_err",
    ] {
        assert!(head.contains(&col), "{col} missing: {head:?}");
    }
    // Four φ × (p, σ, μ).
    assert_eq!(limits.lines().count(), 1 + 12);
    let readme = std::fs::read_to_string(out.join("README.md")).expect("readme");
    assert!(readme.contains("## Reading"), "{readme}");
    assert!(
        readme.contains("- φ = 0.8, p: Δt = 0.1 bias jamming "),
        "{readme}"
    );
    assert!(out.join("validation.svg").is_file());
}

/// (stage, key) of every primary table in `store`.
fn stored_runs(store: &Path) -> std::collections::BTreeSet<(String, String)> {
    let st = Store::open(store);
    st.list()
        .expect("ls")
        .into_iter()
        .filter(|e| e.path == st.primary_path(&e.stage, &e.key))
        .map(|e| (e.stage, e.key.as_str().to_string()))
        .collect()
}

fn stages_of(runs: &std::collections::BTreeSet<(String, String)>) -> Vec<String> {
    let mut v: Vec<String> = runs.iter().map(|(s, _)| s.clone()).collect();
    v.dedup();
    v
}

fn count(runs: &std::collections::BTreeSet<(String, String)>, stage: &str) -> usize {
    runs.iter().filter(|(s, _)| s == stage).count()
}

#[test]
fn run_selection_runs_a_part_with_the_full_runs_keys() {
    let full = env();
    let c = full.write("c.toml", &tiny());
    full.ok(&["run", "--config", s(&c)]);
    let all = stored_runs(&full.store);

    let e = env();
    let c = e.write("c.toml", &tiny());
    // Names that are not the campaign's: exit 2, with the valid ones.
    for (flag, name, want) in [
        (
            "--only",
            "fitz",
            "the stages are: simulate, trim, averages,",
        ),
        (
            "--until",
            "trims",
            "the stages are: simulate, trim, averages,",
        ),
        (
            "--chain",
            "N=16/phi=0.83",
            "its chains: chain/N=16/phi=0.82/seed=1, chain/N=16/phi=0.84/seed=1",
        ),
        ("--chain", "N=16 gdot=1e-3", "leave gdot out"),
    ] {
        let o = e.jam(&["run", "--config", s(&c), flag, name]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag} {name}: {err}");
        assert!(err.contains(want), "{flag} {name}: {err}");
    }
    assert!(stored_runs(&e.store).is_empty());

    // A stage whose input is not stored: reported, not run, exit 0.
    let out = squash(&e.ok(&["run", "--config", s(&c), "--only", "fits_plain"]));
    assert!(
        out.contains(&"fits_plain: input averages is not stored".to_string()),
        "{out:#?}"
    );
    let out = squash(&e.ok(&["run", "--config", s(&c), "--only", "trim"]));
    assert!(
        out.contains(&"trim N=16 phi=0.82 gdot=1e-3 seed=1: its simulate run is not stored (nor those of the chain's 2 later runs)".to_string()),
        "{out:#?}"
    );
    assert!(stored_runs(&e.store).is_empty());

    // The dry run as JSON states the selection, marks each item, and
    // totals what the selected part runs: one chain of two, so half the
    // particle-steps of the whole plan (both chains have the same runs).
    let dry = |extra: &[&str]| -> serde_json::Value {
        let mut a = vec!["run", "--config", s(&c), "--dry-run", "--json"];
        a.extend_from_slice(extra);
        serde_json::from_str(&e.ok(&a)).expect("json")
    };
    let whole = dry(&[]);
    assert_eq!(whole["selection"], serde_json::Value::Null);
    let one = dry(&["--chain", "chain/N=16/phi=0.82/seed=1"]);
    assert_eq!(
        one["selection"]["chains"],
        serde_json::json!(["chain/N=16/phi=0.82/seed=1"])
    );
    assert_eq!(
        one["selection"]["stages"],
        serde_json::json!(["simulate", "trim"])
    );
    let items = one["items"].as_array().expect("items");
    let picked: Vec<_> = items.iter().filter(|i| i["selected"] == true).collect();
    assert_eq!(picked.len(), 6, "{picked:#?}");
    assert!(
        picked
            .iter()
            .all(|i| i["unit"] == "chain/N=16/phi=0.82/seed=1")
    );
    assert_eq!(items.len(), whole["items"].as_array().expect("items").len());
    let steps = |v: &serde_json::Value| v["particle_steps_to_run"].as_u64().expect("steps");
    assert_eq!(2 * steps(&one), steps(&whole));

    // One chain, as the plan names its unit, or by its fields: its
    // simulate and trim runs only, under the full run's keys.
    let out = squash(&e.ok(&[
        "run",
        "--config",
        s(&c),
        "--chain",
        "chain/N=16/phi=0.82/seed=1",
    ]));
    assert!(
        out.iter()
            .any(|l| l.starts_with("done (selected part): ran 6, reused 0,")),
        "{out:#?}"
    );
    let part = stored_runs(&e.store);
    assert_eq!(stages_of(&part), ["simulate", "trim"]);
    assert_eq!((count(&part, "simulate"), count(&part, "trim")), (3, 3));
    assert!(part.is_subset(&all), "{part:?}");
    // Nothing of the reports is written by a part of the campaign.
    assert!(!e.reports.exists());

    // The other chain's simulations only, then its trims only.
    e.ok(&[
        "run",
        "--config",
        s(&c),
        "--only",
        "simulate",
        "--chain",
        "phi=0.84",
    ]);
    let part = stored_runs(&e.store);
    assert_eq!((count(&part, "simulate"), count(&part, "trim")), (6, 3));
    e.ok(&["run", "--config", s(&c), "--only", "trim"]);
    let part = stored_runs(&e.store);
    assert_eq!(stages_of(&part), ["simulate", "trim"]);
    assert_eq!(count(&part, "trim"), 6);

    // Up to the plain fits: their upstream, nothing downstream.
    e.ok(&["run", "--config", s(&c), "--until", "fits_plain"]);
    let part = stored_runs(&e.store);
    assert_eq!(
        stages_of(&part),
        ["averages", "fits_plain", "simulate", "trim"]
    );
    assert!(part.is_subset(&all), "{part:?}");
    // Then the rest: the whole run's store, key for key.
    e.ok(&["run", "--config", s(&c)]);
    assert_eq!(stored_runs(&e.store), all);
}

#[test]
fn keep_going_runs_the_independent_chains_and_lists_the_failure() {
    // The first run of the φ = 0.82 chain cannot take its lock (a folder
    // stands where the lock file goes): that chain fails, the other does not
    // depend on it.
    let setup = || {
        let e = env();
        let c = e.write("c.toml", &tiny());
        let plan: serde_json::Value =
            serde_json::from_str(&e.ok(&["run", "--config", s(&c), "--dry-run", "--json"]))
                .expect("json");
        let key = plan["items"]
            .as_array()
            .expect("items")
            .iter()
            .find(|i| i["label"] == "N=16 phi=0.82 gdot=1e-3 seed=1" && i["stage"] == "simulate")
            .and_then(|i| i["key"].as_str())
            .expect("the key of the first run")
            .to_string();
        std::fs::create_dir_all(e.store.join("locks").join(format!("{key}.lock")))
            .expect("block the lock");
        (e, c)
    };
    // Without --keep-going (one thread: one chain at a time, the failing
    // one first) the failure stops the run before the other chain.
    let (e, c) = setup();
    let o = e.jam(&["--threads", "1", "run", "--config", s(&c)]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(count(&stored_runs(&e.store), "simulate"), 0);

    let (e, c) = setup();
    let o = e.jam(&["--threads", "1", "run", "--config", s(&c), "--keep-going"]);
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert_eq!(o.status.code(), Some(1), "{out}\n{err}");
    assert!(
        err.contains("failed: chain/N=16/phi=0.82/seed=1: "),
        "{err}"
    );
    assert!(err.contains("1 units failed"), "{err}");
    assert!(
        out.contains("averages: needs every run's trim; 3 of 6 are stored"),
        "{out}"
    );
    let runs = stored_runs(&e.store);
    assert_eq!((count(&runs, "simulate"), count(&runs, "trim")), (3, 3));
    assert_eq!(stages_of(&runs), ["simulate", "trim"]);
}

#[test]
fn the_analysis_unit_writes_the_whole_report_as_a_local_run_does() {
    // What a cluster's analysis job runs: the report it ends with is a
    // local run's (figures, report.md, index.html), not the tables alone,
    // and names the campaign file as the submitter did.
    let local = env();
    let c = local.write("c.toml", &tiny());
    local.ok(&["run", "--config", s(&c)]);
    let e = env();
    let c = e.write("c.toml", &tiny());
    let abs = c.canonicalize().expect("abs");
    let out = e.ok(&[
        "exec",
        "--config",
        s(&abs),
        "--config-shown",
        "c.toml",
        "--target",
        "analysis",
    ]);
    assert!(out.contains("exec analysis: report: "), "{out}");
    let files = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = walk(d)
            .into_iter()
            .filter_map(|p| p.strip_prefix(d).ok().map(|r| r.display().to_string()))
            .filter(|p| p != ".report-stamp")
            .collect();
        v.sort();
        v
    };
    let (a, b) = (files(&local.reports), files(&e.reports));
    assert!(a.contains(&"index.html".to_string()) && a.contains(&"report.md".to_string()));
    assert_eq!(a, b);
    let md = std::fs::read_to_string(e.reports.join("report.md")).expect("report.md");
    assert!(md.contains("| config file | c.toml |"), "{md}");
}

/// Every file under `d`.
fn walk(d: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut todo = vec![d.to_path_buf()];
    while let Some(p) = todo.pop() {
        for e in std::fs::read_dir(&p).into_iter().flatten().flatten() {
            let path = e.path();
            if path.is_dir() {
                todo.push(path);
            } else {
                out.push(path);
            }
        }
    }
    out
}

#[test]
fn six_imported_points_read_too_few_points_and_name_no_none() {
    let e = env();
    let csv: Vec<&str> = include_str!("config/good/averages.csv")
        .lines()
        .take(7)
        .collect();
    std::fs::write(e.dir.join("six.csv"), csv.join("\n") + "\n").expect("csv");
    let c = e.write("six.toml", "[source]\naverages = \"six.csv\"\n");
    let out = e.ok(&["run", "--config", s(&c)]);
    let lines = squash(&out);
    let line = |name: &str| line_starting(&lines, &format!("{name}: "), &out);
    assert!(
        line("plain fits").starts_with("plain fits: too few points: each of the "),
        "{out}"
    );
    assert!(line("Table I").contains("too few points"), "{out}");
    assert!(!out.contains("for N = none"), "{out}");
    assert!(!out.contains("not converged"), "{out}");
    // The hard-core line counts the usable points as Table I does.
    let hc = line("hard-core");
    let t1 = std::fs::read_to_string(e.reports.join("tables/table1.md")).expect("table1");
    let usable = "0 usable hard-core points";
    assert!(hc.contains(usable), "{hc}");
    assert!(t1.contains(usable), "{t1}");
}

/// Terminal columns of `s`: characters less combining marks (the dot of γ̇).
fn columns(s: &str) -> usize {
    s.chars()
        .filter(|c| !matches!(*c as u32, 0x0300..=0x036F))
        .count()
}

#[test]
fn the_budget_table_is_aligned_and_small_costs_keep_their_digits() {
    let e = env();
    let paper = root().join("pipeline.toml");
    let out = e.ok(&[
        "forecast",
        "--config",
        s(&paper),
        "--preset",
        "laptop",
        "--budget",
    ]);
    let table: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("budget ("))
        .skip(1)
        .take_while(|l| !l.is_empty() && !l.starts_with("forecast tables"))
        .collect();
    assert!(table.len() > 3, "{out}");
    assert!(table.iter().any(|l| l.contains("γ̇")), "{out}");
    // Every row as wide as the header, and the cost column ends where the
    // header's does, whatever the combining dots before it.
    let w = columns(table[0]);
    let end =
        columns(&table[0][..table[0].find("core-hours").expect("header") + "core-hours".len()]);
    for l in &table {
        assert_eq!(columns(l), w, "{l}");
    }
    for l in &table[1..] {
        // The 10 columns after the cost cell's end are its separator and
        // the next cell: a digit, '.', 'e' or '-' sits at the end column.
        let cols: Vec<char> = l
            .chars()
            .filter(|c| !matches!(*c as u32, 0x0300..=0x036F))
            .collect();
        assert!(cols[end - 1].is_ascii_digit(), "{l}");
        assert_eq!(cols[end], ' ', "{l}");
    }
    // A campaign of seconds prints its cost, not 0.0.
    let slurm = e.ok(&[
        "run",
        "--config",
        s(&good("tiny.toml")),
        "--executor",
        "slurm",
        "--dry-run",
    ]);
    let campaign = slurm
        .lines()
        .find(|l| l.starts_with("campaign: "))
        .unwrap_or_else(|| panic!("{slurm}"));
    assert!(
        campaign.contains("core-hours") && campaign.contains("e-5 core-hours"),
        "{campaign}"
    );
    let plan = squash(&e.ok(&["run", "--config", s(&good("tiny.toml")), "--explain"]));
    let again = squash(&e.ok(&["run", "--config", s(&good("tiny.toml")), "--explain"]));
    assert!(
        plan.iter()
            .any(|l| l.starts_with("ran ") && l.ends_with(":")),
        "{plan:#?}"
    );
    // Nothing ran: said so, with no list announced.
    assert!(
        again.contains(&"ran no stage run: every one was in the store".to_string()),
        "{again:#?}"
    );
    assert!(
        !again.iter().any(|l| l.ends_with("recomputation:")),
        "{again:#?}"
    );
}

#[test]
fn a_costly_local_run_asks_on_a_terminal_only() {
    // 1.376e6 particle-steps at 10 per core-second: 38 core-hours by the
    // estimate (the run itself takes a second).
    let e = env();
    let c = e.write(
        "big.toml",
        &format!(
            "{}\n[cost]\nparticle_steps_per_core_second = 10.0\n",
            tiny()
        ),
    );
    // On a terminal (a pseudo-terminal from `script`), answered "n": nothing runs.
    let cmd = format!(
        "{BIN} --store {} --reports {} run --config {}",
        s(&e.store),
        s(&e.reports),
        s(&c)
    );
    let mut child = Command::new("script")
        .args(["-qec", &cmd, "/dev/null"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("script (util-linux) runs the command on a pseudo-terminal");
    {
        use std::io::Write as _;
        let mut stdin = child.stdin.take().expect("stdin");
        stdin.write_all(b"n\n").expect("answer");
    }
    let o = child.wait_with_output().expect("script");
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(
        text.contains("this run is estimated at 38.222 core-hours, ≈ ")
            && text.contains("start it? [y/N]")
            && text.contains("not started (answered no)"),
        "{text}"
    );
    assert!(stored_runs(&e.store).is_empty());
    // Not a terminal (the harness's stdin is null): no question, it runs.
    let out = e.ok(&["run", "--config", s(&c)]);
    assert!(!out.contains("start it?"), "{out}");
    assert_eq!(count(&stored_runs(&e.store), "simulate"), 6);
}

#[test]
fn completions_are_generated_for_bash_zsh_and_fish() {
    let e = env();
    for shell in ["bash", "zsh", "fish"] {
        let script = e.ok(&["completions", shell]);
        assert!(script.contains("keep-going"), "{shell}: {script}");
        assert!(script.contains("completions"), "{shell}");
    }
    // The bash script parses.
    let path = e.dir.join("jamming.bash");
    std::fs::write(&path, e.ok(&["completions", "bash"])).expect("write");
    let o = Command::new("bash")
        .arg("-n")
        .arg(&path)
        .output()
        .expect("bash");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = e.jam(&["completions", "tcsh"]);
    assert_eq!(o.status.code(), Some(2));
}
