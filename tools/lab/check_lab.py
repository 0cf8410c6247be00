#!/usr/bin/env python3
"""Open chapters in JupyterLab as a student would, and fail on what the book promises not to do.

Usage: python tools/lab/check_lab.py [--run] URL [CHAPTER.md ...]

``URL`` is a running ``make lab`` server (e.g. ``http://127.0.0.1:8888/?token=...``; start one with
``jupyter lab --no-browser --ServerApp.token=''`` from ``chapters/`` after ``make lab`` installed the
settings). Each chapter (default: all of ``chapters/*.md``) is opened by its plain URL, which uses
the default viewer, and must

* open as a notebook (not as Markdown text: ``tools/lab/overrides.json``),
* render its "About this chapter" (or appendix) admonition (``jupyterlab-myst``),
* not be marked modified once its kernel has started (the chapters' headers carry the
  ``kernelspec`` and ``language_info`` that the kernel reports),
* with ``--run``: run top to bottom from the Run menu ("Run All Cells", quick mode unless the
  server was started with ``ACTBOOK_MODE=full``) with every code cell executed and no cell showing
  a Python traceback.

A screenshot of each is saved to ``build/screenshots/lab/``. Needs the ``playwright`` Python package
and a Chromium (``/usr/bin/chromium`` or ``$CHROMIUM``); it is a developer check, not part of
``make test``. Exit status 0 when every chapter passes, 1 otherwise.
"""

from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

ROOT = Path(__file__).resolve().parents[2]


def _chapter_url(base: str, name: str) -> str:
    parts = urlsplit(base)
    query = "&".join(filter(None, [parts.query, "reset"]))
    return urlunsplit((parts.scheme, parts.netloc, f"/lab/tree/{name}", query, ""))


#: How long ``--run`` waits for a chapter to finish (the slowest chapter takes ~7 min on one core).
RUN_TIMEOUT_S = 1200


def _run_all(page, name: str) -> list[str]:
    """Run every cell from the Run menu; the problems seen once the kernel is idle again."""
    page.get_by_role("menuitem", name="Run", exact=True).click()
    page.get_by_text("Run All Cells", exact=True).click()
    page.wait_for_selector(".jp-Notebook-ExecutionIndicator[data-status='busy']", timeout=60_000)
    page.wait_for_selector(".jp-Notebook-ExecutionIndicator[data-status='idle']", timeout=RUN_TIMEOUT_S * 1000)
    prompts = page.eval_on_selector_all(".jp-CodeCell .jp-InputArea-prompt", "els => els.map(e => e.textContent)")
    problems = []
    unrun = [p for p in prompts if not re.fullmatch(r"\[\d+\]:", p.strip())]
    if unrun:
        problems.append(f"{name}: {len(unrun)} of {len(prompts)} code cells not executed after Run All")
    outputs = page.eval_on_selector_all(".jp-OutputArea-output", "els => els.map(e => e.textContent)")
    if any("Traceback (most recent call last)" in o or re.search(r"^-{20,}\s*\n?\w+Error", o, re.M) for o in outputs):
        problems.append(f"{name}: a cell shows a Python traceback after Run All")
    return problems


def _check_page(page, base: str, name: str, *, run: bool) -> list[str]:
    """Open ``name`` in ``page`` and return what is wrong with it (module docstring)."""
    problems = []
    page.goto(_chapter_url(base, name))
    page.wait_for_selector(".jp-NotebookPanel:not(.lm-mod-hidden), .jp-FileEditor:not(.lm-mod-hidden)",
                           timeout=120_000)
    page.wait_for_selector(".jp-Notebook-ExecutionIndicator[data-status='idle'], "
                           ".jp-FileEditor:not(.lm-mod-hidden)", timeout=120_000)
    time.sleep(3)  # let the kernel's info reach the model
    notebook = page.query_selector(".jp-NotebookPanel:not(.lm-mod-hidden)") is not None
    if not notebook:
        problems.append(f"{name}: opened as text, not as a notebook")
    elif page.get_by_text(re.compile(r"^About this (chapter|appendix)$")).count() == 0:
        problems.append(f"{name}: its 'About this chapter' admonition is not rendered")
    if page.query_selector(".lm-TabBar-tab.jp-mod-current.jp-mod-dirty") is not None:
        problems.append(f"{name}: marked modified right after opening")
    if run and notebook:
        problems += _run_all(page, name)
    return problems


def check(base: str, names: list[str], *, run: bool = False) -> list[str]:
    from playwright.sync_api import sync_playwright

    problems = []
    shots = ROOT / "build" / "screenshots" / "lab"
    shots.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=os.environ.get("CHROMIUM", "/usr/bin/chromium"),
                                    args=["--no-sandbox"])
        for name in names:
            source = ROOT / "chapters" / name
            original = source.read_bytes() if source.is_file() else None
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            try:
                problems += _check_page(page, base, name, run=run)
                page.screenshot(path=str(shots / f"{Path(name).stem}.png"))
            finally:
                page.close()
                # JupyterLab autosaves a running notebook (every 2 minutes), which rewrites the
                # chapter's header through Jupytext: put the chapter back as it was
                if original is not None and source.read_bytes() != original:
                    source.write_bytes(original)
        browser.close()
    return problems


def main(argv: list[str]) -> int:
    run = "--run" in argv[1:]
    argv = [a for a in argv if a != "--run"]
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    names = argv[2:] or sorted(p.name for p in (ROOT / "chapters").glob("*.md"))
    problems = check(argv[1], names, run=run)
    for problem in problems:
        print(f"check_lab: {problem}")
    print(f"check_lab: {len(names) - len({p.split(':')[0] for p in problems})} of {len(names)} chapters pass")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
