"""The rotation toy example of thesis §4.1.1 (Eqs. 4.1-4.3) and a generic Pareto filter.

Two factors with DBN ``G_s = [[1, 0], [1, 1]]`` (``s_t^1 -> s_{t+1}^2``) and action graph
``G_a = [1, 0]^T``. The ground-truth cross-Hessian ``H_ij = d^2 log T / ds'_i ds_j`` is lower
triangular with ``H_21 != 0``; the score difference of the action is ``Delta = (delta, 0)``.
A rotated encoder ``z = R_theta s`` has Jacobian ``R_theta`` at both time steps, so by Eq. 4.4 the
cross-Hessian becomes ``R H R^T`` and the score difference ``R Delta``.

What holds numerically, and what does not (checked in ``tests/test_theory.py``):

* The chapter says that "for the right angle theta the encoder diagonalises H". For a one-sided
  rotation this is **false** whenever ``H_21 != 0``: ``R H R^T`` is a similarity, and the
  antisymmetric part ``(H - H^T)/2`` of a 2x2 matrix is invariant under rotations, so
  ``H~_21 - H~_12 = H_21`` for every theta and at least one off-diagonal entry is always non-zero.
  Only the two-sided transform of Eq. 4.4 with *different* matrices (the SVD pair of
  Prop. 4.2.4, :func:`actlib.theory.pitfalls.svd_pitfall`) diagonalises ``H``.
* The statement "the Pareto set over theta is exactly {-pi/2, 0, pi/2, pi}" depends on the
  temporal objective:

  - ``"hoyer"`` (default): ``M_hoyer`` (Eq. 4.20) of the off-diagonal pair ``(H~_12, H~_21)``,
    the effective number of non-zero off-diagonal entries, in ``[1, 2]`` here. Its minimum 1 is
    reached at the four special angles and at the (real Schur) angles where one off-diagonal
    entry vanishes; the latter have a dense action, so the Pareto set is exactly the four
    angles. **Holds.**
  - ``"l0"``: number of off-diagonal entries above ``tol * max|H|``. Same argument. **Holds.**
  - ``"l1"``: ``|H~_12| + |H~_21| = max(|H_21|, 2 |S~_12|)`` with ``S`` the symmetric part, so it
    is never below its value ``|H_21|`` at theta = 0 (a plateau of ties around 0).
    **Holds.**
  - ``"squared"``: ``H~_12^2 + H~_21^2 = 2 S~_12^2 + H_21^2 / 2`` (Eq. 4.6 with ``A = B = R``).
    It is minimal where the *symmetric part* of ``H`` is diagonal, where its value is half that
    at theta = 0. Every angle between 0 and that one trades action sparsity for temporal
    sparsity, so the Pareto set is four whole arcs. **Does not hold.**
  - ``"nash"``: ``sum_i M_hoyer(H~_i,.) + sum_i M_hoyer(H~^T_i,.)``, the row and column players of
    Eqs. 4.29-4.30 with the diagonal included. Holds for the default ``H`` but not in general,
    e.g. ``H = [[0.5, 0], [2, 2]]`` gives extra Pareto arcs.

* The action objective is ``M_hoyer(R Delta) = 1 + |sin 2 theta|`` (``"hoyer"``, default) or the
  count of entries above ``tol * |delta|`` (``"l0"``). Both are minimal exactly at the four angles.

Default values: ``DEFAULT_H = [[1.0, 0.0], [0.8, 0.6]]`` (``s^1`` drives ``s^2``, distinct
self-couplings, so no symmetry hides the effect) and ``delta = 1``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from actlib import checks

__all__ = [
    "DEFAULT_H",
    "TEMPORAL_OBJECTIVES",
    "RotationObjectives",
    "pareto_mask",
    "rotated_cross_hessian",
    "rotated_score_difference",
    "rotation",
    "rotation_grid",
    "rotation_pareto_angles",
    "rotation_sparsity",
]

DEFAULT_H = np.array([[1.0, 0.0], [0.8, 0.6]])
"""Ground-truth cross-Hessian of the toy: lower triangular, ``H_21 = 0.8 != 0``, ``H_12 = 0``."""

TEMPORAL_OBJECTIVES = ("hoyer", "l0", "l1", "squared", "nash")
_ACTION_OBJECTIVES = ("hoyer", "l0")


# ----------------------------------------------------------------------------- private helpers
def _as_float_array(x, name: str, *, ndim: int | None = None, square: bool = False) -> np.ndarray:
    """``x`` as a finite float64 array; ValueError naming ``name`` otherwise."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {type(x).__name__}") from exc
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {a.shape}")
    if square and (a.ndim != 2 or a.shape[0] != a.shape[1]):
        raise ValueError(f"{name} must be a square [K, K] matrix, got shape {a.shape}")
    if a.size and not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite (no NaN/inf), got {a!r}")
    return a


