"""A latent-action bottleneck collapses onto an action-correlated distractor (thesis §7.1.2). A sketch.

The world has two factors ``x = (c, d)``: ``c`` is controlled, ``d`` is an exogenous distractor::

    c' = c + mu[a] + 0.02 eps,          mu = (0, +0.3, -0.3, +0.6, -0.6)  (a = 0 is the no-op a0)
    d' = d + kappa (zeta + 0.5 xi),     zeta = +-1,  P(zeta = sign mu[a]) = p_corr  (1/2 for a0)

so the distractor's jumps are larger than the action's effects when ``kappa`` is large, and
correlated with the action (``p_corr > 1/2``). Two models see the same transitions:

* ``"latent_action"`` (LAPO-style, Schmidt & Jiang 2024): an inverse model ``q(z | x, x')`` over
  ``|Z| = |A|`` codes and a forward model ``x' = x + g(x, z)``, trained on
  ``E_{z ~ q} ||x' - x - g(x, z)||^2``. It never sees ``a``; its code is its "action";
* ``"factored"`` (the action-indexed factorisation ``z = (z_c, z_e)`` of §7.1.2): the forward model
  ``x' = x + A(x, a) + B(x, z_e)`` takes the agent's own action ``a`` (the intervention) in one
  pathway and an exogenous code ``z_e ~ q(z_e | x, x')`` in the other, with mechanism sparsity on
  the action's effect against the no-op, ``lambda E |A(x, a) - A(x, a0)|_1`` (``lambda = 0``: the
  same model without the sparsity term).

What each model treats as "what the action does" is measured by the **control alignment**: the
share of the (usage-weighted) variance of the code's or action's mean effect that lies along the
controlled factor ``c``, in ``[0, 1]`` (1: the "action" moves only ``c``; 0: only the distractor).
For the latent-action model we also report how well its codes predict the true action (accuracy
of the majority code-to-action map, chance 1/5 here) and NMI(code; action).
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
from actlib.train import fit

__all__ = ["MODELS", "LatentActionConfig", "sample", "control_alignment", "code_action_accuracy",
           "run_latent_action", "sweep"]

MODELS: tuple[str, ...] = ("latent_action", "factored", "factored_no_sparsity")
MU = np.array([0.0, 0.3, -0.3, 0.6, -0.6])


@dataclasses.dataclass(frozen=True)
class LatentActionConfig:
    """Settings of the latent-action sketch.

    Attributes:
        kappa: distractor strength; p_corr: P(distractor jump has the action's sign).
        n: transitions; hidden: MLP width; steps, batch_size, learning_rate: AdamW settings.
        sparsity: ``lambda`` of the factored model.
    """

    kappa: float = 1.0
    p_corr: float = 0.8
    n: int = 8192
    hidden: int = 32
    steps: int = 1000
    batch_size: int = 256
    learning_rate: float = 3e-3
    sparsity: float = 0.05

    def __post_init__(self):
        checks.fields(self)
        if not 0 <= self.p_corr <= 1:
            raise ValueError(f"p_corr must lie in [0, 1]; got {self.p_corr}")
        if self.kappa < 0:
            raise ValueError(f"kappa must be >= 0; got {self.kappa}")


def sample(config: LatentActionConfig, seed: int) -> dict[str, np.ndarray]:
    """Transitions ``{"x": [n, 2], "a": int [n], "x_next": [n, 2], "zeta": int [n]}`` (module docstring)."""
    rng = np.random.default_rng(seed)
    n = config.n
    x = rng.uniform(-1, 1, (n, 2))
    a = rng.integers(0, len(MU), n)
    sign = np.sign(MU[a])
    agree = rng.random(n) < np.where(sign == 0, 0.5, config.p_corr)
    zeta = np.where(sign == 0, np.where(agree, 1.0, -1.0), np.where(agree, sign, -sign))
    dc = MU[a] + 0.02 * rng.standard_normal(n)
    dd = config.kappa * (zeta + 0.5 * rng.standard_normal(n))
    x_next = x + np.stack([dc, dd], 1)
    return {"x": x.astype(np.float32), "a": a.astype(np.int32), "x_next": x_next.astype(np.float32),
            "zeta": zeta.astype(np.int32)}


def _mlp_init(key, sizes):
    keys = jax.random.split(key, len(sizes) - 1)
    return [{"w": jax.random.normal(k, (i, o)) / math.sqrt(i), "b": jnp.zeros(o)}
            for k, i, o in zip(keys, sizes[:-1], sizes[1:], strict=True)]


def _mlp(params, x):
    for layer in params[:-1]:
        x = jax.nn.relu(x @ layer["w"] + layer["b"])
    return x @ params[-1]["w"] + params[-1]["b"]


def _init(key, hidden: int):
    k1, k2, k3 = jax.random.split(key, 3)
    n_a = len(MU)
    return {"inverse": _mlp_init(k1, [4, hidden, hidden, n_a]),          # q(z | x, x' - x)
            "code": _mlp_init(k2, [2 + n_a, hidden, 2]),                 # g or B: (x, z) -> dx
            "action": _mlp_init(k3, [2 + n_a, hidden, 2])}               # A: (x, a) -> dx


def _effect(params, name, x, index):
    onehot = jax.nn.one_hot(index, len(MU))
    return _mlp(params[name], jnp.concatenate([x, onehot], -1))


def _all_codes(params, name, x):
    """``[B, |Z|, 2]``: the pathway's effect for every code (or action)."""
    return jax.vmap(lambda z: _effect(params, name, x, jnp.full(x.shape[0], z)), out_axes=1)(jnp.arange(len(MU)))


def _loss(model: str, sparsity: float):
    def loss(params, batch, key):
        x, dx = batch["x"], batch["x_next"] - batch["x"]
        q = jax.nn.softmax(_mlp(params["inverse"], jnp.concatenate([x, dx], -1)))       # [B, Z]
        code_dx = _all_codes(params, "code", x)                                         # [B, Z, 2]
        if model == "latent_action":
            pred = code_dx
            penalty = 0.0
        else:
            act = _effect(params, "action", x, batch["a"])
            pred = act[:, None] + code_dx
            penalty = jnp.abs(act - _effect(params, "action", x, jnp.zeros_like(batch["a"]))).sum(-1).mean()
        err = ((dx[:, None] - pred) ** 2).sum(-1)                                       # [B, Z]
        mse = (q * err).sum(-1).mean()
        return mse + sparsity * penalty, {"mse": mse}
    return loss


def control_alignment(effects, weights=None) -> float:
    """Share of the weighted variance of per-code mean effects that lies along ``c``.

    Args:
        effects: ``[Z, 2]`` mean displacement ``(dc, dd)`` of each code or action.
        weights: ``[Z]`` usage (default uniform).

    Returns:
        ``Var_w(dc) / (Var_w(dc) + Var_w(dd))`` in ``[0, 1]`` (NaN if all effects are equal).
    """
    e = np.asarray(effects, np.float64)
    w = np.full(len(e), 1.0 / len(e)) if weights is None else np.asarray(weights, np.float64) / np.sum(weights)
    var = (w[:, None] * (e - (w[:, None] * e).sum(0)) ** 2).sum(0)
    total = var.sum()
    return float(var[0] / total) if total > 0 else float("nan")


def code_action_accuracy(codes, actions) -> float:
    """Accuracy of predicting the action by the majority action of each code."""
    codes, actions = np.asarray(codes), np.asarray(actions)
    correct = 0
    for z in np.unique(codes):
        correct += np.bincount(actions[codes == z]).max()
    return float(correct / len(codes))


def run_latent_action(model: str, config: LatentActionConfig = LatentActionConfig(), kappas=(0.0, 1.0, 2.0),
                      seeds=(0,)) -> dict[str, Any]:
    """Train ``model`` (one of :data:`MODELS`) at every distractor strength and measure it on
    fresh transitions.

    The models of all ``kappas`` train in one :func:`actlib.train.fit` call: the data carry a
    ``kappa`` axis, the parameters a leading ``kappa`` axis, and the loss is the sum of the
    independent per-``kappa`` losses (AdamW acts elementwise, so this is the same as training them
    one by one, with shared minibatch indices).

    Returns ``{"alignment": [len(kappas), S], "accuracy": ..., "nmi": ..., "timing_s"}``; accuracy
    and NMI are those of the (exogenous, for the factored models) code against the true action.
    """
    from sklearn.metrics import normalized_mutual_info_score

    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; expected one of {MODELS}")
    kappas = tuple(float(k) for k in kappas)
    if not kappas:
        raise ValueError("kappas must hold at least one distractor strength")
    sparsity = config.sparsity if model == "factored" else 0.0
    configs = [dataclasses.replace(config, kappa=k) for k in kappas]
    train = [sample(c, 0) for c in configs]
    tests = [sample(c, 1) for c in configs]
    data = {key: np.stack([d[key] for d in train], 1) for key in ("x", "a", "x_next")}   # [n, kappa, ...]
    single = _loss(model, sparsity)

    def loss(params, batch, key):
        per, aux = jax.vmap(single, in_axes=(0, 1, None))(params, batch, key)
        return per.sum(), {"mse": aux["mse"].mean()}

    def init(key):
        return jax.vmap(lambda k: _init(k, config.hidden))(jax.random.split(key, len(kappas)))

    start = time.perf_counter()
    res = fit(loss, init, data, steps=config.steps, batch_size=config.batch_size,
              seeds=tuple(int(s) for s in seeds), learning_rate=config.learning_rate, weight_decay=1e-5,
              progress=False)
    pathway = "code" if model == "latent_action" else "action"

    @jax.jit
    def evaluate(params, x, dx):
        codes = jnp.argmax(_mlp(params["inverse"], jnp.concatenate([x, dx], -1)), -1)
        return codes, _all_codes(params, pathway, x).mean(0)                           # [n], [Z, 2]

    out = {"alignment": [], "accuracy": [], "nmi": []}
    for ki, test in enumerate(tests):
        x, dx = jnp.asarray(test["x"]), jnp.asarray(test["x_next"] - test["x"])
        row = {key: [] for key in out}
        for si in range(len(res.seeds)):
            params = jax.tree_util.tree_map(lambda p, s=si, k=ki: p[s, k], res.params)
            codes, effects = (np.asarray(v) for v in evaluate(params, x, dx))
            if model == "latent_action":
                usage = np.bincount(codes, minlength=len(MU))
            else:
                effects, usage = effects - effects[0], None
            row["alignment"].append(control_alignment(effects, usage))
            row["accuracy"].append(code_action_accuracy(codes, test["a"]))
            row["nmi"].append(float(normalized_mutual_info_score(test["a"], codes)))
        for key in out:
            out[key].append(row[key])
    out = {k: np.asarray(v) for k, v in out.items()}
    out["timing_s"] = {"total": time.perf_counter() - start}
    return out


def sweep(kappas=(0.0, 1.0, 2.0), models=MODELS, config: LatentActionConfig = LatentActionConfig(),
          seeds=(0,)) -> dict[str, dict[str, Any]]:
    """:func:`run_latent_action` for every model: ``{model: {"alignment": [len(kappas), S], ...}}``."""
    return {m: run_latent_action(m, config, kappas, seeds) for m in models}
