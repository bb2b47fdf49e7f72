//! A sweep's spec (TOML or JSON): the recipe its cells start from, the
//! fixed settings that differ from it, and the axes, each a `TrainConfig`
//! field with a list of values. The cells are the axes' product in the
//! order the spec lists them, the last axis varying fastest; the same spec
//! always gives the same cells and names.
//!
//! ```toml
//! recipe = "stack-64"
//!
//! [fixed]
//! batch_steps = 150
//!
//! [axes]
//! variant = ["dqn", "dqn-rs", "dqrm"]
//! seed = [0, 1, 2]
//! ```

use std::collections::BTreeSet;
use std::fmt;

use anyhow::{bail, Context, Result};
use dqrm_shared::camera::Resolution;
use dqrm_shared::task::TaskKind;
use serde::de::{MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{Map, Value};

use crate::config::TrainConfig;

/// The spec as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// The recipe every cell starts from (`trainer recipes`); without one,
    /// the trainer's built-in defaults.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recipe: Option<String>,
    /// `TrainConfig` fields every cell shares (`task` is required, here,
    /// as an axis or from the recipe).
    #[serde(default)]
    pub fixed: Map<String, Value>,
    /// `TrainConfig` fields to vary, in order.
    #[serde(default)]
    pub axes: Axes,
}

/// The axes in the order the spec lists them (a table, read and written
/// in order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Axes(pub Vec<(String, Vec<Value>)>);

impl Serialize for Axes {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (name, values) in &self.0 {
            map.serialize_entry(name, values)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for Axes {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct InOrder;
        impl<'de> Visitor<'de> for InOrder {
            type Value = Axes;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a table of field = [values]")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Axes, A::Error> {
                let mut axes = vec![];
                while let Some((name, values)) = map.next_entry::<String, Vec<Value>>()? {
                    axes.push((name, values));
                }
                Ok(Axes(axes))
            }
        }
        d.deserialize_map(InOrder)
    }
}

/// One cell: its axis values and the whole config they give.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cell {
    pub index: usize,
    /// The run folder's name inside the sweep folder.
    pub name: String,
    /// `[field, value]` of each axis, in the spec's order.
    pub axes: Vec<(String, Value)>,
    /// Read like a run's `config.json`: a field added to `TrainConfig`
    /// after the sweep was planned takes its default.
    #[serde(deserialize_with = "older_config")]
    pub config: TrainConfig,
}

fn older_config<'de, D: Deserializer<'de>>(d: D) -> Result<TrainConfig, D::Error> {
    crate::rundir::config_file::from_value(Value::deserialize(d)?)
        .map_err(|e| serde::de::Error::custom(format!("{e:#}")))
}

impl Spec {
    /// Parses a spec: TOML, or JSON when `is_json`.
    pub fn parse(text: &str, is_json: bool) -> Result<Self> {
        match is_json {
            true => serde_json::from_str(text).context("not a valid sweep spec (JSON)"),
            false => toml::from_str(text).context("not a valid sweep spec (TOML)"),
        }
    }

    /// Every cell, in order, each config validated.
    pub fn cells(&self) -> Result<Vec<Cell>> {
        let fields: BTreeSet<String> =
            crate::recipe::defaults_json(TaskKind::Stack).into_iter().map(|(k, _)| k).collect();
        let known = |name: &str, what: &str| {
            match fields.contains(name) {
            true => Ok(()),
            false => bail!("{what} {name:?} is not a training setting (see `trainer train --help`; use its field name, e.g. batch_steps)"),
        }
        };
        for name in self.fixed.keys() {
            known(name, "fixed setting")?;
        }
        let mut seen = BTreeSet::new();
        for (name, values) in &self.axes.0 {
            known(name, "axis")?;
            if values.is_empty() {
                bail!("axis {name:?} has no values");
            }
            if self.fixed.contains_key(name) {
                bail!("{name:?} is both fixed and an axis");
            }
            if !seen.insert(name) {
                bail!("axis {name:?} is listed twice");
            }
        }
        let recipe = self.recipe.as_deref().map(crate::recipe::load).transpose()?;
        let recipe_task = recipe.as_ref().map(|r| r.resolved_task()).transpose()?.flatten();
        let mut cells = vec![];
        for (index, point) in product(&self.axes.0).into_iter().enumerate() {
            let mut fields = self.fixed.clone();
            fields.extend(point.iter().cloned());
            let task = match fields.get("task") {
                Some(task) => serde_json::from_value(task.clone()).context("unknown task")?,
                None => recipe_task.context("no task: set it in [fixed], as an axis, or by a recipe of one task")?,
            };
            let start = match &recipe {
                Some(r) => r.config(Some(task))?,
                None => TrainConfig::defaults(task),
            };
            let mut config = crate::recipe::fields_of(&start);
            config.extend(fields);
            let config: TrainConfig = serde_json::from_value(Value::Object(config))
                .with_context(|| format!("cell {index} ({}) is not a valid config", describe(&point)))?;
            config.validate().map_err(anyhow::Error::msg).with_context(|| format!("cell {index}"))?;
            cells.push(Cell { index, name: cell_name(index, &config, &point), axes: point, config });
        }
        for (i, a) in cells.iter().enumerate() {
            if let Some(b) = cells[..i].iter().find(|b| b.config == a.config) {
                bail!(
                    "cells {} and {} are the same run ({}): remove the repeated value",
                    b.index,
                    a.index,
                    describe(&a.axes)
                );
            }
        }
        Ok(cells)
    }
}

