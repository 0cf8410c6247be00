"""Tests for actlib.world_models and actlib.experiments.planning (thesis §3.4, Figure 3.5)."""

from __future__ import annotations

import functools
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import norm

from actlib import world_models as wm

TINY = wm.WorldModelConfig(hidden=16, steps=40, reward_steps=40, batch_size=64)


# ------------------------------------------------------------------ likelihood and models


def test_gaussian_nll_matches_closed_form():
    rng = np.random.default_rng(0)
    mean, target = rng.normal(size=(2, 7, 3))
    log_std = rng.normal(scale=0.5, size=(7, 3))
    ours = np.asarray(wm.gaussian_nll(mean, log_std, target))
    np.testing.assert_allclose(ours, -norm.logpdf(target, loc=mean, scale=np.exp(log_std)), rtol=1e-5)
    # Standard normal at its mean: 0.5 log(2 pi).
    assert float(wm.gaussian_nll(0.0, 0.0, 0.0)) == pytest.approx(0.5 * math.log(2 * math.pi))


@functools.cache
def _random_params(variant, k, n_actions, seed=0):
    @jax.jit
    def make(key):
        params = wm.init_transition(key, variant, k, n_actions, TINY)
        # The last layer starts at zero; randomise every leaf so outputs depend on the inputs.
        leaves, tree = jax.tree_util.tree_flatten(params)
        keys = jax.random.split(jax.random.fold_in(key, 1), len(leaves))
        return jax.tree_util.tree_unflatten(
            tree, [x + 0.3 * jax.random.normal(kk, x.shape) for x, kk in zip(leaves, keys, strict=True)])

    return make(jax.random.key(seed))


def test_factored_model_ignores_masked_inputs_exactly():
    k, n_actions = 4, 3
    params = _random_params("factored", k, n_actions)
    mask = jnp.array([[1, 0, 0, 0, 1],
                      [1, 1, 0, 0, 0],
                      [0, 0, 0, 1, 0],     # no self edge: the residual must be masked too
                      [0, 0, 1, 1, 1]], jnp.float32)
    z = jax.random.normal(jax.random.key(3), (5, k))
    a = jnp.array([0, 1, 2, 1, 0])

    @jax.jit
    def jacobians(z):
        # d output[b, child] / d z[b, parent], for the mean and the log-std.
        def f(z_row, a_row):
            return wm.apply_transition(params, "factored", z_row[None], a_row[None], n_actions, mask, TINY)

        jac = jax.vmap(jax.jacrev(f), in_axes=(0, 0))(z, a)       # each [B, 1, K, K]
        return jac[0][:, 0], jac[1][:, 0]

    jac_mean, jac_log_std = (np.asarray(j) for j in jacobians(z))
    masked = np.asarray(mask[:, :k]) == 0
    assert np.all(jac_mean[:, masked] == 0.0) and np.all(jac_log_std[:, masked] == 0.0)
    assert np.all(np.any(jac_mean[:, ~masked] != 0.0, axis=0))  # parents do reach their child
    # The action column: changing the action moves only heads with an action parent.
    apply = jax.jit(lambda a: wm.apply_transition(params, "factored", z, a, n_actions, mask, TINY))
    (m0, s0), (m1, s1) = apply(jnp.zeros(5, jnp.int32)), apply(jnp.full(5, 2))
    changed = np.asarray(jnp.any(m0 != m1, axis=0) | jnp.any(s0 != s1, axis=0))
    np.testing.assert_array_equal(changed, np.asarray(mask[:, -1], bool))


def test_per_sample_masks_match_a_shared_mask():
    k, n_actions = 4, 3
    params = _random_params("factored", k, n_actions)
    mask = jnp.array([[1, 0, 1, 0, 0], [0, 1, 0, 1, 1], [1, 1, 1, 1, 1], [0, 0, 0, 0, 1]], jnp.float32)
    z = jax.random.normal(jax.random.key(0), (4, k))
    a = jnp.array([0, 1, 1, 0])
    apply = jax.jit(lambda m: wm.apply_transition(params, "factored", z, a, n_actions, m, TINY))
    for x, y in zip(apply(mask), apply(jnp.broadcast_to(mask, (4, k, k + 1))), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-6)


