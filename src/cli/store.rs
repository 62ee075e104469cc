//! `jamming store ls|verify|gc` (placeholder until the store issue lands).

use super::Global;

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// List artefacts.
    Ls,
    /// Re-hash every artefact against its recorded content hash.
    Verify,
    /// Remove artefacts no current plan refers to.
    Gc,
}

pub fn run(_global: &Global, _cmd: Command) -> anyhow::Result<()> {
    anyhow::bail!("`jamming store` is not built yet")
}
