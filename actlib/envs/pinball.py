"""Pinball (Konidaris & Barto 2009) with continuous actions, pixel observations and PID options (thesis §5.4).

Physics, exactly as published (K&B 2009; the rlpy port and rafarodsa/abs-mdp), vectorised over a
batch of ``n`` balls. State ``s = (x, y, vx, vy)``, positions in the unit square. One step with
action ``a = (Δvx, Δvy)``:

1. ``a`` is clipped to ``[-1, 1]^2`` (abs-mdp's ``MAX_ACC``) and added as an impulse
   ``v ← clip(v + a / 5, -v_max, v_max)`` with ``v_max = 2`` (rlpy's clip);
2. 20 sub-steps, each moving the ball by ``v · r / 20`` (``r`` the ball radius) and then testing
   every polygon edge: an edge is *hit* when its closest point lies within ``r`` of the ball centre
   and the ball moves towards it (angle between ``v`` and the centre-to-edge vector at most
   ``π / 1.99``). One obstacle hit on one edge reflects ``v`` about that edge's line
   (``v ← 2 (v·ê) ê − v``; K&B's angle formula reduces to this, see the tests); one obstacle hit on
   two or more edges (a corner) or two or more obstacles negate ``v``. After a single-obstacle
   bounce on the last sub-step the ball moves once more. If the ball enters the goal disk the step
   ends at once (no drag);
3. drag ``v ← 0.995 v``, and a ball that left the unit square is put back at 0.05 / 0.95.

The thesis (§5.4) states velocities in ``[-1, 1]^2``; the published code clips at ±2, which we keep
(``max_speed``). Actions are continuous ``Δ(vx, vy) ∈ [-1, 1]^2`` as in §5.4's variant.

Reward (abs-mdp's continuous variant): ``-thrust_cost · ‖a‖`` per step (default 5, ``a`` clipped)
minus ``step_cost`` (default 0; the discrete K&B domain used 1), and ``goal_reward`` (default
10 000) instead on the step the ball enters the goal disk. The abs-mdp layouts put their target
off the board on purpose: goals are set by the planner, through ``goal=(x, y, radius)`` or
``reset(options={"goal": ...})``; ``terminate_at_goal`` ends the episode there.

Observation: a ``float32 [obs_size, obs_size]`` grayscale top view in [0, 1] (free space 0,
obstacles 0.5, the ball 1.0 drawn anti-aliased with a radius of at least ``ball_min_px`` pixels),
plus Gaussian pixel noise ``noise_std``, clipped to [0, 1]. Rows are ``y`` (row 0 is ``y = 0``, as
in the pygame view) and columns ``x``. ``render()`` gives a noise-free RGB ``uint8`` picture of
``render_size`` pixels with the goal disk.

Options (§5.3–§5.4; :class:`PinballOptionConfig`): four PID position controllers moving the ball by
``step`` along ``+x, -x, +y, -y`` (abs-mdp's ``create_position_options``: step 1/15, gains
``kp_pos = 100, ki_pos = 1, kp_vel = 5, ki_vel = 0.01``, output clipped to ±0.99). An option
started at ``s0`` targets ``p* = s0[:2] + step · d`` and terminates when ``‖p − p*‖ ≤ tolerance``
(default ``step / 4``, the width abs-mdp used for its Gaussian termination probability; here the
test is deterministic) and, if ``velocity_tolerance`` is set, ``‖v‖ ≤ velocity_tolerance``; it is
cut off after ``max_steps`` steps (a failure). Its initiation set is geometric: the option can start
at ``s`` iff the capsule swept by the ball from ``p`` to ``p*`` (the segment with radius ``r``) meets
no obstacle (:func:`capsule_free`, exact segment–polygon distance, walls included).

Usage::

    from actlib.envs.pinball import make_pinball, collect_pinball_options
    env = make_pinball(layout="pinball_simple_single", render_mode="rgb_array")
    obs, info = env.reset(seed=0)                       # info["state"] = (x, y, vx, vy)
    obs, r_gamma, terminated, truncated, info = env.execute_option(0)   # run option "+x"
    data = collect_pinball_options(4000, seed=0)        # OptionTransitions
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import gymnasium as gym
import numpy as np

from actlib import checks
from actlib.envs._base import check_frame
from actlib.envs.options import BatchStep, OptionTransitions

__all__ = ["PinballLayout", "parse_layout", "load_layout", "LAYOUTS", "physics_step", "step_reward", "capsule_free",
           "segment_polygon_distance", "point_in_obstacle", "free_positions", "render_observations", "render_picture", "PinballOptionConfig", "initiation", "option_targets",
           "run_options", "Pinball", "PinballOptionEnv", "PinballOptionBatch", "make_pinball", "collect_pinball_options",
           "FACTOR_NAMES", "OPTION_NAMES"]

FACTOR_NAMES = ("x", "y", "vx", "vy")
OPTION_NAMES = ("+x", "-x", "+y", "-y")
OPTION_DIRECTIONS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
LAYOUTS = ("pinball_simple_single", "pinball_hard_single", "pinball_no_obstacles", "rlpy_pinball_box",
           "rlpy_pinball_empty", "rlpy_pinball_medium", "rlpy_pinball_simple_single")

DRAG = 0.995
SUBSTEPS = 20
MAX_ACTION = 1.0
_TOWARDS = np.pi / 1.99  # K&B: an edge within reach is hit only if the ball moves (almost) towards it


# ------------------------------------------------------------------------------------------------
# Layouts
# ------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class PinballLayout:
    """A parsed Pinball configuration (one ``.cfg`` file).

    Attributes:
        name: layout name (asset name or file stem).
        ball_radius: ``r``.
        target: ``(x, y, radius)`` of the file's target (off the board in the abs-mdp layouts).
        starts: ``float64 [S, 2]`` start positions listed in the file.
        polygons: the obstacles, each ``float64 [V, 2]`` (the first four are the walls).
        edge_a, edge_b: ``float64 [E, 2]`` end points of every polygon edge (closed polygons).
        edge_obstacle: ``int64 [E]`` index of the polygon each edge belongs to.
    """

    name: str
    ball_radius: float
    target: tuple[float, float, float]
    starts: np.ndarray
    polygons: tuple[np.ndarray, ...]
    edge_a: np.ndarray = dataclasses.field(init=False, repr=False)
    edge_b: np.ndarray = dataclasses.field(init=False, repr=False)
    edge_obstacle: np.ndarray = dataclasses.field(init=False, repr=False)

    def __post_init__(self):
        a = np.concatenate(self.polygons)
        b = np.concatenate([np.roll(p, -1, axis=0) for p in self.polygons])
        owner = np.concatenate([np.full(len(p), i) for i, p in enumerate(self.polygons)])
        object.__setattr__(self, "edge_a", a)
        object.__setattr__(self, "edge_b", b)
        object.__setattr__(self, "edge_obstacle", owner.astype(np.int64))

    @property
    def n_obstacles(self) -> int:
        return len(self.polygons)

    @property
    def edge_starts(self) -> np.ndarray:
        """Index of each polygon's first edge (for ``np.add.reduceat`` over edges)."""
        return np.concatenate([[0], np.cumsum([len(p) for p in self.polygons])[:-1]])


