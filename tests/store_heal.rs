//! A store that heals and never loses work by accident (issue 13), through
//! the built binary: damaged artefacts of every kind are quarantined and
//! recomputed, `verify` tells the whole truth and `--repair` quarantines, a
//! full disk or a read-only directory fails cleanly and the next run
//! completes, and `gc` asks first, keeps every preset and respects a
//! running campaign. Each test has its own temporary store.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use jamming::store::{Store, parquet};

mod common;
use common::{BIN, Env, env, good, root};

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).to_string(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

/// A run whose write failed: exit 1, the OS's reason printed once, and the
/// message naming a path under `under`.
fn failed_write(o: &Output, how: &str, reason: &str, under: &Path) {
    let (out, err) = text(o);
    assert_eq!(o.status.code(), Some(1), "{how}: {out}\n{err}");
    assert_eq!(
        err.matches(reason).count(),
        1,
        "{how}: the reason, once: {err}"
    );
    assert!(
        err.contains(&format!("{}/", under.display())),
        "{how}: the message names the path: {err}"
    );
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

    /// Runs and asserts exit 0; returns (stdout, stderr).
    fn ok(&self, args: &[&str]) -> (String, String) {
        let o = self.jam(args);
        let (out, err) = text(&o);
        assert!(
            o.status.success(),
            "jamming {args:?} failed ({:?}):\n{out}\n{err}",
            o.status.code()
        );
        (out, err)
    }

    fn store(&self) -> Store {
        Store::open(&self.store)
    }

    fn log_len(&self) -> usize {
        self.store().read_log().expect("log").len()
    }

    /// (event, stage, key) of the log from `from` on.
    fn log_since(&self, from: usize) -> Vec<(String, String, String)> {
        self.store()
            .read_log()
            .expect("log")
            .into_iter()
            .skip(from)
            .map(|e| (e.event, e.stage, e.key))
            .collect()
    }

    fn write_config(&self, name: &str, text: &str) -> PathBuf {
        let p = self.dir.join(name);
        std::fs::write(&p, text).expect("write config");
        p
    }

    fn tables(&self) -> BTreeMap<String, String> {
        let mut out = BTreeMap::new();
        let dir = self.reports.join("tables");
        for e in std::fs::read_dir(&dir).expect("tables").flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if !name.starts_with('.') {
                out.insert(name, std::fs::read_to_string(e.path()).expect("read table"));
            }
        }
        out
    }

    fn verify_clean(&self) {
        let (out, _) = self.ok(&["store", "verify"]);
        assert!(out.contains(" 0 problems"), "verify: {out}");
    }

    /// Names of the files under `<store>/quarantine/<sub>/`.
    fn quarantined(&self, sub: &str) -> Vec<String> {
        std::fs::read_dir(self.store.join("quarantine").join(sub))
            .map(|d| {
                d.flatten()
                    .map(|e| e.file_name().to_string_lossy().to_string())
                    .collect()
            })
            .unwrap_or_default()
    }
}

fn keys_ran(ev: &[(String, String, String)], stage: &str) -> BTreeSet<String> {
    ev.iter()
        .filter(|e| e.0 == "ran" && e.1 == stage)
        .map(|e| e.2.clone())
        .collect()
}

#[derive(Debug, Clone, Copy)]
enum Harm {
    /// Four bytes inverted in the middle of the file.
    Flip,
    /// The last third cut off.
    Truncate,
}

fn harm(path: &Path, how: Harm) {
    let mut b = std::fs::read(path).expect("read victim");
    match how {
        Harm::Flip => {
            let at = b.len() / 2;
            for x in &mut b[at..at + 4] {
                *x ^= 0xff;
            }
        }
        Harm::Truncate => b.truncate(b.len() - b.len() / 3),
    }
    std::fs::write(path, b).expect("write victim");
}

/// The checkpoint simulate run `key` of `config`'s `preset` writes halfway
/// through: its own spec (model, state point, strain, sampling, and the
/// previous run's configuration handed to its rate, as `run_chain` starts
/// it) advanced half its steps, tagged with its key. Read from the store
/// while the run's provenance and its previous run are still there.
fn own_checkpoint(store: &Store, config: &Path, preset: &str, key: &str) -> Vec<u8> {
    use jamming::pipeline::config::Config;
    use jamming::pipeline::stages::simulate;
    use jamming::sim::{Init, Length, RunSpec, Simulation, StatePoint};
    let cfg = Config::load(config, Some(preset)).expect("config");
    let prov = store.provenance("simulate", &k(key)).expect("provenance");
    let num = |k: &str| {
        prov.params
            .get(k)
            .and_then(serde_json::Value::as_f64)
            .unwrap_or_else(|| panic!("run {key} records no `{k}`"))
    };
    let prev = prov.inputs[0].key.as_ref().expect("a stored previous run");
    let (tables, _) = store.read_output("simulate", prev).expect("previous run");
    let table = tables
        .iter()
        .find(|t| t.name() == simulate::CONFIGURATION)
        .expect("previous configuration");
    let mut c = simulate::configuration_of(table).expect("configuration");
    c.hand_off(num("gdot"));
    let mut spec = RunSpec::new(
        cfg.model,
        StatePoint {
            n: num("n") as usize,
            phi: num("phi"),
            gdot: num("gdot"),
        },
        Init::From(c),
        Length::Strain(num("strain")),
    );
    spec.sample_every = num("sample_every");
    let mut sim = Simulation::new(spec).expect("valid run");
    let half = sim.progress().total_steps / 2;
    assert!(half > 0, "run {key} is too short to checkpoint");
    sim.advance(half);
    jamming::store::checkpoint::encode(&sim.checkpoint(), key)
}

