"""The two-switch desk lamp from the opening of thesis Chapter 3 ("Agents Intervene to Disentangle").

A lamp has a power switch and a colour switch. Flipping only the power switch versus doing nothing
isolates the on/off factor; pressing only the colour switch isolates the colour factor. Left alone
the lamp still, rarely, flickers on or off or changes colour by itself: this is the natural
dynamics ``T(s' | s, a0)`` that ACF contrasts each action against (Eqs. 3.1 and 3.7-3.10).

Factors (``info["state"]``, float32 [2]): ``power`` (0 off, 1 on) and ``colour`` (index of the
bulb's light colour, ``0 .. n_colours-1``; default 3 colours: 0 warm, 1 neutral, 2 cold).

Actions: 0 ``noop`` (a0), 1 ``toggle_power`` (power := 1 - power), 2 ``cycle_colour``
(colour := colour + 1 mod n_colours).

Natural dynamics (Eq. 3.1): every factor that the action does not set follows ``T(s^j | s, a0)``:
with probability ``p_flip`` (default 0.02) the power toggles by itself, and, independently, with
probability ``p_flip`` the colour advances by one. So under a0 each factor changes at rate
``p_flip``; under ``toggle_power`` the colour still may change at that rate, and vice versa.

Uncontrollable distractors (rendered, not factors; reported in ``info["distractors"]`` as
float32 [3] = (hue, clutter_x, clutter_y)): the wall behind the lamp has a hue that drifts as a
wrapped Gaussian random walk (std ``hue_drift`` = 0.02 per step), and a clutter object (a small
teal box standing on the table, left of the lamp) wanders by a random step in {-1, 0, 1} on each
axis every step. They are the lamp's "volume, weight and shape" of the thesis: present in every
image, independent of the actions, and not meant to be disentangled.

Observation: ``uint8 [32, 32, 3]`` (channels-last RGB). The bulb is lit in the current colour
with a soft glow when the power is on and grey when it is off; a small indicator on the lamp's base
always shows the selected colour, so the colour is visible even with the light off (the rendering
stays injective in the factors). Optional pixel noise ``noise_std`` (default 0).
``render()`` returns the noise-free image upscaled ``render_scale`` (default 8) times.
Reward is always 0; episodes never terminate (truncation after ``max_steps``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from actlib import checks
from actlib.envs._base import BatchEnv, State, add_pixel_noise, check_frame, upscale

SIDE = 32
LIGHT_COLOURS = {
    2: ((1.0, 0.70, 0.30), (0.62, 0.80, 1.0)),
    3: ((1.0, 0.70, 0.30), (1.0, 0.96, 0.78), (0.62, 0.80, 1.0)),
    4: ((1.0, 0.70, 0.30), (1.0, 0.96, 0.78), (0.62, 0.80, 1.0), (0.85, 0.55, 1.0)),
}
CLUTTER_X = (0, 6)   # inclusive range of the box's left column
CLUTTER_Y = (15, 23)  # inclusive range of the box's top row (it stands on or above the table)
CLUTTER_SIZE = 4

_BODY = np.array([0.24, 0.24, 0.28], np.float32)
_SHADE = np.array([0.32, 0.30, 0.36], np.float32)
_TABLE = np.array([0.45, 0.32, 0.22], np.float32)
_BULB_OFF = np.array([0.50, 0.50, 0.50], np.float32)
_CLUTTER = np.array([0.10, 0.45, 0.42], np.float32)


def hsv_to_rgb(h: np.ndarray, s: float, v: float) -> np.ndarray:
    """RGB ``[n, 3]`` in [0, 1] for hues ``h`` in [0, 1) at fixed saturation and value."""
    k = (np.asarray(h)[:, None] * 6.0 + np.array([5.0, 3.0, 1.0])) % 6.0
    return (v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)).astype(np.float32)


def _masks():
    r, c = np.meshgrid(np.arange(SIDE) + 0.5, np.arange(SIDE) + 0.5, indexing="ij")
    table = r >= 27
    base = (r >= 24) & (r < 27) & (c >= 10) & (c < 22)
    stem = (r >= 12) & (r < 24) & (c >= 15) & (c < 17)
    # Shade: a trapezoid from 8 px wide (row 4) to 14 px wide (row 10).
    half = 4.0 + (r - 4.0) * (3.0 / 6.0)
    shade = (r >= 4) & (r < 11) & (np.abs(c - 16.0) < half)
    bulb = (r - 13.0) ** 2 + (c - 16.0) ** 2 < 2.6**2
    glow = np.exp(-((r - 14.0) ** 2 + (c - 16.0) ** 2) / (2 * 6.0**2)) * 0.55
    glow = glow * (r >= 10) * ~shade
    indicator = (r >= 24) & (r < 26) & (c >= 18) & (c < 21)
    return {k: v.astype(np.float32) for k, v in
            {"table": table, "body": base | stem, "shade": shade, "bulb": bulb, "glow": glow,
             "indicator": indicator}.items()}


_MASKS = _masks()


class Lamp(BatchEnv):
    """The desk lamp with factors (power, colour) and two distractors; see the module docstring.

    Args:
        n_colours: number of bulb colours, 2, 3 (default) or 4.
        p_flip: probability per step of a spontaneous change of each factor left alone.
        hue_drift: std of the background hue's random walk per step (hue in [0, 1)).
        noise_std: pixel noise std on the [0, 1] scale (default 0).
        max_steps: truncation horizon (default 100).
        render_mode: ``None`` or ``"rgb_array"``; ``render_scale``: upscaling of ``render()``.

    Raises:
        ValueError: an argument out of its range or of the wrong kind (``n_colours`` must be the
            integer 2, 3 or 4: ``3.0`` is refused), or frames too large for memory.
    """

    factor_names = ("power", "colour")
    action_names = ("noop", "toggle_power", "cycle_colour")

    def __init__(self, *, n_colours: int = 3, p_flip: float = 0.02, hue_drift: float = 0.02,
                 noise_std: float = 0.0, max_steps: int = 100, render_mode: str | None = None,
                 render_scale: int = 8):
        super().__init__(max_steps=max_steps, render_mode=render_mode)
        if not checks.is_int(n_colours) or n_colours not in LIGHT_COLOURS:
            raise ValueError(f"n_colours must be one of {sorted(LIGHT_COLOURS)}; got {n_colours!r}")
        self.n_colours = int(n_colours)
        self.p_flip = checks.probability("p_flip", p_flip)
        self.hue_drift = checks.non_negative("hue_drift", hue_drift)
        self.noise_std = checks.non_negative("noise_std", noise_std)
        self.render_scale = checks.positive_int("render_scale", render_scale)
        check_frame("render_scale", self.render_scale, SIDE * self.render_scale)
        self._light = np.array(LIGHT_COLOURS[self.n_colours], np.float32)
        self.observation_space = gym.spaces.Box(0, 255, (SIDE, SIDE, 3), np.uint8)
        self._front, self._transparency = self._layers()

    def batch_reset(self, rng, n):
        return {"power": rng.integers(0, 2, n), "colour": rng.integers(0, self.n_colours, n),
                "hue": rng.random(n),
                "clutter": np.stack([rng.integers(CLUTTER_X[0], CLUTTER_X[1] + 1, n),
                                     rng.integers(CLUTTER_Y[0], CLUTTER_Y[1] + 1, n)], axis=1)}

    def batch_step(self, rng, st, actions):
        n = len(actions)
        flip_power = rng.random(n) < self.p_flip
        flip_colour = rng.random(n) < self.p_flip
        power = np.where((actions == 1) | ((actions != 1) & flip_power), 1 - st["power"], st["power"])
        colour = np.where((actions == 2) | ((actions != 2) & flip_colour),
                          (st["colour"] + 1) % self.n_colours, st["colour"])
        hue = (st["hue"] + rng.normal(0.0, self.hue_drift, n)) % 1.0
        lo, hi = np.array([CLUTTER_X[0], CLUTTER_Y[0]]), np.array([CLUTTER_X[1], CLUTTER_Y[1]])
        clutter = np.clip(st["clutter"] + rng.integers(-1, 2, (n, 2)), lo, hi)
        new = {"power": power, "colour": colour, "hue": hue, "clutter": clutter}
        return new, np.zeros(n, np.float32), np.zeros(n, bool)

    def batch_factors(self, st):
        return np.stack([st["power"], st["colour"]], axis=1).astype(np.float32)

    def batch_info(self, st):
        return {"distractors": np.concatenate([st["hue"][:, None], st["clutter"]], axis=1)
                .astype(np.float32)}

    def _layers(self) -> tuple[np.ndarray, np.ndarray]:
        """Everything in front of the wall, per (power, colour): premultiplied colour and the
        wall's remaining transparency, so that ``image = wall * T + F`` in one pass."""
        m = {k: v[:, :, None] for k, v in _MASKS.items()}
        front, transparency = [], []
        for power in (0, 1):
            for colour in range(self.n_colours):
                light = self._light[colour]
                f, t = np.zeros((SIDE, SIDE, 3), np.float32), np.ones((SIDE, SIDE, 1), np.float32)
                layers = [(m["glow"] * power, light), (m["table"], _TABLE), (m["body"], _BODY),
                          (m["shade"], _SHADE), (m["bulb"], light if power else _BULB_OFF),
                          (m["indicator"], light)]
                for alpha, col in layers:
                    f, t = f * (1 - alpha) + col * alpha, t * (1 - alpha)
                front.append(f)
                transparency.append(t)
        return np.stack(front), np.stack(transparency)

    def _clean(self, st: State) -> np.ndarray:
        n = len(st["power"])
        which = st["power"] * self.n_colours + st["colour"]
        wall = hsv_to_rgb(st["hue"], 0.35, 0.85)[:, None, None, :]
        img = wall * self._transparency[which] + self._front[which]
        # The clutter box: pasted at its (x, y) top-left corner.
        k = np.arange(CLUTTER_SIZE)
        rows = (st["clutter"][:, 1, None] + k)[:, :, None]
        cols = (st["clutter"][:, 0, None] + k)[:, None, :]
        img[np.arange(n)[:, None, None], rows, cols] = _CLUTTER
        return img

    def batch_observe(self, rng, st):
        return add_pixel_noise(rng, self._clean(st), self.noise_std)

    def picture(self, st):
        first = {k: v[:1] for k, v in st.items()}
        return upscale(add_pixel_noise(None, self._clean(first), 0.0)[0], self.render_scale)
