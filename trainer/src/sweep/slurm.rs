//! `trainer sweep slurm`: the sweep as one Slurm job array, a task per
//! cell (`--array=0-(n-1)`, as CleanRL's and sample-factory's launchers
//! do). Each task runs `trainer sweep cell … --index
//! $SLURM_ARRAY_TASK_ID`, so a task that is preempted or cancelled and
//! requeued (`--requeue`) resumes its run from its latest checkpoint.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};

use super::SweepDir;
use crate::files::write_atomic;

pub const SBATCH_FILE: &str = "slurm.sbatch";

/// What the job asks of the cluster.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct SlurmOptions {
    /// Partition (`--partition`); the cluster's default if not given.
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit of each task (`--time`, e.g. 2:00:00).
    #[arg(long)]
    pub time: Option<String>,
    /// Cores of each task (`--cpus-per-task`); the trainer uses that many threads.
    #[arg(long, default_value_t = 1)]
    pub cpus_per_task: usize,
    /// Memory of each task (`--mem`, e.g. 4G).
    #[arg(long)]
    pub mem: Option<String>,
}

/// The batch script of `sweep`, with `trainer` as the binary each task
/// runs. Paths are absolute, so the job runs from any folder.
pub fn sbatch_script(sweep: &SweepDir, trainer: &Path, options: &SlurmOptions) -> Result<String> {
    let n = sweep.sweep.cells.len();
    if n == 0 {
        bail!("the sweep has no cells");
    }
    let root = absolute(&sweep.root)?;
    let logs = root.join(super::LOGS_DIR);
    let name: String = root.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut lines = vec![
        "#!/bin/bash".to_string(),
        format!("#SBATCH --job-name=dqrm-{name}"),
        format!("#SBATCH --array=0-{}", n - 1),
        "#SBATCH --requeue".to_string(),
        format!("#SBATCH --cpus-per-task={}", options.cpus_per_task.max(1)),
        format!("#SBATCH --output={}/slurm-%A_%a.out", logs.display()),
    ];
    if let Some(p) = &options.partition {
        lines.push(format!("#SBATCH --partition={p}"));
    }
    if let Some(t) = &options.time {
        lines.push(format!("#SBATCH --time={t}"));
    }
    if let Some(m) = &options.mem {
        lines.push(format!("#SBATCH --mem={m}"));
    }
    lines.extend([
        format!("# Made by `trainer sweep slurm` for {n} cells; a task resumes its cell if requeued."),
        "set -euo pipefail".to_string(),
        "export RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"".to_string(),
        format!(
            "exec {} sweep cell {} --index \"$SLURM_ARRAY_TASK_ID\"",
            shell_quote(&absolute(trainer)?.display().to_string()),
            shell_quote(&root.display().to_string())
        ),
    ]);
    Ok(lines.join("\n") + "\n")
}

/// Writes `slurm.sbatch` into the sweep folder (and `logs/`); returns its path.
pub fn write_sbatch(sweep: &SweepDir, options: &SlurmOptions) -> Result<PathBuf> {
    let trainer = std::env::current_exe().context("finding the trainer binary")?;
    let script = sbatch_script(sweep, &trainer, options)?;
    std::fs::create_dir_all(sweep.logs_dir())?;
    let path = sweep.root.join(SBATCH_FILE);
    write_atomic(&path, script.as_bytes())?;
    Ok(path)
}

/// `sbatch --parsable SCRIPT`: the job id.
pub fn submit(script: &Path) -> Result<String> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .arg(script)
        .output()
        .context("running sbatch: is Slurm installed here (sbatch on PATH)?")?;
    if !out.status.success() {
        bail!("sbatch refused the job: {}", String::from_utf8_lossy(&out.stderr).trim());
    }
    let id = String::from_utf8_lossy(&out.stdout).trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() {
        bail!("sbatch printed no job id");
    }
    Ok(id)
}

fn absolute(path: &Path) -> Result<PathBuf> {
    std::path::absolute(path).with_context(|| format!("resolving {}", path.display()))
}

/// `s` as one shell word.
fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::{Spec, Sweep};

    #[test]
    fn the_script_is_one_array_task_per_cell_that_resumes() {
        let spec = Spec::parse("[fixed]\ntask = \"stack\"\n[axes]\nseed = [0, 1, 2]", false).expect("spec");
        let sweep = SweepDir { root: PathBuf::from("/data/sweeps/it's"), sweep: Sweep::new(spec).expect("sweep") };
        let options = SlurmOptions { partition: Some("gpu".into()), cpus_per_task: 4, ..Default::default() };
        let script = sbatch_script(&sweep, Path::new("/opt/trainer"), &options).expect("script");
        for line in [
            "#SBATCH --array=0-2",
            "#SBATCH --requeue",
            "#SBATCH --cpus-per-task=4",
            "#SBATCH --partition=gpu",
            "#SBATCH --output=/data/sweeps/it's/logs/slurm-%A_%a.out",
            "exec '/opt/trainer' sweep cell '/data/sweeps/it'\\''s' --index \"$SLURM_ARRAY_TASK_ID\"",
        ] {
            assert!(script.lines().any(|l| l == line), "{line:?} missing from:\n{script}");
        }
        assert!(!script.contains("--time"));
    }
}
