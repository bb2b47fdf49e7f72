#!/usr/bin/env bash
# The paper's ablation (its Figure 4) as a sweep: DQN, DQN(AS), DQN(RS) and
# DQRM on one task, several seeds each, the same budget of batch steps, run
# JOBS at a time (resumable: run it again to finish an interrupted sweep);
# then the figure with 95% bands, the table and summary.json.
#   bash scripts/experiments.sh TASK BATCH_STEPS SEEDS...
#   e.g. JOBS=2 bash scripts/experiments.sh stack 150 0 1 2
# The sweep is out/experiments/<task>-<batch steps>/.
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."

task=${1:?usage: experiments.sh TASK BATCH_STEPS SEEDS...}
steps=${2:?usage: experiments.sh TASK BATCH_STEPS SEEDS...}
shift 2
seeds=("${@:-0}")

ensure_toolchain
cargo build --release -q -p dqrm-trainer
trainer=target/release/trainer
sweep=out/experiments/$task-$steps
mkdir -p out/experiments
spec=out/experiments/$task-$steps.toml
seed_list=$(IFS=,; echo "${seeds[*]}")
cat >"$spec" <<SPEC
[fixed]
task = "$task"
batch_steps = $steps
eval_every = 10
[axes]
variant = ["dqn", "dqn-as", "dqn-rs", "dqrm"]
seed = [$seed_list]
SPEC
$trainer sweep plan "$spec" --out "$sweep"
$trainer sweep run "$sweep" --jobs "${JOBS:-1}"
$trainer compare "$sweep"
