#!/usr/bin/env bash
# The nightly detector measured on real runs (docs/nightly.md, README "Nightly
# runs"): NIGHTS nights of the quick suite at smoke with rotating seeds and no
# code change (pure seed noise), then PLANTED nights with every prediction
# error times SCALE (OCTBENCH_FAULT_ERROR_SCALE). Prints the alarms of the
# noise nights and the verdict of the planted ones.
#   scripts/nightly-study.sh [HISTORY_DIR] [NIGHTS=30] [PLANTED=2] [SCALE=1.3]
set -euo pipefail
dir=${1:-results/nightly-study}
nights=${2:-30}
planted=${3:-2}
scale=${4:-1.3}
octb=${OCTB:-build/octbench}
suite=${SUITE:-suites/quick.toml}
rm -rf "$dir"
noise_alarms=0
for ((k = 1; k <= nights + planted; ++k)); do
  date=$(date -u -d "2027-01-01 +$((k - 1)) days" +%F)
  env=()
  [[ $k -gt $nights ]] && env=(OCTBENCH_FAULT_ERROR_SCALE="$scale")
  set +e
  env "${env[@]}" OCTBENCH_CELL_CACHE=off "$octb" nightly "$suite" --history "$dir" --scale smoke \
    --rotate-seeds 3 --date "$date" --sha "study$k" > "$dir.night-$k.log" 2>&1
  rc=$?
  set -e
  echo "night $k ($date): exit $rc$([[ $k -gt $nights ]] && echo " (planted: errors x $scale)")"
  [[ $k -le $nights && $rc -ne 0 ]] && noise_alarms=$((noise_alarms + 1))
done
echo "noise nights with an alarm: $noise_alarms of $nights"
"$octb" history "$dir" | tail -n 12
