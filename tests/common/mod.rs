//! The CLI test harness the integration tests share: the binary, the
//! shipped test configs, and a scratch directory with its own store and
//! reports. Each test file adds the `impl Env` methods it needs.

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
