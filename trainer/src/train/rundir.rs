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
pub const CHECKPOINTS_DIR: &str = "checkpoints";

/// The folder name of the checkpoint saved at `batch_steps`.
pub fn checkpoint_name(batch_steps: u64) -> String {
    format!("step-{batch_steps}")
}

/// Whether `name` is a checkpoint folder's name (`step-<batch steps>`); a
/// folder being written (`.step-<n>.<pid>.tmp`) is not.
pub fn is_checkpoint_name(name: &str) -> bool {
    name.strip_prefix("step-").is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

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
        fs::create_dir_all(root.join(CHECKPOINTS_DIR)).with_context(|| format!("creating {}", root.display()))?;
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

    /// The folder of the checkpoint folders.
    pub fn checkpoints(&self) -> PathBuf {
        self.root.join(CHECKPOINTS_DIR)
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

    /// Rewinds `metrics.jsonl` to a checkpoint before a resume: keeps the
    /// complete records at or before its batch step and episode, and drops
    /// what came after (the resumed run logs it again) and a last line a
    /// crash cut short. Rewritten atomically.
    pub fn rewind_metrics(&self, batch_steps: u64, episodes: u64) -> Result<()> {
        let path = self.root.join(METRICS_FILE);
        let Ok(text) = fs::read_to_string(&path) else { return Ok(()) };
        let before = |l: &str| {
            let Ok(v) = serde_json::from_str::<serde_json::Value>(l) else { return false };
            let at = |k: &str| v.get(k).and_then(serde_json::Value::as_u64).unwrap_or(u64::MAX);
            at("batch_step") <= batch_steps && at("episode") <= episodes
        };
        let complete = text.rsplit_once('\n').map_or("", |(lines, _)| lines);
        let kept: String = complete.lines().filter(|l| before(l)).map(|l| format!("{l}\n")).collect();
        write_atomic(&path, kept.as_bytes())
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
        let name = checkpoint_name(meta.batch_steps);
        let dir = self.checkpoints();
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
        let dir = self.checkpoints().join(&name);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rewinding_metrics_keeps_what_the_checkpoint_saw_and_drops_a_cut_line() {
        let root = std::env::temp_dir().join(format!("dqrm-rewind-{}", std::process::id()));
        fs::create_dir_all(&root).expect("temp folder");
        let run = RunDir { root: root.clone() };
        let lines = [
            r#"{"batch_step":1,"episode":0,"losses/td":0.5}"#,
            r#"{"batch_step":1,"episode":1,"charts/episode_return":-0.1}"#,
            r#"{"batch_step":2,"episode":1,"losses/td":0.4}"#,
            r#"{"batch_step":2,"episode":2,"charts/episode_return":0.0}"#,
        ];
        let text = format!("{}\n{{\"batch_step\":2,\"epi", lines.join("\n"));
        fs::write(root.join(METRICS_FILE), text).expect("metrics");
        run.rewind_metrics(1, 1).expect("rewind");
        let kept = fs::read_to_string(root.join(METRICS_FILE)).expect("metrics");
        assert_eq!(kept, format!("{}\n{}\n", lines[0], lines[1]));
        let _ = fs::remove_dir_all(&root);
    }
}