/// Simulate runs that start from the previous run's configuration.
fn chained_sims(store: &Store) -> Vec<String> {
    store
        .list()
        .expect("ls")
        .into_iter()
        .filter(|e| e.stage == "simulate" && e.path == store.primary_path("simulate", &e.key))
        .filter(|e| {
            store
                .provenance("simulate", &e.key)
                .expect("provenance")
                .params
                .get("init")
                .and_then(|v| v.as_str())
                == Some("previous")
        })
        .map(|e| e.key.to_string())
        .collect()
}

fn primary_key(store: &Store, stage: &str) -> String {
    store
        .list()
        .expect("ls")
        .into_iter()
        .find(|e| e.stage == stage && e.path == store.primary_path(stage, &e.key))
        .unwrap_or_else(|| panic!("no {stage} artefact"))
        .key
        .to_string()
}

fn remove_run(store: &Store, stage: &str, key: &str) {
    for e in store.list().expect("ls") {
        if e.stage == stage && e.key == key {
            std::fs::remove_file(&e.path).expect("rm");
        }
    }
    let _ = std::fs::remove_file(store.manifest_path(stage, &k(key)));
}

#[test]
fn every_kind_of_damaged_artefact_is_quarantined_and_recomputed() {
    let e = env();
    let cfg = root().join("pipeline.toml");
    let c = cfg.to_str().expect("utf8");
    let args = ["run", "--config", c, "--preset", "smoke"];
    e.ok(&args);
    let want = e.tables();
    let store = e.store();
    let chained = chained_sims(&store);
    assert!(chained.len() >= 7, "smoke has chains: {}", chained.len());
    // The control: a run's own checkpoint, undamaged, is resumed. So what
    // makes the checkpoints below unusable is their damage, not whose
    // they are.
    {
        let key = &chained[6];
        let bytes = own_checkpoint(&store, &cfg, "smoke", key);
        remove_run(&store, "simulate", key);
        let ck = store.checkpoint_path(&k(key));
        std::fs::create_dir_all(ck.parent().expect("dir")).expect("mkdir");
        std::fs::write(&ck, bytes).expect("write checkpoint");
        let n = e.log_len();
        let (_, err) = e.ok(&args);
        let ev = e.log_since(n);
        assert!(!err.contains("unusable checkpoint"), "{err}");
        assert!(
            ev.iter()
                .any(|x| x.0 == "resumed" && x.1 == "simulate" && &x.2 == key),
            "its own checkpoint was not resumed: {ev:?}"
        );
        assert_eq!(keys_ran(&ev, "simulate"), BTreeSet::from([key.clone()]));
        assert!(!ck.exists(), "checkpoint left after the run completed");
        assert_eq!(e.tables(), want, "resumed run differs from a clean run");
    }
    for (round, how) in [Harm::Flip, Harm::Truncate].into_iter().enumerate() {
        // One artefact of each kind; distinct simulate runs per round.
        let series_key = chained[3 * round].clone();
        let config_key = chained[3 * round + 1].clone();
        let ckpt_key = chained[3 * round + 2].clone();
        let avg = primary_key(&store, "averages");
        let fit = primary_key(&store, "fits_plain");
        let fig = primary_key(&store, "finite_size");
        let victims: Vec<(&str, &str, PathBuf)> = vec![
            (
                "time series",
                "simulate",
                store.primary_path("simulate", &k(&series_key)),
            ),
            (
                "configuration",
                "simulate",
                store.extra_path("simulate", &k(&config_key), "configuration"),
            ),
            (
                "averages",
                "averages",
                store.primary_path("averages", &k(&avg)),
            ),
            (
                "fit table",
                "fits_plain",
                store.primary_path("fits_plain", &k(&fit)),
            ),
            (
                "figure input",
                "finite_size",
                store.extra_path("finite_size", &k(&fig), "finite_size_points"),
            ),
        ];
        for (_, _, p) in &victims {
            harm(p, how);
        }
        // The checkpoint: its run is not in the store (as after a kill),
        // and the checkpoint it left, its own, is damaged.
        let ckpt_prov = store.provenance("simulate", &k(&ckpt_key)).expect("prov");
        let bytes = own_checkpoint(&store, &cfg, "smoke", &ckpt_key);
        remove_run(&store, "simulate", &ckpt_key);
        let ck = store.checkpoint_path(&k(&ckpt_key));
        std::fs::create_dir_all(ck.parent().expect("dir")).expect("mkdir");
        std::fs::write(&ck, bytes).expect("write checkpoint");
        harm(&ck, how);

        let n = e.log_len();
        let (out, err) = e.ok(&args);
        let ev = e.log_since(n);
        for (kind, stage, p) in &victims {
            let shown = format!("warning: damaged artefact {}", p.display());
            assert!(
                err.contains(&shown),
                "{how:?} {kind}: no warning naming {}:\n{err}",
                p.display()
            );
            let name = p.file_name().and_then(|n| n.to_str()).expect("name");
            assert!(
                e.quarantined(stage).iter().any(|q| q.starts_with(name)),
                "{how:?} {kind}: {name} not in quarantine/{stage}: {:?}",
                e.quarantined(stage)
            );
        }
        // What was wrong is said, in the warning and in the run log.
        let why = match how {
            Harm::Flip => "bytes differ from those written",
            Harm::Truncate => "were written (truncated or overwritten)",
        };
        assert!(err.contains(why), "{how:?}: {err}");
        let log = store.read_log().expect("log");
        let q: Vec<_> = log[n..]
            .iter()
            .filter(|x| x.event == "quarantined")
            .collect();
        assert_eq!(q.len(), 6, "{how:?}: one quarantine line per victim: {q:?}");
        assert!(q.iter().all(|x| !x.detail.is_empty()), "{q:?}");
        // The checkpoint is refused for its damage (its hash), and its run
        // starts again from the last good state: the previous run's
        // configuration, giving the clean run's output.
        let warning = err
            .lines()
            .find(|l| l.contains(&format!("unusable checkpoint {}", ck.display())))
            .unwrap_or_else(|| panic!("{how:?}: no warning naming {}:\n{err}", ck.display()));
        assert!(
            warning.contains("content hash mismatch (damaged or truncated file)")
                && warning.contains("restarts from its initial state"),
            "{how:?}: {warning}"
        );
        assert!(!ck.exists(), "the damaged checkpoint was left in place");
        assert!(!e.quarantined("checkpoints").is_empty());
        assert!(
            !ev.iter().any(|x| x.0 == "resumed" && x.2 == ckpt_key),
            "{how:?}: resumed from a damaged checkpoint: {ev:?}"
        );
        let again = store.provenance("simulate", &k(&ckpt_key)).expect("prov");
        assert_eq!(again.inputs, ckpt_prov.inputs, "{how:?}: another start");
        assert_eq!(
            again.output_hash, ckpt_prov.output_hash,
            "{how:?}: the restarted run differs from the clean one"
        );
        // Recomputed: exactly the damaged runs; early cutoff spares the rest
        // (the chains resume from the last good configuration).
        assert_eq!(
            keys_ran(&ev, "simulate"),
            BTreeSet::from([series_key, config_key, ckpt_key]),
            "{how:?}"
        );
        assert!(keys_ran(&ev, "trim").is_empty(), "{how:?}: trim reran");
        for (stage, key) in [
            ("averages", &avg),
            ("fits_plain", &fit),
            ("finite_size", &fig),
        ] {
            assert_eq!(
                keys_ran(&ev, stage),
                BTreeSet::from([key.clone()]),
                "{how:?} {stage}"
            );
        }
        for stage in ["fits_corrected", "stability", "logcorr", "table1"] {
            assert!(keys_ran(&ev, stage).is_empty(), "{how:?}: {stage} reran");
        }
        assert!(out.contains("done: ran 6,"), "{how:?}: {out}");
        assert_eq!(e.tables(), want, "{how:?}: tables differ from a clean run");
        e.verify_clean();
    }
}

