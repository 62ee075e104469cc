//! `jamming bench` (placeholder until its issue lands).

use super::Global;

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_global: &Global, _args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`jamming bench` is not built yet")
}