def _linear_dbn(n=2_000, seed=0):
    """A sparse linear DBN with K = 4 and 3 actions, and its mask [K, K + 1]."""
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(n, 4)).astype(np.float32)
    a = rng.integers(0, 3, n)
    push = np.array([0.0, 1.0, -1.0], np.float32)[a]
    z_next = np.stack([0.9 * z[:, 0] + push,
                       0.8 * z[:, 1] + 0.7 * z[:, 0],
                       0.9 * z[:, 2],
                       0.5 * z[:, 3] + 0.8 * z[:, 2] - push], axis=1)
    z_next = (z_next + 0.1 * rng.normal(size=z_next.shape)).astype(np.float32)
    mask = np.zeros((4, 5), int)
    mask[0, [0, 4]] = mask[1, [0, 1]] = mask[2, 2] = mask[3, [2, 3, 4]] = 1
    return z, a, z_next, mask


def test_enco_recovers_a_sparse_linear_dbn():
    z, a, z_next, true_mask = _linear_dbn()
    # lambda = 0.1 nats: measured to recover the mask for seeds 0-3 at this budget (0.05 kept a
    # spurious edge for one seed of three).
    result = wm.learn_structure(z, a, z_next, n_actions=3, steps=400, batch_size=128, sparsity=0.1,
                                gamma_learning_rate=3e-2, config=wm.WorldModelConfig(hidden=16), seed=0)
    np.testing.assert_array_equal(result.mask, true_mask)
    assert result.edge_prob.shape == (4, 5) and result.losses.shape == (400,)


def test_reward_model_ranks_rewarded_actions_first():
    # (Transition fitting runs end to end in test_run_planning_smoke_expert.)
    z, a, _, _ = _linear_dbn(n=500)
    model = wm.WorldModel("vanilla", 3, z.mean(0), z.std(0), None, None, None, TINY, 0.0)
    reward = (a == 1).astype(np.float32)
    model = wm.fit_reward(model, z, a, reward, seed=0)
    p = np.asarray(wm.reward_prob(model, z, a))
    assert p.shape == (500,) and p[a == 1].mean() > p[a != 1].mean()


# ------------------------------------------------------------------ NMSE over the horizon


def _drift_trajectories(e=6, t=12, k=2, seed=0):
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 3, (e, t))
    shift = np.array([[0.0, 0.0], [1.0, -0.5], [-1.0, 0.5]], np.float32)
    z = np.zeros((e, t + 1, k), np.float32)
    z[:, 0] = rng.normal(size=(e, k))
    for i in range(t):
        z[:, i + 1] = z[:, i] + shift[actions[:, i]]
    return z, actions, shift


def test_nmse_of_a_perfect_model_is_zero_and_of_the_mean_is_about_one():
    z, actions, shift = _drift_trajectories()
    perfect = wm.nmse_over_horizon(lambda z, a: z + jnp.asarray(shift)[a], z, actions, 5)
    np.testing.assert_allclose(perfect, 0.0, atol=1e-10)
    # i.i.d. latents: the best predictor of z' is the mean, scoring NMSE = 1 + mean^2 / var ~ 1.
    rng = np.random.default_rng(1)
    iid = rng.normal(size=(50, 41, 3)).astype(np.float32)
    acts = rng.integers(0, 2, (50, 40))
    mean_model = wm.nmse_over_horizon(lambda z, a: jnp.zeros_like(z), iid, acts, 4)
    assert mean_model.shape == (4,)
    np.testing.assert_allclose(mean_model, 1.0, atol=0.05)


def test_nmse_over_horizon_rejects_bad_input():
    z, actions, _ = _drift_trajectories()
    f = lambda z, a: z  # noqa: E731
    with pytest.raises(ValueError, match="horizon"):
        wm.nmse_over_horizon(f, z, actions, 13)
    with pytest.raises(ValueError, match=r"\[E, T \+ 1, K\]"):
        wm.nmse_over_horizon(f, z[:, :-1], actions, 2)
    with pytest.raises(ValueError, match="valid"):
        wm.nmse_over_horizon(f, z, actions, 2, valid=np.ones((2, 2), bool))


# ------------------------------------------------------------------ planners


GOAL = 3.0


