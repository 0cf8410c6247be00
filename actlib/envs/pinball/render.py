"""Pinball pictures: the noisy grayscale observations (anti-aliased ball over a supersampled
obstacle layer) and the RGB render.
"""

from __future__ import annotations

import numpy as np

from actlib import checks
from actlib.envs.pinball.geometry import _rows
from actlib.envs.pinball.layout import PinballLayout

__all__ = ["render_observations", "render_picture"]

_SS = 4  # supersampling for the static obstacle layer


def _obstacle_layer(layout: PinballLayout, size: int) -> np.ndarray:
    """Anti-aliased obstacle coverage ``float32 [size, size]`` (rows y, columns x; 4x4 supersampling)."""
    from matplotlib.path import Path as MplPath

    n = size * _SS
    u = (np.arange(n) + 0.5) / n
    xx, yy = np.meshgrid(u, u)
    points = np.stack([xx.ravel(), yy.ravel()], axis=1)
    inside = np.zeros(len(points), bool)
    for polygon in layout.polygons:
        inside |= MplPath(polygon).contains_points(points)
    return inside.reshape(n, n).astype(np.float32).reshape(size, _SS, size, _SS).mean(axis=(1, 3))


_LAYER_CACHE: dict[tuple, np.ndarray] = {}


def _cached_layer(layout: PinballLayout, size: int) -> np.ndarray:
    key = (layout.name, layout.edge_a.tobytes(), layout.edge_b.tobytes(), size)
    if key not in _LAYER_CACHE:
        _LAYER_CACHE[key] = _obstacle_layer(layout, size)
    return _LAYER_CACHE[key]


def _disk_alpha(centres: np.ndarray, radius_px: float, size: int) -> np.ndarray:
    """Anti-aliased disks ``[n, size, size]`` at ``centres [n, 2]`` (unit-square x, y)."""
    grid = np.arange(size) + 0.5
    cx, cy = centres[:, 0] * size, centres[:, 1] * size
    d = np.sqrt((grid[None, None, :] - cx[:, None, None]) ** 2 + (grid[None, :, None] - cy[:, None, None]) ** 2)
    return np.clip(radius_px + 0.5 - d, 0.0, 1.0).astype(np.float32)


def render_observations(rng: np.random.Generator | None, layout: PinballLayout, states: np.ndarray, *,
                        size: int = 32, noise_std: float = 0.05, ball_min_px: float = 1.0) -> np.ndarray:
    """Grayscale observations ``float32 [n, size, size]`` in [0, 1] (obstacles 0.5, ball 1.0, plus noise).

    ``rng`` may be ``None`` only when ``noise_std == 0``.
    """
    states = _rows("states", states, 2, exact=False)
    size, noise_std = checks.positive_int("size", size), checks.non_negative("noise_std", noise_std)
    if noise_std > 0 and not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy Generator when noise_std > 0; got {type(rng).__name__}")
    background = 0.5 * _cached_layer(layout, size)
    alpha = _disk_alpha(states[:, :2], max(layout.ball_radius * size, ball_min_px), size)
    images = background[None] * (1.0 - alpha) + alpha
    if noise_std > 0:
        images = images + rng.normal(0.0, noise_std, images.shape)
    return np.clip(images, 0.0, 1.0).astype(np.float32)


def render_picture(layout: PinballLayout, state: np.ndarray, *, size: int = 256,
                   goal: tuple[float, float, float] | None = None) -> np.ndarray:
    """Noise-free RGB picture ``uint8 [size, size, 3]`` of one state (obstacles dark, ball blue, goal red)."""
    obstacles = _cached_layer(layout, size)[..., None]
    img = np.full((size, size, 3), 0.93, np.float32) * (1 - obstacles) + np.array([0.25, 0.25, 0.25]) * obstacles
    if goal is not None:
        g = _disk_alpha(np.array([goal[:2]]), goal[2] * size, size)[0][..., None]
        img = img * (1 - g) + np.array([0.85, 0.15, 0.15]) * g
    b = _disk_alpha(np.asarray(state, np.float64)[None, :2], max(layout.ball_radius * size, 1.5), size)[0][..., None]
    img = img * (1 - b) + np.array([0.1, 0.25, 0.9]) * b
    return np.rint(np.clip(img, 0, 1) * 255).astype(np.uint8)
