"""Resumable training: :func:`actlib.train.fit`'s state, saved between chunks and picked up again.

A full-mode cell of Chapter 3 trains for hours (ACF on Taxi's pixels: about 1.4 h per seed on one
core), longer than a working sitting. Given a :class:`TrainingState`, ``fit`` writes its carry (the
parameters and optimiser state of every seed), the step count, the loss history so far and the
wall time spent, after a chunk; a later ``fit`` with the same file and settings continues from
there. Step ``i`` draws its minibatch and loss key from ``fold_in(key, i)`` and the carry is stored
exactly (float32 arrays as they are), so a resumed run ends with the same parameters and losses as
an uninterrupted one with the same chunk size.

The file is one ``.npz`` (plain arrays, loaded with ``allow_pickle=False``), written atomically,
with a JSON ``__meta__`` entry: the format, a fingerprint of what is being trained (the caller's
``tag``, e.g. a cell's config hash, plus the step count, batch size, seeds, dataset size and the
carry's key paths, shapes and dtypes), the steps done and the seconds spent.

Saving and resuming are best-effort, and a file is checked before it is trusted or even read
whole. :meth:`TrainingState.load` reads the small ``__meta__`` entry first, compares its
fingerprint, then checks every array's header against the layout the fingerprint implies (the
caller's own carry, ``[S, done]`` losses): names, dtypes, shapes, and a declared size equal to
what the header says, with no compression, so a crafted header cannot make it allocate or inflate
more than the caller's own parameters take. Then the step count (``1 <= done <= steps``) and the
finiteness of every array: a state holding NaN weights comes from a run that diverged and is never
resumed. A file that fails any check, or cannot be read at all (``MemoryError`` included), is
reported with a warning naming the reason and ignored: training starts from step 0 and overwrites
it. A save that fails (a read-only cache, a folder where the file should be) warns and training
goes on; so does a failed :meth:`TrainingState.remove`.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from actlib import checks
from actlib._io import atomic_write_bytes, cache_root, npz_bytes

__all__ = ["TrainingState", "SavedProgress", "training_state_dir"]

_FORMAT = 1
_META = "__meta__"


def training_state_dir() -> Path:
    """Default folder of training states: ``$ACTLIB_CACHE/training`` or ``~/.cache/actlib/training``."""
    return cache_root() / "training"


class SavedProgress(NamedTuple):
    """What a :class:`TrainingState` file holds.

    Attributes:
        carry_leaves: the carry's leaves in ``jax.tree_util`` order (arrays ``[S, ...]``).
        done: optimisation steps completed.
        losses: loss per completed step, ``[S, done]``.
        aux: each auxiliary scalar per completed step, ``[S, done]``.
        elapsed_s: wall time of all earlier sittings together.
        sittings: how many sittings have written this file.
    """

    carry_leaves: list[np.ndarray]
    done: int
    losses: np.ndarray
    aux: dict[str, np.ndarray]
    elapsed_s: float
    sittings: int


def _keyed(carry) -> list[tuple[str, np.ndarray]]:
    import jax

    flat, _ = jax.tree_util.tree_flatten_with_path(carry)
    return [(jax.tree_util.keystr(path), np.asarray(leaf)) for path, leaf in flat]


class TrainingState:
    """One resumable training run's file (``path``), identified by ``tag``.

    Args:
        path: the ``.npz`` file (created on the first save; its folder too).
        tag: what the caller's training is (a string, e.g. ``"acf-taxi-<config hash>"``): ``fit``
            cannot tell two loss functions apart, so a file saved under another tag is never resumed.
        save_every_s: seconds of training between two saves (the final chunk is always saved), a
            finite number >= 0.

    Raises:
        TypeError: ``path`` is not a ``str`` or ``os.PathLike``.
        ValueError: ``path`` does not end in ``.npz``, ``tag`` is not a non-empty string, or
            ``save_every_s`` is not a finite number >= 0 (``True``, NaN and text are refused).
    """

    def __init__(self, path: str | os.PathLike, *, tag: str, save_every_s: float = 120.0):
        if not isinstance(tag, str) or not tag:
            raise ValueError(f"tag must be a non-empty string naming the training; got {tag!r}")
        self.save_every_s = checks.non_negative("save_every_s", save_every_s)
        if not isinstance(path, str | os.PathLike):
            raise TypeError(f"path must be a str or os.PathLike naming an .npz file; got {type(path).__name__} {path!r}")
        self.path = Path(path)
        if self.path.suffix != ".npz":
            raise ValueError(f"path must name an .npz file (a training state); got {str(self.path)!r}")
        self.tag = tag
        self._last_save = time.monotonic()

    def __repr__(self) -> str:
        return f"TrainingState({str(self.path)!r}, tag={self.tag!r})"

    def fingerprint(self, carry, settings: Mapping[str, Any]) -> dict[str, Any]:
        """The fingerprint a file must carry to be resumed: tag, ``settings`` and the carry's layout."""
        return {"tag": self.tag, **dict(settings),
                "carry": [[key, str(leaf.dtype), list(leaf.shape)] for key, leaf in _keyed(carry)]}

    def load(self, fingerprint: Mapping[str, Any]) -> SavedProgress | None:
        """The saved progress if the file exists, passes every check of the module docstring and
        matches ``fingerprint``; otherwise None, with a ``RuntimeWarning`` naming the reason."""
        if not self.path.is_file():
            return None
        try:
            return _read_progress(self.path, json.loads(json.dumps(dict(fingerprint))))
        except _Refused as refusal:
            warnings.warn(f"training state {self.path} {refusal}; training from step 0",
                          RuntimeWarning, stacklevel=3)
            return None

    def saved_steps(self) -> int | None:
        """Steps done according to the file's metadata (for listings such as ``reproduce --dry-run``;
        :meth:`load` alone decides whether the file is resumed); None when there is no readable file."""
        try:
            with zipfile.ZipFile(self.path) as archive:
                done = _read_meta(archive).get("done")
        except (_Refused, *_READ_ERRORS):
            return None
        return done if type(done) is int else None

    def due(self) -> bool:
        """Whether ``save_every_s`` has passed since the last save (or since this object was made)."""
        return time.monotonic() - self._last_save >= self.save_every_s

    def save(self, fingerprint: Mapping[str, Any], carry, *, done: int, losses: np.ndarray,
             aux: Mapping[str, np.ndarray], elapsed_s: float, sittings: int) -> Path | None:
        """Write the progress atomically (the previous file stays whole until the new one replaces it).

        Returns the path, or None when the file could not be written (a ``RuntimeWarning`` says why;
        training goes on without it)."""
        arrays = {f"leaf_{i:04d}": leaf for i, (_, leaf) in enumerate(_keyed(carry))}
        arrays["losses"] = np.asarray(losses)
        arrays.update({f"aux_{key}": np.asarray(value) for key, value in aux.items()})
        meta = {"format": _FORMAT, "fingerprint": dict(fingerprint), "done": int(done),
                "aux": sorted(aux), "elapsed_s": float(elapsed_s), "sittings": int(sittings)}
        arrays[_META] = np.array(json.dumps(meta, sort_keys=True, allow_nan=False))
        self._last_save = time.monotonic()  # a failed save is retried after save_every_s, too
        try:
            atomic_write_bytes(self.path, npz_bytes(arrays))
        except OSError as error:
            warnings.warn(f"training state {self.path} could not be saved ({error}); training goes on, "
                          f"but an interruption would lose the steps since the last save",
                          RuntimeWarning, stacklevel=2)
            return None
        return self.path

    def remove(self) -> None:
        """Delete the file (once the run's result is stored); a failure only warns."""
        try:
            self.path.unlink(missing_ok=True)
        except OSError as error:
            warnings.warn(f"training state {self.path} could not be removed ({error}); delete it by hand",
                          RuntimeWarning, stacklevel=2)


