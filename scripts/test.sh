#!/usr/bin/env bash
# The second command of the README, and what CI runs: every test.
# Formatting, clippy with warnings as errors, the wasm build of the library,
# and the whole workspace's tests (unit, integration and end-to-end).
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."

ensure_toolchain
ensure_node
t0=$(date +%s)
log "cargo fmt --check"
cargo fmt --all -- --check
# With the GPU backend (burn's wgpu) too, so `--features gpu` keeps building.
log "cargo clippy -D warnings (with --features gpu)"
cargo clippy --workspace --all-targets --features dqrm-trainer/gpu -q -- -D warnings
log "building shared for wasm32-unknown-unknown (and the hash-check module)"
# Dependencies at opt-level 1 (not the dev profile's 3): the build takes half
# the time, the 40 hashed episodes still run in about a second, and the
# hashes cannot differ (Rust never reorders float arithmetic).
cargo build -q -p dqrm-shared -p dqrm-wasm-golden --target wasm32-unknown-unknown --target-dir target/wasm \
  --config 'profile.dev.package."*".opt-level=1'
log "cargo test"
cargo test --workspace -q 2>&1 | tee target/test.log
passed=$(grep -Eo '[0-9]+ passed' target/test.log | awk '{s+=$1} END {print s+0}')
failed=$(grep -Eo '[0-9]+ failed' target/test.log | awk '{s+=$1} END {print s+0}')
log "all checks passed in $(( $(date +%s) - t0 )) s"
echo "tests: $passed passed, $failed failed"
