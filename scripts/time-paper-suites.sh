#!/usr/bin/env bash
# Runs every suite of suites/paper/ at one scale and records how long each took.
#   scripts/time-paper-suites.sh [SCALE] [OUT]      (defaults: lite, results/paper-<scale>)
# Resumable: run it again after an interruption and finished cells are skipped
# (octbench run --resume); each attempt appends to OUT/times.log, one line per
# suite with wall, user and system seconds and peak resident memory.
# SUITES="markers baseline" picks suites and their order (default: all seven).
# OCTBENCH_JOBS=2 runs each suite's cells two at a time (octbench run --jobs;
# default auto: chosen by measurement), with OCTBENCH_THREADS (default 2) shared
# among them. OCTBENCH_CELLS='markerB-*' runs only the matching cells of each suite
# (octbench run --cells; a suite with none that match fails with the list of its cells).
# The older names OCTB_JOBS, OCTB_THREADS and OCTB_CELLS are still read.
set -euo pipefail
scale=${1:-lite}
out=${2:-results/paper-$scale}
bin=${OCTBENCH:-build/octbench}
threads=${OCTBENCH_THREADS:-${OCTB_THREADS:-2}}
jobs=${OCTBENCH_JOBS:-${OCTB_JOBS:-auto}}
cells_glob=${OCTBENCH_CELLS:-${OCTB_CELLS:-}}
cells=()
[ -n "$cells_glob" ] && cells=(--cells "$cells_glob")
suites=${SUITES:-label_split representations markers architectures links occlusion baseline}
for s in $suites; do
  [ -f "suites/paper/$s.toml" ] || { echo "no suite suites/paper/$s.toml (SUITES='$suites')" >&2; exit 2; }
done
mkdir -p "$out/logs"
echo "start $(date -Is) scale $scale threads $threads jobs $jobs${cells_glob:+ cells $cells_glob} $(git rev-parse --short HEAD 2>/dev/null || true)" >> "$out/times.log"
t0=$(date +%s)
for s in $suites; do
  /usr/bin/time -f "$s wall %e s user %U s sys %S s maxrss %M kB" -a -o "$out/times.log" \
    "$bin" --threads "$threads" run "suites/paper/$s.toml" --scale "$scale" --out "$out/$s" --resume --jobs "$jobs" "${cells[@]}" \
    > "$out/logs/$s.log" 2>&1 || echo "$s failed (see $out/logs/$s.log)" >> "$out/times.log"
  tail -n 3 "$out/logs/$s.log"
done
echo "total $(( $(date +%s) - t0 )) s, end $(date -Is)" >> "$out/times.log"
cat "$out/times.log"
