#!/usr/bin/env bash
# The main job on the embedded default: the quick suite (a small simulated
# marker B set; Inception3D on Vol vs Inception2D on MD), then its table.
set -euo pipefail
BUILD=${1:-build}
cd "$(dirname "$0")/.."
exec "$BUILD/octbench" --threads "$(nproc)" run suites/quick.toml
