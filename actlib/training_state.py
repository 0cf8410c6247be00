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
carry's key paths, shapes and dtypes), the steps done and the seconds spent. A file that cannot be
read, or whose fingerprint differs, is reported with a warning and ignored (training starts from
step 0 and overwrites it), never trusted.
"""

from __future__ import annotations

import json
import os
import time
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from actlib._io import atomic_write_bytes, cache_root, load_npz, npz_bytes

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
        save_every_s: seconds of training between two saves (the final chunk is always saved).
    """

    def __init__(self, path: str | os.PathLike, *, tag: str, save_every_s: float = 120.0):
        if not isinstance(tag, str) or not tag:
            raise ValueError(f"tag must be a non-empty string naming the training; got {tag!r}")
        if not (isinstance(save_every_s, int | float) and save_every_s >= 0):
            raise ValueError(f"save_every_s must be a non-negative number; got {save_every_s!r}")
        self.path = Path(path)
        if self.path.suffix != ".npz":
            raise ValueError(f"a training state is an .npz file; got {str(self.path)!r}")
        self.tag = tag
        self.save_every_s = float(save_every_s)
        self._last_save = time.monotonic()

    def __repr__(self) -> str:
        return f"TrainingState({str(self.path)!r}, tag={self.tag!r})"

    def fingerprint(self, carry, settings: Mapping[str, Any]) -> dict[str, Any]:
        """The fingerprint a file must carry to be resumed: tag, ``settings`` and the carry's layout."""
        return {"tag": self.tag, **dict(settings),
                "carry": [[key, str(leaf.dtype), list(leaf.shape)] for key, leaf in _keyed(carry)]}

    def load(self, fingerprint: Mapping[str, Any]) -> SavedProgress | None:
        """The saved progress if the file exists, reads back intact and matches ``fingerprint``."""
        if not self.path.is_file():
            return None
        try:
            arrays = load_npz(self.path)
            meta = json.loads(str(arrays.pop(_META)))
            if meta.get("format") != _FORMAT:
                raise ValueError(f"format {meta.get('format')!r}, expected {_FORMAT}")
            leaves = [arrays[f"leaf_{i:04d}"] for i in range(len(meta["fingerprint"]["carry"]))]
            progress = SavedProgress(leaves, int(meta["done"]), arrays["losses"],
                                     {key: arrays[f"aux_{key}"] for key in meta["aux"]},
                                     float(meta["elapsed_s"]), int(meta["sittings"]))
        except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as error:
            warnings.warn(f"training state {self.path} cannot be read ({error!r}); training from step 0",
                          RuntimeWarning, stacklevel=3)
            return None
        if meta["fingerprint"] != json.loads(json.dumps(dict(fingerprint))):
            warnings.warn(f"training state {self.path} belongs to another training (its fingerprint "
                          f"differs from this one's); training from step 0", RuntimeWarning, stacklevel=3)
            return None
        if progress.losses.shape[-1] != progress.done:
            warnings.warn(f"training state {self.path} holds {progress.losses.shape[-1]} losses for "
                          f"{progress.done} steps; training from step 0", RuntimeWarning, stacklevel=3)
            return None
        return progress

    def saved_steps(self) -> int | None:
        """Steps done according to the file's metadata (for listings such as ``reproduce --dry-run``;
        :meth:`load` alone decides whether the file is resumed); None when there is no readable file."""
        try:
            with np.load(self.path, allow_pickle=False) as archive:
                return int(json.loads(str(archive[_META]))["done"])
        except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile):
            return None

    def due(self) -> bool:
        """Whether ``save_every_s`` has passed since the last save (or since this object was made)."""
        return time.monotonic() - self._last_save >= self.save_every_s

    def save(self, fingerprint: Mapping[str, Any], carry, *, done: int, losses: np.ndarray,
             aux: Mapping[str, np.ndarray], elapsed_s: float, sittings: int) -> Path:
        """Write the progress atomically (the previous file stays whole until the new one replaces it)."""
        arrays = {f"leaf_{i:04d}": leaf for i, (_, leaf) in enumerate(_keyed(carry))}
        arrays["losses"] = np.asarray(losses)
        arrays.update({f"aux_{key}": np.asarray(value) for key, value in aux.items()})
        meta = {"format": _FORMAT, "fingerprint": dict(fingerprint), "done": int(done),
                "aux": sorted(aux), "elapsed_s": float(elapsed_s), "sittings": int(sittings)}
        arrays[_META] = np.array(json.dumps(meta, sort_keys=True, allow_nan=False))
        atomic_write_bytes(self.path, npz_bytes(arrays))
        self._last_save = time.monotonic()
        return self.path

    def remove(self) -> None:
        """Delete the file (once the run's result is stored)."""
        self.path.unlink(missing_ok=True)
