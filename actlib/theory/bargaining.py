"""Nash bargaining versus weighted sums (thesis §4.5.1, Eq. 4.18, and the log objective Eq. 4.31).

Utilities are *maximised* here (as in Eq. 4.18); Nash-ACF's players have utility
``d - ell`` with ``ell`` a Hoyer count (Eq. 4.31), so their disagreement point is 0.

The demo (:func:`demo_front`) is the non-convex feasible set bounded by
``sqrt(s_1) + sqrt(s_2) = 1`` (``p = 1/2`` superellipse, ``s in [0, 1]^2``, ``d = 0``). Its front
bows towards the disagreement point, so every linear objective ``w . s`` with ``w >= 0`` is
maximised at a corner, ``(1, 0)`` or ``(0, 1)``: one player gets exactly its disagreement value.
The Nash product ``s_1 s_2`` vanishes at both corners and is maximised at the symmetric point
``(1/4, 1/4)``; on the log scale (Eq. 4.31) the corners are at ``-inf``. (On a *linear* front
``s_2 = 1 - s_1`` weighted sums with ``w_1 != w_2`` also pick a corner; the NBS is ``(1/2, 1/2)``.)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from actlib import checks
from actlib.theory.rotation import _as_float_array

__all__ = [
    "BargainingSolution",
    "demo_front",
    "log_nash_objective",
    "nash_bargaining_solution",
    "weighted_sum_solution",
]


class BargainingSolution(NamedTuple):
    """A selected feasible point.

    Attributes:
        index: row of the chosen point in the (sampled) feasible set.
        point: ``[m]`` its utilities.
        value: the objective there (Nash product ``prod(s - d)`` or weighted sum ``w . s``).
        points: ``[n, m]`` the feasible points searched (the samples of a parametric front).
    """

    index: int
    point: np.ndarray
    value: float
    points: np.ndarray


def _feasible_points(points, n_grid: int) -> np.ndarray:
    if callable(points):
        checks.positive_int("n_grid", n_grid, minimum=2)
        t = np.linspace(0.0, 1.0, int(n_grid))
        points = np.asarray(points(t), dtype=np.float64)
        name = "front(t)"
    else:
        name = "points"
    S = _as_float_array(points, name, ndim=2)
    if S.shape[0] == 0 or S.shape[1] == 0:
        raise ValueError(f"{name} must be a non-empty [n, m] array, got shape {S.shape}")
    return S


def nash_bargaining_solution(
    points: np.ndarray | Callable[[np.ndarray], np.ndarray], d=None, *, n_grid: int = 10_001
) -> BargainingSolution:
    """The Nash bargaining solution, Eq. 4.18: ``argmax_{s in S, s >= d} prod_i (s_i - d_i)``.

    Args:
        points: the feasible set as ``[n, m]`` utility vectors (one row per feasible point), or a
            parametric front ``front(t: [n_grid]) -> [n_grid, m]`` evaluated on
            ``t = linspace(0, 1, n_grid)``.
        d: ``[m]`` disagreement point (default 0).
        n_grid: samples of a parametric front.

    Returns:
        :class:`BargainingSolution` (first maximiser among ties). Only points with ``s > d`` in
        every coordinate can win (the product is 0 elsewhere).

    Raises:
        ValueError: bad shapes / NaN, or no feasible point strictly above ``d``.
    """
    S = _feasible_points(points, n_grid)
    d = np.zeros(S.shape[1]) if d is None else _as_float_array(d, "d", ndim=1)
    if d.shape != (S.shape[1],):
        raise ValueError(f"d must have shape ({S.shape[1]},) like the utilities, got {d.shape}")
    gain = S - d[None]
    ok = np.all(gain > 0, axis=1)
    if not ok.any():
        raise ValueError(f"no feasible point is strictly above the disagreement point d = {d}")
    # log-sum for the argmax (no overflow/underflow for many players), product for the value
    score = np.where(ok, np.sum(np.log(np.where(ok[:, None], gain, 1.0)), axis=1), -np.inf)
    i = int(np.argmax(score))
    return BargainingSolution(index=i, point=S[i], value=float(np.prod(gain[i])), points=S)


def weighted_sum_solution(
    points: np.ndarray | Callable[[np.ndarray], np.ndarray], w, *, n_grid: int = 10_001
) -> BargainingSolution:
    """Linear scalarisation: ``argmax_{s in S} w . s`` (the "weighted sum" rows of Table 4.1).

    Args:
        points: ``[n, m]`` feasible utilities or a parametric front (as in
            :func:`nash_bargaining_solution`).
        w: ``[m]`` non-negative weights, not all zero.
        n_grid: samples of a parametric front.

    Returns:
        :class:`BargainingSolution` (first maximiser among ties).
    """
    S = _feasible_points(points, n_grid)
    w = _as_float_array(w, "w", ndim=1)
    if w.shape != (S.shape[1],):
        raise ValueError(f"w must have shape ({S.shape[1]},) like the utilities, got {w.shape}")
    if np.any(w < 0) or not np.any(w > 0):
        raise ValueError(f"w must be non-negative and not all zero, got {w}")
    values = S @ w
    i = int(np.argmax(values))
    return BargainingSolution(index=i, point=S[i], value=float(values[i]), points=S)


def log_nash_objective(utilities, d, eps: float = 1e-6):
    """Log Nash product ``sum_i log(s_i - d_i)`` (Eqs. 4.18 and 4.31), safe near ``d``.

    For a gain ``x = s_i - d_i >= eps`` the term is ``log x``. Below ``eps`` (at or beyond the
    disagreement point, where ``log`` is ``-inf``/NaN) it continues as the second-order Taylor
    expansion of ``log`` at ``eps``: ``log eps + (x - eps)/eps - (x - eps)^2 / (2 eps^2)``. That
    barrier is finite (``log eps - 3/2`` at ``x = 0``), concave, C^1 at ``eps``, decreasing
    quadratically beyond ``d``, and its gradient ``(2 eps - x) / eps^2`` stays finite and positive,
    pushing every player back above its disagreement value. ``jax.grad`` is NaN-free everywhere
    (the ``log`` branch only ever sees ``x >= eps``).

    Args:
        utilities: ``[..., m]`` utilities ``s`` (JAX or NumPy).
        d: ``[m]`` disagreement point (broadcast against ``utilities``).
        eps: positive threshold where the barrier takes over.

    Returns:
        JAX array ``[...]``, the sum over the last axis.
    """
    checks.positive("eps", eps)
    s = jnp.asarray(utilities)
    d = jnp.asarray(d, dtype=s.dtype if jnp.issubdtype(s.dtype, jnp.floating) else None)
    if s.ndim == 0 or d.ndim > 1 or (d.ndim == 1 and d.shape[0] != s.shape[-1]):
        raise ValueError(
            f"utilities must be [..., m] and d [m] (or a scalar), got {s.shape} and {d.shape}"
        )
    x = s - d
    safe = jnp.maximum(x, eps)
    dx = x - eps
    barrier = jnp.log(eps) + dx / eps - 0.5 * jnp.square(dx / eps)
    return jnp.sum(jnp.where(x >= eps, jnp.log(safe), barrier), axis=-1)


def demo_front(n: int = 201, p: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Sampled front ``s_1^p + s_2^p = 1`` of the demo feasible set, and its ``d = (0, 0)``.

    ``p < 1`` (default 1/2) gives the non-convex set of the module docstring, where every weighted
    sum picks a corner and the NBS is the symmetric point ``s_1 = s_2 = 2^{-1/p}`` (``1/4`` for
    ``p = 1/2``); ``p = 1`` is the linear front ``s_2 = 1 - s_1``.

    Args:
        n: number of samples, ``s_1 = linspace(0, 1, n)`` (odd ``n`` with ``(n - 1)`` divisible by
            4 puts ``s_1 = 1/4`` on the grid).
        p: exponent, ``> 0``.

    Returns:
        ``(points [n, 2], d [2])``.
    """
    checks.positive_int("n", n, minimum=2)
    checks.positive("p", p)
    s1 = np.linspace(0.0, 1.0, int(n))
    s2 = np.clip(1.0 - s1**p, 0.0, None) ** (1.0 / p)
    return np.stack([s1, s2], axis=1), np.zeros(2)
