//! The wasm build of the world reproduces the native state hashes bit for
//! bit: 20 oracle episodes per task, run by Node on the plain wasm module
//! that `scripts/test.sh` builds.

use std::process::Command;

use dqrm_e2e::workspace_root;
use dqrm_shared::episode::format_hash;
use dqrm_shared::task::TaskKind;
use dqrm_wasm_golden::episode_hash;

const SEEDS: u64 = 20;

#[test]
fn wasm_and_native_state_hashes_agree_on_20_episodes_per_task() {
    let root = workspace_root();
    let wasm = root.join("target/wasm/wasm32-unknown-unknown/release/dqrm_wasm_golden.wasm");
    assert!(
        wasm.exists(),
        "{} is missing: build it with `cargo build --release -p dqrm-wasm-golden --target wasm32-unknown-unknown \
         --target-dir target/wasm` (scripts/test.sh does this before the tests)",
        wasm.display()
    );
    let out = Command::new("node")
        .arg(root.join("tests/wasm/episode_hashes.mjs"))
        .arg(&wasm)
        .arg(SEEDS.to_string())
        .arg(TaskKind::ALL.len().to_string())
        .output()
        .expect("node should be installed (scripts/setup.sh installs it)");
    assert!(out.status.success(), "node failed: {}", String::from_utf8_lossy(&out.stderr));
    let wasm_hashes: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).expect("node prints JSON");
    assert_eq!(wasm_hashes.len(), TaskKind::ALL.len() * SEEDS as usize);
    for row in &wasm_hashes {
        let task = TaskKind::ALL[row["task"].as_u64().expect("task index") as usize];
        let seed = row["seed"].as_u64().expect("seed");
        let native = format_hash(episode_hash(task, seed));
        assert_eq!(row["hash"].as_str(), Some(native.as_str()), "{task} seed {seed}: wasm and native differ");
    }
}
