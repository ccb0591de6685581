#!/usr/bin/env bash
# Two octbench processes on one machine (README, "Sharing the machine"): the
# wall time of one training run alone and of two at once, with libgomp's
# default wait (an idle thread spins about 300,000 times before it sleeps:
# "spin") and with what octbench chooses (OMP_WAIT_POLICY=PASSIVE: it sleeps
# at once), at --threads N each. POLICIES="spin octbench PASSIVE
# GOMP_SPINCOUNT=N" picks the cases. Prints one line per case.
#
#   scripts/sharing-study.sh [BUILD] [THREADS] [EPOCHS]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build} threads=${2:-$(nproc)} epochs=${3:-3}
w=$(mktemp -d /tmp/octbench-sharing.XXXXXX)
trap 'rm -rf "$w"' EXIT
"$build/octbench" --threads "$threads" simulate --marker B --size 32x32x32 --count 300 \
  --split 240,30,30 --out "$w/b.h5" >/dev/null
train() {  # $1: output folder
  "$build/octbench" --threads "$threads" train --dataset "$w/b.h5" --architecture inception \
    --arch-param width=0.25 --representation vol --repr-param size=32 --split 3d \
    --epochs "$epochs" --lr 1e-3 --out "$1" >/dev/null 2>&1
}
set_policy() {  # the environment of one case
  unset OMP_WAIT_POLICY GOMP_SPINCOUNT
  case $1 in
    spin) export GOMP_SPINCOUNT=300000 ;;
    PASSIVE) export OMP_WAIT_POLICY=PASSIVE ;;
    GOMP_SPINCOUNT=*) export GOMP_SPINCOUNT=${1#GOMP_SPINCOUNT=} ;;
  esac
}
secs() { python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$1" "$2"; }
# "spin": libgomp's default spin count, given explicitly (octbench then keeps
# it); "octbench": nothing set, octbench's long commands choose PASSIVE.
for policy in ${POLICIES:-spin octbench}; do
  set_policy "$policy"
  t0=$(date +%s.%N); train "$w/alone-$policy"; t1=$(date +%s.%N)
  echo "wait policy $policy, --threads $threads: one run alone $(secs "$t0" "$t1") s"
  t0=$(date +%s.%N)
  train "$w/a-$policy" & p1=$!
  train "$w/b-$policy" & p2=$!
  wait $p1; ta=$(date +%s.%N); wait $p2; tb=$(date +%s.%N)
  echo "wait policy $policy, --threads $threads: two at once $(secs "$t0" "$ta") s and $(secs "$t0" "$tb") s"
done
# An import beside a training run (the needle data of ../shared, when there).
needle=../shared/data/oct-needle-laves2020/volumes
if [ -d "$needle" ] && [ -z "${NO_IMPORT:-}" ]; then
  for policy in ${POLICIES:-spin octbench}; do
    set_policy "$policy"
    "$build/octbench" --threads "$threads" import npz "$needle" --limit 2500 --size 64x64x64 \
      --out "$w/needle-$policy.h5" >/dev/null 2>&1 & pi=$!
    sleep 2
    t0=$(date +%s.%N); train "$w/beside-import-$policy"; t1=$(date +%s.%N)
    kill $pi 2>/dev/null || true; wait $pi 2>/dev/null || true
    echo "wait policy $policy, --threads $threads: one run beside an import $(secs "$t0" "$t1") s"
  done
fi
echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores"
