//! The golden state hashes the browser test compares against
//! (`tests/golden/episode-hashes.json`) are the native build's: this test
//! recomputes them. `UPDATE_GOLDEN=1 cargo test -p dqrm-web --test golden`
//! rewrites the file after an intended change to the world.
#![cfg(not(target_arch = "wasm32"))]

use dqrm_shared::episode::format_hash;
use dqrm_shared::task::TaskKind;
use dqrm_wasm_golden::episode_hash;

const SEEDS: u64 = 20;
const FILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/episode-hashes.json");

fn native() -> serde_json::Value {
    let rows: Vec<_> = TaskKind::ALL
        .into_iter()
        .flat_map(|task| (0..SEEDS).map(move |seed| (task, seed)))
        .map(|(task, seed)| serde_json::json!({"task": task.name(), "seed": seed, "hash": format_hash(episode_hash(task, seed))}))
        .collect();
    serde_json::Value::Array(rows)
}

#[test]
fn the_golden_hashes_are_the_native_builds() {
    let native = native();
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        let text = serde_json::to_string_pretty(&native).expect("serialises") + "\n";
        std::fs::write(FILE, text).expect("writes the golden file");
    }
    let text = std::fs::read_to_string(FILE).expect("the golden file exists (UPDATE_GOLDEN=1 writes it)");
    let golden: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
    assert_eq!(golden.as_array().map(Vec::len), Some(TaskKind::ALL.len() * SEEDS as usize));
    assert_eq!(golden, native, "the world changed: rerun with UPDATE_GOLDEN=1 if that was intended");
}
