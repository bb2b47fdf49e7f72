//! Recipes: named, versioned training settings in `recipes/*.toml`,
//! embedded in the binary. A recipe may name a `base` and override its
//! settings; it names the committed summaries that back it. `trainer
//! train` starts from the recipe that holds for its task and resolution.

mod backing;
mod select;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dqrm_shared::task::TaskKind;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use toml::Spanned;

use crate::config::TrainConfig;

pub use backing::{backing_line, Backing};
pub use select::{resolve_train, Overrides};

include!(concat!(env!("OUT_DIR"), "/recipes.rs"));

/// What a run records of the recipe it started from (`config.json`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecipeId {
    pub name: String,
    pub version: u32,
}

impl std::fmt::Display for RecipeId {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{} v{}", self.name, self.version)
    }
}

/// A recipe file as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RecipeFile {
    name: String,
    version: u32,
    about: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    base: Option<String>,
    #[serde(default)]
    task: Option<TaskKind>,
    #[serde(default)]
    default: bool,
    #[serde(default)]
    settings: BTreeMap<Spanned<String>, toml::Value>,
    #[serde(default)]
    backed_by: Vec<Backing>,
}

/// One recipe, its settings as JSON values with the line each is on.
#[derive(Clone, Debug)]
pub struct Recipe {
    pub name: String,
    pub version: u32,
    /// One line on what it is for.
    pub about: String,
    pub description: String,
    pub base: Option<String>,
    /// The task it is for (`None`: either).
    pub task: Option<TaskKind>,
    /// The default of `trainer train` for its task and resolution.
    pub default: bool,
    /// `(field, value, line)` in file order of lines.
    pub settings: Vec<(String, Value, usize)>,
    pub backed_by: Vec<Backing>,
    /// Where it was read from: `recipes/NAME.toml` or a path.
    pub source: String,
    /// The folder a file recipe's `base` path is relative to.
    dir: Option<PathBuf>,
}

impl Recipe {
    pub fn id(&self) -> RecipeId {
        RecipeId { name: self.name.clone(), version: self.version }
    }

    /// Parses a recipe's text; `source` names it in errors.
    pub fn parse(text: &str, source: &str) -> Result<Self> {
        let file: RecipeFile = toml::from_str(text).with_context(|| format!("{source} is not a valid recipe"))?;
        let line_of = |offset: usize| text[..offset].matches('\n').count() + 1;
        let mut settings = vec![];
        for (key, value) in file.settings {
            let line = line_of(key.span().start);
            let value = serde_json::to_value(&value).with_context(|| format!("{source}:{line}: a value JSON lacks"))?;
            settings.push((key.into_inner(), value, line));
        }
        settings.sort_by_key(|s| s.2);
        let recipe = Recipe {
            name: file.name,
            version: file.version,
            about: file.about,
            description: file.description.trim().to_string(),
            base: file.base,
            task: file.task,
            default: file.default,
            settings,
            backed_by: file.backed_by,
            source: source.to_string(),
            dir: None,
        };
        recipe.check_fields()?;
        Ok(recipe)
    }

    /// Every setting is a training setting whose value reads as its type.
    fn check_fields(&self) -> Result<()> {
        let defaults = defaults_json(self.task.unwrap_or(TaskKind::Stack));
        for (key, value, line) in &self.settings {
            if !defaults.contains_key(key) || key == "task" || key == "recipe" {
                bail!(
                    "{}:{line}: {key:?} is not a training setting (see `trainer train --help`; use its field name, e.g. batch_steps; the task is `task = ...` above [settings])",
                    self.source
                );
            }
            let mut one = defaults.clone();
            one.insert(key.clone(), value.clone());
            if let Err(e) = serde_json::from_value::<TrainConfig>(Value::Object(one)) {
                bail!("{}:{line}: {key} = {value} does not read: {e}", self.source);
            }
        }
        Ok(())
    }
}

