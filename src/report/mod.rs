//! Figures (plotters), tables and `reports/index.html`: every figure and
//! table of the paper, regenerated from the store without recomputing.
//!
//! [`render`] turns a [`ReportInput`] (stage tables read by column name) into
//! files in memory; [`write_all`] writes them atomically through the store's
//! writer. Equal inputs give byte-identical files: no clocks, no hash-map
//! order, dates only from the store's metadata.

pub mod diff;
pub mod figures;
pub mod plot;

pub mod frame;
pub mod input;
pub mod load;
pub mod page;
pub mod style;
#[doc(hidden)]
pub mod synthetic;
pub mod verdict;

use std::path::{Path, PathBuf};

pub use input::{ReportInput, StageRecord};

/// Errors of building or writing the report; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// plotters could not draw a figure.
    #[error("cannot draw figure `{figure}` ({format}): {reason}")]
    Draw {
        figure: String,
        format: &'static str,
        reason: String,
    },
    /// A stored output the plan names could not be read.
    #[error("cannot read {stage} output {key} from the store: {reason}")]
    Read {
        stage: String,
        key: String,
        reason: String,
    },
    /// A report file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A stale file of an earlier report could not be removed.
    #[error("cannot remove the earlier report's {}: {source}", path.display())]
    Remove {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// One file of the report, relative to the reports directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Output {
    pub path: PathBuf,
    pub bytes: Vec<u8>,
}

/// Every report file: `figures/<label>.{svg,png}` for each figure of the
/// paper, `tables/<name>.{csv,md}`, `index.html`, `report.md`.
///
/// # Errors
/// When a figure cannot be drawn.
pub fn render(input: &ReportInput) -> Result<Vec<Output>, ReportError> {
    let mut figs = figures::all(input);
    figs.extend(figures::forecast::figure(input));
    figs.extend(figures::forecast::vs_fits(input));
    let mut out = Vec::new();
    for f in &figs {
        let svg = f.to_svg().map_err(|reason| ReportError::Draw {
            figure: f.name.clone(),
            format: "svg",
            reason,
        })?;
        let png = f.to_png().map_err(|reason| ReportError::Draw {
            figure: f.name.clone(),
            format: "png",
            reason,
        })?;
        out.push(Output {
            path: Path::new("figures").join(format!("{}.svg", f.name)),
            bytes: svg.into_bytes(),
        });
        out.push(Output {
            path: Path::new("figures").join(format!("{}.png", f.name)),
            bytes: png,
        });
    }
    for (name, (csv, md)) in &input.exports {
        out.push(Output {
            path: Path::new("tables").join(format!("{name}.csv")),
            bytes: csv.clone().into_bytes(),
        });
        out.push(Output {
            path: Path::new("tables").join(format!("{name}.md")),
            bytes: md.clone().into_bytes(),
        });
    }
    out.push(Output {
        path: "index.html".into(),
        bytes: page::html(input, &figs).into_bytes(),
    });
    out.push(Output {
        path: "report.md".into(),
        bytes: page::markdown(input, &figs).into_bytes(),
    });
    Ok(out)
}

/// Renders and writes the report under `dir`, each file atomically; returns
/// the paths written.
///
/// # Errors
/// When a figure cannot be drawn or a file cannot be written.
pub fn write_all(input: &ReportInput, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    Ok(write_hashed(input, dir)?
        .into_iter()
        .map(|(p, _)| p)
        .collect())
}

/// [`write_all`], with each file's blake3 hash of the bytes written (for
/// the stamp, without reading the files back).
fn write_hashed(
    input: &ReportInput,
    dir: &Path,
) -> Result<Vec<(PathBuf, blake3::Hash)>, ReportError> {
    let files = render(input)?;
    let mut written = Vec::with_capacity(files.len());
    for f in files {
        let path = dir.join(&f.path);
        crate::store::atomic::write_atomic(&path, &f.bytes).map_err(|source| {
            ReportError::Write {
                path: path.clone(),
                source,
            }
        })?;
        written.push((path, blake3::hash(&f.bytes)));
    }
    Ok(written)
}

/// Reads the campaign's finished outputs (through `plan`, as the store has
/// them) and writes every report file into `reports`; what `jamming report`
/// does and `jamming run` does after its last stage. Returns the file count
/// and the report banner's verdicts, for the terminal.
///
/// # Errors
/// A stored output that cannot be read, a figure that cannot be drawn, a
/// file that cannot be written.
pub fn write(
    store: &crate::store::Store,
    plan: &crate::pipeline::Plan,
    config: &crate::pipeline::config::Config,
    reports: &Path,
) -> Result<(usize, Vec<verdict::Verdict>), ReportError> {
    let input = load::from_store(store, plan, config)?;
    let verdicts = verdict::verdicts(&input);
    let stamp = stamp_of(&input);
    if let Some(n) = unchanged(reports, &stamp) {
        return Ok((n, verdicts));
    }
    let earlier = stamped_files(reports);
    let written = write_hashed(&input, reports)?;
    remove_stale(reports, &earlier, &written)?;
    write_stamp(reports, &stamp, &written)?;
    Ok((written.len(), verdicts))
}

/// Checks that `dir` can take a report (creating it if needed) by writing
/// and removing a probe file, so that a read-only or mistyped reports
/// folder is found before a campaign spends hours simulating.
///
/// # Errors
/// [`ReportError::Write`] naming the probe's path and the OS's reason.
pub fn check_writable(dir: &Path) -> Result<(), ReportError> {
    // One probe per process: two runs sharing a reports folder (the store
    // lets them run at once) must not remove each other's probe.
    let probe = dir.join(format!(".write-check-{}", std::process::id()));
    crate::store::atomic::write_atomic(&probe, b"").map_err(|source| ReportError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    match std::fs::remove_file(&probe) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(source) => Err(ReportError::Write {
            path: probe.clone(),
            source,
        }),
    }
}

