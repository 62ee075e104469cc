//! Several campaigns in one checkout, through the built binary: each
//! preset's report has its own folder (the default preset's is `reports/`),
//! a report written over another campaign's folder leaves none of that
//! campaign's generated files (and every file a person put there), and
//! `jamming report` / `jamming run` refuse, before any work, what cannot
//! give a report.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

mod common;
use common::{BIN, Env, env, good};

/// Two presets over the tiny campaign: `laptop` (the default one) and `b`.
const TWO: &str = "[fits]\nphi_min = 0.82\nphi_max = 0.85\ngdot_max = [1e-3]\n\
[campaign]\nsample_every = 2e-3\n\
[campaign.strain]\nreference_gdot = 1e-3\nfar = 0.3\nnear = 0.3\nexponent = 0.0\nmin = 0.1\nmax = 1.0\n\
[[preset.laptop.campaign.group]]\nn = [16]\nphi = [0.82, 0.84]\ngdot = [1e-3, 3e-4]\n\
[[preset.b.campaign.group]]\nn = [16]\nphi = [0.83, 0.85]\ngdot = [1e-3, 3e-4]\n";

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).to_string(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

impl Env {
    /// `jamming --store <store> ARGS` in the scratch directory, without
    /// `--reports` unless ARGS give it: the default folders are under test.
    fn bare(&self, args: &[&str]) -> Output {
        Command::new(BIN)
            .arg("--store")
            .arg(&self.store)
            .args(args)
            .current_dir(&self.dir)
            .stdin(Stdio::null())
            .output()
            .expect("run jamming")
    }

    fn ok(&self, args: &[&str]) -> String {
        let o = self.bare(args);
        let (out, err) = text(&o);
        assert!(
            o.status.success(),
            "jamming {args:?} failed ({:?}):\n{out}\n{err}",
            o.status.code()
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

/// Every file under `dir` (relative path → bytes), skipping `skip`.
fn files(dir: &Path, skip: Option<&Path>) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        if skip.is_some_and(|s| d == s) {
            continue;
        }
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                todo.push(p);
            } else {
                let rel = p.strip_prefix(dir).expect("under dir").to_path_buf();
                out.insert(rel, std::fs::read(&p).expect("read"));
            }
        }
    }
    out
}

#[test]
fn each_preset_reports_into_its_own_folder() {
    let e = env();
    let c = e.write("p.toml", TWO);
    let out = e.ok(&["run", "--config", s(&c)]);
    let root = e.dir.join("reports");
    assert!(
        out.contains(&format!("files in {}", Path::new("reports").display())),
        "{out}"
    );
    assert!(root.join("index.html").is_file(), "{out}");
    let laptop = files(&root, None);
    let out = e.ok(&["run", "--config", s(&c), "--preset", "b"]);
    let b = root.join("b");
    assert!(out.contains("files in reports/b"), "{out}");
    assert!(b.join("index.html").is_file() && b.join("tables/averages.csv").is_file());
    assert_eq!(
        files(&root, Some(&b)),
        laptop,
        "the default preset's report changed"
    );
    // Named explicitly, the default preset still writes `reports/`.
    let out = e.ok(&["report", "--config", s(&c), "--preset", "laptop"]);
    assert!(out.contains("files in reports\n"), "{out}");
    // `--reports DIR` wins.
    let out = e.ok(&[
        "report",
        "--config",
        s(&c),
        "--preset",
        "b",
        "--reports",
        "elsewhere",
    ]);
    assert!(out.contains("files in elsewhere"), "{out}");
    assert!(e.dir.join("elsewhere/index.html").is_file());
}

#[test]
fn a_report_over_another_campaigns_folder_removes_only_its_generated_files() {
    let e = env();
    let r = e.dir.join("shared");
    let tiny = good("tiny.toml");
    let import = good("source_only.toml");
    e.ok(&["run", "--config", s(&tiny), "--reports", s(&r)]);
    // The simulated campaign has a forecast budget; an imported one has none.
    for f in [
        "tables/forecast_budget.csv",
        "tables/forecast_budget.md",
        "figures/forecast-budget.svg",
    ] {
        assert!(r.join(f).is_file(), "{f}");
    }
    // A person's files, and a generated one edited by hand.
    std::fs::write(r.join("notes.txt"), "mine").expect("write");
    std::fs::write(r.join("tables/mine.csv"), "a,b\n").expect("write");
    std::fs::write(r.join("tables/forecast_budget.md"), "edited").expect("write");
    e.ok(&["run", "--config", s(&import), "--reports", s(&r)]);
    let after = files(&r, None);
    for gone in [
        "tables/forecast_budget.csv",
        "figures/forecast-budget.svg",
        "figures/forecast-budget.png",
    ] {
        assert!(
            !after.contains_key(Path::new(gone)),
            "{gone} of the other campaign is left"
        );
    }
    for kept in ["notes.txt", "tables/mine.csv", "tables/forecast_budget.md"] {
        assert!(after.contains_key(Path::new(kept)), "{kept} was removed");
    }
    assert_eq!(after[Path::new("tables/forecast_budget.md")], b"edited");
    // The tables are the import's: 8 points and a header.
    let avg = String::from_utf8_lossy(&after[Path::new("tables/averages.csv")]).to_string();
    assert_eq!(avg.lines().count(), 9, "{avg}");
}

