//! Which source each stage's outputs depend on: the one place that maps a
//! stage to code areas. A stored output records its stage's hash over those
//! areas (not the whole tree), so `jamming status` calls an output stale by
//! code only when code that could change it was edited — a report or CLI
//! edit leaves every simulation current.
//!
//! Areas are path prefixes of the source files that `build.rs` hashed:
//!
//! | stage | areas |
//! |---|---|
//! | `simulate` | `crates/sim/src/`, the runner (`src/pipeline/{mod,chain,node,runner}.rs`), the store records it writes and resumes from (`timeseries`, `configuration`, `checkpoint`), `stages/simulate.rs` (the stage and its chain driver) |
//! | `trim`, `averages` | `crates/analysis/src/`, `src/store/timeseries.rs`, its stage files |
//! | `import` | `crates/analysis/src/`, `src/store/csv.rs`, its stage files |
//! | every registry (analysis) stage | `crates/analysis/src/`, the stage framework `stages/mod.rs`, its stage files |
//!
//! "Its stage files" are the stage's own file and every stage file that one
//! uses, directly or through another (`fits_corrected` reads the settings
//! of `fits_settings.rs` and the table builders of `fits_table.rs`, and
//! that one uses `columns.rs`): derived by `build.rs` from the `super::…`/`stages::…`
//! paths in the files' non-test code, so a helper moved into another file
//! takes its users' staleness with it and no list has to follow.
//!
//! A stage missing here (a new plug-in) falls back to the whole tree's hash:
//! over-reporting staleness, never hiding it.

#[cfg(test)]
mod uses;

const SIM: &str = "crates/sim/src/";
const ANALYSIS: &str = "crates/analysis/src/";
const STAGES: &str = "src/pipeline/stages/";

/// The file (stem) under `stages/` that defines `stage`, for the stages
/// this table knows.
fn stage_file(stage: &str) -> Option<&'static str> {
    Some(match stage {
        "simulate" => "simulate",
        "trim" => "trim",
        "averages" => "averages",
        "import" => "import",
        "hardcore" => "hardcore",
        "finite_size" => "finite_size",
        "fits_plain" => "fits_plain",
        "logcorr" => "logcorr",
        "fits_corrected" => "fits_corrected",
        "stability" => "stability",
        "table1" => "table1",
        "mu_at_phiJ" => "mu_at_phij",
        _ => return None,
    })
}

/// `file=used,…;…` as `build.rs` wrote it: per stage file (stem), the stage
/// files its code names.
fn parse_uses(s: &str) -> Vec<(&str, Vec<&str>)> {
    s.split(';')
        .filter_map(|e| e.split_once('='))
        .map(|(f, used)| (f, used.split(',').filter(|u| !u.is_empty()).collect()))
        .collect()
}

/// `file` and every stage file it uses, directly or through another, sorted.
#[must_use]
pub fn stage_files(file: &str) -> Vec<String> {
    closure(file, &parse_uses(env!("JAMMING_STAGE_USES")))
}

fn closure(file: &str, uses: &[(&str, Vec<&str>)]) -> Vec<String> {
    let mut seen = std::collections::BTreeSet::from([file.to_string()]);
    let mut todo = vec![file.to_string()];
    while let Some(f) = todo.pop() {
        for (_, used) in uses.iter().filter(|(g, _)| *g == f) {
            for u in used {
                if seen.insert((*u).to_string()) {
                    todo.push((*u).to_string());
                }
            }
        }
    }
    seen.into_iter().collect()
}

