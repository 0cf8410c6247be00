"""Gaussian transition models of §3.4: the (beta-)NLL, the vanilla and factored (DBN-masked)
networks and their loss.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp

from actlib import checks

__all__ = [
    "VARIANTS", "WorldModelConfig", "gaussian_nll", "init_transition", "apply_transition",
    "transition_loss",
]

#: The two model variants of §3.4.
VARIANTS: tuple[str, ...] = ("vanilla", "factored")

_LOG_2PI = math.log(2.0 * math.pi)


def gaussian_nll(mean, log_std, target):
    """Negative log-density of ``target`` under ``N(mean, diag exp(log_std)^2)``, elementwise.

    ``0.5 * ((target - mean) / sigma)^2 + log sigma + 0.5 * log(2 pi)``, the per-dimension term of
    the Gaussian transition model of §3.4; sum over the last axis for the joint density.

    Args:
        mean, log_std, target: broadcastable float arrays (e.g. ``[N, K]``).

    Returns:
        float array of the broadcast shape.
    """
    inv = jnp.exp(-log_std)
    return 0.5 * jnp.square((target - mean) * inv) + log_std + 0.5 * _LOG_2PI


@dataclasses.dataclass(frozen=True)
class WorldModelConfig:
    """Settings of a latent world model (§3.4) and its training.

    Attributes:
        hidden: width of the hidden layers (vanilla: one MLP; factored: each per-factor head).
        factored_hidden: width of each factored head (default: ``hidden // 2``, the heads being
            ``K`` separate networks).
        min_log_std, max_log_std: soft bounds on the predicted log-std in standardised units
            (PETS-style softplus clamps, Chua et al. 2018).
        steps, batch_size, learning_rate, weight_decay: optimisation of the transition model.
        reward_steps, reward_pos_weight: optimisation of the reward model and the weight of
            positive (rewarded) transitions in its cross-entropy (rare successes in Taxi).
        nll_beta: the beta of beta-NLL (Seitzer et al. 2022): each dimension's NLL is weighted by
            ``stop_gradient(sigma^(2 beta))``. ``0`` is the plain Gaussian NLL; with it, the mean
            of a badly predicted dimension gets a gradient shrunk by ``1 / sigma^2`` and stalls
            (Taxi's expert factors, 1k steps: 30% of 1-step predictions off by > 0.5 with
            beta = 0, 11% with 0.5, 2% with 1, the default).
    """

    hidden: int = 128
    factored_hidden: int | None = None
    min_log_std: float = -5.0
    max_log_std: float = 1.0
    steps: int = 2_000
    batch_size: int = 256
    learning_rate: float = 2e-3
    weight_decay: float = 1e-5
    reward_steps: int = 2_000
    reward_pos_weight: float = 10.0
    nll_beta: float = 1.0

    def __post_init__(self):
        checks.fields(self)
        checks.positive_int("hidden", self.hidden)
        if self.factored_hidden is not None:
            checks.positive_int("factored_hidden", self.factored_hidden)
        checks.positive_int("steps", self.steps)
        checks.positive_int("batch_size", self.batch_size)
        checks.positive_int("reward_steps", self.reward_steps)
        if not (math.isfinite(self.nll_beta) and 0 <= self.nll_beta <= 1):
            raise ValueError(f"nll_beta must lie in [0, 1]; got {self.nll_beta!r}")
        if not self.min_log_std < self.max_log_std:
            raise ValueError(f"min_log_std ({self.min_log_std}) must be below max_log_std ({self.max_log_std})")
        for name in ("learning_rate", "reward_pos_weight"):
            checks.positive(name, getattr(self, name))

    @property
    def head_hidden(self) -> int:
        return self.factored_hidden if self.factored_hidden is not None else max(8, self.hidden // 2)


def _dense(key, n_in: int, n_out: int, batch: tuple[int, ...] = ()):
    scale = 1.0 / math.sqrt(n_in)
    w = jax.random.uniform(key, (*batch, n_in, n_out), jnp.float32, -scale, scale) * math.sqrt(3.0)
    return {"w": w, "b": jnp.zeros((*batch, n_out), jnp.float32)}


def init_transition(key, variant: str, n_latent: int, n_actions: int,
                    config: WorldModelConfig = WorldModelConfig()) -> dict[str, Any]:
    """Parameters of a ``variant`` transition model (a dict pytree).

    Vanilla: dense layers ``(K + |A|) -> H -> H -> 2K``. Factored: stacked per-factor layers
    ``[K, K + |A|, H_f]`` (on the masked inputs) plus ``[K, K + 1, H_f]`` (on the mask row itself),
    ``[K, H_f, H_f]``, ``[K, H_f, 2]`` (mean and log-std of ``z'^k``).
    The last layer starts at zero, so a fresh model predicts "no change" with unit std.
    """
    _check_variant(variant)
    k, n_a = checks.positive_int("n_latent", n_latent), checks.positive_int("n_actions", n_actions)
    k1, k2, k3 = jax.random.split(key, 3)
    if variant == "vanilla":
        h = config.hidden
        params = {"l1": _dense(k1, k + n_a, h), "l2": _dense(k2, h, h), "l3": _dense(k3, h, 2 * k)}
    else:
        h = config.head_hidden
        k4 = jax.random.fold_in(k1, 1)
        params = {"l1": _dense(k1, k + n_a, h, (k,)), "l2": _dense(k2, h, h, (k,)),
                  "l3": _dense(k3, h, 2, (k,)),
                  "lm": {"w": _dense(k4, k + 1, h, (k,))["w"]}}
    params["l3"] = jax.tree_util.tree_map(jnp.zeros_like, params["l3"])
    return params


def _check_variant(variant: str) -> None:
    if variant not in VARIANTS:
        raise ValueError(f"unknown model variant {variant!r}; expected one of {VARIANTS}")


def _soft_clamp(x, low: float, high: float):
    x = high - jax.nn.softplus(high - x)
    return low + jax.nn.softplus(x - low)


def _input_mask(mask, n_actions: int):
    """``[..., K, K + 1]`` parent mask -> ``[..., K, K + |A|]`` mask over ``[z, onehot(a)]``."""
    action = jnp.repeat(mask[..., -1:], n_actions, axis=-1)
    return jnp.concatenate([mask[..., :-1], action], axis=-1)


def apply_transition(params, variant: str, zn, a, n_actions: int, mask=None,
                     config: WorldModelConfig = WorldModelConfig()):
    """Predicted mean and log-std of the next standardised latent.

    Args:
        params: from :func:`init_transition`.
        variant: ``"vanilla"`` or ``"factored"``.
        zn: standardised latents ``float [B, K]``.
        a: actions ``int [B]``.
        n_actions: ``|A|``.
        mask: factored only: ``[K, K + 1]`` shared by the batch, or ``[B, K, K + 1]`` one per
            sample (ENCO's sampled graphs). ``None`` means the full mask.
        config: for the log-std bounds.

    Returns:
        ``(mean, log_std)``, each ``float [B, K]``.
    """
    x = jnp.concatenate([zn, jax.nn.one_hot(a, n_actions, dtype=zn.dtype)], axis=-1)
    k = zn.shape[-1]
    if variant == "vanilla":
        h = jax.nn.relu(x @ params["l1"]["w"] + params["l1"]["b"])
        h = jax.nn.relu(h @ params["l2"]["w"] + params["l2"]["b"])
        out = h @ params["l3"]["w"] + params["l3"]["b"]
        delta, raw_log_std = out[..., :k], out[..., k:]
        mean = zn + delta
    else:
        if mask is None:
            mask = jnp.ones((k, k + 1), zn.dtype)
        m_in = _input_mask(mask, n_actions)                     # [K, D] or [B, K, D]
        xm = x[:, None, :] * m_in                               # [B, K, D]: head k's inputs
        # The mask itself is an input too, so a head can tell "parent j is absent" from "z^j = 0"
        # (ENCO's sampled graphs vary per example); with a fixed mask it is a constant bias.
        m_b = jnp.broadcast_to(mask, (x.shape[0], k, k + 1))
        pre = (jnp.einsum("bkd,kdh->bkh", xm, params["l1"]["w"])
               + jnp.einsum("bkj,kjh->bkh", m_b, params["lm"]["w"]) + params["l1"]["b"])
        h = jax.nn.relu(pre)
        h = jax.nn.relu(jnp.einsum("bkh,khg->bkg", h, params["l2"]["w"]) + params["l2"]["b"])
        out = jnp.einsum("bkh,kho->bko", h, params["l3"]["w"]) + params["l3"]["b"]   # [B, K, 2]
        self_edge = jnp.diagonal(mask[..., :k], axis1=-2, axis2=-1)                # [K] or [B, K]
        mean = zn * self_edge + out[..., 0]
        raw_log_std = out[..., 1]
    return mean, _soft_clamp(raw_log_std, config.min_log_std, config.max_log_std)


# Jitted forms (static: variant, n_actions, config) used by predict(): eager JAX would compile
# every primitive separately, which costs seconds on a loaded 2-core machine.
_apply_jit = jax.jit(apply_transition, static_argnums=(1, 4, 6))


def transition_loss(params, variant: str, batch, n_actions: int, mask=None,
                    config: WorldModelConfig = WorldModelConfig()):
    """Gaussian (beta-)NLL of ``batch["z_next"]`` given ``batch["z"]``, ``batch["a"]`` (standardised).

    Returns ``(loss, aux)``: the beta-NLL (:attr:`WorldModelConfig.nll_beta`) summed over
    dimensions and averaged over the batch; ``aux`` holds the plain NLL and the mean squared error
    of the predicted mean.
    """
    mean, log_std = apply_transition(params, variant, batch["z"], batch["a"], n_actions, mask, config)
    per_dim = gaussian_nll(mean, log_std, batch["z_next"])
    weight = jax.lax.stop_gradient(jnp.exp(2.0 * config.nll_beta * log_std))
    loss = (weight * per_dim).sum(-1).mean()
    return loss, {"nll": per_dim.sum(-1).mean(), "mse": jnp.mean(jnp.square(mean - batch["z_next"]))}
