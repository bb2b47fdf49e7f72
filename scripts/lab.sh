#!/usr/bin/env bash
# The first command of the README: installs what is missing, builds the
# trainer, puts the shipped default runs (a trained stacking and kitting
# policy) into runs/, writes oracle demonstrations and scenes into out/, and
# opens the lab: the server on http://127.0.0.1:8080 (PORT=… to change),
# serving the runs, the demonstrations folder demos/ and the web app (built
# into web/dist by trunk; for live-reload development run `trunk serve` in
# web/, which proxies /api to this server).
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."

ensure_toolchain
ensure_web_tools
log "building the trainer (release)"
cargo build --release -q -p dqrm-trainer
build_web
trainer=target/release/trainer

mkdir -p runs demos out
for run in static/runs/*/; do
  name=$(basename "$run")
  [ -e "runs/$name" ] || { cp -r "$run" "runs/$name"; log "default run: runs/$name"; }
done
[ -s out/demos-stack.jsonl ] || $trainer demos --task stack --n 100 --order arbitrary --out out/demos-stack.jsonl
[ -s out/demos-kitting.jsonl ] || $trainer demos --task kitting --n 100 --order fixed --out out/demos-kitting.jsonl
$trainer render --task kitting --seed 3 --out out/scene-kitting.png
$trainer render --task stack --seed 3 --out out/scene-stack.png

url=http://127.0.0.1:${PORT:-8080}
log "opening the lab at $url (Ctrl-C stops it); try '$trainer --help'"
if [ -n "${DISPLAY:-}${WAYLAND_DISPLAY:-}" ] && command -v xdg-open >/dev/null; then
  (sleep 1 && xdg-open "$url" >/dev/null 2>&1) &
fi
exec $trainer serve --runs-dir runs --demos-dir demos --web-dir web/dist --bind "127.0.0.1:${PORT:-8080}"