#[test]
fn verify_reports_damage_and_missing_companions_and_repair_quarantines() {
    let e = env();
    let cfg = good("tiny.toml");
    let c = cfg.to_str().expect("utf8");
    e.ok(&["run", "--config", c]);
    let want = e.tables();
    let store = e.store();
    let avg = primary_key(&store, "averages");
    let sim = chained_sims(&store)[0].clone();
    let avg_path = store.primary_path("averages", &k(&avg));
    let conf = store.extra_path("simulate", &k(&sim), "configuration");
    harm(&avg_path, Harm::Flip);
    std::fs::remove_file(&conf).expect("rm configuration");

    let o = e.jam(&["store", "verify"]);
    let (out, _) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}");
    let line = |p: &Path| {
        out.lines()
            .find(|l| l.starts_with(&format!("BAD {}", p.display())))
            .unwrap_or_else(|| panic!("no BAD line for {}:\n{out}", p.display()))
            .to_string()
    };
    assert!(line(&avg_path).contains("bytes differ"), "{out}");
    assert!(
        line(&conf).contains("missing: the run's manifest lists it"),
        "{out}"
    );

    let (out, _) = e.ok(&["store", "verify", "--repair"]);
    assert!(out.contains("repaired: 2 damaged runs"), "{out}");
    assert!(!avg_path.exists() && !store.exists("simulate", &k(&sim)));
    assert!(
        e.quarantined("averages")
            .iter()
            .any(|q| q.starts_with(&format!("{avg}.parquet."))),
        "{out}"
    );
    e.verify_clean();
    let n = e.log_len();
    e.ok(&["run", "--config", c]);
    let ev = e.log_since(n);
    assert_eq!(keys_ran(&ev, "simulate"), BTreeSet::from([sim]));
    assert_eq!(keys_ran(&ev, "averages"), BTreeSet::from([avg]));
    assert_eq!(e.tables(), want);
    e.verify_clean();
}

#[test]
fn a_store_written_before_manifests_keeps_working_and_damage_is_still_found() {
    let e = env();
    let cfg = good("tiny.toml");
    let c = cfg.to_str().expect("utf8");
    e.ok(&["run", "--config", c]);
    let want = e.tables();
    let store = e.store();
    let manifests = || -> Vec<PathBuf> {
        store
            .list()
            .expect("ls")
            .into_iter()
            .map(|x| store.manifest_path(&x.stage, &x.key))
            .filter(|p| p.is_file())
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect()
    };
    let all = manifests();
    assert!(all.len() > 10, "{all:?}");
    for m in &all {
        std::fs::remove_file(m).expect("rm manifest");
    }
    let (out, _) = e.ok(&["store", "verify"]);
    assert!(out.contains("have no manifest"), "{out}");
    // An old store is reused as it is (checked by decoding) and gets its
    // manifests back.
    let n = e.log_len();
    e.ok(&["run", "--config", c]);
    assert!(e.log_since(n).iter().all(|x| x.0 == "reused"));
    assert_eq!(manifests(), all, "manifests adopted");
    // Without manifests, a lost companion and a flipped table are found.
    for m in &all {
        std::fs::remove_file(m).expect("rm manifest");
    }
    let sim = chained_sims(&store)[1].clone();
    std::fs::remove_file(store.extra_path("simulate", &k(&sim), "configuration")).expect("rm");
    let avg = primary_key(&store, "averages");
    harm(&store.primary_path("averages", &k(&avg)), Harm::Flip);
    let n = e.log_len();
    let (_, err) = e.ok(&["run", "--config", c]);
    assert!(err.contains("a companion table is missing"), "{err}");
    let ev = e.log_since(n);
    assert_eq!(keys_ran(&ev, "simulate"), BTreeSet::from([sim]));
    assert_eq!(keys_ran(&ev, "averages"), BTreeSet::from([avg]));
    assert_eq!(e.tables(), want);
    e.verify_clean();
}

