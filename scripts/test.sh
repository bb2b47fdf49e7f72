#!/usr/bin/env bash
# The second command of the README, and what CI runs: every test.
# Formatting, clippy with warnings as errors (native and wasm, linted as
# they build), the web app's build, its tests in headless Chromium, and the
# whole workspace's tests (unit, integration and end-to-end, the browser one
# included), then a sweep through a one-node Slurm cluster started for it,
# and the GPU backend: the trainer built with wgpu, trained and evaluated
# on Mesa's software Vulkan (scripts/check-gpu.sh).
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."

ensure_toolchain
ensure_node
ensure_web_tools
ensure_browser
t0=$(date +%s)
mkdir -p target
log "cargo fmt --check"
cargo fmt --all -- --check
# Clippy lints while the code builds: clippy-driver is the compiler of the
# workspace's crates (what `cargo clippy` runs, but producing code), so
# each dependency is compiled once, not checked and then built again.
export RUSTC_WORKSPACE_WRAPPER=clippy-driver CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
log "building the web app and its browser tests, clippy -D warnings on the way"
build_web
# The plain wasm module of the Node hash check, sharing the app's build:
# built beside dqrm-web so that features unify as in trunk's build (alone,
# it compiled the dependencies again: about 3 minutes on a fresh machine).
cargo build -q --release -p dqrm-wasm-golden -p dqrm-web --target wasm32-unknown-unknown --target-dir target/wasm
log "wasm-bindgen-test in headless Chromium (world hashes, heatmaps, 3D view)"
CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner CHROMEDRIVER=/usr/bin/chromedriver \
  cargo test --release -p dqrm-web --target wasm32-unknown-unknown --target-dir target/wasm --test browser 2>&1 | tee target/wasm-test.log
# Every native target (lib, bins, tests, examples) of the workspace, linted
# as it builds, then run; the Slurm step reuses the same build.
log "cargo test --all-targets, clippy -D warnings on the way"
cargo test --workspace --all-targets -q 2>&1 | tee target/test.log
bash scripts/test-slurm.sh
bash scripts/check-gpu.sh
unset RUSTC_WORKSPACE_WRAPPER CLIPPY_ARGS
cat target/wasm-test.log target/slurm-test.log target/gpu-test.log >> target/test.log
passed=$(grep -Eo '[0-9]+ passed' target/test.log | awk '{s+=$1} END {print s+0}')
failed=$(grep -Eo '[0-9]+ failed' target/test.log | awk '{s+=$1} END {print s+0}')
log "all checks passed in $(( $(date +%s) - t0 )) s"
echo "tests: $passed passed, $failed failed"
