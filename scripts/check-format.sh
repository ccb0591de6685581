#!/usr/bin/env bash
# Every C++ file of the project is clang-format clean (.clang-format).
#   scripts/check-format.sh          list the files that are not; exit 1 if any
#   scripts/check-format.sh --fix    reformat them in place
set -uo pipefail
cd "$(dirname "$0")/.." || exit 2
fix=0; [ "${1:-}" = "--fix" ] && fix=1
bad=0
while IFS= read -r f; do
  [ -f "$f" ] || continue
  if [ $fix -eq 1 ]; then
    clang-format -i "$f"
  elif ! clang-format --dry-run -Werror "$f" >/dev/null 2>&1; then
    echo "not clang-format clean: $f (fix: scripts/check-format.sh --fix)"
    bad=1
  fi
done < <(git ls-files --cached --others --exclude-standard '*.cpp' '*.h')
# catch_discover_tests cuts a test's name at ';', and ctest then runs nothing under it
if ! python3 - <<'PY'
import glob, re, sys
bad = 0
for p in sorted(glob.glob("tests/*.cpp")):
    for m in re.finditer(r'TEST_CASE\(\s*((?:"(?:[^"\\]|\\.)*"\s*)+)', open(p).read()):
        if ";" in m.group(1):
            print(f"{p}: a test name with ';' (ctest would run nothing under it): {m.group(1)[:80]}")
            bad = 1
sys.exit(bad)
PY
then
  bad=1
fi
exit $bad
