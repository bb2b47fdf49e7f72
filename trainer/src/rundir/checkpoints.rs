//! A run's checkpoints: `checkpoints/step-<n>/` (the description, the
//! weights, the optimizer state and the run's config), published whole by
//! a rename, and `latest` naming the newest. Loading one as a policy finds
//! a version 1 checkpoint's RM and masking where older trainers kept them.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dqrm_shared::metrics::success_curve;
use dqrm_shared::net::checkpoint::{CheckpointMeta, META_FILE, WEIGHTS_FILE};
use dqrm_shared::net::PolicySpec;
use dqrm_shared::rm::RewardMachine;

use super::{config_file, is_run, RunDir, CONFIG_FILE, LATEST_FILE, RM_FILE};
use crate::config::TrainConfig;
use crate::files::write_atomic;

/// The folder name of the checkpoint saved at `batch_steps`.
pub fn checkpoint_name(batch_steps: u64) -> String {
    format!("step-{batch_steps}")
}

/// Whether `name` is a checkpoint folder's name (`step-<batch steps>`); a
/// folder being written (`.step-<n>.<pid>.tmp`) is not.
pub fn is_checkpoint_name(name: &str) -> bool {
    name.strip_prefix("step-").is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

pub use dqrm_shared::run_files::{LOOP_STATE_FILE, ONLINE_FILE, OPTIMIZER_FILE, TARGET_FILE};

/// What a training run saves in a checkpoint.
pub struct CheckpointFiles {
    pub meta: CheckpointMeta,
    pub weights: Vec<u8>,
    pub optimizer: Vec<u8>,
    pub target: Option<Vec<u8>>,
    /// The online network, when the weights are its average.
    pub online: Option<Vec<u8>>,
    /// JSON.
    pub loop_state: String,
}

/// One checkpoint folder, and the run folder it belongs to (none for a
/// checkpoint folder that stands alone).
#[derive(Clone, Debug)]
pub struct CheckpointDir {
    pub dir: PathBuf,
    pub run: Option<RunDir>,
}

/// A published checkpoint of a run, with its description.
pub struct Listed {
    pub name: String,
    pub meta: CheckpointMeta,
}

impl RunDir {
    /// The checkpoint folder `name` of this run (which may not exist).
    pub fn checkpoint(&self, name: &str) -> CheckpointDir {
        CheckpointDir { dir: self.checkpoints_dir().join(name), run: Some(self.clone()) }
    }

    /// Writes `checkpoints/step-<n>/` whole (a temporary folder renamed into
    /// place), then points `latest` at it. Returns its name.
    pub fn save_checkpoint(&self, files: &CheckpointFiles, config: &TrainConfig) -> Result<String> {
        let CheckpointFiles { meta, weights, optimizer, target, online, loop_state } = files;
        let name = checkpoint_name(meta.batch_steps);
        let dir = self.checkpoints_dir();
        let final_dir = dir.join(&name);
        if !final_dir.exists() {
            let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
            // A leftover of a killed save is removed (a link, not followed);
            // the folder is then made new, never reused.
            let _ = fs::remove_dir_all(&tmp);
            fs::create_dir_all(&dir)?;
            fs::create_dir(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
            write_atomic(&tmp.join(META_FILE), meta.to_json().as_bytes())?;
            write_atomic(&tmp.join(WEIGHTS_FILE), weights)?;
            write_atomic(&tmp.join(OPTIMIZER_FILE), optimizer)?;
            write_atomic(&tmp.join(LOOP_STATE_FILE), loop_state.as_bytes())?;
            if let Some(target) = target {
                write_atomic(&tmp.join(TARGET_FILE), target)?;
            }
            if let Some(online) = online {
                write_atomic(&tmp.join(ONLINE_FILE), online)?;
            }
            config_file::write(&tmp.join(CONFIG_FILE), config)?;
            fs::rename(&tmp, &final_dir).with_context(|| format!("publishing {}", final_dir.display()))?;
            // The rename itself durable before `latest` names it.
            fs::File::open(&dir).and_then(|d| d.sync_all()).with_context(|| format!("syncing {}", dir.display()))?;
        }
        write_atomic(&self.root.join(LATEST_FILE), name.as_bytes())?;
        Ok(name)
    }

    /// The name `latest` holds, if any.
    pub fn latest_name(&self) -> Result<Option<String>> {
        let path = self.root.join(LATEST_FILE);
        if !path.exists() {
            return Ok(None);
        }
        let name = fs::read_to_string(&path)?.trim().to_string();
        if !is_checkpoint_name(&name) || !self.checkpoints_dir().join(&name).is_dir() {
            bail!("{} names {name:?}, which is not a checkpoint of this run", path.display());
        }
        Ok(Some(name))
    }

    /// The checkpoint `latest` names, if any.
    pub fn latest(&self) -> Result<Option<CheckpointDir>> {
        Ok(self.latest_name()?.map(|name| self.checkpoint(&name)))
    }

    /// The published checkpoints whose description parses, by batch steps
    /// (a folder being written is not one).
    pub fn list_checkpoints(&self) -> Result<Vec<Listed>> {
        let entries = match fs::read_dir(self.checkpoints_dir()) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
            Err(e) => return Err(e.into()),
        };
        let mut out = vec![];
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if !is_checkpoint_name(&name) || !entry.file_type().is_ok_and(|t| t.is_dir()) {
                continue;
            }
            if let Ok(meta) = self.checkpoint(&name).read_meta() {
                out.push(Listed { name, meta });
            }
        }
        out.sort_by_key(|c| c.meta.batch_steps);
        Ok(out)
    }

    /// The checkpoint saved at the batch step of the best in-run evaluation
    /// among those with one (the latest among ties).
    pub fn best_checkpoint(&self) -> Result<CheckpointDir> {
        let curve = success_curve(&self.read_metrics()?);
        if curve.is_empty() {
            bail!("the run has no evaluation yet");
        }
        // Among the evaluations that have a checkpoint of their batch step.
        let saved = curve.iter().filter(|(step, _)| self.checkpoint(&checkpoint_name(*step)).dir.is_dir());
        let best = saved.fold(None, |b: Option<(u64, f64)>, &(step, s)| match b {
            Some((_, bs)) if bs > s => b,
            _ => Some((step, s)),
        });
        let (step, _) = best.context(
            "no evaluation of the run has a checkpoint of its batch step; train with --checkpoint-every equal to --eval-every",
        )?;
        let checkpoint = self.checkpoint(&checkpoint_name(step));
        Ok(checkpoint)
    }
}

