#!/usr/bin/env bash
# Runs every suite of suites/paper/ at one scale and records how long each took.
#   scripts/time-paper-suites.sh [SCALE] [OUT]      (defaults: lite, results/paper-<scale>)
# Resumable: run it again after an interruption and finished cells are skipped
# (octbench run --resume); each attempt appends to OUT/times.log, one line per
# suite with wall, user and system seconds and peak resident memory.
# SUITES="markers baseline" picks suites and their order (default: all seven).
# OCTB_JOBS=2 runs each suite's cells two at a time (octbench run --jobs), with
# OCTB_THREADS (default 2) shared among them.
# OCTB_CELLS='markerB-*' runs only the matching cells of each suite
# (octbench run --cells; a suite with none that match fails with the list of its cells).
set -euo pipefail
scale=${1:-lite}
out=${2:-results/paper-$scale}
bin=${OCTBENCH:-build/octbench}
threads=${OCTB_THREADS:-2}
jobs=${OCTB_JOBS:-1}
cells=()
[ -n "${OCTB_CELLS:-}" ] && cells=(--cells "$OCTB_CELLS")
suites=${SUITES:-label_split representations markers architectures links occlusion baseline}
for s in $suites; do
  [ -f "suites/paper/$s.toml" ] || { echo "no suite suites/paper/$s.toml (SUITES='$suites')" >&2; exit 2; }
done
mkdir -p "$out/logs"
echo "start $(date -Is) scale $scale threads $threads jobs $jobs${OCTB_CELLS:+ cells $OCTB_CELLS} $(git rev-parse --short HEAD 2>/dev/null || true)" >> "$out/times.log"
t0=$(date +%s)
for s in $suites; do
  /usr/bin/time -f "$s wall %e s user %U s sys %S s maxrss %M kB" -a -o "$out/times.log" \
    "$bin" --threads "$threads" run "suites/paper/$s.toml" --scale "$scale" --out "$out/$s" --resume --jobs "$jobs" "${cells[@]}" \
    > "$out/logs/$s.log" 2>&1 || echo "$s failed (see $out/logs/$s.log)" >> "$out/times.log"
  tail -n 3 "$out/logs/$s.log"
done
echo "total $(( $(date +%s) - t0 )) s, end $(date -Is)" >> "$out/times.log"
cat "$out/times.log"
