#!/usr/bin/env bash
# The figures of docs/RELIABILITY.md at their full sizes: 500+ hostile
# requests, 100 concurrent uploads and 50 downloads, 20 kill -9s of
# training and 20 of the server during uploads; loopback only, bounded
# loops. CI runs the same tests at short sizes (cargo test).
source "$(dirname "$0")/common.sh"
cd "$(dirname "$0")/.."
ensure_toolchain
mkdir -p target
log "the reliability tests at full size (a few minutes)"
DQRM_RELIABILITY=full cargo test -q -p dqrm-trainer --test reliability -- --test-threads 1 --nocapture 2>&1 |
  tee target/reliability.log
grep '^figure: ' target/reliability.log | sed 's/^figure: //' > target/reliability.jsonl
log "figures: target/reliability.jsonl"
cat target/reliability.jsonl
