//! `trainer sweep run`: the unfinished cells of one or more sweeps on this
//! machine, as one queue `jobs` at a time (the sweeps in the order given),
//! each a child `trainer sweep cell` with its share of the cores and its log
//! in its sweep's `logs/`. A seed filter runs a sweep in parts, the same
//! seeds of every cell first. Ctrl-C stops the children (each resumes from
//! its latest checkpoint next time) and launches nothing more.

use std::fs::File;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};

use super::status::{cell_state, CellState};
use super::{threads_text, Cell, SweepDir};
use crate::progress::bar;

/// Which cells of a sweep to run: all, or those of some seeds.
#[derive(Debug)]
pub struct Selection {
    /// Only the cells whose training seed is one of these (all when `None`).
    pub seeds: Option<Vec<u64>>,
}

impl Selection {
    fn picks(&self, cell: &Cell) -> bool {
        self.seeds.as_ref().is_none_or(|seeds| seeds.contains(&cell.config.setup.seed))
    }
}

/// Runs every selected cell not yet done, of every sweep, as one queue,
/// `jobs` at a time with `threads` each (default: the cores shared out);
/// returns how many were trained now.
pub fn run_local(sweeps: &[SweepDir], selection: &Selection, jobs: usize, threads: Option<usize>) -> Result<usize> {
    let jobs = jobs.max(1);
    let mut todo = vec![];
    for (k, sweep) in sweeps.iter().enumerate() {
        let chosen = sweep.sweep.cells.iter().filter(|c| selection.picks(c)).count();
        let undone = undone(sweep, selection);
        let total = sweep.sweep.cells.len();
        let of = if chosen == total { String::new() } else { format!(" ({chosen} of its {total} chosen)") };
        eprintln!("sweep {}: {} of {chosen} cells to run{of}", sweep.root.display(), undone.len());
        todo.extend(undone.into_iter().map(|index| (k, index)));
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = threads.unwrap_or(cores / jobs).max(1);
    eprintln!("{} cells to run, {jobs} at a time, {} each", todo.len(), threads_text(threads));
    if todo.is_empty() {
        return Ok(0);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).context("installing the Ctrl-C handler")?;
    for sweep in sweeps {
        std::fs::create_dir_all(sweep.logs_dir())?;
    }
    let exe = std::env::current_exe().context("finding the trainer binary")?;
    let pb = bar(todo.len() as u64, "cells");
    let (mut queue, mut running, mut failed) = (todo.into_iter(), Vec::<((usize, usize), Child)>::new(), vec![]);
    let mut trained = 0;
    loop {
        while running.len() < jobs && !stop.load(Ordering::SeqCst) {
            let Some((k, index)) = queue.next() else { break };
            let sweep = &sweeps[k];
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
            running.push(((k, index), child));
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
        for (cell, mut child) in running {
            match child.try_wait()? {
                None => still.push((cell, child)),
                Some(status) => {
                    pb.inc(1);
                    match status.success() {
                        true => trained += 1,
                        false => failed.push(cell),
                    }
                    pb.set_message(format!("{} failed", failed.len()));
                }
            }
        }
        running = still;
    }
    pb.finish_and_clear();
    for (k, sweep) in sweeps.iter().enumerate() {
        let failed: Vec<usize> = failed.iter().filter(|(s, _)| *s == k).map(|(_, i)| *i).collect();
        if !failed.is_empty() {
            bail!(
                "cells {failed:?} of {} failed: see `trainer sweep status` and {}",
                sweep.root.display(),
                sweep.logs_dir().display()
            );
        }
        let undone = undone(sweep, selection);
        if !undone.is_empty() {
            bail!(
                "cells {undone:?} of {} are not done (another process may be running them): see `trainer sweep status`",
                sweep.root.display()
            );
        }
    }
    Ok(trained)
}

/// The selected cells not done yet, by index.
fn undone(sweep: &SweepDir, selection: &Selection) -> Vec<usize> {
    let cells = sweep.sweep.cells.iter().filter(|c| selection.picks(c));
    cells.filter(|c| !matches!(cell_state(sweep, c), CellState::Done { .. })).map(|c| c.index).collect()
}
