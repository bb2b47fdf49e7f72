//! A run on disk, owned here: `<runs>/<task>__<variant>__<seed>__<time>/`
//! with `config.json`, `rm.json`, `metrics.jsonl`, `episodes/`,
//! `checkpoints/step-<n>/` and `latest`. Training, evaluation, `compare`,
//! sweeps and the lab server read and write run folders only through this
//! module: its names, [`is_run`], [`list`], the config file
//! ([`config_file`]), the metrics ([`metrics`]), checkpoints
//! ([`checkpoints`]) and their re-evaluations on more test seeds
//! ([`reeval`], in `reeval/`).
//!
//! Every file is written atomically (temporary file, fsync, rename); a
//! checkpoint folder appears whole or not at all; `metrics.jsonl` is
//! appended a line at a time (a reader skips a last line without its
//! newline).

pub mod checkpoints;
pub mod config_file;
pub mod metrics;
pub mod reeval;

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dqrm_shared::episode::{to_jsonl, Episode};

pub use checkpoints::{checkpoint_name, is_checkpoint_name, CheckpointDir, CheckpointFiles};

use crate::config::TrainConfig;
use crate::files::write_atomic;

pub use dqrm_shared::run_files::{
    CHECKPOINTS_DIR, CONFIG_FILE, EPISODES_DIR, LATEST_FILE, METRICS_FILE, RESULT_FILE, RM_FILE,
};

/// Whether `path` is a run folder: a folder with a `config.json`.
pub fn is_run(path: &Path) -> bool {
    path.join(CONFIG_FILE).is_file()
}

/// Where a run folder's name comes from: a run of `trainer train` (its
/// UTC start time) or a sweep's cell (its index and the axes' values).
pub enum NameOf<'a> {
    Started(&'a str),
    Cell(usize, &'a [(String, String)]),
}

/// The one scheme of run folder names: `<task>__<variant>__s<seed>__<UTC
/// time>` for a run, `c<index>__<task>__<variant>__s<seed>[__<field>-<value>…]`
/// for a cell (sorted like the cells), in the characters and length the
/// lab server accepts.
pub fn run_name(config: &TrainConfig, of: NameOf) -> String {
    let base = format!("{}__{}__s{}", config.setup.task, config.setup.variant, config.setup.seed);
    let name = match of {
        NameOf::Started(stamp) => format!("{base}__{stamp}"),
        NameOf::Cell(index, axes) => {
            let extra: String = axes.iter().map(|(k, v)| format!("__{k}-{v}")).collect();
            format!("c{index:03}__{base}{extra}")
        }
    };
    let safe = name.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') { c } else { '_' });
    safe.take(dqrm_shared::api::MAX_NAME_LEN).collect()
}

#[derive(Clone, Debug)]
pub struct RunDir {
    pub root: PathBuf,
}

impl RunDir {
    /// A new run folder under `base`, named after the config and the time,
    /// with the config in it.
    pub fn create(base: &Path, config: &TrainConfig) -> Result<Self> {
        let run = Self::create_named(base, &run_name(config, NameOf::Started(&utc_stamp())))?;
        // A run folder is one with its config: listed from now on.
        run.write_config(config)?;
        Ok(run)
    }

    /// A new, empty run folder `base/name` (an existing one is an error).
    pub fn create_named(base: &Path, name: &str) -> Result<Self> {
        let root = base.join(name);
        if root.exists() {
            bail!("{} already exists", root.display());
        }
        fs::create_dir_all(root.join(CHECKPOINTS_DIR)).with_context(|| format!("creating {}", root.display()))?;
        fs::create_dir_all(root.join(EPISODES_DIR))?;
        Ok(Self { root })
    }

    /// The folder `root` made ready for a run from the start: created if
    /// missing, and emptied of what an earlier start that never reached a
    /// checkpoint left (files that are not the run's, like a sweep's lock,
    /// stay).
    pub fn fresh(root: &Path) -> Result<Self> {
        for name in [CONFIG_FILE, RM_FILE, METRICS_FILE, LATEST_FILE, RESULT_FILE] {
            match fs::remove_file(root.join(name)) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e.into()),
                _ => {}
            }
        }
        for dir in [CHECKPOINTS_DIR, EPISODES_DIR] {
            match fs::remove_dir_all(root.join(dir)) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e.into()),
                _ => {}
            }
            fs::create_dir_all(root.join(dir)).with_context(|| format!("creating {}", root.join(dir).display()))?;
        }
        match fs::remove_dir_all(root.join(reeval::REEVAL_DIR)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e.into()),
            _ => {}
        }
        Ok(Self { root: root.to_path_buf() })
    }

    /// An existing run folder.
    pub fn open(root: &Path) -> Result<Self> {
        if !is_run(root) {
            bail!("{} is not a run folder (no {CONFIG_FILE})", root.display());
        }
        Ok(Self { root: root.to_path_buf() })
    }

    pub fn config_path(&self) -> PathBuf {
        self.root.join(CONFIG_FILE)
    }

    pub fn rm_path(&self) -> PathBuf {
        self.root.join(RM_FILE)
    }

    pub fn metrics_path(&self) -> PathBuf {
        self.root.join(METRICS_FILE)
    }

    /// Whether the run has written no metric record yet.
    pub fn never_recorded(&self) -> bool {
        fs::metadata(self.metrics_path()).map_or(true, |m| m.len() == 0)
    }

    pub fn episodes_dir(&self) -> PathBuf {
        self.root.join(EPISODES_DIR)
    }

    /// The folder of the checkpoint folders.
    pub fn checkpoints_dir(&self) -> PathBuf {
        self.root.join(CHECKPOINTS_DIR)
    }

    pub fn read_config(&self) -> Result<TrainConfig> {
        config_file::read(&self.config_path())
    }

    pub fn write_config(&self, config: &TrainConfig) -> Result<()> {
        config_file::write(&self.config_path(), config)
    }

    pub fn write_rm(&self, json: &str) -> Result<()> {
        write_atomic(&self.rm_path(), json.as_bytes())
    }

    /// Writes `episodes/<name>`.
    pub fn write_episodes(&self, name: &str, episodes: &[Episode]) -> Result<()> {
        write_atomic(&self.episodes_dir().join(name), to_jsonl(episodes).as_bytes())
    }

    /// Records that the run reached its budget.
    pub fn write_result(&self, result: &RunResult) -> Result<()> {
        let json = serde_json::to_string_pretty(result)?;
        write_atomic(&self.root.join(RESULT_FILE), json.as_bytes())
    }

    /// What the run ended with, once it has.
    pub fn read_result(&self) -> Result<Option<RunResult>> {
        let path = self.root.join(RESULT_FILE);
        match fs::read_to_string(&path) {
            Ok(text) => Ok(Some(serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()))?)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
        }
    }

    /// Writes a file of the run's own (a plot, a summary) at its top level.
    pub fn write_file(&self, name: &str, bytes: &[u8]) -> Result<()> {
        write_atomic(&self.root.join(name), bytes)
    }
}

