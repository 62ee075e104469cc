//! Golden keys: every key the store would hold must survive a change of the
//! code's layout. A key is blake3(stage, version, canonical settings, input
//! content hashes), so a moved setting, a renamed field or a reordered input
//! shows here before it orphans a store.
//!
//! Pinned in `tests/golden/keys.txt`:
//! - for every preset of the repository's `pipeline.toml`, the plan against
//!   an empty store: each planned stage run with its key where the planner
//!   can key it without running (every chain's first simulation, the
//!   averages of an import), the blake3 of the canonical bytes of the
//!   settings it is keyed with (every run of every chain, trim, every
//!   analysis stage) and its input roles;
//! - for the smoke preset, every file a full `jamming run` stores, with its
//!   key and the output and content hashes its provenance records.
//!
//! `JAMMING_GOLDEN_WRITE=1 cargo test --test golden_keys` rewrites the file
//! from the code as it is; review its diff before committing it.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Stdio};

use jamming::pipeline::config::Config;
use jamming::pipeline::{Options, Runner, Silent};
use jamming::store::{Store, key};

mod common;
use common::{BIN, env, root};

const PRESETS: [&str; 3] = ["smoke", "laptop", "paper"];

fn golden_path() -> std::path::PathBuf {
    root().join("tests/golden/keys.txt")
}

/// One line per planned stage run of `preset` against an empty store.
fn plan_lines(preset: &str) -> Vec<String> {
    let cfg = Config::load(&root().join("pipeline.toml"), Some(preset)).expect("config");
    let e = env();
    let store = Store::open(&e.store);
    let opts = Options {
        threads: 1,
        reports: e.reports.clone(),
    };
    let plan = Runner::new(&store, &cfg, opts, &Silent)
        .plan()
        .expect("plan");
    plan.items
        .iter()
        .map(|i| {
            let bytes = key::canonical_params(&i.params).expect("canonical params");
            let roles: Vec<&str> = i.inputs.iter().map(|r| r.role.as_str()).collect();
            format!(
                "plan {preset} {} [{}] key={} params={} inputs=[{}]",
                i.stage,
                i.label,
                i.key.as_ref().map_or("pending", |k| k.as_str()),
                blake3::hash(&bytes).to_hex(),
                roles.join(",")
            )
        })
        .collect()
}

/// Every stored file of a full smoke run: stage, key, file, and the hashes
/// its provenance records.
fn smoke_run_lines() -> Vec<String> {
    let e = env();
    let o = Command::new(BIN)
        .arg("--store")
        .arg(&e.store)
        .arg("--reports")
        .arg(&e.reports)
        .args(["run", "--quiet", "--preset", "smoke", "--config"])
        .arg(root().join("pipeline.toml"))
        .stdin(Stdio::null())
        .output()
        .expect("run jamming");
    assert!(
        o.status.success(),
        "jamming run --preset smoke failed ({:?}):\n{}\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let store = Store::open(&e.store);
    let mut lines = BTreeSet::new();
    for entry in store.list().expect("store list") {
        let file = entry
            .path
            .file_name()
            .and_then(|n| n.to_str())
            .expect("file name")
            .to_string();
        let prov = jamming::store::parquet::read_provenance(&entry.path).expect("provenance");
        lines.insert(format!(
            "stored smoke {} {} {file} output={} content={}",
            entry.stage,
            entry.key.as_str(),
            prov.output_hash,
            prov.content_hash
        ));
    }
    lines.into_iter().collect()
}

/// Lines of `want` missing from `got` (`-`) and lines of `got` not in
/// `want` (`+`), at most `limit` of each.
fn diff(want: &[String], got: &[String], limit: usize) -> String {
    let w: BTreeSet<&String> = want.iter().collect();
    let g: BTreeSet<&String> = got.iter().collect();
    let mut out = String::new();
    for l in w.difference(&g).take(limit) {
        out.push_str(&format!("- {l}\n"));
    }
    for l in g.difference(&w).take(limit) {
        out.push_str(&format!("+ {l}\n"));
    }
    out
}

fn check(got: Vec<String>, kind: &str) {
    let path = golden_path();
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let mut others: Vec<String> = text
        .lines()
        .filter(|l| !l.starts_with(kind))
        .map(str::to_string)
        .collect();
    let want: Vec<String> = text
        .lines()
        .filter(|l| l.starts_with(kind))
        .map(str::to_string)
        .collect();
    if std::env::var_os("JAMMING_GOLDEN_WRITE").is_some() {
        others.extend(got);
        others.sort();
        write_lines(&path, &others);
        return;
    }
    assert!(
        !want.is_empty(),
        "{} has no `{kind}` lines; generate it with JAMMING_GOLDEN_WRITE=1",
        path.display()
    );
    assert!(
        want == got,
        "keys changed against {} ({} pinned, {} now):\n{}",
        path.display(),
        want.len(),
        got.len(),
        diff(&want, &got, 20)
    );
}

fn write_lines(path: &Path, lines: &[String]) {
    std::fs::create_dir_all(path.parent().expect("parent")).expect("golden dir");
    let mut text = lines.join("\n");
    text.push('\n');
    std::fs::write(path, text).expect("write golden keys");
}

#[test]
fn every_preset_plans_the_pinned_keys_and_settings() {
    for preset in PRESETS {
        let mut got = plan_lines(preset);
        got.sort();
        check(got, &format!("plan {preset} "));
    }
}

#[test]
fn a_full_smoke_run_stores_the_pinned_keys() {
    check(smoke_run_lines(), "stored smoke ");
}

#[test]
fn the_diff_names_a_changed_key() {
    // A deliberately wrong input: one key differs, so the diff must show
    // both the pinned line and the new one, and nothing else.
    let want = vec!["plan smoke trim [a] key=1".to_string(), "same".to_string()];
    let got = vec!["plan smoke trim [a] key=2".to_string(), "same".to_string()];
    assert_eq!(
        diff(&want, &got, 20),
        "- plan smoke trim [a] key=1\n+ plan smoke trim [a] key=2\n"
    );
    assert_eq!(diff(&want, &want, 20), "");
}