/// The areas of `stage`, or `None` for a stage this table does not know.
#[must_use]
pub fn areas(stage: &str) -> Option<Vec<String>> {
    let file = stage_file(stage)?;
    let own = |file: &str| format!("{STAGES}{file}.rs");
    let mut v: Vec<String> = match stage {
        "simulate" => vec![
            SIM.into(),
            "src/pipeline/mod.rs".into(),
            "src/pipeline/chain.rs".into(),
            "src/pipeline/node.rs".into(),
            "src/pipeline/runner.rs".into(),
            "src/store/timeseries.rs".into(),
            "src/store/configuration.rs".into(),
            "src/store/checkpoint.rs".into(),
        ],
        "trim" | "averages" => vec![ANALYSIS.into(), "src/store/timeseries.rs".into()],
        "import" => vec![ANALYSIS.into(), "src/store/csv.rs".into()],
        _ => vec![ANALYSIS.into(), own("mod")],
    };
    v.extend(stage_files(file).iter().map(|f| own(f)));
    Some(v)
}

/// `(path, hash)` of every source file this binary was built from.
#[must_use]
pub fn built_files() -> Vec<(&'static str, &'static str)> {
    parse_files(env!("JAMMING_SOURCE_FILES"))
}

fn parse_files(s: &str) -> Vec<(&str, &str)> {
    s.split(';').filter_map(|e| e.split_once('=')).collect()
}

/// The hash `stage`'s outputs record and are compared against.
#[must_use]
pub fn stage_hash(stage: &str) -> String {
    stage_hash_over(stage, &built_files())
        .unwrap_or_else(|| env!("JAMMING_SOURCE_HASH").to_string())
}

