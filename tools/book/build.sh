#!/usr/bin/env bash
# Build the book into _build/html, warnings as errors, and check that it works offline.
#
#   bash tools/book/build.sh            # fetch widget JS (once), build, scan for network loads
#   BOOK_BROWSER_CHECK=1 bash tools/book/build.sh   # also open the pages in headless Chromium
#   BOOK_EXECUTED_NOTEBOOKS=build/notebooks bash tools/book/build.sh
#       reuse the notebooks that `make test` just executed (nbmake --overwrite) instead of
#       executing every chapter a second time: the book is built from a staging copy in
#       build/book_src whose chapters are those executed notebooks, with execution off. Each
#       notebook must be newer than its chapter source, or the build stops.
#
# Steps (any failure exits non-zero):
#   0. tools/check_assets.py    every registered asset resolves offline (data/assets/)
#   1. tools/book/fetch_js.sh   pinned require.js + @jupyter-widgets/html-manager from npm into
#                               book/_widgets/ (skipped when already there at the pinned versions)
#   2. jupyter-book build . --all -W --keep-going   executes every chapter (ACTBOOK_MODE, quick default)
#   3. tools/book/check_offline.py _build/html   no page may load a script/style/font from the web
#      tools/book/check_solutions.py _build/html no exercise solution shows without a click
#   4. (BOOK_BROWSER_CHECK=1) tools/book/check_browser.sh _build/html
# Extra arguments are passed to jupyter-book (e.g. --all, -v).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$ROOT"
PY="${PYTHON:-python}"
command -v "$PY" >/dev/null || PY=python3
JB="${JUPYTER_BOOK:-jupyter-book}"
command -v "$JB" >/dev/null || { echo "build: $JB not found: activate the venv (pip install -r requirements.txt)" >&2; exit 1; }

if [[ -d _static ]]; then
  # Jupyter Book 1 adds every .js/.css in a root _static/ (and in all html_static_path folders,
  # once it exists) to every page, which would load the widget manager several times.
  echo "build: a root _static/ folder exists; put static files in book/_static/ instead" >&2
  exit 1
fi

# Every vendored asset must resolve before the first chapter runs (seconds, not minutes in).
"$PY" tools/check_assets.py

bash tools/book/fetch_js.sh

export ACTBOOK_MODE="${ACTBOOK_MODE:-quick}"
if [[ -n "${BOOK_EXECUTED_NOTEBOOKS:-}" ]]; then
  executed="$(cd "$BOOK_EXECUTED_NOTEBOOKS" && pwd)"
  stage="$ROOT/build/book_src"
  rm -rf "$stage" && mkdir -p "$stage/chapters" "$stage/tools"
  cp _toc.yml "$stage/"
  sed 's/^  execute_notebooks: force$/  execute_notebooks: "off"/' _config.yml > "$stage/_config.yml"
  grep -q 'execute_notebooks: "off"' "$stage/_config.yml" || { echo "build: could not turn execution off in the staged _config.yml" >&2; exit 1; }
  cp -r book "$stage/book"
  cp -r tools/book "$stage/tools/book"
  for source in chapters/*.md; do
    notebook="$executed/$(basename "${source%.md}").ipynb"
    if [[ ! -f "$notebook" || "$notebook" -ot "$source" ]]; then
      echo "build: $notebook is missing or older than $source: run make test first" >&2; exit 1
    fi
    cp "$notebook" "$stage/chapters/"
  done
  echo "build: jupyter-book build build/book_src --all -W --keep-going (executed notebooks from $executed)"
  "$JB" build "$stage" --all -W --keep-going "$@"
  rm -rf _build/html && mkdir -p _build && mv "$stage/_build/html" _build/html
else
  # --all: re-read and re-execute every page. Chapters depend on actlib, not only on their own
  # source, so Sphinx's incremental build would otherwise keep stale outputs of unchanged chapters.
  echo "build: jupyter-book build . --all -W --keep-going (ACTBOOK_MODE=$ACTBOOK_MODE)"
  "$JB" build . --all -W --keep-going "$@"
fi

# Chapter 6's Rerun recordings (build/rerun/*.rrd) and the web viewer bundled in rerun-sdk
# (exported at build time, never committed) go to _build/html/_static/rerun/.
"$PY" tools/book/rerun_viewer.py _build/html/_static/rerun --allow-none --verify \
  $([[ "${BOOK_BROWSER_CHECK:-0}" == 1 ]] && echo --check)

"$PY" tools/book/check_offline.py _build/html
"$PY" tools/book/check_solutions.py _build/html

if [[ "${BOOK_BROWSER_CHECK:-0}" == "1" ]]; then
  PYTHON="$PY" bash tools/book/check_browser.sh _build/html
fi
echo "build: ok -> _build/html/index.html"
