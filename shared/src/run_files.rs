//! Every name inside a run folder, in one place: the trainer writes them
//! (`rundir`), the lab server serves them, the page reads the shipped ones.
//!
//! ```text
//! <run>/config.json  rm.json  metrics.jsonl  latest  result.json
//!       checkpoints/step-N/{checkpoint.json, model.bpk, optimizer.bpk,
//!                           training-state.json, target.bpk, online.bpk}
//!       episodes/  reeval/
//! ```

/// The run's config (its presence makes a folder a run folder).
pub const CONFIG_FILE: &str = "config.json";
/// The reward machine the run trains with.
pub const RM_FILE: &str = "rm.json";
/// One metric record a line.
pub const METRICS_FILE: &str = "metrics.jsonl";
/// The name of the latest checkpoint.
pub const LATEST_FILE: &str = "latest";
/// Written when a run reaches its budget: what it ended with.
pub const RESULT_FILE: &str = "result.json";
pub const CHECKPOINTS_DIR: &str = "checkpoints";
/// Evaluation episodes, a file per checkpoint.
pub const EPISODES_DIR: &str = "episodes";
/// The run's re-evaluations on other test seeds (`trainer reeval`).
pub const REEVAL_DIR: &str = "reeval";

/// A checkpoint's description (format, networks, progress).
pub const META_FILE: &str = "checkpoint.json";
/// The evaluated policy's weights.
pub const WEIGHTS_FILE: &str = "model.bpk";
/// Adam's state.
pub const OPTIMIZER_FILE: &str = "optimizer.bpk";
/// The training loop's own state for exact resumes; absent in checkpoints
/// of trainers before them.
pub const LOOP_STATE_FILE: &str = "training-state.json";
/// The target network's weights, when the run has one.
pub const TARGET_FILE: &str = "target.bpk";
/// The online network's weights, when the run averages its policy (the
/// weights file then holds the average).
pub const ONLINE_FILE: &str = "online.bpk";
