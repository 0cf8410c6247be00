"""Execute chapters twice each, in fresh kernels and quick mode, and compare their text outputs.

Usage: python tools/chapter_determinism.py chapters/ch01_introduction.md [more chapters ...]
       [--timeout 900] [--snippets 5]           (no chapter given: every chapter, which is slow)

Each chapter (a jupytext MyST file) is converted with :func:`convert_chapters.convert` (which
reads it explicitly as ``md:myst``) and executed twice with nbclient, each time in a new kernel
started with ``ACTBOOK_MODE=quick`` and the chapter's folder as working directory, as
``tools/chapter_profile.py`` runs them. Then every *text* output of every code cell is compared
between the two runs: ``stdout`` / ``stderr`` streams, the ``text/*`` representations of results
and displays (plain, HTML, Markdown, LaTeX), error names and values, and every value stored with
``myst_nb.glue`` (by glue name). Images and widget states are not compared.

What is not compared (the masking rule; it is deliberately narrow, everything else must match
exactly):

1. tokens that state a wall-clock duration: a number directly followed by a time unit,
   ``12.3 s``, ``450 ms``, ``2 min``, ``1.5 h``, ``3 seconds`` (regex :data:`DURATION`); and
   tokens that state a rate per second: ``1,234 transitions/s``, ``56 env steps/s``, ``7.8 it/s``
   (regex :data:`RATE`). Each such token is replaced by ``<time>``; the rest of its line is still
   compared (``trained in 4.2 s, loss 0.31`` -> ``trained in <time>, loss 0.31``);
2. tqdm progress bars: a line holding ``NN%|`` followed by a bar, dropped whole;
3. glued values whose glue name says they are timings: a ``_``-separated word ``time``,
   ``times``, ``runtime``, ``seconds``, ``secs``, ``speed``, ``elapsed`` or ``wall``, or a name
   ending in ``_s`` (``ch02_runtime_s``, ``ch03_plan_time``, ``ch05_speed``); regex
   :data:`TIMING_GLUE`;
4. the element ids of matplotlib's HTML animations (``to_jshtml``), which its writer draws from
   ``uuid.uuid4()`` on every call: the 32 hex digits after ``_anim_img``, ``_anim_slider``,
   ``_anim_loop_select``, ``_anim_radio1_``... and ``anim`` become ``<id>`` (regex
   :data:`ANIM_ID`); the frames themselves are images and not compared.

It prints ``chapter | outputs compared | differing | tokens masked`` and, for each differing
output, the cell number and the first differing lines of both runs. Exit status: 0 when every
chapter's two runs agree, 1 when an output differs, 2 when a run failed to execute.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/ is a folder of scripts, not a package
from chapter_profile import ROOT  # noqa: E402
from convert_chapters import _shown, convert  # noqa: E402

_UNIT = r"(?:ms|s|sec|secs|seconds?|min|mins|minutes?|h|hours?)"
#: A wall-clock duration: a number, optional space, a time unit, then no further letter.
DURATION = re.compile(rf"(?<![\w.])\d[\d,]*(?:\.\d+)?(?:[eE][-+]?\d+)?\s?{_UNIT}(?![A-Za-z0-9_])")
#: A rate per second: a number, up to two words, ``/s`` (``it/s``, ``env steps/s``), or ``s/it``.
RATE = re.compile(r"(?<![\w.])\d[\d,]*(?:\.\d+)?\s?(?:[A-Za-z]+\s)?(?:[A-Za-z]+/s|s/it)(?![A-Za-z0-9_])")
#: A random element id of a matplotlib HTML animation (``uuid4().hex`` after its id prefix).
ANIM_ID = re.compile(r"(\banim|_anim_[a-z]+(?:_[a-z]+)*\d?_?)[0-9a-f]{32}\b")
#: A tqdm progress bar.
TQDM = re.compile(r"\d{1,3}%\|")
#: Glue names of timings.
TIMING_GLUE = re.compile(r"(?:^|_)(?:time|times|runtime|seconds|secs|speed|elapsed|wall)(?:_|$)|_s$")
_GLUE_PREFIX = "application/papermill.record/"


def normalise(text: str) -> tuple[str, int]:
    """``text`` with the masking rule applied (module docstring); returns it and the tokens masked."""
    masked = 0
    lines = []
    for line in text.replace("\r", "\n").splitlines():
        if TQDM.search(line):
            masked += 1
            continue
        line, n_rate = RATE.subn("<time>", line)
        line, n_duration = DURATION.subn("<time>", line)
        line, n_ids = ANIM_ID.subn(r"\1<id>", line)
        masked += n_rate + n_duration + n_ids
        lines.append(line)
    return "\n".join(lines), masked


def text_outputs(notebook) -> tuple[dict[str, str], int]:
    """Every compared text output of an executed notebook, keyed ``cell N / stdout``,
    ``cell N / display M / mime`` or ``glue name mime``.

    A cell's stream output is joined per stream before comparing: the kernel flushes stdout in
    chunks of its own choosing, so one print may arrive as one output or as two.
    """
    found: dict[str, str] = {}
    code_cells = (c for c in notebook.cells if c.cell_type == "code")
    for n, cell in enumerate(code_cells, 1):
        streams: dict[str, str] = {}
        displays = 0
        for output in cell.get("outputs", []):
            if output.output_type == "stream":
                streams[output.name] = streams.get(output.name, "") + output.text
                continue
            if output.output_type == "error":
                found[f"cell {n} / error"] = f"{output.ename}: {output.evalue}"
                continue
            displays += 1
            glue = output.get("metadata", {}).get("scrapbook", {}).get("name")
            for mime, value in output.get("data", {}).items():
                value = "".join(value) if isinstance(value, list) else str(value)
                if glue is not None and mime.startswith(_GLUE_PREFIX):
                    found[f"glue {glue} {mime[len(_GLUE_PREFIX):]}"] = value
                elif mime.startswith("text/"):
                    found[f"cell {n} / display {displays} / {mime}"] = value
        found.update({f"cell {n} / {name}": text for name, text in streams.items()})
    masked = 0
    for key in list(found):
        if key.startswith("glue ") and TIMING_GLUE.search(key.split()[1]):
            del found[key]
            masked += 1
            continue
        found[key], count = normalise(found[key])
        masked += count
    return found, masked


def execute(source: Path, timeout: int):
    """Run one chapter in a fresh kernel (quick mode); returns the executed notebook."""
    with tempfile.TemporaryDirectory() as tmp:
        notebook = nbformat.read(convert(source, Path(tmp)), as_version=4)
    client = NotebookClient(notebook, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(source.parent)}})
    return client.execute()


def first_difference(a: str, b: str, width: int = 160) -> str:
    """The first line where ``a`` and ``b`` differ, from both, shortened to ``width``."""
    lines_a, lines_b = a.splitlines(), b.splitlines()
    for i in range(max(len(lines_a), len(lines_b))):
        x = lines_a[i] if i < len(lines_a) else "<no line>"
        y = lines_b[i] if i < len(lines_b) else "<no line>"
        if x != y:
            return f"line {i + 1}:\n      run 1: {x[:width]}\n      run 2: {y[:width]}"
    return "(identical lines, different line endings)"


def compare(source: Path, timeout: int) -> dict:
    """Execute ``source`` twice and compare; returns a row of the report."""
    runs = []
    for run in (1, 2):
        started = time.perf_counter()
        try:
            outputs, masked = text_outputs(execute(source, timeout))
        except Exception as error:  # a chapter that fails is reported, the others still run
            reason = str(error).strip().splitlines()[-1:] or [type(error).__name__]
            return {"chapter": source.stem, "status": f"FAILED in run {run}: {reason[0][:160]}"}
        print(f"{source.stem}: run {run} in {time.perf_counter() - started:.1f} s", file=sys.stderr, flush=True)
        runs.append((outputs, masked))
    (first, masked), (second, _) = runs
    differing = []
    for key in sorted(set(first) | set(second)):
        if key not in first or key not in second:
            differing.append((key, f"only in run {1 if key in first else 2}"))
        elif first[key] != second[key]:
            differing.append((key, first_difference(first[key], second[key])))
    return {"chapter": source.stem, "source": source, "status": "ok", "compared": len(set(first) | set(second)),
            "differing": differing, "masked": masked}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("chapters", nargs="*", type=Path, help="chapter files (default: chapters/*.md)")
    parser.add_argument("--timeout", type=int, default=900, help="seconds allowed per cell (as make test)")
    parser.add_argument("--snippets", type=int, default=10, help="differing outputs shown per chapter")
    args = parser.parse_args(argv)
    sources = [p.resolve() for p in args.chapters] or sorted((ROOT / "chapters").glob("*.md"))
    missing = [str(p) for p in sources if not p.is_file()]
    if missing:
        parser.error(f"no such chapter file: {', '.join(missing)}")
    os.environ["ACTBOOK_MODE"] = "quick"  # inherited by every kernel started below
    rows = [compare(source, args.timeout) for source in sources]

    width = max(len("chapter"), *(len(r["chapter"]) for r in rows))
    print(f"\n{'chapter':<{width}}  {'outputs compared':>16}  {'differing':>9}  {'tokens masked':>14}")
    for r in rows:
        if r["status"] != "ok":
            print(f"{r['chapter']:<{width}}  {r['status']}")
            continue
        print(f"{r['chapter']:<{width}}  {r['compared']:>16}  {len(r['differing']):>9}  {r['masked']:>14}")
    for r in rows:
        if r["status"] == "ok" and r["differing"]:
            print(f"\n{r['chapter']} ({_shown(r['source'])}): "
                  f"{len(r['differing'])} differing output(s)")
            for key, snippet in r["differing"][:args.snippets]:
                print(f"  {key}: {snippet}")
    if any(r["status"] != "ok" for r in rows):
        return 2
    return 1 if any(r["differing"] for r in rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
