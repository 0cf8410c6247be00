"""Compile a function from a chapter's source, as written there (the teaching-version rule).

A teaching version shown in a chapter is tested as the reader sees it: the chapter is read as a
jupytext MyST notebook, the top-level ``def`` of that name is found among its code cells and compiled
on its own, with only the names the caller provides as its globals.
"""

from __future__ import annotations

import ast
from pathlib import Path

import jupytext

CHAPTERS = Path(__file__).resolve().parents[1] / "chapters"


def chapter_function(chapter: str | Path, name: str, namespace: dict | None = None):
    """The function ``name`` defined at top level in a code cell of ``chapter``.

    Args:
        chapter: a chapter file name (``"ch03_acf.md"``, looked up in ``chapters/``) or a path.
        name: the function's name.
        namespace: the globals the function sees (e.g. ``{"jax": jax, "jnp": jnp}``); nothing else
            of the chapter is executed.
    """
    path = Path(chapter) if Path(chapter).is_absolute() else CHAPTERS / chapter
    cells = [cell.source for cell in jupytext.read(path, fmt="md:myst").cells if cell.cell_type == "code"]
    found = [node for source in cells for node in ast.parse(source).body
             if isinstance(node, ast.FunctionDef) and node.name == name]
    if len(found) != 1:
        raise LookupError(f"{path.name} defines {len(found)} top-level functions {name!r}; expected one")
    scope = dict(namespace or {})
    exec(compile(ast.Module(found, type_ignores=[]), str(path), "exec"), scope)
    return scope[name]