#[test]
fn verify_and_gc_of_a_store_that_does_not_exist_are_errors() {
    let e = env();
    for args in [
        vec!["store", "verify"],
        vec![
            "store",
            "gc",
            "--config",
            good("tiny.toml").to_str().expect("utf8"),
        ],
    ] {
        let o = e.jam(&args);
        let (out, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {out}{err}");
        assert!(
            err.contains(&format!("no store at {}", e.store.display())),
            "{err}"
        );
        assert!(!e.store.exists(), "{args:?} created the store");
    }
}

// ---------------------------------------------------------------- full disk

/// A filesystem of `bytes` mounted at `dir` (tmpfs), unmounted on drop.
struct Mount(PathBuf);

impl Mount {
    fn tmpfs(dir: &Path, bytes: u64) -> Result<Mount, String> {
        std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
        let o = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}"), "tmpfs"])
            .arg(dir)
            .output()
            .map_err(|e| format!("cannot run mount: {e}"))?;
        if o.status.success() {
            Ok(Mount(dir.to_path_buf()))
        } else {
            Err(String::from_utf8_lossy(&o.stderr).trim().to_string())
        }
    }

    fn grow(&self, bytes: u64) {
        let o = Command::new("mount")
            .args(["-o", &format!("remount,size={bytes}")])
            .arg(&self.0)
            .output()
            .expect("mount");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Every table and manifest of the store with its bytes.
fn artefacts(store: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    for d in std::fs::read_dir(store).into_iter().flatten().flatten() {
        let name = d.file_name().to_string_lossy().to_string();
        if !d.path().is_dir() || ["checkpoints", "locks", "quarantine"].contains(&name.as_str()) {
            continue;
        }
        for f in std::fs::read_dir(d.path()).expect("ls").flatten() {
            out.insert(f.path(), std::fs::read(f.path()).expect("read"));
        }
    }
    out
}

fn no_temp_files(store: &Path) {
    fn walk(d: &Path) {
        for f in std::fs::read_dir(d).into_iter().flatten().flatten() {
            let name = f.file_name().to_string_lossy().to_string();
            assert!(
                !name.contains(".tmp."),
                "partial file left: {}",
                f.path().display()
            );
            if f.path().is_dir() {
                walk(&f.path());
            }
        }
    }
    walk(store);
}

#[test]
fn a_write_that_fails_ends_the_run_cleanly_and_the_next_run_completes() {
    let cfg = good("medium.toml");
    let c = cfg.to_str().expect("utf8");
    let reference = env();
    reference.ok(&["run", "--config", c]);
    let want = reference.tables();
    let full: u64 = artefacts(&reference.store)
        .values()
        .map(|b| b.len() as u64)
        .sum();

    let e = env();
    let small = e.dir.join("small");
    // A filesystem of 40 % of what the campaign stores fills up mid-campaign.
    let size = (full * 2 / 5).max(64 * 1024);
    let (mount, how) = match Mount::tmpfs(&small, size) {
        Ok(m) => (Some(m), "tmpfs"),
        Err(why) => {
            println!("no tmpfs ({why}): falling back to RLIMIT_FSIZE");
            (None, "RLIMIT_FSIZE")
        }
    };
    let store = small.join("data");
    let run = |limit: Option<u64>| -> Output {
        let mut c = match limit {
            // Ignore SIGXFSZ so an oversized write fails with EFBIG.
            Some(blocks) => {
                let mut c = Command::new("sh");
                c.arg("-c")
                    .arg(format!("trap '' XFSZ; ulimit -f {blocks}; exec \"$@\""))
                    .arg("sh")
                    .arg(BIN);
                c
            }
            None => Command::new(BIN),
        };
        c.arg("--store")
            .arg(&store)
            .arg("--reports")
            .arg(&e.reports)
            .args(["run", "--config", c_str(&cfg)])
            .stdin(Stdio::null())
            .output()
            .expect("run")
    };
    fn c_str(p: &Path) -> &str {
        p.to_str().expect("utf8")
    }
    let biggest = artefacts(&reference.store)
        .values()
        .map(|b| b.len() as u64)
        .max()
        .unwrap_or(0);
    if mount.is_none() {
        std::fs::create_dir_all(&small).expect("mkdir");
    }
    let o = run(mount.is_none().then_some(biggest / 4 / 512));
    let reason = if mount.is_some() {
        "No space left on device"
    } else {
        "File too large"
    };
    failed_write(&o, how, reason, &store);
    no_temp_files(&store);
    let kept = artefacts(&store);
    assert!(
        !kept.is_empty(),
        "{how}: nothing was written before the disk filled"
    );
    // What is stored is complete and verifies.
    let v = Command::new(BIN)
        .arg("--store")
        .arg(&store)
        .args(["store", "verify"])
        .output()
        .expect("verify");
    let (vout, _) = text(&v);
    assert!(v.status.success() && vout.contains(" 0 problems"), "{vout}");
    // With space, the next run completes with the uninterrupted tables and
    // nothing stored before was lost or rewritten.
    if let Some(m) = &mount {
        m.grow(64 << 20);
    }
    let o = run(None);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{how}: {out}\n{err}");
    assert_eq!(e.tables(), want, "{how}");
    let after = artefacts(&store);
    for (p, b) in &kept {
        assert!(
            after.get(p) == Some(b),
            "{how}: {} lost or rewritten",
            p.display()
        );
    }
    no_temp_files(&store);
    println!("full-disk test ran with {how} ({size} bytes of {full})");
}

#[test]
fn full_disk_test_can_run_here() {
    // Under CI the full-disk test must not silently degrade: tmpfs or the
    // RLIMIT_FSIZE fallback (a POSIX shell) must be available.
    let sh = Command::new("sh").args(["-c", "ulimit -f 1"]).status();
    let ok = sh.is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true: neither tmpfs nor `sh -c ulimit -f` is available for the full-disk test"
        );
        println!("SKIP: no POSIX shell with ulimit; the full-disk test cannot run here");
    }
}

