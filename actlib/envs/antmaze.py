"""Antmaze with eight directional TD3 options (thesis §5.4), on OGBench's ``antmaze-medium-v0``.

Ground environment: OGBench's MuJoCo ant in the medium maze (the D4RL "Medium Play" layout of
§5.4), built locally with ``gymnasium.make("antmaze-medium-v0", terminate_at_goal=False)`` (no
dataset download). We drive its MuJoCo model directly (``do_simulation`` with OGBench's
``frame_skip = 5``), so OGBench's own task sampling and goal bookkeeping are not used. The state and
observation is OGBench's 29-d vector ``[qpos (15): x, y, z, torso quaternion, 8 joint angles;
qvel (14)]``; the maze position ``(x, y)`` is its first two entries (:func:`maze_xy`).

Options: "move by ``distance = 1.0`` along one of the 8 compass directions" (diagonals not
normalised, as in rafarodsa/abs-mdp ``create_options.py``). An option started at ``s0`` sets the
absolute goal ``g = s0[:2] + distance · d`` and runs the TD3 low-level actor (asset
``antmaze_td3_actor``) on ``x = [obs (29), g_x, g_y]``:
``a = tanh(W3 relu(W2 relu(W1 x + b1) + b2) + b3)`` (Eq. of the data README; the action is used
unchanged: OGBench gear 30, ctrl range ±1). It succeeds when ``‖xy − g‖ ≤ tolerance = 0.5`` and fails
when it has run ``max_steps = 100`` steps or the ant turned upside down (torso up-axis ``z < 0``),
which also ends the episode.

Initiation sets are labelled by execution (as abs-mdp did to train its ground-truth initiation
classifier): from a decision state ``s`` every option is run from a snapshot of the full MuJoCo state
and ``I(s)[o]`` records whether it succeeded. The collector then executes one of the successful
options, reusing its probe run as the transition (MuJoCo is deterministic, so nothing is
simulated twice).

Reward: ``step_reward`` (default ``-1``) per low-level step; an option's return is
``r^γ = Σ_{i<κ} γ^i r_i``. :class:`AntmazeOptionEnv` adds a planner-set goal disk with
``goal_reward`` and ``terminate_at_goal``.

Exploring starts: a position uniform over the free floor at least ``start_margin`` (0.75) from any
wall block, with OGBench's reset noise on the joints (uniform ±0.1 on qpos, 0.1·N(0, 1) on qvel).

Usage::

    from actlib.envs.antmaze import AntmazeOptionEnv, collect_antmaze_options
    env = AntmazeOptionEnv()
    obs, info = env.reset(seed=0)
    obs, r_gamma, terminated, truncated, info = env.step(0)   # option "+x"
    data = collect_antmaze_options(200, seed=0)                # OptionTransitions, 29-d states
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Mapping
from typing import Any, ClassVar, NamedTuple

import gymnasium as gym
import numpy as np

from actlib import checks
from actlib.envs.options import BatchStep, OptionTransitions

__all__ = ["TD3Actor", "load_td3_actor", "actor_forward", "AntmazeConfig", "Antmaze", "AntmazeOptionEnv",
           "AntmazeOptionBatch", "maze_goals", "in_goal", "collect_antmaze_options", "maze_xy", "OPTION_NAMES",
           "OPTION_DIRECTIONS", "FACTOR_NAMES"]

ENV_ID = "antmaze-medium-v0"
OPTION_NAMES = ("+x", "+y", "-x", "-y", "+x+y", "-x-y", "+x-y", "-x+y")
OPTION_DIRECTIONS = np.array([[1, 0], [0, 1], [-1, 0], [0, -1], [1, 1], [-1, -1], [1, -1], [-1, 1]], np.float64)
_JOINTS = ("hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3", "hip_4", "ankle_4")
FACTOR_NAMES = (("x", "y", "z", "qw", "qx", "qy", "qz") + _JOINTS
                + ("vx", "vy", "vz", "wx", "wy", "wz") + tuple(f"d_{j}" for j in _JOINTS))


# ------------------------------------------------------------------------------------------------
# The TD3 low-level actor
# ------------------------------------------------------------------------------------------------
class TD3Actor(NamedTuple):
    """Weights of the TD3 actor in PyTorch ``(out, in)`` layout: ``w1 [256, 31]``, ``w2 [256, 256]``, ``w3 [8, 256]``.

    The file's float32 values are held exactly as float64, so that the forward pass does not depend on
    the batch size through float32 BLAS rounding.
    """

    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: np.ndarray
    w3: np.ndarray
    b3: np.ndarray


_ACTOR_SHAPES = {"l1_weight": (256, 31), "l1_bias": (256,), "l2_weight": (256, 256), "l2_bias": (256,),
                 "l3_weight": (8, 256), "l3_bias": (8,)}


def load_td3_actor(path: str | os.PathLike | None = None) -> TD3Actor:
    """Load the actor from ``path`` or from the asset ``antmaze_td3_actor`` (sha256-verified).

    Raises:
        FileNotFoundError: the asset is missing (the message says where to put it and where it comes from).
        ValueError: the file lacks an array or has a wrong shape.
    """
    from actlib import assets
    from actlib._io import load_npz

    if path is None:
        try:
            path = assets.resolve("antmaze_td3_actor", download=False)
        except FileNotFoundError as error:
            raise FileNotFoundError(f"The Antmaze options need the TD3 low-level actor. {error}") from None
    arrays = load_npz(path)
    for key, shape in _ACTOR_SHAPES.items():
        if key not in arrays or arrays[key].shape != shape:
            got = arrays[key].shape if key in arrays else "missing"
            raise ValueError(f"TD3 actor file {path}: array {key!r} must have shape {shape}; got {got}")
    return TD3Actor(*(np.asarray(arrays[k], np.float32).astype(np.float64) for k in _ACTOR_SHAPES))


def actor_forward(actor: TD3Actor, obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """``a = tanh(W3 relu(W2 relu(W1 x + b1) + b2) + b3)`` with ``x = [obs, goal]``.

    Args:
        obs: ``[n, 29]`` (or ``[29]``) ant observations.
        goal: ``[n, 2]`` (or ``[2]``) absolute goal positions.

    Returns:
        ``float32 [n, 8]`` (or ``[8]``) actions in ``(-1, 1)``.
    """
    obs, goal = checks.finite("obs", obs, dtype=np.float32), checks.finite("goal", goal, dtype=np.float32)  # x is float32
    single = obs.ndim == 1
    if obs.shape[-1:] != (29,) or goal.shape[-1:] != (2,) or obs.ndim not in (1, 2) or obs.shape[:-1] != goal.shape[:-1]:
        raise ValueError(f"actor input must be [obs (29), goal (2)] for one or n states: obs [n, 29] and goal [n, 2] "
                         f"(or [29] and [2]); got obs {obs.shape}, goal {goal.shape}")
    x = np.concatenate([np.atleast_2d(obs), np.atleast_2d(goal)], axis=1).astype(np.float64)
    h = np.maximum(x @ actor.w1.T + actor.b1, 0.0)
    h = np.maximum(h @ actor.w2.T + actor.b2, 0.0)
    a = np.tanh(h @ actor.w3.T + actor.b3).astype(np.float32)
    return a[0] if single else a


def maze_xy(states: np.ndarray) -> np.ndarray:
    """The maze position ``(x, y)`` of 29-d ant states ``[n, 29]`` (their first two entries)."""
    states = checks.finite("states", states)
    if states.shape[-1:] != (29,):
        raise ValueError(f"ant states are 29-d; got shape {states.shape}")
    return states[..., :2]


def upside_down(qpos: np.ndarray) -> bool:
    """Whether the torso's up axis points down: ``R_zz = 1 − 2 (qx² + qy²) / |q|² < 0``."""
    qpos = checks.finite("qpos", qpos)
    if qpos.ndim != 1 or qpos.size < 7:
        raise ValueError(f"qpos must be [>= 7] (x, y, z, then the torso quaternion); got shape {qpos.shape}")
    q = qpos[3:7]
    if not q @ q > 0:
        raise ValueError("qpos holds a zero torso quaternion (entries 3:7), which has no orientation")
    return bool(1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2) / (q @ q) < 0.0)


