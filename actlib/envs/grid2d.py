"""Grid2D: the visual gridworld of thesis §3.3 (Table 3.2, first column), after Allen et al. (2021).

An agent moves on a ``size x size`` grid (default 6 x 6, as in Markov State Abstractions). Its two
coordinates are the two independently controllable factors: every move changes exactly one of
them, and nothing changes under the no-op, so ACF should find a 2-D latent aligned with (x, y).

Factors (``info["state"]``, float32 [2]): ``x`` (column, 0 = left) and ``y`` (row, 0 = top), both in
``0 .. size-1``.

Actions: 0 ``noop`` (a0: nothing moves), 1 ``up`` (y - 1), 2 ``down`` (y + 1), 3 ``left`` (x - 1),
4 ``right`` (x + 1). A move into the outer wall leaves the agent where it is.

Observation: ``uint8 [H, W, 1]`` with ``H = W = size * cell_px`` (default 18 x 18 x 1, one grey
channel, channels-last like every ``actlib`` env; divide by 255 for [0, 1]). The agent's cell is a
bright square patch (intensity 1) of ``cell_px x cell_px`` pixels on a black background, blurred
with a Gaussian of ``blur_sigma`` pixels (a 3-tap kernel, as MSA's ``BlurSensor(sigma=0.6,
truncate=1)``), plus i.i.d. Gaussian pixel noise of std ``noise_std`` (clipped to [0, 1]) drawn
fresh for every observation from the environment's (or the collector's) seeded generator.
Markov State Abstractions rendered a single blurred pixel at the jittered cell centre with noise
std 0.01; we light the whole cell (a "bright patch") and default to a visible 0.05 noise.

``render()`` returns the noise-free image as RGB, upscaled ``render_scale`` times.
Reward is always 0 and episodes never terminate (truncation after ``max_steps``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from actlib import checks
from actlib.envs._base import BatchEnv, State, add_pixel_noise, check_frame, upscale

# (dx, dy) per action: noop, up, down, left, right.
MOVES = np.array([[0, 0], [0, -1], [0, 1], [-1, 0], [1, 0]], dtype=np.int64)


def gaussian_kernel(sigma: float, truncate: float = 1.0) -> np.ndarray:
    """The normalised 1-D Gaussian kernel scipy.ndimage uses for (sigma, truncate)."""
    radius = int(truncate * sigma + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (x / sigma) ** 2) if sigma > 0 else (x == 0).astype(np.float64)
    return kernel / kernel.sum()


def blur(image: np.ndarray, sigma: float, truncate: float = 1.0) -> np.ndarray:
    """Separable Gaussian blur of ``[..., H, W]`` with 'nearest' edges."""
    kernel = gaussian_kernel(sigma, truncate)
    radius = len(kernel) // 2
    for axis in (-2, -1):
        pad = [(0, 0)] * image.ndim
        pad[axis] = (radius, radius)
        padded = np.pad(image, pad, mode="edge")
        length = image.shape[axis]
        image = sum(w * np.take(padded, np.arange(i, i + length), axis=axis) for i, w in enumerate(kernel))
    return image


class Grid2D(BatchEnv):
    """Visual gridworld with factors (x, y); see the module docstring.

    Args:
        size: grid side (cells), default 6.
        cell_px: pixels per cell side, default 3 (MSA's pixel density).
        blur_sigma: Gaussian blur (pixels), default 0.6.
        noise_std: pixel noise std on the [0, 1] scale, default 0.05.
        max_steps: episode length before truncation, default 100.
        render_mode: ``None`` or ``"rgb_array"``.
        render_scale: upscaling of ``render()`` frames, default 10.

    Raises:
        ValueError: a bad argument, or a ``size`` / ``cell_px`` whose table of cell images (about
            ``48 * size**4 * cell_px**2`` bytes at its peak: 2.1 GiB at size 48) is larger than
            :func:`actlib.checks.max_bytes`, refused before it is built.
    """

    factor_names = ("x", "y")
    action_names = ("noop", "up", "down", "left", "right")

    def __init__(self, size: int = 6, *, cell_px: int = 3, blur_sigma: float = 0.6,
                 noise_std: float = 0.05, max_steps: int = 100, render_mode: str | None = None,
                 render_scale: int = 10):
        super().__init__(max_steps=max_steps, render_mode=render_mode)
        self.size = checks.positive_int("size", size)
        if self.size < 2:
            raise ValueError(f"size must be >= 2; got {size}")
        self.cell_px = checks.positive_int("cell_px", cell_px)
        self.blur_sigma = checks.non_negative("blur_sigma", blur_sigma)
        self.noise_std = checks.non_negative("noise_std", noise_std)
        self.render_scale = checks.positive_int("render_scale", render_scale)
        side = self.size * self.cell_px
        # the float64 table [size**2, side, side] and the blur's copies of it: about 6 tables at the peak
        checks.allocation(f"size={self.size} with cell_px={self.cell_px}", 6 * 8 * self.size**2 * side**2,
                          what="Grid2D's table of blurred cell images, 48 * size**4 * cell_px**2 bytes")
        check_frame("render_scale", self.render_scale, side * self.render_scale)
        self.observation_space = gym.spaces.Box(0, 255, (side, side, 1), np.uint8)
        # Clean (blurred, noise-free) image of every cell, indexed by y * size + x.
        clean = np.zeros((self.size, self.size, side, side), np.float64)
        for y in range(self.size):
            for x in range(self.size):
                clean[y, x, y * self.cell_px:(y + 1) * self.cell_px,
                      x * self.cell_px:(x + 1) * self.cell_px] = 1.0
        clean = blur(clean, self.blur_sigma) if self.blur_sigma > 0 else clean
        self._clean = clean.reshape(self.size * self.size, side, side, 1).astype(np.float32)

    def batch_reset(self, rng, n):
        return {"pos": rng.integers(0, self.size, (n, 2))}

    def batch_step(self, rng, st, actions):
        pos = np.clip(st["pos"] + MOVES[actions], 0, self.size - 1)
        return {"pos": pos}, np.zeros(len(actions), np.float32), np.zeros(len(actions), bool)

    def batch_factors(self, st: State) -> np.ndarray:
        return st["pos"].astype(np.float32)

    def _cells(self, st: State) -> np.ndarray:
        return st["pos"][:, 1] * self.size + st["pos"][:, 0]

    def batch_observe(self, rng, st):
        return add_pixel_noise(rng, self._clean[self._cells(st)], self.noise_std)

    def picture(self, st):
        gray = np.rint(self._clean[self._cells(st)[0]] * 255).astype(np.uint8)
        return upscale(np.repeat(gray, 3, axis=-1), self.render_scale)
