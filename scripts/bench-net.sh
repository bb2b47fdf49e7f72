#!/usr/bin/env bash
# The network benchmark and its PyTorch peer, alternating in one go (the
# machine is noisy: only same-run ratios count), then the machine's peak as
# PyTorch's best 2048³ sgemm on the same threads, then a summary: each
# side's best median over the rounds, and each round's ratio. Needs the
# peers' virtualenv: bash ../shared/peers/setup.sh.
# Usage: scripts/bench-net.sh [REPS] [ROUNDS]
set -euo pipefail
cd "$(dirname "$0")/.."
reps=${1:-5}
rounds=${2:-3}
threads=${THREADS:-2}
py=${PEERS_VENV:-/tmp/peers-venv}/bin/python
peers=${PEERS_DIR:-../shared/peers}
cargo build --release -q -p dqrm-trainer
trainer=target/release/trainer
# A PyTorch side that crashes is reported and skipped: torch 2.15.0 (what
# setup.sh installed on 2026-12-17) aborts with "double free or corruption"
# on channels-last tensors at 160×80 and above, the peer's own network too.
crashed() { echo "# pytorch $* exited with status $?; no measurement" >&2; }
torch() { "$py" "$peers/torch_fcn_step.py" --threads "$threads" "$@" || crashed "$@"; }
# The peer's step on the CPU preset as it runs at a larger camera (stride, skips).
torch_preset() { PEERS_DIR="$peers" "$py" scripts/torch_fcn_preset.py --threads "$threads" "$@" || crashed "$@"; }
log=$(mktemp)
trap 'rm -f "$log"' EXIT

for round in $(seq "$rounds"); do
  echo "# round $round of $rounds" >&2
  {
    # The CPU preset (64×32, base 8, 1 block; stacking DQRM's 6 input channels).
    $trainer bench net --preset cpu --reps "$reps"
    torch --res 64x32 --in-ch 6 --base 8 --blocks 1 --reps "$reps"
    torch --res 64x32 --in-ch 6 --base 8 --blocks 1 --reps "$reps" --channels-last
    # The CPU preset at 160×80 (stride 2) and at the paper's 320×160
    # (stride 4), skips on both sides.
    for res in 160x80:2 320x160:4; do
      $trainer bench net --preset cpu --res "${res%:*}" --reps "$reps"
      torch_preset --res "${res%:*}" --stride "${res#*:}" --skips --in-ch 6 --base 8 --blocks 1 --reps "$reps"
      torch_preset --res "${res%:*}" --stride "${res#*:}" --skips --in-ch 6 --base 8 --blocks 1 --reps "$reps" --channels-last
    done
    # The paper preset (ResNet43_8s at 320×160) at batch 2: a batch-64 step
    # takes minutes on this CPU (convolutions scale linearly with the batch).
    $trainer bench net --preset paper --batch 2 --reps 2
    torch --res 320x160 --in-ch 6 --base 64 --blocks 2 --batch 2 --reps 2 --channels-last
  } | sed "s/^{/{\"round\": $round, /" | tee -a "$log"
done

"$py" - "$threads" <<'EOF' | tee -a "$log"
import json, sys, time
import torch
torch.set_num_threads(int(sys.argv[1]))
n = 2048
a, b = torch.randn(n, n), torch.randn(n, n)
for _ in range(3):
    a @ b
best = min((lambda t0: (a @ b, time.perf_counter() - t0)[1])(time.perf_counter()) for _ in range(10))
print(json.dumps({"peer": "torch", "what": "sgemm_2048", "threads": int(sys.argv[1]),
                  "min_s": best, "gflop_per_s": 2 * n**3 / best / 1e9}))
EOF

"$py" - "$log" <<'EOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.startswith("{")]
def key(r):
    side = r["peer"] + (" channels-last" if r.get("channels_last") else "")
    net = f'{r["res"]} base {r["base"]} blocks {r["blocks"]} stride {r.get("stride", 1)} batch {r["batch"]}'
    return (net, r["what"], side)
runs = {}
for r in rows:
    if "round" in r:
        runs.setdefault(key(r), {})[r["round"]] = r["median_s"]
print("\n# summary: median seconds per round; burn ÷ each PyTorch layout in the same round")
for net in sorted({k[0] for k in runs}):
    for what in sorted({k[1] for k in runs if k[0] == net}):
        sides = {k[2]: v for k, v in runs.items() if k[:2] == (net, what)}
        burn = sides.pop("burn", {})
        for side, v in sorted(sides.items()):
            print(f"{net} {what} vs {side}: burn {min(burn.values()):.4f} s, {side} {min(v.values()):.4f} s (best rounds); "
                  "ratios " + " ".join(f"{burn[i] / v[i]:.2f}" for i in sorted(v) if i in burn))
EOF