class _Refused(Exception):
    """Why a training state file is not resumed (the text completes "training state <path> ...")."""


#: Errors of reading a damaged or crafted file (a MemoryError too: no header is trusted to size
#: an allocation, but nothing else the file can provoke may escape ``load``).
_READ_ERRORS = (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile, MemoryError)
#: Largest ``__meta__`` entry read, in bytes (a fingerprint of a few hundred leaves takes ~100 kB).
_MAX_META_BYTES = 16 << 20


def _member_header(archive: zipfile.ZipFile, name: str):
    """``(handle, shape, dtype, data_bytes)`` of the ``.npy`` member ``name``, its header checked
    against the member's declared size before any data is read."""
    try:
        info = archive.getinfo(f"{name}.npy")
    except KeyError:
        raise _Refused(f"cannot be read (it has no {name!r} array)") from None
    if info.compress_type != zipfile.ZIP_STORED:
        raise _Refused(f"cannot be read ({name!r} is compressed; fit writes states uncompressed)")
    handle = archive.open(info)
    try:
        version = np.lib.format.read_magic(handle)
        readers = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
        if version not in readers:
            raise _Refused(f"cannot be read ({name!r} has .npy version {version})")
        shape, fortran, dtype = readers[version](handle)
        size = math.prod(shape) * dtype.itemsize
        if fortran or dtype.hasobject or info.file_size - handle.tell() != size:
            raise _Refused(f"cannot be read ({name!r} declares {dtype}{list(shape)}, {size} bytes, in a "
                           f"member of {info.file_size - handle.tell()} data bytes)")
    except BaseException:
        handle.close()
        raise
    return handle, tuple(shape), dtype, size