# ------------------------------------------------------------------------------------------------
# Options on the OGBench ant
# ------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class AntmazeConfig:
    """Option and reward constants (defaults: abs-mdp ``create_options.py`` and the data README).

    Attributes:
        distance: how far an option moves the ant along its direction (1.0).
        tolerance: success radius around the option's goal (0.5).
        max_steps: option time limit in low-level steps (100).
        step_reward: ground reward per low-level step (-1).
        start_margin: exploring starts keep this distance from every wall block (0.75).
        gamma: discount of the option return.
    """

    distance: float = 1.0
    tolerance: float = 0.5
    max_steps: int = 100
    step_reward: float = -1.0
    start_margin: float = 0.75
    gamma: float = 0.99

    def __post_init__(self):
        checks.fields(self)
        for field in dataclasses.fields(self):
            checks.finite(field.name, getattr(self, field.name))
        for name in ("distance", "tolerance"):
            checks.positive(name, getattr(self, name))
        checks.positive_int("max_steps", self.max_steps)
        checks.real("gamma", self.gamma, low=0.0, high=1.0, low_open=True)
        checks.non_negative("start_margin", self.start_margin)


def _check_goal(goal) -> tuple[float, float, float]:
    g = tuple(float(v) for v in checks.finite("goal", goal).ravel())
    if len(g) != 3 or not g[2] > 0:
        raise ValueError(f"goal must be (x, y, radius) with radius > 0; got {goal!r}")
    return g  # type: ignore[return-value]