/// Every embedded recipe, parsed once.
pub fn embedded() -> &'static [Recipe] {
    static PARSED: std::sync::OnceLock<Vec<Recipe>> = std::sync::OnceLock::new();
    PARSED.get_or_init(|| {
        let parse = |(file, text): &(&str, &str)| Recipe::parse(text, &format!("recipes/{file}"));
        RECIPES.iter().map(|r| parse(r).expect("embedded recipes parse (tested)")).collect()
    })
}

/// An embedded recipe by name, or a recipe file by path.
pub fn load(name_or_path: &str) -> Result<Recipe> {
    if let Some(recipe) = embedded().iter().find(|r| r.name == name_or_path) {
        return Ok(recipe.clone());
    }
    let path = Path::new(name_or_path);
    if path.extension().is_some_and(|e| e == "toml") || path.exists() {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading recipe {}", path.display()))?;
        let mut recipe = Recipe::parse(&text, &path.display().to_string())?;
        recipe.dir = path.parent().map(Path::to_path_buf);
        return Ok(recipe);
    }
    let names: Vec<&str> = embedded().iter().map(|r| r.name.as_str()).collect();
    bail!("no recipe {name_or_path:?}: use one of {} (`trainer recipes`) or a recipe file's path", names.join(", "))
}

/// The recipe and its bases, the root first. A cycle is an error.
pub fn chain(recipe: &Recipe) -> Result<Vec<Recipe>> {
    let mut chain = vec![recipe.clone()];
    while let Some(base) = chain.last().and_then(|r| r.base.clone()) {
        let from = chain.last().expect("not empty");
        let next = match (&from.dir, base.ends_with(".toml")) {
            (Some(dir), true) => load(&dir.join(&base).display().to_string()),
            _ => load(&base),
        }
        .with_context(|| format!("{}: its base {base:?}", from.source))?;
        if chain.iter().any(|r| r.name == next.name) {
            let names: Vec<&str> = chain.iter().map(|r| r.name.as_str()).collect();
            bail!("{}: the bases form a cycle: {} -> {}", from.source, names.join(" -> "), next.name);
        }
        chain.push(next);
    }
    chain.reverse();
    Ok(chain)
}

impl Recipe {
    /// The task the recipe or one of its bases names.
    pub fn resolved_task(&self) -> Result<Option<TaskKind>> {
        Ok(chain(self)?.iter().rev().find_map(|r| r.task))
    }

    /// Every setting of the chain, later recipes overriding earlier ones.
    pub fn merged_settings(&self) -> Result<Map<String, Value>> {
        let mut merged = Map::new();
        for r in chain(self)? {
            for (key, value, _) in r.settings {
                merged.insert(key, value);
            }
        }
        Ok(merged)
    }

    /// The whole config the recipe gives for `task` (the recipe's own when
    /// `None`), every setting it leaves out at the trainer's built-in
    /// default, recording the recipe.
    pub fn config(&self, task: Option<TaskKind>) -> Result<TrainConfig> {
        let task = match (task, self.resolved_task()?) {
            (Some(t), _) | (None, Some(t)) => t,
            (None, None) => bail!("recipe {} is for either task: add --task stack or --task kitting", self.name),
        };
        let mut fields = defaults_json(task);
        fields.extend(self.merged_settings()?);
        let mut config: TrainConfig =
            serde_json::from_value(Value::Object(fields)).with_context(|| format!("recipe {}", self.name))?;
        config.recipe = Some(self.id());
        Ok(config)
    }
}

/// `TrainConfig::defaults(task)` as a JSON object.
pub fn defaults_json(task: TaskKind) -> Map<String, Value> {
    fields_of(&TrainConfig::defaults(task))
}

/// A config's fields as `config.json` writes them (an `f32` as its
/// shortest decimal, `0.05`, not as the `f64` it widens to).
pub fn fields_of(config: &TrainConfig) -> Map<String, Value> {
    let text = serde_json::to_string(config).expect("a config serialises");
    match serde_json::from_str(&text) {
        Ok(Value::Object(fields)) => fields,
        _ => unreachable!("a config serialises to an object"),
    }
}

#[cfg(test)]
mod tests;
