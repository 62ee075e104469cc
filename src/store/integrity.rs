//! What a stored run's bytes must be, checked before they are trusted.
//!
//! Each run `<stage>/<key>` has a **manifest** `<stage>/<key>.manifest.json`
//! listing every file of the run (primary and companion tables) with its
//! size and the blake3 of its bytes as written. It is written after the
//! companions and before the primary, so whenever the primary exists the
//! manifest is known *before* anything is read: a reuse costs one streaming
//! blake3 pass per file (no Parquet decode), and a missing companion is
//! named rather than discovered by a failing read.
//!
//! The bytes hash sits next to the logical content hash of the Parquet
//! footer (which keys use) because it answers another question: "is this
//! file what was written?" — cheaply and for every byte, footer included.
//!
//! Runs written before manifests existed (no manifest, or an unreadable
//! one) are checked logically instead: every table decodes, matches its
//! recorded content hash, and together they give the recorded output hash
//! (which catches a missing companion). A run that passes gets a manifest
//! from its current bytes when the caller allows writing ("adoption"), so
//! old stores keep working and pay the decode once.
//!
//! A mismatch is *damage*: Nix-like strictness, any byte that differs from
//! what was written makes the run untrusted. (Two writers of one key that
//! bypass the key lock could interleave a manifest with the other's bytes;
//! that costs a quarantine and a recomputation of identical content, never
//! a wrong result.)

use std::fs::{self, File};
use std::io;
use std::path::{Path, PathBuf};

/// Version of the manifest layout.
pub const MANIFEST_VERSION: u32 = 1;

/// `<key>.manifest.json`: the files of one run as written.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`MANIFEST_VERSION`].
    pub version: u32,
    /// Every file of the run, primary included, by file name.
    pub files: Vec<FileHash>,
}

/// One file of a run as written.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileHash {
    /// File name inside the stage directory.
    pub name: String,
    /// Size in bytes.
    pub bytes: u64,
    /// blake3 of the bytes (hex).
    pub blake3: String,
}

/// One damaged file of a run and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// The file (which may be missing).
    pub path: PathBuf,
    /// What is wrong, in words.
    pub what: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.what)
    }
}

/// Where a run stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Health {
    /// No primary table: not in the store.
    Missing,
    /// Every file is what was written.
    Good,
    /// At least one file is damaged or missing.
    Damaged(Vec<Damage>),
}

/// blake3 of a file's bytes and its size, streaming (no whole-file buffer).
pub fn hash_file(path: &Path) -> io::Result<(u64, String)> {
    let mut h = blake3::Hasher::new();
    let f = File::open(path)?;
    h.update_reader(f)?;
    let n = h.count();
    Ok((n, h.finalize().to_hex().to_string()))
}

/// blake3 of bytes in memory (for files about to be written).
#[must_use]
pub fn hash_bytes(bytes: &[u8]) -> String {
    blake3::hash(bytes).to_hex().to_string()
}

/// Reads a manifest; `Ok(None)` when there is none, `Err(reason)` when it
/// exists but cannot be used.
pub fn read_manifest(path: &Path) -> Result<Option<Manifest>, String> {
    let text = match fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("cannot read {}: {e}", path.display())),
    };
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| format!("manifest {} does not parse: {e}", path.display()))?;
    if m.version != MANIFEST_VERSION {
        return Err(format!(
            "manifest {} has version {}, this program reads {MANIFEST_VERSION}",
            path.display(),
            m.version
        ));
    }
    Ok(Some(m))
}

/// The manifest's text.
#[must_use]
pub fn manifest_text(m: &Manifest) -> String {
    let mut s = serde_json::to_string_pretty(m).unwrap_or_default();
    s.push('\n');
    s
}

/// Checks every file a manifest lists against `dir`: present, same size,
/// same blake3. Size first, so a truncated file is named as such without
/// hashing it.
#[must_use]
pub fn check_against(dir: &Path, m: &Manifest) -> Vec<Damage> {
    let mut out = Vec::new();
    for f in &m.files {
        let path = dir.join(&f.name);
        let bad = |what: String| Damage {
            path: path.clone(),
            what,
        };
        let len = match fs::metadata(&path) {
            Ok(md) => md.len(),
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                out.push(bad(
                    "missing: the run's manifest lists it as one of its files".into(),
                ));
                continue;
            }
            Err(e) => {
                out.push(bad(format!("cannot stat: {e}")));
                continue;
            }
        };
        if len != f.bytes {
            out.push(bad(format!(
                "{len} bytes, but {} were written (truncated or overwritten)",
                f.bytes
            )));
            continue;
        }
        match hash_file(&path) {
            Ok((_, h)) if h == f.blake3 => {}
            Ok((_, h)) => out.push(bad(format!(
                "its bytes differ from those written (blake3 {}…, recorded {}…)",
                &h[..12],
                &f.blake3[..f.blake3.len().min(12)]
            ))),
            Err(e) => out.push(bad(format!("cannot read: {e}"))),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_names_missing_truncated_and_flipped_files() {
        let dir = tempfile::tempdir().expect("tmp");
        let mut m = Manifest {
            version: MANIFEST_VERSION,
            files: vec![],
        };
        for (name, body) in [("a", b"alpha".as_slice()), ("b", b"beta"), ("c", b"gamma")] {
            fs::write(dir.path().join(name), body).expect("write");
            m.files.push(FileHash {
                name: name.into(),
                bytes: body.len() as u64,
                blake3: hash_bytes(body),
            });
        }
        assert!(check_against(dir.path(), &m).is_empty());
        assert_eq!(
            hash_file(&dir.path().join("a")).expect("hash"),
            (5, hash_bytes(b"alpha"))
        );
        fs::write(dir.path().join("a"), b"alphX").expect("flip");
        fs::write(dir.path().join("b"), b"bet").expect("truncate");
        fs::remove_file(dir.path().join("c")).expect("rm");
        let d = check_against(dir.path(), &m);
        let what: Vec<&str> = d.iter().map(|d| d.what.as_str()).collect();
        assert_eq!(d.len(), 3, "{what:?}");
        assert!(what[0].contains("bytes differ"), "{}", what[0]);
        assert!(
            what[1].contains("3 bytes, but 4 were written"),
            "{}",
            what[1]
        );
        assert!(what[2].starts_with("missing"), "{}", what[2]);
        assert!(d[2].path.ends_with("c"));
    }

    #[test]
    fn manifest_round_trips_and_bad_ones_are_reasons() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("k.manifest.json");
        assert_eq!(read_manifest(&p), Ok(None));
        let m = Manifest {
            version: MANIFEST_VERSION,
            files: vec![FileHash {
                name: "k.parquet".into(),
                bytes: 3,
                blake3: hash_bytes(b"abc"),
            }],
        };
        fs::write(&p, manifest_text(&m)).expect("write");
        assert_eq!(read_manifest(&p), Ok(Some(m)));
        fs::write(&p, "{\"version\": 1, \"files\": [").expect("write");
        assert!(
            read_manifest(&p)
                .expect_err("cut")
                .contains("does not parse")
        );
        fs::write(&p, "{\"version\": 9, \"files\": []}").expect("write");
        assert!(read_manifest(&p).expect_err("future").contains("version 9"));
    }
}
