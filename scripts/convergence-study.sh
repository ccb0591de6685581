#!/usr/bin/env bash
# The table of docs/training.md, "Convergence at CPU scale": Inception3D at
# width 0.25 on one simulated marker B set (1,000 volumes, 32³), one row per
# setting, with the wall time and each axis's MAE and aCC (from metrics.json).
# About 40 minutes on 2 cores. Pick rows with ROWS="1 5".
#
#   scripts/convergence-study.sh [BUILD] [WORK_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
build=$(realpath "${1:-build}")
work=${2:-$(mktemp -d /tmp/octbench-convergence.XXXXXX)}
mkdir -p "$work"
oct() { "$build/octbench" --threads 2 "$@"; }
b32=$work/b32-1000.h5 b64=$work/b64x16-1000.h5
[ -f "$b32" ] || oct simulate --marker B --count 1000 --split 800,100,100 --size 32x32x32 --seed 1 \
  --out "$b32" >/dev/null
cos="--schedule cosine --ema --split 6d"
rows=(
  "plateau-3d|$b32|--representation vol --split 3d --epochs 12 --lr 1e-3"
  "cosine|$b32|--representation vol $cos --epochs 12 --lr 3e-3"
  "cosine-lr1e-2|$b32|--representation vol $cos --epochs 12 --lr 1e-2"
  "cosine-batch8|$b32|--representation vol $cos --epochs 12 --lr 3e-3 --batch 8"
  "cosine-depth32|$b32|--representation vol --repr-param depth=32 $cos --epochs 12 --lr 3e-3"
  "cosine-40-epochs|$b32|--representation vol $cos --epochs 40 --lr 3e-3"
  "md-cosine|$b32|--representation md $cos --epochs 12 --lr 3e-3"
  "md64-cosine|$b64|--representation md $cos --epochs 12 --lr 3e-3"
)
printf '%-18s %7s %9s %9s %7s  %s\n' row seconds "pos (µm)" "ori (°)" "ori aCC" \
  "θx θy θz: MAE (aCC)"
for i in ${ROWS:-$(seq 1 ${#rows[@]})}; do
  IFS='|' read -r name data args <<<"${rows[$((i - 1))]}"
  if [ "$data" = "$b64" ] && [ ! -f "$b64" ]; then
    oct simulate --marker B --count 1000 --split 800,100,100 --size 64x64x16 --seed 1 \
      --out "$b64" >/dev/null
  fi
  start=$(date +%s.%N)
  # shellcheck disable=SC2086
  oct train --dataset "$data" --architecture inception --arch-param width=0.25 $args \
    --out "$work/$name" >"$work/$name.log" 2>&1
  secs=$(echo "$(date +%s.%N) - $start" | bc)
  python3 - "$work/$name/metrics.json" "$name" "$secs" <<'EOF'
import json, sys
m = json.load(open(sys.argv[1]))["metrics"]
p, o = m["position"], m["orientation"]
axes = " ".join(f"{e:.2f} ({a:.2f})" for e, a in zip(o["mae_per_component"], o["acc_per_component"]))
print(f'{sys.argv[2]:<18} {float(sys.argv[3]):7.0f} {p["mae"]["mean"]:9.1f} {o["mae"]["mean"]:9.3f} '
      f'{o["acc"]["mean"]:7.3f}  {axes}')
EOF
done
echo "runs in $work"