def parse_layout(text: str, name: str = "layout") -> PinballLayout:
    """Parse the Pinball ``.cfg`` format: ``ball R``, ``target X Y R``, ``start X Y ...``, ``polygon x1 y1 ...``.

    Raises:
        ValueError: on an unknown keyword, a malformed number, a wrong count of values, a polygon with
            fewer than 3 vertices, or a missing ``ball`` / ``polygon``.
    """
    radius, target, starts, polygons = None, (2.0, 2.0, 0.04), [], []
    for lineno, line in enumerate(text.splitlines(), 1):
        tokens = line.split()
        if not tokens:
            continue
        key, rest = tokens[0], tokens[1:]
        try:
            values = [float(t) for t in rest]
        except ValueError:
            raise ValueError(f"Pinball layout {name!r}, line {lineno}: expected numbers after {key!r}, "
                             f"got {line.strip()!r}") from None
        if not all(np.isfinite(values)):
            raise ValueError(f"Pinball layout {name!r}, line {lineno}: non-finite number in {line.strip()!r}")
        if key == "ball":
            if len(values) != 1 or values[0] <= 0:
                raise ValueError(f"Pinball layout {name!r}, line {lineno}: 'ball' needs one positive radius")
            radius = values[0]
        elif key == "target":
            if len(values) != 3 or not values[2] > 0:
                raise ValueError(f"Pinball layout {name!r}, line {lineno}: 'target' needs X Y RADIUS with RADIUS > 0")
            target = (values[0], values[1], values[2])
        elif key == "start":
            if not values or len(values) % 2:
                raise ValueError(f"Pinball layout {name!r}, line {lineno}: 'start' needs pairs X Y")
            starts.extend(np.reshape(values, (-1, 2)))
        elif key == "polygon":
            if len(values) < 6 or len(values) % 2:
                raise ValueError(f"Pinball layout {name!r}, line {lineno}: 'polygon' needs at least 3 "
                                 f"vertex pairs x y; got {len(values)} numbers")
            vertices = np.reshape(values, (-1, 2))
            if np.any(np.all(vertices == np.roll(vertices, -1, axis=0), axis=1)):
                raise ValueError(f"Pinball layout {name!r}, line {lineno}: 'polygon' repeats a vertex (a zero-length "
                                 f"edge has no direction to bounce off)")
            polygons.append(vertices)
        else:
            raise ValueError(f"Pinball layout {name!r}, line {lineno}: unknown keyword {key!r} "
                             "(expected ball, target, start or polygon)")
    if radius is None or not polygons:
        raise ValueError(f"Pinball layout {name!r} is incomplete: it needs a 'ball' line and at least one "
                         f"'polygon' (got ball={radius}, {len(polygons)} polygons); is the file corrupt?")
    starts_arr = np.asarray(starts, np.float64).reshape(-1, 2)
    return PinballLayout(name, float(radius), target, starts_arr, tuple(np.asarray(p, np.float64) for p in polygons))


def load_layout(layout: str | os.PathLike | PinballLayout) -> PinballLayout:
    """A layout by asset name (one of :data:`LAYOUTS`, resolved with :func:`actlib.assets.resolve`),
    by path to a ``.cfg`` file, or passed through.

    Raises:
        KeyError: unknown name that is not a file either.
        FileNotFoundError: the asset or the file is missing (the message says how to get it).
        ValueError: the file is corrupt (see :func:`parse_layout`); AssetChecksumError (a ValueError)
            when an asset does not match its registered sha256.
    """
    if isinstance(layout, PinballLayout):
        return layout
    if not isinstance(layout, str | os.PathLike):
        raise TypeError(f"layout must be an asset name, a .cfg path or a PinballLayout; got {type(layout).__name__}")
    from actlib import assets

    if isinstance(layout, str) and layout in assets.REGISTRY:
        path = assets.resolve(layout)
        name = layout
    else:
        path = Path(layout)
        name = path.stem
        if not path.is_file():
            raise KeyError(f"unknown Pinball layout {str(layout)!r}: not a file and not one of {LAYOUTS}")
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"Pinball layout file {path} is not UTF-8 text; is it corrupt?") from None
    return parse_layout(text, name)