def _hoyer_np(v, axis: int = -1, eps: float = 1e-12) -> np.ndarray:
    """Float64 NumPy twin of :func:`actlib.theory.hoyer.hoyer_measure` (same formula, same eps).

    The library version runs in JAX's default float32; the toys compare values that tie exactly
    in exact arithmetic (the four special angles, SVD residuals of 1e-16), so they use float64.
    ``tests/test_theory.py`` checks that both versions agree.
    """
    v = np.asarray(v, dtype=np.float64)
    return np.square(np.abs(v).sum(axis=axis)) / (np.square(v).sum(axis=axis) + eps)


# ----------------------------------------------------------------------------- Pareto filter
def pareto_mask(objectives, *, atol: float = 0.0) -> np.ndarray:
    """Non-dominated rows of a minimisation problem.

    Row ``q`` dominates row ``p`` when ``q <= p + atol`` in every objective and ``q < p - atol`` in
    at least one. With ``atol > 0`` differences within ``atol`` count as ties (useful when exact
    ties are broken by rounding, e.g. ``cos(pi/2) = 6e-17``). Duplicate rows share one status, so
    the O(u^2 m) comparison runs over the ``u`` distinct rows only.

    Args:
        objectives: ``[n, m]`` finite array, one row per candidate, lower is better.
        atol: non-negative tie tolerance.

    Returns:
        ``bool [n]``, True for the Pareto-optimal (non-dominated) rows.
    """
    F = _as_float_array(objectives, "objectives", ndim=2)
    checks.non_negative("atol", atol)
    if F.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    U, inverse = np.unique(F, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    keep = np.ones(U.shape[0], dtype=bool)
    chunk = max(1, 2_000_000 // max(1, U.shape[0] * U.shape[1]))
    for start in range(0, U.shape[0], chunk):
        P = U[start : start + chunk, None, :]  # candidates p  [c, 1, m]
        no_worse = np.all(U[None, :, :] <= P + atol, axis=-1)  # [c, u]
        better = np.any(U[None, :, :] < P - atol, axis=-1)
        keep[start : start + chunk] = ~np.any(no_worse & better, axis=1)
    return keep[inverse]


# ----------------------------------------------------------------------------- the toy
def rotation(theta) -> np.ndarray:
    """Rotation matrix ``R_theta = [[cos, -sin], [sin, cos]]`` of the encoder ``z = R_theta s``.

    Args:
        theta: angle(s) in radians, scalar or any shape ``[...]``.

    Returns:
        float64 ``[..., 2, 2]``.
    """
    t = _as_float_array(theta, "theta")
    c, s = np.cos(t), np.sin(t)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def rotated_cross_hessian(H, theta) -> np.ndarray:
    """``H~ = R_theta H R_theta^T``: Eq. 4.4 for the linear encoder ``z = R_theta s``.

    (``J^{-T} H J^{-1}`` with ``J = R_theta`` orthogonal.)

    Args:
        H: ``[2, 2]`` cross-Hessian in the ground-truth basis.
        theta: angle(s), scalar or ``[...]``.

    Returns:
        float64 ``[..., 2, 2]``.
    """
    H = _as_float_array(H, "H", square=True)
    if H.shape != (2, 2):
        raise ValueError(f"H must be [2, 2] for the rotation toy, got shape {H.shape}")
    R = rotation(theta)
    return R @ H @ np.swapaxes(R, -1, -2)


def rotated_score_difference(delta, theta) -> np.ndarray:
    """``Delta~ = R_theta Delta`` (score differences transform with ``J^{-T} = R_theta``, §4.1.1).

    Args:
        delta: scalar ``delta`` (then ``Delta = (delta, 0)``, the toy's action on ``s^1`` only) or
            a length-2 vector ``Delta``.
        theta: angle(s), scalar or ``[...]``.

    Returns:
        float64 ``[..., 2]``; for scalar ``delta`` it is ``(delta cos theta, delta sin theta)``.
    """
    d = _as_float_array(delta, "delta")
    if d.ndim == 0:
        d = np.array([float(d), 0.0])
    if d.shape != (2,):
        raise ValueError(f"delta must be a scalar or a length-2 vector, got shape {d.shape}")
    return rotation(theta) @ d


class RotationObjectives(NamedTuple):
    """Both objectives of the toy per angle (lower is sparser); each has ``theta``'s shape."""

    temporal: np.ndarray
    action: np.ndarray


def rotation_sparsity(
    theta,
    H=DEFAULT_H,
    delta=1.0,
    *,
    temporal: str = "hoyer",
    action: str = "hoyer",
    tol: float = 1e-9,
) -> RotationObjectives:
    """Temporal and action density of the rotated toy (§4.1.1), vectorised over ``theta``.

    See the module docstring for which temporal objective makes the chapter's Pareto statement
    true: ``"hoyer"``, ``"l0"`` and ``"l1"`` do, ``"squared"`` (Eq. 4.6) does not, ``"nash"``
    (Eqs. 4.29-4.30, diagonal included) does only for some ``H``.

    Args:
        theta: angle(s) in radians, scalar or ``[...]``.
        H: ``[2, 2]`` ground-truth cross-Hessian (default :data:`DEFAULT_H`).
        delta: the action's score difference, scalar ``delta`` (``Delta = (delta, 0)``) or ``[2]``.
        temporal: one of ``"hoyer"`` (Eq. 4.20 on ``(H~_12, H~_21)``), ``"l0"`` (count above
            ``tol * max|H|``), ``"l1"``, ``"squared"`` (Eq. 4.6), ``"nash"`` (Eqs. 4.29 + 4.30).
        action: ``"hoyer"`` (``M_hoyer(R Delta)``, Eq. 4.20) or ``"l0"`` (count above
            ``tol * max|Delta|``).
        tol: relative zero threshold of the ``"l0"`` counts.

    Returns:
        :class:`RotationObjectives` ``(temporal, action)``, float64 arrays of ``theta``'s shape.
    """
    checks.one_of("temporal", temporal, TEMPORAL_OBJECTIVES)
    checks.one_of("action", action, _ACTION_OBJECTIVES)
    checks.non_negative("tol", tol)
    Ht = rotated_cross_hessian(H, theta)
    H = np.asarray(H, dtype=np.float64)
    off = np.stack([Ht[..., 0, 1], Ht[..., 1, 0]], axis=-1)
    if temporal == "hoyer":
        t_obj = _hoyer_np(off)
    elif temporal == "l0":
        t_obj = (np.abs(off) > tol * np.abs(H).max()).sum(axis=-1).astype(np.float64)
    elif temporal == "l1":
        t_obj = np.abs(off).sum(axis=-1)
    elif temporal == "squared":
        t_obj = np.square(off).sum(axis=-1)
    else:  # "nash": row players (Eq. 4.29) + column players (Eq. 4.30), diagonal included
        t_obj = _hoyer_np(Ht).sum(axis=-1) + _hoyer_np(np.swapaxes(Ht, -1, -2)).sum(axis=-1)
    dz = rotated_score_difference(delta, theta)
    if action == "hoyer":
        a_obj = _hoyer_np(dz)
    else:
        scale = np.abs(np.asarray(delta, dtype=np.float64)).max()
        a_obj = (np.abs(dz) > tol * scale).sum(axis=-1).astype(np.float64)
    return RotationObjectives(temporal=t_obj, action=a_obj)


def rotation_grid(n_grid: int = 720) -> np.ndarray:
    """Angles ``theta_k = pi (2k - n) / n``, ``k = 1..n``: a uniform grid of ``(-pi, pi]``.

    For ``n`` a multiple of 4 it contains ``-pi/2, 0, pi/2, pi`` exactly (in floating point).

    Args:
        n_grid: number of angles, a positive multiple of 4.

    Returns:
        float64 ``[n_grid]``, increasing, last entry ``pi``.
    """
    if checks.positive_int("n_grid", n_grid, minimum=4) % 4:
        raise ValueError(f"n_grid must be a positive multiple of 4; got {n_grid!r}")
    k = np.arange(1, n_grid + 1)
    return np.pi * ((2 * k - n_grid) / n_grid)


def rotation_pareto_angles(
    n_grid: int = 720,
    H=DEFAULT_H,
    delta=1.0,
    *,
    temporal: str = "hoyer",
    action: str = "hoyer",
    atol: float = 1e-9,
) -> np.ndarray:
    """Pareto-optimal angles of the two-objective toy (temporal, action) on :func:`rotation_grid`.

    With the default objectives (and ``"l0"``, ``"l1"``) the result is exactly
    ``[-pi/2, 0, pi/2, pi]`` — the claim of §4.1.1; with ``temporal="squared"`` it is four arcs.

    Args:
        n_grid: grid size, a multiple of 4 (so the four special angles are on the grid).
        H, delta, temporal, action: as in :func:`rotation_sparsity`.
        atol: tie tolerance of :func:`pareto_mask` (absorbs ``cos(pi/2) = 6e-17`` rounding).

    Returns:
        float64 ``[p]``, the Pareto angles in increasing order.
    """
    theta = rotation_grid(n_grid)
    obj = rotation_sparsity(theta, H, delta, temporal=temporal, action=action)
    mask = pareto_mask(np.stack([obj.temporal, obj.action], axis=-1), atol=atol)
    return theta[mask]