def _read_member(archive: zipfile.ZipFile, name: str, shape: tuple, dtype: str | None) -> np.ndarray:
    """The array ``name``, read only if its header declares ``shape`` and ``dtype`` (None: any float)."""
    handle, declared, declared_dtype, size = _member_header(archive, name)
    with handle:
        if declared != shape or (str(declared_dtype) != dtype if dtype else declared_dtype.kind != "f"):
            raise _Refused(f"cannot be read ({name!r} is {declared_dtype}{list(declared)}, expected "
                           f"{dtype or 'float'}{list(shape)})")
        buffer = bytearray(size)
        if handle.readinto(buffer) != size:
            raise _Refused(f"cannot be read ({name!r} is truncated)")
    return np.frombuffer(buffer, dtype=declared_dtype).reshape(shape)


def _read_meta(archive: zipfile.ZipFile) -> dict[str, Any]:
    """The ``__meta__`` JSON object, its size bounded by :data:`_MAX_META_BYTES`."""
    handle, shape, dtype, size = _member_header(archive, _META)
    with handle:
        if shape != () or dtype.kind != "U" or size > _MAX_META_BYTES:
            raise _Refused(f"cannot be read (its {_META} is {dtype}{list(shape)}, not a short text)")
        text = str(np.frombuffer(handle.read(size), dtype=dtype)[0])
    meta = json.loads(text)
    if not isinstance(meta, dict):
        raise _Refused(f"cannot be read (its {_META} is a {type(meta).__name__}, not an object)")
    return meta


def _meta_problem(meta: dict[str, Any], steps) -> str | None:
    """What is wrong with a ``__meta__`` whose fingerprint matched (None: nothing)."""
    done, aux = meta.get("done"), meta.get("aux")
    elapsed, sittings = meta.get("elapsed_s"), meta.get("sittings")
    if type(done) is not int or done < 1 or (type(steps) is int and done > steps):
        return f"records {done!r} steps done of {steps!r}"
    if not (isinstance(aux, list) and all(isinstance(k, str) for k in aux) and len(set(aux)) == len(aux)):
        return f"names its auxiliary losses {aux!r}"
    if isinstance(elapsed, bool) or not isinstance(elapsed, int | float) or not math.isfinite(elapsed) \
            or elapsed < 0:
        return f"records {elapsed!r} seconds spent"
    if type(sittings) is not int or sittings < 1:
        return f"records {sittings!r} sittings"
    return None


def _read_progress(path: Path, fingerprint: dict[str, Any]) -> SavedProgress:
    """Read and check the file (module docstring); :class:`_Refused` with the reason otherwise."""
    try:
        with zipfile.ZipFile(path) as archive:
            meta = _read_meta(archive)
            if meta.get("format") != _FORMAT:
                raise _Refused(f"cannot be read (format {meta.get('format')!r}, expected {_FORMAT})")
            if meta.get("fingerprint") != fingerprint:
                raise _Refused("belongs to another training (its fingerprint differs from this one's)")
            problem = _meta_problem(meta, fingerprint.get("steps"))
            if problem is not None:
                raise _Refused(f"cannot be resumed (it {problem})")
            layout = fingerprint["carry"]
            seeds = layout[0][2][0] if layout and layout[0][2] else 1
            history = (seeds, meta["done"])
            expected = {f"leaf_{i:04d}" for i in range(len(layout))} | {"losses", _META}
            expected |= {f"aux_{key}" for key in meta["aux"]}
            present = {name.removesuffix(".npy") for name in archive.namelist()}
            if present != expected:
                raise _Refused(f"cannot be read (it holds arrays {sorted(present)}, expected "
                               f"{sorted(expected)})")
            leaves = [_read_member(archive, f"leaf_{i:04d}", tuple(shape), dtype)
                      for i, (_, dtype, shape) in enumerate(layout)]
            losses = _read_member(archive, "losses", history, None)
            aux = {key: _read_member(archive, f"aux_{key}", history, None) for key in meta["aux"]}
    except _Refused:
        raise
    except _READ_ERRORS as error:
        raise _Refused(f"cannot be read ({error!r})") from error
    for (key, _, _), leaf in zip(layout, leaves, strict=True):
        if leaf.dtype.kind in "fc" and not np.all(np.isfinite(leaf)):
            raise _Refused(f"holds non-finite values (NaN or Inf) in {key}: the run that saved it "
                           f"diverged, so it is not resumed")
    if not (np.all(np.isfinite(losses)) and all(np.all(np.isfinite(v)) for v in aux.values())):
        raise _Refused("holds non-finite losses: the run that saved it diverged, so it is not resumed")
    return SavedProgress(leaves, meta["done"], losses, aux, float(meta["elapsed_s"]), meta["sittings"])
