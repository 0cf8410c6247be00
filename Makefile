# The two commands of the README: `make book` and `make test`. Both install everything first.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-$(shell cat requirements.txt pyproject.toml | cksum | cut -d' ' -f1)

export ACTBOOK_MODE ?= quick
# pytest-xdist workers of `make test` (one per core; a test file or chapter runs whole on one worker,
# and XLA runs single-threaded in each unless XLA_FLAGS says otherwise)
TEST_WORKERS ?= 2
export PATH := $(abspath $(BIN)):$(PATH)

.PHONY: install assets book test unit chapters notebooks lab bench profile clean

$(STAMP): requirements.txt pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	rm -f $(VENV)/.installed-* && touch $@

install: $(STAMP)

## Check that every registered asset (data/assets/, vendored) resolves offline.
assets: install
	$(BIN)/python tools/check_assets.py

## Build the book (quick mode) into _build/html, offline, warnings as errors.
book: install
	bash tools/book/build.sh

## Run every unit test and execute every chapter (nbmake), then print chapter times.
test: install notebooks
	$(BIN)/python tools/check_assets.py
	status=0; XLA_FLAGS="$${XLA_FLAGS:---xla_cpu_multi_thread_eigen=false}" \
	  $(BIN)/python -m pytest tests build/notebooks --nbmake --nbmake-timeout=900 --overwrite \
	  -n $(TEST_WORKERS) --dist loadfile --junitxml=build/test-results.xml || status=$$?; \
	$(BIN)/python tools/chapter_times.py build/test-results.xml; exit $$status

unit: install
	$(BIN)/python -m pytest tests

notebooks: install
	$(BIN)/python tools/convert_chapters.py

chapters: notebooks
	$(BIN)/python -m pytest build/notebooks --nbmake --nbmake-timeout=900 --junitxml=build/chapters.xml; \
	status=$$?; $(BIN)/python tools/chapter_times.py build/chapters.xml; exit $$status

## Open the chapters interactively: chapters/*.md open as notebooks (jupytext, tools/lab/overrides.json)
## with MyST rendered (jupyterlab-myst). As root (containers), Jupyter needs --allow-root.
LAB_SETTINGS := $(VENV)/share/jupyter/lab/settings
lab: install
	mkdir -p $(LAB_SETTINGS) && cp tools/lab/overrides.json $(LAB_SETTINGS)/overrides.json
	$(BIN)/jupyter lab chapters/ $(if $(filter 0,$(shell id -u)),--allow-root,)

bench: install
	$(BIN)/python -m actlib.bench

## Each chapter's wall time and peak memory, one chapter at a time (quick mode unless ACTBOOK_MODE=full).
profile: install
	$(BIN)/python tools/chapter_profile.py

clean:
	rm -rf _build build .pytest_cache
