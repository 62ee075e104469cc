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
//! | `simulate` | `crates/sim/src/`, the runner (`src/pipeline/mod.rs`), the store records it writes and resumes from (`timeseries`, `configuration`, `checkpoint`), `stages/simulate.rs` |
//! | `trim`, `averages` | `crates/analysis/src/`, `src/store/timeseries.rs`, its stage file |
//! | `import` | `crates/analysis/src/`, `src/store/csv.rs`, `stages/import.rs` |
//! | every registry (analysis) stage | `crates/analysis/src/`, the stage framework `stages/mod.rs`, its stage file |
//!
//! A stage missing here (a new plug-in) falls back to the whole tree's hash:
//! over-reporting staleness, never hiding it.

const SIM: &str = "crates/sim/src/";
const ANALYSIS: &str = "crates/analysis/src/";
const STAGES: &str = "src/pipeline/stages/";

/// The areas of `stage`, or `None` for a stage this table does not know.
#[must_use]
pub fn areas(stage: &str) -> Option<Vec<String>> {
    let own = |file: &str| format!("{STAGES}{file}.rs");
    let v = match stage {
        "simulate" => vec![
            SIM.into(),
            "src/pipeline/mod.rs".into(),
            "src/store/timeseries.rs".into(),
            "src/store/configuration.rs".into(),
            "src/store/checkpoint.rs".into(),
            own("simulate"),
        ],
        "trim" | "averages" => vec![
            ANALYSIS.into(),
            "src/store/timeseries.rs".into(),
            own(stage),
        ],
        "import" => vec![ANALYSIS.into(), "src/store/csv.rs".into(), own("import")],
        "hardcore" | "finite_size" | "fits_plain" | "logcorr" | "fits_corrected" | "stability"
        | "table1" => vec![ANALYSIS.into(), own("mod"), own(stage)],
        "mu_at_phiJ" => vec![ANALYSIS.into(), own("mod"), own("mu_at_phij")],
        _ => return None,
    };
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
        assert_eq!(changed("src/pipeline/stages/fits_plain.rs"), ["fits_plain"]);
        assert_eq!(changed("src/pipeline/stages/mu_at_phij.rs"), ["mu_at_phiJ"]);
        assert_eq!(changed("crates/sim/src/forces.rs"), ["simulate"]);
        assert!(changed("src/cli/run.rs").is_empty());
        assert!(changed("src/report/mod.rs").is_empty());
        let analysis = changed("crates/analysis/src/stats.rs");
        assert!(!analysis.contains(&"simulate"), "{analysis:?}");
        assert!(analysis.contains(&"averages") && analysis.contains(&"table1"));
        // Distinct stages over the same areas still get distinct hashes.
        assert_ne!(stage_hash("trim"), stage_hash("averages"));
    }

    #[test]
    fn parse_files_splits_entries_and_skips_malformed_ones() {
        assert_eq!(
            parse_files("a/b.rs=12;junk;c.rs=34"),
            [("a/b.rs", "12"), ("c.rs", "34")]
        );
    }
}
