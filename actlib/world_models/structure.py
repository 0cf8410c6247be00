"""DBN structure learning (ENCO, Lippe et al. 2022, specialised to a DBN over latents and the
action).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from actlib import checks
from actlib.world_models._validation import _check_transitions
from actlib.world_models.model import _standardiser
from actlib.world_models.transition import (
    WorldModelConfig,
    apply_transition,
    gaussian_nll,
    init_transition,
)

__all__ = ["StructureResult", "learn_structure"]

class StructureResult(NamedTuple):
    """What :func:`learn_structure` returns.

    Attributes:
        mask: ``int32 [K, K + 1]``, ``edge_prob > threshold`` (rows: children ``z'^k``;
            columns: parents ``z^1..z^K`` then the action).
        edge_prob: ``float [K, K + 1]`` final ``sigmoid(gamma)``.
        losses: distribution-fitting NLL per step, ``[steps]``.
    """

    mask: np.ndarray
    edge_prob: np.ndarray
    losses: np.ndarray


def learn_structure(z, a, z_next, *, n_actions: int, steps: int = 2_000, batch_size: int = 256,
                    sparsity: float = 0.01, gamma_learning_rate: float = 1e-2,
                    threshold: float = 0.5, warmup: int | None = None,
                    config: WorldModelConfig = WorldModelConfig(), seed: int = 0,
                    progress: bool = False) -> StructureResult:
    """Learn the DBN mask ``M in {0,1}^{K x (K+1)}`` of the factored model with ENCO (§3.4).

    ENCO (Lippe et al. 2022, "Efficient Neural Causal Discovery without Acyclicity Constraints")
    gives every edge ``j -> i`` an existence logit ``gamma_ij`` and an orientation logit
    ``theta_ij`` (edge probability ``sigma(gamma_ij) sigma(theta_ij)``) and alternates

    1. *distribution fitting*: train per-variable conditional models on inputs masked by graphs
       ``C ~ Bernoulli(sigma(gamma) sigma(theta))`` sampled per example;
    2. *graph fitting*: update ``gamma`` with the estimator
       ``dL/dgamma_ij = sigma'(gamma_ij) sigma(theta_ij) E_C[L_i(C_ij = 1) - L_i(C_ij = 0) + lambda]``,
       ``L_i`` being variable ``i``'s NLL under a sampled graph with the edge forced on or off and
       ``lambda`` the sparsity weight; and update ``theta`` from interventional data.

    In a DBN every edge points forward in time (``z_t -> z'``, ``a_t -> z'``), so the orientation
    is known: ``sigma(theta) = 1``, no ``theta``, no interventional data, no cycles. That special
    case is what this function implements, with ENCO's per-example Bernoulli graphs, its
    ``gamma``-gradient estimator (both terms evaluated on the same sampled graphs, the NLL being
    the Gaussian one of the factored heads), ``gamma`` started at 0 (probability 0.5), Adam on
    ``gamma`` (``beta_2 = 0.9`` here), and the final graph ``sigma(gamma) > threshold``.

    Differences from ENCO, all simplifications of the schedule or the model class:

    * schedule: ``warmup`` steps of distribution fitting only (``gamma`` frozen), then both stages
      in the *same* step and minibatch (one ``optax`` update through a surrogate
      ``sum stop_grad(Delta + lambda) * sigma(gamma)``, whose ``gamma``-gradient is exactly the
      estimator), where ENCO alternates separate loops of each stage. Without the warm-up the
      edges for rare events (Taxi's walls and pickups) were pruned before the heads could use them;
    * conditionals: the Gaussian per-factor heads of the factored model, which also see the mask
      row as an input (so "parent absent" differs from "parent = 0", a real value of a
      standardised coordinate); masked inputs are zeroed. ENCO uses one MLP per variable too, with
      input-masking, for categorical or continuous data;
    * self-edges ``z^k -> z'^k`` and the action edges are learned like any other edge.

    Args:
        z, z_next: ``float [N, K]``; a: ``int [N]``; n_actions: ``|A|``.
        steps, batch_size: total steps (warm-up included) and minibatch size.
        sparsity: ENCO's ``lambda`` in nats per example; larger values prune more edges.
        gamma_learning_rate: Adam step size for ``gamma``.
        threshold: an edge is kept when ``sigma(gamma) > threshold``.
        warmup: distribution-fitting-only steps (default ``steps // 2``).
        config: the factored heads' settings (``config.learning_rate`` for the heads).
        seed, progress: PRNG seed; progress bar.

    Returns:
        a :class:`StructureResult`.

    Raises:
        ValueError: on malformed data or settings.
    """
    from actlib.train import fit

    z, a, z_next, n_actions = _check_transitions(z, a, z_next, n_actions)
    steps = checks.positive_int("steps", steps)
    batch_size = checks.positive_int("batch_size", batch_size)
    if batch_size > len(z):
        raise ValueError(f"batch_size ({batch_size}) is larger than the dataset (N = {len(z)})")
    checks.non_negative("sparsity", sparsity)
    warmup = steps // 2 if warmup is None else int(warmup)
    if not 0 <= warmup < steps:
        raise ValueError(f"warmup must lie in [0, steps) = [0, {steps}); got {warmup}")
    if not 0 < threshold < 1:
        raise ValueError(f"threshold must lie in (0, 1); got {threshold!r}")
    k = z.shape[1]
    mean, std = _standardiser(z)
    data = {"z": (z - mean) / std, "a": a, "z_next": (z_next - mean) / std}
    eye = jnp.eye(k + 1, dtype=jnp.float32)                     # column selectors

    def head_nll(params, batch, masks):
        mu, log_std = apply_transition(params, "factored", batch["z"], batch["a"], n_actions,
                                       masks, config)
        return gaussian_nll(mu, log_std, batch["z_next"])    # [B, K]

    def loss(params, batch, key):
        prob = jax.nn.sigmoid(params["gamma"])               # [K, K + 1]
        b = batch["z"].shape[0]
        masks = jax.random.bernoulli(key, jax.lax.stop_gradient(prob), (b, k, k + 1))
        masks = masks.astype(jnp.float32)
        mu, log_std = apply_transition(params["model"], "factored", batch["z"], batch["a"],
                                       n_actions, masks, config)         # distribution fitting
        nll = gaussian_nll(mu, log_std, batch["z_next"])
        weight = jax.lax.stop_gradient(jnp.exp(2.0 * config.nll_beta * log_std))
        frozen = jax.lax.stop_gradient(params["model"])

        def edge_delta(col):                                  # col: [K + 1] one-hot parent j
            on = masks * (1 - col) + col                      # C_ij = 1 for every child i
            off = masks * (1 - col)                           # C_ij = 0
            return (head_nll(frozen, batch, on) - head_nll(frozen, batch, off)).mean(0)   # [K]

        delta = jax.vmap(edge_delta)(eye).T                   # [K, K + 1]
        surrogate = jnp.sum(jax.lax.stop_gradient(delta + sparsity) * prob)
        fit_loss = (weight * nll).sum(-1).mean()
        return fit_loss + surrogate, {"nll": nll.sum(-1).mean()}

    def init(key):
        return {"model": init_transition(key, "factored", k, n_actions, config),
                "gamma": jnp.zeros((k, k + 1), jnp.float32)}

    optimizer = optax.multi_transform(
        {"model": optax.adamw(config.learning_rate, weight_decay=config.weight_decay),
         "gamma": optax.adam(lambda count: jnp.where(count < warmup, 0.0, gamma_learning_rate),
                             b1=0.9, b2=0.9)},
        {"model": "model", "gamma": "gamma"})
    result = fit(loss, init, data, steps=steps, batch_size=batch_size, seed=seed,
                 optimizer=optimizer, progress=progress, desc="ENCO structure")
    prob = np.asarray(jax.nn.sigmoid(result.params["gamma"]), np.float64)
    mask = (prob > threshold).astype(np.int32)
    return StructureResult(mask, prob, np.asarray(result.aux["nll"]))
