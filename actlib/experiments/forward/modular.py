"""Modular world models (thesis §7.1.3): reuse per-factor heads when a factor is added. A sketch.

A factored world model has one prediction head per factor, head ``k`` seeing only the parents of
``s'^k`` (a DBN input mask over ``[s, onehot(a)]``), here ``K`` independent MLPs evaluated
together by :class:`actlib.nn.energy.StackedMLP`. Head ``k`` predicts ``s'^k = s^k + f_k(...)``
and is trained by squared error.

The sketch: train the heads of a 4-factor toy DBN (``lower_triangular`` of
:mod:`actlib.envs.toy_dbn`), then add a fifth object ``s4`` whose mechanism depends on ``s4``
itself, on ``s1`` (``c w sin(s1)``) and on action unit 0; the old factors' mechanisms do not
change. Two ways to get a 5-factor model:

* ``"reuse"``: keep the four old heads (their first layer gets a zero row for the new input,
  which their mask never lets through anyway) and train only the new head;
* ``"retrain"``: train five fresh heads on the new system.

Both use the true DBN mask and the same new data; held-out NMSE of the 5-factor model
(:func:`actlib.metrics.nmse`, averaged over factors) is recorded at every step.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from actlib import checks
from actlib.envs.toy_dbn import DBNDomain, get_domain, mean_next_state
from actlib.nn.energy import StackedMLP
from actlib.train import fit

__all__ = ["ModularConfig", "extended_domain", "true_mask", "sample", "HeadBank", "pad_new_input",
           "compose", "run_modular"]

BASE = "lower_triangular"


@dataclasses.dataclass(frozen=True)
class ModularConfig:
    """Settings of the modular-world-model sketch.

    Attributes:
        n_train, n_test: i.i.d. transitions per system (states uniform on ``[-2, 2]^K``).
        hidden: hidden width of each head (two hidden layers).
        pretrain_steps: steps to train the 4 old heads.
        steps: steps of the second stage (both variants).
        batch_size, learning_rate: AdamW settings.
        new_weight, new_gain: ``w_41`` and the gain of action unit 0 on ``s4``.
    """

    n_train: int = 4096
    n_test: int = 512
    hidden: int = 32
    pretrain_steps: int = 800
    steps: int = 600
    batch_size: int = 256
    learning_rate: float = 3e-3
    new_weight: float = 1.0
    new_gain: float = 1.0

    def __post_init__(self):
        checks.fields(self)


def extended_domain(config: ModularConfig = ModularConfig()) -> DBNDomain:
    """The base domain plus ``s4`` (parents ``s4``, ``s1``; moved by action unit 0)."""
    base = get_domain(BASE)
    k, d_a = base.n_factors, base.n_units
    G_z = np.zeros((k + 1, k + 1), np.int8)
    G_z[:k, :k] = base.G_z
    G_z[k, k] = G_z[k, 1] = 1
    G_a = np.zeros((k + 1, d_a), np.int8)
    G_a[:k] = base.G_a
    G_a[k, 0] = 1
    w = np.zeros((k + 1, k + 1))
    w[:k, :k] = base.w
    w[k, 1] = config.new_weight
    beta = np.zeros((k + 1, d_a))
    beta[:k] = base.beta
    beta[k, 0] = config.new_gain
    return DBNDomain(f"{BASE}_plus_s4", G_z, G_a, w, beta, seed=base.seed)


def true_mask(domain: DBNDomain) -> np.ndarray:
    """``float32 [K, K + |A|]``: head ``k``'s input mask over ``[s, onehot(a)]`` (all actions
    visible to a head that any action unit moves)."""
    moved = domain.G_a.any(1)
    return np.concatenate([domain.G_z, np.repeat(moved[:, None], domain.n_actions, 1)], 1).astype(np.float32)


def sample(domain: DBNDomain, n: int, seed: int) -> dict[str, np.ndarray]:
    """``n`` i.i.d. transitions: ``{"s": [n, K], "a": int [n], "s_next": [n, K]}`` (float32)."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(-2, 2, (n, domain.n_factors))
    a = rng.integers(0, domain.n_actions, n)
    s_next = mean_next_state(domain, s, a) + domain.sigma * rng.standard_normal(s.shape)
    return {"s": s.astype(np.float32), "a": a.astype(np.int32), "s_next": s_next.astype(np.float32)}


class HeadBank:
    """``K`` per-factor heads on masked inputs (a thin wrapper of :class:`StackedMLP`).

    ``apply(params, s [B, K_total], a int [B], mask [K, K_total + |A|], index)`` returns
    ``[B, K]`` predictions of ``s'`` for the factors ``index`` (``int [K]`` into ``s``):
    ``s^index[k] + f_k(mask[k] * [s, onehot(a)])``.
    """

    def __init__(self, n_heads: int, n_actions: int, hidden: int):
        self.net = StackedMLP(n_heads, (hidden, hidden, 1))
        self.n_heads, self.n_actions = n_heads, n_actions

    def inputs(self, s, a, mask):
        x = jnp.concatenate([s, jax.nn.one_hot(a, self.n_actions, dtype=s.dtype)], -1)
        return x[:, None, :] * mask                                           # [B, K, D]

    def init(self, key, s, a, mask):
        return self.net.init(key, self.inputs(s[:2], a[:2], mask))

    def apply(self, params, s, a, mask, index):
        return s[:, index] + self.net.apply(params, self.inputs(s, a, mask))[..., 0]


