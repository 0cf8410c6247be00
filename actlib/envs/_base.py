"""The shared core of every ``actlib.envs`` environment: a vectorised numpy model behind a Gymnasium API.

Each environment is written once, as functions on *batches* of ``n`` independent copies of itself
(the "batch API" below), and :class:`BatchEnv` turns that batch core into an ordinary single
Gymnasium environment by running it with ``n = 1``. The collectors of :mod:`actlib.envs.collect`
run the same core with ``n`` in the hundreds, so a Python loop costs one iteration per *time step*
rather than per transition, and what a learner sees in a collected dataset is exactly what
``env.step`` returns.

Batch API (all arrays carry a leading axis ``n``; ``st`` is a dict of numpy arrays):

* ``batch_reset(rng, n) -> st``: ``n`` fresh start states (including any per-episode layout).
* ``batch_step(rng, st, actions) -> (st, reward float32 [n], terminated bool [n])``: never mutates
  its input; unchanged entries may be shared between the old and the new dict.
* ``batch_factors(st) -> float32 [n, K]``: the ground-truth factors named by ``factor_names``.
* ``batch_observe(rng, st) -> uint8 [n, H, W, C]``: observations (pixel noise drawn from ``rng``).
* ``picture(st) -> uint8 [h, w, 3]``: a larger, noise-free RGB picture of state 0 (``render()``).

Conventions shared by all environments (docs/ARCHITECTURE.md): actions are ``Discrete(|A|)`` with ``a0 = 0``
the no-op; observations are ``uint8`` images in channels-last ``[H, W, C]`` layout
(``Box(0, 255)``); ``info["state"]`` holds the ``float32 [K]`` ground-truth factors on ``reset`` and
on every ``step``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from actlib import checks

State = dict[str, np.ndarray]


def add_pixel_noise(rng: np.random.Generator, images: np.ndarray, std: float) -> np.ndarray:
    """``images`` (float in [0, 1]) plus i.i.d. Gaussian noise of ``std``, clipped and as uint8."""
    if std > 0:
        images = images + rng.normal(0.0, std, images.shape).astype(np.float32)
    return np.rint(np.clip(images, 0.0, 1.0) * 255.0).astype(np.uint8)


def merge(st: State, fresh: State, where: np.ndarray) -> State:
    """``st`` with the rows ``where`` (bool [n]) replaced by ``fresh`` (``where.sum()`` rows)."""
    out = {}
    for key, value in st.items():
        value = value.copy()
        value[where] = fresh[key]
        out[key] = value
    return out


def check_frame(name: str, value: int, side: int, *, channels: int = 3) -> None:
    """Refuse a pixel size ``name=value`` whose ``[side, side, channels]`` frames would not fit in memory.

    A renderer holds a few float32 copies of a frame at once: the estimate is 16 bytes per pixel
    channel, checked against :func:`actlib.checks.max_bytes` before anything is drawn.

    Raises:
        ValueError: ``"tile_size=100000 asks for about 48.4 TiB (...), more than the limit ..."``.
    """
    checks.allocation(f"{name}={value}", 16 * side * side * channels,
                      what=f"{side} x {side} x {channels} frames, 16 bytes per pixel channel")


def upscale(image: np.ndarray, factor: int) -> np.ndarray:
    """Nearest-neighbour upscaling of ``[H, W, C]`` by an integer factor."""
    return np.repeat(np.repeat(image, factor, axis=0), factor, axis=1)


class BatchEnv(gym.Env):
    """Gymnasium environment over a vectorised batch core (see the module docstring).

    Subclasses set ``factor_names``, ``action_names``, ``observation_space`` and implement the
    batch API. ``max_steps`` truncates an episode (``truncated=True``) after that many steps.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 5}
    factor_names: ClassVar[tuple[str, ...]] = ()
    action_names: ClassVar[tuple[str, ...]] = ()
    observation_space: gym.spaces.Box

    def __init__(self, *, max_steps: int = 100, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}; "
                             f"got {render_mode!r}")
        self.render_mode = render_mode
        self.max_steps = checks.positive_int("max_steps", max_steps)
        self.action_space = gym.spaces.Discrete(len(self.action_names))
        self._st: State | None = None
        self._t = 0

    # -- batch API, implemented by subclasses ------------------------------------------------
    @property
    def n_actions(self) -> int:
        return len(self.action_names)

    @property
    def n_factors(self) -> int:
        return len(self.factor_names)

    def batch_reset(self, rng: np.random.Generator, n: int) -> State:
        raise NotImplementedError

    def batch_step(self, rng: np.random.Generator, st: State,
                   actions: np.ndarray) -> tuple[State, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def batch_factors(self, st: State) -> np.ndarray:
        raise NotImplementedError

    def batch_observe(self, rng: np.random.Generator, st: State) -> np.ndarray:
        raise NotImplementedError

    def picture(self, st: State) -> np.ndarray:
        raise NotImplementedError

    def batch_info(self, st: State) -> dict[str, np.ndarray]:
        """Extra per-environment info entries (arrays with a leading axis ``n``)."""
        return {}

    # -- Gymnasium API -------------------------------------------------------------------------
    def _info(self) -> dict[str, Any]:
        assert self._st is not None
        info = {"state": self.batch_factors(self._st)[0].astype(np.float32)}
        info.update({key: value[0] for key, value in self.batch_info(self._st).items()})
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode; ``seed`` (an integer >= 0) reseeds the environment's generator.

        Raises:
            TypeError / ValueError: ``seed`` is not None nor an integer >= 0 (a float, a bool,
                a negative number).
        """
        super().reset(seed=None if seed is None else checks.seed("seed", seed))
        self._st = self.batch_reset(self.np_random, 1)
        self._t = 0
        return self.batch_observe(self.np_random, self._st)[0], self._info()

    def step(self, action):
        if self._st is None:
            raise RuntimeError("call reset() before step()")
        action = checks.action(action, self.n_actions)
        self._st, reward, terminated = self.batch_step(self.np_random, self._st,
                                                       np.array([action], dtype=np.int64))
        self._t += 1
        obs = self.batch_observe(self.np_random, self._st)[0]
        truncated = bool(self._t >= self.max_steps and not terminated[0])
        return obs, float(reward[0]), bool(terminated[0]), truncated, self._info()

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; create the environment with "
                            "render_mode='rgb_array' to get frames")
            return None
        if self._st is None:
            raise RuntimeError("call reset() before render()")
        return self.picture(self._st)

    @property
    def state(self) -> np.ndarray:
        """The current ground-truth factors, ``float32 [K]`` (same as ``info["state"]``)."""
        if self._st is None:
            raise RuntimeError("call reset() first")
        return self.batch_factors(self._st)[0].astype(np.float32)
