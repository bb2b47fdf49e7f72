#!/usr/bin/env bash
# Trains the default runs shipped in static/runs/<task>__dqrm__0__default/
# with the project's own training command. Each run evaluates (on test seeds
# 0-19) and checkpoints as its recipe says; of the checkpoints saved where
# it evaluated, the one with the best evaluation is kept (the others and
# the optimizer state are left out), `latest` names it, and eval.json
# measures it on 100 other test seeds (20-119). The run's config, RM,
# metrics, plots and the kept checkpoint's
# evaluation episodes ship with it, so the lab shows how it was trained.
#   bash scripts/make-defaults.sh [stack|kitting]...   (default: both)
# Training runs stay under out/default-runs/; REUSE=1 packages the runs
# already there instead of training again.
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."

ensure_toolchain
cargo build --release -q -p dqrm-trainer
trainer=target/release/trainer

# The shipped runs: the default recipes at the paper's camera, 320x160
# (kitting-320 and stack-320, `trainer recipes`), with nothing else.
package() {  # package RUN TASK
  local run=$1 t=$2
  local ckpt step dest
  ckpt=$($trainer eval --checkpoint "$run" --best --episodes 1 | sed -E 's/.*"checkpoint":"([^"]+)".*/\1/')
  step=$(basename "$ckpt")
  dest=static/runs/${t}__dqrm__0__default
  rm -rf "$dest.tmp" && mkdir -p "$dest.tmp/checkpoints/$step" "$dest.tmp/episodes"
  cp "$run"/{config.json,rm.json,metrics.jsonl} "$run"/*.svg "$dest.tmp/"
  cp "$ckpt"/{checkpoint.json,model.bpk,config.json} "$dest.tmp/checkpoints/$step/"
  cp "$run/episodes/eval-$step.jsonl" "$dest.tmp/episodes/"
  echo "$step" > "$dest.tmp/latest"
  rm -rf "$dest" && mv "$dest.tmp" "$dest"
  $trainer eval --checkpoint "$dest" --first-seed 20 --episodes 100 > "$dest/eval.json.tmp"
  mv "$dest/eval.json.tmp" "$dest/eval.json"
  log "$dest ($step): $(cat "$dest/eval.json")"
}

for task in ${@:-stack kitting}; do
  runs=out/default-runs/$task
  if [ "${REUSE:-0}" != 1 ] || ! ls -d "$runs"/*/ >/dev/null 2>&1; then
    rm -rf "$runs"
    log "training the default $task run: trainer train --task $task --resolution 320x160"
    $trainer train --task "$task" --resolution 320x160 --runs-dir "$runs"
  fi
  package "$(ls -d "$runs"/*/ | head -1)" "$task"
done
# The index the web app bundles, so `trunk serve` alone explores these runs.
$trainer index static/runs