def pad_new_input(params, position: int):
    """Insert a zero input row at ``position`` in every head's first layer (a new factor that
    the old heads do not read)."""
    params = jax.tree_util.tree_map(lambda x: x, params)
    kernel = params["params"]["kernel_0"]
    zeros = jnp.zeros((kernel.shape[0], 1, kernel.shape[2]), kernel.dtype)
    params["params"]["kernel_0"] = jnp.concatenate([kernel[:, :position], zeros, kernel[:, position:]], 1)
    return params


def compose(old, new):
    """Stack two head banks' parameters (same input width) into one bank, old heads first."""
    return jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b], 0), old, new)


def _nmse(pred, target):
    return jnp.mean((pred - target) ** 2, 0) / jnp.var(target, 0)             # [K]


def run_modular(config: ModularConfig = ModularConfig(), seeds=(0, 1), *, progress: bool = False) -> dict[str, Any]:
    """Pretrain the old heads (seed 0), then run both variants for every seed.

    Returns:
        ``{"nmse": {"reuse": [S, steps], "retrain": [S, steps]}`` (held-out NMSE of the 5-factor
        model, mean over factors, before each step's update), ``"old_nmse_before"``: the old
        model's NMSE on the old system, ``"per_factor_final"``, ``"timing_s"`` and the number of
        trained parameters per variant.
    """
    seeds = tuple(int(s) for s in seeds)
    base, new = get_domain(BASE), extended_domain(config)
    k_old, k_new = base.n_factors, new.n_factors
    old_data, old_test = sample(base, config.n_train, 0), sample(base, config.n_test, 1)
    data, test = sample(new, config.n_train, 2), sample(new, config.n_test, 3)
    m_old, m_new = jnp.asarray(true_mask(base)), jnp.asarray(true_mask(new))
    fit_kw = dict(batch_size=config.batch_size, learning_rate=config.learning_rate, weight_decay=1e-5,
                  progress=progress)
    timing = {}

    bank_old = HeadBank(k_old, base.n_actions, config.hidden)
    idx_old = jnp.arange(k_old)

    def old_loss(params, batch, key):
        pred = bank_old.apply(params, batch["s"], batch["a"], m_old, idx_old)
        return jnp.mean((pred - batch["s_next"]) ** 2)

    t0 = time.perf_counter()
    old = fit(old_loss, lambda key: bank_old.init(key, jnp.asarray(old_data["s"]), jnp.asarray(old_data["a"]), m_old),
              old_data, steps=config.pretrain_steps, seed=0, desc="old heads", **fit_kw)
    timing["pretrain"] = time.perf_counter() - t0
    old_before = _nmse(jax.jit(bank_old.apply)(old.params, jnp.asarray(old_test["s"]), jnp.asarray(old_test["a"]),
                                      m_old, idx_old), jnp.asarray(old_test["s_next"]))

    ts, ta, tn = (jnp.asarray(test[key]) for key in ("s", "a", "s_next"))
    old_padded = pad_new_input(old.params, k_old)
    # The old heads on the new system: fixed, so their held-out error is computed once.
    old_on_new = _nmse(jax.jit(bank_old.apply)(old_padded, ts, ta, m_new[:k_old], idx_old), tn[:, :k_old])

    bank_one = HeadBank(1, new.n_actions, config.hidden)
    idx_one = jnp.array([k_old])

    def reuse_loss(params, batch, key):
        pred = bank_one.apply(params, batch["s"], batch["a"], m_new[k_old:], idx_one)
        loss = jnp.mean((pred - batch["s_next"][:, k_old:]) ** 2)
        test_new = _nmse(bank_one.apply(jax.lax.stop_gradient(params), ts, ta, m_new[k_old:], idx_one), tn[:, k_old:])
        return loss, {"nmse": (old_on_new.sum() + test_new.sum()) / k_new}

    bank_all = HeadBank(k_new, new.n_actions, config.hidden)
    idx_all = jnp.arange(k_new)

    def retrain_loss(params, batch, key):
        pred = bank_all.apply(params, batch["s"], batch["a"], m_new, idx_all)
        loss = jnp.mean((pred - batch["s_next"]) ** 2)
        test_all = _nmse(bank_all.apply(jax.lax.stop_gradient(params), ts, ta, m_new, idx_all), tn)
        return loss, {"nmse": test_all.mean()}

    s0, a0 = jnp.asarray(data["s"]), jnp.asarray(data["a"])
    apply_all = jax.jit(bank_all.apply)
    results, per_factor, n_params = {}, {}, {}
    for name, loss, bank, mask in (("reuse", reuse_loss, bank_one, m_new[k_old:]),
                                   ("retrain", retrain_loss, bank_all, m_new)):
        t0 = time.perf_counter()
        res = fit(loss, lambda key, bank=bank, mask=mask: bank.init(key, s0, a0, mask), data,
                  steps=config.steps, seeds=seeds, desc=name, **fit_kw)
        timing[name] = time.perf_counter() - t0
        results[name] = np.asarray(res.aux["nmse"])
        first = jax.tree_util.tree_map(lambda x: x[0], res.params)
        n_params[name] = int(sum(x.size for x in jax.tree_util.tree_leaves(first)))
        if name == "reuse":
            composed = compose(old_padded, first)
            per_factor[name] = np.asarray(_nmse(apply_all(composed, ts, ta, m_new, idx_all), tn))
        else:
            per_factor[name] = np.asarray(_nmse(apply_all(first, ts, ta, m_new, idx_all), tn))
    return {"nmse": results, "old_nmse_before": np.asarray(old_before), "per_factor_final": per_factor,
            "n_params": n_params, "timing_s": {"total": sum(timing.values()), **timing}}
