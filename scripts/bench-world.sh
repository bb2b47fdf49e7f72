#!/usr/bin/env bash
# The world benchmark and its PyBullet peer, back to back in one go (the
# machine is noisy: only same-run ratios count). Needs the peers' virtualenv:
# bash ../shared/peers/setup.sh. Usage: scripts/bench-world.sh [REPS]
set -euo pipefail
cd "$(dirname "$0")/.."
reps=${1:-20}
py=${PEERS_VENV:-/tmp/peers-venv}/bin/python
peers=${PEERS_DIR:-../shared/peers}
cargo build --release -q -p dqrm-trainer
# One core for both: the targets are per core.
taskset -c 0 target/release/trainer bench world --reps "$reps"
taskset -c 0 "$py" "$peers/pybullet_pickplace.py" --reps "$reps"
