//! Records the source the binary was built from, so every artefact names the
//! code that made it and `jamming status` can report outputs made by other
//! code (stale by code) without rerunning them:
//! - `JAMMING_SOURCE_HASH`: the whole tree (the program's identity);
//! - `JAMMING_SOURCE_FILES`: `path=hash;…` per source file, from which
//!   `pipeline::source` combines each stage's own hash over the code areas
//!   it depends on, so an edit to one stage does not mark every output stale;
//! - `JAMMING_STAGE_USES`: `file=used,…;…` per stage file, the sibling stage
//!   files its non-test code names (`super::fits_plain`, `stages::hardcore`),
//!   so that a stage's areas follow what it uses instead of a hand-kept list.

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

// The parser is shared with `pipeline::source`'s tests.
#[path = "src/pipeline/source/uses.rs"]
mod uses;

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
    let stages = Path::new("src/pipeline/stages");
    let mut stems: Vec<String> = all
        .iter()
        .filter(|p| p.parent() == Some(stages))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .filter(|s| s != "mod")
        .collect();
    stems.sort();
    let uses: Vec<String> = stems
        .iter()
        .map(|stem| {
            let text = fs::read_to_string(stages.join(format!("{stem}.rs"))).unwrap_or_default();
            let code = text.split("#[cfg(test)]").next().unwrap_or_default();
            format!("{stem}={}", uses::stage_uses(code, &stems, stem).join(","))
        })
        .collect();
    println!("cargo:rustc-env=JAMMING_STAGE_USES={}", uses.join(";"));
    let tree = tree.finalize().to_hex();
    println!("cargo:rustc-env=JAMMING_SOURCE_HASH={}", &tree[..16]);
    println!(
        "cargo:rustc-env=JAMMING_SOURCE_FILES={}",
        per_file.join(";")
    );
}
