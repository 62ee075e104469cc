//! Figures (plotters), tables and `reports/index.html`: every figure and
//! table of the paper, regenerated from the store without recomputing.
//!
//! [`render`] turns a [`ReportInput`] (stage tables read by column name) into
//! files in memory; [`write_all`] writes them atomically through the store's
//! writer. Equal inputs give byte-identical files: no clocks, no hash-map
//! order, dates only from the store's metadata.

pub mod figure;
pub mod figures;
pub mod forecast;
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
    figs.extend(forecast::figure(input));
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
        written.push(path);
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
    Ok((write_all(&input, reports)?.len(), verdicts))
}
