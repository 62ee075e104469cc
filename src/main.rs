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
            eprintln!("error: {err:#}");
            let code = err
                .chain()
                .map(jamming::error::exit_code)
                .max()
                .unwrap_or(1);
            ExitCode::from(code)
        }
    }
}
