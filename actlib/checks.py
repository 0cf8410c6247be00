"""Argument checks shared by every ``actlib`` package, with one error style.

Each function checks one kind of argument and either returns it in a normal form (a Python
``int`` / ``float``, a NumPy array of a known dtype) or raises an exception whose message names
the argument, says what was expected and what was got, e.g.::

    ValueError: steps must be a positive integer; got 0
    ValueError: z must be finite; found 3 NaN/Inf value(s), first at index (12, 0)
    ValueError: loop must be one of ('scan', 'python'); got 'while'

Rules shared by all of them:

* **Integers** are Python ``int`` or NumPy integer scalars; ``bool`` / ``np.bool_`` are *not*
  integers, and floats are never truncated (``3.0`` is refused where an integer is expected).
* **Real numbers** are ``int`` / ``float`` / NumPy integer or floating scalars or 0-d real arrays;
  ``bool``, text and complex numbers are refused, and so are NaN and Inf.
* **Flags** are ``bool`` or ``np.bool_`` (:func:`flag`); ``1`` and truthy strings (``'no'``) are refused.
* **Arrays** of numbers are converted to ``float64`` (:func:`as_float`) or ``int64``
  (:func:`as_index`); text, complex, object and (for indices) float or bool arrays are refused,
  not cast.
* The exception is ``ValueError``; :func:`integer` and :func:`real` take ``wrong_type=TypeError``
  for an argument that is not a number at all where a caller's contract says so (a seed).

The functions, by kind of argument:

* scalars: :func:`is_int`, :func:`is_real`, :func:`is_flag`, :func:`flag`, :func:`integer`,
  :func:`positive_int`, :func:`seed`, :func:`index`, :func:`real`, :func:`positive`,
  :func:`non_negative`, :func:`probability`, :func:`one_of`;
* configs: :func:`fields` checks each field of a dataclass against its annotation;
* arrays: :func:`as_float`, :func:`check_finite`, :func:`finite`, :func:`as_index`,
  :func:`vector`, :func:`matrix`, :func:`samples`, :func:`at_most_one`, :func:`same_n`,
  :func:`nonconstant`;
* discrete actions: :func:`action`, :func:`actions`;
* memory: :func:`allocation` refuses an argument whose estimated allocation exceeds
  :func:`max_bytes` (16 GiB by default, ``$ACTLIB_MAX_BYTES`` to change it), before allocating.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Collection, Iterable
from typing import Any

import numpy as np

__all__ = [
    "MAX_BYTES",
    "MAX_BYTES_ENV",
    "action",
    "actions",
    "allocation",
    "as_float",
    "as_index",
    "at_most_one",
    "check_finite",
    "fields",
    "finite",
    "flag",
    "index",
    "integer",
    "is_flag",
    "is_int",
    "is_real",
    "matrix",
    "max_bytes",
    "non_negative",
    "nonconstant",
    "one_of",
    "positive",
    "positive_int",
    "probability",
    "real",
    "same_n",
    "samples",
    "seed",
    "vector",
]


def _shown(value: Any) -> str:
    """``repr`` of ``value``, with NumPy scalars shown as the Python numbers they hold."""
    if isinstance(value, np.generic):
        value = value.item()
    return repr(value)


# -- scalars -----------------------------------------------------------------------------------


def is_int(value: Any) -> bool:
    """Whether ``value`` is an integer scalar: ``int`` or a NumPy integer, not ``bool``."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real scalar: ``int`` / ``float`` or a NumPy integer / floating, not ``bool``."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def integer(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None,
            wrong_type: type[Exception] = ValueError, note: str = "") -> int:
    """``value`` as a Python ``int``, checked to be an integer in ``[minimum, maximum]``.

    Args:
        name: the argument's name, for the message.
        value: an ``int`` or NumPy integer scalar (``bool`` and floats are refused).
        minimum, maximum: inclusive bounds; ``None`` for no bound.
        wrong_type: the exception raised when ``value`` is not an integer at all (``ValueError``
            by default; out-of-range integers always raise ``ValueError``).
        note: an explanation appended to the expectation, e.g. the names of the options.

    Raises:
        ValueError: ``"{name} must be a positive integer; got 0"``, ``"... an integer >= 2 ..."``,
            ``"... an integer in [0, 3] ..."``.
    """
    if minimum == 1 and maximum is None:
        want = "a positive integer"
    elif minimum is not None and maximum is not None:
        want = f"an integer in [{minimum}, {maximum}]"
    elif minimum is not None:
        want = f"an integer >= {minimum}"
    elif maximum is not None:
        want = f"an integer <= {maximum}"
    else:
        want = "an integer"
    message = f"{name} must be {want}{f' ({note})' if note else ''}; got {_shown(value)}"
    if not is_int(value):
        raise wrong_type(message)
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        raise ValueError(message)
    return int(value)


