#!/usr/bin/env bash
# The paper's ablation (its Figure 4): DQN, DQN(AS), DQN(RS) and DQRM on one
# task, several seeds each, the same budget of batch steps; then one figure
# and table of greedy success against batch steps (`trainer compare`).
#   bash scripts/experiments.sh TASK BATCH_STEPS SEEDS...
#   e.g. bash scripts/experiments.sh stack 150 0 1 2
# Runs go to out/experiments/<task>/, the figure to out/experiments/<task>.svg.
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."

task=${1:?usage: experiments.sh TASK BATCH_STEPS SEEDS...}
steps=${2:?usage: experiments.sh TASK BATCH_STEPS SEEDS...}
shift 2
seeds=("${@:-0}")

ensure_toolchain
cargo build --release -q -p dqrm-trainer
trainer=target/release/trainer
runs=out/experiments/$task
mkdir -p "$runs"
for variant in dqn dqn-as dqn-rs dqrm; do
  for seed in "${seeds[@]}"; do
    log "$task $variant seed $seed: $steps batch steps"
    $trainer train --task "$task" --variant "$variant" --seed "$seed" --batch-steps "$steps" \
      --eval-every 10 --runs-dir "$runs"
  done
done
$trainer compare "$runs" --out "out/experiments/$task.svg"
