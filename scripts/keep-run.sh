#!/usr/bin/env bash
# Stage the finished cells of a run folder under results/ for a commit, so a
# long run goes on with `octbench run ... --out RUN --resume` on another
# machine: a cell whose metrics.json says ok is kept, not trained again.
#   scripts/keep-run.sh RUN [--dry-run] [--no-models]
# Stages, for every cell with metrics.json: every file but checkpoints, locks
# and task.json, and its model/ only where each file is under 2 MiB (an
# ensemble cell needs its members' models; a DenseNet3D model is about
# 1.4 MB, its checkpoint 7 MB). --no-models leaves every cell's model/ out
# (findings, tables and reports need only metrics.json and predictions.csv;
# a lite Inception3D cell's model is 2.4 MB). Also the run's own files outside cells/
# (plan.json, run.json, decide.json, reports, figures, logs) by the same rule,
# but not selections/ (the cells each live process has taken: per process). A cell still training is left out: its checkpoint does
# not travel, so it starts again from epoch 0 elsewhere. Prints what it
# stages and the total size. Writes nothing but git's index.
set -euo pipefail
run=${1:-}
dry='' no_models=''
for a in "${@:2}"; do
  case "$a" in
    --dry-run) dry=$a ;;
    --no-models) no_models=1 ;;
    *) echo "keep-run: unknown option '$a' (--dry-run, --no-models)" >&2; exit 2 ;;
  esac
done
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
# one file, unless it is a checkpoint, a lock, a task's own record or 2 MiB or more
take() {
  local f=$1 name size
  name=$(basename "$f")
  case "$name" in checkpoint-*|.lock|task.json|*.partial-*) return ;; esac
  size=$(stat -c %s "$f")
  if [ "$size" -ge "$limit" ]; then
    echo "keep-run: left out $f ($size bytes, over 2 MiB)" >&2
    return
  fi
  files+=("$f")
}
# the run's own files (plan, run.json, decide.json, reports, figures, logs ...)
while IFS= read -r -d '' f; do take "$f"; done \
  < <(find "$run" \( -path "$run/cells" -o -path "$run/selections" \) -prune -o -type f -print0 |
      sort -z)
kept=0 left=0
for cell in "$run"/cells/*/; do
  cell=${cell%/}
  if [ ! -f "$cell/metrics.json" ] || ! grep -q '"status": "ok"' "$cell/metrics.json"; then
    left=$((left + 1))
    continue
  fi
  kept=$((kept + 1))
  if [ -n "$no_models" ]; then
    while IFS= read -r -d '' f; do take "$f"; done \
      < <(find "$cell" -path "$cell/model" -prune -o -type f -print0 | sort -z)
  else
    while IFS= read -r -d '' f; do take "$f"; done < <(find "$cell" -type f -print0 | sort -z)
  fi
done
bytes=0
for f in "${files[@]}"; do bytes=$((bytes + $(stat -c %s "$f"))); done
echo "keep-run: $kept finished cells ($left not finished), ${#files[@]} files, $((bytes / 1024)) KiB"
if [ "$dry" = "--dry-run" ]; then
  printf '  %s\n' "${files[@]}"
  exit 0
fi
git -C "$root" add -f -- "${files[@]}"