def positive_int(name: str, value: Any, minimum: int = 1) -> int:
    """``value`` as a Python ``int``, checked to be an integer ``>= minimum`` (bools refused).

    Raises:
        ValueError: ``"steps must be a positive integer; got 0"`` (``minimum=1``) or
            ``"k must be an integer >= 2; got 1"``.
    """
    return integer(name, value, minimum=minimum)


def seed(name: str, value: Any, *, maximum: int | None = None) -> int:
    """``value`` as a Python ``int``, checked to be a seed: an integer ``>= 0`` (and ``<= maximum``).

    Gymnasium, NumPy and scikit-learn take non-negative integer seeds; ``maximum`` is the largest
    one a library accepts (scikit-learn's ``random_state``: ``2**32 - 1``).

    Raises:
        TypeError: not an integer (a float, a bool, text): ``"seed must be an integer >= 0; got 1.5"``.
        ValueError: a negative integer, or one above ``maximum``.
    """
    return integer(name, value, minimum=0, maximum=maximum, wrong_type=TypeError)


def index(name: str, value: Any, n: int, *, note: str = "") -> int:
    """``value`` as a Python ``int``, checked to be an integer index in ``[0, n)``.

    Raises:
        ValueError: ``"target must be an integer in [0, 3); got 3"``.
    """
    message = f"{name} must be an integer in [0, {n}){f' ({note})' if note else ''}; got {_shown(value)}"
    if not is_int(value) or not 0 <= value < n:
        raise ValueError(message)
    return int(value)


def _interval(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high:g}"
    return ""


def real(name: str, value: Any, *, low: float | None = None, high: float | None = None,
         low_open: bool = False, high_open: bool = False, what: str = "a finite number",
         wrong_type: type[Exception] = ValueError) -> float:
    """``value`` as a finite Python ``float``, optionally checked to lie in an interval.

    Args:
        name: the argument's name, for the message.
        value: a real scalar (``int``, ``float``, NumPy integer / floating, or a 0-d real NumPy
            or JAX array);
            ``bool``, text, complex, NaN and Inf are refused.
        low, high: the interval's ends (``None``: unbounded); ``low_open`` / ``high_open`` make
            that end exclusive.
        what: how the expectation is named in the message.
        wrong_type: the exception raised when ``value`` is not a number at all (``None``, a list,
            an object); ``ValueError`` by default.

    Raises:
        ValueError: text, ``bool``, complex, NaN / Inf, not a number, or out of the interval:
            ``"lr must be a finite number > 0; got 0.0"``.
    """
    interval = _interval(low, high, low_open, high_open)
    message = f"{name} must be {what}{' ' + interval if interval else ''}; got {_shown(value)}"
    kind = getattr(getattr(value, "dtype", None), "kind", None)
    if getattr(value, "shape", None) == () and kind is not None and kind in "iuf" and not isinstance(value, np.generic):
        value = value.item()  # a 0-d NumPy or JAX array
    if isinstance(value, str | bytes | bool | np.bool_ | complex | np.complexfloating):
        raise ValueError(message)
    if not is_real(value):
        raise wrong_type(message)
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(message)
    if low is not None and (value <= low if low_open else value < low):
        raise ValueError(message)
    if high is not None and (value >= high if high_open else value > high):
        raise ValueError(message)
    return value


