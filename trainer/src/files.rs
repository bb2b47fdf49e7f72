//! File IO for the trainer: atomic writes and episode files.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result};
use dqrm_shared::episode::{parse_jsonl, Episode};

/// Writes `bytes` to `path` atomically: a temporary file in the same folder,
/// fsync, then rename, so readers see the old file or the new one, never a
/// part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let (dir, tmp) = write_temp(path, bytes)?;
    let result = fs::rename(&tmp, path);
    finish(&dir, &tmp, result.map(|_| ())).with_context(|| format!("writing {}", path.display()))
}

/// Like [`write_atomic`], but never replaces an existing file: returns
/// `false` (and writes nothing) when `path` already exists. The file is
/// published by a hard link, which fails rather than overwrites, so of
/// concurrent writers of one name exactly one creates it.
pub fn write_new(path: &Path, bytes: &[u8]) -> Result<bool> {
    let (dir, tmp) = write_temp(path, bytes)?;
    let created = match fs::hard_link(&tmp, path) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(e),
    };
    let _ = fs::remove_file(&tmp);
    finish(&dir, &tmp, created).with_context(|| format!("writing {}", path.display()))
}

/// Writes and fsyncs a temporary file beside `path`, under a name unique
/// per call and unguessable ([`create_temp`]).
fn write_temp(path: &Path, bytes: &[u8]) -> Result<(PathBuf, PathBuf)> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
    fs::create_dir_all(&dir).with_context(|| format!("creating folder {}", dir.display()))?;
    let name = path.file_name().with_context(|| format!("{} has no file name", path.display()))?;
    let (tmp, mut file) = create_temp(&dir, &name.to_string_lossy())?;
    let written = file.write_all(bytes).and_then(|_| file.sync_all());
    if let Err(e) = written {
        let _ = fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("writing {}", tmp.display()));
    }
    Ok((dir, tmp))
}

/// Creates a temporary file that did not exist before (`create_new`: no
/// file or link someone else placed at the name is ever opened), under a
/// name no one can guess: process id, a counter and a per-process random
/// number.
fn create_temp(dir: &Path, name: &str) -> Result<(PathBuf, fs::File)> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    static SALT: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    let salt = *SALT.get_or_init(|| {
        use std::hash::{BuildHasher, Hasher};
        std::collections::hash_map::RandomState::new().build_hasher().finish()
    });
    for _ in 0..16 {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{name}.{}.{salt:016x}.{n}.tmp", std::process::id()));
        match fs::OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(file) => return Ok((tmp, file)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e).with_context(|| format!("creating {}", tmp.display())),
        }
    }
    anyhow::bail!("could not create a temporary file in {} (16 names taken)", dir.display())
}

/// Persists the folder entry (not every platform allows it) or removes the
/// temporary file after a failure.
fn finish<T>(dir: &Path, tmp: &Path, result: std::io::Result<T>) -> Result<T> {
    match result {
        Ok(v) => {
            if let Ok(d) = fs::File::open(dir) {
                let _ = d.sync_all();
            }
            Ok(v)
        }
        Err(e) => {
            let _ = fs::remove_file(tmp);
            Err(e.into())
        }
    }
}

/// Refuses `path` if it is, or passes through, a symbolic link below
/// `root`, so a server serves only what is inside its folders. A part that
/// does not exist ends the check (the caller reports it missing).
pub fn no_links_below(root: &Path, path: &Path) -> std::io::Result<()> {
    let inside = path.strip_prefix(root).map_err(|_| {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{} is outside its folder", path.display()))
    })?;
    let mut at = root.to_path_buf();
    for part in inside.components() {
        at.push(part);
        match fs::symlink_metadata(&at) {
            Ok(meta) if meta.file_type().is_symlink() => {
                let name = inside.display();
                return Err(std::io::Error::other(format!(
                    "{name} is a symbolic link, which the lab server does not follow"
                )));
            }
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Expands folders among `paths` into their `*.jsonl` files (sorted, hidden
/// files skipped), so `--demos-from demos/` reads every demonstration saved
/// there; files are kept as given.
pub fn episode_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = vec![];
    for path in paths {
        if !path.is_dir() {
            out.push(path.clone());
            continue;
        }
        let mut files = vec![];
        for entry in fs::read_dir(path).with_context(|| format!("reading folder {}", path.display()))? {
            let p = entry?.path();
            let visible = p.file_name().is_some_and(|n| !n.to_string_lossy().starts_with('.'));
            if visible && p.extension().is_some_and(|e| e == "jsonl") && p.is_file() {
                files.push(p);
            }
        }
        if files.is_empty() {
            anyhow::bail!("{} holds no .jsonl episode files", path.display());
        }
        files.sort();
        out.extend(files);
    }
    Ok(out)
}

/// Reads a JSON Lines episode file.
pub fn read_episodes(path: &Path) -> Result<Vec<Episode>> {
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse_jsonl(&text).with_context(|| format!("{} is not a valid episode file", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dqrm-files-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).expect("temp dir");
        dir
    }

    /// Regression: the temporary name was `.<name>.<pid>.tmp`, so threads
    /// writing one file shared a temporary file and could publish a mix of
    /// two writes or fail to rename a file another thread had moved.
    #[test]
    fn concurrent_atomic_writes_of_one_file_never_mix_or_fail() {
        let dir = tmp_dir("atomic");
        let path = dir.join("shared.json");
        let contents: Vec<Vec<u8>> = (0..8u8).map(|i| vec![b'a' + i; 64 * 1024]).collect();
        std::thread::scope(|s| {
            for c in &contents {
                let path = &path;
                s.spawn(move || {
                    for _ in 0..20 {
                        write_atomic(path, c).expect("every write succeeds");
                    }
                });
            }
        });
        let last = fs::read(&path).expect("the file exists");
        assert!(contents.contains(&last), "the file is one whole write");
        let left: Vec<_> = fs::read_dir(&dir).expect("dir").filter_map(|e| e.ok()).collect();
        assert_eq!(left.len(), 1, "no temporary files remain: {left:?}");
    }

    #[test]
    fn write_new_creates_once_and_never_overwrites() {
        let dir = tmp_dir("new");
        let path = dir.join("demo.jsonl");
        let created: Vec<bool> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8).map(|_| s.spawn(|| write_new(&path, b"first").expect("write"))).collect();
            handles.into_iter().map(|h| h.join().expect("thread")).collect()
        });
        assert_eq!(created.iter().filter(|c| **c).count(), 1);
        assert!(!write_new(&path, b"second").expect("write"));
        assert_eq!(fs::read(&path).expect("read"), b"first");
        assert_eq!(fs::read_dir(&dir).expect("dir").count(), 1, "no temporary files remain");
    }

    #[test]
    fn episode_files_expands_folders_in_order() {
        let dir = tmp_dir("expand");
        for f in ["b.jsonl", "a.jsonl", ".a.jsonl.1.tmp", "notes.txt"] {
            fs::write(dir.join(f), "").expect("write");
        }
        let single = dir.join("notes.txt");
        let files = episode_files(&[dir.clone(), single.clone()]).expect("expands");
        assert_eq!(files, vec![dir.join("a.jsonl"), dir.join("b.jsonl"), single]);
        let empty = tmp_dir("expand-empty");
        let err = episode_files(&[empty]).expect_err("an empty folder is an error");
        assert!(err.to_string().contains("holds no .jsonl episode files"), "{err}");
    }
}
