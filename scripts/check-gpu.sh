#!/usr/bin/env bash
# The trainer with burn's wgpu backend (`--features gpu`), linted: what a GPU
# user builds. Kept out of scripts/test.sh because compiling wgpu and cubecl
# for the test build ran 9¾ minutes on two cores here and had not ended.
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."
ensure_toolchain
log "cargo clippy -p dqrm-trainer --features gpu -D warnings"
cargo clippy -q -p dqrm-trainer --all-targets --features gpu -- -D warnings
log "the GPU build checks"
