#!/usr/bin/env bash
# Trains the default runs shipped in static/runs/<task>__dqrm__0__default/
# with the project's own training command. Each run evaluates (on test seeds
# 0-19) and checkpoints at the same episodes; the checkpoint with the best of
# those evaluations is kept (the others and the optimizer state are left
# out), `latest` names it, and eval.json measures it on 100 other test seeds
# (20-119). The run's config, RM, metrics, plots and the kept checkpoint's
# evaluation episodes ship with it, so the lab shows how it was trained.
#   bash scripts/make-defaults.sh [stack|kitting]...   (default: both)
# Training runs stay under out/default-runs/; REUSE=1 packages the runs
# already there instead of training again.
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."

ensure_toolchain
cargo build --release -q -p dqrm-trainer
trainer=target/release/trainer

# The shipped runs: today's defaults at the paper's camera, 320×160 (the
# CPU preset's network at stride 4). Kitting with the recipe that held on
# 5 seeds there (docs/RESULTS.md, "Why kitting fails at 320×160"): DQfD's
# margin loss on its demonstrations with a 7.5 mm radius, a target network
# every 20 batch steps, the weight average 0.95, leaky ReLUs, and places by
# the held block's centre. The kitting run shipped from 2026-12-17 to 21
# had the margin alone; those before 2026-12-17 were 64×32 runs with
# "--mask-invalid false --initial-q 0 --lr 3e-3 --lr-warmup 0" (git history
# of static/runs/).
paper="--resolution 320x160 --variant dqrm --seed 0 --demos 10"
kitting="--demo-margin 0.05 --demo-margin-radius 0.0075 --target-update-every 20 --policy-average 0.95"
kitting="$kitting --leaky-relu 0.1 --place block"
declare -A settings=(
  [stack]="$paper --batch-steps 100 --eval-every 10 --checkpoint-every 10"
  [kitting]="$paper $kitting --batch-steps 1000 --eval-every 20 --checkpoint-every 20"
)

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
    log "training the default $task run: trainer train --task $task ${settings[$task]}"
    # shellcheck disable=SC2086
    $trainer train --task "$task" ${settings[$task]} --runs-dir "$runs"
  fi
  package "$(ls -d "$runs"/*/ | head -1)" "$task"
done
# The index the web app bundles, so `trunk serve` alone explores these runs.
$trainer index static/runs
