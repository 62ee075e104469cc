//! End-to-end tests of the store and the pipeline through the built binary:
//! caching and the run log, reruns after edits, early cutoff, kill -9,
//! concurrent runs, bad inputs, and the files' readability by polars and
//! pyarrow. Each test uses its own temporary store.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use jamming::store::{Store, parquet};

mod common;
use common::{BIN, Env, env, good, root};

fn bad(name: &str) -> PathBuf {
    root().join("tests/config/bad").join(name)
}

impl Env {
    fn cmd(&self, args: &[&str]) -> Command {
        let mut c = Command::new(BIN);
        c.arg("--store")
            .arg(&self.store)
            .arg("--reports")
            .arg(&self.reports)
            .args(args)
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

    fn run(&self, config: &Path) -> String {
        self.ok(&["run", "--config", config.to_str().expect("utf8")])
    }

    /// Events of the run log from index `from` on: (event, stage, label, key).
    fn log_since(&self, from: usize) -> Vec<(String, String, String, String)> {
        Store::open(&self.store)
            .read_log()
            .expect("log")
            .into_iter()
            .skip(from)
            .map(|e| (e.event, e.stage, e.label, e.key))
            .collect()
    }

    fn log_len(&self) -> usize {
        Store::open(&self.store).read_log().expect("log").len()
    }

    fn write_config(&self, name: &str, text: &str) -> PathBuf {
        let p = self.dir.join(name);
        std::fs::write(&p, text).expect("write config");
        p
    }

    /// The exported tables as text; temp files a killed writer left behind
    /// (`.name.tmp.pid.n`, never read by anything) are not part of the output.
    fn tables(&self) -> BTreeMap<String, String> {
        snapshot(&self.reports.join("tables"))
            .into_iter()
            .filter(|(k, _)| !k.starts_with('.'))
            .map(|(k, v)| (k, String::from_utf8_lossy(&v).to_string()))
            .collect()
    }
}

/// Every file under `dir` with its bytes (empty map if `dir` is absent).
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(d: &Path, base: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, base, out);
            } else {
                let rel = p.strip_prefix(base).expect("prefix").display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap_or_default());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

fn ran(events: &[(String, String, String, String)], stage: &str) -> Vec<String> {
    events
        .iter()
        .filter(|e| e.0 == "ran" && e.1 == stage)
        .map(|e| e.2.clone())
        .collect()
}

fn verify_clean(e: &Env) {
    let out = e.ok(&["store", "verify"]);
    assert!(out.contains(" 0 problems"), "verify: {out}");
}

#[test]
fn smoke_second_run_runs_nothing_and_every_stage_is_non_empty() {
    let e = env();
    let cfg = root().join("pipeline.toml");
    let c = cfg.to_str().expect("utf8");
    let t0 = Instant::now();
    e.ok(&["run", "--config", c, "--preset", "smoke"]);
    let first = t0.elapsed();
    let n = e.log_len();
    assert!(n > 0);
    let t1 = Instant::now();
    let out = e.ok(&["run", "--config", c, "--preset", "smoke"]);
    let second = t1.elapsed();
    let events = e.log_since(n);
    assert!(!events.is_empty(), "second run logged nothing");
    assert!(
        events.iter().all(|ev| ev.0 == "reused"),
        "second run ran: {:?}",
        events.iter().filter(|e| e.0 == "ran").collect::<Vec<_>>()
    );
    assert!(out.contains("ran 0,"), "{out}");
    println!(
        "smoke: first run {first:.2?}, second run {second:.2?} ({} stage runs reused)",
        events.len()
    );
    // Every stage's primary table has rows.
    let store = Store::open(&e.store);
    let mut stages = std::collections::BTreeSet::new();
    for entry in store.list().expect("ls") {
        if entry.path == store.primary_path(&entry.stage, &entry.key) {
            let t = store.read_primary(&entry.stage, &entry.key).expect("read");
            assert!(
                t.n_rows() > 0,
                "{}/{} is empty: {:?}",
                entry.stage,
                entry.key,
                t.reason()
            );
            stages.insert(entry.stage);
        }
    }
    for s in ["simulate", "trim", "averages"] {
        assert!(stages.contains(s), "no {s} artefacts: {stages:?}");
    }
    for st in jamming::pipeline::stages::registry() {
        assert!(
            stages.contains(st.name()),
            "stage {} wrote nothing",
            st.name()
        );
    }
    verify_clean(&e);
}

