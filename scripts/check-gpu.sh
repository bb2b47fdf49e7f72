#!/usr/bin/env bash
# The trainer with burn's wgpu backend (`--features gpu`): what a GPU user
# builds, linted as it compiles (clippy -D warnings), then trained and
# evaluated on whatever adapter wgpu finds: Mesa's software Vulkan
# (lavapipe, Debian's mesa-vulkan-drivers) on a machine without a GPU. Kept
# out of scripts/test.sh because compiling wgpu and cubecl for the test
# build ran 9¾ minutes on two cores here and had not ended.
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."
ensure_toolchain
apt_install mesa-vulkan-drivers
export RUSTC_WORKSPACE_WRAPPER=clippy-driver CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
log "building the trainer with --features gpu, clippy -D warnings on the way"
cargo test -q -p dqrm-trainer --features gpu --all-targets --no-run
log "training and evaluating on wgpu (trainer/tests/gpu.rs)"
cargo test -q -p dqrm-trainer --features gpu --test gpu
