#!/usr/bin/env bash
# One findings table for a run of suites/paper/ (docs/findings.md).
#   scripts/paper-findings.sh OUT [REPORTER]    (OUT as scripts/time-paper-suites.sh writes it;
#                                                REPORTER: console (default), markdown, csv, latex, json)
# Prints `octbench findings` over every suite folder of OUT: each claim with the
# paper's two numbers, ours, the paired difference with its 95 % CI, p and the
# verdict, one summary line over all of them, the suites still running and
# the training each of them has left (`octbench status`).
# Then names the suites of suites/paper/ that have no folder in OUT yet, so a
# partial run is never read as a whole one. Reads only.
set -euo pipefail
out=${1:-}
reporter=${2:-console}
bin=${OCTBENCH:-$(dirname "$0")/../build/octbench}
if [ -z "$out" ] || [ ! -d "$out" ]; then
  echo "paper-findings: '${out}': no such folder (give the OUT of scripts/time-paper-suites.sh)" >&2
  exit 2
fi
dirs=() missing=()
# every suite of suites/paper/, as the repository has them
paper=$(cd "$(dirname "$0")/../suites/paper" && ls ./*.toml | sed 's|^\./||; s|\.toml$||')
for s in $paper; do
  if [ -d "$out/$s" ]; then dirs+=("$out/$s"); else missing+=("$s"); fi
done
if [ ${#dirs[@]} -eq 0 ]; then
  echo "paper-findings: $out holds no suite of suites/paper yet (run scripts/time-paper-suites.sh lite $out)" >&2
  exit 2
fi
"$bin" findings "${dirs[@]}" --reporter "$reporter"
# The training left of each suite started but not finished (`octbench status`).
for d in "${dirs[@]}"; do
  if ! "$bin" status "$d" > /dev/null 2>&1; then
    left=$("$bin" status "$d" 2>/dev/null | grep '^training left:' || true)
    [ -n "$left" ] && echo "$(basename "$d"): $left"
  fi
done
if [ ${#missing[@]} -gt 0 ]; then echo "suites not started: ${missing[*]}"; fi
