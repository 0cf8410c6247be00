"""Static checks of the chapter sources; their execution is done by nbmake (see README)."""

import re
from pathlib import Path

import jupytext
import pytest

ROOT = Path(__file__).resolve().parents[1]
CHAPTERS = sorted((ROOT / "chapters").glob("*.md"))
CODE_CELL = re.compile(r"^```\{code-cell\}", re.MULTILINE)


def test_there_are_chapters():
    assert CHAPTERS, "chapters/*.md not found"
    assert not list((ROOT / "chapters").glob("*.ipynb")), "commit the .md sources, not notebooks"


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.stem)
def test_chapter_header_is_jupytext_myst_with_kernel(path):
    metadata = jupytext.read(path, fmt="md:myst").metadata
    assert metadata["jupytext"]["text_representation"]["format_name"] == "myst"
    assert metadata["kernelspec"]["name"] == "python3"


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.stem)
def test_every_code_cell_block_becomes_a_code_cell(path):
    expected = len(CODE_CELL.findall(path.read_text()))
    for fmt in ("md:myst", None):  # explicit format, and what jupytext infers from the header
        notebook = jupytext.read(path, fmt=fmt) if fmt else jupytext.read(path)
        code_cells = [c for c in notebook.cells if c.cell_type == "code"]
        assert len(code_cells) == expected >= 1, (
            f"{path.name}: {expected} {{code-cell}} blocks but {len(code_cells)} code cells "
            f"when read as {fmt or 'inferred format'}")


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.stem)
def test_chapter_follows_the_template(path):
    text = path.read_text()
    for section in ("Learning goals", "Exercises", "Where this lives in actlib"):
        assert section.lower() in text.lower(), f"{path.name} has no '{section}' section"


_SOLUTION = re.compile(r"^#\s*Solution", re.IGNORECASE)


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.stem)
def test_solutions_stay_hidden_until_clicked(path):
    """A solution's printed answer must not sit under its question: solution code cells hide the
    whole cell (source and output) behind a "Show the solution" toggle, and written solutions are
    dropdown admonitions."""
    notebook = jupytext.read(path, fmt="md:myst")
    for cell in notebook.cells:
        if cell.cell_type == "code" and _SOLUTION.match(cell.source.lstrip()):
            assert "hide-cell" in cell.metadata.get("tags", []), f"{path.name}: {cell.source.splitlines()[0]}"
            assert "solution" in cell.metadata.get("mystnb", {}).get("code_prompt_show", "").lower()
    text = path.read_text()
    for match in re.finditer(r"^```\{admonition\} Solution[^\n]*\n((?::[^\n]*\n)*)", text, re.MULTILINE):
        assert ":class: dropdown" in match.group(1), f"{path.name}: {match.group(0).splitlines()[0]}"
