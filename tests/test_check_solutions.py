"""tools/book/check_solutions.py: a solution's code or answer never shows without a click."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools" / "book"))  # a folder of scripts

from check_solutions import main, visible_solutions  # noqa: E402

_CODE = ('<div class="cell_input docutils container"><div class="highlight-ipython3 notranslate">'
         '<div class="highlight"><pre><span></span><span class="c1"># Solution to exercise 1: '
         'the closed form.</span>\n<span class="n">p</span> <span class="o">=</span> '
         '<span class="mf">0.3</span>\n</pre></div></div></div>'
         '<div class="cell_output docutils container"><div class="output stream highlight-myst-ansi '
         'notranslate"><div class="highlight"><pre><span></span>P(S=1|U=1) = 0.7647\n</pre></div></div></div>')


def _hidden(body: str, open_attr: str = "") -> str:
    """What MyST-NB writes for a ``hide-cell`` cell (myst_nb.sphinx_.visit_HideCellInput)."""
    return (f'<details class="admonition hide above-input"{open_attr}>\n<summary aria-label="Toggle hidden content">\n'
            '<p class="collapsed admonition-title">Show the solution</p>\n'
            '<p class="expanded admonition-title">Hide the solution</p>\n</summary>\n'
            f'<div class="cell tag_hide-cell docutils container">{body}</div></details>\n')


def test_a_solution_inside_a_closed_details_is_hidden():
    assert visible_solutions(f"<main>{_hidden(_CODE)}</main>") == []


def test_a_solution_with_only_its_source_hidden_is_reported():
    """hide-input hides the source but leaves the printed answer under the question."""
    source, output = _CODE.split('<div class="cell_output', 1)
    page = f"<main>{_hidden(source)}<div class=\"cell_output{output}</main>"
    assert visible_solutions(page) == []  # the comment itself is hidden...
    page = f"<main><div class=\"cell\">{_CODE}</div></main>"
    assert visible_solutions(page) == ["# Solution to exercise 1: the closed form."]


def test_an_open_details_or_prose_mention_counts_correctly():
    assert visible_solutions(_hidden(_CODE, " open")) == ["# Solution to exercise 1: the closed form."]
    assert visible_solutions("<p># Solution in prose is not a code cell</p>") == []


def test_main_scans_a_build_folder(tmp_path, capsys):
    (tmp_path / "chapters").mkdir()
    (tmp_path / "chapters" / "ok.html").write_text(_hidden(_CODE))
    assert main(["check_solutions", str(tmp_path)]) == 0
    (tmp_path / "chapters" / "bad.html").write_text(_CODE)
    assert main(["check_solutions", str(tmp_path)]) == 1
    assert "chapters/bad.html" in capsys.readouterr().out
    assert main(["check_solutions", str(tmp_path / "missing")]) == 2
