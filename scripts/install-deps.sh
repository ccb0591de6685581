#!/usr/bin/env bash
# Installs the Debian 12 packages octbench needs to build, test and run.
# `install-deps.sh slurm` installs only the single-node SLURM cluster the
# `slurm` tests use (scripts/slurm-local.sh). Idempotent: packages already present are not touched, and apt is not
# called at all when nothing is missing. Needs root (or sudo) for apt.
set -euo pipefail

packages=(
  build-essential cmake pkg-config git
  libtorch-dev libopenblas0-pthread
  libeigen3-dev libhdf5-dev
  libbenchmark-dev catch2 libtomlplusplus-dev
  libcli11-dev libfmt-dev libspdlog-dev nlohmann-json3-dev
  libzip-dev libpng-dev libnanoflann-dev libboost-dev
  python3-numpy python3-torch python3-onnx time
  clang-14 libclang-rt-14-dev clang-format
  chromium
)
slurm_packages=(slurm-wlm slurmctld slurmd slurm-client munge)
case ${1:-all} in
  all) packages+=("${slurm_packages[@]}") ;;
  slurm) packages=("${slurm_packages[@]}") ;;
  *) echo "usage: install-deps.sh [all|slurm]" >&2; exit 2 ;;
esac

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
    echo "install-deps: need root to install: ${missing[*]}" >&2; exit 1
  fi
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