def positive(name: str, value: Any) -> float:
    """``value`` as a finite ``float > 0`` (see :func:`real`): ``"sigma must be a finite number > 0; got 0"``."""
    return real(name, value, low=0.0, low_open=True)


def non_negative(name: str, value: Any) -> float:
    """``value`` as a finite ``float >= 0`` (see :func:`real`): ``"noise_std must be a finite number >= 0; got -1"``."""
    return real(name, value, low=0.0)


def probability(name: str, value: Any) -> float:
    """``value`` as a ``float`` in ``[0, 1]`` (see :func:`real`): ``"p must be a probability in [0, 1]; got 2"``."""
    return real(name, value, low=0.0, high=1.0, what="a probability")


def is_flag(value: Any) -> bool:
    """Whether ``value`` is a truth value: ``bool`` or ``np.bool_`` (not ``1``, not a truthy string)."""
    return isinstance(value, bool | np.bool_)


def flag(name: str, value: Any) -> bool:
    """``value`` as a Python ``bool``, checked to be a truth value (see :func:`is_flag`).

    Raises:
        ValueError: ``"terminate_at_goal must be True or False; got 'no'"``.
    """
    if not is_flag(value):
        raise ValueError(f"{name} must be True or False; got {_shown(value)}")
    return bool(value)


#: The kinds of scalar a dataclass field annotation names, and the test a value must pass.
_KINDS = {"int": (is_int, "an integer (not a bool)"), "float": (is_real, "a real number (not a bool)"),
          "bool": (is_flag, "True or False")}


def _field_kind(annotation: str) -> tuple[str, bool, bool] | None:
    """``(kind, optional, sequence)`` of a field annotation such as ``"int | None"`` or
    ``"Sequence[int]"`` / ``"tuple[float, ...]"``; None for any other annotation."""
    parts = [p.strip() for p in annotation.split("|")]
    optional = "None" in parts
    parts = [p for p in parts if p != "None"]
    if len(parts) != 1:
        return None
    inner = parts[0]
    for prefix in ("Sequence[", "tuple["):
        if inner.startswith(prefix) and inner.endswith("]"):
            items = {p.strip() for p in inner[len(prefix):-1].split(",")} - {"..."}
            return (items.pop(), optional, True) if len(items) == 1 and items <= set(_KINDS) else None
    return (inner, optional, False) if inner in _KINDS else None


def fields(config: Any) -> None:
    """Refuse a field of the dataclass ``config`` whose value is not the kind its annotation names.

    Fields annotated ``int``, ``float`` or ``bool`` (with ``| None``: None too), or a sequence of
    one of them (``Sequence[int]``, ``tuple[float, ...]``; a lone value is a sequence of one), are
    checked with :func:`is_int`, :func:`is_real` and :func:`is_flag`: NumPy scalars are valid,
    ``True`` is neither an integer nor a number, and ``1`` or ``'no'`` is not a flag. Other
    annotations are left to the config's own checks, and so are ranges and NaN.

    Raises:
        ValueError: ``"ACFConfig.lambda_align must be a real number (not a bool); got True"``.
    """
    for field in dataclasses.fields(config):
        kind = _field_kind(field.type) if isinstance(field.type, str) else None
        value = getattr(config, field.name)
        if kind is None or (kind[1] and value is None):
            continue
        test, want = _KINDS[kind[0]]
        items = tuple(value) if kind[2] and isinstance(value, Iterable) and not isinstance(value, str) else (value,)
        if not all(test(item) for item in items):
            raise ValueError(f"{type(config).__name__}.{field.name} must be {want}"
                             f"{', or a sequence of them' if kind[2] else ''}; got {value!r}")


