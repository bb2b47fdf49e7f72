//! Helpers shared by the trainer's integration tests.

// Each test binary uses some of these helpers, none all of them.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

pub mod http;

/// A run's metrics without what depends on the clock (`wall_s`,
/// `perf/env_steps_per_s`): what two runs of one config must agree on.
pub fn deterministic_metrics(run: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).expect("metrics");
    text.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).expect("a record");
            let fields = v.as_object_mut().expect("an object");
            fields.remove("wall_s");
            fields.remove("perf/env_steps_per_s");
            v
        })
        .collect()
}

/// The one run folder a single `trainer train --runs-dir runs` made.
pub fn the_run(runs: &Path) -> PathBuf {
    std::fs::read_dir(runs).expect("runs").next().expect("one run").expect("entry").path()
}
