//! `jamming completions SHELL`: the shell's completion script on stdout,
//! generated from the same command definition the parser uses, so it never
//! lags behind a new flag.

use clap::CommandFactory as _;

/// The shells a script is written for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Shell {
    Bash,
    Zsh,
    Fish,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The shell (bash: `source <(jamming completions bash)`; zsh: write it
    /// as `_jamming` on `$fpath`; fish: to `~/.config/fish/completions/jamming.fish`).
    #[arg(value_enum)]
    pub shell: Shell,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let shell = match args.shell {
        Shell::Bash => clap_complete::Shell::Bash,
        Shell::Zsh => clap_complete::Shell::Zsh,
        Shell::Fish => clap_complete::Shell::Fish,
    };
    let mut cmd = super::Options::command();
    let mut script = Vec::new();
    clap_complete::generate(shell, &mut cmd, "jamming", &mut script);
    outln!("{}", String::from_utf8_lossy(&script).trim_end());
    Ok(())
}
