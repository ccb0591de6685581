#!/usr/bin/env bash
# A single-node SLURM cluster on this machine, for octbench's `slurm` tests and
# for trying `octbench submit` (docs/cluster.md). Debian 12's slurm-wlm runs
# as root without systemd: munged, then slurmctld, then slurmd, all reading
# one slurm.conf written here. Nothing outside $OCTBENCH_SLURM_DIR (or the older $OCTB_SLURM_DIR) (default
# /tmp/octbench-slurm) is written; /etc/munge/munge.key comes with the munge
# package.
#
#   scripts/slurm-local.sh up      install (scripts/install-deps.sh slurm), write
#                                  the configuration, start the daemons, wait until
#                                  the node is idle; prints the SLURM_CONF to export
#   scripts/slurm-local.sh down    stop the daemons by their PIDs
#   scripts/slurm-local.sh env     print `export SLURM_CONF=...`
#   scripts/slurm-local.sh status  sinfo of the local cluster
set -euo pipefail
cd "$(dirname "$0")/.."
D=${OCTBENCH_SLURM_DIR:-${OCTB_SLURM_DIR:-/tmp/octbench-slurm}}
CONF=$D/slurm.conf
export SLURM_CONF=$CONF

pid_alive() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

write_conf() {
  mkdir -p "$D/ctld" "$D/spool" "$D/munge"
  local cpus mem
  cpus=$(nproc)
  mem=$(awk '/MemTotal/ {print int($2 / 1024) - 1024}' /proc/meminfo)
  cat >"$CONF" <<EOF
# Written by scripts/slurm-local.sh: one node (this machine), no accounting.
ClusterName=octbench-local
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CryptoType=crypto/munge
StateSaveLocation=$D/ctld
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/slurmctld.log
SlurmdLogFile=$D/slurmd.log
SlurmctldPort=6817
SlurmdPort=6818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
JobRequeue=1
KillWait=30
MinJobAge=600
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=local Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
}

up() {
  bash scripts/install-deps.sh slurm
  write_conf
  if ! pid_alive "$D/munged.pid"; then
    munged --force --pid-file="$D/munged.pid" --socket="$D/munge/munge.socket.2" \
      --log-file="$D/munged.log" --seed-file="$D/munge/munged.seed"
  fi
  # The clients and daemons find munged's socket through the default path.
  if [ ! -S /run/munge/munge.socket.2 ]; then
    mkdir -p /run/munge
    ln -sf "$D/munge/munge.socket.2" /run/munge/munge.socket.2
  fi
  pid_alive "$D/slurmctld.pid" || slurmctld -f "$CONF"
  pid_alive "$D/slurmd.pid" || slurmd -f "$CONF" -N localhost
  for _ in $(seq 60); do
    if sinfo -h -N -o '%T' 2>/dev/null | grep -Eq '^(idle|mixed|allocated)'; then
      echo "slurm-local: up ($(nproc) CPUs); export SLURM_CONF=$CONF"
      return 0
    fi
    sleep 1
  done
  echo "slurm-local: the node did not become idle in 60 s; logs in $D" >&2
  sinfo -N >&2 || true
  tail -5 "$D/slurmctld.log" "$D/slurmd.log" >&2 || true
  return 1
}

down() {
  for p in slurmd slurmctld munged; do
    if pid_alive "$D/$p.pid"; then
      local pid
      pid=$(cat "$D/$p.pid")
      kill "$pid" || true
      # the daemons remove their pid files before they have ended: wait on the process
      for _ in $(seq 40); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
    fi
  done
  [ -L /run/munge/munge.socket.2 ] && rm -f /run/munge/munge.socket.2
  echo "slurm-local: down"
}

case ${1:-} in
  up) up ;;
  down) down ;;
  env) echo "export SLURM_CONF=$CONF" ;;
  status) sinfo -N ;;
  *) echo "usage: scripts/slurm-local.sh up|down|env|status" >&2; exit 2 ;;
esac
