#!/usr/bin/env bash
# The main job on the embedded default: runs suites/quick.toml when it exists,
# otherwise lists what is registered.
set -euo pipefail
BUILD=${1:-build}
cd "$(dirname "$0")/.."
if [ -f suites/quick.toml ] && "$BUILD/octbench" list commands | grep -q '^  run '; then
  exec "$BUILD/octbench" run suites/quick.toml --scale smoke
fi
exec "$BUILD/octbench" list --params
