//! One cell of a sweep, idempotent: a finished cell does nothing, an
//! interrupted one resumes from its latest checkpoint, and of two processes
//! given the same cell only one trains it. The lock is an advisory lock on
//! `<cell>/lock` (flock), so it is taken atomically and the kernel drops it
//! when its holder exits, however it exits: it is broken exactly when its
//! holder is gone.

use std::fs::{self, File, OpenOptions, TryLockError};
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};

use super::{threads_text, SweepDir};
use crate::rundir::{self, RunDir};
use crate::train::run::train;

pub const LOCK_FILE: &str = "lock";
/// Written when a cell's training fails: the error, for `sweep status`.
pub const FAILED_FILE: &str = "failed.txt";

/// A held cell lock; released on drop (or when the process ends).
pub struct CellLock {
    _file: File,
}

/// Who holds a cell, as its lock file says.
pub fn holder(cell_root: &Path) -> String {
    fs::read_to_string(cell_root.join(LOCK_FILE)).map(|s| s.trim().to_string()).unwrap_or_default()
}

impl CellLock {
    /// Takes the lock of the cell folder `root` (created if missing), or
    /// `None` when another process holds it.
    pub fn try_take(root: &Path) -> Result<Option<Self>> {
        fs::create_dir_all(root).with_context(|| format!("creating {}", root.display()))?;
        let path = root.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        // A moment of patience: `is_held` (a status probe) takes the lock
        // shared for an instant.
        for attempt in 0.. {
            match file.try_lock() {
                Ok(()) => break,
                Err(TryLockError::WouldBlock) if attempt < 10 => {
                    std::thread::sleep(std::time::Duration::from_millis(100))
                }
                Err(TryLockError::WouldBlock) => return Ok(None),
                Err(TryLockError::Error(e)) => return Err(e).with_context(|| format!("locking {}", path.display())),
            }
        }
        let host = fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
        file.set_len(0)?;
        file.write_all(format!("pid {} on {}\n", std::process::id(), host.trim()).as_bytes())?;
        Ok(Some(Self { _file: file }))
    }

    /// Whether some process holds the lock of `root` now.
    pub fn is_held(root: &Path) -> bool {
        let Ok(file) = File::open(root.join(LOCK_FILE)) else { return false };
        matches!(file.try_lock_shared(), Err(TryLockError::WouldBlock))
    }
}

/// What `sweep cell` did.
#[derive(Debug, PartialEq, Eq)]
pub enum Outcome {
    /// It had finished before.
    AlreadyDone,
    /// Another process holds it (its lock says who).
    Busy(String),
    /// Trained it to the end (from the start, or resumed).
    Trained { resumed: bool },
}

/// Runs cell `index` of the sweep to its end.
pub fn run_cell(sweep: &SweepDir, index: usize) -> Result<Outcome> {
    let cell = sweep.sweep.cell(index)?;
    let root = sweep.cell_root(cell);
    let Some(_lock) = CellLock::try_take(&root)? else { return Ok(Outcome::Busy(holder(&root))) };
    if rundir::is_run(&root) && RunDir::open(&root)?.read_result()?.is_some() {
        return Ok(Outcome::AlreadyDone);
    }
    // A `latest` that does not name a checkpoint is an error to look at,
    // never a reason to start over (that would delete the checkpoints).
    let resumable = rundir::is_run(&root) && RunDir::open(&root)?.latest()?.is_some();
    let run = match resumable {
        true => RunDir::open(&root)?,
        false => RunDir::fresh(&root)?,
    };
    let what = if resumable { "resuming" } else { "starting" };
    eprintln!("cell {index} ({}): {what}, {}", cell.name, threads_text(rayon::current_num_threads()));
    match train(&cell.config, &run, resumable) {
        Ok(_) => {
            let _ = fs::remove_file(root.join(FAILED_FILE));
            Ok(Outcome::Trained { resumed: resumable })
        }
        Err(e) => {
            let _ = crate::files::write_atomic(&root.join(FAILED_FILE), format!("{e:#}\n").as_bytes());
            Err(e.context(format!("cell {index} ({})", cell.name)))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_lock_is_taken_once_and_freed_with_its_holder() {
        let root = std::env::temp_dir().join(format!("dqrm-lock-{}", std::process::id()));
        let _ = fs::remove_dir_all(&root);
        let first = CellLock::try_take(&root).expect("lockable").expect("free");
        assert!(CellLock::is_held(&root));
        assert!(CellLock::try_take(&root).expect("lockable").is_none(), "held once");
        assert!(holder(&root).starts_with(&format!("pid {} on", std::process::id())));
        drop(first);
        assert!(!CellLock::is_held(&root));
        assert!(CellLock::try_take(&root).expect("lockable").is_some(), "free again once its holder is gone");
        let _ = fs::remove_dir_all(&root);
    }
}
