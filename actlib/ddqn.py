"""Double DQN over options with initiation masks and SMDP discounting (thesis §5.4.2, Algorithm 3).

The agent is Double DQN (van Hasselt, Guez & Silver 2016) with two changes needed for options:

* **Masking.** Only options in the initiation set may be chosen: ε-greedy exploration draws
  uniformly among the executable options, the greedy choice is the arg-max over them, and the
  bootstrap arg-max of the next state is restricted to its mask.
* **SMDP discounting.** An option that ran for κ primitive steps discounts the future by γ^κ:

      y = r^γ + (1 − terminal) γ^κ Q_target(s', argmax_{o' ∈ I(s')} Q_online(s', o')),

  with ``r^γ`` the discounted reward accumulated during the option (as in the option dataset).

The same agent learns in CAMP's abstract task MDP (:class:`actlib.abstract_mdp.LatentOptionEnv`,
mask = predicted initiation set, κ = predicted duration) and in a ground option environment
(mask = true initiation set, κ = the option's real duration). Environments follow the Gymnasium
API and put ``"action_mask"`` (``bool [n_options]``) in the ``info`` of ``reset`` and ``step`` and
``"duration"`` in the ``info`` of ``step``.

The update is one jitted function; the replay buffer is a set of preallocated numpy arrays.
Training runs ``B`` episodes side by side through a small *batch option environment* protocol
(:class:`BatchStep`, defined with the environments' option types in :mod:`actlib.envs.options` and
re-exported here); :class:`GymBatch` adapts any list of Gymnasium option environments to it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from actlib import checks
from actlib.envs.options import BatchStep
from actlib.methods._config import check_config_numbers

__all__ = ["BatchStep", "DDQNConfig", "DDQN", "DDQNState", "GymBatch", "ReplayBuffer", "TrainResult", "ddqn",
           "ddqn_targets", "evaluate", "masked_argmax", "train_ddqn"]


@dataclasses.dataclass(frozen=True)
class DDQNConfig:
    """Settings of the option-level Double DQN.

    Attributes:
        gamma: per-primitive-step discount (the option's return is discounted by γ^κ).
        hidden: widths of the Q-network's ReLU layers.
        learning_rate: Adam step size.
        batch_size: transitions per update.
        buffer_size: replay capacity (oldest overwritten).
        learning_starts: decisions before the first update.
        train_every: decisions between updates.
        target_period: updates between hard copies of the online network to the target.
        epsilon_start, epsilon_end, epsilon_decay: linear ε schedule over ``epsilon_decay`` decisions.
        huber_delta: δ of the Huber TD loss.
    """

    gamma: float = 0.99
    hidden: Sequence[int] = (128, 128)
    learning_rate: float = 5e-4
    batch_size: int = 64
    buffer_size: int = 50_000
    learning_starts: int = 200
    train_every: int = 1
    target_period: int = 200
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    epsilon_decay: int = 5_000
    huber_delta: float = 1.0

    def __post_init__(self):
        check_config_numbers(self, sizes=("hidden", "batch_size", "buffer_size", "train_every", "target_period",
                                          "epsilon_decay"), widths=("hidden",))
        checks.real("gamma", self.gamma, low=0.0, high=1.0, high_open=True)
        for name in ("learning_rate", "huber_delta"):
            checks.positive(name, getattr(self, name))
        checks.positive_int("learning_starts", self.learning_starts, minimum=0)
        if not 0 <= self.epsilon_end <= self.epsilon_start <= 1:
            raise ValueError(f"need 0 <= epsilon_end <= epsilon_start <= 1; got {self.epsilon_end}, {self.epsilon_start}")

    def epsilon(self, decisions: int) -> float:
        frac = min(1.0, decisions / self.epsilon_decay)
        return self.epsilon_start + frac * (self.epsilon_end - self.epsilon_start)


class _QNetwork(nn.Module):
    hidden: Sequence[int]
    n_actions: int

    @nn.compact
    def __call__(self, x):
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(self.n_actions)(x)


class DDQNState(NamedTuple):
    """Online and target parameters, optimiser state and the number of updates done."""

    params: Any
    target_params: Any
    opt_state: Any
    updates: jax.Array


def masked_argmax(q, mask):
    """``argmax`` over the options allowed by ``mask`` (``q, mask: [..., n]`` -> int ``[...]``)."""
    return jnp.argmax(jnp.where(mask, q, -jnp.inf), axis=-1)


def ddqn_targets(q_next_online, q_next_target, reward, duration, terminal, next_mask, gamma: float):
    """Double DQN targets with SMDP discounting (module docstring).

    Args:
        q_next_online, q_next_target: ``[N, n_options]`` Q-values of ``s'``.
        reward: ``[N]`` discounted option reward ``r^γ``; duration: ``[N]`` κ; terminal: ``bool [N]``.
        next_mask: ``bool [N, n_options]`` initiation set at ``s'``.

    Returns:
        ``[N]`` targets ``r + (1 − terminal) γ^κ Q_target(s', argmax_{o' ∈ I(s')} Q_online(s', o'))``.
    """
    shape = jnp.shape(q_next_online)
    if len(shape) != 2 or jnp.shape(q_next_target) != shape or jnp.shape(next_mask) != shape:
        raise ValueError(f"q_next_online, q_next_target and next_mask must all be [N, n_options]; got shapes "
                         f"{shape}, {jnp.shape(q_next_target)} and {jnp.shape(next_mask)}")
    for name, value in (("reward", reward), ("duration", duration), ("terminal", terminal)):
        if jnp.shape(value) != shape[:1]:
            raise ValueError(f"{name} must be [N] = [{shape[0]}]; got shape {jnp.shape(value)}")
    if not 0 <= gamma <= 1:
        raise ValueError(f"gamma must be in [0, 1]; got {gamma}")
    best = masked_argmax(q_next_online, next_mask)
    bootstrap = jnp.take_along_axis(q_next_target, best[:, None], axis=1)[:, 0]
    return reward + (1.0 - terminal.astype(jnp.float32)) * gamma ** duration * bootstrap


class DDQN(NamedTuple):
    """Double DQN as pure functions.

    Attributes:
        config: the :class:`DDQNConfig`.
        init: ``init(key) -> DDQNState``.
        q_values: ``q_values(params, obs [N, d]) -> [N, n_options]``.
        act: ``act(params, obs [B, d], mask [B, n], key, epsilon) -> int [B]`` (jitted; never a
            masked option; every row of a concrete ``mask`` must allow one, ``epsilon`` in [0, 1]).
        update: ``update(state, batch) -> (state, loss)`` (jitted); ``batch`` is a dict of
            ``obs, action, reward, duration, next_obs, terminal, next_mask``.
    """

    config: DDQNConfig
    init: Any
    q_values: Any
    act: Any
    update: Any


def ddqn(config: DDQNConfig, obs_dim: int, n_options: int) -> DDQN:
    """Build the agent for ``[obs_dim]`` observations and ``n_options`` options."""
    obs_dim, n_options = checks.positive_int("obs_dim", obs_dim), checks.positive_int("n_options", n_options)
    net = _QNetwork(tuple(config.hidden), n_options)
    optimizer = optax.adam(config.learning_rate)

    def init(key):
        params = net.init(key, jnp.zeros((1, obs_dim), jnp.float32))
        return DDQNState(params, params, optimizer.init(params), jnp.zeros((), jnp.int32))

    def q_values(params, obs):
        return net.apply(params, obs)

    def act(params, obs, mask, key, epsilon):
        if jnp.ndim(obs) != 2 or jnp.shape(obs)[1] != obs_dim or jnp.shape(mask) != (jnp.shape(obs)[0], n_options):
            raise ValueError(f"act needs obs [B, {obs_dim}] and mask [B, {n_options}]; got shapes {jnp.shape(obs)} "
                             f"and {jnp.shape(mask)}")
        if not isinstance(mask, jax.core.Tracer) and not np.asarray(mask).any(axis=-1).all():
            rows = np.flatnonzero(~np.asarray(mask).any(axis=-1)).tolist()
            raise ValueError(f"mask allows no option in rows {rows}: every decision needs an executable option")
        if not isinstance(epsilon, jax.core.Tracer) and not 0 <= float(epsilon) <= 1:
            raise ValueError(f"epsilon must be in [0, 1]; got {epsilon}")
        return _act(params, obs, mask, key, epsilon)

    @jax.jit
    def _act(params, obs, mask, key, epsilon):
        explore_key, choice_key = jax.random.split(key)
        greedy = masked_argmax(q_values(params, obs), mask)
        random = jax.random.categorical(choice_key, jnp.where(mask, 0.0, -jnp.inf))  # uniform over the mask
        return jnp.where(jax.random.uniform(explore_key, greedy.shape) < epsilon, random, greedy)

    def td_loss(params, target_params, batch):
        q = q_values(params, batch["obs"])
        q_taken = jnp.take_along_axis(q, batch["action"][:, None], axis=1)[:, 0]
        target = ddqn_targets(q_values(params, batch["next_obs"]), q_values(target_params, batch["next_obs"]),
                              batch["reward"], batch["duration"], batch["terminal"], batch["next_mask"],
                              config.gamma)
        return jnp.mean(optax.huber_loss(q_taken, jax.lax.stop_gradient(target), delta=config.huber_delta))

    @jax.jit
    def update(state, batch):
        loss, grads = jax.value_and_grad(td_loss)(state.params, state.target_params, batch)
        updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        count = state.updates + 1
        target = jax.tree_util.tree_map(lambda t, p: jnp.where(count % config.target_period == 0, p, t),
                                        state.target_params, params)
        return DDQNState(params, target, opt_state, count), loss

    return DDQN(config, init, q_values, act, update)


class ReplayBuffer:
    """Fixed-capacity replay memory of option transitions as preallocated numpy arrays."""

    FIELDS = ("obs", "action", "reward", "duration", "next_obs", "terminal", "next_mask")

    def __init__(self, capacity: int, obs_dim: int, n_options: int):
        capacity, obs_dim, n_options = (checks.positive_int(name, value) for name, value in
                                        (("capacity", capacity), ("obs_dim", obs_dim), ("n_options", n_options)))
        self.obs_dim, self.n_options = obs_dim, n_options
        self.capacity, self.size, self._next = int(capacity), 0, 0
        self.data = {"obs": np.zeros((capacity, obs_dim), np.float32), "action": np.zeros(capacity, np.int32),
                     "reward": np.zeros(capacity, np.float32), "duration": np.zeros(capacity, np.float32),
                     "next_obs": np.zeros((capacity, obs_dim), np.float32), "terminal": np.zeros(capacity, bool),
                     "next_mask": np.zeros((capacity, n_options), bool)}

    def add(self, obs, action, reward, duration, next_obs, terminal, next_mask) -> None:
        """Add a batch of ``B`` transitions (every argument has a leading axis ``B``).

        Raises:
            ValueError: naming the argument that is not finite, not of shape ``[B, ...]`` as stored,
                or (``action``) not an integer in ``[0, n_options)``; nothing is stored then.
        """
        action = checks.as_index("action", action, high=self.n_options)
        obs, next_obs, reward, duration = (checks.finite(name, value, dtype=np.float32) for name, value in
                                           (("obs", obs), ("next_obs", next_obs), ("reward", reward),
                                            ("duration", duration)))
        terminal, next_mask = np.asarray(terminal), np.asarray(next_mask)
        values = (obs, action, reward, duration, next_obs, terminal, next_mask)
        b = len(action) if action.ndim == 1 else -1
        for name, value in zip(self.FIELDS, values, strict=True):
            if np.shape(value) != (b, *self.data[name].shape[1:]):
                raise ValueError(f"{name} must have shape {(b, *self.data[name].shape[1:])} (B from action); got "
                                 f"{np.shape(value)}")
            if name in ("terminal", "next_mask") and value.dtype != bool:
                raise ValueError(f"{name} must be a bool array; got dtype {value.dtype}")
        index = (self._next + np.arange(b)) % self.capacity
        for name, value in zip(self.FIELDS, values, strict=True):
            self.data[name][index] = value
        self._next = int((self._next + b) % self.capacity)
        self.size = min(self.size + b, self.capacity)

    def sample(self, rng: np.random.Generator, batch_size: int) -> dict[str, np.ndarray]:
        batch_size = checks.positive_int("batch_size", batch_size)
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        index = rng.integers(0, self.size, batch_size)
        return {k: v[index] for k, v in self.data.items()}


class GymBatch:
    """Run ``B`` Gymnasium option environments side by side with the batch protocol of
    :func:`train_ddqn` (``reset(seed) -> (obs [B, d], mask [B, n])``, ``step(options [B]) -> BatchStep``),
    resetting each one when its episode ends. The environments put ``"action_mask"`` in the infos
    of ``reset`` and ``step``, and ``"duration"`` in those of ``step``."""

    def __init__(self, envs: Sequence[Any]):
        if not envs:
            raise ValueError("GymBatch needs at least one environment")
        self.envs = list(envs)
        self.n_envs = len(self.envs)
        self.obs_dim = int(np.prod(self.envs[0].observation_space.shape))
        self.n_options = int(self.envs[0].action_space.n)
        self._rng = np.random.default_rng(0)

    def _reset_one(self, env):
        obs, info = env.reset(seed=int(self._rng.integers(2 ** 31)))
        return np.asarray(obs, np.float32).reshape(-1), np.asarray(info["action_mask"], bool)

    def reset(self, seed: int):
        self._rng = np.random.default_rng(seed)
        obs, mask = zip(*(self._reset_one(env) for env in self.envs), strict=True)
        return np.stack(obs), np.stack(mask)

    def step(self, options) -> BatchStep:
        out = []
        for env, option in zip(self.envs, np.asarray(options), strict=True):
            next_obs, reward, terminated, truncated, info = env.step(int(option))
            next_obs = np.asarray(next_obs, np.float32).reshape(-1)
            next_mask = np.asarray(info["action_mask"], bool)
            obs, mask = self._reset_one(env) if terminated or truncated else (next_obs, next_mask)
            out.append((next_obs, reward, float(info["duration"]), terminated, truncated, next_mask, obs, mask))
        cols = list(zip(*out, strict=True))
        return BatchStep(np.stack(cols[0]), np.asarray(cols[1], np.float32), np.asarray(cols[2], np.float32),
                         np.asarray(cols[3], bool), np.asarray(cols[4], bool), np.stack(cols[5]),
                         np.stack(cols[6]), np.stack(cols[7]))


class TrainResult(NamedTuple):
    """What :func:`train_ddqn` returns (pass ``state``, ``buffer`` and ``decisions`` back in to continue).

    Attributes:
        state: the agent's :class:`DDQNState`.
        buffer: the replay buffer.
        decisions: options executed so far, over all calls (drives the ε schedule).
        episode_successes: per episode finished in this call: did it terminate (reach the goal)?
        env_steps: primitive steps (Σ κ) executed in this call.
    """

    state: DDQNState
    buffer: ReplayBuffer
    decisions: int
    episode_successes: list[bool]
    env_steps: float


def train_ddqn(env, agent: DDQN, *, decisions: int, seed: int = 0, state: DDQNState | None = None,
               buffer: ReplayBuffer | None = None, done_decisions: int = 0) -> TrainResult:
    """Execute about ``decisions`` options in a batch option environment, learning online.

    Each batch step executes ``B`` options (ε-greedy over the masks), stores them, then performs
    ``max(1, B // train_every)`` DDQN updates once ``learning_starts`` decisions were made.

    Args:
        env: a batch option environment (:class:`GymBatch`, :class:`actlib.abstract_mdp.LatentBatchEnv`,
            or any object with ``n_envs, obs_dim, n_options, reset(seed), step(options) -> BatchStep``).
        agent: a :class:`DDQN`.
        decisions: options to execute in this call (rounded up to a multiple of ``B``).
        seed: seeds the initialisation (when ``state`` is None), the resets and the sampling.
        state, buffer, done_decisions: continue a previous run (fields of its :class:`TrainResult`).

    Returns:
        a :class:`TrainResult`.
    """
    c = agent.config
    decisions = checks.positive_int("decisions", decisions)
    checks.integer("seed", seed)
    rng = np.random.default_rng(seed)
    key = jax.random.key(seed)
    if state is None:
        key, init_key = jax.random.split(key)
        state = agent.init(init_key)
    buffer = buffer if buffer is not None else ReplayBuffer(c.buffer_size, env.obs_dim, env.n_options)
    obs, mask = env.reset(int(rng.integers(2 ** 31)))
    successes: list[bool] = []
    env_steps, count = 0.0, done_decisions
    updates_per_step = max(1, env.n_envs // c.train_every)
    for _ in range(-(-decisions // env.n_envs)):
        key, act_key = jax.random.split(key)
        options = np.asarray(agent.act(state.params, jnp.asarray(obs), jnp.asarray(mask), act_key, c.epsilon(count)))
        out = env.step(options)
        buffer.add(obs, options, out.reward, out.duration, out.next_obs, out.terminated, out.next_mask)
        env_steps += float(out.duration.sum())
        count += env.n_envs
        ended = out.terminated | out.truncated
        successes.extend(bool(t) for t in out.terminated[ended])
        if count >= c.learning_starts:
            for _ in range(updates_per_step):
                state, _ = agent.update(state, buffer.sample(rng, c.batch_size))
        obs, mask = out.obs, out.mask
    return TrainResult(state, buffer, count, successes, env_steps)


def evaluate(env, agent: DDQN, params, *, seed: int, max_decisions: int = 1_000) -> np.ndarray:
    """Greedy masked policy, one episode per slot of a batch environment.

    Returns:
        ``bool [B]``: whether each slot's first episode terminated (reached the goal) within
        ``max_decisions`` options.
    """
    max_decisions = checks.positive_int("max_decisions", max_decisions)
    obs, mask = env.reset(seed)
    done = np.zeros(env.n_envs, bool)
    success = np.zeros(env.n_envs, bool)
    key = jax.random.key(seed)
    for _ in range(max_decisions):
        options = np.asarray(agent.act(params, jnp.asarray(obs), jnp.asarray(mask), key, 0.0))
        out = env.step(options)
        ended = (out.terminated | out.truncated) & ~done
        success |= ended & out.terminated
        done |= ended
        if done.all():
            break
        obs, mask = out.obs, out.mask
    return success