/// `result.json`: the run's end.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunResult {
    pub batch_steps: u64,
    pub episodes: u64,
    pub env_steps: u64,
    /// Greedy success of the last evaluation, on held-out test seeds.
    pub success_rate: f64,
    pub mean_return: f64,
    /// Seconds of the last start (or resume) to the end.
    pub wall_s: f64,
}

/// One entry of a folder of runs: a run whose config reads, or why not.
pub struct Listed {
    pub name: String,
    pub run: std::result::Result<(RunDir, TrainConfig), String>,
}

/// The run folders directly under `base` (folders with a `config.json`),
/// by name; a run whose config does not read is listed with the reason.
/// Symbolic links are not followed. A missing `base` holds no runs.
pub fn list(base: &Path) -> Result<Vec<Listed>> {
    let entries = match fs::read_dir(base) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
        Err(e) => return Err(e).with_context(|| format!("reading {}", base.display())),
    };
    let mut out = vec![];
    for entry in entries.flatten() {
        let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
        if !is_dir || !is_run(&entry.path()) {
            continue;
        }
        let name = entry.file_name().to_string_lossy().into_owned();
        let run = RunDir { root: entry.path() };
        let read = run
            .read_config()
            .map(|c| (run, c))
            .map_err(|e| format!("{e:#}").replace(&format!("{}/", base.display()), ""));
        out.push(Listed { name, run: read });
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(out)
}

/// The runs `paths` name, in order: each path a run folder, or a folder of
/// run folders (a sweep folder is one). A run whose config does not read
/// is an error, as is a path that holds no run.
pub fn runs_in(paths: &[PathBuf]) -> Result<Vec<RunDir>> {
    let mut out = vec![];
    for path in paths {
        if is_run(path) {
            out.push(RunDir::open(path)?);
            continue;
        }
        if !path.is_dir() {
            bail!("{} is neither a run folder nor a folder of runs", path.display());
        }
        for listed in list(path)? {
            let (run, _) = listed.run.map_err(anyhow::Error::msg).with_context(|| format!("run {}", listed.name))?;
            out.push(run);
        }
    }
    if out.is_empty() {
        bail!("no run folders (with {CONFIG_FILE}) in {paths:?}");
    }
    Ok(out)
}

/// `YYYYmmdd-HHMMSS` in UTC.
pub fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Howard Hinnant's days-to-civil.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}{m:02}{d:02}-{:02}{:02}{:02}", rem / 3600, rem % 3600 / 60, rem % 60)
}
