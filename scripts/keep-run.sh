#!/usr/bin/env bash
# Stage the finished cells of a run folder under results/ for a commit, so a
# long run goes on with `octbench run ... --out RUN --resume` on another
# machine: a cell whose metrics.json says ok is kept, not trained again.
#   scripts/keep-run.sh RUN [--dry-run]
# Stages, for every cell with metrics.json: every file but checkpoints, locks
# and task.json, and its model/ only where each file is under 2 MiB (an
# ensemble cell needs its members' models; a DenseNet3D model is about
# 1.4 MB, its checkpoint 7 MB). Also the run's plan.json, run.json, owner.json,
# reports and logs. A cell still training is left out: its checkpoint does
# not travel, so it starts again from epoch 0 elsewhere. Prints what it
# stages and the total size. Writes nothing but git's index.
set -euo pipefail
run=${1:-}
dry=${2:-}
if [ -z "$run" ] || [ ! -d "$run/cells" ]; then
  echo "keep-run: '${run}': not a run folder (give the --out of octbench run; it holds cells/)" >&2
  exit 2
fi
root=$(realpath "$(dirname "$0")/..")
run=$(realpath "$run")
case "$run" in
  "$root/results/"*) ;;
  *) echo "keep-run: '$run' is not under this repository's results/ folder" >&2; exit 2 ;;
esac
limit=$((2 * 1024 * 1024))
files=()
for f in plan.json run.json owner.json parallelism.json report.html table.md table.txt table.csv \
         table.tex README.md; do
  [ -f "$run/$f" ] && files+=("$run/$f")
done
kept=0 left=0
for cell in "$run"/cells/*/; do
  cell=${cell%/}
  if [ ! -f "$cell/metrics.json" ] || ! grep -q '"status": "ok"' "$cell/metrics.json"; then
    left=$((left + 1))
    continue
  fi
  kept=$((kept + 1))
  while IFS= read -r -d '' f; do
    name=$(basename "$f")
    case "$name" in checkpoint-*|.lock|task.json|*.partial-*) continue ;; esac
    size=$(stat -c %s "$f")
    if [ "$size" -ge "$limit" ]; then
      echo "keep-run: left out $f ($size bytes, over 2 MiB)" >&2
      continue
    fi
    files+=("$f")
  done < <(find "$cell" -type f -print0 | sort -z)
done
bytes=0
for f in "${files[@]}"; do bytes=$((bytes + $(stat -c %s "$f"))); done
echo "keep-run: $kept finished cells ($left not finished), ${#files[@]} files, $((bytes / 1024)) KiB"
if [ "$dry" = "--dry-run" ]; then
  printf '  %s\n' "${files[@]}"
  exit 0
fi
git -C "$root" add -f -- "${files[@]}"
