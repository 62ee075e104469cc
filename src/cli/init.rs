//! `jamming init DIR`: a campaign of one's own, outside this repository — a
//! commented pipeline.toml with the paper's model, a small base campaign
//! and one quick preset (`small`). Refuses to overwrite an existing file.

use std::path::PathBuf;

use jamming::error::BadInput;

use super::Global;

/// The file `jamming init` writes (a test loads it with every preset).
pub const TEMPLATE: &str = include_str!("init.toml");

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Directory of the new campaign (created if missing).
    pub dir: PathBuf,
}

#[derive(Debug, thiserror::Error)]
#[error(
    "{path}: already exists; `jamming init` does not overwrite (remove it or choose another DIR)"
)]
struct Exists {
    path: String,
}

#[derive(Debug, thiserror::Error)]
#[error("{path}: is a file, not a directory; `jamming init DIR` writes DIR/pipeline.toml")]
struct NotDir {
    path: String,
}

pub fn run(_global: &Global, args: Args) -> anyhow::Result<()> {
    let path = args.dir.join("pipeline.toml");
    if path.exists() {
        return Err(anyhow::Error::new(BadInput::wrap(Exists {
            path: path.display().to_string(),
        })));
    }
    if args.dir.exists() && !args.dir.is_dir() {
        return Err(anyhow::Error::new(BadInput::wrap(NotDir {
            path: args.dir.display().to_string(),
        })));
    }
    std::fs::create_dir_all(&args.dir)
        .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", args.dir.display()))?;
    jamming::store::atomic::write_atomic(&path, TEMPLATE.as_bytes())
        .map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", path.display()))?;
    let d = args.dir.display();
    outln!("wrote {}", path.display());
    outln!("next: cd {d} && jamming presets && jamming run --preset small");
    Ok(())
}