# ------------------------------------------------------------------------------------------------
# Geometry
# ------------------------------------------------------------------------------------------------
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


# ------------------------------------------------------------------------------------------------
# Physics
# ------------------------------------------------------------------------------------------------
def physics_step(layout: PinballLayout, state: np.ndarray, action: np.ndarray, *, max_speed: float = 2.0,
                 goal: tuple[float, float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One Pinball step for a batch (K&B 2009 physics, see the module docstring).

    Args:
        layout: the obstacles and ball radius.
        state: ``float [n, 4]`` ``(x, y, vx, vy)``.
        action: ``float [n, 2]`` ``(Δvx, Δvy)``, clipped to ``[-1, 1]``.
        max_speed: velocity clip after the impulse (rlpy: 2).
        goal: optional goal disk ``(x, y, radius)``; a ball entering it stops its step there.

    Returns:
        ``(next_state float64 [n, 4], reached_goal bool [n])``.
    """
    state = _rows("state", state, 4)
    act = np.clip(_rows("action", action, 2, n=len(state)), -MAX_ACTION, MAX_ACTION)
    checks.positive("max_speed", max_speed)
    goal = _check_goal(goal)
    pos, vel = state[:, :2].copy(), state[:, 2:].copy()
    vel = np.clip(vel + act / 5.0, -max_speed, max_speed)
    r = layout.ball_radius
    edge_dir = layout.edge_b - layout.edge_a
    edge_unit = edge_dir / np.linalg.norm(edge_dir, axis=1, keepdims=True)
    starts = layout.edge_starts
    active = np.ones(len(state), bool)
    for i in range(SUBSTEPS):
        pos = np.where(active[:, None], pos + vel * (r / SUBSTEPS), pos)
        closest, dist2 = _point_edge_closest(pos, layout)
        to_edge = closest - pos[:, None, :]
        dot = np.einsum("nek,nk->ne", to_edge, vel)
        cross = to_edge[..., 0] * vel[:, None, 1] - to_edge[..., 1] * vel[:, None, 0]
        angle = np.arctan2(np.abs(cross), dot)
        hit = (dist2 <= r * r) & (angle <= _TOWARDS) & active[:, None]
        per_obstacle = np.add.reduceat(hit.astype(np.int64), starts, axis=1)
        n_obstacles_hit = np.count_nonzero(per_obstacle, axis=1)
        single = n_obstacles_hit == 1
        one_edge = single & (per_obstacle.max(axis=1) == 1)
        negate = (n_obstacles_hit > 1) | (single & ~one_edge)
        if one_edge.any():
            e = edge_unit[np.argmax(hit[one_edge], axis=1)]
            v = vel[one_edge]
            vel[one_edge] = 2.0 * np.sum(v * e, axis=1, keepdims=True) * e - v
        vel[negate] = -vel[negate]
        if i == SUBSTEPS - 1:
            pos[single] += vel[single] * (r / SUBSTEPS)
        if goal is not None:
            reached = np.hypot(pos[:, 0] - goal[0], pos[:, 1] - goal[1]) < goal[2]
            active &= ~reached
    done = ~active
    vel[active] *= DRAG
    pos[active] = np.where(pos[active] > 1.0, 0.95, np.where(pos[active] < 0.0, 0.05, pos[active]))
    return np.concatenate([pos, vel], axis=1), done


# ------------------------------------------------------------------------------------------------
# Rendering
# ------------------------------------------------------------------------------------------------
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


# ------------------------------------------------------------------------------------------------
# Options
# ------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class PinballOptionConfig:
    """The four PID position options of §5.4 (defaults: abs-mdp ``create_position_options``).

    Attributes:
        step: distance each option moves the ball (1/15).
        tolerance: termination radius around the target (``None``: ``step / 4``).
        velocity_tolerance: if set, termination also needs ``‖v‖ ≤ velocity_tolerance``.
        max_steps: time limit in low-level steps (an option cut off there failed).
        kp_pos, ki_pos, kd_pos: PID gains on the position error.
        kp_vel, ki_vel: PI gains on the velocity error (target velocity 0).
        max_action: clip of the controller output.
    """

    step: float = 1.0 / 15.0
    tolerance: float | None = None
    velocity_tolerance: float | None = None
    max_steps: int = 100
    kp_pos: float = 100.0
    ki_pos: float = 1.0
    kd_pos: float = 0.0
    kp_vel: float = 5.0
    ki_vel: float = 0.01
    max_action: float = 0.99

    def __post_init__(self):
        checks.fields(self)
        for field in dataclasses.fields(self):
            if getattr(self, field.name) is not None:
                checks.finite(field.name, getattr(self, field.name))
        if not self.step > 0:
            raise ValueError(f"step must be > 0; got {self.step}")
        if not self.max_action > 0:
            raise ValueError(f"max_action must be > 0; got {self.max_action}")
        if self.tolerance is not None and not self.tolerance > 0:
            raise ValueError(f"tolerance must be > 0 or None; got {self.tolerance}")
        if self.velocity_tolerance is not None and not self.velocity_tolerance > 0:
            raise ValueError(f"velocity_tolerance must be > 0 or None; got {self.velocity_tolerance}")
        checks.positive_int("max_steps", self.max_steps)

    @property
    def tol(self) -> float:
        return self.step / 4.0 if self.tolerance is None else float(self.tolerance)


def _check_options(options, n_options: int = len(OPTION_NAMES)) -> np.ndarray:
    options = np.asarray(options)
    if options.dtype.kind not in "iu":
        raise ValueError(f"options must be integers in [0, {n_options}); got dtype {options.dtype}")
    if options.size and (options.min() < 0 or options.max() >= n_options):
        raise ValueError(f"options must lie in [0, {n_options}) ({', '.join(OPTION_NAMES)}); got "
                         f"values in [{options.min()}, {options.max()}]")
    return options.astype(np.int64)


def option_targets(states: np.ndarray, options: np.ndarray, config: PinballOptionConfig) -> np.ndarray:
    """Target positions ``p* = s[:2] + step · d_o``, ``[n, 2]``."""
    states = _rows("states", states, 2, exact=False)
    options = _check_options(options)
    if options.shape != (len(states),):
        raise ValueError(f"options must be int [n] = [{len(states)}] (one per state); got shape {options.shape}")
    return states[:, :2] + config.step * OPTION_DIRECTIONS[options]


def initiation(layout: PinballLayout, states: np.ndarray, config: PinballOptionConfig) -> np.ndarray:
    """Initiation sets ``I(s)``, ``bool [n, 4]``: the capsule from ``p`` to each option's target is free."""
    states = _rows("states", states, 2, exact=False)
    n = len(states)
    p0 = np.repeat(states[:, :2], len(OPTION_NAMES), axis=0)
    p1 = p0 + config.step * np.tile(OPTION_DIRECTIONS, (n, 1))
    return capsule_free(p0, p1, layout).reshape(n, len(OPTION_NAMES))


class _PID(NamedTuple):
    target: np.ndarray  # [n, 2]
    integral_pos: np.ndarray
    prev_error: np.ndarray
    integral_vel: np.ndarray


def _pid_init(targets: np.ndarray) -> _PID:
    zeros = np.zeros_like(targets)
    return _PID(targets, zeros, zeros.copy(), zeros.copy())


def _pid_act(pid: _PID, states: np.ndarray, config: PinballOptionConfig) -> tuple[np.ndarray, _PID]:
    """abs-mdp's continuous controller: ``u = PID(p* − p) + PI(0 − v)``, clipped (integral before use)."""
    error = pid.target - states[:, :2]
    integral = pid.integral_pos + error
    derivative = pid.prev_error - error
    error_v = -states[:, 2:]
    integral_v = pid.integral_vel + error_v
    u = (config.kp_pos * error + config.ki_pos * integral + config.kd_pos * derivative
         + config.kp_vel * error_v + config.ki_vel * integral_v)
    return np.clip(u, -config.max_action, config.max_action), _PID(pid.target, integral, error, integral_v)


def _option_done(states: np.ndarray, targets: np.ndarray, config: PinballOptionConfig) -> np.ndarray:
    done = np.hypot(*(states[:, :2] - targets).T) <= config.tol
    if config.velocity_tolerance is not None:
        done &= np.hypot(states[:, 2], states[:, 3]) <= config.velocity_tolerance
    return done


def step_reward(action: np.ndarray, *, thrust_cost: float, step_cost: float) -> np.ndarray:
    """Per-step reward ``-thrust_cost ‖clip(a)‖ − step_cost``, ``float64 [n]``."""
    a = np.clip(np.asarray(action, np.float64), -MAX_ACTION, MAX_ACTION)
    return -thrust_cost * np.linalg.norm(a, axis=1) - step_cost


def run_options(layout: PinballLayout, states: np.ndarray, options: np.ndarray, config: PinballOptionConfig, *,
                gamma: float = 0.99, max_speed: float = 2.0, thrust_cost: float = 5.0, step_cost: float = 0.0,
                goal: tuple[float, float, float] | None = None, goal_reward: float = 10_000.0) -> dict[str, np.ndarray]:
    """Run option ``options[i]`` from ``states[i]`` to termination, for a batch (no initiation check).

    Returns a dict with ``next_state float64 [n, 4]``, ``reward`` (``r^γ = Σ_{i<κ} γ^i r_i``),
    ``duration int64 [n]`` (``κ``), ``success bool [n]`` (target reached within ``max_steps``) and
    ``reached_goal bool [n]`` (the ball entered ``goal``; the option stops there).
    """
    states = _rows("states", states, 4).copy()
    targets = option_targets(states, options, config)
    if not 0.0 < gamma <= 1.0:
        raise ValueError(f"gamma must lie in (0, 1]; got {gamma}")
    for name, value in (("thrust_cost", thrust_cost), ("step_cost", step_cost), ("goal_reward", goal_reward)):
        checks.finite(name, value)
    pid = _pid_init(targets)
    n = len(states)
    running = np.ones(n, bool)
    reward, discount = np.zeros(n), np.ones(n)
    duration = np.zeros(n, np.int64)
    success, reached = np.zeros(n, bool), np.zeros(n, bool)
    for _ in range(config.max_steps):
        idx = np.flatnonzero(running)
        if not idx.size:
            break
        sub = pid._replace(**{f: getattr(pid, f)[idx] for f in pid._fields})
        action, sub = _pid_act(sub, states[idx], config)
        for f in pid._fields:
            getattr(pid, f)[idx] = getattr(sub, f)
        nxt, hit_goal = physics_step(layout, states[idx], action, max_speed=max_speed, goal=goal)
        r = np.where(hit_goal, goal_reward, step_reward(action, thrust_cost=thrust_cost, step_cost=step_cost))
        reward[idx] += discount[idx] * r
        discount[idx] *= gamma
        duration[idx] += 1
        states[idx] = nxt
        done = _option_done(nxt, targets[idx], config)
        success[idx] = done
        reached[idx] = hit_goal
        running[idx] = ~(done | hit_goal)
    return {"next_state": states, "reward": reward, "duration": duration, "success": success, "reached_goal": reached}


# ------------------------------------------------------------------------------------------------
# Gymnasium environment
# ------------------------------------------------------------------------------------------------
def _check_goal(goal) -> tuple[float, float, float] | None:
    if goal is None:
        return None
    g = tuple(float(v) for v in checks.finite("goal", goal).ravel())
    if len(g) != 3 or not g[2] > 0:
        raise ValueError(f"goal must be (x, y, radius) with radius > 0; got {goal!r}")
    return g  # type: ignore[return-value]


class Pinball(gym.Env):
    """Continuous-action Pinball with pixel observations (see the module docstring).

    Args:
        layout: asset name (:data:`LAYOUTS`), a ``.cfg`` path or a :class:`PinballLayout`.
        obs_size: side of the grayscale observation (32).
        noise_std: pixel noise (0.05).
        ball_min_px: smallest drawn ball radius in observation pixels (1.0).
        goal: ``(x, y, radius)`` goal disk, or ``None`` for the layout's own target.
        terminate_at_goal: end the episode when the ball enters the goal.
        max_steps: truncation (``truncated=True``) after this many steps.
        max_speed, thrust_cost, step_cost, goal_reward: physics and reward constants.
        options: :class:`PinballOptionConfig` used by :meth:`execute_option`.
        gamma: discount used for the option return of :meth:`execute_option`.
        render_mode: ``None`` or ``"rgb_array"`` (``render_size`` pixels).

    ``reset(options={"state": (x, y, vx, vy), "goal": (x, y, r)})`` sets the start / goal;
    otherwise the start is uniform over free space with zero velocity.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20}
    factor_names: ClassVar[tuple[str, ...]] = FACTOR_NAMES
    option_names: ClassVar[tuple[str, ...]] = OPTION_NAMES

    def __init__(self, layout: str | os.PathLike | PinballLayout = "pinball_simple_single", *, obs_size: int = 32,
                 noise_std: float = 0.05, ball_min_px: float = 1.0, goal=None, terminate_at_goal: bool = True,
                 max_steps: int = 1000, max_speed: float = 2.0, thrust_cost: float = 5.0, step_cost: float = 0.0,
                 goal_reward: float = 10_000.0, options: PinballOptionConfig | None = None, gamma: float = 0.99,
                 render_mode: str | None = None, render_size: int = 256):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array'; got {render_mode!r}")
        self.layout = load_layout(layout)
        self.obs_size = checks.positive_int("obs_size", obs_size)
        check_frame("obs_size", self.obs_size, self.obs_size, channels=1)
        self.noise_std = checks.non_negative("noise_std", noise_std)
        self.ball_min_px = checks.non_negative("ball_min_px", ball_min_px)
        self.goal = _check_goal(goal) if goal is not None else tuple(self.layout.target)
        self.terminate_at_goal = checks.flag("terminate_at_goal", terminate_at_goal)
        self.max_steps = checks.positive_int("max_steps", max_steps)
        for name, value in (("max_speed", max_speed), ("thrust_cost", thrust_cost), ("step_cost", step_cost),
                            ("goal_reward", goal_reward), ("gamma", gamma)):
            checks.finite(name, value)
        if not max_speed > 0:
            raise ValueError(f"max_speed must be > 0; got {max_speed}")
        self.max_speed = float(max_speed)
        self.thrust_cost, self.step_cost = float(thrust_cost), float(step_cost)
        self.goal_reward = float(goal_reward)
        if options is not None and not isinstance(options, PinballOptionConfig):
            raise TypeError(f"options must be a PinballOptionConfig; got {type(options).__name__}")
        self.option_config = options if options is not None else PinballOptionConfig()
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must lie in (0, 1]; got {gamma}")
        self.gamma = float(gamma)
        self.render_mode, self.render_size = render_mode, checks.positive_int("render_size", render_size)
        check_frame("render_size", self.render_size, self.render_size)
        self.action_space = gym.spaces.Box(-MAX_ACTION, MAX_ACTION, (2,), np.float32)
        self.observation_space = gym.spaces.Box(0.0, 1.0, (self.obs_size, self.obs_size), np.float32)
        self._state: np.ndarray | None = None
        self._t = 0

    # -- helpers ------------------------------------------------------------------------------
    def sample_free_states(self, rng: np.random.Generator, n: int, *, require_option: bool = True) -> np.ndarray:
        """``n`` exploring starts ``float64 [n, 4]``: uniform free positions, zero velocity (and, if
        ``require_option``, at least one option can be initiated there)."""
        n = checks.positive_int("n", n)
        out = np.empty((0, 4))
        for _ in range(1000):
            p = rng.uniform(0.0, 1.0, (max(2 * n, 64), 2))
            s = np.concatenate([p, np.zeros_like(p)], axis=1)
            ok = free_positions(p, self.layout)
            if require_option:
                ok &= initiation(self.layout, s, self.option_config).any(axis=1)
            out = np.concatenate([out, s[ok]])
            if len(out) >= n:
                return out[:n]
        raise RuntimeError(f"layout {self.layout.name!r} has (almost) no free space for the ball")

    def _obs(self) -> np.ndarray:
        return render_observations(self.np_random, self.layout, self._state[None], size=self.obs_size,
                                   noise_std=self.noise_std, ball_min_px=self.ball_min_px)[0]

    def _info(self) -> dict[str, Any]:
        return {"state": self._state.astype(np.float32),
                "initiation": initiation(self.layout, self._state[None], self.option_config)[0]}

    def _reached(self) -> bool:
        g = self.goal
        return bool(np.hypot(self._state[0] - g[0], self._state[1] - g[1]) < g[2])

    # -- Gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None):
        """Start an episode (``options``: ``"state"``, ``"goal"``); ``seed`` (an integer >= 0)
        reseeds the environment's generator.

        Raises:
            TypeError / ValueError: ``seed`` is not None nor an integer >= 0; an unknown option.
        """
        super().reset(seed=None if seed is None else checks.seed("seed", seed))
        options = dict(options or {})
        unknown = set(options) - {"state", "goal"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; expected 'state' and/or 'goal'")
        if "goal" in options:
            self.goal = _check_goal(options["goal"])
        if options.get("state") is not None:
            state = checks.finite("state", options["state"]).reshape(-1)
            if state.shape != (4,):
                raise ValueError(f"state must be (x, y, vx, vy); got {options['state']!r}")
            if not free_positions(state[None, :2], self.layout)[0]:
                raise ValueError(f"start position {tuple(state[:2])} overlaps an obstacle or leaves the board")
            self._state = state
        else:
            self._state = self.sample_free_states(self.np_random, 1)[0]
        self._t = 0
        return self._obs(), self._info()

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        action = checks.finite("action", action)
        if action.shape != (2,):
            raise ValueError(f"action must be a finite (Δvx, Δvy) pair in [-1, 1]^2; got {action!r}")
        nxt, hit = physics_step(self.layout, self._state[None], action[None], max_speed=self.max_speed, goal=self.goal)
        self._state = nxt[0]
        self._t += 1
        reward = self.goal_reward if hit[0] else float(step_reward(action[None], thrust_cost=self.thrust_cost,
                                                                   step_cost=self.step_cost)[0])
        terminated = bool(hit[0] and self.terminate_at_goal)
        truncated = bool(self._t >= self.max_steps and not terminated)
        return self._obs(), float(reward), terminated, truncated, self._info()

    def execute_option(self, option: int):
        """Run option ``option`` (an index into :data:`OPTION_NAMES`) to termination.

        Returns ``(obs, r^γ, terminated, truncated, info)`` with ``info`` holding ``state``,
        ``initiation``, ``duration`` (κ), ``success``, ``reached_goal`` and ``initiable`` (whether the
        option could be initiated at the start state; it is run regardless).

        Raises:
            ValueError: for an option index outside ``[0, 4)``.
        """
        if self._state is None:
            raise RuntimeError("call reset() before execute_option()")
        o = _check_options(np.array([option]))
        initiable = bool(initiation(self.layout, self._state[None], self.option_config)[0, o[0]])
        out = run_options(self.layout, self._state[None], o, self.option_config, gamma=self.gamma,
                          max_speed=self.max_speed, thrust_cost=self.thrust_cost, step_cost=self.step_cost,
                          goal=self.goal, goal_reward=self.goal_reward)
        self._state = out["next_state"][0]
        self._t += int(out["duration"][0])
        reached = bool(out["reached_goal"][0])
        terminated = reached and self.terminate_at_goal
        truncated = bool(self._t >= self.max_steps and not terminated)
        info = self._info()
        info.update(duration=int(out["duration"][0]), success=bool(out["success"][0]), reached_goal=reached,
                    initiable=initiable)
        return self._obs(), float(out["reward"][0]), terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; create the environment with "
                            "render_mode='rgb_array' to get frames")
            return None
        if self._state is None:
            raise RuntimeError("call reset() before render()")
        return render_picture(self.layout, self._state, size=self.render_size, goal=self.goal)

    @property
    def state(self) -> np.ndarray:
        """The current ``(x, y, vx, vy)`` as ``float32 [4]``."""
        if self._state is None:
            raise RuntimeError("call reset() first")
        return self._state.astype(np.float32)


def make_pinball(layout: str | os.PathLike | PinballLayout = "pinball_simple_single", **kwargs: Any) -> Pinball:
    """Build a :class:`Pinball` environment (``kwargs`` as in its constructor)."""
    return Pinball(layout, **kwargs)


# ------------------------------------------------------------------------------------------------
# Option-data collection
# ------------------------------------------------------------------------------------------------
def collect_pinball_options(n_options_executed: int, *, seed: int, layout: str | PinballLayout = "pinball_simple_single",
                            episode_length: int = 32, n_envs: int = 256, obs_size: int = 32, noise_std: float = 0.05,
                            gamma: float = 0.99, options: PinballOptionConfig | None = None, max_speed: float = 2.0,
                            thrust_cost: float = 5.0, step_cost: float = 0.0, cache: bool = False,
                            cache_root: str | os.PathLike | None = None) -> OptionTransitions:
    """Collect ``n_options_executed`` option transitions with a random executable option at each decision.

    ``n_envs`` episodes run side by side, each for ``episode_length`` decisions from an exploring
    start (uniform free position, zero velocity). At each decision the option is drawn uniformly among
    those whose initiation set contains the current state; an episode with no executable option ends
    early. Options of different slots start and stop asynchronously (one vectorised physics call per
    low-level step). No goal is set, so the reward is the option cost ``r^γ``.

    Args:
        n_options_executed: number of rows ``N``.
        seed: every random draw (starts, option choices, pixel noise) comes from it.
        cache: store/load the arrays with :func:`actlib.data.cached_dataset` (key: all arguments).

    Returns:
        :class:`OptionTransitions`, episode-major (rows sorted by episode, then time); within an
        episode ``next_obs[t] == obs[t + 1]`` (same noisy image).
    """
    n = checks.positive_int("n_options_executed", n_options_executed)
    checks.integer("seed", seed)
    if options is not None and not isinstance(options, PinballOptionConfig):
        raise TypeError(f"options must be a PinballOptionConfig; got {type(options).__name__}")
    config = options if options is not None else PinballOptionConfig()
    kwargs = dict(layout=layout, episode_length=episode_length, n_envs=n_envs, obs_size=obs_size, noise_std=noise_std,
                  gamma=gamma, options=config, max_speed=max_speed, thrust_cost=thrust_cost, step_cost=step_cost)
    if cache:
        from actlib.data import cached_dataset

        if not isinstance(layout, str):
            raise ValueError("cache=True needs the layout given by name")
        key = {"n": n, "seed": int(seed), **{k: v for k, v in kwargs.items() if k != "options"},
               "options": dataclasses.asdict(config)}
        arrays = cached_dataset("pinball_options", key, lambda: _collect(n, int(seed), **kwargs).to_arrays(),
                                root=cache_root)
        return OptionTransitions.from_arrays(arrays)
    return _collect(n, int(seed), **kwargs)


def _collect(n: int, seed: int, *, layout, episode_length: int, n_envs: int, obs_size: int, noise_std: float,
             gamma: float, options: PinballOptionConfig, max_speed: float, thrust_cost: float,
             step_cost: float) -> OptionTransitions:
    env = Pinball(layout, obs_size=obs_size, noise_std=noise_std, options=options, max_speed=max_speed,
                  thrust_cost=thrust_cost, step_cost=step_cost, gamma=gamma)
    lay, cfg = env.layout, options
    length = checks.positive_int("episode_length", episode_length)
    m = min(checks.positive_int("n_envs", n_envs), -(-n // length))
    # per row: obs and next_obs (float32 [obs_size, obs_size]) and the rest (under 128 bytes), held
    # three times (the rows, their concatenation, the episode-major copy)
    checks.allocation(f"n_options_executed={n} with obs_size={obs_size}", 3 * n * (8 * obs_size**2 + 128),
                      what="the collected rows, about 3 * (8 * obs_size**2 + 128) bytes each")
    rng = np.random.default_rng(seed)

    def render(s):
        return render_observations(rng, lay, s, size=obs_size, noise_std=noise_std, ball_min_px=env.ball_min_px)

    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "next_obs", "state", "next_state", "option", "reward",
                                                          "duration", "initiation", "next_initiation", "success",
                                                          "episode", "t")}
    state = env.sample_free_states(rng, m)
    obs = render(state)
    init = initiation(lay, state, cfg)
    episode = np.arange(m)
    t_in_episode = np.zeros(m, np.int64)
    next_episode = m
    option = np.empty(m, np.int64)
    targets = np.empty((m, 2))
    pid = _pid_init(np.zeros((m, 2)))
    start_state, start_obs, start_init = state.copy(), obs.copy(), init.copy()
    reward, discount, duration = np.zeros(m), np.ones(m), np.zeros(m, np.int64)
    n_rows = 0

    def choose(idx):
        """Start a new option in slots ``idx`` (their current state is the decision state)."""
        probs = init[idx] / init[idx].sum(axis=1, keepdims=True)
        u = rng.uniform(size=(len(idx), 1))
        option[idx] = np.minimum((u > np.cumsum(probs, axis=1)).sum(axis=1), len(OPTION_NAMES) - 1)
        targets[idx] = option_targets(state[idx], option[idx], cfg)
        for f, v in zip(pid._fields, _pid_init(targets[idx]), strict=True):
            getattr(pid, f)[idx] = v
        start_state[idx], start_obs[idx], start_init[idx] = state[idx], obs[idx], init[idx]
        reward[idx], discount[idx], duration[idx] = 0.0, 1.0, 0

    def restart(idx):
        nonlocal next_episode
        fresh = env.sample_free_states(rng, len(idx))
        state[idx] = fresh
        obs[idx] = render(fresh)
        init[idx] = initiation(lay, fresh, cfg)
        episode[idx] = next_episode + np.arange(len(idx))
        next_episode += len(idx)
        t_in_episode[idx] = 0

    choose(np.arange(m))
    while n_rows < n:
        action, pid_new = _pid_act(pid, state, cfg)
        pid = pid_new
        nxt, _ = physics_step(lay, state, action, max_speed=max_speed)
        reward += discount * step_reward(action, thrust_cost=thrust_cost, step_cost=step_cost)
        discount *= gamma
        duration += 1
        state = nxt
        success = _option_done(state, targets, cfg)
        ended = np.flatnonzero(success | (duration >= cfg.max_steps))
        if not ended.size:
            continue
        obs[ended] = render(state[ended])
        init[ended] = initiation(lay, state[ended], cfg)
        for key, value in (("obs", start_obs[ended]), ("next_obs", obs[ended]), ("state", start_state[ended]),
                           ("next_state", state[ended]), ("option", option[ended]), ("reward", reward[ended]),
                           ("duration", duration[ended]), ("initiation", start_init[ended]),
                           ("next_initiation", init[ended]), ("success", success[ended]),
                           ("episode", episode[ended]), ("t", t_in_episode[ended])):
            rows[key].append(value.copy())
        n_rows += len(ended)
        t_in_episode[ended] += 1
        finished = ended[(t_in_episode[ended] >= length) | ~init[ended].any(axis=1)]
        if finished.size:
            restart(finished)
            stuck = finished[~init[finished].any(axis=1)]
            assert not stuck.size  # sample_free_states guarantees an executable option
        choose(ended)
    cols = {k: np.concatenate(v) for k, v in rows.items()}
    order = np.lexsort((cols["t"], cols["episode"]))[:n]
    _, episode_index = np.unique(cols["episode"][order], return_inverse=True)
    return OptionTransitions(
        obs=cols["obs"][order], next_obs=cols["next_obs"][order],
        state=cols["state"][order].astype(np.float32), next_state=cols["next_state"][order].astype(np.float32),
        option=cols["option"][order].astype(np.int32), reward=cols["reward"][order].astype(np.float32),
        duration=cols["duration"][order].astype(np.int32), initiation=cols["initiation"][order],
        next_initiation=cols["next_initiation"][order], success=cols["success"][order],
        episode=episode_index.astype(np.int32), gamma=float(gamma), factor_names=FACTOR_NAMES,
        option_names=OPTION_NAMES)


# ------------------------------------------------------------------------------------------------
# Option-level environments (the ground MDP of Def. 5.2.1 for option-level agents such as DDQN)
# ------------------------------------------------------------------------------------------------
class PinballOptionEnv(Pinball):
    """:class:`Pinball` whose actions are the four options: ``step(o)`` is :meth:`Pinball.execute_option`.

    ``Discrete(4)`` actions; ``info["action_mask"]`` (= ``info["initiation"]``) on ``reset`` and
    ``step`` and ``info["duration"]`` on ``step``, as :class:`actlib.ddqn.GymBatch` expects.
    ``max_steps`` still counts low-level steps. Same constructor arguments as :class:`Pinball`.
    """

    def __init__(self, layout: str | os.PathLike | PinballLayout = "pinball_simple_single", **kwargs: Any):
        super().__init__(layout, **kwargs)
        self.action_space = gym.spaces.Discrete(len(OPTION_NAMES))

    def _info(self) -> dict[str, Any]:
        info = super()._info()
        info["action_mask"] = info["initiation"]
        return info

    def step(self, action):
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        return self.execute_option(checks.index("action", action, len(OPTION_NAMES), note="an option index"))


class PinballOptionBatch:
    """``n_envs`` option-level Pinball episodes at once, with the batch protocol of :func:`actlib.ddqn.train_ddqn`.

    ``reset(seed) -> (obs float32 [B, d], mask bool [B, 4])`` and ``step(options int [B]) -> BatchStep``
    (:class:`actlib.envs.options.BatchStep`); an episode ends when the ball enters ``goal`` (terminated) or
    after ``max_options`` options (truncated), and restarts from an exploring start. Observations are
    the flattened noisy pixels (``observation="pixels"``, ``d = obs_size²``) or the state
    (``"state"``, ``d = 4``). Rewards are option returns ``r^γ`` with ``goal_reward`` on entering the goal.
    """

    def __init__(self, goal, *, layout: str | PinballLayout = "pinball_simple_single", n_envs: int = 32,
                 max_options: int = 50, observation: str = "pixels", obs_size: int = 32, noise_std: float = 0.05,
                 gamma: float = 0.99, goal_reward: float = 10_000.0, thrust_cost: float = 5.0, step_cost: float = 0.0,
                 options: PinballOptionConfig | None = None, max_speed: float = 2.0):
        if observation not in ("pixels", "state"):
            raise ValueError(f"observation must be 'pixels' or 'state'; got {observation!r}")
        self.env = Pinball(layout, obs_size=obs_size, noise_std=noise_std, goal=goal, options=options, gamma=gamma,
                           thrust_cost=thrust_cost, step_cost=step_cost, goal_reward=goal_reward, max_speed=max_speed)
        self.n_envs, self.max_options = checks.positive_int("n_envs", n_envs), checks.positive_int("max_options", max_options)
        self.observation = observation
        self.n_options = len(OPTION_NAMES)
        self.obs_dim = obs_size * obs_size if observation == "pixels" else 4
        self._rng = np.random.default_rng(0)

    def _observe(self, states: np.ndarray) -> np.ndarray:
        if self.observation == "state":
            return states.astype(np.float32)
        e = self.env
        return render_observations(self._rng, e.layout, states, size=e.obs_size, noise_std=e.noise_std,
                                   ball_min_px=e.ball_min_px).reshape(len(states), -1)

    def _starts(self, n: int) -> np.ndarray:
        g = self.env.goal
        out = np.empty((0, 4))
        while len(out) < n:  # never start inside the goal
            s = self.env.sample_free_states(self._rng, n)
            out = np.concatenate([out, s[np.hypot(s[:, 0] - g[0], s[:, 1] - g[1]) >= g[2]]])
        return out[:n]

    def reset(self, seed: int):
        self._rng = np.random.default_rng(seed)
        self._state = self._starts(self.n_envs)
        self._count = np.zeros(self.n_envs, np.int64)
        return self._observe(self._state), initiation(self.env.layout, self._state, self.env.option_config)

    def step(self, options):
        e = self.env
        options = _check_options(np.asarray(options))
        if options.shape != (self.n_envs,):
            raise ValueError(f"options must be int [{self.n_envs}]; got shape {options.shape}")
        out = run_options(e.layout, self._state, options, e.option_config, gamma=e.gamma, max_speed=e.max_speed,
                          thrust_cost=e.thrust_cost, step_cost=e.step_cost, goal=e.goal, goal_reward=e.goal_reward)
        self._state = out["next_state"]
        self._count += 1
        terminated = out["reached_goal"]
        truncated = (self._count >= self.max_options) & ~terminated
        next_obs = self._observe(self._state)
        next_mask = initiation(e.layout, self._state, e.option_config)
        obs, mask = next_obs.copy(), next_mask.copy()
        ended = np.flatnonzero(terminated | truncated)
        if ended.size:
            fresh = self._starts(ended.size)
            self._state[ended] = fresh
            self._count[ended] = 0
            obs[ended] = self._observe(fresh)
            mask[ended] = initiation(e.layout, fresh, e.option_config)
        return BatchStep(next_obs, out["reward"].astype(np.float32), out["duration"].astype(np.float32),
                         terminated.astype(bool), truncated, next_mask, obs, mask)
