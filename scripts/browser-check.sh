#!/usr/bin/env bash
# Opens a run's report.html (or a nightly history's history.html: PAGE=history.html)
# in headless Chromium (Debian's package), prints the page's own layout check
# ("layout-check: ok, N charts, M tables" or the problems) and, with a second
# argument, writes a screenshot PNG.
#   [BROWSER_WIDTH=1280] [PAGE=history.html] scripts/browser-check.sh DIR [SCREENSHOT.png]  (window width, default 1400 px)
set -euo pipefail
run=$(cd "$1" && pwd)
page=${PAGE:-report.html}
[ -f "$run/$page" ] || { echo "browser-check: '$run/$page' does not exist" >&2; exit 2; }
browser=$(command -v chromium || command -v chromium-browser || true)
[ -n "$browser" ] || { echo "browser-check: chromium is not installed (make deps installs it)" >&2; exit 2; }
profile=$(mktemp -d)
trap 'rm -rf "$profile"' EXIT
flags=(--headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking
       --disable-component-update --disable-sync --user-data-dir="$profile" --window-size="${BROWSER_WIDTH:-1400}",1800)
"$browser" "${flags[@]}" --virtual-time-budget=5000 --dump-dom "file://$run/$page#layout-check" 2>/dev/null |
  grep -o 'id="layout-check">[^<]*' | sed 's/^id="layout-check">//' || { echo "browser-check: the page wrote no layout check" >&2; exit 1; }
if [ $# -ge 2 ]; then
  "$browser" "${flags[@]}" --hide-scrollbars --screenshot="$2" "file://$run/$page" >/dev/null 2>&1
  [ -s "$2" ] && echo "screenshot: $2"
fi
