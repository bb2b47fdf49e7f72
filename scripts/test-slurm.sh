#!/usr/bin/env bash
# The sweep on a real Slurm cluster: a one-node cluster on this machine
# (scripts/slurm-cluster.sh), the Slurm test of trainer/tests/slurm.rs
# against it, and the daemons stopped however the test ends. A step of
# scripts/test.sh.
source "$(dirname "$0")/common.sh"
source "$(dirname "$0")/slurm-cluster.sh"
cd "$(dirname "$0")/.."
trap slurm_stop EXIT
log "starting a one-node Slurm cluster"
slurm_start
log "the sweep through Slurm (sbatch, a requeue, the same summary as a local run)"
# --workspace, as scripts/test.sh builds the tests: `-p dqrm-trainer` alone
# would unify features differently and compile the dependencies again.
cargo test -q --workspace --test slurm -- --ignored --nocapture 2>&1 | tee target/slurm-test.log
