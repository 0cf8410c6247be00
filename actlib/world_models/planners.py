"""Shooting planners over categorical action sequences (Figure 3.5a): random shooting and the
cross-entropy method.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from actlib import checks
from actlib.world_models.model import StepFn

__all__ = ["rollout_returns", "random_shooting", "cem"]

def rollout_returns(step_fn: StepFn, z0, actions, *, discount: float = 0.99):
    """Discounted return of each action sequence from ``z0`` in a model, with terminations.

    ``G = sum_t discount^t alive_t r_t`` with ``alive_0 = 1`` and ``alive_{t+1} = alive_t (1 - d_t)``:
    with ``done = r = p(success)`` (see :func:`model_step`) ``G`` is the discounted probability
    that the first success happens within the horizon.

    Args:
        step_fn: ``(z [K], a []) -> (z' [K], r [], done [])``.
        z0: ``float [K]``.
        actions: ``int [P, H]`` candidate sequences.

    Returns:
        ``float [P]``.
    """
    def one(seq):
        def body(carry, a):
            z, alive, disc = carry
            z_next, r, d = step_fn(z, a)
            return (z_next, alive * (1 - d), disc * discount), disc * alive * r

        _, rewards = jax.lax.scan(body, (z0, jnp.ones(()), jnp.ones(())), seq)
        return rewards.sum()

    return jax.vmap(one)(actions)


def _check_planner(n_actions, horizon, population):
    return (checks.positive_int("n_actions", n_actions), checks.positive_int("horizon", horizon),
            checks.positive_int("population", population))


def random_shooting(step_fn: StepFn, z0, key, *, n_actions: int, horizon: int, population: int,
                    discount: float = 0.99):
    """Random shooting (Rao 2009; Nagabandi et al. 2018): the best of ``population`` uniform
    random action sequences of length ``horizon``, scored by :func:`rollout_returns`.

    Returns:
        ``(first_action int [], best_return float [], best_sequence int [H])``. Ties (e.g. no
        sequence reaches any reward) resolve to the first best sequence, itself uniformly random.
    """
    n_actions, horizon, population = _check_planner(n_actions, horizon, population)
    seqs = jax.random.randint(key, (population, horizon), 0, n_actions)
    returns = rollout_returns(step_fn, z0, seqs, discount=discount)
    best = jnp.argmax(returns)
    return seqs[best, 0], returns[best], seqs[best]


def cem(step_fn: StepFn, z0, key, *, n_actions: int, horizon: int, population: int,
        n_elites: int | None = None, iterations: int = 4, smoothing: float = 0.1,
        discount: float = 0.99):
    """Cross-entropy method over categorical action sequences (Rubinstein 1999; Busoniu et al.).

    Keeps independent per-step categorical distributions ``q_t(a)`` (``[H, |A|]``, uniform at
    first); each iteration samples ``population`` sequences, keeps the ``n_elites`` best by
    :func:`rollout_returns`, and sets ``q <- smoothing * q + (1 - smoothing) * freq(elites)``.

    Args:
        n_elites: default ``max(1, population // 10)``.
        iterations: CEM iterations (>= 1).
        smoothing: weight of the previous distribution in ``[0, 1)``.

    Returns:
        ``(first_action, best_return, best_sequence)``: the best sequence sampled over all
        iterations (not the mode of ``q``, which may never have been evaluated).
    """
    n_actions, horizon, population = _check_planner(n_actions, horizon, population)
    n_elites = max(1, population // 10) if n_elites is None else checks.positive_int("n_elites", n_elites)
    if n_elites > population:
        raise ValueError(f"n_elites ({n_elites}) exceeds population ({population})")
    iterations = checks.positive_int("iterations", iterations)
    checks.real("smoothing", smoothing, low=0.0, high=1.0, high_open=True)

    def body(carry, key):
        logp, best_ret, best_seq = carry
        seqs = jax.random.categorical(key, logp, shape=(population, horizon))
        returns = rollout_returns(step_fn, z0, seqs, discount=discount)
        top_ret, top = jax.lax.top_k(returns, n_elites)
        freq = jax.nn.one_hot(seqs[top], n_actions).mean(0)               # [H, |A|]
        probs = smoothing * jnp.exp(logp) + (1 - smoothing) * freq
        better = top_ret[0] > best_ret
        best_seq = jnp.where(better, seqs[top[0]], best_seq)
        best_ret = jnp.where(better, top_ret[0], best_ret)
        return (jnp.log(probs + 1e-12), best_ret, best_seq), None

    logp0 = jnp.full((horizon, n_actions), -math.log(n_actions))
    init = (logp0, jnp.array(-jnp.inf), jnp.zeros((horizon,), jnp.int32))
    (_, best_ret, best_seq), _ = jax.lax.scan(body, init, jax.random.split(key, iterations))
    return best_seq[0], best_ret, best_seq
