#!/usr/bin/env bash
# Wall clock of one sweep of 8 stacking DQRM cells (seeds 0-7, 30 batch
# steps each), run three ways back to back on this machine: `sweep run
# --jobs 1`, `--jobs 2`, and through a one-node Slurm cluster
# (scripts/slurm-cluster.sh, one core per task). Prints one JSON line each,
# and checks the three summary.json files are equal.
#   bash scripts/bench-sweep.sh [BATCH_STEPS]
source "$(dirname "$0")/common.sh"
source "$(dirname "$0")/slurm-cluster.sh"
cd "$(dirname "$0")/.."
steps=${1:-30}
cargo build --release -q -p dqrm-trainer
trainer=$PWD/target/release/trainer
out=$(mktemp -d /tmp/dqrm-bench-sweep.XXXXXX)
trap 'slurm_stop; rm -rf "$out"' EXIT
cat >"$out/spec.toml" <<SPEC
[fixed]
task = "stack"
variant = "dqrm"
batch_steps = $steps
eval_every = 10
[axes]
seed = [0, 1, 2, 3, 4, 5, 6, 7]
SPEC
slurm_start
now() { date +%s.%N; }
report() { printf '{"how":"%s","cells":8,"batch_steps":%s,"wall_s":%.1f}\n' "$1" "$steps" "$(echo "$3 - $2" | bc)"; }
for jobs in 1 2; do
  $trainer sweep plan "$out/spec.toml" --out "$out/jobs$jobs" >/dev/null 2>&1
  t0=$(now); $trainer sweep run "$out/jobs$jobs" --jobs $jobs 2>/dev/null; t1=$(now)
  report "sweep run --jobs $jobs" "$t0" "$t1"
  $trainer compare "$out/jobs$jobs" >/dev/null 2>&1
done
$trainer sweep plan "$out/spec.toml" --out "$out/slurm" >/dev/null 2>&1
t0=$(now)
job=$($trainer sweep slurm "$out/slurm" --submit --cpus-per-task 1 2>/dev/null)
while [ -n "$(squeue -h -j "$job" 2>/dev/null)" ]; do sleep 0.5; done
t1=$(now)
report "Slurm (1 node, 2 cores, 1 per task)" "$t0" "$t1"
$trainer compare "$out/slurm" >/dev/null 2>&1
cmp "$out/jobs1/summary.json" "$out/jobs2/summary.json" && cmp "$out/jobs1/summary.json" "$out/slurm/summary.json" \
  && log "the three summary.json files are equal"
