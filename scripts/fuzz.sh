#!/usr/bin/env bash
# Fuzzing and sanitizer runs (docs/security.md). One clang build, $FUZZ_BUILD
# (default build-fuzz), holds the libFuzzer targets and the Catch2 tests, all
# under AddressSanitizer + UndefinedBehaviorSanitizer.
#
#   scripts/fuzz.sh build             configure and build it
#   scripts/fuzz.sh run [SECONDS] [TARGET...]
#                                     run each target (npz h5 suite model run_json) for
#                                     SECONDS (default 60; FUZZ_RUNS=N stops
#                                     after N executions) from its seed corpus;
#                                     prints "fuzz TARGET: N executions in S s"
#   scripts/fuzz.sh tests [SPEC]      the fast Catch2 tests under the sanitizers (the readers',
#                                     parameters', registries', metrics' and tables'); a SPEC
#                                     builds every test file and runs what it selects
set -euo pipefail
cd "$(dirname "$0")/.."
B=${FUZZ_BUILD:-build-fuzz}
JOBS=${JOBS:-$(nproc)}
# allocator_may_return_null: an absurd malloc returns NULL, as glibc's does, so that
# a library's own failure path runs (libhdf5 asks its allocator for sizes read
# from the file); an allocation that succeeds above -malloc_limit_mb is reported.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:detect_odr_violation=0:abort_on_error=1:allocator_may_return_null=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/fuzz/lsan.supp:print_suppressions=0}

build() {
  if [ ! -f "$B/CMakeCache.txt" ]; then
    # -O1 with line tables only: enough for the sanitizers' reports, and far
    # quicker to compile against LibTorch's headers than -O2 -g.
    cmake -S . -B "$B" -DCMAKE_BUILD_TYPE=Fuzz -DCMAKE_CXX_FLAGS_FUZZ="-O1 -gline-tables-only" \
      -DCMAKE_C_FLAGS_FUZZ="-O1 -gline-tables-only" -DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 \
      -DOCTB_FUZZ=ON -DOCTB_SANITIZE=ON -DOCTB_BUILD_BENCH=OFF
  fi
  # octbench_sanitize_tests: the test files with the tags `tests` runs (tests/CMakeLists.txt),
  # not all of them, to keep this second build short.
  cmake --build "$B" -j "$JOBS" --target npz_fuzzer h5_fuzzer suite_fuzzer model_fuzzer run_json_fuzzer octbench \
    octbench_sanitize_tests
}

# The working corpus of a target: the committed seeds (fuzz/corpus/TARGET),
# the project's own files, and what earlier runs found.
corpus() {
  local t=$1 dir="$B/fuzz/corpus-$1"
  mkdir -p "$dir"
  cp -n fuzz/corpus/"$t"/* "$dir"/ 2>/dev/null || true
  case $t in
    suite) for f in suites/*.toml suites/*/*.toml; do cp -n "$f" "$dir/$(echo "$f" | tr / _)"; done ;;
    h5) [ -f "$dir/simulated.h5" ] || "$B/octbench" --threads 1 simulate --marker B --size 8x8x8 --count 4 --split 2,1,1 \
          --out "$dir/simulated.h5" >/dev/null ;;
    npz) local needle=../shared/data/oct-needle-laves2020/volumes
         if [ -d "$needle" ]; then ls "$needle" | head -2 | while read -r f; do cp -n "$needle/$f" "$dir/"; done; fi ;;
    model) OCTBENCH_FUZZ_MODEL_SEEDS="$dir" "$B/fuzz/model_fuzzer" -runs=0 "$dir" >/dev/null 2>&1 || true ;;
  esac
  echo "$dir"
}

run() {
  local secs=${1:-60}; shift || true
  local targets=("$@"); [ ${#targets[@]} -gt 0 ] || targets=(npz h5 suite model run_json)
  local failed=0
  for t in "${targets[@]}"; do
    local dir log; dir=$(corpus "$t"); log="$B/fuzz/$t.log"
    local t0=$SECONDS rc=0
    # FUZZ_FORK=1: keep going past crashes (each is saved as an artifact), to
    # survey a library's own defects over a long run; counted below.
    local fork=(); [ -n "${FUZZ_FORK:-}" ] && fork=(-fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1)
    "$B/fuzz/${t}_fuzzer" "${fork[@]}" -max_total_time="$secs" -runs="${FUZZ_RUNS:--1}" -rss_limit_mb=3072 \
      -malloc_limit_mb=1536 -timeout=30 -print_final_stats=1 -artifact_prefix="$B/fuzz/$t-" "$dir" >"$log" 2>&1 || rc=$?
    local execs; execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' ||
                         grep -o '^#[0-9]*' "$log" | tail -1 | tr -d '#' || echo 0)
    if [ -n "${FUZZ_FORK:-}" ]; then
      echo "fuzz $t: $execs executions in $((SECONDS - t0)) s (fork mode), $(ls "$B/fuzz/" | grep -c "^$t-crash-") crashing, $(ls "$B/fuzz/" | grep -c "^$t-timeout-") hanging inputs saved"
      continue
    fi
    if [ $rc -ne 0 ]; then
      failed=1
      echo "fuzz $t: FAILED (rc $rc) after $((SECONDS - t0)) s; see $log and $B/fuzz/$t-*"
      grep -m 5 -E "ERROR|SUMMARY|deadly|uncaught" "$log" || true
    else
      echo "fuzz $t: $execs executions in $((SECONDS - t0)) s, no crash ($(ls "$dir" | wc -l) corpus inputs)"
    fi
  done
  return $failed
}

tests() {
  if [ $# -eq 0 ]; then
    (cd "$B" && ./tests/octbench_sanitize_tests "[security],[datasets],[import],[params],[registry],[metrics],[tables]")
  else
    # any other test spec: every test file, built under the sanitizers on first use
    cmake --build "$B" -j "$JOBS" --target octbench_tests
    (cd "$B" && ./tests/octbench_tests "$1")
  fi
}

cmd=${1:-build}; shift || true
case $cmd in
  build) build ;;
  run) run "$@" ;;
  tests) tests "$@" ;;
  *) echo "usage: scripts/fuzz.sh build | run [SECONDS] [TARGET...] | tests [SPEC]" >&2; exit 2 ;;
esac
