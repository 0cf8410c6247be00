"""Tests of actlib.methods.camp: each loss term against a plain-loop reference, gradients,
determinism, the stop-gradient of the reward/duration heads, and a tiny end-to-end fit."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import norm

from actlib.envs.options import OptionTransitions
from actlib.methods.camp import (
    CAMPConfig,
    camp,
    camp_batches,
    gaussian_log_density_matrix,
    info_nce,
    previous_index,
    weighted_bce,
)
from actlib.train import fit

STEP = 0.1
MOVES = np.array([[STEP, 0], [-STEP, 0], [0, STEP], [0, -STEP]])


def point_world(n=600, seed=0, d_obs=12):
    """Option dataset of a 2-D point world: 4 options move the point by ±0.1 along x or y, an option
    is initiable when it stays in the unit square; the observation is a fixed random mixing of the
    position and two distractor coordinates that change at random (no option controls them)."""
    rng = np.random.default_rng(seed)
    mix = rng.normal(size=(4, d_obs))
    pos = np.empty((n, 2))
    nxt = np.empty((n, 2))
    option = np.empty(n, np.int32)
    p = rng.uniform(0, 1, 2)
    for t in range(n):
        if t % 10 == 0:
            p = rng.uniform(0, 1, 2)
        allowed = np.flatnonzero(np.all((p + MOVES >= 0) & (p + MOVES <= 1), axis=1))
        option[t] = rng.choice(allowed)
        pos[t], nxt[t] = p, p + MOVES[option[t]]
        p = nxt[t]
    init = lambda q: np.all((q[:, None] + MOVES >= 0) & (q[:, None] + MOVES <= 1), axis=2)  # noqa: E731
    noise = rng.normal(size=(n, 2))
    obs = np.tanh(np.concatenate([pos, noise], 1) @ mix).astype(np.float32)
    next_obs = np.tanh(np.concatenate([nxt, rng.normal(size=(n, 2))], 1) @ mix).astype(np.float32)
    duration = rng.integers(3, 8, n).astype(np.int32)
    return OptionTransitions(
        obs=obs, next_obs=next_obs, state=pos.astype(np.float32), next_state=nxt.astype(np.float32),
        option=option, reward=(-(1 - 0.99 ** duration) / 0.01).astype(np.float32), duration=duration,
        initiation=init(pos), next_initiation=init(nxt), success=np.ones(n, bool),
        episode=(np.arange(n) // 10).astype(np.int32), gamma=0.99, factor_names=("x", "y"),
        option_names=("+x", "-x", "+y", "-y"))


CONFIG = CAMPConfig(latent_dim=3, n_options=4, encoder="mlp", encoder_hidden=(32,), model_hidden=(32,))


def test_previous_index_follows_episodes():
    prev, has = previous_index(np.array([0, 0, 0, 1, 1, 2]))
    np.testing.assert_array_equal(prev, [0, 0, 1, 3, 3, 5])
    np.testing.assert_array_equal(has, [False, True, True, False, True, False])
    b = camp_batches(point_world(30))
    np.testing.assert_array_equal(b["prev_obs"][1], b["obs"][0])
    np.testing.assert_array_equal(b["prev_option"][1], b["option"][0])
    assert not b["has_prev"][10] and b["has_prev"][11]
    with pytest.raises(KeyError):
        camp_batches({"obs": b["obs"]})


def test_info_nce_and_gaussian_matrix_match_loops():
    rng = np.random.default_rng(1)
    x, mean, log_std = rng.normal(size=(3, 5, 2))
    m = np.asarray(gaussian_log_density_matrix(jnp.asarray(x), jnp.asarray(mean), jnp.asarray(log_std)))
    ref = np.array([[norm.logpdf(x[j], mean[i], np.exp(log_std[i])).sum() for j in range(5)] for i in range(5)])
    np.testing.assert_allclose(m, ref, rtol=1e-5, atol=1e-5)
    ref_nce = np.mean([ref[i, i] - logsumexp(ref[i]) for i in range(5)])
    assert float(info_nce(jnp.asarray(ref))) == pytest.approx(ref_nce, rel=1e-5)
    # Golden value: a critic that is +inf-like on the diagonal reaches the log N bound; constant gives 0.
    assert float(info_nce(jnp.eye(4) * 100.0)) + math.log(4) == pytest.approx(math.log(4), abs=1e-6)
    assert float(info_nce(jnp.zeros((4, 4)))) + math.log(4) == pytest.approx(0.0, abs=1e-6)


def test_weighted_bce_matches_loop():
    rng = np.random.default_rng(2)
    logits = rng.normal(size=(8, 3))
    labels = rng.random((8, 3)) < np.array([0.2, 0.5, 0.9])
    labels[0] = [True, True, False]  # every column has both classes
    labels[1] = [False, False, True]
    total = 0.0
    for o in range(3):
        p = labels[:, o].mean()
        for n in range(8):
            y, q = labels[n, o], 1 / (1 + np.exp(-logits[n, o]))
            w = 1 / (2 * p) if y else 1 / (2 * (1 - p))
            total += w * -(np.log(q) if y else np.log(1 - q)) / 8
    assert float(weighted_bce(jnp.asarray(logits), jnp.asarray(labels))) == pytest.approx(total / 3, rel=1e-5)


def test_loss_terms_match_a_plain_loop_reference():
    data = camp_batches(point_world(40))
    batch = {k: jnp.asarray(v[:6]) for k, v in data.items()}
    model = camp(CONFIG, (12,))
    params = model.init(jax.random.key(0))
    key = jax.random.key(3)
    _, aux = model.loss(params, batch, key)
    # Reference: the same noise draws, then every term with loops.
    k1, k2 = jax.random.split(key)
    z = np.asarray(model.encode(params, batch["obs"]), np.float64)
    zn = np.asarray(model.encode(params, batch["next_obs"]), np.float64)
    zt = z + CONFIG.noise_std * np.asarray(jax.random.normal(k1, z.shape))
    znt = zn + CONFIG.noise_std * np.asarray(jax.random.normal(k2, zn.shape))
    mean, log_std = (np.asarray(a, np.float64) for a in model.transition(params, jnp.asarray(zt, jnp.float32),
                                                                         batch["option"]))
    n = 6
    c_t = np.array([[norm.logpdf(znt[j], mean[i], np.exp(log_std[i])).sum() for j in range(n)] for i in range(n)])
    c_g = np.array([[-np.sum((znt[i] - zn[j]) ** 2) / (2 * CONFIG.noise_std ** 2) for j in range(n)]
                    for i in range(n)])
    nce = lambda c: np.mean([c[i, i] - logsumexp(c[i]) for i in range(n)])  # noqa: E731
    assert float(aux["mi_transition"]) == pytest.approx(nce(c_t) + math.log(n), rel=1e-4, abs=1e-4)
    assert float(aux["mi_grounding"]) == pytest.approx(nce(c_g) + math.log(n), rel=1e-4, abs=1e-4)
    assert float(aux["info"]) == pytest.approx(-(nce(c_t) + nce(c_g)), rel=1e-4, abs=1e-4)
    assert float(aux["transition"]) == pytest.approx(-np.mean(np.diag(c_t)), rel=1e-4, abs=1e-4)
    r_sq, k_sq = [], []
    for t in range(n):
        has = bool(batch["has_prev"][t])
        zp = z[t - 1 if has else t] * 0 if not has else np.asarray(model.encode(params, batch["prev_obs"][t:t + 1]))[0]
        op = int(batch["prev_option"][t]) if has else CONFIG.n_options
        r, k = model.reward_duration(params, jnp.asarray(zp[None], jnp.float32), jnp.asarray([op]),
                                     jnp.asarray(z[t:t + 1], jnp.float32), batch["option"][t:t + 1])
        r_sq.append((float(r[0]) - float(batch["reward"][t])) ** 2)
        k_sq.append((float(k[0]) - float(batch["duration"][t])) ** 2)
    assert float(aux["reward"]) == pytest.approx(np.mean(r_sq), rel=1e-4)
    assert float(aux["duration"]) == pytest.approx(np.mean(k_sq), rel=1e-4)


def test_gradients_finite_and_reward_heads_do_not_train_the_encoder():
    data = camp_batches(point_world(40))
    batch = {k: jnp.asarray(v[:16]) for k, v in data.items()}
    model = camp(CONFIG, (12,))
    params = model.init(jax.random.key(0))
    grads = jax.jit(jax.grad(lambda p: model.loss(p, batch, jax.random.key(1))[0]))(params)
    assert all(bool(jnp.all(jnp.isfinite(g))) for g in jax.tree_util.tree_leaves(grads))
    only_rk = CAMPConfig(**{**CONFIG.__dict__, "lambda_info": 0.0, "lambda_init": 0.0, "lambda_T": 0.0})
    m2 = camp(only_rk, (12,))
    g2 = jax.jit(jax.grad(lambda p: m2.loss(p, batch, jax.random.key(1))[0]))(params)
    enc = jax.tree_util.tree_leaves(g2["params"]["encoder"])
    assert all(float(jnp.abs(g).max()) == 0.0 for g in enc)  # f_φ fixed for L_R, L_κ
    heads = jax.tree_util.tree_leaves(g2["params"]["reward_head"])
    assert any(float(jnp.abs(g).max()) > 0 for g in heads)


def test_fit_is_deterministic_and_info_loss_decreases():
    data = camp_batches(point_world(600))
    model = camp(CONFIG, (12,))
    r1 = fit(model.loss, model.init, data, steps=200, batch_size=64, seed=0, progress=False, chunk_size=50)
    r2 = fit(model.loss, model.init, data, steps=50, batch_size=64, seed=0, progress=False, chunk_size=50)
    np.testing.assert_array_equal(r1.losses[:50], r2.losses)
    info = r1.aux["info"]
    assert info[-30:].mean() < info[:30].mean() - 0.5
    assert r1.aux["initiation_accuracy"][-30:].mean() > r1.aux["initiation_accuracy"][:20].mean()


def test_pixel_inputs_and_config_validation():
    model = camp(CAMPConfig(latent_dim=2, n_options=4, encoder="cnn", cnn_channels=(4,), cnn_strides=(2,),
                            encoder_hidden=(8,), model_hidden=(8,)), (8, 8))
    params = model.init(jax.random.key(0))
    assert model.encode(params, jnp.zeros((3, 8, 8))).shape == (3, 2)
    with pytest.raises(ValueError):
        CAMPConfig(noise_std=0.0)
    with pytest.raises(ValueError):
        CAMPConfig(encoder="rnn")


def test_experiment_cells_and_curve_arrays():
    from actlib.experiments import camp as ch5

    assert [c.name for c in ch5.runs("quick")] == ["ch5_pinball_camp"]
    full = ch5.runs("full")
    assert [c.name for c in full] == ["ch5_pinball_camp", "ch5_pinball_camp_controls",
                                      "ch5_pinball_camp_controls_validation", "ch5_antmaze_camp",
                                      *(f"ch5_antmaze_planning_seed{s}" for s in range(5))]
    assert full[0].seeds == full[3].seeds == (0, 1, 2, 3, 4) and full[0].n_goals == 8  # the thesis's seeds and goals
    assert ch5.make_cell(mode="quick").config_hash != ch5.make_cell(mode="full").config_hash
    with pytest.raises(KeyError):
        ch5.runs("quick", domains=["mars"])
    with pytest.raises(KeyError):
        ch5.runs("quick", methods=["dreamer"])
    fake = {"curves": [[{"camp": [(10, 0.0), (20, 1.0)], "ddqn": [(1, 0.5), (2, 0.5)]},
                        {"camp": [(30, 1.0), (40, 1.0)], "ddqn": [(3, 0.0), (4, 1.0)]}]]}
    c = ch5.curve_arrays(fake)
    np.testing.assert_allclose(c["camp"]["steps"], [20, 30])
    np.testing.assert_allclose(c["camp"]["success_mean"], [0.5, 1.0])
    np.testing.assert_allclose(c["ddqn"]["success_std"], [0.25, 0.25])


def test_goal_accuracy_counts_recall_and_false_positives():
    from actlib.experiments import camp as ch5

    scores = ch5.goal_accuracy([True, False, True, False], [True, True, False, False])
    assert scores == {"goal_recall": 0.5, "goal_false_positive_rate": 0.5, "goal_arrivals": 2}
    assert ch5.goal_accuracy([False, True], [False, False])["goal_recall"] is None  # no arrival to recall
    with pytest.raises(ValueError, match="predicted and reached"):
        ch5.goal_accuracy([True], [True, False])


def test_transition_error_is_zero_for_a_perfect_model_and_normalised_by_the_spread():
    from types import SimpleNamespace

    from actlib.experiments import camp as ch5

    rng = np.random.default_rng(0)
    obs = rng.normal(size=(200, 2)).astype(np.float32)
    shift = np.float32(0.5)
    data = SimpleNamespace(obs=obs, next_obs=obs + shift, option=np.zeros(200, np.int32))
    model = SimpleNamespace(encode=lambda params, x: x, transition=lambda params, z, o: (z + shift, None))
    error = ch5.transition_error(model, None, data)
    spread = ((data.next_obs - data.next_obs.mean(0)) ** 2).sum(-1).mean()
    assert error["model_nmse"] == pytest.approx(0.0, abs=1e-9)
    assert error["identity_nmse"] == pytest.approx(2 * shift**2 / spread, rel=1e-5)
