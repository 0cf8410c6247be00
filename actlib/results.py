"""Cached results of full-mode runs: JSON files with provenance, checked against a manifest.

``data/results/<name>.json`` holds one experiment cell's numbers together with where they came
from (git commit, config, seeds, wall time, machine, library versions). ``data/manifest.json``
lists the sha256 and size of every committed file under ``data/``. A result whose file does not
match its manifest entry (truncated, edited by hand, half-written) is refused with
:class:`ResultIntegrityError`, and a missing one raises ``FileNotFoundError`` naming the command
that regenerates it. ``data/checkpoints/<name>.npz`` holds a few small trained parameter sets
(e.g. the encoders behind Chapter 3's traversals), checked against the same manifest and loaded
without pickles into the structure of a freshly initialised model. All writes are atomic.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import fcntl
import json
import os
import platform
import subprocess
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from actlib._io import atomic_write_bytes, atomic_write_json, load_npz, npz_bytes, sha256_file

__all__ = ["ResultIntegrityError", "data_dir", "provenance", "save_result", "load_result",
           "verify_manifest", "result_path", "checkpoint_path", "save_checkpoint", "load_checkpoint"]

ENV_DATA = "ACTLIB_DATA"
_REPO = Path(__file__).resolve().parents[1]
_FORMAT = 1


class ResultIntegrityError(ValueError):
    """A result file does not match its manifest entry, or has no entry at all."""


def data_dir() -> Path:
    """The ``data/`` folder of the repository (``$ACTLIB_DATA`` overrides it)."""
    return Path(os.environ.get(ENV_DATA) or _REPO / "data")


def _check_name(name: str, kind: str) -> str:
    if not isinstance(name, str) or not name or name.startswith(".") or not all(
            c.isalnum() or c in "_-." for c in name):
        raise ValueError(f"{kind} name must use letters, digits, '_', '-' or '.'; got {name!r}")
    return name


def result_path(name: str) -> Path:
    """Where the result ``name`` lives: ``data/results/<name>.json``."""
    return data_dir() / "results" / f"{_check_name(name, 'result')}.json"


def checkpoint_path(name: str) -> Path:
    """Where the checkpoint ``name`` lives: ``data/checkpoints/<name>.npz``."""
    return data_dir() / "checkpoints" / f"{_check_name(name, 'checkpoint')}.npz"


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(_REPO), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10, check=True)
        dirty = subprocess.run(["git", "-C", str(_REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() + ("-dirty" if dirty else "")


def provenance() -> dict[str, Any]:
    """Where a result comes from: commit, time, machine, library versions."""
    import jax

    from actlib import __version__

    return {
        "git_commit": _git_commit(),
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "processor": platform.machine(),
                    "cpu_count": os.cpu_count(), "jax_backend": jax.default_backend()},
        "versions": {"python": platform.python_version(), "jax": jax.__version__, "actlib": __version__},
    }


def _manifest_path() -> Path:
    return data_dir() / "manifest.json"


def _read_manifest() -> dict[str, dict[str, Any]]:
    path = _manifest_path()
    if not path.is_file():
        return {}
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ResultIntegrityError(f"{path} is not valid JSON ({error}); restore it from git") from error
    return manifest.get("files", {})


_LOCK_NAME = ".manifest.lock"


@contextlib.contextmanager
def _manifest_lock() -> Iterator[None]:
    """Hold an exclusive lock on the manifest, so parallel writers never lose each other's entries."""
    lock = data_dir() / _LOCK_NAME
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _write_manifest(files: Mapping[str, Mapping[str, Any]]) -> None:
    atomic_write_json(_manifest_path(), {"format": _FORMAT, "files": dict(sorted(files.items()))})


def _relative(path: Path) -> str:
    return path.resolve().relative_to(data_dir().resolve()).as_posix()


def save_result(name: str, values: Mapping[str, Any], *, config: Mapping[str, Any],
                seeds: Sequence[int], wall_time_s: float, command: str,
                origin: Mapping[str, Any] | None = None) -> Path:
    """Write ``data/results/<name>.json`` atomically and record its sha256 in the manifest.

    Args:
        name: result name, e.g. ``"ch3_grid2d_acf_seed0"``.
        values: the numbers (JSON-serialisable: floats, lists, nested dicts). NaN/Inf are refused.
        config: the full configuration that produced them.
        seeds: seeds used.
        wall_time_s: wall time of the run.
        command: the command that regenerates this result.
        origin: the :func:`provenance` taken when the run *started* (default: taken now), so a
            commit made while a long run was going is not attributed to it.
    """
    path = result_path(name)
    record = {"format": _FORMAT, "name": name, "values": dict(values), "config": dict(config),
              "seeds": [int(s) for s in seeds], "wall_time_s": float(wall_time_s),
              "command": command, "provenance": dict(origin) if origin is not None else provenance()}
    try:
        atomic_write_json(path, record)
    except ValueError as error:
        raise ValueError(f"result {name!r} is not JSON-serialisable without NaN/Inf: {error}") from error
    _register(path)
    return path


def _register(path: Path) -> None:
    """Record ``path``'s sha256 and size in the manifest (under the lock)."""
    with _manifest_lock():
        files = _read_manifest()
        files[_relative(path)] = {"sha256": sha256_file(path), "size": path.stat().st_size}
        _write_manifest(files)