def one_of(name: str, value: Any, choices: Collection[Any]) -> Any:
    """``value`` unchanged, checked to be one of ``choices`` (``value in choices``).

    Raises:
        ValueError: ``"loop must be one of ('scan', 'python'); got 'while'"``.
    """
    shown = tuple(choices) if not isinstance(choices, tuple) else choices
    try:
        ok = bool(value in choices)
    except (TypeError, ValueError):  # an array compared with a choice
        ok = False
    if not ok:
        raise ValueError(f"{name} must be one of {shown}; got {value!r}")
    return value


# -- arrays ------------------------------------------------------------------------------------


def as_float(name: str, x: Any) -> np.ndarray:
    """``x`` as a real ``float64`` array (text, complex, object and non-numeric arrays refused; NaN/Inf kept).

    Raises:
        ValueError: ``"z must be a numeric array; got str 'abc'"`` or ``"z must be a numeric
            array; got dtype object"``.
    """
    if isinstance(x, str | bytes):
        raise ValueError(f"{name} must be a numeric array; got {type(x).__name__} {x[:20]!r}")
    try:
        a = np.asarray(x)
    except (TypeError, ValueError) as err:  # a ragged sequence
        raise ValueError(
            f"{name} must be a numeric array; got {type(x).__name__} that cannot be converted"
        ) from err
    if a.dtype.kind == "c":
        raise ValueError(f"{name} must be a real-valued numeric array; got complex dtype {a.dtype}")
    if a.dtype.kind in "OUSMm":  # objects, text, dates: never cast to numbers
        raise ValueError(f"{name} must be a numeric array; got dtype {a.dtype}")
    try:
        return a.astype(np.float64, copy=False)
    except (TypeError, ValueError) as err:  # a structured dtype
        raise ValueError(f"{name} must be a numeric array; got dtype {a.dtype}") from err


def check_finite(name: str, a: np.ndarray) -> None:
    """Refuse NaN/Inf in the numeric array ``a``, naming how many and where the first is.

    Raises:
        ValueError: ``"z must be finite; found 3 NaN/Inf value(s), first at index (12, 0)"``.
    """
    bad = ~np.isfinite(a)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} must be finite; found {int(bad.sum())} NaN/Inf value(s), first at index {first}"
        )


def finite(name: str, x: Any, *, dtype=np.float64) -> np.ndarray:
    """``x`` as a finite, real ``dtype`` array (text, complex, object and NaN/Inf refused).

    Raises:
        ValueError: from :func:`as_float` or :func:`check_finite`.
    """
    a = as_float(name, x)
    check_finite(name, a)
    return a.astype(dtype, copy=False)


def as_index(name: str, x: Any, high: int | None = None) -> np.ndarray:
    """``x`` as an ``int64`` array of indices in ``[0, high)`` (any ``>= 0`` when ``high`` is None).

    Integer dtypes only: a float, bool, complex, text or object array is refused, not cast.

    Raises:
        ValueError: ``"a must be an array of integer indices; got dtype float64"`` or
            ``"a must lie in [0, 4); got values in [0, 7]"``.
    """
    try:
        a = None if isinstance(x, str | bytes) else np.asarray(x)
    except (TypeError, ValueError):
        a = None
    if a is None or a.dtype.kind not in "iu":
        got = f"dtype {a.dtype}" if a is not None else f"{type(x).__name__} {str(x)[:20]!r}"
        raise ValueError(f"{name} must be an array of integer indices; got {got}")
    if a.size and (a.min() < 0 or (high is not None and a.max() >= high)):
        allowed = f"[0, {high})" if high is not None else "[0, inf)"
        raise ValueError(f"{name} must lie in {allowed}; got values in [{a.min()}, {a.max()}]")
    return a.astype(np.int64)