// ---------------------------------------------------------------- read-only

/// A directory made read-only, writable again on drop: by its mode where
/// that stops writes (not as root, whom `chmod` does not stop), else by a
/// read-only bind mount of it onto itself (needs CAP_SYS_ADMIN). Each way
/// is checked by trying to create a file.
enum ReadOnly {
    Mode(PathBuf, std::fs::Permissions),
    Mount(PathBuf),
}

fn can_create_in(dir: &Path) -> bool {
    let probe = dir.join(".probe");
    let ok = std::fs::write(&probe, b"").is_ok();
    let _ = std::fs::remove_file(&probe);
    ok
}

impl ReadOnly {
    fn make(dir: &Path) -> Result<(ReadOnly, &'static str), String> {
        use std::os::unix::fs::PermissionsExt;
        let old = std::fs::metadata(dir).expect("stat").permissions();
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o555)).expect("chmod");
        if !can_create_in(dir) {
            return Ok((ReadOnly::Mode(dir.to_path_buf(), old), "chmod"));
        }
        std::fs::set_permissions(dir, old).expect("chmod back");
        let mount = |args: &[&str]| -> Result<(), String> {
            let o = Command::new("mount")
                .args(args)
                .arg(dir)
                .arg(dir)
                .output()
                .map_err(|e| format!("cannot run mount: {e}"))?;
            if o.status.success() {
                Ok(())
            } else {
                Err(String::from_utf8_lossy(&o.stderr).trim().to_string())
            }
        };
        mount(&["--bind"])
            .map_err(|e| format!("chmod does not stop this user; bind mount: {e}"))?;
        let guard = ReadOnly::Mount(dir.to_path_buf());
        // `mount -o remount,ro,bind DIR` takes one path.
        let o = Command::new("mount")
            .args(["-o", "remount,ro,bind"])
            .arg(dir)
            .output()
            .map_err(|e| format!("cannot run mount: {e}"))?;
        if !o.status.success() {
            return Err(format!(
                "read-only remount: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ));
        }
        if can_create_in(dir) {
            return Err("a read-only bind mount did not stop writes".into());
        }
        Ok((guard, "read-only bind mount"))
    }
}

impl Drop for ReadOnly {
    fn drop(&mut self) {
        match self {
            ReadOnly::Mode(dir, old) => {
                let _ = std::fs::set_permissions(dir, old.clone());
            }
            ReadOnly::Mount(dir) => {
                let _ = Command::new("umount").arg(&*dir).status();
            }
        }
    }
}

/// Tiny with one chain more: what it adds to a tiny store must be written.
fn tiny_plus() -> String {
    std::fs::read_to_string(good("tiny.toml"))
        .expect("tiny.toml")
        .replace("phi = [0.82, 0.84]", "phi = [0.82, 0.84, 0.86]")
}

#[test]
fn a_read_only_stage_directory_fails_the_run_cleanly_and_the_next_run_completes() {
    let reference = env();
    let plus = reference.write_config("plus.toml", &tiny_plus());
    reference.ok(&["run", "--config", plus.to_str().expect("utf8")]);
    let want = reference.tables();
    let e = env();
    e.ok(&["run", "--config", good("tiny.toml").to_str().expect("utf8")]);
    let plus = e.write_config("plus.toml", &tiny_plus());
    let args = ["run", "--config", plus.to_str().expect("utf8")];
    let before = artefacts(&e.store);
    let sims = e.store.join("simulate");
    let (guard, how) = match ReadOnly::make(&sims) {
        Ok(g) => g,
        Err(why) => {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI=true: cannot make a directory read-only here: {why}"
            );
            println!("SKIP: cannot make a directory read-only here: {why}");
            return;
        }
    };
    // The new chain's first run cannot be stored: the run ends with the
    // path and the reason, leaves no partial file and loses nothing.
    let o = e.jam(&args);
    let reason = if how == "chmod" {
        "Permission denied"
    } else {
        "Read-only file system"
    };
    failed_write(&o, how, reason, &sims);
    drop(guard);
    no_temp_files(&e.store);
    assert_eq!(artefacts(&e.store), before, "{how}: the store changed");
    e.verify_clean();
    // Writable again: the next run completes with a clean run's tables.
    e.ok(&args);
    assert_eq!(e.tables(), want, "{how}");
    let after = artefacts(&e.store);
    for (p, b) in &before {
        assert!(
            after.get(p) == Some(b),
            "{how}: {} lost or rewritten",
            p.display()
        );
    }
    println!("read-only test ran with {how}");
}

// ---------------------------------------------------------------- gc

/// Two presets over the tiny campaign: `a` and `b` share nothing.
const PRESETS: &str = "[fits]\nphi_min = 0.82\nphi_max = 0.85\ngdot_max = [1e-3]\n\
[campaign]\nsample_every = 2e-3\n\
[campaign.strain]\nreference_gdot = 1e-3\nfar = 0.3\nnear = 0.3\nexponent = 0.0\nmin = 0.1\nmax = 1.0\n\
[[preset.a.campaign.group]]\nn = [16]\nphi = [0.82, 0.84]\ngdot = [1e-3, 3e-4]\n\
[[preset.b.campaign.group]]\nn = [16]\nphi = [0.83, 0.85]\ngdot = [1e-3, 3e-4]\n";

/// The keys a fresh store holds after running `preset` of `config`.
fn preset_keys(config: &str, preset: &str) -> BTreeSet<String> {
    let tmp = env();
    tmp.ok(&["run", "--config", config, "--preset", preset]);
    tmp.store()
        .list()
        .expect("ls")
        .into_iter()
        .map(|x| x.key.to_string())
        .collect()
}

