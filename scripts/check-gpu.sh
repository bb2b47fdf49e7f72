#!/usr/bin/env bash
# The trainer with burn's wgpu backend (`--features gpu`), linted as it
# compiles (clippy -D warnings), then trained and evaluated on whatever
# adapter wgpu finds: Mesa's software Vulkan (lavapipe, Debian's
# mesa-vulkan-drivers) on a machine without a GPU (trainer/tests/gpu.rs).
# A step of scripts/test.sh, after the workspace's tests: it reuses their
# build. The build's features and the GPU crates' opt-level are set so
# that only what the GPU adds is compiled again (trainer/Cargo.toml,
# scripts/gpu-build.toml).
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."
ensure_toolchain
apt_install mesa-vulkan-drivers
# Features that `--features gpu` would change in a crate the CPU build has
# (each one compiles that crate and all above it again): burn's own crates
# only, unless a dependency's update added another (trainer/Cargo.toml).
features() {
  # One line per crate and version: every feature it is built with, sorted.
  cargo tree -q --workspace "$@" --prefix none --format '{p}|{f}' | sed 's/ (\*)//; s/ (proc-macro)//; s| (/[^)]*)||' |
    awk -F'|' '$1 != "" { print $1 "|"; n = split($2, f, ","); for (i = 1; i <= n; i++) print $1 "|" f[i] }' | LC_ALL=C sort -u |
    awk -F'|' '$1 != c { if (NR > 1) print c "|" s; c = $1; s = "" } $2 != "" { s = s $2 " " } END { print c "|" s }'
}
cpu=$(features) gpu=$(features --features dqrm-trainer/gpu)
changed=$(LC_ALL=C join -t'|' <(echo "$cpu") <(echo "$gpu") |
  awk -F'|' '$2 != $3 && $1 !~ /^(burn|burn-[a-z]+|dqrm-trainer) / { print "  " $1 ": " $2 "-> " $3 }')
[ -z "$changed" ] || log "the GPU build changes these crates' features, so it compiles them and all above them again (pin them in trainer/Cargo.toml):
$changed"
# scripts/gpu-build.toml builds every crate that only the GPU build has at
# opt-level 0, and no crate the test build shares (it would compile again).
crates() { cut -d' ' -f1 | LC_ALL=C sort -u; }
named=$(sed -n 's/^\([A-Za-z0-9_-]*\) = { opt-level = [0-9] }$/\1/p' scripts/gpu-build.toml | LC_ALL=C sort -u)
missing=$(LC_ALL=C comm -13 <(echo "$cpu" | crates) <(echo "$gpu" | crates) | LC_ALL=C comm -23 - <(echo "$named"))
shared=$(LC_ALL=C comm -12 <(echo "$cpu" | crates) <(echo "$named") | grep -Ev '^(burn|burn-[a-z]+|dqrm-[a-z]+)$' || true)
[ -z "$missing" ] || log "only the GPU build has these crates; name them in scripts/gpu-build.toml (opt-level 0): $(echo $missing)"
[ -z "$shared" ] || log "scripts/gpu-build.toml names crates the test build has too, so the GPU build compiles them again: $(echo $shared)"
export RUSTC_WORKSPACE_WRAPPER=clippy-driver CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
log "the GPU backend: building the trainer with --features gpu (clippy -D warnings on the way), then training and evaluating on wgpu"
# --workspace, as scripts/test.sh builds: features unify as in its build.
cargo test -q --workspace --features dqrm-trainer/gpu --config scripts/gpu-build.toml --test gpu 2>&1 | tee target/gpu-test.log
