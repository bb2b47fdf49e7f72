#!/usr/bin/env bash
# The network benchmark and its PyTorch peer, back to back in one go (the
# machine is noisy: only same-run ratios count), and the machine's peak as
# PyTorch's best 2048³ sgemm on the same threads. Needs the peers'
# virtualenv: bash ../shared/peers/setup.sh. Usage: scripts/bench-net.sh [REPS]
set -euo pipefail
cd "$(dirname "$0")/.."
reps=${1:-5}
threads=${THREADS:-2}
py=${PEERS_VENV:-/tmp/peers-venv}/bin/python
peers=${PEERS_DIR:-../shared/peers}
cargo build --release -q -p dqrm-trainer
trainer=target/release/trainer
torch() { "$py" "$peers/torch_fcn_step.py" --threads "$threads" "$@"; }

# The CPU preset (64×32, base 8, 1 block; stacking DQRM's 6 input channels).
$trainer bench net --preset cpu --reps "$reps"
torch --res 64x32 --in-ch 6 --base 8 --blocks 1 --reps "$reps"
torch --res 64x32 --in-ch 6 --base 8 --blocks 1 --reps "$reps" --channels-last
# The paper preset (ResNet43_8s at 320×160) at batch 2: a batch-64 step
# takes minutes on this CPU (convolutions scale linearly with the batch).
$trainer bench net --preset paper --batch 2 --reps 2
torch --res 320x160 --in-ch 6 --base 64 --blocks 2 --batch 2 --reps 2 --channels-last

"$py" - "$threads" <<'EOF'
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
