"""Seeded, vectorised data collection: ``collect(env_name, n_transitions, seed=...) -> Transitions``.

The collector runs ``ceil(n_transitions / episode_length)`` episodes side by side through an
environment's batch core (:mod:`actlib.envs._base`), one vectorised call per time step, and
renders observations as it goes. All randomness (layouts, starts, dynamics, actions, pixel noise)
comes from one ``numpy.random.Generator`` seeded with ``seed``, so a seed fixes every array.

Layout of the result: episode-major. Transition ``i`` is step ``i % episode_length`` of episode
``i // episode_length``; the last episode is cut short when ``n_transitions`` is not a multiple of
``episode_length``. Within an episode ``next_obs[t] == obs[t + 1]`` (the same image, noise
included). When an episode terminates early (e.g. a Minigrid agent reaching the goal), ``done`` is
True for that transition and the slot restarts from a fresh reset, which then continues the same
block of ``episode_length`` transitions.

:func:`collect_domain` collects a toy DBN domain from either generator of
:mod:`actlib.envs.toy_dbn` (ours, or the one rebuilt from Lachapelle et al.'s ingredients).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from actlib import checks
from actlib.data import Transitions
from actlib.envs._base import BatchEnv, merge
from actlib.envs.registry import make
from actlib.envs.toy_dbn import REF_EPISODE_LENGTH, ReferenceToyDBN, check_generator, get_domain

Policy = str | Sequence[float] | Callable[[np.random.Generator, np.ndarray], np.ndarray]


def _policy_fn(policy: Policy, n_actions: int) -> Callable[[np.random.Generator, np.ndarray], np.ndarray]:
    if isinstance(policy, str):
        if policy != "uniform":
            raise ValueError(f"unknown policy {policy!r}: use 'uniform', a sequence of {n_actions} "
                             "action probabilities, or a callable policy(rng, states) -> actions")
        return lambda rng, states: rng.integers(0, n_actions, len(states))
    if callable(policy):
        def call(rng, states):
            actions = checks.actions(np.asarray(policy(rng, states)), n_actions,
                                     name="the actions returned by policy(rng, states)")
            if actions.shape != (len(states),):
                raise ValueError(f"policy(rng, states) must return one action per state, int [{len(states)}]; got "
                                 f"shape {actions.shape}")
            return actions
        return call
    probs = np.asarray(policy, dtype=np.float64)
    if probs.shape != (n_actions,) or np.any(probs < 0) or not np.isclose(probs.sum(), 1.0):
        raise ValueError(f"policy probabilities must be {n_actions} non-negative numbers summing "
                         f"to 1; got {policy!r}")
    probs = probs / probs.sum()
    return lambda rng, states: rng.choice(n_actions, size=len(states), p=probs)


def collect(env_name: str | BatchEnv, n_transitions: int, *, seed: int, policy: Policy = "uniform",
            episode_length: int | None = None, **env_kwargs: Any) -> Transitions:
    """Collect ``n_transitions`` transitions of ``env_name`` with a fixed ``seed``.

    Args:
        env_name: a name in :data:`actlib.envs.ENV_NAMES` or :data:`actlib.envs.DBN_ENV_NAMES`
            (or an already built ``actlib`` env).
        n_transitions: number of transitions ``N`` (> 0).
        seed: integer seed; the same seed and arguments give identical arrays.
        policy: ``"uniform"`` (uniform over all actions, a0 included), a sequence of ``|A|``
            action probabilities, or a callable ``policy(rng, states) -> int [n]`` given the
            generator and the current ground-truth factors ``float32 [n, K]``.
        episode_length: steps per episode (default: the environment's ``max_steps``, 100).
        **env_kwargs: passed to the environment's constructor (e.g. ``noise_std=0.1``).

    Returns:
        :class:`actlib.data.Transitions` with ``obs``/``next_obs`` ``uint8 [N, H, W, C]``
        (``float32 [N, 16]`` for the toy DBN domains: the observation space's dtype and shape),
        ``action`` ``int32 [N]``, ``state``/``next_state`` ``float32 [N, K]``, ``reward``
        ``float32 [N]`` and ``done`` ``bool [N]`` (termination, not truncation).

    Raises:
        ValueError: a bad argument, or arrays (``ceil(N / episode_length) * episode_length`` steps,
            observations included) larger than :func:`actlib.checks.max_bytes`, refused before
            they are allocated.
    """
    if isinstance(env_name, BatchEnv):
        if env_kwargs:
            raise ValueError("env_kwargs can only be given with an environment name")
        env = env_name
    else:
        env = make(env_name, **env_kwargs)
    n = checks.positive_int("n_transitions", n_transitions)
    checks.integer("seed", seed)
    length = checks.positive_int("episode_length", env.max_steps if episode_length is None else episode_length)
    act = _policy_fn(policy, env.n_actions)
    rng = np.random.default_rng(int(seed))

    n_envs = -(-n // length)
    shape = env.observation_space.shape
    dtype = env.observation_space.dtype  # uint8 images; float32 for the toy DBN domains
    # per collected step: obs and next_obs, state and next_state (float32), action, reward, done
    row_bytes = 2 * math.prod(shape) * dtype.itemsize + 2 * 4 * env.n_factors + 4 + 4 + 1
    checks.allocation(f"n_transitions={n} with episode_length={length}", n_envs * length * row_bytes,
                      what=f"ceil(n_transitions / episode_length) * episode_length steps of {row_bytes} bytes, "
                           "observations included")
    obs_all = np.empty((n_envs, length, *shape), dtype)
    next_all = np.empty((n_envs, length, *shape), dtype)
    state_all = np.empty((n_envs, length, env.n_factors), np.float32)
    next_state_all = np.empty_like(state_all)
    action_all = np.empty((n_envs, length), np.int32)
    reward_all = np.empty((n_envs, length), np.float32)
    done_all = np.empty((n_envs, length), bool)

    st = env.batch_reset(rng, n_envs)
    obs = env.batch_observe(rng, st)
    factors = env.batch_factors(st)
    for t in range(length):
        actions = act(rng, factors)
        st, reward, terminated = env.batch_step(rng, st, actions)
        next_obs = env.batch_observe(rng, st)
        next_factors = env.batch_factors(st)
        obs_all[:, t], next_all[:, t] = obs, next_obs
        state_all[:, t], next_state_all[:, t] = factors, next_factors
        action_all[:, t], reward_all[:, t], done_all[:, t] = actions, reward, terminated
        if terminated.any() and t + 1 < length:
            fresh = env.batch_reset(rng, int(terminated.sum()))
            st = merge(st, fresh, terminated)
            next_obs, next_factors = next_obs.copy(), next_factors.copy()
            next_obs[terminated] = env.batch_observe(rng, fresh)
            next_factors[terminated] = env.batch_factors(fresh)
        obs, factors = next_obs, next_factors

    def flat(a):
        return a.reshape(n_envs * length, *a.shape[2:])[:n]

    return Transitions(obs=flat(obs_all), action=flat(action_all), next_obs=flat(next_all),
                       state=flat(state_all), next_state=flat(next_state_all),
                       reward=flat(reward_all), done=flat(done_all))


def collect_domain(domain: str, n_transitions: int, *, seed: int, generator: str = "current",
                   episode_length: int | None = None, **env_kwargs: Any):
    """Transitions of toy domain ``domain`` (``"dbn_<name>"`` or ``"<name>"``) from ``generator``.

    ``"current"`` is exactly :func:`actlib.envs.collect` of ``dbn_<name>`` (50-step episodes);
    ``"reference"`` collects :class:`ReferenceToyDBN` with ``episode_length`` (default 1: each
    transition from its own ``N(0, I)`` start). Uniform random actions either way. ``env_kwargs``
    change the domain's parameters (:class:`ToyDBN`: ``rho, c, b, sigma``; :class:`ReferenceToyDBN`:
    ``step, b, sigma, obs_noise``).

    Returns:
        :class:`actlib.data.Transitions` (``obs`` ``float32 [N, 16]``, ``state`` ``float32 [N, 4]``).
    """
    name = domain.removeprefix("dbn_") if isinstance(domain, str) else domain
    if check_generator(generator) == "current":
        get_domain(name)
        return collect(f"dbn_{name}", n_transitions, seed=seed, episode_length=episode_length, **env_kwargs)
    env = ReferenceToyDBN(name, **env_kwargs)
    return collect(env, n_transitions, seed=seed,
                   episode_length=REF_EPISODE_LENGTH if episode_length is None else episode_length)
