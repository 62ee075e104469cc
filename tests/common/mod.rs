//! The CLI test harness the integration tests share: the binary, the
//! shipped test configs, and a scratch directory with its own store and
//! reports. Each test file adds the `impl Env` methods it needs.

// Each test binary uses a part of the harness.
#![allow(dead_code)]

use std::path::PathBuf;

pub const BIN: &str = env!("CARGO_BIN_EXE_jamming");

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A config of `tests/config/good`.
pub fn good(name: &str) -> PathBuf {
    root().join("tests/config/good").join(name)
}

/// A scratch directory (removed on drop) with `data/` and `reports/` in it.
pub struct Env {
    _dir: tempfile::TempDir,
    pub store: PathBuf,
    pub reports: PathBuf,
    pub dir: PathBuf,
}

pub fn env() -> Env {
    let dir = tempfile::tempdir().expect("tempdir");
    Env {
        store: dir.path().join("data"),
        reports: dir.path().join("reports"),
        dir: dir.path().to_path_buf(),
        _dir: dir,
    }
}

/// Waits until `child` has rewritten the checkpoint `locate` finds `rewrites`
/// times after it first appeared (each write replaces the file by a rename,
/// so a new write shows as new bytes), polling every 2 ms. Progress, not the
/// clock, decides when a test kills a run: a host of any speed is killed at
/// the same point of its work. The 120 s bound is a hang guard only (a
/// checkpoint is due every few tens of ms of wall time on any host).
/// Panics if the child exits first: the run is too short for the test.
pub fn wait_for_checkpoint_rewrites(
    child: &mut std::process::Child,
    locate: impl Fn() -> Option<PathBuf>,
    rewrites: usize,
) {
    let t0 = std::time::Instant::now();
    let mut last: Option<Vec<u8>> = None;
    let mut seen = 0;
    loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            panic!(
                "the run ended ({status}) after {seen} of {rewrites} checkpoint rewrites: make it longer"
            );
        }
        if let Some(path) = locate()
            && let Ok(bytes) = std::fs::read(path)
            && last.as_ref() != Some(&bytes)
        {
            if last.is_some() {
                seen += 1;
            }
            last = Some(bytes);
            if seen >= rewrites {
                return;
            }
        }
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(120),
            "no checkpoint progress in 120 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}