#[test]
fn report_without_data_or_store_exits_2_and_writes_nothing() {
    let e = env();
    let tiny = good("tiny.toml");
    let r = e.dir.join("rep");
    // No store at all.
    let o = e.bare(&["report", "--config", s(&tiny), "--reports", s(&r)]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{out}{err}");
    assert!(
        err.contains("does not exist") && err.contains("nothing to report"),
        "{err}"
    );
    assert!(!r.exists(), "a report was written");
    // A store that holds another campaign's runs, none of this one's.
    let other = e.write(
        "other.toml",
        "[campaign]\n[campaign.strain]\nmin = 0.1\nmax = 0.2\n[[campaign.group]]\nn = [16]\nphi = [0.83]\ngdot = [1e-3]\n\
         [fits]\nphi_min = 0.82\nphi_max = 0.84\ngdot_max = [1e-3]\n",
    );
    e.ok(&[
        "run",
        "--config",
        s(&other),
        "--reports",
        s(&e.dir.join("o")),
    ]);
    let o = e.bare(&["report", "--config", s(&tiny), "--reports", s(&r)]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{out}{err}");
    assert!(
        err.contains("holds no output of") && err.contains("tiny.toml"),
        "{err}"
    );
    assert!(!r.exists(), "a report was written");
}

#[test]
fn an_unwritable_reports_folder_is_refused_before_any_simulation() {
    let e = env();
    let tiny = good("tiny.toml");
    // A regular file where the folder should be: no user, root included,
    // can create a directory under it.
    let blocker = e.write("blocker", "x");
    let r = blocker.join("reports");
    let o = e.bare(&["run", "--config", s(&tiny), "--reports", s(&r)]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{out}{err}");
    assert!(err.contains(s(&r)), "the message names the folder: {err}");
    let simulated = std::fs::read_dir(e.store.join("simulate"))
        .map(|d| d.count())
        .unwrap_or(0);
    assert_eq!(simulated, 0, "simulations ran before the check: {out}");
}

#[test]
fn absurd_thread_counts_are_capped_or_refused() {
    let e = env();
    let out = e.dir.join("s.parquet");
    let sim = |threads: &str, extra: &[&str]| {
        let mut args = vec![
            "--threads",
            threads,
            "sim",
            "--n",
            "16",
            "--phi",
            "0.84",
            "--gdot",
            "1e-3",
            "--steps",
            "50",
            "--quiet",
            "--out",
        ];
        args.push(s(&out));
        args.extend(extra);
        e.bare(&args)
    };
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    // Far more than any host here has: capped at the cores, with a warning.
    let many = (1000 * cores).to_string();
    let o = sim(&many, &[]);
    let (o_out, err) = text(&o);
    assert!(o.status.success(), "{o_out}{err}");
    assert!(
        err.contains(&format!(
            "--threads {many} is more than the {cores} cores here: using {cores}"
        )),
        "{err}"
    );
    let prov = jamming::store::parquet::read_provenance(&out).expect("provenance");
    assert_eq!(prov.threads, cores, "{prov:?}");
    // Asked for explicitly: as given, no warning about the threads (the
    // helper's --store is one `sim` says it ignores).
    let o = sim("3", &["--oversubscribe"]);
    let (_, err) = text(&o);
    assert!(o.status.success() && !err.contains("--threads"), "{err}");
    assert!(
        err.contains("warning: --store has no effect on `jamming sim` (ignored)"),
        "{err}"
    );
    // None: refused, exit 2.
    let o = sim("0", &[]);
    let (o_out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{o_out}{err}");
    assert!(err.contains("--threads 0: must be at least 1"), "{err}");
}

#[test]
fn user_errors_exit_2_with_one_clear_message() {
    let e = env();
    let blocker = e.write("blocker", "x");
    // (arguments, expected text); every case exits 2 and says it once.
    let cases: Vec<(Vec<String>, String)> = vec![
        (
            vec!["store".into(), "ls".into()],
            format!("no store at {}", e.store.display()),
        ),
        (
            vec!["init".into(), s(&blocker).into()],
            "is a file, not a directory".into(),
        ),
        (
            vec!["run".into()],
            "pipeline.toml: no such file; give --config FILE, or start a campaign with `jamming init DIR`".into(),
        ),
        (
            vec!["run".into(), "--config".into(), s(&good("tiny.toml")).into(), "--reports".into(), format!("{}/r", blocker.display())],
            "Not a directory (os error 20)".into(),
        ),
    ];
    for (args, want) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = e.bare(&args);
        let (out, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {out}{err}");
        assert_eq!(
            err.matches(&want).count(),
            1,
            "{args:?}: `{want}` once in: {err}"
        );
    }
    // An existing store without the key asked for.
    e.ok(&[
        "run",
        "--config",
        s(&good("tiny.toml")),
        "--reports",
        s(&e.dir.join("r")),
        "--quiet",
    ]);
    let o = e.bare(&["store", "show", "zzz"]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{out}{err}");
    assert!(err.contains("no artefact with key zzz"), "{err}");
}

#[test]
fn the_plan_names_the_campaign_and_prices_small_runs() {
    let e = env();
    let tiny = good("tiny.toml");
    let out = e.ok(&["run", "--config", s(&tiny), "--dry-run", "--explain"]);
    assert!(out.contains("(no presets: the base campaign)"), "{out}");
    assert!(!out.contains("preset ``"), "{out}");
    // A tiny campaign costs far less than 0.001 core-hours, and says how
    // much (not 0.000).
    let line = out
        .lines()
        .find(|l| l.starts_with("to simulate:"))
        .expect("cost line");
    assert!(
        !line.contains("≈ 0.000 core-hours") && line.contains("e-"),
        "{line}"
    );
    e.ok(&[
        "run",
        "--config",
        s(&tiny),
        "--reports",
        s(&e.dir.join("r")),
        "--quiet",
    ]);
    let out = e.ok(&["run", "--config", s(&tiny), "--dry-run", "--explain"]);
    assert!(out.contains("reused; nothing else to run"), "{out}");
    assert!(!out.contains("the others:"), "{out}");
}

#[test]
fn a_piped_run_prints_progress_lines_and_ctrl_c_says_what_it_did() {
    let e = env();
    let tiny = good("tiny.toml");
    let r = e.dir.join("r");
    // stderr is a pipe here: one line per update with `--progress-every 0`.
    let o = e.bare(&[
        "run",
        "--config",
        s(&tiny),
        "--reports",
        s(&r),
        "--progress-every",
        "0",
    ]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}{err}");
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("progress: "))
        .collect();
    assert!(lines.len() >= 6, "{err}");
    assert!(
        lines
            .iter()
            .all(|l| l.contains("particle-steps") && l.contains("ETA")),
        "{err}"
    );
    let last = lines.last().expect("a line");
    assert!(
        last.contains("(100.0 %), 6 of 6 simulations done")
            && last.ends_with("ETA 0:00:00 (all done)"),
        "{last}"
    );
    // Ctrl-C during a long simulation: it checkpoints, the run says so and
    // exits 130; the next run says it resumes.
    let long = good("one_long_run.toml");
    let mut child = Command::new(BIN)
        .arg("--store")
        .arg(&e.store)
        .args(["run", "--config", s(&long), "--reports", s(&r)])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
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
    common::wait_for_checkpoint_rewrites(&mut child, find_ck, 2);
    let pid = libc::pid_t::try_from(child.id()).expect("pid");
    // SAFETY: kill(2) on the child this test spawned and has not reaped.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGINT) }, 0);
    let o = child.wait_with_output().expect("wait");
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(130), "{out}{err}");
    assert!(
        err.contains("interrupted: this run computed and stored 0 stage runs (0 simulations)"),
        "{err}"
    );
    assert!(find_ck().is_some(), "no checkpoint left to resume from");
    let o = e.bare(&["run", "--config", s(&long), "--reports", s(&r)]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}{err}");
    assert!(
        err.contains("resumed N=64 phi=0.84 gdot=1e-4 seed=1 from its checkpoint at step"),
        "{err}"
    );
}

#[test]
fn version_names_the_source_and_store_ls_filters_by_state_point() {
    let e = env();
    let o = e.bare(&["--version"]);
    let (out, _) = text(&o);
    let id = jamming::store::ProgramId::current();
    assert_eq!(
        out.trim(),
        format!("jamming {} (source {})", id.version, id.source_hash)
    );
    e.ok(&[
        "run",
        "--config",
        s(&good("tiny.toml")),
        "--reports",
        s(&e.dir.join("r")),
        "--quiet",
    ]);
    // Distinct (stage, key) of a listing (a simulate run has two files),
    // below its header line.
    let runs = |out: &str| -> std::collections::BTreeSet<(String, String)> {
        let mut lines = out.lines();
        let head = lines.next().unwrap_or("");
        assert!(
            head.split_whitespace().eq([
                "stage", "key", "phi", "gdot", "N", "strain", "bytes", "file"
            ]),
            "header: {head}"
        );
        lines
            .map(|l| {
                let mut w = l.split_whitespace();
                (
                    w.next().unwrap_or("").to_string(),
                    w.next().unwrap_or("").to_string(),
                )
            })
            .collect()
    };
    let all = e.ok(&["store", "ls", "--stage", "simulate"]);
    assert_eq!(runs(&all).len(), 6, "{all}");
    // tiny: φ 0.82 and 0.84 × γ̇ 1e-3, 3e-4, 1e-4 at N = 16.
    let one = e.ok(&["store", "ls", "--phi", "0.84", "--gdot", "3e-4"]);
    let stages: Vec<String> = runs(&one).into_iter().map(|(st, _)| st).collect();
    assert_eq!(stages, ["simulate", "trim"], "{one}");
    assert!(
        one.lines()
            .skip(1)
            .all(|l| l.contains("0.84") && l.contains("3e-4")),
        "{one}"
    );
    let phi = e.ok(&["store", "ls", "--phi", "0.82", "--stage", "simulate"]);
    assert_eq!(runs(&phi).len(), 3, "{phi}");
    // A neighbouring φ is not the same state point.
    assert_eq!(e.ok(&["store", "ls", "--phi", "0.8201"]), "");
    assert_eq!(e.ok(&["store", "ls", "--n", "32"]), "");

    // `store export KEY --csv`: one run's time series, as the Parquet
    // file holds it (strain 0.3 at γ̇ = 3e-4, φ = 0.84, sampled every 2e-3
    // of strain: ~150 rows), by a key prefix; its companion by name.
    let (_, key) = runs(&one)
        .into_iter()
        .find(|(st, _)| st == "simulate")
        .expect("a simulate run");
    let series = e.ok(&["store", "export", &key[..12], "--csv"]);
    let head: Vec<&str> = series.lines().next().expect("header").split(',').collect();
    assert!(head.starts_with(&["step", "strain"]), "{head:?}");
    let rows: Vec<Vec<f64>> = series
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    assert!(rows.len() > 50 && rows.iter().all(|r| r.len() == head.len()));
    // Strain increases along the series.
    assert!(rows.windows(2).all(|w| w[1][1] > w[0][1]), "{series}");
    let conf = e.ok(&["store", "export", &key, "--csv", "--table", "configuration"]);
    assert!(conf.starts_with("x,y,vx,vy,d\n"), "{conf}");
    // N = 16 particles, one line each.
    assert_eq!(conf.lines().count(), 1 + 16);
    let out = e.dir.join("series.csv");
    e.ok(&["store", "export", &key, "--csv", "--out", s(&out)]);
    assert_eq!(std::fs::read_to_string(&out).expect("written"), series);
    // Bad input exits 2 and names what exists.
    let o = e.bare(&["store", "export", &key, "--csv", "--table", "nope"]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--table nope: run ") && err.contains("(it has: configuration, (primary))"),
        "{err}"
    );
    let o = e.bare(&["store", "export", "zzzz", "--csv"]);
    assert_eq!(o.status.code(), Some(2));
}

/// `jamming diff`: two config files over one store. Only the setting that
/// differs is listed; a campaign not yet run says so instead of a Table I;
/// once both ran (the second reusing every simulation), Table I's rows are
/// compared parameter by parameter.
#[test]
fn diff_lists_what_differs_and_compares_table_one() {
    let e = env();
    let a = good("tiny.toml");
    let text = std::fs::read_to_string(&a).expect("tiny");
    let b = e.write(
        "tiny-b.toml",
        &format!("{text}\n[hardcore]\nmax_rel_err = 0.5\n"),
    );
    let r = e.dir.join("r");
    e.ok(&["run", "--config", s(&a), "--reports", s(&r), "--quiet"]);
    let diff = || {
        e.ok(&[
            "diff",
            "default",
            "default",
            "--config",
            s(&a),
            "--config-b",
            s(&b),
        ])
    };
    let out = diff();
    assert!(out.contains("## Table I: not computed for B"), "{out}");
    let settings: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("## settings"))
        .skip(3)
        .take_while(|l| !l.is_empty())
        .collect();
    assert!(
        settings.len() == 1 && settings[0].starts_with("hardcore.max_rel_err "),
        "{out}"
    );
    e.ok(&[
        "run",
        "--config",
        s(&b),
        "--reports",
        s(&e.dir.join("rb")),
        "--quiet",
    ]);
    let out = diff();
    assert!(out.contains("## Table I (value ± total error"), "{out}");
    assert!(out.contains("## audit"), "{out}");
    // A preset the file lacks is bad input.
    let o = e.bare(&["diff", "nope", "default", "--config", s(&a)]);
    assert_eq!(o.status.code(), Some(2));
}
