#!/usr/bin/env bash
# The layering rule (docs/architecture.md), checked on every build and in CI:
#   - the core (harness/include, harness/private, harness/core) and the
#     command line (harness/cli) include no plugin header: only the core's own
#     headers ("octbench/...", public or private), their folder's own headers,
#     and system headers;
#   - a plugin (a folder under plugins/ holding sources) includes only the
#     core's public API (harness/include), system headers and headers of its
#     own folder: the core's private headers (harness/private) are not its;
#   - a public header includes no private one (the API is installed alone).
# A quoted include that climbs out of its folder ("../x.h") or names plugins/
# breaks the rule. Exit 1 with one line per offence: FILE:LINE: the include.
set -uo pipefail
root=${1:-$(cd "$(dirname "$0")/.." && pwd)}
cd "$root" || exit 2
bad=0
report() { echo "$1:$2: $3 ($4)"; bad=1; }

check_file() {  # FILE ALLOWED_LOCAL_DIR WHAT [api-only]
  local f=$1 dir=$2 what=$3 api_only=${4:-} n=0 line inc
  while IFS= read -r line; do
    n=$((n + 1))
    [[ $line =~ ^[[:space:]]*#[[:space:]]*include[[:space:]]*\"([^\"]+)\" ]] || continue
    inc=${BASH_REMATCH[1]}
    if [[ $inc == octbench/* ]]; then
      [[ -f harness/include/$inc || $inc == octbench/version.h || $inc == octbench/git_sha.h ]] && continue
      if [[ -f harness/private/$inc ]]; then
        [[ -z $api_only ]] && continue
        report "$f" $n "#include \"$inc\"" "$what may include only the core's public API (harness/include); $inc is private to the core and the command line"
        continue
      fi
      report "$f" $n "#include \"$inc\"" "$what may include only the core's headers; no such core header"
    elif [[ $inc == */* || $inc == ..* ]]; then
      report "$f" $n "#include \"$inc\"" "$what may not include headers of another folder"
    elif [[ ! -f $dir/$inc ]]; then
      report "$f" $n "#include \"$inc\"" "$what includes a header that is not beside it"
    fi
  done < "$f"
}

for f in harness/include/octbench/*.h; do check_file "$f" harness/include/octbench "a public header" api; done
for f in harness/private/octbench/*.h; do check_file "$f" harness/private/octbench "the core"; done
for f in harness/core/*.cpp harness/core/*.h; do [ -e "$f" ] && check_file "$f" harness/core "the core"; done
for f in harness/cli/*.cpp harness/cli/*.h; do [ -e "$f" ] && check_file "$f" harness/cli "the command line"; done
while IFS= read -r f; do
  check_file "$f" "$(dirname "$f")" "a plugin" api
done < <(find plugins -name '*.cpp' -o -name '*.h' | sort)
if [ $bad -ne 0 ]; then
  echo "check-layering: the core / plugins / cli layering is broken (docs/architecture.md)" >&2
  exit 1
fi
