//! Per-file caches of what is costly to work out from a file (a weights
//! file's check against its hash, a demonstration file's summary), kept
//! while the file is the same one: same length, modification time and
//! (on Unix) inode. A rewritten or replaced file is worked out again.

use std::collections::HashMap;
use std::fs::Metadata;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::SystemTime;

/// What tells one version of a file from another.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileStamp {
    len: u64,
    modified: Option<SystemTime>,
    inode: u64,
}

impl FileStamp {
    pub fn of(meta: &Metadata) -> Self {
        Self { len: meta.len(), modified: meta.modified().ok(), inode: inode(meta) }
    }
}

/// The file's inode on Unix (0 elsewhere: a replaced file then shows only
/// by its length or time).
pub fn inode(meta: &Metadata) -> u64 {
    #[cfg(unix)]
    return std::os::unix::fs::MetadataExt::ino(meta);
    #[cfg(not(unix))]
    return 0;
}

/// Values by file, each valid for one [`FileStamp`]; at most
/// [`MAX_ENTRIES`] files (then it starts afresh).
pub struct FileCache<T> {
    entries: Mutex<HashMap<PathBuf, (FileStamp, T)>>,
}

const MAX_ENTRIES: usize = 4096;

impl<T> Default for FileCache<T> {
    fn default() -> Self {
        Self { entries: Mutex::new(HashMap::new()) }
    }
}

impl<T: Clone> FileCache<T> {
    /// The value for `path` as it is now (`stamp`), computed by `work` only
    /// when the file is new or changed. An error is not cached.
    pub fn get<E>(&self, path: &Path, stamp: FileStamp, work: impl FnOnce() -> Result<T, E>) -> Result<T, E> {
        if let Some((known, value)) = self.lock().get(path) {
            if *known == stamp {
                return Ok(value.clone());
            }
        }
        let value = work()?;
        let mut entries = self.lock();
        if entries.len() >= MAX_ENTRIES {
            entries.clear();
        }
        entries.insert(path.to_path_buf(), (stamp, value.clone()));
        Ok(value)
    }

    /// Forgets the files `keep` rejects (those no longer there).
    pub fn retain(&self, keep: impl Fn(&Path) -> bool) {
        self.lock().retain(|path, _| keep(path));
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<PathBuf, (FileStamp, T)>> {
        // A panic while holding the lock leaves only a cache behind.
        self.entries.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_is_worked_out_again_only_when_its_file_changes() {
        let dir = std::env::temp_dir().join(format!("dqrm-file-cache-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("f");
        std::fs::write(&path, "one").expect("write");
        let cache = FileCache::<usize>::default();
        let stamp = || FileStamp::of(&std::fs::metadata(&path).expect("meta"));
        let mut calls = 0;
        let mut get = |cache: &FileCache<usize>| {
            cache.get(&path, stamp(), || -> Result<usize, ()> {
                calls += 1;
                Ok(std::fs::read(&path).expect("read").len())
            })
        };
        assert_eq!((get(&cache), get(&cache)), (Ok(3), Ok(3)));
        // Replaced by another file (a new inode), as an atomic write does.
        std::fs::write(dir.join("g"), "three").expect("write");
        std::fs::rename(dir.join("g"), &path).expect("rename");
        assert_eq!(get(&cache), Ok(5));
        assert_eq!(calls, 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
