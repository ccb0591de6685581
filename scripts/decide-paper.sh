#!/usr/bin/env bash
# `run --decide` over the suites of suites/paper with claims left inconclusive
# by their 3-seed lite run, one after another, then the findings of all of them
# with the before -> after table (docs/findings.md, "Deciding with more seeds").
#   scripts/decide-paper.sh OUT [SUITE...]
#     SUITE: links markers baseline architectures representations label_split (the default)
#   env: MAX_SEEDS (10), BUDGET_HOURS per suite (8), JOBS (2; one thread per cell),
#        OCTBENCH (build/octbench)
# Resumable: the same command goes on where it stopped (each suite's
# decide.json); a suite whose run folder already holds finished cells keeps
# them. One thread per cell, so the cell cache restores the cells another
# suite trained at one thread (the residual Inception cells of links are the
# Inception cells of markers, baseline and architectures).
set -euo pipefail
out=${1:-}
if [ -z "$out" ]; then
  echo "decide-paper: give the folder to write (OUT/SUITE for each suite)" >&2
  exit 2
fi
shift
suites=("$@")
[ ${#suites[@]} -eq 0 ] && suites=(links markers baseline architectures representations label_split)
root=$(cd "$(dirname "$0")/.." && pwd)
bin=${OCTBENCH:-$root/build/octbench}
for s in "${suites[@]}"; do
  if [ ! -f "$root/suites/paper/$s.toml" ]; then
    echo "decide-paper: no suite suites/paper/$s.toml" >&2
    exit 2
  fi
done
mkdir -p "$out"
for s in "${suites[@]}"; do
  echo "== $s: $(date -u +%FT%TZ)"
  "$bin" --threads 1 run "$root/suites/paper/$s.toml" --scale lite --decide \
    --max-seeds "${MAX_SEEDS:-10}" --budget-hours "${BUDGET_HOURS:-8}" --jobs "${JOBS:-2}" \
    --out "$out/$s"
done
"$root/scripts/paper-findings.sh" "$out" markdown