/// The files an earlier report in `dir` wrote, with their hashes as
/// written, from its stamp (none without a stamp).
fn stamped_files(dir: &Path) -> Vec<(String, PathBuf)> {
    let Ok(text) = std::fs::read_to_string(dir.join(STAMP)) else {
        return Vec::new();
    };
    text.lines()
        .skip(2)
        .filter_map(|l| l.split_once(' '))
        .map(|(h, rel)| (h.to_string(), PathBuf::from(rel)))
        .collect()
}

/// Removes the files an earlier report (of another campaign, or with other
/// figures) wrote into `dir` that this one did not rewrite, so a folder
/// never mixes two campaigns' tables. Only files the earlier stamp lists
/// and that are still byte for byte as written go: a file edited by hand,
/// or one no report wrote, stays.
fn remove_stale(
    dir: &Path,
    earlier: &[(String, PathBuf)],
    written: &[(PathBuf, blake3::Hash)],
) -> Result<(), ReportError> {
    let now: std::collections::BTreeSet<&Path> = written.iter().map(|(p, _)| p.as_path()).collect();
    for (hash, rel) in earlier {
        if rel.is_absolute()
            || rel
                .components()
                .any(|c| c == std::path::Component::ParentDir)
        {
            continue;
        }
        let path = dir.join(rel);
        if now.contains(path.as_path()) {
            continue;
        }
        let Ok(bytes) = std::fs::read(&path) else {
            continue;
        };
        if blake3::hash(&bytes).to_hex().as_str() != hash {
            continue;
        }
        match std::fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => return Err(ReportError::Remove { path, source }),
        }
    }
    Ok(())
}

/// File in the report directory recording what its files were made from.
pub const STAMP: &str = ".report-stamp";

/// What a report is a function of: everything it reads (tables, campaign,
/// settings, provenance: the input's whole `Debug` text) and the program
/// that renders it. Rendering is deterministic, so an equal stamp means
/// equal files; it lets a no-op `jamming run` skip drawing 22 figures
/// (0.7 of its ~1 s on the laptop campaign).
fn stamp_of(input: &ReportInput) -> String {
    let mut h = blake3::Hasher::new();
    h.update(crate::store::ProgramId::current().source_hash.as_bytes());
    h.update(format!("{input:?}").as_bytes());
    h.finalize().to_hex().to_string()
}

/// The number of report files when `dir` holds a report of `stamp` whose
/// every file is still as written (a file edited or deleted by hand, or a
/// stamp from another input, gets `None`: render again).
fn unchanged(dir: &Path, stamp: &str) -> Option<usize> {
    let text = std::fs::read_to_string(dir.join(STAMP)).ok()?;
    let mut lines = text.lines();
    if lines.next()? != "jamming report stamp 1" || lines.next()? != stamp {
        return None;
    }
    let mut n = 0;
    for l in lines {
        let (hash, rel) = l.split_once(' ')?;
        let bytes = std::fs::read(dir.join(rel)).ok()?;
        if blake3::hash(&bytes).to_hex().as_str() != hash {
            return None;
        }
        n += 1;
    }
    (n > 0).then_some(n)
}

fn write_stamp(
    dir: &Path,
    stamp: &str,
    written: &[(PathBuf, blake3::Hash)],
) -> Result<(), ReportError> {
    let mut text = format!("jamming report stamp 1\n{stamp}\n");
    for (p, hash) in written {
        let rel = p.strip_prefix(dir).unwrap_or(p);
        text.push_str(&format!("{} {}\n", hash.to_hex(), rel.display()));
    }
    let path = dir.join(STAMP);
    crate::store::atomic::write_atomic(&path, text.as_bytes())
        .map_err(|source| ReportError::Write { path, source })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stamp matches only its own input and files as written: an edited
    /// or deleted file, or another input, means the report is drawn again.
    #[test]
    fn a_stamp_holds_only_for_its_input_and_untouched_files() {
        let dir = tempfile::tempdir().expect("tempdir");
        let input = synthetic::campaign();
        let stamp = stamp_of(&input);
        assert_eq!(stamp, stamp_of(&input.clone()), "deterministic");
        let mut other = input.clone();
        other
            .settings
            .insert("hardcore.i_max".into(), "0.01".into());
        assert_ne!(stamp, stamp_of(&other), "a setting enters the stamp");
        let a = dir.path().join("index.html");
        std::fs::create_dir_all(dir.path().join("figures")).expect("mkdir");
        let b = dir.path().join("figures").join("x.svg");
        std::fs::write(&a, "<html>").expect("write");
        std::fs::write(&b, "<svg/>").expect("write");
        assert_eq!(unchanged(dir.path(), &stamp), None, "no stamp yet");
        let hashed = [
            (a.clone(), blake3::hash(b"<html>")),
            (b.clone(), blake3::hash(b"<svg/>")),
        ];
        write_stamp(dir.path(), &stamp, &hashed).expect("stamp");
        assert_eq!(unchanged(dir.path(), &stamp), Some(2));
        assert_eq!(unchanged(dir.path(), &stamp_of(&other)), None);
        std::fs::write(&b, "<svg></svg>").expect("edit");
        assert_eq!(unchanged(dir.path(), &stamp), None, "an edited file");
        std::fs::write(&b, "<svg/>").expect("restore");
        std::fs::remove_file(&a).expect("rm");
        assert_eq!(unchanged(dir.path(), &stamp), None, "a deleted file");
    }
}