def _line_step(z, a):
    """1-D line: a = 0 stays, 1 moves left, 2 moves right; reward (and the end) at z = GOAL."""
    z_next = jnp.clip(z + jnp.array([0.0, -1.0, 1.0])[a], -10.0, 10.0)
    r = (jnp.abs(z_next[0] - GOAL) < 0.5).astype(jnp.float32)
    return z_next, r, r


@pytest.mark.parametrize("planner", ["rs", "cem"])
def test_planners_solve_a_line(planner):
    if planner == "rs":
        plan = jax.jit(lambda z, key: wm.random_shooting(_line_step, z, key, n_actions=3, horizon=5,
                                                         population=64)[0])
    else:
        plan = jax.jit(lambda z, key: wm.cem(_line_step, z, key, n_actions=3, horizon=5,
                                             population=32, n_elites=4, iterations=3)[0])
    successes, lengths = 0, []
    for seed in range(20):
        z, key = jnp.zeros(1), jax.random.key(seed)
        for t in range(8):                       # MPC: replan at every step
            key, sub = jax.random.split(key)
            z, r, _ = _line_step(z, plan(z, sub))
            if r > 0:
                successes += 1
                lengths.append(t + 1)
                break
    assert successes >= 19
    assert np.mean(lengths) <= 3.5               # discounting prefers the shortest path (3 steps)


def test_rollout_returns_stop_after_termination():
    seqs = jnp.array([[2, 2, 2, 2, 2], [2, 2, 2, 0, 0], [1, 1, 1, 1, 1]])
    g = np.asarray(wm.rollout_returns(_line_step, jnp.zeros(1), seqs, discount=0.5))
    # Reaching the goal at the 3rd step pays 0.5^2 once (the episode ends there).
    np.testing.assert_allclose(g, [0.25, 0.25, 0.0])


def test_planner_arguments_are_checked():
    with pytest.raises(ValueError, match="horizon"):
        wm.random_shooting(_line_step, jnp.zeros(1), jax.random.key(0), n_actions=3, horizon=0, population=4)
    with pytest.raises(ValueError, match="n_elites"):
        wm.cem(_line_step, jnp.zeros(1), jax.random.key(0), n_actions=3, horizon=2, population=4, n_elites=5)
    with pytest.raises(ValueError, match="smoothing"):
        wm.cem(_line_step, jnp.zeros(1), jax.random.key(0), n_actions=3, horizon=2, population=4, smoothing=1.0)


# ------------------------------------------------------------------ validation


def test_bad_inputs_raise_value_errors():
    z, a, z_next, mask = _linear_dbn(n=200)
    with pytest.raises(ValueError, match="variant"):
        wm.fit_transition(z, a, z_next, variant="dense", n_actions=3)
    with pytest.raises(ValueError, match=r"mask must have shape"):
        wm.fit_transition(z, a, z_next, variant="factored", n_actions=3, mask=mask[:, :-1])
    with pytest.raises(ValueError, match="0 or 1"):
        wm.fit_transition(z, a, z_next, variant="factored", n_actions=3, mask=mask * 2)
    with pytest.raises(ValueError, match="no mask"):
        wm.fit_transition(z, a, z_next, variant="vanilla", n_actions=3, mask=mask)
    with pytest.raises(ValueError, match="actions must lie"):
        wm.fit_transition(z, a, z_next, variant="vanilla", n_actions=2)
    with pytest.raises(ValueError, match="same shape"):
        wm.fit_transition(z, a, z_next[:, :3], variant="vanilla", n_actions=3)
    with pytest.raises(ValueError, match=r"\[N, K\]"):
        wm.learn_structure(z[:, 0], a, z_next[:, 0], n_actions=3)
    with pytest.raises(ValueError, match="NaN"):
        wm.learn_structure(np.full_like(z, np.nan), a, z_next, n_actions=3)
    with pytest.raises(ValueError, match="batch_size"):
        wm.fit_transition(z, a, z_next, variant="vanilla", n_actions=3, config=wm.WorldModelConfig(batch_size=500))
    with pytest.raises(ValueError, match="nll_beta"):
        wm.WorldModelConfig(nll_beta=2.0)
    model = wm.WorldModel("vanilla", 3, z.mean(0), z.std(0), None, None, None, TINY, 0.0)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        wm.fit_reward(model, z, a, np.full(200, 2.0, np.float32))
    with pytest.raises(ValueError, match="no reward model"):
        wm.reward_prob(model, z, a)


