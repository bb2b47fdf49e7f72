//! `config.json`: a run's [`TrainConfig`] with a `format` and a `version`.
//! Version 1 files (written before either field existed) still read: a
//! field a file lacks takes its command-line default, which is what the
//! trainer that wrote it did before the field existed, unless the default
//! changed since: [`OLDER_DEFAULTS`] gives such a field's value before its
//! version.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::Serialize;
use serde_json::Value;

use crate::config::TrainConfig;
use crate::files::write_atomic;

/// The `format` field of every run config.
pub const CONFIG_FORMAT: &str = "dqrm-run-config";
/// The current version; readers accept every version up to it. Version 5
/// added `policy_average`, `labels` and `classifier`, whose defaults are
/// what every earlier run did: a file without them reads as before, and a
/// trainer of version 4 refuses a version 5 file with the version message
/// instead of an unknown field. Version 6 added `double_q` (off: what
/// every earlier run did); version 7 `explore_occupied` (0: the same) and
/// `buffer_demos` (none: every demonstration in the buffer, the same);
/// version 8 `demo_margin_radius` (0: the demonstrated pixel alone, the
/// same) and `stem` (none: the base width, the same); version 9
/// `leaky_relu` (none: ReLUs, the same); version 10 `place` (the cup,
/// the same); version 11 `stage_context` (off: the first layer alone, the
/// same); version 12 `lr_final` (none: `lr` to the end, the same);
/// version 13 `recipe`, the recipe the run started from (none before).
pub const CONFIG_VERSION: u32 = 13;

/// Fields whose command-line default is not what a trainer of an earlier
/// version did when a file lacks them: (field, the version whose default
/// is today's, the value before, as JSON). Version 3 added `initial_q` and
/// `lr_warmup` (earlier runs started Q at 0 and Adam at the full rate) and
/// changed the defaults of `mask_invalid` (was false) and `lr` (was 3e-3);
/// version 4 added `stride` (every network before it had stride 1, at any
/// resolution).
const OLDER_DEFAULTS: &[(&str, u32, &str)] = &[
    ("initial_q", 3, "0.0"),
    ("lr_warmup", 3, "0"),
    ("mask_invalid", 3, "false"),
    ("lr", 3, "0.003"),
    ("stride", 4, "1"),
];

#[derive(Serialize)]
struct ConfigFile<'a> {
    format: &'static str,
    version: u32,
    #[serde(flatten)]
    config: &'a TrainConfig,
}

/// The file's text.
pub fn to_json(config: &TrainConfig) -> String {
    let file = ConfigFile { format: CONFIG_FORMAT, version: CONFIG_VERSION, config };
    serde_json::to_string_pretty(&file).expect("a run config should always serialise")
}

/// Parses a config file of any version up to today's.
pub fn from_json(text: &str) -> Result<TrainConfig> {
    from_value(serde_json::from_str(text).context("not JSON")?)
}

/// A config of any version up to today's, as JSON (a file's, or a cell's
/// in a sweep), every field it lacks at its default.
pub fn from_value(mut value: Value) -> Result<TrainConfig> {
    let Some(fields) = value.as_object_mut() else { bail!("not a JSON object") };
    match fields.remove("format") {
        None => {}
        Some(Value::String(f)) if f == CONFIG_FORMAT => {}
        Some(other) => bail!("format {other} is not {CONFIG_FORMAT:?}"),
    }
    let version = match fields.remove("version") {
        None => 1,
        Some(v) => v.as_u64().filter(|&v| v >= 1).context("version is not a positive integer")?,
    };
    if version > u64::from(CONFIG_VERSION) {
        bail!("config version {version} is newer than this trainer reads ({CONFIG_VERSION}); update DQRM Lab");
    }
    let task = fields.get("task").cloned().context("no task")?;
    let task = serde_json::from_value(task).context("unknown task")?;
    let Value::Object(mut merged) = serde_json::to_value(TrainConfig::defaults(task))? else {
        unreachable!("a config serialises to an object")
    };
    for &(field, since, before) in OLDER_DEFAULTS {
        if version < u64::from(since) {
            merged.insert(field.to_string(), serde_json::from_str(before).expect("OLDER_DEFAULTS holds JSON"));
        }
    }
    // The parts of a config are flattened into one object, which serde
    // cannot check for strangers itself.
    if let Some(unknown) = fields.keys().find(|k| !merged.contains_key(*k) && *k != "recipe") {
        bail!("a field does not read: unknown field `{unknown}`");
    }
    merged.extend(std::mem::take(fields));
    serde_json::from_value(Value::Object(merged)).context("a field does not read")
}

