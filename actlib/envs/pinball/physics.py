"""Pinball physics (K&B 2009, as published): one vectorised step with impulse, 20 sub-steps of
collision tests, drag and the goal disk.
"""

from __future__ import annotations

import numpy as np

from actlib import checks
from actlib.envs.pinball.geometry import _point_edge_closest, _rows
from actlib.envs.pinball.layout import PinballLayout

__all__ = ["physics_step"]

DRAG = 0.995
SUBSTEPS = 20
MAX_ACTION = 1.0
_TOWARDS = np.pi / 1.99  # K&B: an edge within reach is hit only if the ball moves (almost) towards it


def _check_goal(goal) -> tuple[float, float, float] | None:
    if goal is None:
        return None
    g = tuple(float(v) for v in checks.finite("goal", goal).ravel())
    if len(g) != 3 or not g[2] > 0:
        raise ValueError(f"goal must be (x, y, radius) with radius > 0; got {goal!r}")
    return g  # type: ignore[return-value]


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
