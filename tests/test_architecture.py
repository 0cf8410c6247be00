"""The library's import graph (issue 21): no circle among module-level imports, no arrow up to the
package root, and no private name imported across packages."""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import actlib

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "actlib"


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


MODULES = _modules()


def _imports(path: Path, *, top_level: bool):
    """``(module imported, name or None)`` for every ``actlib`` import of ``path``."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level else list(ast.walk(tree))
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "actlib":
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                yield (full, None) if full in MODULES else (node.module, alias.name)
        elif isinstance(node, ast.Import):
            yield from ((alias.name, None) for alias in node.names if alias.name.split(".")[0] == "actlib")


def _package(module: str) -> str:
    return module if MODULES[module].name == "__init__.py" else module.rsplit(".", 1)[0]


def test_module_level_imports_have_no_circle():
    edges = {module: {target for target, _ in _imports(path, top_level=True) if target in MODULES}
             for module, path in MODULES.items()}
    for module in edges:  # a package's __init__ may import its own modules; they must not import it back
        edges[module].discard("actlib") if module == "actlib" else None
    state: dict[str, int] = {}
    circles = []

    def visit(module, trail):
        state[module] = 1
        for target in sorted(edges[module]):
            if state.get(target) == 1:
                circles.append(" -> ".join([*trail[trail.index(target):], target]))
            elif target not in state:
                visit(target, [*trail, target])
        state[module] = 2

    for module in sorted(edges):
        if module not in state:
            visit(module, [module])
    assert circles == []


def test_no_module_imports_a_name_from_the_package_root():
    upward = [(module, name) for module, path in MODULES.items() if module != "actlib"
              for target, name in _imports(path, top_level=False) if target == "actlib" and name is not None]
    assert upward == []


def test_private_names_stay_inside_their_package():
    """``_name`` may be shared by the modules of one package (``actlib.metrics.r2`` uses
    ``actlib.metrics.regressors._pair_r2``) and taken from a private module of a package above
    (``actlib._io``), never imported from another package's public module."""
    offenders = []
    for module, path in MODULES.items():
        for target, name in _imports(path, top_level=False):
            if name is None or not name.startswith("_") or name.startswith("__"):
                continue
            home = _package(target) if target in MODULES else target
            private_module = target.rsplit(".", 1)[-1].startswith("_")
            inside = (_package(module) + ".").startswith(home + ".")
            if not (_package(module) == home or (inside and private_module)):
                offenders.append(f"{module}: from {target} import {name}")
    assert offenders == []


def test_one_version():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["version"] == actlib.__version__


def test_no_module_imports_its_own_package_even_lazily():
    """A module that imports its package's ``__init__`` (inside a function to dodge the import
    order) closes a circle with the ``__init__`` that imports it: ``actlib.envs.collect`` needs
    ``make``, so it imports :mod:`actlib.envs.registry`, not :mod:`actlib.envs`."""
    upward = []
    for module, path in MODULES.items():
        if path.name == "__init__.py":
            continue
        package = _package(module)
        for target, name in _imports(path, top_level=False):
            ancestor = target in MODULES and MODULES[target].name == "__init__.py" and target != "actlib"
            if ancestor and (package == target or package.startswith(target + ".")):
                upward.append(f"{module} imports {name or target} from {target}")
    assert upward == []
