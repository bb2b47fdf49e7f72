//! `trainer sweep run`: the unfinished cells on this machine, `jobs` at a
//! time, each a child `trainer sweep cell` with its share of the cores and
//! its log in `logs/`. Ctrl-C stops the children (each resumes from its
//! latest checkpoint next time) and launches nothing more.

use std::fs::File;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};

use super::status::{cell_state, CellState};
use super::SweepDir;
use crate::progress::bar;

/// Runs every cell not yet done; returns how many were trained now.
pub fn run_local(sweep: &SweepDir, jobs: usize) -> Result<usize> {
    let jobs = jobs.max(1);
    let todo = undone(sweep);
    let total = sweep.sweep.cells.len();
    eprintln!("sweep {}: {} of {total} cells to run, {jobs} at a time", sweep.root.display(), todo.len());
    if todo.is_empty() {
        return Ok(0);
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = (cores / jobs).max(1);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).context("installing the Ctrl-C handler")?;
    std::fs::create_dir_all(sweep.logs_dir())?;
    let exe = std::env::current_exe().context("finding the trainer binary")?;
    let pb = bar(todo.len() as u64, "cells");
    let (mut queue, mut running, mut failed) = (todo.into_iter(), Vec::<(usize, Child)>::new(), vec![]);
    let mut trained = 0;
    loop {
        while running.len() < jobs && !stop.load(Ordering::SeqCst) {
            let Some(index) = queue.next() else { break };
            let log = File::create(sweep.logs_dir().join(format!("cell-{index:03}.log")))?;
            let child = Command::new(&exe)
                .args(["sweep", "cell"])
                .arg(&sweep.root)
                .args(["--index", &index.to_string()])
                .env("RAYON_NUM_THREADS", threads.to_string())
                .stdin(Stdio::null())
                .stdout(log.try_clone()?)
                .stderr(log)
                .spawn()
                .context("starting a cell")?;
            running.push((index, child));
        }
        if stop.load(Ordering::SeqCst) {
            for (_, child) in &mut running {
                let _ = child.kill();
                let _ = child.wait();
            }
            pb.abandon();
            bail!("stopped; run `trainer sweep run` again to finish (interrupted cells resume from their checkpoints)");
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
        let mut still = vec![];
        for (index, mut child) in running {
            match child.try_wait()? {
                None => still.push((index, child)),
                Some(status) => {
                    pb.inc(1);
                    match status.success() {
                        true => trained += 1,
                        false => failed.push(index),
                    }
                    pb.set_message(format!("{} failed", failed.len()));
                }
            }
        }
        running = still;
    }
    pb.finish_and_clear();
    if !failed.is_empty() {
        bail!("cells {failed:?} failed: see `trainer sweep status` and {}", sweep.logs_dir().display());
    }
    let undone = undone(sweep);
    if !undone.is_empty() {
        bail!("cells {undone:?} are not done (another process may be running them): see `trainer sweep status`");
    }
    Ok(trained)
}

/// The cells not done yet, by index.
fn undone(sweep: &SweepDir) -> Vec<usize> {
    let cells = sweep.sweep.cells.iter();
    cells.filter(|c| !matches!(cell_state(sweep, c), CellState::Done { .. })).map(|c| c.index).collect()
}