#[test]
fn changing_one_strain_reruns_that_run_and_the_rest_of_its_chain_only() {
    let e = env();
    let base = std::fs::read_to_string(good("tiny.toml")).expect("tiny");
    let c0 = e.write_config("c0.toml", &base);
    e.run(&c0);
    let n = e.log_len();
    let c1 = e.write_config(
        "c1.toml",
        &format!("{base}\n[[campaign.override]]\nphi = 0.82\ngdot = 3e-4\nstrain = 0.35\n"),
    );
    e.run(&c1);
    let ev = e.log_since(n);
    let mut sims = ran(&ev, "simulate");
    sims.sort();
    assert_eq!(
        sims,
        vec![
            "N=16 phi=0.82 gdot=1e-4 seed=1".to_string(),
            "N=16 phi=0.82 gdot=3e-4 seed=1".to_string()
        ],
        "exactly the edited run and the later run of its chain"
    );
    let mut trims = ran(&ev, "trim");
    trims.sort();
    assert_eq!(trims, sims, "trim follows simulate");
    assert_eq!(ran(&ev, "averages").len(), 1);
    let reused_sims = ev
        .iter()
        .filter(|x| x.0 == "reused" && x.1 == "simulate")
        .count();
    assert_eq!(
        reused_sims, 4,
        "the other chain and the first run are reused"
    );
    verify_clean(&e);
}

#[test]
fn changing_analysis_settings_reruns_only_analysis() {
    let e = env();
    let base = std::fs::read_to_string(good("tiny.toml")).expect("tiny");
    let c0 = e.write_config("c0.toml", &base);
    e.run(&c0);
    // A hardcore setting: hardcore and what reads it rerun; nothing upstream.
    let n = e.log_len();
    let c1 = e.write_config(
        "c1.toml",
        &format!("{base}\n[hardcore]\nagree_sigma = 2.5\n"),
    );
    e.run(&c1);
    let ev = e.log_since(n);
    for s in ["simulate", "trim", "averages"] {
        assert!(ran(&ev, s).is_empty(), "{s} reran for an analysis setting");
    }
    assert_eq!(ran(&ev, "hardcore").len(), 1, "{ev:?}");
    // The trim fraction: trim and averages rerun, never a simulation.
    let n = e.log_len();
    let c2 = e.write_config("c2.toml", &format!("{base}\n[trim]\nfraction = 0.3\n"));
    e.run(&c2);
    let ev = e.log_since(n);
    assert!(ran(&ev, "simulate").is_empty());
    assert_eq!(ran(&ev, "trim").len(), 6);
    assert_eq!(ran(&ev, "averages").len(), 1);
    // Writing a default explicitly changes nothing.
    let n = e.log_len();
    let c3 = e.write_config("c3.toml", &format!("{base}\n[trim]\nfraction = 0.2\n"));
    e.run(&c3);
    assert!(e.log_since(n).iter().all(|x| x.0 == "reused"));
}

