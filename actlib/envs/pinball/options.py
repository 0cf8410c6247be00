"""Pinball options (§5.3-§5.4): four PID position controllers, their targets, geometric initiation
sets and their execution.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from actlib import checks
from actlib.envs.pinball.geometry import _rows, capsule_free
from actlib.envs.pinball.layout import PinballLayout
from actlib.envs.pinball.physics import MAX_ACTION, physics_step

__all__ = [
    "step_reward", "PinballOptionConfig", "initiation", "option_targets", "run_options",
    "OPTION_NAMES",
]

OPTION_NAMES = ("+x", "-x", "+y", "-y")
OPTION_DIRECTIONS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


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
