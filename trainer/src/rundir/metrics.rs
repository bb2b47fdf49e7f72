//! `metrics.jsonl`: one [`MetricRecord`] per line (the format is
//! `dqrm_shared::metrics`'), appended and fsynced a line at a time.

use std::fs;
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use dqrm_shared::metrics::{parse_complete_lines, MetricRecord};

use super::RunDir;
use crate::files::write_atomic;

impl RunDir {
    /// Appends one record as a line.
    pub fn append_metrics(&self, record: &MetricRecord) -> Result<()> {
        append_record(&self.metrics_path(), record)
    }

    /// Every complete record so far (none before the first is written).
    pub fn read_metrics(&self) -> Result<Vec<MetricRecord>> {
        read_records(&self.metrics_path())
    }

    /// Rewinds `metrics.jsonl` to a checkpoint before a resume: keeps the
    /// complete records at or before its batch step and episode, and drops
    /// what came after (the resumed run logs it again) and a last line a
    /// crash cut short. Rewritten atomically.
    pub fn rewind_metrics(&self, batch_steps: u64, episodes: u64) -> Result<()> {
        let path = self.metrics_path();
        let Ok(text) = fs::read_to_string(&path) else { return Ok(()) };
        let before = |l: &str| {
            MetricRecord::from_json_line(l).is_ok_and(|r| r.at.batch_step <= batch_steps && r.at.episode <= episodes)
        };
        let complete = text.rsplit_once('\n').map_or("", |(lines, _)| lines);
        let kept: String = complete.lines().filter(|l| before(l)).map(|l| format!("{l}\n")).collect();
        write_atomic(&path, kept.as_bytes())
    }
}

/// Appends `record` to the JSON Lines file at `path` as one fsynced line.
pub(super) fn append_record(path: &Path, record: &MetricRecord) -> Result<()> {
    let mut f = fs::OpenOptions::new().create(true).append(true).open(path)?;
    f.write_all(format!("{}\n", record.to_json_line()).as_bytes())?;
    f.sync_data().with_context(|| format!("appending to {}", path.display()))
}

/// The complete records of the JSON Lines file at `path` (none if it is
/// not there yet).
pub(super) fn read_records(path: &Path) -> Result<Vec<MetricRecord>> {
    match fs::read_to_string(path) {
        Ok(text) => Ok(parse_complete_lines(&text)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(vec![]),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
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
        fs::write(run.metrics_path(), text).expect("metrics");
        run.rewind_metrics(1, 1).expect("rewind");
        let kept = fs::read_to_string(run.metrics_path()).expect("metrics");
        assert_eq!(kept, format!("{}\n{}\n", lines[0], lines[1]));
        assert_eq!(run.read_metrics().expect("reads").len(), 2);
        let _ = fs::remove_dir_all(&root);
    }
}
