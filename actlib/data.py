"""Datasets of transitions: a validated container, splits, batching, random MLP mixing, a cache.

Array conventions (docs/ARCHITECTURE.md): the leading axis is the sample axis ``N``; observations
``obs: [N, ...]`` (float32 or uint8 pixels), actions ``int32 [N]`` (discrete, ``a0 = 0`` is the
no-op) or ``float32 [N, d_a]`` (continuous), ground-truth factors ``state: [N, K_s]``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from actlib import checks
from actlib._io import (
    atomic_write_bytes,
    atomic_write_json,
    cache_root,
    load_npz,
    npz_bytes,
    sha256_file,
)

__all__ = [
    "Transitions",
    "train_test_split",
    "minibatches",
    "MLPMixing",
    "random_mlp_mixing",
    "dataset_cache_path",
    "cached_dataset",
    "config_hash",
]

_REQUIRED = ("obs", "action", "next_obs", "state", "next_state")
_OPTIONAL = ("phase", "kappa", "reward", "done")
_FLOAT_OR_PIXELS = ("obs", "next_obs")
_FLOATS = ("state", "next_state", "reward")
#: The integer fields and their least value: a phase is a label from 0, a duration lasts a step or more.
_INTEGERS = {"phase": 0, "kappa": 1}


def _kind(array) -> str:
    return np.dtype(array.dtype).kind


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Transitions:
    """A batch of ``N`` transitions ``(obs, action, next_obs)`` with their ground-truth states.

    All fields share the leading dimension ``N``. The container is a JAX pytree, so it can be
    passed straight to :func:`actlib.train.fit`, indexed on device, or mapped with ``jax.tree``.

    Attributes:
        obs, next_obs: ``[N, *obs_shape]`` float (features) or uint8 (pixels).
        action: ``int [N]`` discrete actions or ``float [N, d_a]`` continuous actions.
        state, next_state: ``float [N, K_s]`` ground-truth factors (or ``[N, K_s, d]`` blocks).
        phase: optional ``int [N]`` phase label (Chapter 6), each ``>= 0``.
        kappa: optional ``int [N]`` duration of the transition (options, multi-step segments),
            each ``>= 1``.
        reward: optional ``float [N]``.
        done: optional ``bool [N]`` episode termination after the transition.

    Raises:
        ValueError: on unequal leading dimensions, empty data, mismatched obs/next_obs or
            state/next_state shapes, wrong dtypes, NaN/Inf in float fields, a negative ``phase``
            or a ``kappa`` below 1.
    """

    obs: Any
    action: Any
    next_obs: Any
    state: Any
    next_state: Any
    phase: Any = None
    kappa: Any = None
    reward: Any = None
    done: Any = None

    def __post_init__(self):
        # Skip validation for the placeholder leaves JAX builds while tracing or unflattening.
        leaves = [getattr(self, f) for f in _REQUIRED]
        sequences = [f for f in _REQUIRED + _OPTIONAL if isinstance(getattr(self, f), list | tuple)]
        if sequences:  # never a JAX placeholder: a caller's data that would skip every check below
            raise TypeError(f"Transitions fields must be arrays (np.asarray them first); "
                            f"{', '.join(sequences)} given as Python sequences")
        if not all(hasattr(leaf, "shape") and hasattr(leaf, "dtype") for leaf in leaves):
            return
        if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
            return
        self._validate()

    def _validate(self) -> None:
        present = {f: getattr(self, f) for f in _REQUIRED + _OPTIONAL if getattr(self, f) is not None}
        lengths = {name: (np.shape(v)[0] if np.ndim(v) else None) for name, v in present.items()}
        if any(n is None for n in lengths.values()):
            scalars = [k for k, n in lengths.items() if n is None]
            raise ValueError(f"Transitions fields need a leading sample axis; scalar fields: {scalars}")
        if len(set(lengths.values())) != 1:
            raise ValueError(f"Transitions fields must share the leading dimension N; got {lengths}")
        if lengths["obs"] == 0:
            raise ValueError("Transitions is empty (N = 0): expected at least one transition")
        for a, b in (("obs", "next_obs"), ("state", "next_state")):
            if np.shape(present[a]) != np.shape(present[b]):
                raise ValueError(f"{a} and {b} must have the same shape; got "
                                 f"{np.shape(present[a])} and {np.shape(present[b])}")
        if np.ndim(present["state"]) < 2:
            raise ValueError(f"state must be [N, K_s] (or [N, K_s, d]); got shape {np.shape(present['state'])}")
        for name, value in present.items():
            kind = _kind(value)
            if name in _FLOAT_OR_PIXELS and not (kind == "f" or np.dtype(value.dtype) == np.uint8):
                raise ValueError(f"{name} must be float or uint8 pixels; got dtype {value.dtype}")
            if name in _FLOATS and kind != "f":
                raise ValueError(f"{name} must be a float array; got dtype {value.dtype}")
            if name in _INTEGERS and kind not in "iu":
                raise ValueError(f"{name} must be an integer array; got dtype {value.dtype}")
            if name in _INTEGERS and int(np.min(np.asarray(value))) < _INTEGERS[name]:
                raise ValueError(f"{name} must be integers >= {_INTEGERS[name]}; got values in "
                                 f"[{np.min(np.asarray(value))}, {np.max(np.asarray(value))}]")
            if name == "done" and kind != "b":
                raise ValueError(f"done must be a bool array; got dtype {value.dtype}")
            if kind == "f" and not bool(np.all(np.isfinite(np.asarray(value)))):
                raise ValueError(f"{name} contains NaN or Inf values")
        action = present["action"]
        if _kind(action) in "iu":
            if np.ndim(action) != 1:
                raise ValueError(f"discrete actions must be int [N]; got shape {np.shape(action)}")
            if int(np.min(np.asarray(action))) < 0:
                raise ValueError("discrete actions must be non-negative indices (a0 = 0 is the no-op)")
        elif _kind(action) == "f":
            if np.ndim(action) != 2:
                raise ValueError(f"continuous actions must be float [N, d_a]; got shape {np.shape(action)}")
        else:
            raise ValueError(f"action must be int (discrete) or float (continuous); got dtype {action.dtype}")

    def __len__(self) -> int:
        return int(np.shape(self.obs)[0])

    @property
    def fields(self) -> dict[str, Any]:
        """The fields that are present, by name."""
        return {f: getattr(self, f) for f in _REQUIRED + _OPTIONAL if getattr(self, f) is not None}

    def take(self, index) -> Transitions:
        """The transitions at ``index`` (an integer array, slice or boolean mask)."""
        return Transitions(**{name: value[index] for name, value in self.fields.items()})

    def to_numpy(self) -> dict[str, np.ndarray]:
        """The present fields as host numpy arrays."""
        return {name: np.asarray(value) for name, value in self.fields.items()}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Any]) -> Transitions:
        """Build from a mapping (e.g. a loaded ``.npz``); unknown keys are an error."""
        unknown = set(arrays) - set(_REQUIRED + _OPTIONAL)
        if unknown:
            raise ValueError(f"unknown Transitions fields {sorted(unknown)}; expected {_REQUIRED + _OPTIONAL}")
        missing = [f for f in _REQUIRED if f not in arrays]
        if missing:
            raise ValueError(f"missing Transitions fields {missing}")
        return cls(**dict(arrays))


def _check_key(key) -> jax.Array:
    """``key`` as a ``jax.random`` key: a key unchanged, an integer seed (not a bool) made into one."""
    if checks.is_int(key):
        return jax.random.key(int(key))
    if not isinstance(key, jax.Array):
        raise TypeError(f"key must be a jax.random key or an integer seed; got {type(key).__name__} {key!r:.40}")
    return key


def train_test_split(data: Transitions, key, *, test_fraction: float = 0.2) -> tuple[Transitions, Transitions]:
    """Shuffle ``data`` under ``key`` and split it into (train, test).

    Args:
        data: the transitions to split (``N >= 2``).
        key: a ``jax.random`` key or an int seed.
        test_fraction: share of samples in the test split, in (0, 1).

    Returns:
        ``(train, test)`` with ``round(N * test_fraction)`` test samples (at least 1 each).

    Raises:
        ValueError: ``test_fraction`` not a number in (0, 1) (text and bools refused), or a split
            left empty.
        TypeError: ``key`` neither a ``jax.random`` key nor an integer (``True`` is not a seed).
    """
    test_fraction = checks.real("test_fraction", test_fraction, low=0.0, high=1.0, low_open=True, high_open=True)
    key = _check_key(key)
    n = len(data)
    n_test = int(round(n * float(test_fraction)))
    if n < 2 or n_test < 1 or n_test > n - 1:
        raise ValueError(f"cannot split {n} samples with test_fraction={test_fraction}: each split "
                         "needs at least one sample")
    order = np.asarray(jax.random.permutation(key, n))
    return data.take(order[n_test:]), data.take(order[:n_test])


def minibatches(data: Transitions, batch_size: int, key, *, drop_last: bool = True) -> Iterator[Transitions]:
    """One epoch of shuffled minibatches of ``data`` (host-side iterator, for evaluation loops).

    Training uses :func:`actlib.train.fit`, which samples batches inside a jitted scan instead.
    """
    checks.positive_int("batch_size", batch_size)
    n = len(data)
    if batch_size > n and drop_last:
        raise ValueError(f"batch_size {batch_size} exceeds the {n} samples with drop_last=True")
    order = np.asarray(jax.random.permutation(_check_key(key), n))
    stop = n - n % batch_size if drop_last else n
    for start in range(0, stop, batch_size):
        yield data.take(order[start:start + batch_size])


# --------------------------------------------------------------------------------------------
# Random MLP mixing (Lachapelle et al. 2022): the unknown observation function g_* of §4.6.2.

_LEAK = 0.2


class MLPMixing(NamedTuple):
    """An injective random MLP ``x = g(s)``: leaky-ReLU layers, no biases.

    ``weights[l]`` has shape ``[d_out_l, d_in_l]`` with orthonormal columns and is multiplied by
    ``scales[l]``, chosen so that standardised inputs give outputs whose per-feature second
    moment is about 1 after every layer. A leaky ReLU follows every layer but the last.
    """

    weights: tuple[np.ndarray, ...]
    scales: tuple[float, ...]

    @property
    def d_in(self) -> int:
        return int(self.weights[0].shape[1])

    @property
    def d_out(self) -> int:
        return int(self.weights[-1].shape[0])

    def __call__(self, s):
        """Mix ``s: [N, d_in]`` (numpy or jax) into ``x: [N, d_out]``."""
        xp = jnp if isinstance(s, jax.Array) else np
        if s.shape[-1] != self.d_in:
            raise ValueError(f"mixing expects inputs with {self.d_in} features; got shape {s.shape}")
        h = s
        for depth, (weight, scale) in enumerate(zip(self.weights, self.scales, strict=True)):
            h = scale * (h @ weight.T)
            if depth < len(self.weights) - 1:
                h = xp.where(h > 0, h, _LEAK * h)
        return h

    def invert(self, x):
        """Recover ``s`` from ``x = self(s)`` exactly (up to float error); ``x: [N, d_out]``."""
        h = np.asarray(x, dtype=np.float64)
        for depth in reversed(range(len(self.weights))):
            if depth < len(self.weights) - 1:
                h = np.where(h > 0, h, h / _LEAK)
            # Columns are orthonormal, so the left inverse of c * W is W^T / c.
            h = (h @ self.weights[depth]) / self.scales[depth]
        return h


def random_mlp_mixing(key, d_in: int, d_out: int, depth: int = 3) -> MLPMixing:
    """Sample an injective nonlinear mixing ``R^{d_in} -> R^{d_out}`` (Lachapelle et al. 2022).

    Each layer is a Gaussian matrix orthogonalised by QR (orthonormal columns, hence injective),
    scaled by ``sqrt(d_out_l / d_in_l)`` so each output feature keeps unit second moment, and, for
    layers followed by a leaky ReLU (slope 0.2), by a further ``sqrt(2 / (1 + 0.2^2))`` that
    compensates the activation's loss of second moment on symmetric inputs. The first layer maps ``d_in -> d_out``; the remaining ``depth - 1``
    layers are ``d_out -> d_out``. Width never shrinks, so the whole map is injective and
    :meth:`MLPMixing.invert` undoes it.

    Args:
        key: a ``jax.random`` key or an int seed.
        d_in: number of ground-truth features (>= 1).
        d_out: observation dimension (>= d_in).
        depth: number of linear layers (>= 1).
    """
    for name, value in (("d_in", d_in), ("d_out", d_out), ("depth", depth)):
        checks.positive_int(name, value)
    if d_out < d_in:
        raise ValueError(f"d_out ({d_out}) must be >= d_in ({d_in}) for the mixing to be injective")
    rng = np.random.default_rng(np.asarray(jax.random.key_data(_check_key(key))).ravel())
    shapes = [(d_out, d_in)] + [(d_out, d_out)] * (depth - 1)
    weights, scales = [], []
    for layer, (rows, cols) in enumerate(shapes):
        q, r = np.linalg.qr(rng.standard_normal((rows, cols)))
        weights.append((q * np.sign(np.diag(r))).astype(np.float32))  # unique, uniformly random
        activation_gain = 1.0 if layer == depth - 1 else np.sqrt(2.0 / (1.0 + _LEAK**2))
        scales.append(float(np.sqrt(rows / cols) * activation_gain))
    return MLPMixing(tuple(weights), tuple(scales))


# --------------------------------------------------------------------------------------------
# Dataset cache: npz keyed by a config hash, written atomically, verified by sha256 on load.

_CACHE_FORMAT = 1


def config_hash(config: Mapping[str, Any]) -> str:
    """A short stable hash of a JSON-serialisable config (keys sorted)."""
    try:
        canonical = json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as error:
        raise ValueError(f"dataset config must be JSON-serialisable: {error}") from error
    import hashlib

    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def dataset_cache_path(name: str, config: Mapping[str, Any], *, root: str | os.PathLike | None = None) -> Path:
    """Where :func:`cached_dataset` stores ``name`` built with ``config``."""
    if not name or not name.replace("_", "").replace("-", "").isalnum():
        raise ValueError(f"dataset name must be alphanumeric with '-' or '_'; got {name!r}")
    base = Path(root) if root is not None else cache_root() / "datasets"
    return base / f"{name}-{config_hash(config)}.npz"


def _read_verified(path: Path, meta_path: Path) -> dict[str, np.ndarray] | None:
    if not (path.is_file() and meta_path.is_file()):
        return None
    try:
        meta = json.loads(meta_path.read_text())
        if not isinstance(meta, dict):
            raise ValueError(f"its sidecar {meta_path.name} holds {json.dumps(meta)[:40]}, not a JSON object")
        if meta.get("format") != _CACHE_FORMAT or sha256_file(path) != meta.get("sha256"):
            raise ValueError("checksum mismatch")
        return load_npz(path)
    except (ValueError, OSError, KeyError) as error:
        warnings.warn(f"dataset cache {path} failed verification ({error}); regenerating it",
                      RuntimeWarning, stacklevel=3)
        return None


def cached_dataset(name: str, config: Mapping[str, Any], build: Callable[[], Mapping[str, np.ndarray]],
                   *, root: str | os.PathLike | None = None) -> dict[str, np.ndarray]:
    """Return the arrays ``build()`` makes for ``config``, building them at most once.

    The arrays are stored as ``<root>/<name>-<config_hash>.npz`` with a sidecar ``.json`` holding
    the config and the file's sha256. A file whose checksum does not match (truncated, edited,
    half-written by another tool), or whose sidecar is not a JSON object with that checksum, is
    reported with a warning and rebuilt, never used.

    Args:
        name: dataset family name (e.g. ``"grid2d"``).
        config: JSON-serialisable settings that determine the data (seed included).
        build: zero-argument function returning a mapping of numpy arrays (no object arrays).
        root: cache folder (default ``$ACTLIB_CACHE/datasets`` or ``~/.cache/actlib/datasets``).

    Raises:
        ValueError: a ``name`` that is not alphanumeric (with ``-`` / ``_``), a ``config`` that is
            not JSON-serialisable.
        TypeError: ``build()`` returned something other than a mapping of arrays that ``.npz``
            stores without pickling (nothing is written then).
    """
    path = dataset_cache_path(name, config, root=root)
    meta_path = path.with_suffix(".json")
    arrays = _read_verified(path, meta_path)
    if arrays is not None:
        return arrays
    arrays = build()
    if not isinstance(arrays, Mapping):
        raise TypeError(f"build() must return a mapping of arrays; got {type(arrays).__name__} {arrays!r:.40}")
    built = {key: np.asarray(value) for key, value in arrays.items()}
    try:
        payload = npz_bytes(built)
    except TypeError as error:  # an object array
        raise TypeError(f"build() must return arrays that .npz stores without pickling: {error}") from error
    atomic_write_bytes(path, payload)
    atomic_write_json(meta_path, {"format": _CACHE_FORMAT, "name": name, "config": dict(config),
                                  "sha256": sha256_file(path), "arrays": {k: list(v.shape) for k, v in built.items()}})
    return built
