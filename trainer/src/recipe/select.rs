//! Which recipe a command starts from, and the overrides on top of it:
//! `--recipe`, else the default for the task and resolution; then each
//! flag given on the command line, then each `--set key=value`.

use std::collections::BTreeSet;

use anyhow::{bail, Context, Result};
use dqrm_shared::camera::Resolution;
use dqrm_shared::task::TaskKind;
use serde_json::Value;

use super::{defaults_json, embedded, fields_of, load, Recipe};
use crate::config::TrainConfig;

/// The recipe `trainer train --task TASK --resolution RES` starts from.
pub fn default_for(task: TaskKind, res: Resolution) -> Option<Recipe> {
    let fits = |r: &&Recipe| {
        r.default
            && r.resolved_task().ok().flatten() == Some(task)
            && r.config(None).is_ok_and(|c| c.resolution() == res)
    };
    embedded().iter().find(fits).cloned()
}

/// What the command line says beyond the recipe.
pub struct Overrides<'a> {
    /// The config clap parsed (every field not given at its built-in default).
    pub parsed: &'a TrainConfig,
    /// The fields given on the command line.
    pub given: &'a BTreeSet<String>,
    /// `--recipe NAME|FILE`.
    pub recipe: Option<&'a str>,
    /// `--set key=value`, in order.
    pub sets: &'a [String],
    /// The resolution of the demonstrations of `--demos-from`, if any.
    pub demos_resolution: Option<Resolution>,
}

/// A run's config, the recipe it started from, notes to print, and the
/// fields that differ from the recipe as `(field, recipe's, run's)`.
pub struct Resolved {
    pub config: TrainConfig,
    pub recipe: Recipe,
    pub notes: Vec<String>,
    pub changed: Vec<(String, Value, Value)>,
}

/// Resolves a new run's config from its recipe and overrides.
pub fn resolve_train(o: &Overrides) -> Result<Resolved> {
    let given = |f: &str| o.given.contains(f);
    let mut notes = vec![];
    // The demonstrations' camera picks the recipe when no flag names one.
    let hinted = match given("resolution") {
        true => Some(o.parsed.resolution()),
        false => o.demos_resolution,
    };
    let recipe = match o.recipe {
        Some(name) => load(name)?,
        None => {
            if !given("task") {
                bail!("name a task (--task stack or --task kitting) or a recipe (--recipe NAME, `trainer recipes`)");
            }
            let res = hinted.unwrap_or(Resolution::DEFAULT);
            match default_for(o.parsed.setup.task, res) {
                Some(r) => r,
                None => {
                    let r = default_for(o.parsed.setup.task, Resolution::DEFAULT)
                        .context("every task has a default recipe")?;
                    notes.push(format!(
                        "no recipe is measured for {} at {res}: starting from {} at {res}",
                        o.parsed.setup.task, r.name
                    ));
                    r
                }
            }
        }
    };
    let base = recipe.config(given("task").then_some(o.parsed.setup.task))?;
    let (start, flags) = (fields_of(&base), fields_of(o.parsed));
    let mut fields = start.clone();
    for field in o.given.iter().filter(|f| flags.contains_key(*f)) {
        fields.insert(field.clone(), flags[field].clone());
    }
    if let (false, Some(res)) = (given("resolution"), o.demos_resolution) {
        if base.resolution() != res {
            notes.push(format!("the demonstrations were recorded at {res}: training at {res}"));
            fields.insert("resolution".into(), serde_json::to_value(res)?);
        }
    }
    let known = defaults_json(base.setup.task);
    for set in o.sets {
        let (key, value) = parse_set(set)?;
        if !known.contains_key(&key) {
            bail!("--set {set}: {key:?} is not a training setting (see `trainer train --help`; use its field name)");
        }
        if given(&key) {
            bail!("--set {set}: {key} is also given as a flag; give it once");
        }
        fields.insert(key, value);
    }
    let mut config: TrainConfig =
        serde_json::from_value(Value::Object(fields.clone())).context("a --set value does not read as its setting")?;
    config.recipe = Some(recipe.id());
    let changed = start
        .iter()
        .filter(|(k, v)| fields.get(*k) != Some(v))
        .map(|(k, v)| (k.clone(), v.clone(), fields[k].clone()))
        .collect();
    Ok(Resolved { config, recipe, notes, changed })
}

/// `key=value`, the value as TOML (`0.05`, `true`, `"block"`, or a bare
/// word as a string; a resolution as `320x160`).
pub fn parse_set(set: &str) -> Result<(String, Value)> {
    let Some((key, text)) = set.split_once('=') else {
        bail!("--set {set:?}: expected key=value, e.g. --set lr=5e-4");
    };
    let (key, text) = (key.trim().replace('-', "_"), text.trim());
    if key == "resolution" {
        let res: Resolution = text.parse().map_err(|e| anyhow::anyhow!("--set {set}: {e}"))?;
        return Ok((key, serde_json::to_value(res)?));
    }
    let value = match toml::from_str::<toml::Table>(&format!("v = {text}")) {
        Ok(mut table) => serde_json::to_value(table.remove("v").expect("parsed v"))?,
        Err(_) => Value::String(text.to_string()),
    };
    Ok((key, value))
}
