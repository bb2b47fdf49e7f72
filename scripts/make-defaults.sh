#!/usr/bin/env bash
# Trains the default checkpoints shipped in static/checkpoints/<task>/ with
# the project's own training command, and keeps beside each its run config,
# its reward machine and its evaluation. Each run evaluates (on test seeds
# 0-19) and checkpoints at the same episodes; the checkpoint with the best of
# those evaluations is kept, then measured on 100 other test seeds (20-119):
#   bash scripts/make-defaults.sh [stack|kitting]...   (default: both)
# Settings per task are below; the run folders stay under out/default-runs/.
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."

ensure_toolchain
cargo build --release -q -p dqrm-trainer
trainer=target/release/trainer

declare -A settings=(
  [stack]="--variant dqrm --seed 0 --demos 10 --batch-steps 100 --eval-every 10 --checkpoint-every 10"
  [kitting]="--variant dqrm --seed 0 --demos 10 --batch-steps 1000 --eval-every 20 --checkpoint-every 20"
)

for task in "${@:-stack kitting}"; do
  for t in $task; do
    runs=out/default-runs/$t
    rm -rf "$runs"
    log "training the default $t checkpoint: trainer train --task $t ${settings[$t]}"
    # shellcheck disable=SC2086
    $trainer train --task "$t" ${settings[$t]} --runs-dir "$runs"
    run=$(ls -d "$runs"/*/)
    ckpt=$($trainer eval --checkpoint "$run" --best --episodes 1 | sed -E 's/.*"checkpoint":"([^"]+)".*/\1/')
    dest=static/checkpoints/$t
    rm -rf "$dest.tmp" && mkdir -p "$dest.tmp"
    cp "$ckpt/checkpoint.json" "$ckpt/model.bpk" "$ckpt/config.json" "$run/rm.json" "$dest.tmp/"
    rm -rf "$dest" && mv "$dest.tmp" "$dest"
    $trainer eval --checkpoint "$dest" --first-seed 20 --episodes 100 > "$dest/eval.json.tmp"
    mv "$dest/eval.json.tmp" "$dest/eval.json"
    log "$dest: $(cat "$dest/eval.json")"
  done
done
