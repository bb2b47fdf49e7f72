#!/usr/bin/env bash
# A one-node Slurm cluster on this machine for the sweep tests (Debian's
# slurm-wlm and munge, Slurm 22.05), as root, without systemd or cgroups:
#   source scripts/slurm-cluster.sh; slurm_start; …; slurm_stop
# slurm_start writes a fresh config under a temporary folder, exports
# SLURM_CONF, starts munged, slurmctld and slurmd in the foreground (so
# their PIDs are known) and waits for the node to be idle; slurm_stop stops
# exactly those processes, by PID. Callers trap slurm_stop on EXIT.

SLURM_PIDS=()
SLURM_TMP=""

slurm_stop() {
  local pid
  for pid in "${SLURM_PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${SLURM_PIDS[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null || true
  done
  SLURM_PIDS=()
  [ -n "$SLURM_TMP" ] && rm -rf "$SLURM_TMP"
  SLURM_TMP=""
}

slurm_start() {
  apt_install slurm-wlm munge
  SLURM_TMP=$(mktemp -d /tmp/dqrm-slurm.XXXXXX)
  local t=$SLURM_TMP host
  host=$(hostname)
  mkdir -p "$t/state" "$t/spool" /run/munge /var/log/munge /var/lib/munge
  # A random key in munge's default key file, owned by munge, mode 400.
  head -c 1024 /dev/urandom > /etc/munge/munge.key
  chown munge:munge /etc/munge/munge.key /run/munge /var/log/munge /var/lib/munge 2>/dev/null || true
  chmod 400 /etc/munge/munge.key
  munged --force -F >"$t/munged.log" 2>&1 &
  SLURM_PIDS+=($!)
  cat >"$t/slurm.conf" <<EOF
ClusterName=dqrm
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
StateSaveLocation=$t/state
SlurmdSpoolDir=$t/spool
SlurmctldPidFile=$t/slurmctld.pid
SlurmdPidFile=$t/slurmd.pid
SlurmctldLogFile=$t/slurmctld.log
SlurmdLogFile=$t/slurmd.log
JobCompType=jobcomp/none
NodeName=$host CPUs=$(nproc) RealMemory=20000 State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
  export SLURM_CONF=$t/slurm.conf
  for _ in $(seq 50); do [ -S /run/munge/munge.socket.2 ] && break; sleep 0.1; done
  slurmctld -D -f "$SLURM_CONF" >"$t/slurmctld.out" 2>&1 &
  SLURM_PIDS+=($!)
  slurmd -D -f "$SLURM_CONF" >"$t/slurmd.out" 2>&1 &
  SLURM_PIDS+=($!)
  for _ in $(seq 300); do
    sinfo -h -o '%t' 2>/dev/null | grep -q '^idle' && return 0
    sleep 0.2
  done
  log "the Slurm node did not come up; its logs:"
  tail -n 20 "$t"/slurmctld.log "$t"/slurmd.log "$t"/munged.log >&2 || true
  return 1
}