fn artefact_count(e: &Env) -> usize {
    e.store().list().expect("ls").len()
}

#[test]
fn gc_keeps_every_preset_by_default_and_only_preset_narrows() {
    let e = env();
    let cfg = e.write_config("p.toml", PRESETS);
    let c = cfg.to_str().expect("utf8");
    e.ok(&["run", "--config", c, "--preset", "a"]);
    let a_files = artefact_count(&e);
    e.ok(&["run", "--config", c, "--preset", "b"]);
    let both = artefact_count(&e);
    assert!(both > a_files);
    // Default: both presets are live; nothing goes.
    let (out, _) = e.ok(&["store", "gc", "--config", c]);
    assert!(out.contains("removed 0 artefact files"), "{out}");
    assert!(
        out.contains("every preset of") && out.contains("a, b"),
        "{out}"
    );
    assert_eq!(artefact_count(&e), both);
    // Narrowed to `a` (confirmed: b's may be more than half): b's go, a's
    // stay and are reused.
    let (out, _) = e.ok(&["store", "gc", "--config", c, "--only-preset", "a", "--yes"]);
    assert!(out.contains("preset `a`"), "{out}");
    assert_eq!(artefact_count(&e), a_files, "{out}");
    let n = e.log_len();
    e.ok(&["run", "--config", c, "--preset", "a"]);
    assert!(e.log_since(n).iter().all(|x| x.0 == "reused"));
    e.verify_clean();
}

#[test]
fn gc_of_a_smoke_store_with_the_default_config_removes_nothing() {
    // The report: a `--preset smoke` store and `gc` without a
    // preset deleted every file. Planning every preset of pipeline.toml
    // (paper included) is cheap: keys are known up to the first missing run.
    let e = env();
    let cfg = root().join("pipeline.toml");
    let c = cfg.to_str().expect("utf8");
    e.ok(&["run", "--config", c, "--preset", "smoke"]);
    let before = artefact_count(&e);
    let (out, _) = e.ok(&["store", "gc", "--config", c]);
    assert!(out.contains("removed 0 artefact files"), "{out}");
    assert_eq!(artefact_count(&e), before);
}

#[test]
fn gc_dry_run_summarises_per_stage_and_removes_nothing() {
    let e = env();
    let cfg = e.write_config("p.toml", PRESETS);
    let c = cfg.to_str().expect("utf8");
    e.ok(&["run", "--config", c, "--preset", "a"]);
    e.ok(&["run", "--config", c, "--preset", "b"]);
    let before = artefacts(&e.store);
    let (out, _) = e.ok(&[
        "store",
        "gc",
        "--config",
        c,
        "--only-preset",
        "a",
        "--dry-run",
    ]);
    assert!(out.contains("dry run: nothing removed"), "{out}");
    assert_eq!(artefacts(&e.store), before, "dry run removed something");
    // The summary: one line per stage, with files and bytes that go and
    // stay, counted here from the stage directories (tables and manifests).
    // Keys of b that a does not share (runs with equal inputs, e.g. two
    // empty stability tables, share a key).
    let b_keys: BTreeSet<String> = preset_keys(c, "b")
        .difference(&preset_keys(c, "a"))
        .cloned()
        .collect();
    assert!(b_keys.len() >= 10, "{b_keys:?}");
    // stage → [(files, bytes) that go, (files, bytes) that stay]
    let mut want: BTreeMap<String, [(usize, u64); 2]> = BTreeMap::new();
    for (path, bytes) in &before {
        let stage = path
            .parent()
            .and_then(Path::file_name)
            .and_then(|n| n.to_str())
            .expect("stage dir")
            .to_string();
        let name = path.file_name().and_then(|n| n.to_str()).expect("name");
        let key = name.split('.').next().expect("key");
        let side = usize::from(!b_keys.contains(key));
        let e = &mut want.entry(stage).or_default()[side];
        e.0 += 1;
        e.1 += bytes.len() as u64;
    }
    assert!(
        want.values().any(|[go, stay]| go.0 > 0 && stay.0 > 0),
        "{want:?}"
    );
    for (stage, [go, stay]) in &want {
        let line = out
            .lines()
            .find(|l| l.split_whitespace().next() == Some(stage.as_str()))
            .unwrap_or_else(|| panic!("no line for {stage}:\n{out}"));
        let f: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .map(|w| w.parse().expect("number"))
            .collect();
        assert_eq!(
            f,
            vec![go.0 as u64, go.1, stay.0 as u64, stay.1],
            "{stage}: remove files, bytes, keep files, bytes: {line}"
        );
    }
    assert!(out.contains("to remove:"), "{out}");
}

#[test]
fn gc_refuses_to_remove_more_than_half_without_yes() {
    let e = env();
    let tiny = good("tiny.toml");
    e.ok(&["run", "--config", tiny.to_str().expect("utf8")]);
    let before = artefacts(&e.store);
    // Another campaign: everything of tiny's would go.
    let other = e.write_config("o.toml", PRESETS);
    let o = other.to_str().expect("utf8");
    let r = e.jam(&["store", "gc", "--config", o]);
    let (out, err) = text(&r);
    assert_eq!(r.status.code(), Some(2), "{out}{err}");
    assert!(
        err.contains("more than half") && err.contains("--yes"),
        "{err}"
    );
    assert_eq!(artefacts(&e.store), before, "refused, yet removed");
    // Confirmed: what goes is exactly tiny's runs that the presets do not
    // share (some of tiny's simulations are also preset a's).
    let live: BTreeSet<String> = preset_keys(o, "a")
        .union(&preset_keys(o, "b"))
        .cloned()
        .collect();
    let (out, _) = e.ok(&["store", "gc", "--config", o, "--yes"]);
    let left: BTreeSet<String> = e
        .store()
        .list()
        .expect("ls")
        .into_iter()
        .map(|x| x.key.to_string())
        .collect();
    assert!(!left.is_empty() && left.is_subset(&live), "{out}");
    assert!(artefacts(&e.store).len() < before.len() / 2, "{out}");
}

