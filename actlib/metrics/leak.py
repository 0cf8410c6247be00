"""A regressor-free leak check on transitions (docs/ARCHITECTURE.md "Metrics notes").

:func:`axis_leak` -- from transitions ``(z, z_next)``, ``[N, K_z]``, and ``(s, s_next)``,
``[N, K_s]``, the share ``L [K_z, K_s]`` of each latent's movement caused by each factor when that
factor moves alone, with no regressor that could read a discrete grid's structure.
"""

from __future__ import annotations

import warnings

import numpy as np

from actlib import checks

__all__ = ["axis_leak"]


def axis_leak(z, z_next, s, s_next, *, atol: float = 1e-8) -> np.ndarray:
    r"""Regressor-free leak check: how far each latent moves when one factor moves.

    Over the transitions in which exactly one ground-truth factor ``s_j`` changes (``|Δs| > atol``
    only in column ``j``), the mean movement of latent ``i`` per unit move of ``s_j``,
    :math:`M_{ij} = \mathrm{mean}\,|\Delta z_i| / |\Delta s_j|`, is normalised per latent:

    .. math:: L_{ij} = M_{ij} / \sum_{j'} M_{ij'} ,

    the share of latent ``i``'s movement caused by factor ``j`` (scale free).  For a latent space
    rotated by angle :math:`\phi` from a grid, :math:`L = |\cos\phi| / (|\cos\phi| + |\sin\phi|)`
    on the matched entries: a 0.05-rad rotation leaks 4.8%, no matter how a regressor would read
    the discrete grid (docs/ARCHITECTURE.md "Metrics notes").  A latent that never moves gets a zero row.
    A factor that never changes alone cannot be assessed: its column is NaN (with a
    ``RuntimeWarning``; replace it, e.g. ``np.nan_to_num``, before :func:`hungarian_align`).

    Args:
        z, z_next: latents before/after each transition, ``[N, K_z]``.
        s, s_next: ground-truth factors before/after, ``[N, K_s]``.
        atol: a factor counts as changed when ``|Δs_j| > atol``.

    Returns:
        ``float64`` array ``[K_z, K_s]``, rows summing to 1 (over assessable factors).

    Raises:
        ValueError: arrays that are not finite ``[N, K]`` samples of one ``N`` and matching shapes,
            or ``atol`` not a finite number >= 0.
    """
    z0, _ = checks.samples("z", z, allow_blocks=False)
    z1, _ = checks.samples("z_next", z_next, allow_blocks=False)
    s0, _ = checks.samples("s", s, allow_blocks=False)
    s1, _ = checks.samples("s_next", s_next, allow_blocks=False)
    checks.same_n(z=z0, z_next=z1, s=s0, s_next=s1)
    atol = checks.non_negative("atol", atol)
    if z0.shape != z1.shape or s0.shape != s1.shape:
        raise ValueError(
            f"z/z_next and s/s_next must have equal shapes; got {z0.shape}/{z1.shape} and "
            f"{s0.shape}/{s1.shape}"
        )
    dz, ds = np.abs(z1 - z0), np.abs(s1 - s0)
    moved = ds > atol
    single = moved.sum(1) == 1
    which = moved.argmax(1)
    m = np.full((z0.shape[1], s0.shape[1]), np.nan)
    for j in range(s0.shape[1]):
        rows = single & (which == j)
        if rows.any():
            m[:, j] = (dz[rows] / ds[rows, j][:, None]).mean(0)
    missing = np.flatnonzero(np.isnan(m[0]))
    if missing.size:
        warnings.warn(
            f"factor(s) {missing.tolist()} never change alone in these transitions; their "
            "axis_leak column is NaN",
            RuntimeWarning,
            stacklevel=2,
        )
    total = np.nansum(m, axis=1, keepdims=True)
    return np.divide(m, total, out=np.where(np.isnan(m), np.nan, 0.0), where=total > 0)
