//! Sweeps: many training runs as one folder. `sweeps/NAME/sweep.json`
//! lists the cells (each a full `TrainConfig`); each cell trains into the
//! run folder `sweeps/NAME/<cell name>/` (so `trainer serve --runs-dir
//! sweeps/NAME` lists them like any runs) through `crate::rundir`. A cell
//! is run by `trainer sweep cell` ([`cell`]), locally many at a time
//! ([`local`]) or as a Slurm job array ([`slurm`]); [`status`] says where
//! each stands.

pub mod cell;
pub mod local;
pub mod slurm;
pub mod spec;
pub mod status;

#[cfg(test)]
mod migrated_tests;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

pub use spec::{Cell, Spec};

use crate::files::write_atomic;

/// The `format` field of every `sweep.json`.
pub const SWEEP_FORMAT: &str = "dqrm-sweep";
/// The current version; readers accept every version up to it.
pub const SWEEP_VERSION: u32 = 1;
pub const SWEEP_FILE: &str = "sweep.json";
/// Per-cell logs of local and Slurm runs.
pub const LOGS_DIR: &str = "logs";

/// `sweep.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    pub format: String,
    pub version: u32,
    pub spec: Spec,
    pub cells: Vec<Cell>,
}

impl Sweep {
    pub fn new(spec: Spec) -> Result<Self> {
        let cells = spec.cells()?;
        Ok(Self { format: SWEEP_FORMAT.into(), version: SWEEP_VERSION, spec, cells })
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a sweep should always serialise")
    }

    pub fn from_json(text: &str) -> Result<Self> {
        let sweep: Self = serde_json::from_str(text).context("not a valid sweep.json")?;
        if sweep.format != SWEEP_FORMAT {
            bail!("format {:?} is not {SWEEP_FORMAT:?}", sweep.format);
        }
        if sweep.version == 0 || sweep.version > SWEEP_VERSION {
            bail!("sweep version {} is newer than this trainer reads ({SWEEP_VERSION})", sweep.version);
        }
        Ok(sweep)
    }

    pub fn cell(&self, index: usize) -> Result<&Cell> {
        self.cells
            .get(index)
            .with_context(|| format!("no cell {index}: the sweep has {} (0..{})", self.cells.len(), self.cells.len()))
    }
}

/// A sweep folder.
#[derive(Clone, Debug)]
pub struct SweepDir {
    pub root: PathBuf,
    pub sweep: Sweep,
}

impl SweepDir {
    /// Writes `sweep.json` of `spec` into `root`. Planning the same cells
    /// again is a no-op; other cells over an existing sweep are an error.
    pub fn plan(root: &Path, spec: Spec) -> Result<Self> {
        let sweep = Sweep::new(spec)?;
        let path = root.join(SWEEP_FILE);
        if path.exists() {
            let existing = Self::open(root)?;
            if existing.sweep.cells != sweep.cells {
                bail!("{} already holds another sweep; plan into a new folder", root.display());
            }
            return Ok(existing);
        }
        write_atomic(&path, sweep.to_json().as_bytes())?;
        Ok(Self { root: root.to_path_buf(), sweep })
    }

    pub fn open(root: &Path) -> Result<Self> {
        let path = root.join(SWEEP_FILE);
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!("{} is not a sweep folder (no {SWEEP_FILE}; make one with `trainer sweep plan`)", root.display())
        })?;
        let sweep = Sweep::from_json(&text).with_context(|| format!("reading {}", path.display()))?;
        Ok(Self { root: root.to_path_buf(), sweep })
    }

    /// The run folder of cell `index`.
    pub fn cell_root(&self, cell: &Cell) -> PathBuf {
        self.root.join(&cell.name)
    }

    pub fn logs_dir(&self) -> PathBuf {
        self.root.join(LOGS_DIR)
    }
}

/// "1 thread", "2 threads": how sweep messages and cell logs say a cell's
/// thread count.
pub(crate) fn threads_text(threads: usize) -> String {
    format!("{threads} thread{}", if threads == 1 { "" } else { "s" })
}
