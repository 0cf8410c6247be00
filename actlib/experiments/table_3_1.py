"""Which modularity and compactness can Table 3.1's be? A check against the thesis's own numbers.

Table 3.1 prints modularity (M) and compactness (C) per method and domain; Table 3.2 prints the
same runs' mean diagonal, the Chapter 3 off-diagonal score and the largest off-diagonal entry of
the aligned R² matrix. On Grid2D (K = 2) the aligned matrix is ``[[a, b], [c, d]]``: four numbers,
three of which Table 3.2 pins down. So one can enumerate every aligned 2 x 2 matrix with entries
in [0, 1] that agrees with a row of Table 3.2 (within the thesis's own 95% interval) and ask what
each candidate definition of M and C gives on them (:func:`consistent_ranges`). A definition whose
range misses Table 3.1's value cannot be computed from that matrix.

The tables print means over 5 seeds, and the check treats the means as one matrix: a sketch of
each seed's matrix, not a proof about every seed.

Candidate definitions (all on a non-negative importance matrix ``I [K_z, K_s]``, here the R²
matrix): Ridgeway & Mozer's modularity over latents (:func:`actlib.metrics.modularity`, ours),
the same over factors, and Eastwood & Williams' DCI disentanglement (rows) and completeness
(columns, :func:`actlib.metrics.compactness`, ours). Nothing here trains: it is arithmetic on the
thesis's printed numbers.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from actlib.experiments.thesis_numbers import TABLE_3_1, TABLE_3_2

__all__ = ["DEFINITIONS", "aligned_matrices", "scores", "consistent_ranges", "verdicts"]

_EPS = 1e-12


def aligned_matrices(step: float = 0.025) -> np.ndarray:
    """Every 2 x 2 matrix on a grid of ``step`` in [0, 1] that Hungarian alignment keeps as it is
    (``a + d >= b + c``): ``float64 [n, 2, 2]``, rows the latents (read-only, computed once)."""
    if not 0 < step <= 0.5:
        raise ValueError(f"step must be in (0, 0.5]; got {step!r}")
    return _aligned(float(step))


@functools.lru_cache(maxsize=2)
def _aligned(step: float) -> np.ndarray:
    grid = np.linspace(0.0, 1.0, int(round(1.0 / step)) + 1)
    a, b, c, d = (x.ravel() for x in np.meshgrid(grid, grid, grid, grid, indexing="ij"))
    keep = a + d >= b + c
    out = np.stack([np.stack([a, b], 1), np.stack([c, d], 1)], 1)[keep]
    out.flags.writeable = False
    return out


def _rm_modularity(m: np.ndarray) -> np.ndarray:
    theta = m.max(2)
    template = m == theta[..., None]
    delta = ((m / np.maximum(theta[..., None], _EPS) - template) ** 2).sum(2) / (m.shape[2] - 1)
    return np.where(theta > 0, 1.0 - delta, 0.0).mean(1)


def _dci_rows(m: np.ndarray) -> np.ndarray:
    p = m / np.maximum(m.sum(2, keepdims=True), _EPS)
    entropy = -(p * np.log(np.maximum(p, _EPS))).sum(2) / np.log(m.shape[2])
    weight = m.sum(2) / np.maximum(m.sum((1, 2))[:, None], _EPS)
    return ((1.0 - entropy) * weight).sum(1)


def _columns(score: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    return lambda m: score(np.swapaxes(m, 1, 2))


#: Candidate definitions: name -> score of a batch of matrices ``[n, K_z, K_s] -> [n]``.
DEFINITIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "R&M modularity over latents (ours, M)": _rm_modularity,
    "R&M modularity over factors": _columns(_rm_modularity),
    "DCI disentanglement (rows)": _dci_rows,
    "DCI completeness (columns; ours, C)": _columns(_dci_rows),
}


def scores(m: np.ndarray) -> dict[str, np.ndarray]:
    """Table 3.2's three scores of a batch of aligned matrices ``[n, 2, 2]``."""
    diag = (m[:, 0, 0] + m[:, 1, 1]) / 2
    rows = m.sum(2)
    share = np.diagonal(m, axis1=1, axis2=2) / np.maximum(rows, _EPS)
    return {"diag": diag, "off_max": np.maximum(m[:, 0, 1], m[:, 1, 0]),
            "off_ch3": np.where(rows > 0, 1.0 - share, 0.0).mean(1)}


def consistent_ranges(method: str, domain: str = "grid2d", *, step: float = 0.025,
                      min_tolerance: float = 0.02) -> dict[str, object]:
    """What each definition gives on the matrices consistent with ``method``'s Table 3.2 row.

    A matrix is consistent when each of its three scores lies within the thesis's 95% half-width
    (at least ``min_tolerance``) of the printed mean. Returns ``{"n": consistent matrices,
    "thesis": {"M": (mean, ci), "C": (mean, ci)}, "ranges": {definition: (min, max)}}``.

    Raises:
        KeyError: a method or domain without Table 3.1-3.2 numbers. ValueError: a domain whose
        K is not 2 (only Grid2D).
    """
    if domain != "grid2d":
        raise ValueError(f"domain must be 'grid2d' (K = 2: Table 3.2 then pins the matrix down); got {domain!r}")
    if method not in TABLE_3_2 or method not in TABLE_3_1:
        raise KeyError(f"method {method!r} has no Table 3.1-3.2 row; known: {sorted(set(TABLE_3_1) & set(TABLE_3_2))}")
    m = aligned_matrices(step)
    printed = TABLE_3_2[method][domain]
    got = scores(m)
    ok = np.ones(len(m), bool)
    for key in ("diag", "off_max", "off_ch3"):
        mean, half = printed[key]
        ok &= np.abs(got[key] - mean) <= max(half or 0.0, min_tolerance)
    ranges = {name: (float(f(m[ok]).min()), float(f(m[ok]).max())) if ok.any() else None
              for name, f in DEFINITIONS.items()}
    thesis = TABLE_3_1[method][domain]
    return {"n": int(ok.sum()), "thesis": {"M": tuple(thesis["modularity"]), "C": tuple(thesis["compactness"])},
            "ranges": ranges}



def verdicts(methods=("acf", "gcl", "markov", "dms"), domain: str = "grid2d") -> dict[str, str]:
    """``{method: sentence}``: whether Table 3.1's M and C lie in the range our definitions (R&M
    modularity over latents for M, DCI completeness for C) give on the matrices consistent with
    the method's Table 3.2 row, and whether any candidate definition reaches them."""
    ours = {"M": "R&M modularity over latents (ours, M)", "C": "DCI completeness (columns; ours, C)"}
    out = {}
    for method in methods:
        found = consistent_ranges(method, domain)
        parts = []
        for key, name in ours.items():
            mean, half = found["thesis"][key]
            low, high = found["ranges"][name]
            inside = low - (half or 0.0) <= mean <= high + (half or 0.0)
            reach = [d for d, r in found["ranges"].items() if r[0] - (half or 0.0) <= mean <= r[1] + (half or 0.0)]
            parts.append(f"{key} {mean:.2f} is {'inside' if inside else 'outside'} the range of our definition, {low:.2f}–{high:.2f}"
                         + ("" if reach else " and outside every candidate's"))
        out[method] = f"{method}: " + "; ".join(parts) + f" ({found['n']} consistent matrices)"
    return out
