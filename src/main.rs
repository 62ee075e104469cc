//! The `jamming` command line: parsing and dispatch only; the logic lives in
//! the library and in one file per subcommand under `cli/`.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let options = cli::Options::parse();
    match cli::dispatch(options) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", message(&err));
            let code = err
                .chain()
                .map(jamming::error::exit_code)
                .max()
                .unwrap_or(1);
            ExitCode::from(code)
        }
    }
}

/// The error and its causes, `: `-joined as `{:#}` does, without a cause
/// that the text before it already says (a message that prints its
/// source, as `cannot write X: Permission denied`, is not followed by
/// the source again).
fn message(err: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}
