//! The invariants of ARCHITECTURE.md that a scan of the source can check:
//! which modules may touch the filesystem themselves. Everything else goes
//! through `store` (reads with the path in the error, writes through
//! `store::atomic::write_atomic`), so a kill never leaves half a file and
//! every I/O error names its path.

use std::path::{Path, PathBuf};

/// Files (or folders, ending in `/`) whose non-test code may call the
/// filesystem directly, each with why.
const MAY_OPEN_FILES: [(&str, &str); 8] = [
    (
        "src/store/",
        "the store: every artefact, lock, log and record",
    ),
    (
        "src/report/mod.rs",
        "reads its own stamp of what it wrote and removes the stale files it lists; writes through store::atomic",
    ),
    (
        "src/pipeline/executor/slurm/records.rs",
        "the submission records beside the store",
    ),
    (
        "src/pipeline/executor/slurm/submit.rs",
        "creates the directory Slurm writes its logs to",
    ),
    (
        "src/cli/bench.rs",
        "reads and resets /proc/self for the measured memory",
    ),
    ("src/cli/init.rs", "creates the directory of `jamming init`"),
    (
        "src/cli/sim.rs",
        "removes the output it is told to overwrite",
    ),
    (
        "src/cli/validate.rs",
        "the validation tier's work and output directories",
    ),
];

/// Names that reach the filesystem without going through `store`.
const FS_NAMES: [&str; 5] = ["std::fs", "fs::", "File::", "OpenOptions", "read_dir("];

/// The code of `text` that a scan judges: up to the first `#[cfg(test)]`
/// (tests may make scratch files), without `//` comments.
fn code_of(text: &str) -> String {
    let code = text.split("#[cfg(test)]").next().unwrap_or_default();
    code.lines()
        .map(|l| l.split("//").next().unwrap_or_default())
        .collect::<Vec<_>>()
        .join("\n")
}

/// True when `name` occurs in `code` not as the tail of a longer name
/// (`TauFile::` is no `File::`).
fn contains_name(code: &str, name: &str) -> bool {
    code.match_indices(name).any(|(i, _)| {
        code[..i]
            .chars()
            .next_back()
            .is_none_or(|c| !(c.is_alphanumeric() || c == '_'))
    })
}

/// The filesystem names `text` uses (a `use std::{…, fs, …}` included).
fn fs_uses(text: &str) -> Vec<String> {
    let code = code_of(text);
    let mut found: Vec<String> = FS_NAMES
        .iter()
        .filter(|n| contains_name(&code, n))
        .map(|n| (*n).to_string())
        .collect();
    for l in code.lines() {
        let l = l.trim();
        if l.starts_with("use std::{") && l.split(|c: char| !c.is_alphanumeric()).any(|w| w == "fs")
        {
            found.push("use std::{fs}".into());
        }
    }
    found
}

fn allowed(rel: &str) -> bool {
    MAY_OPEN_FILES.iter().any(|(p, _)| {
        if p.ends_with('/') {
            rel.starts_with(p)
        } else {
            rel == *p
        }
    })
}

/// Every `(file, names)` under `dirs` of `root` that uses the filesystem
/// without being allowed to.
fn violations(root: &Path, dirs: &[&str]) -> Vec<(String, Vec<String>)> {
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    for d in dirs {
        walk(&root.join(d), &mut files);
    }
    files.sort();
    files
        .into_iter()
        .filter_map(|p| {
            let rel = p
                .strip_prefix(root)
                .expect("under root")
                .to_string_lossy()
                .replace('\\', "/");
            let text = std::fs::read_to_string(&p).expect("read source");
            let uses = fs_uses(&text);
            (!uses.is_empty() && !allowed(&rel)).then_some((rel, uses))
        })
        .collect()
}

#[test]
fn only_the_listed_modules_touch_the_filesystem() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let bad = violations(&root, &["src", "crates/sim/src", "crates/analysis/src"]);
    assert!(
        bad.is_empty(),
        "filesystem calls outside the modules ARCHITECTURE.md allows (go through \
         `store`, or add the file to MAY_OPEN_FILES with why): {bad:?}"
    );
}

#[test]
fn every_listed_module_exists() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for (p, why) in MAY_OPEN_FILES {
        assert!(root.join(p).exists(), "{p} ({why}) is not in the tree");
    }
}

#[test]
fn the_scan_finds_a_forbidden_call_and_ignores_tests_and_comments() {
    // Deliberately wrong input: a pipeline file that writes a file itself.
    let dir = tempfile::tempdir().expect("tempdir");
    let src = dir.path().join("src/pipeline");
    std::fs::create_dir_all(&src).expect("mkdir");
    std::fs::write(
        src.join("sneaky.rs"),
        "use std::{io, fs};\npub fn f() { let _ = fs::write(\"x\", \"y\"); }\npub fn h() { let _ = TauFile::of(1); }\n",
    )
    .expect("write");
    // Mentions in comments and in tests are not calls of the module's code.
    std::fs::write(
        src.join("clean.rs"),
        "// std::fs is not used here\npub fn g() {}\n#[cfg(test)]\nmod tests { fn t() { std::fs::read(\"x\").ok(); } }\n",
    )
    .expect("write");
    let bad = violations(dir.path(), &["src"]);
    assert_eq!(
        bad,
        vec![(
            "src/pipeline/sneaky.rs".to_string(),
            vec!["fs::".to_string(), "use std::{fs}".to_string()]
        )]
    );
    // The same file where the list allows it is no violation.
    let store = dir.path().join("src/store");
    std::fs::create_dir_all(&store).expect("mkdir");
    std::fs::rename(src.join("sneaky.rs"), store.join("sneaky.rs")).expect("move");
    assert!(violations(dir.path(), &["src"]).is_empty());
}
