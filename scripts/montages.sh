#!/usr/bin/env bash
# The dataset montages of the README (docs/images/marker_a.png, marker_b.png,
# occlusion.png): simulates a few volumes of each set at 64³ and shows the one
# whose marker lies nearest the centre of the field of view (smallest
# t_x² + t_y²), so that the central B-scans cut through it. Prints the index
# and pose of each for the captions.
#
#   scripts/montages.sh [BUILD] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build} out=${2:-docs/images}
w=$(mktemp -d /tmp/octbench-montages.XXXXXX)
trap 'rm -rf "$w"' EXIT
n=16
for set in marker_a marker_b occlusion; do
  case $set in
    marker_a) args=(--marker A) ;;
    marker_b) args=(--marker B) ;;
    occlusion) args=(--marker B --occlusion) ;;
  esac
  "$build/octbench" --threads "$(nproc)" simulate "${args[@]}" --size 64x64x64 --count $n \
    --split $n,0,0 --seed 1 --out "$w/$set.h5" >/dev/null
  best="" best_r=""
  for i in $(seq 0 $((n - 1))); do
    line=$("$build/octbench" show "$w/$set.h5" --index "$i" --out "$w/$set-$i.png")
    r=$(echo "$line" | sed -E 's/.*t = \(([-0-9.]+), ([-0-9.]+),.*/\1 \2/' | awk '{print $1*$1 + $2*$2}')
    if [ -z "$best_r" ] || awk -v a="$r" -v b="$best_r" 'BEGIN { exit !(a < b) }'; then
      best=$i best_r=$r best_line=$line
    fi
  done
  cp "$w/$set-$best.png" "$out/$set.png"
  echo "$set.png: ${best_line#wrote *: }"
done
