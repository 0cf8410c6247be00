"""ACF (Algorithm 1): vectorised losses against plain loops, energy arrays against per-row calls."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from actlib.methods.acf import ACFConfig, ACFModel, acf, acf_losses, candidate_index


def _log_softmax(values):
    m = max(values)
    return [v - m - math.log(sum(math.exp(u - m) for u in values)) for v in values]


def _log_sigmoid(x):
    return -math.log1p(math.exp(-x))


def _loop_losses(pair, act_e, logits, actions, noop, policy_correction=True, zeta="density_ratio"):
    """Algorithm 1, lines 7-12, written as literal loops over the batch and the actions (ζ of
    line 8 with the classifier's action ``a``, or ``"as_written"`` with the transition's ``a^n``)."""
    n, n_actions = act_e.shape
    align = fwd = inv = pi = 0.0
    for i in range(n):
        log_pi = _log_softmax(list(logits[i]))
        prior = log_pi if policy_correction else [0.0] * n_actions
        fwd -= _log_softmax(list(pair[i]))[0]  # column 0 holds the positive
        inv -= _log_softmax([act_e[i, a] + prior[a] for a in range(n_actions)])[actions[i]]
        pi -= log_pi[actions[i]]
        for a in range(n_actions):
            if a == noop:
                continue
            own = a if zeta == "density_ratio" else actions[i]
            logit = (act_e[i, a] - act_e[i, noop]) + (prior[own] - prior[noop])
            if actions[i] == a:
                align -= _log_sigmoid(logit)
            else:
                align -= _log_sigmoid(-logit)  # log(1 - σ(x)) = log σ(-x)
    return {"align": align / n, "fwd": fwd / n, "inv": inv / n, "pi": pi / n}


@pytest.mark.parametrize("noop, policy_correction, zeta", [(0, True, "density_ratio"), (2, True, "density_ratio"),
                                                          (0, False, "density_ratio"), (0, True, "as_written"),
                                                          (2, True, "as_written")])
def test_losses_match_plain_loops(noop, policy_correction, zeta):
    rng = np.random.default_rng(0)
    n, n_actions = 6, 4
    pair = rng.normal(size=(n, n)) * 2
    act_e = rng.normal(size=(n, n_actions)) * 2
    logits = rng.normal(size=(n, n_actions))
    actions = rng.integers(0, n_actions, n)
    got = acf_losses(jnp.asarray(pair), jnp.asarray(act_e), jnp.asarray(logits), jnp.asarray(actions),
                     noop_action=noop, policy_correction=policy_correction, zeta=zeta)
    expected = _loop_losses(pair, act_e, logits, actions, noop, policy_correction, zeta)
    for name, value in expected.items():
        np.testing.assert_allclose(float(got[name]), value, rtol=1e-5, err_msg=name)


def test_policy_enters_align_and_inv_only_through_stop_gradient():
    rng = np.random.default_rng(1)
    args = [jnp.asarray(rng.normal(size=s)) for s in ((5, 5), (5, 3), (5, 3))]
    actions = jnp.asarray(rng.integers(0, 3, 5))

    def part(logits, name):
        return acf_losses(args[0], args[1], logits, actions)[name]

    for name in ("align", "inv", "fwd"):
        assert np.allclose(jax.grad(part)(args[2], name), 0.0), name
    assert not np.allclose(jax.grad(part)(args[2], "pi"), 0.0)


def test_energy_arrays_match_per_row_evaluation():
    config = ACFConfig(n_factors=3, n_actions=4)
    model = ACFModel(config, (5,))
    key = jax.random.key(0)
    z, z_next = jax.random.normal(key, (2, 4, 3))
    actions = jnp.array([0, 3, 1, 2])
    params = model.init(key, jnp.zeros((2, 5)), jnp.zeros(2, jnp.int32), jnp.zeros((2, 5)))
    candidates = candidate_index(None, 4, None)
    pair, act_e, logits = model.apply(params, z, actions, z_next, candidates, method=ACFModel.terms)
    assert pair.shape == (4, 4) and act_e.shape == (4, 4) and logits.shape == (4, 4)

    @jax.jit
    def energy_sum(z_row_next, a, z_row):  # Σ_k E^k(z'^k, a, z) for one (z, a, z') triple
        return model.apply(params, z_row_next[None], a[None], z_row[None],
                           method=lambda m, *x: m.energies(*x)).sum()

    def energy(z_row_next, a, z_row):
        return float(energy_sum(z_row_next, jnp.asarray(a), z_row))

    for i in range(4):
        for j in range(4):
            column = int(candidates[i, j])
            np.testing.assert_allclose(pair[i, j], energy(z_next[column], int(actions[i]), z[i]), rtol=1e-5)
        for a in range(4):
            np.testing.assert_allclose(act_e[i, a], energy(z_next[i], a, z[i]), rtol=1e-5)


def test_each_factor_energy_reads_only_its_own_next_latent():
    config = ACFConfig(n_factors=3, n_actions=2)
    model = ACFModel(config, (4,))
    params = model.init(jax.random.key(0), jnp.zeros((2, 4)), jnp.zeros(2, jnp.int32), jnp.zeros((2, 4)))
    z = jnp.ones((1, 3))

    def per_factor(z_next):
        return model.apply(params, z_next, jnp.array([1]), z, method=lambda m, *x: m.energies(*x))[0]

    jac = jax.jacobian(per_factor)(jnp.array([[0.1, -0.2, 0.3]]))[:, 0, :]  # [K (energy), K (z')]
    assert np.allclose(jac * (1 - np.eye(3)), 0.0) and np.all(np.abs(np.diag(jac)) > 0)


def test_loss_is_finite_with_finite_gradients_and_deterministic():
    method = acf(ACFConfig(n_factors=2, n_actions=5), (6,))
    params = method.init(jax.random.key(0))
    rng = np.random.default_rng(0)
    batch = {"obs": jnp.asarray(rng.normal(size=(16, 6)), jnp.float32),
             "action": jnp.asarray(rng.integers(0, 5, 16), jnp.int32),
             "next_obs": jnp.asarray(rng.normal(size=(16, 6)), jnp.float32)}
    loss_and_grad = jax.jit(jax.value_and_grad(method.loss, has_aux=True))
    (value, parts), grads = loss_and_grad(params, batch, jax.random.key(1))
    (again, _), _ = loss_and_grad(params, batch, jax.random.key(1))
    assert np.isfinite(float(value)) and float(value) == float(again)
    assert set(parts) == {"align", "fwd", "inv", "pi"}
    assert all(np.all(np.isfinite(g)) for g in jax.tree_util.tree_leaves(grads))


@pytest.mark.parametrize("encoder", ["mlp", "cnn"])
def test_image_observations_are_encoded(encoder):
    method = acf(ACFConfig(n_factors=2, n_actions=3, encoder=encoder, encoder_hidden=(32,)), (12, 12, 3))
    params = method.init(jax.random.key(0))
    z = method.encode(params, jnp.zeros((4, 12, 12, 3), jnp.uint8))
    assert z.shape == (4, 2) and np.all(np.abs(np.asarray(z)) <= 1)


def test_unbounded_latents_are_the_bounded_ones_before_the_tanh():
    """``encoder_bounded=False`` drops only the final tanh: same parameters, z_bounded = tanh(z)."""
    obs = jax.random.normal(jax.random.key(1), (6, 5)) * 50.0
    bounded = acf(ACFConfig(n_factors=2, n_actions=3), (5,))
    linear = acf(ACFConfig(n_factors=2, n_actions=3, encoder_bounded=False), (5,))
    params = bounded.init(jax.random.key(0))
    z = np.asarray(linear.encode(params, obs))
    np.testing.assert_allclose(np.asarray(bounded.encode(params, obs)), np.tanh(z), rtol=1e-5, atol=1e-6)
    assert np.abs(z).max() > 1.0


@pytest.mark.parametrize("kwargs, message", [
    (dict(n_factors=0, n_actions=3), "n_factors"),
    (dict(n_factors=2, n_actions=1), "no-op"),
    (dict(n_factors=2, n_actions=3, noop_action=3), "noop_action"),
    (dict(n_factors=2, n_actions=3, noise_std=-1.0), "noise_std"),
    (dict(n_factors=2, n_actions=3, lambda_align=0, lambda_fwd=0, lambda_inv=0, lambda_pi=0), "weights"),
])
def test_bad_configs_are_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ACFConfig(**kwargs)


def test_candidate_index_puts_the_positive_first():
    full = np.asarray(candidate_index(None, 5, None))
    assert np.array_equal(full[:, 0], np.arange(5))
    assert all(sorted(row) == list(range(5)) for row in full)
    sampled = np.asarray(candidate_index(jax.random.key(0), 50, 8))
    assert sampled.shape == (50, 8) and np.array_equal(sampled[:, 0], np.arange(50))
    assert np.all(sampled[:, 1:] != np.arange(50)[:, None])  # negatives are other transitions
    assert np.all((sampled >= 0) & (sampled < 50))


def test_the_two_readings_of_zeta_differ_only_off_the_transitions_own_action():
    rng = np.random.default_rng(3)
    pair, act_e, logits = (jnp.asarray(rng.normal(size=shape)) for shape in ((6, 6), (6, 4), (6, 4)))
    actions = jnp.asarray(rng.integers(1, 4, 6))
    both = [acf_losses(pair, act_e, logits, actions, zeta=z) for z in ("density_ratio", "as_written")]
    assert float(both[0]["align"]) != pytest.approx(float(both[1]["align"]))
    for name in ("fwd", "inv", "pi"):
        assert float(both[0][name]) == pytest.approx(float(both[1][name]))
    uniform = jnp.zeros((6, 4))  # a uniform policy makes every ζ zero under either reading
    assert float(acf_losses(pair, act_e, uniform, actions, zeta="as_written")["align"]) == pytest.approx(
        float(acf_losses(pair, act_e, uniform, actions)["align"]))
    with pytest.raises(ValueError, match="zeta"):
        ACFConfig(2, 3, zeta="posterior")
