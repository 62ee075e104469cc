//! Records a hash of the source tree as `JAMMING_SOURCE_HASH`, so every
//! artefact names the code that made it and `jamming status` can report
//! outputs made by other code (stale by code) without rerunning them.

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
    // FNV-1a (64-bit): no build dependency needed; this is an identity tag,
    // not a security boundary.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in &all {
        let bytes = fs::read(p).unwrap_or_default();
        for b in p
            .to_string_lossy()
            .as_bytes()
            .iter()
            .chain(&[0u8])
            .chain(bytes.iter())
        {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    println!("cargo:rustc-env=JAMMING_SOURCE_HASH={h:016x}");
}
