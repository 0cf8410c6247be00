"""The attention pattern of an action-conditioned predictor read as the DBN (thesis §7.1.2). A sketch.

A small predictor in the spirit of the action-conditioned predictor of V-JEPA 2: the inputs are
``K + 1`` tokens, one per factor (an embedding of the value ``s^j`` plus a learned position
embedding) and one for the action; output factor ``i`` has a learned query ``q_i`` and reads the
tokens through *sigmoid* attention,

    alpha_ij(s, a) = sigmoid(q_i . k_j / sqrt(d) + b_ij),     h_i = sum_j alpha_ij v_j,
    s'_hat_i = MLP_out([h_i, q_i]),

with keys ``k_j`` and values ``v_j`` linear in the token embeddings. Sigmoid rather than softmax
attention lets a factor have several parents at full weight. During training the weights are
used as the probabilities of *stochastic gates*: each ``alpha_ij`` is replaced by a relaxed
Bernoulli sample (binary concrete, temperature ``config.temperature``; Maddison et al. 2017,
Louizos et al. 2018). Without this, the L1 penalty below only shrinks every weight and the value
vectors grow to compensate (a scale ambiguity: ``alpha v = (alpha / c)(c v)``); with gates that
are 0 or 1 in distribution, a parent the prediction needs is pushed to ``alpha = 1``. There is no residual path from
``s^i`` to ``s'_hat_i``: everything a prediction uses passes through the attention weights. The
loss is the squared error plus ``lambda`` times the mean attention weight (an L1 penalty, the
sparsity regulariser of §7.1.2 applied to the attention pattern).

The weights are contextual: a gate may open only where its input matters (the action token's
gate for factor ``i`` opens for the actions that move ``s^i`` and stays shut for the others). So
the DBN read off the model is the *union over contexts* of these local graphs: ``j -> i`` is an
edge when the gate ``alpha_ij > 1/2`` on more than a fraction ``config.min_rate`` of held-out
transitions (columns ``j < K``: factor parents; column ``K``: the action), compared with the true
graph ``[G_z | any(G_a)]`` of a toy DBN domain of :mod:`actlib.envs.toy_dbn`. The action token's
mean gate per action is compared with the true action-indexed graph (which actions move which
factor).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from actlib import checks
from actlib.envs.toy_dbn import get_domain
from actlib.experiments.forward.modular import sample
from actlib.train import fit

__all__ = ["AttentionConfig", "init_predictor", "attention_weights", "predict", "true_pattern",
           "true_action_pattern",
           "run_attention"]


@dataclasses.dataclass(frozen=True)
class AttentionConfig:
    """Settings of the attention sketch.

    Attributes:
        width: token width ``d``.
        sparsity: ``lambda``, the weight of the mean attention in the loss.
        temperature: of the relaxed Bernoulli gates used in training.
        min_rate: an edge is read where the gate is open (``> 1/2``) on more than this fraction
            of held-out transitions.
        n_train, steps, batch_size, learning_rate: data and AdamW settings.
    """

    width: int = 32
    sparsity: float = 0.02
    temperature: float = 0.5
    min_rate: float = 0.02
    n_train: int = 8192
    steps: int = 1500
    batch_size: int = 128
    learning_rate: float = 3e-3

    def __post_init__(self):
        checks.fields(self)


def _dense(key, n_in, n_out):
    return {"w": jax.random.normal(key, (n_in, n_out)) / math.sqrt(n_in), "b": jnp.zeros(n_out)}


def init_predictor(key, n_factors: int, n_actions: int, width: int) -> dict[str, Any]:
    """Parameters (a dict pytree) of the predictor for ``K`` factors and ``|A|`` actions."""
    ks = jax.random.split(key, 9)
    d = width
    return {
        "value_in": _dense(ks[0], 1, d), "value_out": _dense(ks[1], d, d),
        "pos": 0.5 * jax.random.normal(ks[2], (n_factors, d)),
        "action": 0.5 * jax.random.normal(ks[3], (n_actions, d)),
        "query": 0.5 * jax.random.normal(ks[4], (n_factors, d)),
        "wk": _dense(ks[5], d, d)["w"], "wv": _dense(ks[6], d, d)["w"],
        "bias": jnp.zeros((n_factors, n_factors + 1)),
        "out1": _dense(ks[7], 2 * d, d), "out2": _dense(ks[8], d, 1),
    }


def _tokens(params, s, a):
    """``[B, K + 1, d]``: factor tokens then the action token."""
    h = jnp.tanh(s[..., None] @ params["value_in"]["w"] + params["value_in"]["b"])      # [B, K, d]
    factors = h @ params["value_out"]["w"] + params["value_out"]["b"] + params["pos"]
    return jnp.concatenate([factors, params["action"][a][:, None, :]], 1)


def attention_weights(params, s, a):
    """``alpha [B, K, K + 1]`` for states ``s [B, K]`` and actions ``a int [B]``."""
    tokens = _tokens(params, s, a)
    keys = tokens @ params["wk"]
    logits = jnp.einsum("id,bjd->bij", params["query"], keys) / math.sqrt(keys.shape[-1])
    return jax.nn.sigmoid(logits + params["bias"])


def predict(params, s, a, key=None, temperature: float = 0.5):
    """``(s'_hat [B, K], alpha [B, K, K + 1])``; with a PRNG ``key`` the weights are replaced by
    relaxed Bernoulli gates of probability ``alpha`` (training), otherwise used as they are."""
    tokens = _tokens(params, s, a)
    alpha = attention_weights(params, s, a)
    gate = alpha
    if key is not None:
        u = jax.random.uniform(key, alpha.shape, minval=1e-6, maxval=1 - 1e-6)
        logit = jnp.log(alpha + 1e-6) - jnp.log1p(-alpha + 1e-6)
        gate = jax.nn.sigmoid((logit + jnp.log(u) - jnp.log1p(-u)) / temperature)
    h = jnp.einsum("bij,bjd->bid", gate, tokens @ params["wv"])
    q = jnp.broadcast_to(params["query"], h.shape)
    z = jax.nn.relu(jnp.concatenate([h, q], -1) @ params["out1"]["w"] + params["out1"]["b"])
    return (z @ params["out2"]["w"] + params["out2"]["b"])[..., 0], alpha


def true_action_pattern(domain) -> np.ndarray:
    """``int [K, |A|]``: 1 where action ``a`` moves factor ``i`` (``a0`` moves none)."""
    d = get_domain(domain)
    return (np.abs(d.action_effects @ d.G_a.T) > 0).T.astype(np.int64)


def true_pattern(domain) -> np.ndarray:
    """``int [K, K + 1]``: ``G_z`` and, as the last column, whether any action unit moves ``s^i``."""
    d = get_domain(domain)
    return np.concatenate([d.G_z, d.G_a.any(1, keepdims=True)], 1).astype(np.int64)


def run_attention(domain: str, config: AttentionConfig = AttentionConfig(), seeds=(0,), *,
                  progress: bool = False) -> dict[str, Any]:
    """Train the predictor on i.i.d. transitions of a toy DBN domain and read its graph.

    Targets are standardised per factor. Returns a dict with ``"mean_attention"`` and
    ``"on_rate"`` (``[S, K, K + 1]``: mean gate, fraction of held-out transitions with gate > 1/2),
    ``"graph"`` (``int [S, K, K + 1]``, ``on_rate > min_rate``), ``"true"`` (``int [K, K + 1]``),
    ``"errors"``, ``"false_pos"``, ``"false_neg"`` (``int [S]``), ``"action_gate"``
    (``[S, K, |A|]``, the action token's mean gate per action), ``"action_errors"`` (``int [S]``,
    entries of ``action_gate > 1/2`` that differ from :func:`true_action_pattern`), ``"nmse"``
    (``[S]``, held-out, standardised targets) and ``"timing_s"``.
    """
    d = get_domain(domain)
    data = sample(d, config.n_train, 10)
    test = sample(d, 2048, 11)
    mean, std = data["s_next"].mean(0), data["s_next"].std(0)
    data = {**data, "y": (data["s_next"] - mean) / std}
    lam = float(config.sparsity)

    def loss(params, batch, key):
        pred, alpha = predict(params, batch["s"], batch["a"], key, config.temperature)
        mse = jnp.mean((pred - batch["y"]) ** 2)
        return mse + lam * alpha.mean(), {"mse": mse}

    start = time.perf_counter()
    res = fit(loss, lambda key: init_predictor(key, d.n_factors, d.n_actions, config.width), data,
              steps=config.steps, batch_size=config.batch_size, seeds=tuple(int(s) for s in seeds),
              learning_rate=config.learning_rate, weight_decay=1e-5, progress=progress, desc=f"attention {domain}")
    ts, ta = jnp.asarray(test["s"]), jnp.asarray(test["a"])
    y_test = (test["s_next"] - mean) / std

    def evaluate(params):
        pred, alpha = predict(params, ts, ta)
        per_action = jax.ops.segment_sum(alpha[:, :, -1], ta, d.n_actions) / jnp.maximum(
            jnp.bincount(ta, length=d.n_actions), 1)[:, None]
        return alpha.mean(0), (alpha > 0.5).mean(0), per_action.T, jnp.mean((pred - y_test) ** 2)

    mean_alpha, on_rate, action_gate, nmse = (np.asarray(x) for x in jax.jit(jax.vmap(evaluate))(res.params))
    graph = (on_rate > config.min_rate).astype(np.int64)
    true, true_action = true_pattern(d), true_action_pattern(d)
    action_graph = (action_gate > 0.5).astype(np.int64)
    return {"mean_attention": mean_alpha, "on_rate": on_rate, "graph": graph, "true": true,
            "errors": (graph != true).sum((1, 2)), "false_pos": ((graph == 1) & (true == 0)).sum((1, 2)),
            "false_neg": ((graph == 0) & (true == 1)).sum((1, 2)), "action_gate": action_gate,
            "action_errors": (action_graph != true_action).sum((1, 2)), "true_action": true_action,
            "nmse": nmse, "timing_s": {"total": time.perf_counter() - start}}
