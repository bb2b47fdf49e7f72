#!/usr/bin/env bash
# The second command of the README, and what CI runs: every test.
# Formatting, clippy with warnings as errors (native and wasm), the web app's
# build, its tests in headless Chromium, and the whole workspace's tests
# (unit, integration and end-to-end, the browser one included).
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
# Two chains at once, so one fills the other's single-threaded stretches
# (big crates, links) on the two cores: the native one (clippy, then the
# test build) in the background, the browser one in front. Separate target
# folders, so neither waits for the other's lock.
native() {
  # With the GPU backend (burn's wgpu) too, so `--features gpu` keeps building.
  log "cargo clippy -D warnings (with --features gpu)"
  cargo clippy --workspace --all-targets --features dqrm-trainer/gpu -q -- -D warnings
  log "building the workspace's tests"
  cargo test --workspace -q --no-run
}
native > target/native.log 2>&1 &
native_pid=$!
trap 'kill "$native_pid" 2>/dev/null || true' EXIT
log "cargo clippy -D warnings (the web app, wasm32)"
cargo clippy -q -p dqrm-web --all-targets --target wasm32-unknown-unknown --target-dir target/wasm --release -- -D warnings
build_web
# The plain wasm module of the Node hash check, sharing the app's build.
cargo build -q --release -p dqrm-wasm-golden --target wasm32-unknown-unknown --target-dir target/wasm
log "wasm-bindgen-test in headless Chromium (world hashes, heatmaps, 3D view)"
CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner CHROMEDRIVER=/usr/bin/chromedriver \
  cargo test --release -p dqrm-web --target wasm32-unknown-unknown --target-dir target/wasm --test browser 2>&1 | tee target/wasm-test.log
log "waiting for the native chain (clippy, test build)"
if ! wait "$native_pid"; then cat target/native.log; log "the native chain failed (above)"; exit 1; fi
cat target/native.log
log "cargo test"
cargo test --workspace -q 2>&1 | tee target/test.log
cat target/wasm-test.log >> target/test.log
passed=$(grep -Eo '[0-9]+ passed' target/test.log | awk '{s+=$1} END {print s+0}')
failed=$(grep -Eo '[0-9]+ failed' target/test.log | awk '{s+=$1} END {print s+0}')
log "all checks passed in $(( $(date +%s) - t0 )) s"
echo "tests: $passed passed, $failed failed"
