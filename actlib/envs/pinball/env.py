"""The Pinball Gymnasium environments: the step-level :class:`Pinball` and the option-level
:class:`PinballOptionEnv` and :class:`PinballOptionBatch`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from actlib import checks
from actlib.envs._base import check_frame
from actlib.envs.options import BatchStep
from actlib.envs.pinball.geometry import free_positions
from actlib.envs.pinball.layout import FACTOR_NAMES, PinballLayout, load_layout
from actlib.envs.pinball.options import (
    OPTION_NAMES,
    PinballOptionConfig,
    _check_options,
    initiation,
    run_options,
    step_reward,
)
from actlib.envs.pinball.physics import MAX_ACTION, _check_goal, physics_step
from actlib.envs.pinball.render import render_observations, render_picture

__all__ = ["Pinball", "PinballOptionEnv", "PinballOptionBatch", "make_pinball"]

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
