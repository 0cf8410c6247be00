"""The teaching version of CAMP's InfoNCE objective shown in Chapter 5 agrees with the library.

``camp_info_teaching`` is compiled from ``chapters/ch05_camp.md`` as written there and compared
with :func:`actlib.methods.camp.info_nce` of :func:`~actlib.methods.camp.gaussian_log_density_matrix`
on random arrays, and with the terms ``camp(...).loss`` reports (``info``, ``transition``, the MI
bounds) for several batch sizes, latent sizes and noise levels.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _chapter_source import chapter_function

from actlib.methods.camp import CAMPConfig, camp, gaussian_log_density_matrix, info_nce

camp_info_teaching = chapter_function("ch05_camp.md", "camp_info_teaching", {"jax": jax, "jnp": jnp})


@pytest.mark.parametrize("n, d, sigma", [(2, 1, 0.1), (6, 4, 0.1), (17, 3, 0.5), (32, 16, 0.05)])
def test_teaching_matches_the_library_critics_on_random_arrays(n, d, sigma):
    keys = jax.random.split(jax.random.key(n * 100 + d), 7)
    z, z_next, eps, eps_next = (jax.random.normal(k, (n, d)) for k in keys[:4])
    option = jax.random.randint(keys[4], (n,), 0, 3)
    shift = jax.random.normal(keys[5], (3, d))
    log_std = 0.3 * jax.random.normal(keys[6], (n, d))

    def transition(z_tilde, option):  # any Gaussian head: a per-option shift, per-row widths
        return z_tilde + shift[option], log_std

    @jax.jit  # one compiled program (op-by-op dispatch compiles every small op on its own)
    def both(z, option, z_next, eps, eps_next):
        got = camp_info_teaching(transition, z, option, z_next, eps, eps_next, sigma)
        z_tilde, z_next_tilde = z + sigma * eps, z_next + sigma * eps_next
        c_t = gaussian_log_density_matrix(z_next_tilde, *transition(z_tilde, option))
        c_g = -((z_next_tilde[:, None, :] - z_next[None, :, :]) ** 2).sum(-1) / (2 * sigma ** 2)
        want = {"info": -(info_nce(c_t) + info_nce(c_g)), "transition": -jnp.mean(jnp.diagonal(c_t)),
                "mi_transition": info_nce(c_t) + math.log(n), "mi_grounding": info_nce(c_g) + math.log(n)}
        return got, want

    got, want = both(z, option, z_next, eps, eps_next)
    assert set(got) == set(want)
    for name in want:
        np.testing.assert_allclose(got[name], want[name], rtol=1e-5, atol=1e-5, err_msg=name)


def _camp_batch(rng, n, obs_dim, n_options):
    option = rng.integers(0, n_options, n).astype(np.int32)
    return {"obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
            "next_obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
            "prev_obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
            "option": option, "prev_option": np.roll(option, 1), "has_prev": rng.random(n) < 0.7,
            "initiation": rng.random((n, n_options)) < 0.5,
            "reward": rng.normal(size=n).astype(np.float32), "duration": rng.integers(1, 9, n).astype(np.float32)}


@pytest.mark.parametrize("n, latent_dim, noise_std", [(2, 1, 0.1), (9, 4, 0.1), (24, 6, 0.3)])
def test_teaching_matches_the_terms_of_camp_loss(n, latent_dim, noise_std):
    config = CAMPConfig(latent_dim=latent_dim, n_options=3, noise_std=noise_std, encoder="mlp",
                        encoder_hidden=(16,), model_hidden=(16,))
    method = camp(config, (5,))
    batch = _camp_batch(np.random.default_rng(n), n, 5, 3)
    params, key = method.init(jax.random.key(0)), jax.random.key(n)

    @jax.jit
    def both(params, batch, key):
        noise_key, noise_next_key = jax.random.split(key)  # the draws of camp(...).loss
        z, z_next = method.encode(params, batch["obs"]), method.encode(params, batch["next_obs"])
        got = camp_info_teaching(lambda z, o: method.transition(params, z, o), z, batch["option"], z_next,
                                 jax.random.normal(noise_key, z.shape), jax.random.normal(noise_next_key, z.shape),
                                 noise_std)
        return got, method.loss(params, batch, key)[1]

    got, aux = both(params, batch, key)
    for name in got:
        np.testing.assert_allclose(got[name], aux[name], rtol=1e-5, atol=1e-5, err_msg=name)


def test_teaching_gradient_matches_the_library():
    """The teaching L_info + L_T has the library's gradient with respect to every parameter."""
    config = CAMPConfig(latent_dim=3, n_options=3, encoder="mlp", encoder_hidden=(16,), model_hidden=(16,),
                        lambda_init=0.0, lambda_R=0.0, lambda_kappa=0.0)
    method = camp(config, (5,))
    batch = _camp_batch(np.random.default_rng(0), 12, 5, 3)
    params, key = method.init(jax.random.key(0)), jax.random.key(4)

    def teaching(params):
        noise_key, noise_next_key = jax.random.split(key)
        z, z_next = method.encode(params, batch["obs"]), method.encode(params, batch["next_obs"])
        parts = camp_info_teaching(lambda z, o: method.transition(params, z, o), z, batch["option"], z_next,
                                   jax.random.normal(noise_key, z.shape), jax.random.normal(noise_next_key, z.shape),
                                   config.noise_std)
        return parts["info"] + parts["transition"]

    want = jax.jit(jax.grad(lambda p: method.loss(p, batch, key)[0]))(params)
    got = jax.jit(jax.grad(teaching))(params)
    for g, w in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(want), strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-4, atol=1e-5)
