"""Pinball geometry: ball-to-edge distances, obstacle membership, and the capsule test behind the
options' initiation sets.
"""

from __future__ import annotations

import numpy as np

from actlib import checks
from actlib.envs.pinball.layout import PinballLayout

__all__ = ["capsule_free", "segment_polygon_distance", "point_in_obstacle", "free_positions"]

def _rows(name: str, x, width: int, *, exact: bool = True, n: int | None = None) -> np.ndarray:
    """``x`` as a finite float64 ``[n, width]`` array (``[n, >= width]`` unless ``exact``), else a ValueError."""
    a = checks.finite(name, x)
    if a.ndim != 2 or (a.shape[1] != width if exact else a.shape[1] < width) or (n is not None and len(a) != n):
        rows = "n" if n is None else str(n)
        raise ValueError(f"{name} must be [{rows}, {width if exact else f'>= {width}'}]; got shape {a.shape}")
    return a


def _point_edge_closest(p: np.ndarray, layout: PinballLayout) -> tuple[np.ndarray, np.ndarray]:
    """Closest points ``[n, E, 2]`` on every edge to points ``p [n, 2]`` and their squared distances ``[n, E]``."""
    a, d = layout.edge_a, layout.edge_b - layout.edge_a
    t = np.clip(np.einsum("nek,ek->ne", p[:, None, :] - a[None], d) / np.einsum("ek,ek->e", d, d), 0.0, 1.0)
    closest = a[None] + t[..., None] * d[None]
    diff = p[:, None, :] - closest
    return closest, np.einsum("nek,nek->ne", diff, diff)


def point_in_obstacle(p: np.ndarray, layout: PinballLayout) -> np.ndarray:
    """Whether points ``p [n, 2]`` lie inside any polygon (even–odd rule), ``bool [n]``."""
    a, b = layout.edge_a, layout.edge_b
    px, py = p[:, 0:1], p[:, 1:2]
    straddle = (a[None, :, 1] > py) != (b[None, :, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[None, :, 0] + (py - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (b[None, :, 1] - a[None, :, 1])
    crossings = straddle & (px < x_cross)
    per_obstacle = np.add.reduceat(crossings.astype(np.int64), layout.edge_starts, axis=1)
    return np.any(per_obstacle % 2 == 1, axis=1)


def _segment_segment_distance(p0, p1, a, b):
    """Distance between segments ``p0p1`` (``[n, 1, 2]``) and ``ab`` (``[1, E, 2]``), ``[n, E]``.

    Zero when they cross; otherwise the smallest of the four end-point-to-segment distances.
    """
    def point_segment(q, s0, s1):
        d = s1 - s0
        dd = np.sum(d * d, axis=-1)
        t = np.where(dd > 0, np.sum((q - s0) * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0)
        t = np.clip(t, 0.0, 1.0)
        diff = q - (s0 + t[..., None] * d)
        return np.sqrt(np.sum(diff * diff, axis=-1))

    def orient(o, u, v):
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0])

    d1, d2 = orient(a, b, p0), orient(a, b, p1)
    d3, d4 = orient(p0, p1, a), orient(p0, p1, b)
    cross = (d1 * d2 < 0) & (d3 * d4 < 0)
    dist = np.minimum(np.minimum(point_segment(p0, a, b), point_segment(p1, a, b)),
                      np.minimum(point_segment(a, p0, p1), point_segment(b, p0, p1)))
    return np.where(cross, 0.0, dist)


def segment_polygon_distance(p0: np.ndarray, p1: np.ndarray, layout: PinballLayout) -> np.ndarray:
    """Distance ``[n]`` from segments ``p0 → p1`` (``[n, 2]`` each) to the union of the obstacles.

    Zero when the segment starts inside a polygon or crosses an edge; otherwise the smallest
    segment-to-edge distance (exact: a segment that meets no edge and does not start inside a
    polygon lies entirely outside every polygon).
    """
    p0 = _rows("p0", p0, 2)
    p1 = _rows("p1", p1, 2, n=len(p0))
    dist = _segment_segment_distance(p0[:, None], p1[:, None], layout.edge_a[None], layout.edge_b[None]).min(axis=1)
    return np.where(point_in_obstacle(p0, layout), 0.0, dist)


def capsule_free(p0: np.ndarray, p1: np.ndarray, layout: PinballLayout, radius: float | None = None) -> np.ndarray:
    """Whether the capsule swept by a ball of ``radius`` (default the layout's) from ``p0`` to ``p1`` meets no obstacle.

    ``p0, p1``: ``[n, 2]``; returns ``bool [n]``: ``segment_polygon_distance(p0, p1) > radius``.
    """
    r = layout.ball_radius if radius is None else float(radius)
    return segment_polygon_distance(p0, p1, layout) > r


def free_positions(p: np.ndarray, layout: PinballLayout) -> np.ndarray:
    """Whether a ball centred at ``p [n, 2]`` is inside the board and overlaps no obstacle, ``bool [n]``."""
    p = _rows("p", p, 2)
    _, dist2 = _point_edge_closest(p, layout)
    inside_board = np.all((p > 0.0) & (p < 1.0), axis=1)
    return inside_board & (dist2.min(axis=1) > layout.ball_radius**2) & ~point_in_obstacle(p, layout)