# ------------------------------------------------------------------ the §3.4 experiment


def test_run_planning_smoke_expert():
    from actlib.experiments.planning import make_planning_config, run_planning

    config = make_planning_config(
        mode="quick", n_train=600, n_eval_trajectories=2, episode_length=30, nmse_horizon=3,
        model_steps=20, reward_steps=20, structure_steps=20, hidden=16, horizons=(2,),
        population=16, cem_iterations=2, cem_elites=4, n_episodes=2, max_steps=2)
    result = run_planning("expert", None, config=config)
    json.dumps(result)                                    # JSON-ready
    assert result["representation"] == "expert" and result["latent_dim"] == 6
    (row,) = result["per_seed"]
    assert np.array(row["structure"]["mask"]).shape == (6, 7)
    for variant in wm.VARIANTS:
        assert len(row["nmse"][variant]) == 3 and all(np.isfinite(row["nmse"][variant]))
        for planner in ("rs", "cem"):
            runs = row["planning"][variant][planner]
            assert set(runs) == {"2"}
            assert len(runs["2"]["successes"]) == 2
            assert 0.0 <= row["best"][variant][planner]["success_rate"] <= 1.0
    assert len(result["summary"]["nmse"]["factored"]) == 3


def test_planning_config_validation():
    from actlib.experiments.planning import make_planning_config, run_planning

    with pytest.raises(ValueError, match="unknown PlanningConfig"):
        make_planning_config(mode="quick", horizon=3)
    with pytest.raises(ValueError, match="planners"):
        make_planning_config(mode="quick", planners=("mcts",))
    with pytest.raises(ValueError, match="horizons"):
        make_planning_config(mode="quick", horizons=(0,))
    with pytest.raises(ValueError, match="representation_name"):
        run_planning("", None)
    with pytest.raises(ValueError, match="encode_fn"):
        run_planning("acf", encode_fn=3)
    with pytest.raises(ValueError, match=r"mask must be"):
        run_planning("expert", None, mask=np.ones((6, 6)))


def _taxi_transitions():
    """Every valid Taxi state (taxi cell x passenger place x goal) under every action."""
    from actlib.envs.taxi import DEPOTS, SIZE, Taxi

    env = Taxi()
    cell, where, goal, action = (g.ravel() for g in np.meshgrid(
        np.arange(SIZE * SIZE), np.arange(5), np.arange(4), np.arange(6), indexing="ij"))
    taxi = np.stack([cell % SIZE, cell // SIZE], axis=1)
    riding = where == 4
    st = {"taxi": taxi, "passenger": np.where(riding[:, None], taxi, DEPOTS[np.minimum(where, 3)]),
          "riding": riding, "goal": goal, "delivered": np.zeros(len(cell), bool)}
    nxt, _, _ = env.batch_step(np.random.default_rng(0), st, action)
    return env.batch_factors(st), action, env.batch_factors(nxt)


def _is_function_of(parents: np.ndarray, child: np.ndarray) -> bool:
    _, group = np.unique(parents, axis=0, return_inverse=True)
    first = np.full(group.max() + 1, np.nan)
    first[group[::-1]] = child[::-1]
    return bool(np.all(first[group] == child))


def test_taxi_dbn_mask_matches_the_environment():
    from actlib.experiments.planning import TAXI_DBN_MASK

    s, a, s_next = _taxi_transitions()
    inputs = np.concatenate([s, a[:, None].astype(np.float32)], axis=1)      # [N, K + 1]
    for k in range(6):
        parents = inputs[:, TAXI_DBN_MASK[k] == 1]
        assert _is_function_of(parents, s_next[:, k]), k
    # Each edge of the mask is needed, given the others (no parent is redundant in it) ...
    for k in range(6):
        for j in np.flatnonzero(TAXI_DBN_MASK[k]):
            keep = TAXI_DBN_MASK[k].copy()
            keep[j] = 0
            redundant = _is_function_of(inputs[:, keep == 1], s_next[:, k])
            # ... except the taxi's coordinate for the passenger's own (equal while riding).
            assert redundant == ((k, j) in ((2, 0), (3, 1))), (k, j)