/// [`stage_hash`] over a given file list (`None`: unknown stage), so tests
/// can edit a file and watch which stages notice.
#[must_use]
pub fn stage_hash_over(stage: &str, files: &[(&str, &str)]) -> Option<String> {
    let areas = areas(stage)?;
    let mut h = blake3::Hasher::new();
    h.update(stage.as_bytes());
    h.update(&[0]);
    for (path, fh) in files {
        if areas.iter().any(|a| path.starts_with(a.as_str())) {
            h.update(path.as_bytes());
            h.update(&[0]);
            h.update(fh.as_bytes());
            h.update(&[0]);
        }
    }
    Some(h.finalize().to_hex()[..16].to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn builtins_and_registry() -> Vec<&'static str> {
        let mut v = vec!["simulate", "trim", "averages", "import"];
        v.extend(crate::pipeline::stages::registry().iter().map(|s| s.name()));
        v
    }

    #[test]
    fn every_stage_is_mapped_onto_files_that_exist() {
        let files = built_files();
        assert!(files.len() > 20, "build.rs listed {} files", files.len());
        for stage in builtins_and_registry() {
            let areas = areas(stage).unwrap_or_else(|| panic!("`{stage}` has no areas"));
            for a in &areas {
                assert!(
                    files.iter().any(|(p, _)| p.starts_with(a.as_str())),
                    "`{stage}`: area {a} matches no source file"
                );
            }
        }
        assert!(areas("no_such_stage").is_none());
        assert_eq!(stage_hash("no_such_stage"), env!("JAMMING_SOURCE_HASH"));
    }

    /// The point of per-stage hashes: edit one area, and only the stages
    /// that depend on it change hash.
    #[test]
    fn an_edit_marks_only_the_stages_that_depend_on_it() {
        let files = built_files();
        let edited = |target: &str| -> Vec<(&str, &str)> {
            files
                .iter()
                .map(|&(p, h)| if p == target { (p, "edited") } else { (p, h) })
                .collect()
        };
        let changed = |target: &str| -> Vec<&'static str> {
            let after = edited(target);
            assert!(
                after.iter().any(|&(_, h)| h == "edited"),
                "{target} missing"
            );
            builtins_and_registry()
                .into_iter()
                .filter(|s| stage_hash_over(s, &files) != stage_hash_over(s, &after))
                .collect()
        };
        assert_eq!(changed("src/pipeline/stages/mu_at_phij.rs"), ["mu_at_phiJ"]);
        assert_eq!(
            changed("src/pipeline/stages/finite_size.rs"),
            ["finite_size"]
        );
        assert_eq!(changed("crates/sim/src/forces/mod.rs"), ["simulate"]);
        assert!(changed("src/cli/run.rs").is_empty());
        assert!(changed("src/report/mod.rs").is_empty());
        let analysis = changed("crates/analysis/src/stats.rs");
        assert!(!analysis.contains(&"simulate"), "{analysis:?}");
        assert!(analysis.contains(&"averages") && analysis.contains(&"table1"));
        // Distinct stages over the same areas still get distinct hashes.
        assert_ne!(stage_hash("trim"), stage_hash("averages"));
    }

    /// A helper shared between stages marks every stage that uses it, also
    /// through another stage file: `fits_corrected` and `logcorr` read
    /// `[fits]` through `fits_settings.rs` and build their tables with
    /// `fits_table.rs`, as `fits_plain` does (and `table1` selects the
    /// fitted points with `fits_settings.rs`' `FitData`), and every analysis stage
    /// with `columns.rs`'s; the chain driver in `simulate.rs` hands runs to `trim.rs`'s
    /// driver, which reads `simulate.rs`'s series.
    #[test]
    fn an_edit_to_a_shared_stage_file_marks_every_user() {
        let files = built_files();
        let changed = |target: &str| -> Vec<&'static str> {
            let after: Vec<(&str, &str)> = files
                .iter()
                .map(|&(p, h)| if p == target { (p, "edited") } else { (p, h) })
                .collect();
            builtins_and_registry()
                .into_iter()
                .filter(|s| stage_hash_over(s, &files) != stage_hash_over(s, &after))
                .collect()
        };
        assert_eq!(
            changed("src/pipeline/stages/fits_settings.rs"),
            ["fits_plain", "logcorr", "fits_corrected", "table1"]
        );
        assert_eq!(
            changed("src/pipeline/stages/fits_table.rs"),
            ["fits_plain", "logcorr", "fits_corrected"]
        );
        assert_eq!(changed("src/pipeline/stages/fits_plain.rs"), ["fits_plain"]);
        let registry: Vec<&str> = crate::pipeline::stages::registry()
            .iter()
            .map(|s| s.name())
            .collect();
        assert_eq!(changed("src/pipeline/stages/columns.rs"), registry);
        assert_eq!(changed("src/pipeline/stages/hardcore.rs"), ["hardcore"]);
        assert_eq!(
            changed("src/pipeline/stages/simulate.rs"),
            ["simulate", "trim"]
        );
        assert_eq!(changed("src/pipeline/stages/trim.rs"), ["trim"]);
        assert_eq!(
            changed("src/pipeline/stages/averages.rs"),
            ["averages", "import"]
        );
    }

    /// The derivation itself: what `build.rs` reads out of a stage file.
    #[test]
    fn stage_uses_reads_paths_groups_and_skips_the_file_itself() {
        let stems: Vec<String> = ["fits_plain", "hardcore", "logcorr", "trim"]
            .map(String::from)
            .to_vec();
        let text = "use super::fits_plain::{FitData, Settings};\n\
                    use crate::pipeline::stages::{Context, hardcore::{Cols, x}, trim};\n\
                    let n = super::logcorr::NAME; // own file\n\
                    use super::*;";
        assert_eq!(
            uses::stage_uses(text, &stems, "logcorr"),
            ["fits_plain", "hardcore", "trim"]
        );
        assert!(uses::stage_uses("use super::Context;", &stems, "x").is_empty());
        let parsed = parse_uses("a=b,c;b=;c=d;d=a");
        assert_eq!(closure("a", &parsed), ["a", "b", "c", "d"]);
        assert_eq!(closure("b", &parsed), ["b"]);
    }

    #[test]
    fn parse_files_splits_entries_and_skips_malformed_ones() {
        assert_eq!(
            parse_files("a/b.rs=12;junk;c.rs=34"),
            [("a/b.rs", "12"), ("c.rs", "34")]
        );
    }
}
