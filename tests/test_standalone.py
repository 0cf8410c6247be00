"""The repository stands alone: nothing names a path outside it, and every document the code cites
is in it (a clone has no ``../shared`` folder beside it)."""

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Everything a user runs or reads first, and the code.
_SCANNED = ["Makefile", ".ci/run", "README.md", "pyproject.toml", "_config.yml", "actlib", "tools",
            "tests", "chapters", "book", "docs"]
_TEXT_SUFFIXES = {".py", ".md", ".sh", ".yml", ".yaml", ".toml", ".txt", ".cfg", ".js", ""}


def _tracked(entry: str) -> list[Path] | None:
    """The files git tracks under ``entry`` (None where git or the checkout is missing)."""
    try:
        listed = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z", "--", entry], capture_output=True,
                                check=True, timeout=60).stdout.decode().split("\0")
    except (OSError, subprocess.SubprocessError):
        return None
    return [ROOT / name for name in listed if name]


def _files():
    """The repository's own text files: what git tracks (fetched widget scripts, builds and
    virtual environments are not the repository's), or every file where git is missing."""
    for entry in _SCANNED:
        path = ROOT / entry
        candidates = _tracked(entry)
        if candidates is None:
            candidates = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
        for candidate in candidates:
            if candidate.is_file() and candidate.suffix in _TEXT_SUFFIXES and "__pycache__" not in candidate.parts:
                yield candidate


def test_no_file_names_a_path_outside_the_repository():
    this = Path(__file__).resolve()
    offenders = [f"{path.relative_to(ROOT)}:{number}" for path in _files() if path.resolve() != this
                 for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1)
                 if re.search(r"\.\./shared|(?<![\w/.])shared/(data|reference|thesis|DESIGN)", line)]
    assert offenders == []


_CITATION = re.compile(r"\b((?:docs|data)/[\w./-]+\.md|(?:DESIGN|ARCHITECTURE|CONTRIBUTING)\.md)\b")


@pytest.mark.parametrize("path", list(_files()), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_cited_document_is_in_the_repository(path):
    cited = set(_CITATION.findall(path.read_text(errors="replace")))
    missing = sorted(name for name in cited
                     if not any((folder / name).is_file() for folder in (ROOT, ROOT / "docs", path.parent)))
    assert missing == [], f"{path.relative_to(ROOT)} cites documents the repository lacks"