def vector(name: str, x: Any, *, min_len: int = 1) -> np.ndarray:
    """``x`` as a finite 1-D ``float64`` array of at least ``min_len`` values.

    Raises:
        ValueError: ``"baseline must be a 1-D array; got shape (2, 2)"``.
    """
    a = as_float(name, x)
    if a.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array; got shape {a.shape}")
    if a.size < min_len:
        raise ValueError(f"{name} must hold at least {min_len} value(s); got {a.size}")
    check_finite(name, a)
    return a


def matrix(name: str, m: Any, *, nonneg: bool = False) -> np.ndarray:
    """``m`` as a finite, non-empty 2-D ``float64`` matrix ``[K_z, K_s]`` (``>= 0`` if ``nonneg``).

    Raises:
        ValueError: ``"R must be a 2-D matrix [K_z, K_s]; got shape (3,)"``.
    """
    a = as_float(name, m)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix [K_z, K_s]; got shape {a.shape}")
    if 0 in a.shape:
        raise ValueError(f"{name} must be non-empty (K >= 1 rows and columns); got shape {a.shape}")
    check_finite(name, a)
    if nonneg and (a < 0).any():
        raise ValueError(
            f"{name} must be non-negative (an importance / R² matrix); found minimum {a.min():.4g} "
            "(use r2_matrix(..., clip=True) or clip the matrix at 0)"
        )
    return a


def samples(name: str, x: Any, *, allow_blocks: bool) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """``x`` as a finite ``[N, C]`` ``float64`` array (``N, C >= 1``), plus the blocks a rank-3 input implies.

    With ``allow_blocks``, a ``[N, K, d_block]`` input is flattened to ``[N, K * d_block]`` and
    its ``K`` column blocks are returned; otherwise (or for a rank-2 input) the blocks are None.

    Raises:
        ValueError: ``"z must have shape [N, K]; got shape (5,) (rank 1)"``, an empty axis, NaN/Inf.
    """
    a = as_float(name, x)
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
    check_finite(name, a)
    return a, implied


def at_most_one(name: str, a: np.ndarray, *, atol: float = 1e-9) -> None:
    """Refuse entries above 1 (beyond ``atol`` of rounding) in the numeric array ``a`` of R² values
    (``R² = 1 - SSE / SST <= 1``; negative values are valid R², so there is no lower bound).

    Raises:
        ValueError: ``"R holds R² values, which are at most 1; found 2 above 1 (largest 1.7), first
            at index (0, 1)"``.
    """
    above = a > 1.0 + atol
    if above.any():
        first = tuple(int(i) for i in np.argwhere(above)[0])
        raise ValueError(f"{name} holds R² values, which are at most 1; found {int(above.sum())} above 1 "
                         f"(largest {a.max():.6g}), first at index {first}")


def same_n(**arrays: np.ndarray) -> int:
    """The common leading size ``N`` of the named arrays, checked to be equal.

    Raises:
        ValueError: ``"all inputs must have the same number of samples N; got s has N=10, z has N=9"``.
    """
    sizes = {k: v.shape[0] for k, v in arrays.items()}
    if len(set(sizes.values())) != 1:
        got = ", ".join(f"{k} has N={n}" for k, n in sizes.items())
        raise ValueError(f"all inputs must have the same number of samples N; got {got}")
    return next(iter(sizes.values()))


def nonconstant(name: str, a: np.ndarray) -> None:
    """Refuse a ``[N, C]`` array ``a`` with a constant column (an R² target must vary).

    Raises:
        ValueError: ``"every column of s must vary (...); columns [1] are constant"``.
    """
    const = np.flatnonzero(np.ptp(a, axis=0) == 0)  # exact: a std can underflow to 0 (~1e-170)
    if const.size:
        raise ValueError(
            f"every column of {name} must vary (R² of a constant target is undefined); columns "
            f"{const.tolist()} are constant"
        )


# -- discrete actions --------------------------------------------------------------------------