class OptionOutcome(NamedTuple):
    """What one option execution did (``reward`` is ``r^γ``; ``flipped``: the ant ended upside down)."""

    next_obs: np.ndarray
    reward: float
    duration: int
    success: bool
    flipped: bool
    reached_goal: bool


def _make_ogbench(env_id: str):
    try:
        import ogbench  # noqa: F401  (registers the OGBench environments)
    except ImportError as error:
        raise ImportError("the Antmaze environment needs the 'ogbench' package (pip install ogbench)") from error
    saved = np.random.get_state()  # OGBench's reset draws from the global numpy generator
    try:
        env = gym.make(env_id, terminate_at_goal=False).unwrapped
        env.reset(seed=0, options={"task_id": 1})
    finally:
        np.random.set_state(saved)
    return env


class Antmaze:
    """The ant in the medium maze with the 8 directional options (see the module docstring).

    Args:
        config: :class:`AntmazeConfig`.
        actor: a :class:`TD3Actor` (default: :func:`load_td3_actor`).
        env_id: the OGBench environment id.
    """

    def __init__(self, config: AntmazeConfig | None = None, *, actor: TD3Actor | None = None, env_id: str = ENV_ID):
        import mujoco

        if config is not None and not isinstance(config, AntmazeConfig):
            raise TypeError(f"config must be an AntmazeConfig; got {type(config).__name__}")
        self.config = config if config is not None else AntmazeConfig()
        self.actor = actor if actor is not None else load_td3_actor()
        self.env = _make_ogbench(env_id)
        self._mujoco = mujoco
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._snapshot_size = mujoco.mj_stateSize(self.env.model, self._spec)
        maze = np.asarray(self.env.maze_map)
        unit = float(self.env._maze_unit)
        ij = np.argwhere(maze == 1)
        centres = np.stack([ij[:, 1] * unit - self.env._offset_x, ij[:, 0] * unit - self.env._offset_y], axis=1)
        self.walls = np.concatenate([centres - unit / 2, centres + unit / 2], axis=1)  # [W, 4] x0 y0 x1 y1
        self.bounds = (self.walls[:, 0].min(), self.walls[:, 1].min(), self.walls[:, 2].max(), self.walls[:, 3].max())

    # -- MuJoCo state --------------------------------------------------------------------------
    def observe(self) -> np.ndarray:
        """The current 29-d observation ``float64 [29]``."""
        return self.env.get_ob()

    def snapshot(self) -> np.ndarray:
        out = np.empty(self._snapshot_size)
        self._mujoco.mj_getState(self.env.model, self.env.data, out, self._spec)
        return out

    def restore(self, snapshot: np.ndarray) -> None:
        self._mujoco.mj_setState(self.env.model, self.env.data, snapshot, self._spec)
        self._mujoco.mj_forward(self.env.model, self.env.data)

    def wall_distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance ``[n]`` from points ``xy [n, 2]`` to the nearest wall block (0 inside one)."""
        xy = np.atleast_2d(checks.finite("xy", xy))
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"xy must be [2] or [n, 2]; got shape {np.shape(xy)}")
        dx = np.maximum(np.maximum(self.walls[None, :, 0] - xy[:, None, 0], xy[:, None, 0] - self.walls[None, :, 2]), 0)
        dy = np.maximum(np.maximum(self.walls[None, :, 1] - xy[:, None, 1], xy[:, None, 1] - self.walls[None, :, 3]), 0)
        return np.hypot(dx, dy).min(axis=1)

    def reset(self, rng: np.random.Generator, xy: np.ndarray | None = None) -> np.ndarray:
        """Exploring start (or the given ``xy``) with OGBench's joint noise; returns the observation."""
        env = self.env
        if xy is None:
            x0, y0, x1, y1 = self.bounds
            for _ in range(10_000):
                cand = rng.uniform((x0, y0), (x1, y1))
                if self.wall_distance(cand)[0] >= self.config.start_margin:
                    xy = cand
                    break
            else:  # pragma: no cover - the medium maze has plenty of free floor
                raise RuntimeError("no free start position found")
        else:
            xy = checks.finite("xy", xy).reshape(-1)
            x0, y0, x1, y1 = self.bounds
            if xy.shape != (2,) or not (x0 < xy[0] < x1 and y0 < xy[1] < y1) or self.wall_distance(xy)[0] <= 0:
                raise ValueError(f"xy must be a maze position (x, y) on the free floor, inside ({x0}, {y0})-({x1}, {y1}) "
                                 f"and outside every wall block; got {xy.tolist()}")
        qpos = env.init_qpos + rng.uniform(-0.1, 0.1, env.model.nq)
        qvel = env.init_qvel + 0.1 * rng.standard_normal(env.model.nv)
        qpos[:2] = xy
        env.set_state(qpos, qvel)
        return self.observe()

    # -- options -------------------------------------------------------------------------------
    def run_option(self, option: int, *, goal: tuple[float, float, float] | None = None,
                   goal_reward: float = 0.0) -> OptionOutcome:
        """Execute ``option`` from the current MuJoCo state (no initiation check).

        ``goal``: optional planner goal disk ``(x, y, radius)``; entering it stops the option and adds
        ``γ^i goal_reward``.
        """
        if isinstance(option, np.ndarray) and option.shape == () and option.dtype.kind in "iu":
            option = option.item()
        goal = None if goal is None else _check_goal(goal)
        checks.finite("goal_reward", goal_reward)
        option = checks.index("option", option, len(OPTION_NAMES), note=", ".join(OPTION_NAMES))
        cfg, env = self.config, self.env
        obs = self.observe()
        target = obs[:2] + cfg.distance * OPTION_DIRECTIONS[int(option)]
        reward, discount = 0.0, 1.0
        success = flipped = reached = False
        k = 0
        while k < cfg.max_steps:
            env.do_simulation(actor_forward(self.actor, obs, target), env.frame_skip)
            obs = self.observe()
            k += 1
            reward += discount * cfg.step_reward
            if goal is not None and np.hypot(obs[0] - goal[0], obs[1] - goal[1]) <= goal[2]:
                reward += discount * goal_reward
                reached = True
            discount *= cfg.gamma
            success = bool(np.hypot(*(obs[:2] - target)) <= cfg.tolerance)
            flipped = upside_down(obs)
            if success or flipped or reached:
                break
        return OptionOutcome(obs, float(reward), k, success and not flipped, flipped, reached)

    def probe(self) -> tuple[list[OptionOutcome], list[np.ndarray]]:
        """Run every option from the current state (restoring it in between): outcomes and end snapshots.

        Leaves the simulator in the start state.
        """
        start = self.snapshot()
        outcomes, ends = [], []
        for o in range(len(OPTION_NAMES)):
            self.restore(start)
            outcomes.append(self.run_option(o))
            ends.append(self.snapshot())
        self.restore(start)
        return outcomes, ends