impl CheckpointDir {
    /// A run folder (its latest checkpoint) or a checkpoint folder.
    pub fn resolve(path: &Path) -> Result<Self> {
        if is_run(path) && path.join(LATEST_FILE).is_file() {
            return RunDir::open(path)?.latest()?.context("the run has no checkpoint yet");
        }
        if !path.join(META_FILE).is_file() {
            bail!("{} is neither a run folder with a checkpoint nor a checkpoint folder", path.display());
        }
        let root = path.parent().and_then(Path::parent).filter(|r| is_run(r));
        Ok(Self { dir: path.to_path_buf(), run: root.map(|r| RunDir { root: r.to_path_buf() }) })
    }

    /// The folder's name (`step-<n>`).
    pub fn name(&self) -> String {
        self.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    }

    pub fn read_meta(&self) -> Result<CheckpointMeta> {
        let path = self.dir.join(META_FILE);
        let text = fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        CheckpointMeta::from_json(&text).with_context(|| format!("{} is not a valid checkpoint", path.display()))
    }

    pub fn read_weights(&self) -> Result<Vec<u8>> {
        let path = self.dir.join(WEIGHTS_FILE);
        fs::read(&path).with_context(|| format!("reading {}", path.display()))
    }

    pub fn read_optimizer(&self) -> Result<Vec<u8>> {
        self.read(OPTIMIZER_FILE)?.with_context(|| format!("{} has no {OPTIMIZER_FILE}", self.dir.display()))
    }

    /// The loop state, if the checkpoint has one.
    pub fn read_loop_state(&self) -> Result<Option<String>> {
        Ok(self.read(LOOP_STATE_FILE)?.map(|b| String::from_utf8_lossy(&b).into_owned()))
    }

    /// The target network's weights, if the checkpoint has them.
    pub fn read_target(&self) -> Result<Option<Vec<u8>>> {
        self.read(TARGET_FILE)
    }

    /// The online network's weights, if the checkpoint's policy is their
    /// average.
    pub fn read_online(&self) -> Result<Option<Vec<u8>>> {
        self.read(ONLINE_FILE)
    }

    /// A file of the folder; `None` when it is absent.
    fn read(&self, name: &str) -> Result<Option<Vec<u8>>> {
        let path = self.dir.join(name);
        match fs::read(&path) {
            Ok(bytes) => Ok(Some(bytes)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
        }
    }

    /// The policy the checkpoint describes. A version 1 description has
    /// its RM in an `rm.json` beside it (as in `static/`) or in its run,
    /// and its masking in the config beside it.
    pub fn policy(&self, meta: &CheckpointMeta) -> Result<PolicySpec> {
        let older = match meta.is_complete() {
            true => None,
            false => Some((self.older_rm()?, self.older_mask_invalid()?)),
        };
        meta.policy(older).with_context(|| format!("loading the policy of {}", self.dir.display()))
    }

    fn older_rm(&self) -> Result<RewardMachine> {
        let beside = self.dir.join(RM_FILE);
        let path = match (&self.run, beside.is_file()) {
            (_, true) => beside,
            (Some(run), false) => run.rm_path(),
            (None, false) => bail!("no {RM_FILE} beside {} or in its run", self.dir.display()),
        };
        let text = fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        RewardMachine::from_json(&text).with_context(|| format!("{} is not a valid RM", path.display()))
    }

    fn older_mask_invalid(&self) -> Result<bool> {
        let path = self.dir.join(CONFIG_FILE);
        match path.is_file() {
            true => Ok(config_file::read(&path)?.explore.mask_invalid),
            false => Ok(false),
        }
    }
}