#[test]
fn gc_with_preset_names_the_campaign_and_keeps_the_others() {
    // Two presets' runs in one store: `--preset` means "which campaign", as
    // everywhere else, and removes none of the other campaign's files.
    let e = env();
    let cfg = e.write_config("p.toml", PRESETS);
    let c = cfg.to_str().expect("utf8");
    e.ok(&["run", "--config", c, "--preset", "a"]);
    e.ok(&["run", "--config", c, "--preset", "b"]);
    let before = artefacts(&e.store);
    let (out, _) = e.ok(&["store", "gc", "--config", c, "--preset", "a"]);
    assert!(out.contains("removed 0 artefact files"), "{out}");
    assert!(
        out.contains("--only-preset a"),
        "the way to remove them: {out}"
    );
    assert_eq!(artefacts(&e.store), before, "--preset removed files");
    // A preset the file does not define: exit 2, nothing lost.
    let r = e.jam(&["store", "gc", "--config", c, "--preset", "zzz"]);
    let (out, err) = text(&r);
    assert_eq!(r.status.code(), Some(2), "{out}{err}");
    assert!(err.contains("unknown preset `zzz`"), "{err}");
    assert_eq!(artefacts(&e.store), before, "a refused gc removed files");
}

#[test]
fn gc_only_preset_asks_before_removing_more_than_half() {
    // Naming the preset to keep is not the confirmation: the "more than
    // half" guard applies to `--only-preset` too; `--yes`/`--force` confirm.
    for confirm in ["--yes", "--force"] {
        let e = env();
        let tiny = good("tiny.toml");
        e.ok(&["run", "--config", tiny.to_str().expect("utf8")]);
        let before = artefacts(&e.store);
        let other = e.write_config("o.toml", PRESETS);
        let o = other.to_str().expect("utf8");
        let (out, _) = e.ok(&[
            "store",
            "gc",
            "--config",
            o,
            "--only-preset",
            "a",
            "--dry-run",
        ]);
        let share = out
            .lines()
            .find_map(|l| l.strip_prefix("to remove: "))
            .unwrap_or_else(|| panic!("no share line:\n{out}"));
        let f: Vec<usize> = share
            .split(|c: char| !c.is_ascii_digit())
            .filter_map(|w| w.parse().ok())
            .collect();
        assert!(
            f.len() == 4 && 2 * f[0] > f[1],
            "not more than half: {share}"
        );
        let r = e.jam(&["store", "gc", "--config", o, "--only-preset", "a"]);
        let (out, err) = text(&r);
        assert_eq!(r.status.code(), Some(2), "{out}{err}");
        assert!(
            err.contains("more than half") && err.contains("--yes"),
            "{err}"
        );
        assert_eq!(artefacts(&e.store), before, "refused, yet removed");
        let (out, _) = e.ok(&["store", "gc", "--config", o, "--only-preset", "a", confirm]);
        assert!(
            out.contains(&format!("removed {} artefact files", f[0])),
            "{confirm}: {out}"
        );
        assert!(
            artefacts(&e.store).len() < before.len() / 2,
            "{confirm}: {out}"
        );
    }
}

#[test]
fn gc_keeps_what_a_running_campaign_holds() {
    let e = env();
    let cfg = e.write_config("p.toml", PRESETS);
    let c = cfg.to_str().expect("utf8");
    e.ok(&["run", "--config", c, "--preset", "a"]);
    e.ok(&["run", "--config", c, "--preset", "b"]);
    let store = e.store();
    let all: BTreeSet<String> = store
        .list()
        .expect("ls")
        .into_iter()
        .map(|x| x.key.to_string())
        .collect();
    // This process plays a running campaign of preset b: it holds b's keys
    // (as `jamming run` does for its whole run) and one key lock (a stage
    // run in progress).
    // Keys of b that a does not share (runs with equal inputs, e.g. two
    // empty stability tables, share a key).
    let b_keys: BTreeSet<String> = preset_keys(c, "b")
        .difference(&preset_keys(c, "a"))
        .cloned()
        .collect();
    let (first, rest): (Vec<String>, Vec<String>) = {
        let v: Vec<String> = b_keys.iter().cloned().collect();
        (vec![v[0].clone()], v[1..].to_vec())
    };
    // gc also keeps files written since a held campaign started (keys its
    // plan could not know yet), with 2 s of slack: wait past that, so what
    // keeps b's files here is the list of held keys, not their age.
    std::thread::sleep(std::time::Duration::from_millis(2100));
    let key_lock = store.lock(&k(&first[0])).expect("key lock");
    let held = store
        .campaign_lock(rest.iter().map(|s| k(s)).collect::<Vec<_>>().iter())
        .expect("campaign lock");
    let (out, _) = e.ok(&["store", "gc", "--config", c, "--only-preset", "a", "--yes"]);
    assert!(
        out.contains(&format!(
            "kept because a running process holds them: {} keys",
            b_keys.len()
        )),
        "{out}"
    );
    let now: BTreeSet<String> = store
        .list()
        .expect("ls")
        .into_iter()
        .map(|x| x.key.to_string())
        .collect();
    assert_eq!(now, all, "gc removed a held artefact");
    drop(key_lock);
    drop(held);
    e.ok(&["store", "gc", "--config", c, "--only-preset", "a", "--yes"]);
    let now: BTreeSet<String> = store
        .list()
        .expect("ls")
        .into_iter()
        .map(|x| x.key.to_string())
        .collect();
    assert!(now.is_disjoint(&b_keys), "released, b's artefacts go");
    // And the run's own hold: while `jamming run` runs, its keys are held.
    assert!(
        !e.store
            .join("locks")
            .read_dir()
            .expect("locks")
            .flatten()
            .any(|f| f.file_name().to_string_lossy().starts_with("campaign.")),
        "a finished run left its campaign lock"
    );
}