class AntmazeOptionEnv(gym.Env):
    """Option-level Gymnasium environment: ``step(o)`` runs option ``o`` of :class:`Antmaze` to termination.

    ``Discrete(8)`` actions (the options of :data:`OPTION_NAMES`); observations ``float32 [29]``;
    reward ``r^γ`` (plus ``γ^i goal_reward`` on entering the goal disk); ``terminated`` when the
    ant turns upside down or, with ``terminate_at_goal``, reaches ``goal = (x, y, radius)``;
    ``truncated`` after ``max_options`` options. ``info``: ``state`` (= obs), ``xy``, ``duration``,
    ``success``, ``initiation`` (``bool [8]``, by probing every option; only with
    ``probe_initiation=True``, it costs 8 option runs per step) and ``action_mask`` (the initiation
    when probed, else all True), so that :class:`actlib.ddqn.GymBatch` can drive it.
    ``reset(options={"xy": (x, y), "goal": (x, y, r)})`` sets the start / goal.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}
    factor_names: ClassVar[tuple[str, ...]] = FACTOR_NAMES
    option_names: ClassVar[tuple[str, ...]] = OPTION_NAMES

    def __init__(self, config: AntmazeConfig | None = None, *, goal=None, goal_reward: float = 0.0,
                 terminate_at_goal: bool = True, max_options: int = 100, probe_initiation: bool = False,
                 actor: TD3Actor | None = None):
        self.goal = None if goal is None else _check_goal(goal)
        self.goal_reward = float(checks.finite("goal_reward", goal_reward))
        self.ant = Antmaze(config, actor=actor)
        self.terminate_at_goal = checks.flag("terminate_at_goal", terminate_at_goal)
        self.max_options = checks.positive_int("max_options", max_options)
        self.probe_initiation = checks.flag("probe_initiation", probe_initiation)
        self.action_space = gym.spaces.Discrete(len(OPTION_NAMES))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (29,), np.float32)
        self._t = 0

    def _info(self, obs: np.ndarray) -> dict[str, Any]:
        info = {"state": obs.astype(np.float32), "xy": obs[:2].astype(np.float32)}
        if self.probe_initiation:
            outcomes, _ = self.ant.probe()
            info["initiation"] = np.array([o.success for o in outcomes])
        info["action_mask"] = info.get("initiation", np.ones(len(OPTION_NAMES), bool))
        return info

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None):
        """Start an episode (``options``: ``"xy"``, ``"goal"``); ``seed`` (an integer >= 0)
        reseeds the environment's generator.

        Raises:
            TypeError / ValueError: ``seed`` is not None nor an integer >= 0; an unknown option.
        """
        super().reset(seed=None if seed is None else checks.seed("seed", seed))
        options = dict(options or {})
        if set(options) - {"xy", "goal"}:
            raise ValueError(f"unknown reset options {sorted(set(options) - {'xy', 'goal'})}; expected 'xy', 'goal'")
        if "goal" in options:
            self.goal = _check_goal(options["goal"])
        xy = options.get("xy")
        obs = self.ant.reset(self.np_random, xy)
        self._t = 0
        return obs.astype(np.float32), self._info(obs)

    def step(self, action):
        out = self.ant.run_option(action, goal=self.goal, goal_reward=self.goal_reward)
        self._t += 1
        terminated = out.flipped or (out.reached_goal and self.terminate_at_goal)
        truncated = self._t >= self.max_options and not terminated
        info = self._info(out.next_obs)
        info.update(duration=out.duration, success=out.success, flipped=out.flipped, reached_goal=out.reached_goal)
        return out.next_obs.astype(np.float32), out.reward, bool(terminated), bool(truncated), info


def maze_goals(n: int, radius: float, *, seed: int = 123, ant: Antmaze | None = None) -> np.ndarray:
    """``float [n, 3]`` goal disks ``(x, y, radius)`` at the centres of ``n`` distinct free cells of the
    maze, drawn without replacement with ``seed`` (the medium maze has 26 free cells).

    Raises:
        ValueError: ``n`` exceeds the free cells, or ``radius`` is not in ``(0, maze unit / 2]``
            (a larger disk would reach into the walls around its cell).
    """
    n = checks.positive_int("n", n)
    radius = checks.positive("radius", radius)
    ant = ant if ant is not None else Antmaze()
    unit = float(ant.env._maze_unit)
    if radius > unit / 2:
        raise ValueError(f"radius must be at most half a maze cell ({unit / 2}); got {radius}")
    free = np.argwhere(np.asarray(ant.env.maze_map) == 0)
    if n > len(free):
        raise ValueError(f"n must be at most the maze's {len(free)} free cells; got {n}")
    cells = free[np.random.default_rng(seed).permutation(len(free))[:n]]
    centres = np.stack([cells[:, 1] * unit - ant.env._offset_x, cells[:, 0] * unit - ant.env._offset_y], axis=1)
    return np.concatenate([centres, np.full((n, 1), radius)], axis=1)


def in_goal(states: np.ndarray, goal) -> np.ndarray:
    """``bool [n]``: whether the maze positions of ant states ``[n, 29]`` lie in ``goal = (x, y, r)``."""
    x, y, r = _check_goal(goal)
    xy = maze_xy(states)
    return np.hypot(xy[:, 0] - x, xy[:, 1] - y) <= r


class AntmazeOptionBatch:
    """``n_envs`` Antmaze episodes executing options, with the batch protocol of :mod:`actlib.ddqn`.

    One simulator serves every episode: each keeps a MuJoCo snapshot, restored before its option
    runs (MuJoCo is deterministic, so this is the same as one simulator per episode). Reward
    ``reward_scale · (r^γ + γ^i goal_reward)``: the option's step costs, plus the goal reward when the
    ant enters ``goal``. ``terminated`` when it does; ``truncated`` after ``max_options`` options or
    when the ant turned upside down (it cannot move any more, but its episode is not a success and
    must not stop the bootstrap as if the task were over). The mask allows every option: the true
    initiation set costs 8 probe runs per decision (:meth:`Antmaze.probe`). Episodes start at
    exploring starts (:meth:`Antmaze.reset`) outside the goal disk.

    Args:
        goal: ``(x, y, radius)``.
        observe: ``observe(states [B, 29], rng) -> float32 [B, obs_dim]`` (default: the state).
        ant: the :class:`Antmaze` to simulate with (default: a new one).
    """

    def __init__(self, goal, *, n_envs: int, max_options: int, reward_scale: float, goal_reward: float,
                 observe=None, obs_dim: int = 29, ant: Antmaze | None = None):
        self.goal = _check_goal(goal)
        self.n_envs = checks.positive_int("n_envs", n_envs)
        self.max_options = checks.positive_int("max_options", max_options)
        self.reward_scale = float(checks.positive("reward_scale", reward_scale))
        self.goal_reward = float(checks.finite("goal_reward", goal_reward))
        self.ant = ant if ant is not None else Antmaze()
        self.n_options, self.obs_dim = len(OPTION_NAMES), checks.positive_int("obs_dim", obs_dim)
        self.observe = observe or (lambda s, _rng: s.astype(np.float32))
        self._rng = np.random.default_rng(0)

    def _start(self) -> tuple[np.ndarray, np.ndarray]:
        """An exploring start outside the goal disk (an episode must not begin at its goal)."""
        while True:
            state = self.ant.reset(self._rng)
            if not in_goal(state[None], self.goal)[0]:
                return state, self.ant.snapshot()

    def reset(self, seed: int):
        self._rng = np.random.default_rng(checks.seed("seed", seed))
        states, self._snapshots = (np.stack(a) for a in zip(*(self._start() for _ in range(self.n_envs)), strict=True))
        self._count = np.zeros(self.n_envs, np.int64)
        return self.observe(states.astype(np.float32), self._rng), np.ones((self.n_envs, self.n_options), bool)

    def step(self, options) -> BatchStep:
        options = checks.as_index("options", options, high=self.n_options)
        if options.shape != (self.n_envs,):
            raise ValueError(f"options must be int [n_envs] = [{self.n_envs}]; got shape {options.shape}")
        next_states = np.empty((self.n_envs, 29), np.float32)
        reward, duration = np.empty(self.n_envs, np.float32), np.empty(self.n_envs, np.float32)
        reached, flipped = np.zeros(self.n_envs, bool), np.zeros(self.n_envs, bool)
        for i, option in enumerate(options):
            self.ant.restore(self._snapshots[i])
            out = self.ant.run_option(int(option), goal=self.goal, goal_reward=self.goal_reward)
            self._snapshots[i] = self.ant.snapshot()
            next_states[i], reward[i], duration[i] = out.next_obs, self.reward_scale * out.reward, out.duration
            reached[i], flipped[i] = out.reached_goal, out.flipped
        self._count += 1
        truncated = ((self._count >= self.max_options) | flipped) & ~reached
        next_obs = self.observe(next_states, self._rng)
        obs, mask = next_obs.copy(), np.ones((self.n_envs, self.n_options), bool)
        for i in np.flatnonzero(reached | truncated):
            state, self._snapshots[i] = self._start()
            obs[i] = self.observe(state[None].astype(np.float32), self._rng)[0]
            self._count[i] = 0
        return BatchStep(next_obs, reward, duration, reached, truncated, mask.copy(), obs, mask)


# ------------------------------------------------------------------------------------------------
# Option-data collection
# ------------------------------------------------------------------------------------------------
def collect_antmaze_options(n_options_executed: int, *, seed: int, episode_length: int = 16,
                            config: AntmazeConfig | None = None, cache: bool = False,
                            cache_root: str | os.PathLike | None = None, progress: bool = False,
                            actor: TD3Actor | None = None) -> OptionTransitions:
    """Collect ``n_options_executed`` option transitions with initiation labels from execution.

    Each episode starts from an exploring start and takes up to ``episode_length`` decisions. At each
    decision every option is probed from the same MuJoCo snapshot (``initiation`` = which succeeded),
    one successful option is drawn uniformly and its probe becomes the transition. An episode ends
    early when no option succeeds or the ant turned upside down. ``next_initiation`` is the probe at the
    next state. Cost: about 8 option runs per row (the report in the chapter gives steps/s).

    Args:
        n_options_executed: number of rows ``N``.
        seed: all random draws (starts, joint noise, option choices) come from it.
        cache: store/load with :func:`actlib.data.cached_dataset` (key: all arguments).
        progress: print a line every 100 rows.

    Returns:
        :class:`OptionTransitions` with ``obs == state`` (``float32 [N, 29]``), episode-major.
    """
    n = checks.positive_int("n_options_executed", n_options_executed)
    checks.integer("seed", seed)
    length = checks.positive_int("episode_length", episode_length)
    if config is not None and not isinstance(config, AntmazeConfig):
        raise TypeError(f"config must be an AntmazeConfig; got {type(config).__name__}")
    cfg = config if config is not None else AntmazeConfig()
    if cache:
        from actlib.data import cached_dataset

        key = {"n": n, "seed": int(seed), "episode_length": length, "env": ENV_ID, **dataclasses.asdict(cfg)}
        arrays = cached_dataset("antmaze_options", key,
                                lambda: _collect(n, int(seed), length, cfg, progress, actor).to_arrays(), root=cache_root)
        return OptionTransitions.from_arrays(arrays)
    return _collect(n, int(seed), length, cfg, progress, actor)


def _collect(n: int, seed: int, length: int, cfg: AntmazeConfig, progress: bool,
             actor: TD3Actor | None) -> OptionTransitions:
    ant = Antmaze(cfg, actor=actor)
    rng = np.random.default_rng(seed)
    rows: dict[str, list] = {k: [] for k in ("state", "next_state", "option", "reward", "duration", "initiation",
                                              "next_initiation", "success", "episode")}
    episode, t0 = 0, time.perf_counter()
    steps = 0
    while len(rows["option"]) < n:
        ant.reset(rng)
        obs = ant.observe()
        outcomes, ends = ant.probe()
        steps += sum(o.duration for o in outcomes)
        for _ in range(length):
            init = np.array([o.success for o in outcomes])
            if not init.any() or len(rows["option"]) >= n:
                break
            o = int(rng.choice(np.flatnonzero(init)))
            ant.restore(ends[o])
            result = outcomes[o]
            next_outcomes, next_ends = ant.probe()
            steps += sum(x.duration for x in next_outcomes)
            for key, value in (("state", obs), ("next_state", result.next_obs), ("option", o), ("reward", result.reward),
                               ("duration", result.duration), ("initiation", init),
                               ("next_initiation", np.array([x.success for x in next_outcomes])),
                               ("success", result.success), ("episode", episode)):
                rows[key].append(value)
            if progress and len(rows["option"]) % 100 == 0:
                dt = time.perf_counter() - t0
                print(f"antmaze options: {len(rows['option'])}/{n} rows, {dt:.0f} s, {steps / dt:.0f} env steps/s",
                      flush=True)
            if result.flipped:
                break
            obs, outcomes, ends = result.next_obs, next_outcomes, next_ends
        episode += 1
    state = np.asarray(rows["state"], np.float32)
    next_state = np.asarray(rows["next_state"], np.float32)
    _, episode_index = np.unique(np.asarray(rows["episode"]), return_inverse=True)
    return OptionTransitions(
        obs=state.copy(), next_obs=next_state.copy(), state=state, next_state=next_state,
        option=np.asarray(rows["option"], np.int32), reward=np.asarray(rows["reward"], np.float32),
        duration=np.asarray(rows["duration"], np.int32), initiation=np.asarray(rows["initiation"], bool),
        next_initiation=np.asarray(rows["next_initiation"], bool), success=np.asarray(rows["success"], bool),
        episode=episode_index.astype(np.int32), gamma=float(cfg.gamma), factor_names=FACTOR_NAMES,
        option_names=OPTION_NAMES)