pub fn read(path: &Path) -> Result<TrainConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    from_json(&text).with_context(|| format!("{} is not a valid run config", path.display()))
}

pub fn write(path: &Path, config: &TrainConfig) -> Result<()> {
    write_atomic(path, to_json(config).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use dqrm_shared::env::PlaceAnchor;
    use dqrm_shared::task::TaskKind;

    #[test]
    fn a_config_round_trips_and_older_ones_take_the_defaults() {
        let mut config = TrainConfig::defaults(TaskKind::Kitting);
        config.setup.seed = 7;
        config.net.skips = Some(false);
        let text = to_json(&config);
        assert!(text.contains("\"format\": \"dqrm-run-config\"") && text.contains("\"version\": 13"));
        assert_eq!(from_json(&text).expect("today's file"), config);
        // Version 1, before `skips` existed.
        let v1 = r#"{"task": "stack", "variant": "dqn_rs", "seed": 3, "lr": 0.001}"#;
        let read = from_json(v1).expect("a version 1 file");
        assert_eq!((read.setup.seed, read.optim.lr, read.net.skips), (3, 0.001, None));
        assert_eq!(read.optim.batch_size, TrainConfig::defaults(TaskKind::Stack).optim.batch_size);
        // Versions 1 and 2 started every Q at 0, whatever today's default.
        assert_eq!(read.loss.initial_q, 0.0);
        let v2 = r#"{"format": "dqrm-run-config", "version": 2, "task": "kitting"}"#;
        let read = from_json(v2).expect("a version 2 file");
        assert_eq!(
            (read.loss.initial_q, read.optim.lr_warmup, read.explore.mask_invalid, read.optim.lr),
            (0.0, 0, false, 3e-3)
        );
        let v3 = r#"{"format": "dqrm-run-config", "version": 3, "task": "kitting"}"#;
        let read = from_json(v3).expect("a version 3 file");
        assert_eq!(read.loss.initial_q, TrainConfig::defaults(TaskKind::Kitting).loss.initial_q);
        // Before version 4 every network had stride 1, at any resolution.
        assert_eq!((read.net.stride, TrainConfig::defaults(TaskKind::Kitting).net.stride), (Some(1), None));
        let v4 = r#"{"format": "dqrm-run-config", "version": 4, "task": "kitting",
                     "resolution": {"width": 320, "height": 160}}"#;
        let read = from_json(v4).expect("a version 4 file");
        assert_eq!(read.fcn(6).stride, 4);
        // Version 5's fields read from a version 4 file as what it did.
        let labels = (read.loss.policy_average, read.setup.labels, read.setup.classifier);
        assert_eq!(labels, (0.0, crate::config::Labels::Simulator, None));
        // Version 6's from a version 5 file.
        let v5 = r#"{"format": "dqrm-run-config", "version": 5, "task": "stack", "policy_average": 0.9}"#;
        let read = from_json(v5).expect("a version 5 file");
        assert_eq!((read.loss.policy_average, read.loss.double_q), (0.9, false));
        // Version 7's from a version 6 file.
        let v6 = r#"{"format": "dqrm-run-config", "version": 6, "task": "kitting", "double_q": true}"#;
        let read = from_json(v6).expect("a version 6 file");
        assert_eq!((read.loss.double_q, read.explore.explore_occupied, read.setup.buffer_demos), (true, 0.0, None));
        // Version 8's from a version 7 file: the demonstrated pixel alone exempt.
        let v7 = r#"{"format": "dqrm-run-config", "version": 7, "task": "kitting", "demo_margin": 0.05}"#;
        let read = from_json(v7).expect("a version 7 file");
        assert_eq!((read.loss.demo_margin, read.loss.demo_margin_radius, read.net.stem), (0.05, 0.0, None));
        // Version 9's from a version 8 file: ReLUs.
        let v8 = r#"{"format": "dqrm-run-config", "version": 8, "task": "kitting", "stem": 32}"#;
        let read = from_json(v8).expect("a version 8 file");
        assert_eq!((read.net.stem, read.net.leaky_relu), (Some(32), None));
        // Version 10's from a version 9 file: the paper's cup places.
        let v9 = r#"{"format": "dqrm-run-config", "version": 9, "task": "kitting", "leaky_relu": 0.1}"#;
        let read = from_json(v9).expect("a version 9 file");
        assert_eq!((read.net.leaky_relu, read.setup.place), (Some(0.1), PlaceAnchor::Cup));
        // Version 11's from a version 10 file: the first layer alone reads
        // the RM state; with it, every stage reads the 1 + 7 constant channels.
        let v10 = r#"{"format": "dqrm-run-config", "version": 10, "task": "kitting", "place": "block"}"#;
        let read = from_json(v10).expect("a version 10 file");
        assert_eq!((read.net.stage_context, read.fcn(11).context), (false, 0));
        let v11 = r#"{"format": "dqrm-run-config", "version": 11, "task": "kitting", "stage_context": true}"#;
        let read = from_json(v11).expect("a version 11 file");
        assert_eq!((read.fcn(11).context, read.optim.lr_final), (8, None));
    }

    #[test]
    fn config_files_written_by_earlier_trainers_read() {
        let fixture = |name: &str| {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/configs").join(name);
            read(&path).unwrap_or_else(|e| panic!("{name}: {e:#}"))
        };
        // Runs shipped before recipes (versions 9 and 4) and a run of the
        // last trainer before them (version 12).
        let shipped = fixture("v9-kitting-shipped.json");
        assert_eq!((shipped.setup.task, shipped.recipe.clone(), shipped.optim.lr), (TaskKind::Kitting, None, 1e-3));
        assert_eq!((shipped.net.leaky_relu, shipped.resolution()), (Some(0.1), dqrm_shared::camera::Resolution::PAPER));
        let stack = fixture("v4-stack-shipped.json");
        assert_eq!((stack.setup.task, stack.loss.policy_average, stack.optim.lr_final), (TaskKind::Stack, 0.0, None));
        let v12 = fixture("v12-kitting.json");
        assert_eq!((v12.loss.demo_margin, v12.setup.place, v12.optim.batch_steps), (0.05, PlaceAnchor::Block, 1));
        // A version 1 run: the defaults of its day where it says nothing.
        let v1 = fixture("v1-stack.json");
        assert_eq!((v1.loss.initial_q, v1.explore.mask_invalid, v1.recipe), (0.0, false, None));
        // Today's file records the recipe and reads back.
        let mut config = shipped;
        config.recipe = Some(crate::recipe::RecipeId { name: "kitting-320".into(), version: 1 });
        assert_eq!(from_json(&to_json(&config)).expect("today's file"), config);
    }

    #[test]
    fn foreign_newer_or_unknown_configs_are_clear_errors() {
        let err = |text: &str| format!("{:#}", from_json(text).expect_err("refused"));
        assert!(err(r#"{"format":"other","task":"stack"}"#).contains("is not \"dqrm-run-config\""));
        assert!(err(r#"{"version":14,"task":"stack"}"#).contains("newer than this trainer"));
        assert!(err(r#"{"task":"stack","warp_drive":true}"#).contains("warp_drive"));
        assert!(err(r#"{"seed":1}"#).contains("no task"));
    }
}