#[test]
fn deleting_an_artefact_recomputes_it_and_nothing_downstream() {
    let e = env();
    let cfg = good("tiny.toml");
    e.run(&cfg);
    let store = Store::open(&e.store);
    let log = store.read_log().expect("log");
    let victim = log
        .iter()
        .find(|x| x.stage == "simulate" && x.label == "N=16 phi=0.84 gdot=3e-4 seed=1")
        .expect("run in log")
        .key
        .clone();
    let before = e.tables();
    std::fs::remove_file(store.primary_path("simulate", &k(&victim))).expect("rm");
    std::fs::remove_file(store.extra_path("simulate", &k(&victim), "configuration")).expect("rm");
    let n = e.log_len();
    e.run(&cfg);
    let ev = e.log_since(n);
    let all_ran: Vec<_> = ev.iter().filter(|x| x.0 == "ran").collect();
    assert_eq!(all_ran.len(), 1, "only the deleted run: {all_ran:?}");
    assert_eq!(
        (all_ran[0].1.as_str(), all_ran[0].3.as_str()),
        ("simulate", victim.as_str())
    );
    assert_eq!(e.tables(), before, "identical content, identical tables");
    verify_clean(&e);
}

/// A key whose lock another process holds and whose run is not yet in the
/// store: a stage run in progress (the runner holds a key's lock from the
/// decision to compute it until its primary table is written).
fn run_in_progress(store: &Path) -> Option<String> {
    let locks = std::fs::read_dir(store.join("locks")).ok()?;
    for f in locks.flatten() {
        let name = f.file_name().to_string_lossy().to_string();
        let Some(key) = name.strip_suffix(".lock") else {
            continue;
        };
        if name.starts_with('.') || name.starts_with("campaign.") {
            continue;
        }
        let Ok(file) = std::fs::OpenOptions::new().write(true).open(f.path()) else {
            continue;
        };
        if file.try_lock().is_ok() {
            continue;
        }
        let done = std::fs::read_dir(store)
            .ok()?
            .flatten()
            .any(|d| d.path().join(format!("{key}.parquet")).is_file());
        if !done {
            return Some(key.to_string());
        }
    }
    None
}

#[test]
fn kill_9_at_random_moments_then_rerun_gives_the_uninterrupted_tables() {
    use std::os::unix::process::ExitStatusExt;
    let reference = env();
    let cfg = good("medium.toml");
    let t_ref = Instant::now();
    reference.run(&cfg);
    let wall = t_ref.elapsed();
    let want = reference.tables();

    let e = env();
    // Fixed "random" moments so a failure reproduces, set by the campaign's
    // progress rather than by the clock: kill i lands once `done[i]` more
    // stage outputs are in the store than at its start, at least `frac[i]`
    // of the uninterrupted run's wall time has passed, and a stage run is in
    // progress (a held key lock on a key not yet in the store). Fixed
    // milliseconds let a fast CI machine finish the campaign before the
    // fifth kill, and time fractions alone fail when the reference run was
    // slowed by the tests beside it; the outputs counted here bound the work
    // each attempt completes (its `done[i]` plus what finishes between the
    // check and the kill), and the campaign (12 simulations and their
    // analysis) has more than the six attempts can finish. Every kill
    // interrupts work, so the test cannot pass vacuously.
    let outputs = |store: &Path| -> usize {
        std::fs::read_dir(store).map_or(0, |d| {
            d.flatten()
                .filter_map(|s| std::fs::read_dir(s.path()).ok())
                .flat_map(|d| d.flatten())
                .filter(|f| f.path().extension().is_some_and(|x| x == "parquet"))
                .count()
        })
    };
    let mut interrupted = Vec::new();
    for (done, frac) in [
        (2usize, 0.04f64),
        (0, 0.08),
        (3, 0.02),
        (1, 0.06),
        (0, 0.01),
        (2, 0.05),
    ] {
        let ms = (wall.as_secs_f64() * frac * 1e3) as u64;
        let before = outputs(&e.store);
        let mut child = e
            .cmd(&["run", "--config", cfg.to_str().expect("utf8")])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn");
        let t0 = Instant::now();
        let key = loop {
            if let Some(status) = child.try_wait().expect("try_wait") {
                panic!(
                    "kill {}: the run ended ({status}) before a kill could land mid-run \
                     ({done} new outputs, {ms} ms); make the campaign longer",
                    interrupted.len() + 1
                );
            }
            if t0.elapsed() >= Duration::from_millis(ms)
                && outputs(&e.store) >= before + done
                && let Some(k) = run_in_progress(&e.store)
            {
                break k;
            }
            std::thread::sleep(Duration::from_millis(1));
        };
        let _ = child.kill(); // SIGKILL on Unix
        let status = child.wait().expect("wait");
        assert_eq!(
            status.signal(),
            Some(9),
            "kill {}: the process was not killed mid-run ({status})",
            interrupted.len() + 1
        );
        interrupted.push(key);
    }
    assert_eq!(interrupted.len(), 6);
    e.run(&cfg);
    verify_clean(&e);
    assert_eq!(
        e.tables(),
        want,
        "tables after kills differ from an uninterrupted run"
    );
}

