//! Advisory locks: one per key (two processes never compute the same run
//! at once) and one per running campaign (the keys it needs, which `gc`
//! leaves alone). They only avoid duplicated work; correctness comes from
//! content addressing and atomic renames.

use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::PathBuf;

use super::{Key, Store, StoreError, io, seq};

/// A held advisory lock on one key; released on drop (and by the OS when
/// the process dies, so a kill never leaves a stale lock).
#[derive(Debug)]
pub struct KeyLock {
    _file: File,
}

/// A running campaign's hold on the keys it needs: `gc` keeps them, and any
/// file written after the hold was taken (keys the plan could not know yet).
/// Released on drop or by the OS when the process dies.
#[derive(Debug)]
pub struct CampaignLock {
    file: Option<File>,
    path: PathBuf,
}

impl Drop for CampaignLock {
    fn drop(&mut self) {
        // Unlink while still holding the lock, so `gc` never sees a file
        // that is neither held nor stale.
        let _ = fs::remove_file(&self.path);
        self.file.take();
    }
}

impl Store {
    /// Takes the advisory lock of `key`, waiting while another process (or
    /// thread) holds it. Callers re-check [`Store::exists`] after locking.
    pub fn lock(&self, key: &Key) -> Result<KeyLock, StoreError> {
        let dir = self.root.join("locks");
        fs::create_dir_all(&dir).map_err(io("cannot create", &dir))?;
        let p = dir.join(format!("{key}.lock"));
        let f = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&p)
            .map_err(io("cannot open", &p))?;
        f.lock().map_err(io("cannot lock", &p))?;
        Ok(KeyLock { _file: f })
    }

    /// Holds the keys of a running campaign against `gc` until dropped.
    /// The file is prepared under a temp name, locked, filled and only then
    /// renamed into place, so `gc` never sees an unlocked campaign file of
    /// a live process.
    pub fn campaign_lock<'k>(
        &self,
        keys: impl IntoIterator<Item = &'k Key>,
    ) -> Result<CampaignLock, StoreError> {
        let dir = self.root.join("locks");
        fs::create_dir_all(&dir).map_err(io("cannot create", &dir))?;
        let name = format!("campaign.{}.{}.lock", std::process::id(), seq());
        let tmp = dir.join(format!(".{name}.tmp.{}.0", std::process::id()));
        let path = dir.join(name);
        let mut f = File::create(&tmp).map_err(io("cannot create", &tmp))?;
        f.lock().map_err(io("cannot lock", &tmp))?;
        let mut text = String::new();
        for k in keys {
            text.push_str(k.as_str());
            text.push('\n');
        }
        let result = f
            .write_all(text.as_bytes())
            .map_err(io("cannot write", &tmp))
            .and_then(|()| fs::rename(&tmp, &path).map_err(io("cannot rename", &tmp)));
        if let Err(e) = result {
            let _ = fs::remove_file(&tmp);
            return Err(e);
        }
        Ok(CampaignLock {
            file: Some(f),
            path,
        })
    }
}
