//! A run on disk: `runs/<task>__<variant>__<seed>__<time>/` with
//! `config.json`, `rm.json`, `metrics.jsonl`, `episodes/`,
//! `checkpoints/step-<n>/` and `latest`. Every file is written atomically
//! (temporary file, fsync, rename); a checkpoint folder appears whole or not
//! at all; `metrics.jsonl` is appended a line at a time (a reader skips a
//! last line without its newline).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dqrm_shared::episode::{to_jsonl, Episode};
use dqrm_shared::net::checkpoint::{CheckpointMeta, META_FILE, WEIGHTS_FILE};

use super::config::TrainConfig;
use crate::files::write_atomic;

pub const CONFIG_FILE: &str = "config.json";
pub const RM_FILE: &str = "rm.json";
pub const METRICS_FILE: &str = "metrics.jsonl";
pub const LATEST_FILE: &str = "latest";
pub const OPTIMIZER_FILE: &str = "optimizer.bpk";

pub struct RunDir {
    pub root: PathBuf,
}

impl RunDir {
    /// A new run folder under `base`, named after the config and the time.
    pub fn create(base: &Path, config: &TrainConfig) -> Result<Self> {
        let name = format!("{}__{}__{}__{}", config.task, config.variant, config.seed, utc_stamp());
        let root = base.join(name);
        if root.exists() {
            bail!("{} already exists", root.display());
        }
        fs::create_dir_all(root.join("checkpoints")).with_context(|| format!("creating {}", root.display()))?;
        fs::create_dir_all(root.join("episodes"))?;
        Ok(Self { root })
    }

    /// An existing run folder.
    pub fn open(root: &Path) -> Result<Self> {
        if !root.join(CONFIG_FILE).is_file() {
            bail!("{} is not a run folder (no {CONFIG_FILE})", root.display());
        }
        Ok(Self { root: root.to_path_buf() })
    }

    pub fn write_json(&self, name: &str, json: &str) -> Result<()> {
        write_atomic(&self.root.join(name), json.as_bytes())
    }

    pub fn read_config(&self) -> Result<TrainConfig> {
        let path = self.root.join(CONFIG_FILE);
        let text = fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} is not a valid run config", path.display()))
    }

    /// Appends one metrics record (a JSON object) as a line.
    pub fn append_metrics(&self, record: &serde_json::Value) -> Result<()> {
        let path = self.root.join(METRICS_FILE);
        let mut f = fs::OpenOptions::new().create(true).append(true).open(&path)?;
        f.write_all(format!("{record}\n").as_bytes())?;
        f.sync_data().with_context(|| format!("appending to {}", path.display()))
    }

    pub fn write_episodes(&self, name: &str, episodes: &[Episode]) -> Result<()> {
        write_atomic(&self.root.join("episodes").join(name), to_jsonl(episodes).as_bytes())
    }

    /// Writes `checkpoints/step-<n>/` whole (a temporary folder renamed into
    /// place), then points `latest` at it. Returns its name.
    pub fn save_checkpoint(
        &self,
        meta: &CheckpointMeta,
        weights: &[u8],
        optimizer: &[u8],
        config: &TrainConfig,
    ) -> Result<String> {
        let name = format!("step-{}", meta.batch_steps);
        let dir = self.root.join("checkpoints");
        let final_dir = dir.join(&name);
        if !final_dir.exists() {
            let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
            let _ = fs::remove_dir_all(&tmp);
            fs::create_dir_all(&tmp)?;
            write_atomic(&tmp.join(META_FILE), meta.to_json().as_bytes())?;
            write_atomic(&tmp.join(WEIGHTS_FILE), weights)?;
            write_atomic(&tmp.join(OPTIMIZER_FILE), optimizer)?;
            write_atomic(&tmp.join(CONFIG_FILE), serde_json::to_string_pretty(config)?.as_bytes())?;
            fs::rename(&tmp, &final_dir).with_context(|| format!("publishing {}", final_dir.display()))?;
        }
        write_atomic(&self.root.join(LATEST_FILE), name.as_bytes())?;
        Ok(name)
    }

    /// The checkpoint `latest` names, if any.
    pub fn latest(&self) -> Result<Option<PathBuf>> {
        let path = self.root.join(LATEST_FILE);
        if !path.exists() {
            return Ok(None);
        }
        let name = fs::read_to_string(&path)?.trim().to_string();
        let dir = self.root.join("checkpoints").join(&name);
        if name.is_empty() || name.contains(['/', '\\']) || !dir.is_dir() {
            bail!("{} names {name:?}, which is not a checkpoint of this run", path.display());
        }
        Ok(Some(dir))
    }
}

/// Reads a checkpoint folder: description and weights.
pub fn read_checkpoint(dir: &Path) -> Result<(CheckpointMeta, Vec<u8>)> {
    let meta_path = dir.join(META_FILE);
    let text = fs::read_to_string(&meta_path).with_context(|| format!("reading {}", meta_path.display()))?;
    let meta = CheckpointMeta::from_json(&text)
        .with_context(|| format!("{} is not a valid checkpoint", meta_path.display()))?;
    let weights =
        fs::read(dir.join(WEIGHTS_FILE)).with_context(|| format!("reading {}", dir.join(WEIGHTS_FILE).display()))?;
    Ok((meta, weights))
}

/// `YYYYmmdd-HHMMSS` in UTC.
fn utc_stamp() -> String {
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
