//! `jamming sim` end to end: kill-and-resume gives bit-identical outputs,
//! and bad input exits with code 2 and a message naming the field.

use std::path::Path;
use std::process::{Command, Stdio};
mod common;

fn jamming() -> Command {
    Command::new(env!("CARGO_BIN_EXE_jamming"))
}

const RUN: [&str; 14] = [
    "sim",
    "--n",
    "256",
    "--phi",
    "0.84",
    "--gdot",
    "1e-3",
    // ~1 s on a fast host, ~7 s on a slow one: killed after three
    // checkpoints (every 20 ms), at least ~15x before its end.
    "--steps",
    "300000",
    "--sample-every",
    "1e-3",
    "--quiet",
    "--threads",
    "1",
];

fn run_to_end(dir: &Path, tag: &str, extra: &[&str]) -> std::process::Output {
    let out = jamming()
        .args(RUN)
        .args([
            "--out",
            dir.join(format!("{tag}.parquet")).to_str().expect("utf8"),
        ])
        .args([
            "--final",
            dir.join(format!("{tag}.csv")).to_str().expect("utf8"),
        ])
        .args(extra)
        .output()
        .expect("spawn jamming");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn killed_run_resumes_bit_identically() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    run_to_end(d, "ref", &[]);

    let ck = d.join("run.ckpt");
    let ck_s = ck.to_str().expect("utf8");
    let out_s = d.join("b.parquet");
    let mut child = jamming()
        .args(RUN)
        .args([
            "--out",
            out_s.to_str().expect("utf8"),
            "--final",
            d.join("b.csv").to_str().expect("utf8"),
        ])
        .args(["--checkpoint", ck_s, "--checkpoint-every", "0.02"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let find = || ck.exists().then(|| ck.clone());
    common::wait_for_checkpoint_rewrites(&mut child, find, 2);
    child.kill().expect("SIGKILL");
    child.wait().expect("reap");
    assert!(
        !out_s.exists(),
        "the run finished before it was killed; make it longer"
    );
    assert!(ck.exists());

    let resumed = run_to_end(
        d,
        "b",
        &["--checkpoint", ck_s, "--checkpoint-every", "0.02"],
    );
    let msg = String::from_utf8_lossy(&resumed.stderr);
    assert!(msg.contains("resumed at step"), "did not resume: {msg}");
    assert!(!ck.exists(), "checkpoint removed at the end");

    let a = std::fs::read(d.join("ref.csv")).expect("ref final");
    let b = std::fs::read(d.join("b.csv")).expect("resumed final");
    assert!(a == b, "final configurations differ");
    let (ta, _) = jamming::store::parquet::read(&d.join("ref.parquet")).expect("ref ts");
    let (tb, _) = jamming::store::parquet::read(&d.join("b.parquet")).expect("resumed ts");
    // One sample per 1e-3 of strain over strain 30.
    assert_eq!(ta.n_rows(), 30000);
    assert_eq!(ta.content_hash(), tb.content_hash(), "time series differ");
    // Same printed averages too.
    let ref_out = run_to_end(d, "c", &[]);
    let tail = |o: &[u8]| {
        String::from_utf8_lossy(o)
            .lines()
            .skip(1)
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(tail(&ref_out.stdout), tail(&resumed.stdout));
}

#[test]
fn chained_run_from_final_configuration() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    run_to_end(d, "a", &[]);
    let init = d.join("a.csv");
    let out = jamming()
        .args([
            "sim",
            "--gdot",
            "1e-4",
            "--steps",
            "100",
            "--quiet",
            "--init",
            init.to_str().expect("utf8"),
        ])
        .args(["--final", d.join("next.csv").to_str().expect("utf8")])
        .output()
        .expect("spawn");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let c = jamming::store::configuration::read(&d.join("next.csv")).expect("read");
    assert_eq!(c.len(), 256);
    // Strain 300000 steps · 1e-3 · 0.1 = 30, then 100 · 1e-4 · 0.1 = 1e-3 more.
    assert!((c.strain - 30.001).abs() < 1e-9, "{}", c.strain);
}

fn expect_bad(args: &[&str], needle: &str) {
    let out = jamming().args(args).output().expect("spawn");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: `{err}` lacks `{needle}`");
}

#[test]
fn bad_input_exits_2_naming_the_field() {
    let base = ["sim", "--gdot", "1e-3", "--steps", "10", "--quiet"];
    let with = |extra: &[&'static str]| -> Vec<&'static str> {
        base.iter().chain(extra).copied().collect()
    };
    expect_bad(&with(&["--n", "3", "--phi", "0.8"]), "n = 3");
    expect_bad(&with(&["--n", "64", "--phi", "1.2"]), "phi");
    expect_bad(&with(&["--n", "64", "--phi", "0.8", "--dt", "0"]), "dt");
    expect_bad(&with(&["--n", "4", "--phi", "0.8"]), "box side");
    expect_bad(
        &[
            "sim", "--gdot", "-1e-3", "--steps", "10", "--n", "64", "--phi", "0.8",
        ],
        "gdot",
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let f = dir.path().join("bad.csv");
    std::fs::write(
        &f,
        "# L=20 strain=0\nx,y,vx,vy,d\n1,2,0,0,1\n3,4,0,oops,1\n",
    )
    .expect("write");
    let fs = f.to_str().expect("utf8").to_string();
    let fs: &'static str = Box::leak(fs.into_boxed_str());
    expect_bad(&with(&["--init", fs]), "line 4, vy");
    std::fs::write(&f, "# L=20 strain=0\nx,y,vx,vy,d\n1,2,0,0,1\n3,4,0,0,1\n").expect("write");
    expect_bad(&with(&["--init", fs, "--n", "4"]), "--n 4");
    expect_bad(
        &with(&["--init", "/nonexistent/x.csv"]),
        "/nonexistent/x.csv",
    );
}

/// `jamming sim` with 1, 2, 3, 8, 16 and 64 threads (oversubscribed here:
/// this checks the bits, not the speed) writes the same time series (same
/// content hash; the file's provenance holds the wall time and thread
/// count) and byte-identical final configurations. N = 2048 has 11 blocks, a sample every 10
/// steps and 3000 steps mix the thread team, sampled steps and rebuilds.
#[test]
fn outputs_are_identical_for_any_thread_count() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let run = |threads: &str| {
        let (out, fin) = (
            d.join(format!("t{threads}.parquet")),
            d.join(format!("t{threads}.csv")),
        );
        let o = jamming()
            .args([
                "sim",
                "--n",
                "2048",
                "--phi",
                "0.84",
                "--gdot",
                "1e-3",
                "--steps",
                "3000",
                "--sample-every",
                "1e-3",
                "--quiet",
                "--threads",
                threads,
                "--oversubscribe",
            ])
            .args(["--out", out.to_str().expect("utf8")])
            .args(["--final", fin.to_str().expect("utf8")])
            .output()
            .expect("spawn jamming");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (t, _) = jamming::store::parquet::read(&out).expect("series");
        assert_eq!(t.n_rows(), 300);
        (t.content_hash(), std::fs::read(&fin).expect("final"))
    };
    let one = run("1");
    assert!(!one.1.is_empty());
    for t in ["2", "3", "8", "16", "64"] {
        let other = run(t);
        assert!(other.0 == one.0, "time series with {t} threads differs");
        assert!(
            other.1 == one.1,
            "final configuration with {t} threads differs"
        );
    }
}
