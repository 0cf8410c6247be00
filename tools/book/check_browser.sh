#!/usr/bin/env bash
# Open the built book in headless Chromium with every host except 127.0.0.1 unreachable, as a
# reader would see it, and fail on any page that shows
#   - a Python traceback or an error output of a cell,
#   - math left untypeset (no MathJax mjx-container where the page has math),
#   - saved widget state but no rendered widget,
#   - an unresolved reference (Sphinx's "problematic" markers, a literal "??" link),
#   - an uncaught JavaScript error (Chromium's console log),
#   - a request for a file that is not in the build (a broken image, script or link target: 404),
# and on what a reader at a 1280 px window trips on (tools/book/page_rules.py, from what
# page_facts.js measures in the page once MathJax has typeset it):
#   - a table, display equation, code block or image wider than the text column and not inside a
#     box that scrolls sideways,
#   - an exercise solution visible without a click,
#   - an empty image (did not load, or every pixel one colour).
# A 1280 px wide screenshot of each page is saved to SCREENSHOT_DIR (default build/screenshots).
#
#   bash tools/book/check_browser.sh [BUILD_DIR] [PAGE.html ...]
#
# BUILD_DIR defaults to _build/html. Without pages, every page of the book (book/, chapters/ and
# the landing page) is checked. The site is served on 127.0.0.1 by tools/book/check_server.py, which
# adds page_facts.js to each page it serves (require.js and MathJax fetch their parts with
# XHR/script tags, which file:// may block). Skips (exit 0) with a message if Chromium is missing;
# install it with `apt-get install -y chromium` (Debian/Ubuntu).
set -euo pipefail

BUILD="${1:-_build/html}"
shift || true
PY="${PYTHON:-python3}"
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

CHROME=""
for c in chromium chromium-browser google-chrome google-chrome-stable; do
  if command -v "$c" >/dev/null 2>&1; then CHROME="$(command -v "$c")"; break; fi
done
if [[ -z "$CHROME" ]]; then
  echo "check_browser: SKIPPED: no chromium found (apt-get install -y chromium)"
  exit 0
fi
[[ -d "$BUILD" ]] || { echo "check_browser: no build folder $BUILD" >&2; exit 2; }

# Pages to check: given, or every page of the book.
if [[ $# -gt 0 ]]; then
  PAGES=("$@")
else
  mapfile -t PAGES < <(cd "$BUILD" && find book chapters -name '*.html' 2>/dev/null | sort)
fi
if [[ ${#PAGES[@]} -eq 0 ]]; then
  echo "check_browser: no pages under $BUILD/book or $BUILD/chapters; nothing to check"
  exit 0
fi
SCREENSHOT_DIR="${SCREENSHOT_DIR:-build/screenshots}"

PORT="$("$PY" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()')"
TMP="$(mktemp -d)"
"$PY" "$HERE/check_server.py" "$BUILD" "$PORT" >"$TMP/http.log" 2>&1 &
SERVER_PID=$!
cleanup() { kill "$SERVER_PID" 2>/dev/null || true; rm -rf "$TMP"; }
trap cleanup EXIT
for _ in $(seq 50); do
  "$PY" -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:$PORT/')" 2>/dev/null && break
  sleep 0.1
done

chrome() {
  timeout 120 "$CHROME" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --disable-dev-shm-usage --user-data-dir="$(mktemp -d -p "$TMP")" \
    --host-resolver-rules="MAP * ~NOTFOUND, EXCLUDE 127.0.0.1" \
    --enable-logging=stderr --v=0 \
    --virtual-time-budget=15000 --window-size=1280,2400 "$@" 2>"$TMP/console.log"
}

count() { { grep -oE -- "$1" "$2" || true; } | wc -l; }   # occurrences of a regex in a file

fail=0
for page in "${PAGES[@]}"; do
  file="$BUILD/$page"
  [[ -f "$file" ]] || { echo "check_browser: FAIL $page: no such page"; fail=1; continue; }
  url="http://127.0.0.1:$PORT/$page"
  chrome --dump-dom "$url" >"$TMP/dom.html" || true
  need_math=0; need_widget=0
  grep -q 'class="math notranslate nohighlight"' "$file" && need_math=1
  grep -q 'application/vnd.jupyter.widget-state+json' "$file" && need_widget=1
  n_math="$(count '<mjx-container' "$TMP/dom.html")"
  n_widget="$(count '<div[^>]* class="[^"]*jupyter-widgets[ "][^>]*>' "$TMP/dom.html")"
  n_raw="$(count 'class="math notranslate nohighlight"' "$TMP/dom.html")"
  n_img="$(count '<img ' "$TMP/dom.html")"
  n_traceback="$(count 'Traceback \(most recent call last\)|class="output traceback|class="output error' "$TMP/dom.html")"
  n_unresolved="$(count 'class="problematic"|>\?\?<' "$TMP/dom.html")"
  js_errors="$(grep -E 'CONSOLE.*(Uncaught|Error)' "$TMP/console.log" | grep -v 'favicon.ico' || true)"
  msg="$page: mjx-container=$n_math widget-elements=$n_widget images=$n_img"
  ok=1
  if [[ $need_math -eq 1 && $n_math -eq 0 ]]; then ok=0; msg="$msg (math on page but not typeset; $n_raw raw math blocks)"; fi
  if [[ $need_widget -eq 1 && $n_widget -eq 0 ]]; then ok=0; msg="$msg (widget state on page but nothing rendered)"; fi
  if [[ $n_traceback -gt 0 ]]; then ok=0; msg="$msg ($n_traceback traceback/error output(s))"; fi
  if [[ $n_unresolved -gt 0 ]]; then ok=0; msg="$msg ($n_unresolved unresolved reference(s))"; fi
  if [[ -n "$js_errors" ]]; then ok=0; msg="$msg (JavaScript errors: $(echo "$js_errors" | head -3 | tr '\n' ' '))"; fi
  if ! reader="$("$PY" "$HERE/page_rules.py" "$TMP/dom.html")"; then
    ok=0; msg="$msg ($(echo "$reader" | head -5 | tr '\n' ';'))"
  fi
  if [[ $ok -eq 1 ]]; then echo "check_browser: ok   $msg"; else echo "check_browser: FAIL $msg"; fail=1; fi
  mkdir -p "$SCREENSHOT_DIR"
  shot="$(cd "$SCREENSHOT_DIR" && pwd)/$(echo "$page" | tr '/' '_' | sed 's/\.html$//').png"
  (cd "$TMP" && chrome --screenshot="$shot" "$url" >/dev/null) || true
  echo "check_browser:      screenshot $shot"
done

# Any request that reached our server for a missing file (a broken local path) is a failure too.
missing="$(grep -E '" 404 ' "$TMP/http.log" | grep -v 'favicon.ico' || true)"
if [[ -n "$missing" ]]; then
  echo "check_browser: FAIL: pages requested files that are not in the build:"
  echo "$missing" | sed 's/^/  /'
  fail=1
fi

if [[ $fail -ne 0 ]]; then
  echo "check_browser: FAILED"
  exit 1
fi
echo "check_browser: ok (${#PAGES[@]} page(s), network blocked except 127.0.0.1; screenshots in $SCREENSHOT_DIR)"