/// A chain of two runs of N = 64 whose second run takes a few seconds:
/// long enough for `gc` to run while it does.
/// The chain's second run (strain 30: ~2.5 s on a fast host, ~17 s on a slow
/// one) outlasts a `store gc` process (~0.2 s) by more than 10x on any host.
const LONG_CHAIN: &str = "[campaign]\nsample_every = 2e-3\ncheckpoint_every_s = 0.05\n\
[campaign.strain]\nreference_gdot = 1e-4\nfar = 8.0\nnear = 8.0\nexponent = 0.0\nmin = 0.1\nmax = 40.0\n\
[[campaign.override]]\nphi = 0.84\ngdot = 1e-4\nstrain = 30.0\n\
[[campaign.group]]\nn = [64]\nphi = [0.84]\ngdot = [1e-3, 1e-4]\n";

#[test]
fn gc_during_a_real_run_keeps_what_the_run_holds() {
    let e = env();
    let cfg = e.write_config("long.toml", LONG_CHAIN);
    let c = cfg.to_str().expect("utf8");
    let reference = env();
    reference.ok(&["run", "--config", c]);
    let want = reference.tables();
    e.ok(&["run", "--config", c]);
    // The long run (the chain's second) is to compute again; the rest of
    // the campaign's store is there and is what gc must not take: the keys
    // its plan knows (held by the campaign lock) and those downstream of
    // the long run (trim, averages, …), which it cannot know before the
    // run is done and then reuses (early cutoff).
    let store = e.store();
    let long = chained_sims(&store);
    assert_eq!(long.len(), 1, "{long:?}");
    let long = &long[0];
    remove_run(&store, "simulate", long);
    let before = artefacts(&e.store);
    let keys: BTreeSet<String> = store
        .list()
        .expect("ls")
        .into_iter()
        .map(|x| x.key.to_string())
        .collect();
    assert!(keys.len() >= 5, "{keys:?}");
    // Older than the run's hold (gc also keeps what was written since a
    // held campaign began, with 2 s of slack): what keeps them is the hold.
    std::thread::sleep(std::time::Duration::from_millis(2100));
    let n_log = e.log_len();
    let mut child = e
        .cmd(&["run", "--config", c])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let locks = e.store.join("locks");
    let held =
        |name: &str| std::fs::File::open(locks.join(name)).is_ok_and(|f| f.try_lock().is_err());
    let campaign_held = || {
        std::fs::read_dir(&locks).is_ok_and(|d| {
            d.flatten().any(|f| {
                let n = f.file_name().to_string_lossy().to_string();
                n.starts_with("campaign.") && n.ends_with(".lock") && held(&n)
            })
        })
    };
    let key_lock = format!("{long}.lock");
    let t0 = std::time::Instant::now();
    while !(campaign_held() && held(&key_lock)) && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(campaign_held() && held(&key_lock), "the run took no locks");
    // A plan that keeps none of this campaign's keys, confirmed.
    let other = e.write_config("o.toml", PRESETS);
    let (out, _) = e.ok(&[
        "store",
        "gc",
        "--config",
        other.to_str().expect("utf8"),
        "--yes",
    ]);
    assert!(
        child.try_wait().expect("try_wait").is_none(),
        "the run ended before gc did: make it longer\n{out}"
    );
    let line = out
        .lines()
        .find_map(|l| l.strip_prefix("kept because a running process holds them: "))
        .unwrap_or_else(|| panic!("nothing held:\n{out}"));
    let n: usize = line.trim_end_matches(" keys").parse().expect("count");
    assert!(n >= keys.len(), "{n} of {} keys held: {out}", keys.len());
    let after = artefacts(&e.store);
    for (p, b) in &before {
        assert!(
            after.get(p) == Some(b),
            "gc removed {}:\n{out}",
            p.display()
        );
    }
    let o = child.wait_with_output().expect("wait");
    let (rout, rerr) = text(&o);
    assert!(
        o.status.success(),
        "the run failed after gc:\n{rout}\n{rerr}"
    );
    assert!(store.exists("simulate", &k(long)));
    // Nothing the run found in the store had to be computed again.
    let ran: BTreeSet<(String, String)> = e
        .log_since(n_log)
        .iter()
        .filter(|x| x.0 == "ran")
        .map(|x| (x.1.clone(), x.2.clone()))
        .collect();
    assert!(
        ran.iter()
            .all(|(stage, key)| stage == "simulate" && key == long),
        "work lost to gc was redone: {ran:?}"
    );
    assert_eq!(e.tables(), want, "tables differ from a clean run");
    e.verify_clean();
}

#[test]
fn a_parquet_file_keeps_its_provenance_readable_after_adoption() {
    // Adoption writes only a manifest; the artefact's bytes are untouched.
    let e = env();
    let cfg = good("tiny.toml");
    let c = cfg.to_str().expect("utf8");
    e.ok(&["run", "--config", c]);
    let store = e.store();
    let avg = primary_key(&store, "averages");
    let p = store.primary_path("averages", &k(&avg));
    let bytes = std::fs::read(&p).expect("read");
    std::fs::remove_file(store.manifest_path("averages", &k(&avg))).expect("rm");
    e.ok(&["run", "--config", c]);
    assert_eq!(std::fs::read(&p).expect("read"), bytes);
    assert!(store.manifest_path("averages", &k(&avg)).is_file());
    assert_eq!(parquet::read_provenance(&p).expect("prov").key, avg);
}

/// A key the test holds as text, for the store's typed API.
fn k(s: &str) -> jamming::store::Key {
    jamming::store::Key::parse(s, "test").expect("a key")
}
