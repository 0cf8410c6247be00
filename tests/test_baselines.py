"""Baselines GCL, Markov (MSA), DMS and VAE: losses against plain loops and closed forms, masks,
determinism, shapes, a tiny end-to-end fit on Grid2D, and config validation."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from actlib.envs import collect
from actlib.methods.dms import DMSConfig, DMSModel, dms, dms_graphs, gumbel_sigmoid
from actlib.methods.gcl import GCLConfig, GCLModel, gcl, gcl_loss
from actlib.methods.markov import MarkovConfig, markov, markov_losses
from actlib.methods.vae import VAEConfig, diag_gaussian_kl, reconstruction_nll, vae
from actlib.nn.decoders import CNNDecoder, MLPDecoder, make_decoder
from actlib.train import fit

SMALL = dict(encoder_hidden=(32,))
DMS_SMALL = dict(decoder_hidden=(32,), transition_hidden=(16,), **SMALL)
METHODS = {
    "gcl": lambda shape, **kw: gcl(GCLConfig(n_factors=2, n_actions=5, **SMALL, **kw), shape),
    "markov": lambda shape, **kw: markov(MarkovConfig(n_factors=2, n_actions=5, **SMALL, **kw), shape),
    "dms": lambda shape, **kw: dms(DMSConfig(n_factors=2, n_actions=5, **DMS_SMALL, **kw), shape),
    "vae": lambda shape, **kw: vae(VAEConfig(n_factors=2, n_actions=5, decoder_hidden=(32,), **SMALL, **kw), shape),
}


def _log_sigmoid(x):
    return -math.log1p(math.exp(-x)) if x > -30 else x


def _log_softmax(values):
    m = max(values)
    return [v - m - math.log(sum(math.exp(u - m) for u in values)) for v in values]


def _feature_batch(n=16, d=6, seed=0):
    rng = np.random.default_rng(seed)
    return {"obs": jnp.asarray(rng.normal(size=(n, d)), jnp.float32),
            "action": jnp.asarray(rng.integers(0, 5, n), jnp.int32),
            "next_obs": jnp.asarray(rng.normal(size=(n, d)), jnp.float32)}


@pytest.fixture(scope="module")
def grid2d():
    return collect("grid2d", 2000, seed=0)


@pytest.fixture(scope="module")
def feature_params():
    """Initial parameters of each method on 6-D features, compiled once for the whole module.

    Configs that differ only in loss weights share the architecture, hence these parameters.
    """
    return {name: jax.jit(make((6,)).init)(jax.random.key(0)) for name, make in METHODS.items()}


# ----------------------------------------------------------------------------------------------
# every method: finite loss and gradients, determinism, encode shape
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(METHODS))
def test_loss_is_finite_with_finite_gradients_and_deterministic(name, feature_params):
    method = METHODS[name]((6,))
    params = feature_params[name]
    batch = _feature_batch()
    loss_and_grad = jax.jit(jax.value_and_grad(method.loss, has_aux=True))
    (value, parts), grads = loss_and_grad(params, batch, jax.random.key(1))
    (again, parts_again), _ = loss_and_grad(params, batch, jax.random.key(1))
    assert np.isfinite(float(value)) and float(value) == float(again)
    assert all(np.ndim(v) == 0 and np.isfinite(float(v)) for v in parts.values())
    assert {k: float(v) for k, v in parts.items()} == {k: float(v) for k, v in parts_again.items()}
    assert all(np.all(np.isfinite(g)) for g in jax.tree_util.tree_leaves(grads))
    assert any(np.any(g != 0) for g in jax.tree_util.tree_leaves(grads))
    encode = jax.jit(method.encode)
    z = encode(params, batch["obs"])
    assert z.shape == (16, 2)
    np.testing.assert_array_equal(z, encode(params, batch["obs"]))  # no sampling in encode


# ----------------------------------------------------------------------------------------------
# GCL
# ----------------------------------------------------------------------------------------------


def test_gcl_loss_matches_a_loop_over_pairs():
    rng = np.random.default_rng(0)
    positive = rng.normal(size=7) * 3
    negative = rng.normal(size=(7, 3)) * 3
    got = gcl_loss(jnp.asarray(positive), jnp.asarray(negative))
    bce, correct_pos, correct_neg = 0.0, 0, 0
    for n in range(7):
        bce -= _log_sigmoid(positive[n])                      # label 1: -log σ(r)
        for m in range(3):
            bce -= _log_sigmoid(-negative[n, m]) / 3          # label 0: -log(1 - σ(r)), balanced
            correct_neg += negative[n, m] < 0
        correct_pos += positive[n] > 0
    np.testing.assert_allclose(float(got["bce"]), bce / 7, rtol=1e-5)
    np.testing.assert_allclose(float(got["accuracy"]), 0.5 * (correct_pos / 7 + correct_neg / 21), rtol=1e-6)


def test_gcl_regression_values_match_per_tuple_energies():
    config = GCLConfig(n_factors=3, n_actions=4, encoder_hidden=(8,))
    model = GCLModel(config, (5,))
    params = jax.jit(model.init)(jax.random.key(0), jnp.zeros((2, 5)), jnp.zeros(2, jnp.int32), jnp.zeros((2, 5)))
    z, z_next = jax.random.normal(jax.random.key(1), (2, 4, 3))
    actions = jnp.array([0, 3, 1, 2])
    negatives = jnp.array([[1, 2], [0, 3], [3, 3], [0, 1]])
    positive, negative = jax.jit(lambda *a: model.apply(params, *a, method=GCLModel.logits))(z, actions, z_next, negatives)

    @jax.jit
    def r_sum(z_row_next, a, z_row):  # Σ_k ψ_k(z'^k, (z, a)) for one tuple
        return model.apply(params, z_row_next[None], a[None], z_row[None], method=lambda m, *x: m.psi(*x)).sum()

    def r(z_row_next, a, z_row):
        return float(r_sum(z_row_next, jnp.asarray(a, jnp.int32), z_row))

    for n in range(4):
        np.testing.assert_allclose(positive[n], r(z_next[n], int(actions[n]), z[n]), rtol=1e-5)
        for m in range(2):
            j = int(negatives[n, m])  # the auxiliary variable u = (z^j, a^j) of another transition
            np.testing.assert_allclose(negative[n, m], r(z_next[n], int(actions[j]), z[j]), rtol=1e-5)


def test_gcl_negatives_come_from_other_transitions():
    from actlib.methods._batch import other_indices

    idx = np.asarray(other_indices(jax.random.key(0), 50, 4))
    assert idx.shape == (50, 4) and np.all(idx != np.arange(50)[:, None])
    assert np.all((idx >= 0) & (idx < 50))


# ----------------------------------------------------------------------------------------------
# Markov
# ----------------------------------------------------------------------------------------------


def test_markov_losses_match_plain_loops():
    rng = np.random.default_rng(0)
    n, n_actions, k = 6, 5, 3
    logits = rng.normal(size=(n, n_actions)) * 2
    real, fake = rng.normal(size=n) * 2, rng.normal(size=n) * 2
    actions = rng.integers(0, n_actions, n)
    z, z_next = rng.normal(size=(n, k)) * 0.3, rng.normal(size=(n, k)) * 0.3
    got = markov_losses(*(jnp.asarray(a) for a in (logits, real, fake, actions, z, z_next)), smooth_threshold=0.4)
    inv = ratio = smooth = 0.0
    for i in range(n):
        inv -= _log_softmax(list(logits[i]))[actions[i]]
        ratio -= _log_sigmoid(real[i]) + _log_sigmoid(-fake[i])   # real pair: label 1, fake: label 0
        distance = math.sqrt(sum((z_next[i, j] - z[i, j]) ** 2 for j in range(k)))
        smooth += max(distance - 0.4, 0.0) ** 2
    np.testing.assert_allclose(float(got["inv"]), inv / n, rtol=1e-5)
    np.testing.assert_allclose(float(got["ratio"]), ratio / (2 * n), rtol=1e-5)
    np.testing.assert_allclose(float(got["smooth"]), smooth / n, rtol=1e-4)
    assert 0 < smooth  # the threshold is crossed by some pairs in this example


def test_markov_smoothness_is_zero_within_the_threshold():
    z = jnp.zeros((4, 2))
    parts = markov_losses(jnp.zeros((4, 3)), jnp.zeros(4), jnp.zeros(4), jnp.zeros(4, jnp.int32),
                          z, z + 0.05, smooth_threshold=0.1)
    assert float(parts["smooth"]) == 0.0
    np.testing.assert_allclose(float(parts["ratio"]), math.log(2), rtol=1e-6)
    np.testing.assert_allclose(float(parts["inv"]), math.log(3), rtol=1e-6)


# ----------------------------------------------------------------------------------------------
# VAE and DMS: KL, likelihoods, decoders
# ----------------------------------------------------------------------------------------------


def test_kl_to_standard_normal_golden_value():
    # KL(N((1, 0), diag(1, 2)) || N(0, I)) = ½(1 + 1 − 0 − 1) + ½(0 + 2 − log 2 − 1) = ½ + ½(1 − log 2)
    got = diag_gaussian_kl(jnp.array([[1.0, 0.0]]), jnp.log(jnp.array([[1.0, 2.0]])))
    np.testing.assert_allclose(np.asarray(got), [0.5 + 0.5 * (1 - math.log(2))], rtol=1e-6)
    assert float(diag_gaussian_kl(jnp.zeros((1, 3)), jnp.zeros((1, 3)))[0]) == 0.0


def test_kl_between_diagonal_gaussians_matches_the_closed_form():
    rng = np.random.default_rng(0)
    mq, mp = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    lq, lp = rng.normal(size=(5, 3)) * 0.5, rng.normal(size=(5, 3)) * 0.5
    got = np.asarray(diag_gaussian_kl(jnp.asarray(mq), jnp.asarray(lq), jnp.asarray(mp), jnp.asarray(lp)))
    for n in range(5):  # KL(N0 || N1) = ½[tr(Σ1⁻¹Σ0) + (μ1 − μ0)ᵀΣ1⁻¹(μ1 − μ0) − k + ln det Σ1 / det Σ0]
        cov_q, cov_p = np.diag(np.exp(lq[n])), np.diag(np.exp(lp[n]))
        inv_p = np.linalg.inv(cov_p)
        diff = mp[n] - mq[n]
        expected = 0.5 * (np.trace(inv_p @ cov_q) + diff @ inv_p @ diff - 3
                          + np.log(np.linalg.det(cov_p) / np.linalg.det(cov_q)))
        np.testing.assert_allclose(got[n], expected, rtol=1e-5)


def test_reconstruction_likelihoods_match_numpy():
    rng = np.random.default_rng(0)
    logits = rng.normal(size=(3, 4, 4, 1))
    pixels = rng.integers(0, 256, (3, 4, 4, 1)).astype(np.uint8)
    got = np.asarray(reconstruction_nll(jnp.asarray(logits), jnp.asarray(pixels), "bernoulli"))
    p, x = 1 / (1 + np.exp(-logits)), pixels / 255.0
    np.testing.assert_allclose(got, -(x * np.log(p) + (1 - x) * np.log(1 - p)).reshape(3, -1).sum(1), rtol=1e-5)

    mean, x, log_std = rng.normal(size=(3, 5)), rng.normal(size=(3, 5)), rng.normal(size=5) * 0.3
    got = np.asarray(reconstruction_nll(jnp.asarray(mean), jnp.asarray(x), "gaussian", jnp.asarray(log_std)))
    std = np.exp(log_std)
    expected = -np.log(np.exp(-0.5 * ((x - mean) / std) ** 2) / (std * np.sqrt(2 * np.pi))).sum(1)
    np.testing.assert_allclose(got, expected, rtol=1e-5)


def test_vae_loss_is_recon_plus_beta_kl(feature_params):
    method = METHODS["vae"]((6,), beta=4.0)
    value, parts = jax.jit(method.loss)(feature_params["vae"], _feature_batch(), jax.random.key(3))
    np.testing.assert_allclose(float(value), float(parts["recon"]) + 4.0 * float(parts["kl"]), rtol=1e-6)


@pytest.mark.parametrize("shape", [(10, 12, 3), (7,)])  # (18, 18, 1): the Grid2D fit below
def test_decoders_output_the_observation_shape(shape):
    decoder = make_decoder(shape, hidden=(16,))
    assert isinstance(decoder, CNNDecoder if len(shape) == 3 else MLPDecoder)
    out, _ = jax.jit(decoder.init_with_output)(jax.random.key(0), jnp.zeros((2, 3)))
    assert out.shape == (2, *shape)
    with pytest.raises(ValueError, match="features or"):
        make_decoder((4, 4))


def test_decoder_kinds():
    assert isinstance(make_decoder((6, 6, 1), kind="mlp"), MLPDecoder)
    assert isinstance(make_decoder((6, 6, 1), kind="cnn"), CNNDecoder)
    with pytest.raises(ValueError, match="needs"):
        make_decoder((7,), kind="cnn")
    with pytest.raises(ValueError, match="unknown decoder kind"):
        make_decoder((7,), kind="deconv")


# ----------------------------------------------------------------------------------------------
# DMS: masks and sparsity
# ----------------------------------------------------------------------------------------------


def test_gumbel_sigmoid_samples_and_probabilities():
    logits = jnp.array([[-2.0, 0.0, 3.0]])
    sample = jax.jit(gumbel_sigmoid, static_argnums=2, static_argnames="straight_through")
    soft = sample(jax.random.key(0), logits, (20000, 1, 3))
    assert np.all((np.asarray(soft) > 0) & (np.asarray(soft) < 1))
    hard = sample(jax.random.key(0), logits, (20000, 1, 3), straight_through=True)
    assert set(np.unique(np.asarray(hard))) <= {0.0, 1.0}
    # the hard sample is Bernoulli(sigmoid(logits)) exactly
    np.testing.assert_allclose(np.asarray(hard).mean(0), jax.nn.sigmoid(logits), atol=0.015)
    # the straight-through estimator passes the gradient of the relaxed sample
    grad = jax.jit(jax.grad(lambda g: gumbel_sigmoid(jax.random.key(1), g, (64, 1, 3), straight_through=True).sum()))(logits)
    assert np.all(np.asarray(grad) > 0)


def test_dms_graph_probabilities_start_dense_and_lie_in_unit_interval(feature_params):
    g_z, g_a = dms_graphs(feature_params["dms"])
    assert g_z.shape == (2, 2) and g_a.shape == (2, 5)
    for g in (g_z, g_a):
        assert np.all((np.asarray(g) >= 0) & (np.asarray(g) <= 1))
        np.testing.assert_allclose(np.asarray(g), 1 / (1 + math.exp(-DMSConfig(1, 1).init_graph_logit)), rtol=1e-6)


def test_dms_sparsity_term_alone_lowers_the_edge_probabilities(feature_params):
    method = METHODS["dms"]((6,), lambda_z=1.0, lambda_a=0.5)
    params = feature_params["dms"]
    batch = _feature_batch()
    sparsity = jax.jit(jax.grad(lambda p: method.loss(p, batch, jax.random.key(0))[1]["sparsity"]))
    before = [np.asarray(g) for g in dms_graphs(params)]
    for _ in range(20):  # gradient descent on the penalty only (the data terms zeroed)
        grads = sparsity(params)
        params = jax.tree_util.tree_map(lambda p, g: p - 100.0 * g, params, grads)
    after = [np.asarray(g) for g in dms_graphs(params)]
    for b, a in zip(before, after, strict=True):
        assert np.all(a < b - 0.1)
    assert after[0].max() < after[1].min()  # the larger λ_z prunes G^z faster


def test_dms_masks_cut_the_parents_of_each_latent(feature_params):
    model, params = METHODS["dms"]((6,)).model, feature_params["dms"]
    mask_z = jnp.array([[0.0, 1.0], [1.0, 1.0]])  # z'^0 <- z^1 only; z'^1 <- both
    mask_a = jnp.ones((2, 5))

    @jax.jit
    def mean(z):
        return model.apply(params, z, jnp.array([2]), mask_z, mask_a, method=DMSModel.prior_mean)[0]

    jac = np.asarray(jax.jit(jax.jacobian(mean))(jnp.array([[0.3, -0.2]]))[:, 0, :])  # [K (child), K (parent)]
    assert np.all(jac[mask_z == 0] == 0) and np.all(jac[mask_z == 1] != 0)
    only_one = jnp.zeros((2, 5)).at[1, 2].set(1.0)  # only latent 1 sees (only) action 2

    @jax.jit
    def by_action(a):
        return model.apply(params, jnp.zeros((1, 2)), a[None], mask_z, only_one, method=DMSModel.prior_mean)[0]

    diff = np.asarray(by_action(jnp.asarray(2)) - by_action(jnp.asarray(0)))
    assert diff[0] == 0 and diff[1] != 0
    np.testing.assert_array_equal(by_action(jnp.asarray(3)), by_action(jnp.asarray(0)))  # masked actions look alike


def test_dms_kl_terms_use_the_learned_transition_prior(feature_params):
    method = METHODS["dms"]((6,))
    params = feature_params["dms"]
    batch = _feature_batch()
    loss = jax.jit(method.loss)
    _, parts = loss(params, batch, jax.random.key(2))
    edge = 1 / (1 + math.exp(-DMSConfig(1, 1).init_graph_logit))
    np.testing.assert_allclose(float(parts["sparsity"]), 0.1 * (4 + 10) * edge, rtol=1e-5)
    # a looser transition prior lowers the transition KL of the same posterior
    loose = jax.tree_util.tree_map(lambda x: x, params)
    loose["params"]["prior_logvar"] = jnp.zeros(2)
    _, loose_parts = loss(loose, batch, jax.random.key(2))
    assert float(loose_parts["kl_transition"]) < float(parts["kl_transition"])
    assert float(loose_parts["kl_first"]) == float(parts["kl_first"])


# ----------------------------------------------------------------------------------------------
# end to end on Grid2D pixels
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(METHODS))
def test_tiny_fit_on_grid2d_lowers_the_loss(name, grid2d):
    # VAE trains the transposed-conv decoder on the 18x18 pixels; DMS, whose loss does not depend
    # on the decoder's form, uses the MLP decoder to keep the file fast (compilation dominates).
    method = METHODS[name](grid2d.obs.shape[1:], **({"decoder": "mlp"} if name == "dms" else {}))
    result = fit(method.loss, method.init, grid2d, steps=30, batch_size=64, seed=0, progress=False,
                 chunk_size=30, learning_rate=3e-3)
    losses = np.asarray(result.losses)
    assert np.all(np.isfinite(losses))
    assert losses[-5:].mean() < losses[:5].mean(), losses
    assert jax.jit(method.encode)(result.params, grid2d.obs[:7]).shape == (7, 2)


# ----------------------------------------------------------------------------------------------
# configuration errors
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("config_cls, kwargs, message", [
    (GCLConfig, dict(n_factors=0, n_actions=5), "n_factors"),
    (GCLConfig, dict(n_factors=2, n_actions=0), "n_actions"),
    (GCLConfig, dict(n_factors=2, n_actions=5, noise_std=-0.1), "noise_std"),
    (GCLConfig, dict(n_factors=2, n_actions=5, n_negatives=0), "n_negatives"),
    (MarkovConfig, dict(n_factors=0, n_actions=5), "n_factors"),
    (MarkovConfig, dict(n_factors=2, n_actions=1), "at least 2 actions"),
    (MarkovConfig, dict(n_factors=2, n_actions=5, lambda_inv=0, lambda_ratio=0, lambda_smooth=0), "weights"),
    (MarkovConfig, dict(n_factors=2, n_actions=5, lambda_ratio=-1), "lambda_ratio"),
    (MarkovConfig, dict(n_factors=2, n_actions=5, smooth_threshold=-0.5), "smooth_threshold"),
    (DMSConfig, dict(n_factors=0, n_actions=5), "n_factors"),
    (DMSConfig, dict(n_factors=2, n_actions=0), "n_actions"),
    (DMSConfig, dict(n_factors=2, n_actions=5, lambda_z=-1.0), "lambda_z"),
    (DMSConfig, dict(n_factors=2, n_actions=5, lambda_a=float("nan")), "lambda_a"),
    (DMSConfig, dict(n_factors=2, n_actions=5, gumbel_temperature=0.0), "gumbel_temperature"),
    (DMSConfig, dict(n_factors=2, n_actions=5, prior_init_std=0.0), "prior_init_std"),
    (DMSConfig, dict(n_factors=2, n_actions=5, likelihood="poisson"), "likelihood"),
    (DMSConfig, dict(n_factors=2, n_actions=5, beta=-1.0), "beta"),
    (VAEConfig, dict(n_factors=0), "n_factors"),
    (VAEConfig, dict(n_factors=2, beta=-0.5), "beta"),
    (VAEConfig, dict(n_factors=2, likelihood="laplace"), "likelihood"),
    (VAEConfig, dict(n_factors=2, encoder="resnet"), "encoder"),
    (DMSConfig, dict(n_factors=2, n_actions=5, decoder="deconv"), "decoder"),
    (GCLConfig, dict(n_factors=2, n_actions=5, encoder="resnet"), "encoder"),
    (MarkovConfig, dict(n_factors=2, n_actions=5, encoder="resnet"), "encoder"),
])
def test_bad_configs_are_rejected(config_cls, kwargs, message):
    with pytest.raises(ValueError, match=message):
        config_cls(**kwargs)
