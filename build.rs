//! Records the source the binary was built from, so every artefact names the
//! code that made it and `jamming status` can report outputs made by other
//! code (stale by code) without rerunning them:
//! - `JAMMING_SOURCE_HASH`: the whole tree (the program's identity);
//! - `JAMMING_SOURCE_FILES`: `path=hash;…` per source file, from which
//!   `pipeline::source` combines each stage's own hash over the code areas
//!   it depends on, so an edit to one stage does not mark every output stale.

use std::fs;
use std::path::{Path, PathBuf};

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = fs::read_dir(dir) else { return };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn main() {
    let mut all = Vec::new();
    for d in ["src", "crates/sim/src", "crates/analysis/src"] {
        println!("cargo:rerun-if-changed={d}");
        files(Path::new(d), &mut all);
    }
    all.sort();
    let mut tree = blake3::Hasher::new();
    let mut per_file = Vec::with_capacity(all.len());
    for p in &all {
        let bytes = fs::read(p).unwrap_or_default();
        let path = p.to_string_lossy().replace('\\', "/");
        let h = blake3::hash(&bytes).to_hex();
        tree.update(path.as_bytes());
        tree.update(&[0]);
        tree.update(h.as_bytes());
        tree.update(&[0]);
        per_file.push(format!("{path}={}", &h[..16]));
    }
    let tree = tree.finalize().to_hex();
    println!("cargo:rustc-env=JAMMING_SOURCE_HASH={}", &tree[..16]);
    println!(
        "cargo:rustc-env=JAMMING_SOURCE_FILES={}",
        per_file.join(";")
    );
}