/// Every combination of the axes' values, the last axis fastest.
fn product(axes: &[(String, Vec<Value>)]) -> Vec<Vec<(String, Value)>> {
    axes.iter().fold(vec![vec![]], |points, (name, values)| {
        points
            .into_iter()
            .flat_map(|p| values.iter().map(move |v| [p.clone(), vec![(name.clone(), v.clone())]].concat()))
            .collect()
    })
}

fn describe(point: &[(String, Value)]) -> String {
    point.iter().map(|(k, v)| format!("{k}={}", axis_text(k, v))).collect::<Vec<_>>().join(", ")
}

/// An axis value as cell names, plans and tables show it: without JSON's
/// quotes, and a resolution (an object in JSON) as `320x160`.
pub fn axis_text(key: &str, v: &Value) -> String {
    let resolution = (key == "resolution").then(|| serde_json::from_value::<Resolution>(v.clone()).ok()).flatten();
    match (resolution, v) {
        (Some(res), _) => res.to_string(),
        (None, Value::String(s)) => s.clone(),
        (None, other) => other.to_string(),
    }
}

/// `c007__stack__dqrm__s2` plus each other axis as `field-value`
/// ([`crate::rundir::run_name`]): unique by its index.
fn cell_name(index: usize, config: &TrainConfig, point: &[(String, Value)]) -> String {
    let named = |(k, _): &&(String, Value)| !matches!(k.as_str(), "task" | "variant" | "seed");
    let axes: Vec<(String, String)> = point.iter().filter(named).map(|(k, v)| (k.clone(), axis_text(k, v))).collect();
    crate::rundir::run_name(config, crate::rundir::NameOf::Cell(index, &axes))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = r#"
        [fixed]
        task = "stack"
        batch_steps = 20
        [axes]
        variant = ["dqn-rs", "dqrm"]
        seed = [0, 1]
        demos = [1, 10]
    "#;

    #[test]
    fn cells_are_the_product_in_the_specs_order() {
        let cells = Spec::parse(SPEC, false).expect("parses").cells().expect("cells");
        assert_eq!(cells.len(), 8);
        let names: Vec<&str> = cells.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names[..3],
            [
                "c000__stack__dqn-rs__s0__demos-1",
                "c001__stack__dqn-rs__s0__demos-10",
                "c002__stack__dqn-rs__s1__demos-1"
            ]
        );
        assert_eq!(cells[7].name, "c007__stack__dqrm__s1__demos-10");
        assert_eq!(
            (cells[5].config.setup.seed, cells[5].config.setup.demos, cells[5].config.optim.batch_steps),
            (0, 10, 20)
        );
        // The same spec as JSON gives the same cells.
        let json = r#"{"fixed": {"task": "stack", "batch_steps": 20},
                       "axes": {"variant": ["dqn-rs", "dqrm"], "seed": [0, 1], "demos": [1, 10]}}"#;
        assert_eq!(Spec::parse(json, true).expect("JSON").cells().expect("cells"), cells);
        // sweep.json keeps the spec, axes in order.
        let spec = Spec::parse(SPEC, false).expect("parses");
        let again: Spec = serde_json::from_str(&serde_json::to_string(&spec).expect("writes")).expect("reads");
        assert_eq!(again, spec);
    }

    #[test]
    fn a_resolution_axis_names_its_cells_by_size() {
        let spec = "[fixed]\ntask = \"stack\"\n[axes]\nresolution = [{ width = 160, height = 80 }, { width = 320, height = 160 }]";
        let cells = Spec::parse(spec, false).expect("parses").cells().expect("cells");
        let names: Vec<&str> = cells.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["c000__stack__dqrm__s0__resolution-160x80", "c001__stack__dqrm__s0__resolution-320x160"]);
        assert_eq!(cells[1].config.fcn(6).stride, 4, "the CPU preset's stride at 320×160");
    }

    #[test]
    fn bad_specs_are_clear_errors() {
        let err = |text: &str| format!("{:#}", Spec::parse(text, false).and_then(|s| s.cells()).expect_err("refused"));
        assert!(err("[fixed]\ntask = \"stack\"\n[axes]\nsed = [1]").contains("axis \"sed\" is not a training setting"));
        assert!(err("[fixed]\ntask = \"stack\"\nwarp = 9").contains("fixed setting \"warp\""));
        assert!(err("[fixed]\ntask = \"stack\"\n[axes]\nseed = []").contains("has no values"));
        assert!(err("[fixed]\ntask = \"stack\"\n[axes]\nseed = [3, 3]").contains("cells 0 and 1 are the same run"));
        assert!(err("[axes]\nseed = [1]").contains("no task"));
        assert!(err("[fixed]\ntask = \"stack\"\nseed = 1\n[axes]\nseed = [1]").contains("both fixed and an axis"));
        assert!(err("[fixed]\ntask = \"stack\"\n[axes]\nlr = [-1.0]").contains("--lr must be positive"));
        assert!(err("[fixed]\ntask = \"stack\"\n[axes]\nseed = [\"zero\"]").contains("not a valid config"));
        assert!(err("[fixd]\ntask = \"stack\"").contains("fixd"));
    }
}
