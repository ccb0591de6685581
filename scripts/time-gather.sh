#!/usr/bin/env bash
# Times what writing the reports after every cell costs on a 29-cell suite
# with claims (docs/architecture.md, "One cell's way through the runner"):
#  - the runner in the core: `run --jobs 2` gathers each ended cell in its own
#    process and rewrites run.json, tables and report.html (its last line
#    says how many times and how long);
#  - before it: one `octbench run --gather-finished` process per ended cell,
#    each reading the suite and every cell again, timed here as 29 such
#    processes on the finished folder (the last, largest gather, 29 times).
# Usage: scripts/time-gather.sh [OCTBENCH] [WORKDIR]
set -euo pipefail
bin=${1:-build/octbench}
work=${2:-$(mktemp -d /tmp/octbench-time-gather.XXXXXX)}
mkdir -p "$work"
cat > "$work/s.toml" <<'TOML'
name = "gather29"
[training]
epochs = 1
[datasets.b]
simulate = { marker = "B", count = 30, split = [20, 5, 5], size = 32, seed = 4 }
[[cells]]
dataset = "b"
architecture = ["inception", "resnet_a", "resnet_b", "resnext"]
representation = ["vol", "vol2d", "md", "m1", "m3", "d1", "d3"]
architecture_params = { width = 0.25 }
[[cells]]
dataset = "b"
method = "zhang_woern"
[[claims]]
text = "the volume beats MD"
metric = "position.mae"
better = { representation = "vol", architecture = "inception" }
worse = { representation = "md", architecture = "inception" }
[[claims]]
text = "the volume beats M3"
metric = "position.mae"
better = { representation = "vol", architecture = "inception" }
worse = { representation = "m3", architecture = "inception" }
[[claims]]
text = "ResNeXt beats ResNetA"
metric = "orientation.mae"
better = { representation = "vol", architecture = "resnext" }
worse = { representation = "vol", architecture = "resnet_a" }
[[claims]]
text = "the CNN beats the baseline"
metric = "position.mae"
better = { representation = "vol", architecture = "inception" }
worse = { method = "zhang_woern" }
[[tables]]
title = "by representation"
columns = "representation"
rows = "architecture"
TOML
out="$work/run"
rm -rf "$out"
echo "== run --jobs 2 (29 cells), on $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')"
"$bin" --threads 2 run "$work/s.toml" --jobs 2 --no-cache --out "$out" | tail -3
echo "== 29 x run --gather-finished on the finished folder (one process per ended cell, as before)"
start=$(date +%s.%N)
for _ in $(seq 29); do
  "$bin" --threads 1 run "$work/s.toml" --gather-finished --out "$out" >/dev/null
done
end=$(date +%s.%N)
awk -v s="$start" -v e="$end" 'BEGIN { printf "29 gather processes: %.2f s in all, %.3f s each\n", e - s, (e - s) / 29 }'
