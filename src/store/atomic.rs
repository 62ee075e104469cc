//! Atomic file writes: temp file in the same directory, fsync, rename, fsync
//! of the directory. A killed process leaves either the old file or the new
//! one, never a partial file under the final name.
//!
//! A file that already holds exactly the bytes to write is left alone: a
//! no-op rerun rewrites the same report and table files, and their two
//! fsyncs each, not the hashing, were what it waited on. (Every file under
//! its final name was fsynced before its rename, so leaving it is as
//! durable as rewriting it.)

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::Path;

/// Writes `bytes` to `path` atomically. The temp file's name carries the
/// process id and a counter, so concurrent writers never share one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if fs::metadata(path).is_ok_and(|m| m.is_file() && m.len() == bytes.len() as u64)
        && fs::read(path).is_ok_and(|old| old == bytes)
    {
        return Ok(());
    }
    fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "path has no file name"))?;
    let tmp = dir.join(format!(
        ".{}.tmp.{}.{}",
        name.to_string_lossy(),
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        fs::rename(&tmp, path)?;
        // Make the rename itself durable.
        File::open(dir)?.sync_all()
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_content_and_leaves_no_temp_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("sub").join("a.bin");
        write_atomic(&p, b"one").expect("first write");
        write_atomic(&p, b"two").expect("second write");
        assert_eq!(fs::read(&p).expect("read"), b"two");
        let names: Vec<_> = fs::read_dir(p.parent().expect("parent"))
            .expect("ls")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(names.len(), 1, "temp files left behind: {names:?}");
    }

    #[test]
    fn identical_bytes_are_not_rewritten_and_other_bytes_are() {
        use std::os::unix::fs::MetadataExt;
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("a.bin");
        write_atomic(&p, b"same").expect("first");
        let ino = fs::metadata(&p).expect("md").ino();
        write_atomic(&p, b"same").expect("again");
        assert_eq!(fs::metadata(&p).expect("md").ino(), ino, "rewritten");
        write_atomic(&p, b"diff").expect("other bytes, same length");
        assert_ne!(fs::metadata(&p).expect("md").ino(), ino, "not replaced");
        assert_eq!(fs::read(&p).expect("read"), b"diff");
    }
}
