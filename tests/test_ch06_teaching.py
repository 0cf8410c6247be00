"""The teaching version of NMS-ACF's multi-time InfoNCE losses shown in Chapter 6 agrees with the library.

``nms_infonce_teaching`` is compiled from ``chapters/ch06_nms_acf.md`` as written there. It
evaluates the energy of Eq. 6.4 (``nms_acf(...).energy``, the summary network on matching rows)
pair by pair; the library's :meth:`actlib.methods.nms_acf.NMSACFModel.terms` shares the attention
keys, values and next-state features across pairs. The two must give the same forward (Eq. 6.5) and
inverse (Eq. 6.6) losses, for several batch sizes, candidate sets, block sizes, phases and lengths.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _chapter_source import chapter_function

from actlib.methods.acf import candidate_index
from actlib.methods.nms_acf import NMSACFConfig, NMSACFModel, nms_acf, nms_losses, segment_batch

nms_infonce_teaching = chapter_function("ch06_nms_acf.md", "nms_infonce_teaching", {"jax": jax, "jnp": jnp})

SMALL = dict(phase_dim=4, summary_features=16, heads=2, head_dim=4, encoder_hidden=(16,), energy_width=8,
             context_hidden=(8,), next_hidden=(8,), decoder_hidden=(8,))
CASES = [  # (N, K, block, d_a, T, |Φ|, n_negatives)
    (6, 2, 1, 1, 3, 1, None),
    (10, 3, 3, 2, 5, 3, 4),
    (2, 1, 2, 1, 1, 2, 2),
]


def _setup(n, k, block, d_a, t, n_phases, n_negatives, obs_dim=7, seed=0):
    config = NMSACFConfig(n_factors=k, block=block, action_dim=d_a, max_steps=t, n_phases=n_phases,
                          n_negatives=n_negatives, **SMALL)
    method = nms_acf(config, obs_dim)
    rng = np.random.default_rng(seed)
    batch = segment_batch(rng.normal(size=(n, obs_dim)), rng.normal(size=(n, t, d_a)), rng.normal(size=(n, obs_dim)),
                          phase=rng.integers(0, n_phases, n), kappa=rng.integers(1, t + 1, n), n_phases=n_phases)
    return config, method, method.init(jax.random.key(seed)), {k: jnp.asarray(v) for k, v in batch.items()}


@pytest.mark.parametrize("case", CASES, ids=lambda c: "N{}-K{}-b{}-da{}-T{}-P{}-M{}".format(*c))
def test_teaching_matches_terms_and_nms_losses(case):
    config, method, params, batch = _setup(*case)
    n = case[0]
    keys = jax.random.split(jax.random.key(1), 3)
    z = jax.random.normal(keys[0], (n, config.latent_dim))
    z_next = jax.random.normal(keys[1], (n, config.latent_dim))
    candidates = candidate_index(keys[2], n, config.n_negatives)
    args = (batch["action"], batch["mask"], batch["phase"], batch["kappa"])

    @jax.jit  # one compiled program (op-by-op dispatch compiles every small op on its own)
    def both(params, z, args, z_next, candidates):
        terms = method.model.apply(params, z, *args, z_next, candidates, method=NMSACFModel.terms)
        library = nms_losses(*terms, z=z, z_next=z_next, actions=args[0], mask=args[1])
        return library, nms_infonce_teaching(lambda *a: method.energy(params, *a), z, *args, z_next, candidates)

    library, got = both(params, z, args, z_next, candidates)
    assert set(got) == {"fwd", "inv"}
    for name in got:
        np.testing.assert_allclose(got[name], library[name], rtol=1e-5, atol=1e-5, err_msg=name)


def test_teaching_matches_the_loss_of_nms_acf_with_its_noise_and_candidates():
    config, method, params, batch = _setup(12, 2, 3, 2, 4, 2, 5, seed=3)
    key = jax.random.key(7)
    noise_key, noise_next_key, candidates_key = jax.random.split(key, 3)  # the draws of nms_acf(...).loss
    z = method.encode(params, batch["obs"]) + config.noise_std * jax.random.normal(noise_key, (12, 6))
    z_next = method.encode(params, batch["next_obs"]) + config.noise_std * jax.random.normal(noise_next_key, (12, 6))
    candidates = candidate_index(candidates_key, 12, config.n_negatives)

    def teaching(params):
        return nms_infonce_teaching(lambda *a: method.energy(params, *a), z, batch["action"], batch["mask"],
                                    batch["phase"], batch["kappa"], z_next, candidates)

    got = jax.jit(teaching)(params)
    _, aux = jax.jit(method.loss)(params, batch, key)
    for name in got:
        np.testing.assert_allclose(got[name], aux[name], rtol=1e-5, atol=1e-5, err_msg=name)

    # and the same gradient with respect to the energy's parameters (latents held fixed)
    def library(params):
        terms = method.model.apply(params, z, batch["action"], batch["mask"], batch["phase"], batch["kappa"],
                                   z_next, candidates, method=NMSACFModel.terms)
        parts = nms_losses(*terms, z=z, z_next=z_next, actions=batch["action"], mask=batch["mask"])
        return parts["fwd"] + parts["inv"]

    want = jax.jit(jax.grad(library))(params)
    grads = jax.jit(jax.grad(lambda p: sum(teaching(p).values())))(params)
    for g, w in zip(jax.tree_util.tree_leaves(grads), jax.tree_util.tree_leaves(want), strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-4, atol=1e-5)
