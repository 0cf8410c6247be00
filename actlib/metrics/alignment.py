"""Alignment of latents to factors and the aggregate scores of an R² matrix (§3.3, §4.6.1).

* :func:`hungarian_align` -- the row permutation of ``R [K_z, K_s]`` that maximises the diagonal
  (§3.3 "Quantitative results", Kuhn 1955);
* :func:`factorization_scores` -- mean diagonal, the Chapter 3 off-diagonal score, the Chapter 4
  mean/max off-diagonal (Tables 3.2, 3.3, 4.2);
* :func:`off_ch3_lower_bound` -- the least Chapter 3 off-diagonal score a ``K x K`` matrix with a
  given largest off-diagonal entry can have, ``off_max / (2 K)``.
"""

from __future__ import annotations

import numpy as np

from actlib import checks

__all__ = ["hungarian_align", "factorization_scores", "off_ch3_lower_bound"]


def hungarian_align(R) -> tuple[np.ndarray, np.ndarray]:
    """Permute the rows (latents) of ``R`` to maximise the diagonal (§3.3, Kuhn 1955).

    Solved exactly with ``scipy.optimize.linear_sum_assignment(R, maximize=True)``.

    * ``K_z >= K_s``: ``K_s`` latents are matched, one per factor; row ``j < K_s`` of the result
      is the latent matched to factor ``j``, and the ``K_z - K_s`` unmatched latents follow in
      their original order.  Shape ``[K_z, K_s]``.
    * ``K_z < K_s``: every latent is matched, and a factor without a latent gets a row of zeros
      (it is captured by no latent), marked ``-1`` in ``perm``.  Shape ``[K_s, K_s]``.

    Args:
        R: ``[K_z, K_s]`` finite matrix (larger = better match).

    Returns:
        ``(R_aligned, perm)`` with ``R_aligned[k] = R[perm[k]]`` (zeros where ``perm[k] = -1``);
        ``perm`` is an ``int64`` array of length ``max(K_z, K_s)``.
    """
    from scipy.optimize import linear_sum_assignment

    r = checks.matrix("R", R)
    kz, ks = r.shape
    rows, cols = linear_sum_assignment(r, maximize=True)
    match = np.full(ks, -1, np.int64)
    match[cols] = rows
    unmatched = np.setdiff1d(np.arange(kz), rows)
    perm = np.concatenate([match, unmatched]).astype(np.int64)
    aligned = np.zeros((perm.size, ks))
    aligned[perm >= 0] = r[perm[perm >= 0]]
    return aligned, perm


def factorization_scores(R, *, align: bool = True) -> dict[str, float]:
    r"""Aggregate scores of an R² matrix (Tables 3.2, 3.3, 4.2).

    With ``K = K_s`` factors and ``R`` aligned (row ``i < K`` matched to factor ``i``):

    * ``diag`` -- mean diagonal :math:`\frac1K \sum_i R_{ii}` (§3.3; ideal 1);
    * ``off_ch3`` -- the Chapter 3 off-diagonal score
      :math:`\frac1K \sum_i (1 - R_{ii} / \sum_j R_{ij})`, the share of each matched latent's
      R² mass lying off its diagonal (ideal 0).  A matched latent whose row is all zero holds no
      off-diagonal information: its term is 0 (its failure shows in ``diag``);
    * ``off_mean`` -- mean of the off-diagonal entries (the :math:`\bar o` of §4.6.1);
    * ``off_max`` -- the largest off-diagonal entry (:math:`\bar o_{max}`, "Max" in Table 3.2).

    "Off-diagonal" means every entry except the matched ``R_ii`` (``i < K``): entries of
    unmatched extra latents (``K_z > K_s``) count as off-diagonal for ``off_mean``/``off_max``;
    ``off_ch3`` follows the thesis formula over the ``K`` matched latents.  With
    ``K_z < K_s`` missing latents are zero rows (see :func:`hungarian_align`).  With a single
    entry (1x1) ``off_mean = off_max = 0``.

    Args:
        R: non-negative ``[K_z, K_s]`` matrix (e.g. :func:`r2_matrix` or :func:`corrected_r2`).
        align: align rows with :func:`hungarian_align` first; otherwise row ``i`` is taken as the
            latent of factor ``i``.

    Returns:
        ``{"diag", "off_ch3", "off_mean", "off_max"}`` as Python floats.

    Raises:
        ValueError: ``R`` not a finite non-negative matrix, or ``align`` not ``True`` / ``False``.
    """
    r = checks.matrix("R", R, nonneg=True)
    if checks.flag("align", align):
        r, _ = hungarian_align(r)
    elif r.shape[0] < r.shape[1]:
        r = np.vstack([r, np.zeros((r.shape[1] - r.shape[0], r.shape[1]))])
    k = r.shape[1]
    with np.errstate(over="ignore"):
        scale = r.max() if r.size and not np.isfinite(r.sum()) else 1.0
    r = r / scale if scale != 1.0 else r  # entries near 1e308: score the rescaled matrix, then undo
    d = np.diag(r[:k])
    rowsum = r[:k].sum(1)
    share = np.divide(d, rowsum, out=np.ones_like(d), where=rowsum > 0)
    off = np.ones(r.shape, bool)
    off[np.arange(k), np.arange(k)] = False
    offv = r[off]
    return {
        "diag": float(d.mean() * scale),
        "off_ch3": float(np.mean(1.0 - share)),
        "off_mean": float(offv.mean() * scale) if offv.size else 0.0,
        "off_max": float(offv.max() * scale) if offv.size else 0.0,
    }


def off_ch3_lower_bound(off_max, k: int):
    r"""The least ``off_ch3`` a square ``K x K`` matrix with entries in ``[0, 1]`` and largest
    off-diagonal entry ``off_max`` can have: ``off_max / (2 K)``.

    The row holding the largest off-diagonal entry ``m`` contributes
    :math:`1 - R_{ii} / \sum_j R_{ij} \ge m / (R_{ii} + m) \ge m / (1 + m) \ge m / 2` (for
    ``m <= 1``) to the sum, and the other rows at least 0; the bound is reached by
    ``[[1, 1], [0, 1]]``. Being linear in ``m``, it holds for means over seeds too: the mean
    ``off_ch3`` of several matrices is at least ``mean(off_max) / (2 K)``. It assumes one latent per
    factor (``K_z = K_s``, so every row is a matched latent's; with extra latents the largest
    entry may sit in an unmatched row, which ``off_ch3`` ignores). A reported ("Off", "Max") pair
    below the bound cannot come from the ``off_ch3`` formula.

    Args:
        off_max: the largest off-diagonal entry, in ``[0, 1]`` (a float or an array of them).
        k: the number of factors ``K >= 2``.
    """
    k = checks.positive_int("k", k, minimum=2)
    m = np.asarray(off_max, dtype=float)
    if not np.all(np.isfinite(m)) or np.any((m < 0) | (m > 1)):
        raise ValueError(f"off_max must lie in [0, 1]; got {off_max!r}")
    return m / (2 * k)
