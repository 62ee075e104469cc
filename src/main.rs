//! The `jamming` command line: parsing and dispatch only; the logic lives in
//! the library and in one file per subcommand under `cli/`.

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    fixed_mmap_threshold();
    let matches = <cli::Options as clap::CommandFactory>::command().get_matches();
    let options = match <cli::Options as clap::FromArgMatches>::from_arg_matches(&matches) {
        Ok(o) => o,
        Err(e) => e.exit(),
    };
    let given = cli::given_globals(&matches);
    match cli::dispatch(options, &given) {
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

/// Buffers of 256 KiB and more straight from the OS and back to it when
/// freed. glibc's default raises this threshold to the size of each large
/// block freed (up to 32 MiB), after which the engine's list buffers, which
/// a rebuild reallocates, come from the heap, and the heap keeps their
/// pages: at N = 262144 the peak resident memory was 103 MB for a live heap
/// of 59 MB; with the threshold fixed it is 71 MB. The same bits either way.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn fixed_mmap_threshold() {
    // SAFETY: mallopt only sets an allocator parameter; it runs before any
    // other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 * 1024);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn fixed_mmap_threshold() {}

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
