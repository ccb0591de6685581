#!/usr/bin/env bash
# How much the cell cache saves on suites/paper: runs the seven suites one
# after the other into OUT (default /tmp/octbench-paper-cache) with one shared
# cell cache, then counts the cells and networks trained against those taken
# from the cache (docs/cluster.md). The reuse does not depend on the scale;
# `smoke` takes minutes.
#
#   scripts/paper-cache-reuse.sh [SCALE] [OUT] [BUILD]
set -euo pipefail
cd "$(dirname "$0")/.."
scale=${1:-smoke} out=${2:-/tmp/octbench-paper-cache} build=${3:-build}
rm -rf "$out" && mkdir -p "$out"
for s in representations markers architectures links label_split occlusion baseline; do
  "$build/octbench" --threads "$(nproc)" run "suites/paper/$s.toml" --scale "$scale" \
    --out "$out/$s" --cache "$out/cache" >"$out/$s.log" 2>&1 || true
  echo "$s: $(tail -1 "$out/$s.log")"
done
python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
cells = trained = cached = 0
nets = {"all": 0, "trained": 0}
fits = {"all": 0, "trained": 0}  # methods without networks (zhang_woern)
for s in sorted(os.listdir(out)):
    p = os.path.join(out, s, "run.json")
    if not os.path.exists(p):
        continue
    for c in json.load(open(p))["cells"]:
        cells += 1
        n = len(c.get("summary", {}).get("networks", []))
        which = ["all"] + ([] if "cached_from" in c else ["trained"])
        cached += "cached_from" in c
        trained += "cached_from" not in c
        for w in which:
            if n:
                nets[w] += n
            else:
                fits[w] += 1
print(f"suites/paper: {cells} cells, {nets['all']} networks and {fits['all']} registration fits "
      f"without the cache; with it {trained} cells trained ({nets['trained']} networks, "
      f"{fits['trained']} fits), {cached} cells from the cache")
PY
