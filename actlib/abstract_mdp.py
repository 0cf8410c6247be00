"""The abstract MDP of a learned CAMP model, and its goal task MDP (thesis §5.2.2, §5.3.2).

Definition 5.2.2 asks for an abstract state space, a kernel ``T̄``, a reward ``R̄``, the option
durations ``κ̄`` and an initial distribution. §5.2.2 explains why ``z = f_φ(s)`` alone is not enough
to determine a grounding ``G``: the distribution of ground states behind a latent depends on how the
agent got there. The abstract state is therefore the *transition tuple*

    s̄ = (ẑ, ô, z)      (previous latent, option that led here, current latent),
    s̄_0 = (z_⊥, o_⊥, z_0) at the start of an episode,

and ``T̄(s̄' | s̄, o)`` moves ``(ẑ, ô, z) -> (z, o, z')`` with ``z' ~ T̂(· | z, o)`` (any tuple whose
first entry is not the current ``z`` has probability 0, exactly as the piecewise definition of
§5.2.2). ``R̂(s̄, o)`` and ``κ̂(s̄, o)`` are CAMP's reward and duration heads, which read the whole tuple.

The *task MDP* of a goal set ``G_task`` (§5.3.2) adds the goal reward and makes goal latents terminal:

    R_G(s̄, o) = R̂(s̄, o) + R_task · 1[z' ∈ G^φ_task],      episode ends when z' ∈ G^φ_task.

(The thesis attaches the bonus to the goal state's own step, ``1[z ∈ G^φ]`` with a forced move to
``z_done``; paying it on arrival, as the ground environment does, removes that extra step and leaves
the optimal policy unchanged since all rewards before arrival are the same.)

``G^φ_task``, the image of ``G_task`` in ``Z``, is represented by encoded samples: a latent is in
the goal set when the majority of its ``k`` nearest labelled latents were ground states in
``G_task`` (:class:`LatentGoal`). The labels are the ground goal test of the visited states, so
new ground data (Algorithm 3, line 6) improves the goal model without touching the rest.

Options are masked by the predicted initiation set ``Î(z) > threshold`` (if none is predicted
executable, all are allowed, so no imagined state is a dead end).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from actlib import checks

__all__ = ["LatentBatchEnv", "LatentGoal", "LatentOptionEnv", "abstract_state", "abstract_state_dim", "initiation_mask"]


def abstract_state_dim(latent_dim: int, n_options: int) -> int:
    """Length of the vector encoding of ``s̄ = (ẑ, ô, z)``: ``2 d_z + n_options + 1``."""
    latent_dim, n_options = checks.positive_int("latent_dim", latent_dim), checks.positive_int("n_options", n_options)
    return 2 * latent_dim + n_options + 1


def abstract_state(z_prev, option_prev, z, n_options: int) -> np.ndarray:
    """Vector encoding of ``s̄ = (ẑ, ô, z)``: ``[ẑ, one_hot(ô; n_options + 1), z]``.

    Args:
        z_prev: ``[d_z]`` or ``[N, d_z]`` previous latent (``z_⊥ = 0`` at the start).
        option_prev: int or ``int [N]`` previous option; ``n_options`` stands for ``o_⊥``.
        z: current latent, same shape as ``z_prev``.

    Returns:
        ``float32 [2 d_z + n_options + 1]`` (or ``[N, ...]``).
    """
    n_options = checks.positive_int("n_options", n_options)
    z_prev, z = checks.finite("z_prev", z_prev, dtype=np.float32), checks.finite("z", z, dtype=np.float32)
    if z_prev.shape != z.shape or z.ndim not in (1, 2) or z.shape[-1] == 0:
        raise ValueError(f"z_prev and z must both be [d_z] or [N, d_z] with d_z >= 1; got {z_prev.shape} and {z.shape}")
    if np.ndim(option_prev) != z.ndim - 1 or np.shape(option_prev) != z.shape[:-1]:
        raise ValueError(f"option_prev must be an int (one latent) or int [N] (N latents); got shape "
                         f"{np.shape(option_prev)} for z of shape {z.shape}")
    try:
        option_prev = checks.as_index("option_prev", option_prev, high=n_options + 1)
    except ValueError as error:
        raise ValueError(f"{error} (option_prev = {n_options} stands for o_⊥)") from None
    one_hot = np.eye(n_options + 1, dtype=np.float32)[option_prev]
    return np.concatenate([z_prev, one_hot, z], axis=-1)


class LatentGoal:
    """``G^φ_task`` as a k-nearest-neighbour vote over labelled latents.

    Args:
        latents: ``[M, d_z]`` encoded ground states.
        labels: ``bool [M]``: was the ground state in ``G_task``? At least one must be True.
        k: neighbours that vote (odd avoids ties; ties count as "not goal").
    """

    def __init__(self, latents, labels, *, k: int = 3):
        latents = checks.finite("latents", latents, dtype=np.float32)
        labels = np.asarray(labels)
        if latents.ndim != 2 or latents.shape[1] == 0 or labels.shape != (latents.shape[0],):
            raise ValueError(f"need latents [M, d_z] and labels bool [M]; got {latents.shape}, {labels.shape}")
        if labels.dtype != bool:
            raise ValueError(f"labels must be a bool array (goal or not); got dtype {labels.dtype}")
        if not labels.any():
            raise ValueError("no labelled goal latent: the goal set G_task was never visited in the data")
        k = checks.integer("k", k, minimum=1, maximum=latents.shape[0], note="M, the number of labelled latents")
        self.latents, self.labels, self.k = latents, labels, k
        self._contains = jax.jit(self.contains_fn())

    def contains_fn(self):
        """A pure jax function ``z [N, d_z] -> bool [N]`` (the labelled latents closed over)."""
        bank, votes, k = jnp.asarray(self.latents), jnp.asarray(self.labels, jnp.float32), self.k

        def contains(z):
            d = ((z[:, None, :] - bank[None]) ** 2).sum(-1)              # [N, M]
            _, nearest = jax.lax.top_k(-d, k)
            return votes[nearest].mean(-1) > 0.5

        return contains

    def __call__(self, z) -> np.ndarray:
        """``bool [N]`` (or a bool for one ``[d_z]`` latent): is ``z`` in ``G^φ_task``?"""
        z = checks.finite("z", z, dtype=np.float32)
        if z.ndim not in (1, 2) or z.shape[-1] != self.latents.shape[1]:
            raise ValueError(f"z must be [d_z] or [N, d_z] with d_z = {self.latents.shape[1]}; got shape {z.shape}")
        single = z.ndim == 1
        out = np.asarray(self._contains(jnp.asarray(z[None] if single else z)))
        return bool(out[0]) if single else out

    def with_data(self, latents, labels) -> LatentGoal:
        """A goal model with more labelled latents (e.g. from ground rollouts, Algorithm 3 line 6)."""
        latents, labels, d = checks.finite("latents", latents, dtype=np.float32), np.asarray(labels), self.latents.shape[1]
        if latents.ndim != 2 or latents.shape[1] != d or labels.shape != latents.shape[:1] or labels.dtype != bool:
            raise ValueError(f"need latents [M, {d}] (the goal model's d_z) and labels bool [M]; got {latents.shape} "
                             f"and {labels.dtype} {labels.shape}")
        return LatentGoal(np.concatenate([self.latents, latents]), np.concatenate([self.labels, labels]), k=self.k)


def _check_task(model, goal: LatentGoal, *, goal_reward, max_options, mask_threshold, n_envs: int = 1) -> None:
    """The arguments shared by :class:`LatentOptionEnv` and :class:`LatentBatchEnv`."""
    checks.positive_int("max_options", max_options)
    checks.positive_int("n_envs", n_envs)
    if not isinstance(goal, LatentGoal) or goal.latents.shape[1] != model.config.latent_dim:
        raise ValueError(f"goal must be a LatentGoal over the model's {model.config.latent_dim}-d latents; got "
                         f"{type(goal).__name__}" + (f" over {goal.latents.shape[1]}-d latents"
                                                     if isinstance(goal, LatentGoal) else ""))
    if not np.isfinite(goal_reward):
        raise ValueError(f"goal_reward must be finite; got {goal_reward}")
    checks.probability("mask_threshold", mask_threshold)


def _predictor(model, goal_fn, goal_reward: float, sample: bool, threshold: float):
    """Jitted ``(params, ẑ, ô, z, o, key) -> (z', reward, κ̂ >= 1, at_goal, mask')`` on batches."""

    def predict(params, z_prev, option_prev, z, option, key):
        mean, log_std = model.transition(params, z, option)
        z_next = mean + jax.random.normal(key, mean.shape) * jnp.exp(log_std) if sample else mean
        reward, duration = model.reward_duration(params, z_prev, option_prev, z, option)
        at_goal = goal_fn(z_next)
        mask = model.initiation(params, z_next) > threshold
        mask = jnp.where(mask.any(-1, keepdims=True), mask, True)        # never a dead end
        return z_next, reward + goal_reward * at_goal, jnp.maximum(duration, 1.0), at_goal, mask

    return jax.jit(predict)


def initiation_mask(model, threshold: float = 0.5):
    """``mask_of(params, z [B, d_z]) -> bool [B, n_options]``, jitted: the options CAMP's initiation
    model ``I_φ`` holds executable at ``z`` (probability above ``threshold``); every option where none is."""

    def mask_of(params, z):
        mask = model.initiation(params, z) > threshold
        return jnp.where(mask.any(-1, keepdims=True), mask, True)

    return jax.jit(mask_of)


def _check_start(start_latents, latent_dim: int) -> np.ndarray:
    start = checks.finite("start_latents", start_latents, dtype=np.float32)
    if start.ndim != 2 or start.shape[1] != latent_dim or start.shape[0] == 0:
        raise ValueError(f"start_latents must be [M, {latent_dim}] with M >= 1; got {start.shape}")
    return start


class LatentOptionEnv(gym.Env):
    """The task MDP ``M̄_G`` of a trained CAMP model as a Gymnasium environment (§5.3.2).

    Observation: the vector :func:`abstract_state` of ``s̄ = (ẑ, ô, z)``. Action: an option index.
    ``step(o)`` samples (or takes the mean of) ``z' ~ T̂(· | z, o)`` and returns

    * reward ``R̂(s̄, o) + goal_reward · 1[z' ∈ G^φ]``,
    * ``terminated = z' ∈ G^φ``; ``truncated`` after ``max_options`` decisions,
    * ``info = {"duration": κ̂(s̄, o) (>= 1), "action_mask": Î(z') > threshold, "z": z'}``.

    ``reset`` draws ``z_0`` uniformly from ``start_latents`` (e.g. encoded initial ground states)
    and returns ``s̄_0 = (0, o_⊥, z_0)`` with ``info["action_mask"]``.

    Args:
        model: a :class:`actlib.methods.camp.CAMP`.
        params: its trained parameters (one seed).
        start_latents: ``[M, d_z]`` latents to start from.
        goal: a :class:`LatentGoal`.
        goal_reward: ``R_task``.
        max_options: decisions per episode before truncation.
        sample: sample ``z'`` from T̂ (True) or use its mean.
        mask_threshold: probability above which Î marks an option executable.
        check_mask: raise ``ValueError`` when a masked option is executed.
    """

    metadata = {"render_modes": []}

    def __init__(self, model, params, start_latents, goal: LatentGoal, *, goal_reward: float = 1.0,
                 max_options: int = 50, sample: bool = True, mask_threshold: float = 0.5,
                 check_mask: bool = True):
        _check_task(model, goal, goal_reward=goal_reward, max_options=max_options, mask_threshold=mask_threshold)
        self.model, self.params = model, params
        self.n_options = int(model.config.n_options)
        self.latent_dim = int(model.config.latent_dim)
        self.start_latents = _check_start(start_latents, self.latent_dim)
        self.max_options, self.check_mask = int(max_options), bool(check_mask)
        dim = abstract_state_dim(self.latent_dim, self.n_options)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        self.action_space = gym.spaces.Discrete(self.n_options)
        self._predict = _predictor(model, goal.contains_fn(), float(goal_reward), bool(sample), float(mask_threshold))
        self._mask_of = initiation_mask(model, float(mask_threshold))
        self._state: tuple[np.ndarray, int, np.ndarray] | None = None
        self._mask: np.ndarray | None = None
        self._count = 0

    def _obs(self) -> np.ndarray:
        z_prev, option_prev, z = self._state
        return abstract_state(z_prev, option_prev, z, self.n_options)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        z0 = self.start_latents[self.np_random.integers(len(self.start_latents))]
        self._state = (np.zeros(self.latent_dim, np.float32), self.n_options, z0)
        self._mask = np.asarray(self._mask_of(self.params, jnp.asarray(z0[None]))[0])
        self._count = 0
        return self._obs(), {"action_mask": self._mask.copy(), "z": z0.copy()}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        option = int(checks.as_index("action", action, high=self.n_options)) if np.ndim(action) == 0 else None
        if option is None:
            raise ValueError(f"action must be one option index in [0, {self.n_options}); got shape {np.shape(action)}")
        if self.check_mask and not self._mask[option]:
            raise ValueError(f"option {option} is not in the predicted initiation set {self._mask.tolist()}")
        z_prev, option_prev, z = self._state
        key = jax.random.key(int(self.np_random.integers(2 ** 31)))
        z_next, reward, duration, at_goal, mask = self._predict(
            self.params, jnp.asarray(z_prev[None]), jnp.asarray([option_prev]), jnp.asarray(z[None]),
            jnp.asarray([option]), key)
        z_next = np.asarray(z_next[0], np.float32)
        self._state = (z, option, z_next)
        self._mask = np.asarray(mask[0])
        self._count += 1
        info = {"duration": float(duration[0]), "action_mask": self._mask.copy(), "z": z_next.copy()}
        return self._obs(), float(reward[0]), bool(at_goal[0]), self._count >= self.max_options, info


class LatentBatchEnv:
    """``n_envs`` imagined episodes of the task MDP at once, with the batch protocol of
    :func:`actlib.ddqn.train_ddqn` (same dynamics as :class:`LatentOptionEnv`, one jitted call per
    step for the whole batch; finished episodes restart from a new start latent)."""

    def __init__(self, model, params, start_latents, goal: LatentGoal, *, n_envs: int = 32,
                 goal_reward: float = 1.0, max_options: int = 50, sample: bool = True,
                 mask_threshold: float = 0.5):
        _check_task(model, goal, goal_reward=goal_reward, max_options=max_options, mask_threshold=mask_threshold,
                    n_envs=n_envs)
        self.model, self.params = model, params
        self.n_options = int(model.config.n_options)
        self.latent_dim = int(model.config.latent_dim)
        self.start_latents = _check_start(start_latents, self.latent_dim)
        self.n_envs, self.max_options = int(n_envs), int(max_options)
        self.obs_dim = abstract_state_dim(self.latent_dim, self.n_options)
        self._predict = _predictor(model, goal.contains_fn(), float(goal_reward), bool(sample), float(mask_threshold))
        self._mask_of = initiation_mask(model, float(mask_threshold))
        self._rng = np.random.default_rng(0)

    def _starts(self, n: int):
        z0 = self.start_latents[self._rng.integers(len(self.start_latents), size=n)]
        return np.zeros_like(z0), np.full(n, self.n_options), z0.copy(), np.array(self._mask_of(self.params, jnp.asarray(z0)))

    def reset(self, seed: int):
        self._rng = np.random.default_rng(seed)
        self._z_prev, self._o_prev, self._z, mask = self._starts(self.n_envs)
        self._count = np.zeros(self.n_envs, np.int64)
        return abstract_state(self._z_prev, self._o_prev, self._z, self.n_options), mask

    def step(self, options):
        from actlib.ddqn import BatchStep

        options = checks.as_index("options", options, high=self.n_options).astype(np.int32)  # a copy: the state keeps it
        if options.shape != (self.n_envs,):
            raise ValueError(f"options must be int [n_envs] = [{self.n_envs}]; got shape {options.shape}")
        key = jax.random.key(int(self._rng.integers(2 ** 31)))
        z_next, reward, duration, at_goal, next_mask = (np.array(a) for a in self._predict(
            self.params, jnp.asarray(self._z_prev), jnp.asarray(self._o_prev), jnp.asarray(self._z),
            jnp.asarray(options), key))
        next_obs = abstract_state(self._z, options, z_next, self.n_options)
        self._count += 1
        truncated = (self._count >= self.max_options) & ~at_goal
        self._z_prev, self._o_prev, self._z = self._z, options, z_next
        obs, mask = next_obs.copy(), next_mask.copy()
        ended = np.flatnonzero(at_goal | truncated)
        if ended.size:
            zp, op, z0, m0 = self._starts(ended.size)
            self._z_prev[ended], self._o_prev[ended], self._z[ended] = zp, op, z0
            self._count[ended] = 0
            obs[ended] = abstract_state(zp, op, z0, self.n_options)
            mask[ended] = m0
        return BatchStep(next_obs, reward.astype(np.float32), duration.astype(np.float32), at_goal.astype(bool),
                         truncated, next_mask, obs, mask)
