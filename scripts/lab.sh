#!/usr/bin/env bash
# The first command of the README: installs what is missing, builds the
# trainer, and runs the project's main job. For now that is: oracle
# demonstrations for both tasks and a rendered scene, under out/.
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."

ensure_toolchain
log "building the trainer (release)"
cargo build --release -q -p dqrm-trainer
trainer=target/release/trainer
mkdir -p out
$trainer demos --task stack --n 100 --order arbitrary --out out/demos-stack.jsonl
$trainer demos --task kitting --n 100 --order fixed --out out/demos-kitting.jsonl
$trainer render --task kitting --seed 3 --out out/scene-kitting.png
$trainer render --task stack --seed 3 --out out/scene-stack.png
$trainer replay out/demos-kitting.jsonl
log "done: demonstrations and scenes are in out/; try '$trainer --help'"
