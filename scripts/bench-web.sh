#!/usr/bin/env bash
# The browser lab's benchmark: wasm sizes, page interactive time, heatmaps
# per state in the worker, the 3D view's frame rate (headless Chromium,
# SwiftShader's software WebGL 2 on this machine). Numbers go to
# docs/BENCHMARKS.md.
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."

ensure_toolchain
ensure_web_tools
ensure_browser
build_web
cargo build -q -p dqrm-trainer -p dqrm-e2e --bin trainer --bin bench-web
echo "| file | bytes | gzip -9 |"
echo "|---|---|---|"
for f in web/dist/*.wasm web/dist/*.js; do
  echo "| $(basename "$f") | $(stat -c %s "$f") | $(gzip -9 -c "$f" | wc -c) |"
done
target/debug/bench-web
