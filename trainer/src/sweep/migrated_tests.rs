//! Every committed spec in `experiments/` plans exactly the cells it
//! planned before specs named recipes: the fixture holds the cells the
//! trainer of 834b59b planned from the specs of that commit, so every
//! committed summary stays reproducible from its spec.

use std::path::{Path, PathBuf};

use serde_json::Value;

use super::spec::Spec;
use crate::rundir::config_file;

fn specs_under(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("a readable folder") {
        let path = entry.expect("an entry").path();
        match path.is_dir() {
            true => specs_under(&path, out),
            false if path.extension().is_some_and(|e| e == "toml") => out.push(path),
            false => {}
        }
    }
}

#[test]
fn every_committed_spec_plans_the_cells_it_planned_before_it_named_a_recipe() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let fixture = std::fs::read_to_string(root.join("trainer/tests/fixtures/spec-cells.jsonl")).expect("the fixture");
    let mut checked = vec![];
    for line in fixture.lines() {
        let old: Value = serde_json::from_str(line).expect("a JSON line");
        let path = old["spec"].as_str().expect("a spec path").to_string();
        let text = std::fs::read_to_string(root.join(&path)).expect("the spec");
        let spec = Spec::parse(&text, false).unwrap_or_else(|e| panic!("{path}: {e:#}"));
        assert!(spec.recipe.is_some(), "{path} names a recipe");
        let cells = spec.cells().unwrap_or_else(|e| panic!("{path}: {e:#}"));
        let old_cells = old["cells"].as_array().expect("cells");
        assert_eq!(cells.len(), old_cells.len(), "{path}");
        for (cell, old) in cells.iter().zip(old_cells) {
            assert_eq!(cell.name, old["name"].as_str().expect("a name"), "{path}");
            let before = config_file::from_value(old["config"].clone()).expect("a version 12 config");
            let now = crate::config::TrainConfig { recipe: None, ..cell.config.clone() };
            assert_eq!(now, before, "{path}, cell {}", cell.name);
        }
        checked.push(root.join(&path));
    }
    let mut committed = vec![];
    specs_under(&root.join("experiments"), &mut committed);
    committed.retain(|p| !p.starts_with(root.join("experiments/recipes")));
    committed.sort();
    checked.sort();
    assert_eq!(committed, checked, "every spec from before recipes is in the fixture");
}