def _verified(path: Path, kind: str, name: str, hint: str) -> Path:
    """``path`` if it exists and matches its manifest entry; else a clear error naming ``hint``."""
    if not path.is_file():
        raise FileNotFoundError(f"{kind} {name!r} not found at {path}; regenerate it with: {hint}")
    entry = _read_manifest().get(_relative(path))
    if entry is None:
        raise ResultIntegrityError(f"{path} has no entry in {_manifest_path()}: it was not written by "
                                   f"actlib.results; regenerate it with: {hint}")
    if path.stat().st_size != entry["size"] or sha256_file(path) != entry["sha256"]:
        raise ResultIntegrityError(f"{path} does not match its sha256 in {_manifest_path()} (edited or "
                                   f"truncated); restore it from git or regenerate it with: {hint}")
    return path


def load_result(name: str, *, regenerate_hint: str | None = None) -> dict[str, Any]:
    """Load and verify ``data/results/<name>.json``.

    Raises:
        FileNotFoundError: no such result (the message says how to regenerate it).
        ResultIntegrityError: the file is not in the manifest, or its size/sha256 differ.
    """
    hint = regenerate_hint or "python -m actlib.reproduce CHAPTER --mode full"
    return json.loads(_verified(result_path(name), "cached result", name, hint).read_text())


_META = "__meta__"


def _keyed_leaves(params) -> list[tuple[str, np.ndarray]]:
    import jax

    flat, _ = jax.tree_util.tree_flatten_with_path(params)
    return [(jax.tree_util.keystr(path), np.asarray(leaf)) for path, leaf in flat]


def save_checkpoint(name: str, params, *, config: Mapping[str, Any], command: str,
                    origin: Mapping[str, Any] | None = None) -> Path:
    """Write a parameter pytree to ``data/checkpoints/<name>.npz`` atomically, with its sha256 in
    the manifest.

    The leaves are stored as plain arrays named by their key paths (``"['encoder']['Dense_0']..."``),
    next to a JSON ``__meta__`` entry holding ``config``, ``command``, the key paths and the
    :func:`provenance` (``origin``, default: now). Nothing is pickled.
    """
    path = checkpoint_path(name)
    leaves = _keyed_leaves(params)
    if not leaves:
        raise ValueError(f"checkpoint {name!r}: params has no array leaves")
    for key, leaf in leaves:
        if leaf.dtype == object or not np.all(np.isfinite(leaf)):
            raise ValueError(f"checkpoint {name!r}: leaf {key} must be a finite numeric array")
    meta = {"format": _FORMAT, "name": name, "config": dict(config), "command": command,
            "keys": [key for key, _ in leaves],
            "provenance": dict(origin) if origin is not None else provenance()}
    arrays = {f"leaf_{i:04d}": leaf for i, (_, leaf) in enumerate(leaves)}
    arrays[_META] = np.array(json.dumps(meta, sort_keys=True, allow_nan=False))
    atomic_write_bytes(path, npz_bytes(arrays))
    _register(path)
    return path


def load_checkpoint(name: str, like, *, regenerate_hint: str | None = None) -> tuple[Any, dict[str, Any]]:
    """Load and verify ``data/checkpoints/<name>.npz`` into the structure of ``like``.

    Args:
        like: a parameter pytree of the model the checkpoint belongs to (e.g. ``method.init(key)``),
            or a function of the stored ``__meta__`` record returning one (when the model's shape
            depends on the stored config); its key paths, shapes and dtypes must match exactly.

    Returns:
        ``(params, meta)``: the stored parameters as a pytree shaped like ``like``, and the
        ``__meta__`` record (config, command, provenance).

    Raises:
        FileNotFoundError, ResultIntegrityError: as :func:`load_result`.
        ValueError: the checkpoint belongs to a different model (key paths, shapes or dtypes differ).
    """
    import jax

    hint = regenerate_hint or "python -m actlib.reproduce CHAPTER --mode full"
    arrays = load_npz(_verified(checkpoint_path(name), "checkpoint", name, hint))
    meta = json.loads(str(arrays.pop(_META)))
    if callable(like):
        like = like(meta)
    expected = _keyed_leaves(like)
    if meta["keys"] != [key for key, _ in expected]:
        raise ValueError(f"checkpoint {name!r} holds parameters {meta['keys']}, but the model given "
                         f"has {[key for key, _ in expected]}")
    leaves = []
    for i, (key, template) in enumerate(expected):
        stored = arrays[f"leaf_{i:04d}"]
        if stored.shape != template.shape or stored.dtype != template.dtype:
            raise ValueError(f"checkpoint {name!r}: {key} is {stored.dtype}{list(stored.shape)}, the "
                             f"model expects {template.dtype}{list(template.shape)}")
        leaves.append(stored)
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(like), leaves), meta


def verify_manifest() -> list[str]:
    """Problems found checking every manifest entry and every file under ``data/`` (empty: all good)."""
    problems = []
    files = _read_manifest()
    for relative, entry in files.items():
        path = data_dir() / relative
        if not path.is_file():
            problems.append(f"{relative}: listed in the manifest but missing")
        elif path.stat().st_size != entry["size"] or sha256_file(path) != entry["sha256"]:
            problems.append(f"{relative}: sha256 or size differs from the manifest")
    for path in sorted(data_dir().rglob("*")):
        if path.is_file() and path != _manifest_path() and path.name not in ("README.md", _LOCK_NAME):
            if _relative(path) not in files:
                problems.append(f"{_relative(path)}: present but not in the manifest")
    return problems
