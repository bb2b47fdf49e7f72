//! The shipped runs' index (`static/runs/index.json`, [`ShippedRuns`]):
//! this server's answers about a runs folder, written once, so the web app
//! served without a server (`trunk serve`) lists and opens them from files.

use std::path::Path;

use anyhow::{bail, Context, Result};
use dqrm_shared::api::{check_name, ShippedRun, ShippedRuns, SHIPPED_FORMAT, SHIPPED_VERSION};

use super::checkpoints::checkpoint_list;
use super::episodes;
use super::runs::detail_of;
use crate::rundir::{self, Listed};

/// The index of every run under `runs_dir`; a run that does not read is an
/// error (a shipped run must open).
pub fn index(runs_dir: &Path) -> Result<ShippedRuns> {
    let mut runs = vec![];
    for Listed { name, run } in rundir::list(runs_dir)? {
        check_name(&name).with_context(|| format!("run folder {name:?}"))?;
        let (run, _) = run.map_err(anyhow::Error::msg).with_context(|| format!("run {name}"))?;
        let failed = |what: &str, e: super::error::Failure| anyhow::anyhow!("run {name}: {what}: {}", e.body.detail);
        runs.push(ShippedRun {
            detail: detail_of(&run, &name).map_err(|e| failed("config", e))?,
            checkpoints: checkpoint_list(&run)?,
            episodes: episodes::list(&run.episodes_dir(), None).map_err(|e| failed("episodes", e))?,
        });
    }
    if runs.is_empty() {
        bail!("no run folders in {}", runs_dir.display());
    }
    Ok(ShippedRuns { format: SHIPPED_FORMAT.into(), version: SHIPPED_VERSION, runs })
}

/// The index as its file's text.
pub fn to_json(index: &ShippedRuns) -> String {
    serde_json::to_string_pretty(index).expect("an index always serialises") + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;
    use dqrm_shared::api::SHIPPED_INDEX;

    #[test]
    fn the_committed_index_of_the_shipped_runs_is_todays() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../static/runs");
        let on_disk = std::fs::read_to_string(dir.join(SHIPPED_INDEX)).expect("static/runs/index.json");
        let today = to_json(&index(&dir).expect("the shipped runs index"));
        assert!(on_disk == today, "static/runs/index.json is out of date: run `trainer index static/runs`");
        let read = ShippedRuns::from_json(&on_disk).expect("the page reads it");
        let names: Vec<String> = read.list().runs.into_iter().map(|r| r.name).collect();
        assert_eq!(names, ["kitting__dqrm__0__default", "stack__dqrm__0__default"]);
        let stack = read.run("stack__dqrm__0__default").expect("indexed");
        assert_eq!(stack.checkpoints.latest.as_deref(), Some("step-100"));
        assert!(stack.episodes.files.iter().any(|f| f.name == "eval-step-100" && f.episodes == 20));
    }

    #[test]
    fn a_folder_with_a_run_that_does_not_read_is_refused() {
        let dir = std::env::temp_dir().join(format!("dqrm-shipped-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("broken__run")).expect("a run folder");
        std::fs::write(dir.join("broken__run/config.json"), "{not json").expect("a corrupt config");
        let err = format!("{:#}", index(&dir).expect_err("refused"));
        assert!(err.contains("broken__run"), "{err}");
        std::fs::remove_dir_all(&dir).expect("clean up");
        let future = ShippedRuns::from_json(r#"{"format":"dqrm-shipped-runs","version":9,"runs":[]}"#);
        assert!(future.expect_err("a newer index").contains("version 9"));
    }
}
