//! `trainer sweep status`: where each cell stands.

use dqrm_shared::metrics::MetricRecord;

use super::cell::{holder, CellLock, FAILED_FILE};
use super::{Cell, SweepDir};
use crate::rundir::{self, RunDir};

/// A cell's state.
#[derive(Clone, Debug, PartialEq)]
pub enum CellState {
    /// Not started, or stopped before its end and not running now.
    Pending,
    /// A process holds its lock.
    Running {
        holder: String,
    },
    Done {
        success_rate: f64,
    },
    /// Its last try failed, with the error.
    Failed {
        error: String,
    },
}

pub fn cell_state(sweep: &SweepDir, cell: &Cell) -> CellState {
    let root = sweep.cell_root(cell);
    if CellLock::is_held(&root) {
        return CellState::Running { holder: holder(&root) };
    }
    let run = rundir::is_run(&root).then(|| RunDir { root: root.clone() });
    if let Some(result) = run.as_ref().and_then(|r| r.read_result().ok().flatten()) {
        return CellState::Done { success_rate: result.success_rate };
    }
    match std::fs::read_to_string(root.join(FAILED_FILE)) {
        Ok(error) => CellState::Failed { error: error.trim().to_string() },
        Err(_) => CellState::Pending,
    }
}

/// The status table, one row per cell.
pub fn table(sweep: &SweepDir) -> String {
    let mut out = String::from("| cell | name | state | batch steps | last greedy success |\n|---|---|---|---|---|\n");
    let mut counts = [0usize; 4];
    for cell in &sweep.sweep.cells {
        let state = cell_state(sweep, cell);
        let records = RunDir { root: sweep.cell_root(cell) }.read_metrics().unwrap_or_default();
        let steps = records.last().map_or(0, |r| r.at.batch_step);
        let success = records.iter().rev().find_map(MetricRecord::eval).map(|e| e.success_rate);
        let (label, k) = match &state {
            CellState::Pending => ("pending".to_string(), 0),
            CellState::Running { holder } => (format!("running ({holder})"), 1),
            CellState::Done { .. } => ("done".to_string(), 2),
            CellState::Failed { error } => (format!("failed: {}", error.lines().next().unwrap_or("")), 3),
        };
        counts[k] += 1;
        let success = success.map_or("-".to_string(), |s| format!("{:.0}%", 100.0 * s));
        let budget = cell.config.optim.batch_steps;
        out.push_str(&format!("| {} | {} | {label} | {steps}/{budget} | {success} |\n", cell.index, cell.name));
    }
    let [pending, running, done, failed] = counts;
    out.push_str(&format!("\n{done} done, {running} running, {pending} pending, {failed} failed\n"));
    out
}
