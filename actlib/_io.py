"""Small, safe file primitives shared by the caches, the asset registry and the results store.

Every write goes to a temporary file in the destination folder and is moved into place with
``os.replace`` (atomic on POSIX), so a crash never leaves a half-written file under the final
name. Arrays are stored as ``.npz`` and always loaded with ``allow_pickle=False``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

_CHUNK = 1 << 20

ENV_CACHE = "ACTLIB_CACHE"


def cache_root() -> Path:
    """The root of every actlib cache: ``$ACTLIB_CACHE`` if set and non-empty, else ``~/.cache/actlib``.

    Each cache keeps its own sub-folder (``datasets``, ``assets``, ``training``,
    ``rerun_web_viewer``); the variable is read on every call so tests and users can redirect it.
    """
    return Path(os.environ.get(ENV_CACHE) or Path.home() / ".cache" / "actlib")


def sha256_bytes(data: bytes) -> str:
    """Hex sha256 digest of ``data``."""
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 digest of the file at ``path``, read in 1 MiB chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(_CHUNK), b""):
            digest.update(chunk)
    return digest.hexdigest()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, rename)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; results and caches are meant to be shared
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def atomic_write_json(path: str | os.PathLike, obj) -> Path:
    """Serialise ``obj`` as indented, key-sorted JSON and write it atomically."""
    text = json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"
    return atomic_write_bytes(path, text.encode("utf-8"))


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """Serialise a mapping of arrays to uncompressed ``.npz`` bytes (object arrays refused)."""
    for name, value in arrays.items():
        if np.asarray(value).dtype == object:
            raise TypeError(f"array {name!r} has dtype object, which .npz can only store by pickling")
    buffer = io.BytesIO()
    np.savez(buffer, **{k: np.asarray(v) for k, v in arrays.items()})
    return buffer.getvalue()


def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Load every array of an ``.npz`` file into memory, never unpickling anything."""
    with np.load(path, allow_pickle=False) as archive:
        return {name: archive[name] for name in archive.files}