#[test]
fn a_run_killed_after_a_checkpoint_resumes_to_the_same_result() {
    let cfg = good("one_long_run.toml");
    let reference = env();
    reference.run(&cfg);
    let want = reference.tables();
    let e = env();
    let mut child = e
        .cmd(&["run", "--config", cfg.to_str().expect("utf8")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let ckdir = e.store.join("checkpoints");
    let find_ck = || {
        std::fs::read_dir(&ckdir).ok().and_then(|d| {
            d.flatten()
                .map(|f| f.path())
                .find(|p| p.extension().is_some_and(|x| x == "ckpt"))
        })
    };
    let has_ck = || find_ck().is_some();
    // Killed once the run has checkpointed three times (progress, not a
    // clock): past its first checkpoint, on any host.
    common::wait_for_checkpoint_rewrites(&mut child, find_ck, 2);
    let _ = child.kill();
    let status = child.wait().expect("wait");
    assert!(
        !status.success(),
        "the run finished before it could be killed: make it longer"
    );
    assert!(has_ck(), "no checkpoint survived the kill");
    // The plan says the interrupted run resumes; it is not "new".
    let plan = e
        .cmd(&[
            "run",
            "--config",
            cfg.to_str().expect("utf8"),
            "--dry-run",
            "--explain",
        ])
        .output()
        .expect("dry run");
    let text = String::from_utf8_lossy(&plan.stdout);
    assert!(
        text.contains("resumes: interrupted earlier; continues from its checkpoint"),
        "{text}"
    );
    let n = e.log_len();
    e.run(&cfg);
    let ev = e.log_since(n);
    assert!(
        ev.iter().any(|x| x.0 == "resumed" && x.1 == "simulate"),
        "did not resume: {ev:?}"
    );
    assert_eq!(
        e.tables(),
        want,
        "resumed run differs from the uninterrupted one"
    );
    assert!(!has_ck(), "checkpoint not removed after the run completed");
    verify_clean(&e);
}

#[test]
fn two_concurrent_runs_both_finish_and_the_store_verifies() {
    let reference = env();
    let cfg = good("medium.toml");
    reference.run(&cfg);
    let want = reference.tables();
    let e = env();
    let spawn = || {
        e.cmd(&["run", "--config", cfg.to_str().expect("utf8")])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn")
    };
    let (a, b) = (spawn(), spawn());
    for (name, c) in [("first", a), ("second", b)] {
        let o = c.wait_with_output().expect("wait");
        assert!(
            o.status.success(),
            "{name} failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    verify_clean(&e);
    assert_eq!(e.tables(), want);
    // The lock avoided duplicated work: each simulate key ran once.
    let ev = e.log_since(0);
    let mut keys: Vec<_> = ev
        .iter()
        .filter(|x| x.0 == "ran" && x.1 == "simulate")
        .map(|x| x.3.clone())
        .collect();
    let n = keys.len();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), n, "a simulation ran twice");
}

/// The expected message of a bad config: its first line, `#! <message>`;
/// and the preset to load it with: a second line `#!preset <name>`, else
/// none (`jamming run`'s default).
fn expected(path: &Path) -> (String, Option<String>) {
    let text = std::fs::read_to_string(path).expect("read");
    let mut lines = text.lines();
    let want = lines
        .next()
        .and_then(|l| l.strip_prefix("#! "))
        .unwrap_or_else(|| panic!("{} lacks a `#! expected message` line", path.display()))
        .to_string();
    let preset = lines
        .next()
        .and_then(|l| l.strip_prefix("#!preset "))
        .map(|p| p.trim().to_string());
    (want, preset)
}

#[test]
fn bad_configs_exit_2_with_their_message_and_leave_the_store_alone() {
    let e = env();
    // A store with content, to show it is left as it was.
    e.ok(&["import", good("averages.csv").to_str().expect("utf8")]);
    let before = snapshot(&e.store);
    let mut n = 0;
    for entry in std::fs::read_dir(root().join("tests/config/bad")).expect("ls") {
        let p = entry.expect("entry").path();
        if p.extension().is_none_or(|x| x != "toml") {
            continue;
        }
        n += 1;
        let (want, preset) = expected(&p);
        let mut args = vec!["run", "--config", p.to_str().expect("utf8")];
        if let Some(preset) = &preset {
            args.extend(["--preset", preset.as_str()]);
        }
        let o = e.jam(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{}: exit {:?}, stderr {err}",
            p.display(),
            o.status.code()
        );
        assert!(
            err.contains(&want),
            "{}: expected `{want}` in:\n{err}",
            p.display()
        );
        let name = p.file_name().and_then(|f| f.to_str()).expect("name");
        // A config naming a bad CSV is reported at the CSV (its name is in `want`).
        assert!(
            err.contains(name) || want.contains(".csv:"),
            "message names the file: {err}"
        );
        assert_eq!(
            snapshot(&e.store),
            before,
            "{} changed the store",
            p.display()
        );
    }
    assert!(n >= 12, "corpus has {n} files");
}

#[test]
fn bad_csvs_exit_2_naming_file_line_column_and_leave_the_store_alone() {
    let e = env();
    e.ok(&["import", good("averages.csv").to_str().expect("utf8")]);
    let before = snapshot(&e.store);
    let cases = [
        ("missing_column.csv", "line 1: missing column `sigma_err`"),
        (
            "text_in_number.csv",
            "line 3, column `p`: `high` is not a number",
        ),
        (
            "negative_error.csv",
            "line 2, column `sigma_err`: -0.000001: an error cannot be negative",
        ),
        ("nan.csv", "line 2, column `sigma`: `NaN` is not finite"),
        (
            "zero_error.csv",
            "line 2, column `p_err`: 0: a zero error would give this point infinite weight in the fits",
        ),
    ];
    for (file, want) in cases {
        let p = bad(file);
        let o = e.jam(&["import", p.to_str().expect("utf8")]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file}: {err}");
        assert!(
            err.contains(want) && err.contains(file),
            "{file}: expected `{want}` in {err}"
        );
        assert_eq!(snapshot(&e.store), before, "{file} changed the store");
    }
}

#[test]
fn a_source_only_config_runs_every_analysis_stage() {
    let e = env();
    let out = e.run(&good("source_only.toml"));
    assert!(out.contains("done: ran"), "{out}");
    let ev = e.log_since(0);
    assert_eq!(ran(&ev, "import").len(), 1);
    assert!(ran(&ev, "simulate").is_empty());
    for st in jamming::pipeline::stages::registry() {
        assert_eq!(
            ran(&ev, st.name()).len(),
            1,
            "stage {} did not run",
            st.name()
        );
    }
    let avg = std::fs::read_to_string(e.reports.join("tables/averages.csv")).expect("averages.csv");
    assert!(
        avg.starts_with(
            "phi,gdot,N,p,p_err,sigma,sigma_err,mu,mu_err,Bp,Bp_err,Bs,Bs_err,strain,samples"
        ),
        "{avg}"
    );
    assert_eq!(avg.lines().count(), 9);
}

#[test]
fn parquet_files_are_readable_by_polars_and_pyarrow_with_units() {
    let e = env();
    e.run(&good("tiny.toml"));
    let store = Store::open(&e.store);
    let entry = store
        .list()
        .expect("ls")
        .into_iter()
        .find(|x| x.stage == "averages")
        .expect("averages artefact");
    let df = jamming::store::csv::read_parquet_polars(&entry.path).expect("polars");
    assert_eq!(df.height(), 6);
    let names: Vec<String> = df
        .get_column_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    assert_eq!(
        &names[..7],
        ["phi", "gdot", "N", "p", "p_err", "sigma", "sigma_err"]
    );
    let script = "import sys, pyarrow.parquet as pq\n\
                  t = pq.read_table(sys.argv[1])\n\
                  print(t.num_rows, t.schema.field('p').metadata[b'unit'].decode())\n";
    match Command::new("python3")
        .args(["-c", "import pyarrow"])
        .output()
    {
        Ok(o) if o.status.success() => {
            let o = Command::new("python3")
                .args(["-c", script, entry.path.to_str().expect("utf8")])
                .output()
                .expect("python3");
            let out = String::from_utf8_lossy(&o.stdout);
            assert_eq!(
                out.trim(),
                "6 k_e/d_s^2",
                "pyarrow: {out} {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        // CI promises both readers (.ci/run installs pyarrow and sets
        // CI=true): there a missing pyarrow is a failure, not a skip.
        _ if std::env::var("CI").is_ok_and(|v| v == "true" || v == "1") => {
            panic!(
                "CI={}: python3 with pyarrow is required here (pip install pyarrow)",
                std::env::var("CI").unwrap_or_default()
            )
        }
        _ => {
            println!("SKIP pyarrow part: python3 with pyarrow not available (pip install pyarrow)")
        }
    }
}

#[test]
fn outputs_of_other_code_are_reported_stale_and_not_rerun() {
    let e = env();
    let cfg = good("tiny.toml");
    e.run(&cfg);
    let store = Store::open(&e.store);
    let entry = store
        .list()
        .expect("ls")
        .into_iter()
        .find(|x| x.stage == "averages")
        .expect("averages");
    // Pretend another build wrote it: same content, other source hash.
    let (table, mut prov) = parquet::read(&entry.path).expect("read");
    // Each stage records the hash of its own code areas, not the tree's.
    assert_eq!(
        prov.source_hash,
        jamming::pipeline::source::stage_hash("averages")
    );
    assert_ne!(
        prov.source_hash,
        jamming::pipeline::source::stage_hash("simulate")
    );
    prov.source_hash = "0000000000000000".into();
    let bytes = parquet::encode(&table, &prov).expect("encode");
    jamming::store::atomic::write_atomic(&entry.path, &bytes).expect("write");
    // Another build records its own manifest; without one the store checks
    // the file by decoding it (as for stores from before manifests).
    std::fs::remove_file(store.manifest_path(&entry.stage, &entry.key)).expect("rm manifest");
    let status = e.ok(&["status", "--config", cfg.to_str().expect("utf8")]);
    assert!(
        status.contains(&format!("stale by code: averages/{}", entry.key)),
        "{status}"
    );
    let n = e.log_len();
    let out = e.run(&cfg);
    assert!(out.contains("stale by code: 1 cached outputs"), "{out}");
    let ev = e.log_since(n);
    assert!(
        ev.iter().all(|x| x.0 == "reused"),
        "stale output was rerun: {ev:?}"
    );
    verify_clean(&e);
}

#[test]
fn paper_dry_run_prints_the_plan_and_its_cost_without_touching_the_store() {
    let e = env();
    let cfg = root().join("pipeline.toml");
    let out = e.ok(&[
        "run",
        "--config",
        cfg.to_str().expect("utf8"),
        "--preset",
        "paper",
        "--dry-run",
    ]);
    assert!(out.contains("simulate"), "{out}");
    let line = out
        .lines()
        .find(|l| l.contains("core-hours"))
        .expect("cost line");
    // 17 φ × 12 γ̇ runs of N = 262144: millions of core-hours, not zero.
    let hours: f64 = line
        .split('≈')
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .expect("hours");
    assert!(hours > 1e4, "{line}");
    assert!(
        out.contains("throughput: [cost] of"),
        "no bench.json: priced with [cost], and says so\n{out}"
    );
    assert!(!e.store.exists(), "dry run created the store");
}

#[test]
fn bench_records_its_rate_and_dry_run_prices_with_it() {
    let e = env();
    let cfg = root().join("pipeline.toml");
    let dry = |e: &Env| {
        let out = e.ok(&[
            "run",
            "--config",
            cfg.to_str().expect("utf8"),
            "--preset",
            "paper",
            "--dry-run",
        ]);
        let rate: f64 = out
            .lines()
            .find(|l| l.contains("core-hours"))
            .and_then(|l| l.split(" at ").nth(1))
            .and_then(|s| s.split_whitespace().next())
            .and_then(|s| s.parse().ok())
            .expect("rate in the cost line");
        (out, rate)
    };
    let (before, cost_rate) = dry(&e);
    let args = |sizes: &'static str, steps: &'static str, min: &'static str| {
        [
            "--threads",
            "1",
            "bench",
            "--sizes",
            sizes,
            "--steps",
            steps,
            "--warmup",
            "10",
            "--repeats",
            "1",
            "--min-cpu-seconds",
            min,
        ]
    };
    let wrote = |out: &str| out.lines().any(|l| l.starts_with("bench.json: wrote "));
    // A host fast enough to run 5 steps at N = 32 in no measurable time:
    // the span is extended until the CPU clock resolves it, and recorded.
    let short = e.ok(&args("32", "5", "0.05"));
    assert!(wrote(&short), "{short}");
    assert!(
        short.contains("5 steps took under --min-cpu-seconds 0.05; timed "),
        "{short}"
    );
    let rec = Store::open(&e.store)
        .read_bench()
        .expect("bench.json parses")
        .expect("bench.json written");
    assert_eq!(rec.n, 32);
    let r = rec.particle_steps_per_core_second;
    assert!((1e5..1e10).contains(&r), "{r}\n{short}");
    // Without extension the same span is refused, not recorded as ~∞
    // (5 steps of 32 particles take microseconds on any host, 1000× below
    // the 0.04 s the record needs), and the earlier record stays.
    let refused = e.ok(&args("32", "5", "0"));
    assert!(!wrote(&refused), "{refused}");
    assert!(
        refused
            .lines()
            .any(|l| l.starts_with("bench.json: N = 32 skipped, its timed span used ")),
        "{refused}"
    );
    // --thread-counts: the counts asked for, each N measured with each;
    // 0 is refused as bad input (exit 2) and the record stays.
    let mut counts = args("64", "20", "0").to_vec();
    counts.extend(["--thread-counts", "1,2", "--no-record"]);
    let both = e.ok(&counts);
    let rows: Vec<&str> = both
        .lines()
        .filter(|l| l.split_whitespace().next() == Some("64"))
        .collect();
    assert_eq!(rows.len(), 2, "{both}");
    assert_eq!(rows[1].split_whitespace().nth(1), Some("2"), "{both}");
    let mut zero = args("64", "20", "0").to_vec();
    zero.extend(["--thread-counts", "1,0"]);
    let o = e.jam(&zero);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--thread-counts: 0 is not a thread count"),
        "{err}"
    );
    let bench = e.ok(&args("512,64", "50", "0.05"));
    assert!(wrote(&bench), "{bench}");
    let rec = Store::open(&e.store)
        .read_bench()
        .expect("bench.json parses")
        .expect("bench.json written");
    assert_eq!(rec.n, 512, "the largest N measured, whatever the order");
    // The engine does ~1e7–1e8 particle-steps per CPU-second on current
    // cores; outside 1e5–1e10 the CPU clock was misread.
    let r = rec.particle_steps_per_core_second;
    assert!((1e5..1e10).contains(&r), "{r}\n{bench}");
    let (after, bench_rate) = dry(&e);
    assert!(
        after.contains("throughput: measured by `jamming bench` (1 thread, N = 512)"),
        "{after}"
    );
    // The cost line prints the rate with 3 significant digits: rounding
    // error ≤ 0.5 % (mantissa 1.00); a wrong figure is off by far more.
    let rel = (bench_rate / rec.particle_steps_per_core_second - 1.0).abs();
    assert!(rel < 1e-2, "{bench_rate} vs {rec:?}\n{before}");
    assert!(
        (cost_rate / 2.0e7 - 1.0).abs() < 1e-2,
        "before bench: pipeline.toml's [cost]"
    );
}

#[test]
fn thread_count_does_not_change_any_output() {
    let cfg = good("medium.toml");
    let c = cfg.to_str().expect("utf8");
    let one = env();
    one.ok(&["--threads", "1", "run", "--config", c]);
    let two = env();
    // More threads than this 2-core host has: asked for explicitly.
    two.ok(&["--threads", "3", "--oversubscribe", "run", "--config", c]);
    assert_eq!(one.tables(), two.tables());
    let keys = |e: &Env| -> Vec<String> {
        Store::open(&e.store)
            .list()
            .expect("ls")
            .into_iter()
            .map(|x| format!("{}/{}", x.stage, x.key))
            .collect()
    };
    assert_eq!(
        keys(&one),
        keys(&two),
        "same keys, so same content hashes upstream"
    );
}

#[test]
fn store_show_ls_and_gc_from_the_command_line() {
    let e = env();
    let cfg = good("tiny.toml");
    e.run(&cfg);
    let ls = e.ok(&["store", "ls"]);
    let avg_key = ls
        .lines()
        .find(|l| l.starts_with("averages"))
        .and_then(|l| l.split_whitespace().nth(1))
        .expect("averages in ls")
        .to_string();
    // --hashes: the same files, each with its recorded content and output hash.
    let hashed = e.ok(&["store", "ls", "--hashes"]);
    assert_eq!(hashed.lines().count(), ls.lines().count(), "{hashed}");
    assert!(
        hashed
            .lines()
            .next()
            .is_some_and(|h| h.split_whitespace().take(4).eq([
                "stage",
                "key",
                "content_hash",
                "output_hash"
            ])),
        "{hashed}"
    );
    for line in hashed.lines().skip(1) {
        let f: Vec<&str> = line.split_whitespace().collect();
        let file = f.last().expect("a file column");
        let prov = parquet::read_provenance(Path::new(file)).expect("provenance");
        assert_eq!(
            (f[1], f[2], f[3]),
            (
                prov.key.as_str(),
                prov.content_hash.as_str(),
                prov.output_hash.as_str()
            ),
            "{line}"
        );
    }
    let show = e.ok(&["store", "show", &avg_key[..10]]);
    assert!(
        show.contains("shape: (6, 24)") && show.contains("\"stage\": \"averages\""),
        "{show}"
    );
    // A run of another campaign, then gc for the tiny one: only that goes.
    let other = e.write_config(
        "other.toml",
        "[campaign]\n[campaign.strain]\nmin = 0.1\nmax = 0.2\n[[campaign.group]]\nn = [16]\nphi = [0.83]\ngdot = [1e-3]\n[fits]\nphi_min = 0.82\nphi_max = 0.84\ngdot_max = [1e-3]\n",
    );
    e.run(&other);
    let before = Store::open(&e.store).list().expect("ls").len();
    let out = e.ok(&["store", "gc", "--config", cfg.to_str().expect("utf8")]);
    let after = Store::open(&e.store).list().expect("ls").len();
    assert!(after < before, "{out}");
    let n = e.log_len();
    e.run(&cfg);
    assert!(
        e.log_since(n).iter().all(|x| x.0 == "reused"),
        "gc removed a live artefact"
    );
    verify_clean(&e);
}

/// A key the test holds as text, for the store's typed API.
fn k(s: &str) -> jamming::store::Key {
    jamming::store::Key::parse(s, "test").expect("a key")
}
