"""Input checks shared by the metrics (and reused by the methods, agents and environments).

Each helper turns an argument into a NumPy array of the expected kind or raises ``ValueError``
saying what it expected and what it received: real ``float64`` arrays with no NaN/Inf
(:func:`_as_float`, :func:`_check_finite`, :func:`_finite`), integer index arrays
(:func:`_as_index`), sample matrices ``[N, C]`` (rank-3 ``[N, K, d_block]`` inputs are flattened
and their blocks returned, :func:`_samples`), equal sample counts (:func:`_same_n`), matrices
``[K_z, K_s]`` (:func:`_matrix`), vectors (:func:`_vector`), non-constant columns
(:func:`_nonconstant`) and real scalars (:func:`_is_real`).  ``actlib.methods``, ``actlib.envs``,
:mod:`actlib.ddqn` and :mod:`actlib.abstract_mdp` import ``_as_index``, ``_finite``, ``_is_real``
and ``_vector`` from :mod:`actlib.metrics`, which re-exports them.
"""

from __future__ import annotations

import numpy as np


def _as_float(name: str, x) -> np.ndarray:
    if isinstance(x, (str, bytes)):
        raise ValueError(f"{name} must be a numeric array; got {type(x).__name__} {x[:20]!r}")
    if np.iscomplexobj(x):
        raise ValueError(f"{name} must be a real-valued numeric array; got complex dtype {np.asarray(x).dtype}")
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"{name} must be a numeric array; got {type(x).__name__} that cannot be converted"
        ) from err
    return a


def _check_finite(name: str, a: np.ndarray) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} must be finite; found {int(bad.sum())} NaN/Inf value(s), first at index {first}"
        )


def _finite(name: str, x, *, dtype=np.float64) -> np.ndarray:
    """``x`` as a finite, real ``dtype`` array (text, complex, object and NaN/Inf refused)."""
    a = _as_float(name, x)
    _check_finite(name, a)
    return a.astype(dtype, copy=False)


def _as_index(name: str, x, *, high: int | None = None) -> np.ndarray:
    """``x`` as an ``int64`` array of indices in ``[0, high)`` (any ``>= 0`` when ``high`` is None).

    Integer dtypes only: a float, bool, complex, text or object array is refused, not cast.
    """
    try:
        a = None if isinstance(x, (str, bytes)) else np.asarray(x)
    except (TypeError, ValueError):
        a = None
    if a is None or a.dtype.kind not in "iu":
        got = f"dtype {a.dtype}" if a is not None else f"{type(x).__name__} {str(x)[:20]!r}"
        raise ValueError(f"{name} must be an array of integer indices; got {got}")
    if a.size and (a.min() < 0 or (high is not None and a.max() >= high)):
        allowed = f"[0, {high})" if high is not None else "[0, inf)"
        raise ValueError(f"{name} must lie in {allowed}; got values in [{a.min()}, {a.max()}]")
    return a.astype(np.int64)


def _samples(name: str, x, *, allow_blocks: bool) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """``x`` as a finite ``[N, C]`` float64 array, plus the blocks implied by a rank-3 input."""
    a = _as_float(name, x)
    implied = None
    if a.ndim == 3 and allow_blocks:
        n, k, d = a.shape
        if k == 0 or d == 0:
            raise ValueError(f"{name} must have K >= 1 blocks of size >= 1; got shape {a.shape}")
        implied = [np.arange(i * d, (i + 1) * d) for i in range(k)]
        a = a.reshape(n, k * d)
    elif a.ndim != 2:
        want = "[N, K] or [N, K, d_block]" if allow_blocks else "[N, K]"
        raise ValueError(f"{name} must have shape {want}; got shape {a.shape} (rank {a.ndim})")
    if a.shape[1] == 0:
        raise ValueError(f"{name} must have at least one column (K >= 1); got shape {a.shape}")
    if a.shape[0] == 0:
        raise ValueError(f"{name} must have at least one sample (N >= 1); got shape {a.shape}")
    _check_finite(name, a)
    return a, implied


def _same_n(**arrays: np.ndarray) -> int:
    sizes = {k: v.shape[0] for k, v in arrays.items()}
    if len(set(sizes.values())) != 1:
        got = ", ".join(f"{k} has N={n}" for k, n in sizes.items())
        raise ValueError(f"all inputs must have the same number of samples N; got {got}")
    return next(iter(sizes.values()))


def _matrix(name: str, m, *, nonneg: bool = False) -> np.ndarray:
    a = _as_float(name, m)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix [K_z, K_s]; got shape {a.shape}")
    if 0 in a.shape:
        raise ValueError(f"{name} must be non-empty (K >= 1 rows and columns); got shape {a.shape}")
    _check_finite(name, a)
    if nonneg and (a < 0).any():
        raise ValueError(
            f"{name} must be non-negative (an importance / R² matrix); found minimum {a.min():.4g} "
            "(use r2_matrix(..., clip=True) or clip the matrix at 0)"
        )
    return a


def _vector(name: str, x, *, min_len: int = 1) -> np.ndarray:
    a = _as_float(name, x)
    if a.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array; got shape {a.shape}")
    if a.size < min_len:
        raise ValueError(f"{name} must hold at least {min_len} value(s); got {a.size}")
    _check_finite(name, a)
    return a


def _nonconstant(name: str, a: np.ndarray) -> None:
    const = np.flatnonzero(a.std(0) == 0)
    if const.size:
        raise ValueError(
            f"every column of {name} must vary (R² of a constant target is undefined); columns "
            f"{const.tolist()} are constant"
        )


def _is_real(x) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)