def action(value: Any, n_actions: int) -> int:
    """One discrete action as a Python ``int`` in ``[0, n_actions)`` (``a0 = 0`` is the no-op).

    A 0-d integer array is accepted; ``bool`` and floats are refused.

    Raises:
        ValueError: ``"action must be an integer in [0, 5); got 1.0 of type float"`` or
            ``"action 7 is out of range: this environment has 5 actions, 0..4 (0 is the no-op a0)"``.
    """
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value.item()
    if not is_int(value):
        raise ValueError(f"action must be an integer in [0, {n_actions}); got {value!r} "
                         f"of type {type(value).__name__}")
    if not 0 <= int(value) < n_actions:
        raise ValueError(f"action {int(value)} is out of range: this environment has {n_actions} "
                         f"actions, 0..{n_actions - 1} (0 is the no-op a0)")
    return int(value)


def actions(values: Any, n_actions: int, *, name: str = "actions") -> np.ndarray:
    """A batch of discrete actions as ``int64 [n]``, each in ``[0, n_actions)``.

    Raises:
        ValueError: ``"actions must be an integer array [n]; got dtype float64 shape (3,)"`` or
            ``"actions must lie in [0, 5); got values in [0, 9]"``.
    """
    a = np.asarray(values)
    if a.ndim != 1 or a.dtype.kind not in "iu":
        raise ValueError(f"{name} must be an integer array [n]; got dtype {a.dtype} shape {a.shape}")
    if a.size and (a.min() < 0 or a.max() >= n_actions):
        raise ValueError(f"{name} must lie in [0, {n_actions}); got values in [{a.min()}, {a.max()}]")
    return a.astype(np.int64)


# -- memory ------------------------------------------------------------------------------------

#: The default largest allocation one argument may ask for: 16 GiB, two thirds of a 24 GB laptop's
#: memory (the rest is the system's, the interpreter's and the copies a caller makes next).
MAX_BYTES = 16 * 2**30
#: The environment variable that replaces :data:`MAX_BYTES` (a number of bytes, e.g. ``64e9``).
MAX_BYTES_ENV = "ACTLIB_MAX_BYTES"


def _size(n_bytes: float) -> str:
    """``n_bytes`` in binary units: ``"2.4 GiB"`` (an astronomically large count as a power of 2)."""
    if n_bytes >= 2**1000:
        return f"2**{int(n_bytes).bit_length() - 1} B"
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")
    step = min(int(math.log(max(n_bytes, 1), 1024)), len(units) - 1)
    return f"{int(n_bytes)} B" if step == 0 else f"{n_bytes / 1024**step:.4g} {units[step]}"


def max_bytes() -> int:
    """The allocation limit of :func:`allocation`: ``$ACTLIB_MAX_BYTES`` if set and non-empty (read on
    every call), else :data:`MAX_BYTES`.

    Raises:
        ValueError: the variable is not a positive number of bytes.
    """
    raw = os.environ.get(MAX_BYTES_ENV, "").strip()
    if not raw:
        return MAX_BYTES
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"${MAX_BYTES_ENV} must be a positive number of bytes; got {raw!r}")
    return int(value)


def allocation(name: str, n_bytes: float, *, what: str, limit: float | None = None) -> None:
    """Refuse an argument whose allocation, estimated *before* making it, exceeds ``limit``.

    Args:
        name: the argument that sets the size (with its value, where that helps: ``"size=200"``).
        n_bytes: the estimated peak bytes (an ``int`` or ``float``; Python ints do not overflow).
        what: what would be allocated, for the message (``"Grid2D's table of cell images"``).
        limit: the largest allowed ``n_bytes`` (default :func:`max_bytes`).

    Raises:
        ValueError: ``"size=200 asks for about 1.9 TiB (Grid2D's table of cell images), more than
            the limit of 16 GiB ($ACTLIB_MAX_BYTES to change it)"``.
    """
    limit = max_bytes() if limit is None else limit
    if n_bytes > limit:
        raise ValueError(f"{name} asks for about {_size(n_bytes)} ({what}), more than the limit of "
                         f"{_size(limit)} (${MAX_BYTES_ENV} to change it)")
