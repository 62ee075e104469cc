//! One file per stage; the registry lists them.
