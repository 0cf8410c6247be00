"""The teaching version of Algorithm 1 shown in Chapter 3 agrees with the library.

``acf_losses_teaching`` is compiled from ``chapters/ch03_acf.md`` as written there, then compared
with :meth:`actlib.methods.acf.ACFModel.terms` followed by :func:`actlib.methods.acf.acf_losses`
(what ``acf(...).loss`` computes) on random latents, for several batch sizes, numbers of factors
and actions, negative sets, no-op actions, and with and without the policy correction.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _chapter_source import chapter_function

from actlib.methods.acf import ACFConfig, ACFModel, acf, acf_losses, candidate_index

acf_losses_teaching = chapter_function("ch03_acf.md", "acf_losses_teaching", {"jax": jax, "jnp": jnp})

CASES = [  # (N, K, |A|, n_negatives, noop, policy_correction)
    (7, 2, 5, None, 0, True),
    (7, 2, 5, None, 0, False),
    (12, 3, 4, 5, 2, True),
    (12, 3, 4, 5, 2, False),
    (2, 1, 2, None, 1, True),
]


def _setup(seed, n, k, n_actions, n_negatives, noop, correction):
    config = ACFConfig(n_factors=k, n_actions=n_actions, noop_action=noop, n_negatives=n_negatives,
                       policy_correction=correction, encoder_hidden=(16,), energy_width=8,
                       context_hidden=(8,), next_hidden=(8,), policy_hidden=(8,))
    method = acf(config, (5,))
    keys = jax.random.split(jax.random.key(seed), 5)
    params = method.init(keys[0])
    z = jax.random.normal(keys[1], (n, k))
    z_next = jax.random.normal(keys[2], (n, k))
    actions = jax.random.randint(keys[3], (n,), 0, n_actions)
    candidates = candidate_index(keys[4], n, n_negatives)
    return config, method, params, z, actions, z_next, candidates


@pytest.mark.parametrize("case", CASES, ids=lambda c: "N{}-K{}-A{}-M{}-noop{}-pi{}".format(*c))
def test_teaching_losses_match_terms_and_acf_losses(case):
    n, k, n_actions, n_negatives, noop, correction = case
    config, method, params, z, actions, z_next, candidates = _setup(0, *case)

    @jax.jit  # one compiled program (op-by-op dispatch compiles every small op on its own)
    def both(params, z, actions, z_next, candidates):
        terms = method.model.apply(params, z, actions, z_next, candidates, method=ACFModel.terms)
        library = acf_losses(*terms, actions, noop_action=noop, policy_correction=correction)
        teaching = acf_losses_teaching(lambda *args: method.energy(params, *args), z, actions, z_next, terms[2],
                                       candidates, noop=noop, policy_correction=correction)
        return library, teaching

    library, teaching = both(params, z, actions, z_next, candidates)
    assert set(teaching) == set(library)
    for name in library:
        np.testing.assert_allclose(teaching[name], library[name], rtol=1e-5, atol=1e-5, err_msg=name)


@pytest.mark.parametrize("correction", [True, False])
def test_teaching_gradients_match_the_library(correction):
    """Same loss, same gradient: the stop-gradients sit where the library puts them."""
    n, k, n_actions, n_negatives, noop = 9, 2, 5, 4, 0
    config, method, params, z, actions, z_next, candidates = _setup(3, n, k, n_actions, n_negatives, noop,
                                                                    correction)

    def library_total(params, z, z_next):
        terms = method.model.apply(params, z, actions, z_next, candidates, method=ACFModel.terms)
        return sum(acf_losses(*terms, actions, noop_action=noop, policy_correction=correction).values())

    def teaching_total(params, z, z_next):
        logits = method.model.apply(params, z, method=lambda module, z: module.policy(z))
        return sum(acf_losses_teaching(lambda *args: method.energy(params, *args), z, actions, z_next, logits,
                                       candidates, noop=noop, policy_correction=correction).values())

    want = jax.jit(jax.grad(library_total, argnums=(0, 1, 2)))(params, z, z_next)
    got = jax.jit(jax.grad(teaching_total, argnums=(0, 1, 2)))(params, z, z_next)
    for g, w in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(want), strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-4, atol=1e-5)


def test_teaching_objective_equals_the_library_loss_on_observations():
    """The whole loss of ``acf(...)`` (noise of line 3 included) from the teaching losses."""
    config = ACFConfig(n_factors=2, n_actions=3, encoder_hidden=(16,), energy_width=8, context_hidden=(8,),
                       next_hidden=(8,), policy_hidden=(8,))
    method = acf(config, (4, 4, 1))
    rng = np.random.default_rng(0)
    batch = {"obs": rng.integers(0, 256, (10, 4, 4, 1), dtype=np.uint8), "action": rng.integers(0, 3, 10),
             "next_obs": rng.integers(0, 256, (10, 4, 4, 1), dtype=np.uint8)}
    params, key = method.init(jax.random.key(0)), jax.random.key(1)

    @jax.jit
    def both(params, batch, key):
        noise_key, noise_next_key, _ = jax.random.split(key, 3)
        z = method.encode(params, batch["obs"]) + config.noise_std * jax.random.normal(noise_key, (10, 2))
        z_next = method.encode(params, batch["next_obs"]) + config.noise_std * jax.random.normal(noise_next_key, (10, 2))
        logits = method.model.apply(params, z, method=lambda module, z: module.policy(z))
        parts = acf_losses_teaching(lambda *args: method.energy(params, *args), z, batch["action"],
                                    z_next, logits, candidate_index(None, 10, None))
        return parts, method.loss(params, batch, key)

    parts, (total, aux) = both(params, batch, key)
    np.testing.assert_allclose(sum(parts.values()), total, rtol=1e-5)
    for name in aux:
        np.testing.assert_allclose(parts[name], aux[name], rtol=1e-5, atol=1e-6, err_msg=name)
