//! The exit-code contract: 0 success, 2 bad input, 1 anything else.

use std::fmt;

/// Wraps any error that was caused by the user's input (a config, a CSV, an
/// argument). The binary maps it to exit code 2; everything else is 1.
#[derive(Debug)]
pub struct BadInput(pub Box<dyn std::error::Error + Send + Sync + 'static>);

impl BadInput {
    /// Marks `err` as bad input.
    pub fn wrap<E: std::error::Error + Send + Sync + 'static>(err: E) -> Self {
        BadInput(Box::new(err))
    }
}

impl fmt::Display for BadInput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.0, f)
    }
}

impl std::error::Error for BadInput {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}

/// Exit code for an error chain: 2 if any link is [`BadInput`], else 1.
#[must_use]
pub fn exit_code(chain: &(dyn std::error::Error + 'static)) -> u8 {
    let mut cur: Option<&(dyn std::error::Error + 'static)> = Some(chain);
    while let Some(e) = cur {
        if e.is::<BadInput>() {
            return 2;
        }
        cur = e.source();
    }
    1
}
