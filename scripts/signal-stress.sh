#!/usr/bin/env bash
# Stops a training cell with SIGTERM + SIGUSR1 (what `scontrol requeue` and the
# array script's trap send) at a random moment after its first checkpoint, TRIES
# times, and counts how each try ended: 75 (checkpointed, as it should), or a
# crash (139 SIGSEGV, 134 SIGABRT). README, "Paper scale on a cluster".
#
#   scripts/signal-stress.sh [TRIES] [OCTBENCH]      (default 40, build/octbench)
set -uo pipefail
cd "$(dirname "$0")/.."
TRIES=${1:-40}
OCTB=$(realpath "${2:-build/octbench}")
SUITE=$PWD/tests/slurm/suite.toml
CELL=markerB-inception-vol-3d-s1
WORK=$(mktemp -d "${TMPDIR:-/tmp}/octbench-signal-stress.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
declare -A ended
for k in $(seq "$TRIES"); do
  rm -rf "$WORK/run"
  "$OCTB" --threads 1 run "$SUITE" --scale slow --out "$WORK/run" --cells "$CELL" --cells-only \
    --no-cache >"$WORK/log" 2>&1 &
  pid=$!
  for _ in $(seq 600); do [ -f "$WORK/run/cells/$CELL/checkpoint-0.pt" ] && break; sleep 0.1; done
  sleep "0.$((RANDOM % 10))"
  kill -TERM "$pid" 2>/dev/null
  kill -USR1 "$pid" 2>/dev/null
  wait "$pid"
  rc=$?
  ended[$rc]=$((${ended[$rc]:-0} + 1))
  if [ "$rc" -ne 75 ]; then
    echo "try $k: exit $rc"
    grep -m 3 -E "crashed|corrupted|FAILED" "$WORK/log" | sed 's/^/  /'
  fi
done
summary=""
for rc in "${!ended[@]}"; do summary+=" exit $rc: ${ended[$rc]},"; done
echo "signal-stress: $TRIES tries of $("$OCTB" --version 2>/dev/null | head -1) on $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs):${summary%,}"
[ "${ended[75]:-0}" -eq "$TRIES" ]
