"""Latent world models, DBN structure learning and shooting planners (thesis §3.4, Figure 3.5).

§3.4 measures how useful a frozen representation ``z`` is for decision making by training
predictive models on top of it and planning with them. This module holds the pieces, each a pure
function of arrays (JAX), independent of any environment:

* **Gaussian transition models** ``p(z' | z, a) = N(mu(z, a), diag sigma^2(z, a))`` trained by the
  Gaussian negative log-likelihood (:func:`gaussian_nll`; by default its beta-NLL weighting,
  Seitzer et al. 2022, see :class:`WorldModelConfig`) with :func:`actlib.train.fit`:

  - ``"vanilla"``: one MLP maps ``[z, onehot(a)]`` to the mean and log-std of all of ``z'``;
  - ``"factored"``: one small MLP per factor ``k`` sees only the parents of ``k`` under a DBN mask
    ``M in {0, 1}^{K x (K + 1)}`` over ``[z^1..z^K, a]`` (a masked input layer; the mask row is
    also an input, a constant bias once the mask is fixed). All ``K`` heads are evaluated at once
    (stacked weights, one ``einsum`` per layer).

  Both predict the change of the *standardised* latent (``z`` minus its training mean, over its
  training std); the factored head ``k`` adds the residual ``z^k`` only when ``M[k, k] = 1``, so a
  masked input never reaches a head, not even through the skip connection.
* a **Bernoulli reward/success model** ``p(r = 1 | z, a)`` (a logistic MLP, rewards in [0, 1]).
* **Structure learning**, :func:`learn_structure`: ENCO (Lippe et al. 2022) specialised to a DBN;
  see that function for what is kept and what is simplified.
* **Open-loop NMSE over the horizon** (Figure 3.5b), :func:`nmse_over_horizon`.
* **Planners** (Figure 3.5a): random shooting (:func:`random_shooting`, Rao 2009; Nagabandi et
  al. 2018) and the cross-entropy method over categorical action sequences (:func:`cem`), both
  scoring sequences by :func:`rollout_returns` in any model ``step_fn(z, a) -> (z', r, done)``.
  Replanning at every step (MPC) is the caller's loop (:mod:`actlib.experiments.planning`).

Shapes: ``z: float [N, K]`` (``K`` latent dimensions; each one is a "factor" of the DBN),
``a: int [N]`` in ``[0, |A|)``, masks ``[K, K + 1]`` whose last column is the action.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from actlib import checks

__all__ = [
    "VARIANTS",
    "WorldModelConfig",
    "WorldModel",
    "StructureResult",
    "gaussian_nll",
    "init_transition",
    "apply_transition",
    "transition_loss",
    "fit_transition",
    "fit_reward",
    "fit_world_model",
    "learn_structure",
    "predict",
    "reward_prob",
    "model_step",
    "rollout_means",
    "nmse_over_horizon",
    "rollout_returns",
    "random_shooting",
    "cem",
]

#: The two model variants of §3.4.
VARIANTS: tuple[str, ...] = ("vanilla", "factored")

StepFn = Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array, jax.Array]]
"""``step_fn(z [K], a []) -> (z' [K], reward [], done [])`` for one state (planners vmap it)."""

_LOG_2PI = math.log(2.0 * math.pi)


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def _check_latents(name: str, z) -> np.ndarray:
    a = np.asarray(z)
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"{name} must be a non-empty float array [N, K]; got shape {a.shape}")
    if a.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be numeric; got dtype {a.dtype}")
    a = a.astype(np.float32)
    checks.check_finite(name, a)
    return a


def _check_actions(a, n: int, n_actions: int) -> np.ndarray:
    a = checks.actions(a, n_actions)
    if a.shape != (n,):
        raise ValueError(f"actions must be an integer array [N] = [{n}]; got shape {a.shape}")
    return a.astype(np.int32)


def _check_transitions(z, a, z_next, n_actions):
    """Validated ``(z [N, K], a int [N], z_next [N, K], n_actions)`` of a transition dataset."""
    z = _check_latents("z", z)
    z_next = _check_latents("z_next", z_next)
    if z.shape != z_next.shape:
        raise ValueError(f"z and z_next must have the same shape; got {z.shape} and {z_next.shape}")
    n_actions = checks.positive_int("n_actions", n_actions)
    return z, _check_actions(a, len(z), n_actions), z_next, n_actions


def _check_mask(mask, n_latent: int) -> np.ndarray:
    m = np.asarray(mask)
    if m.shape != (n_latent, n_latent + 1):
        raise ValueError(f"mask must have shape [K, K + 1] = [{n_latent}, {n_latent + 1}] "
                         f"(parents z^1..z^K then the action); got {m.shape}")
    if not np.all((m == 0) | (m == 1)):
        raise ValueError("mask entries must be 0 or 1")
    return m.astype(np.float32)


# --------------------------------------------------------------------------------------------
# Gaussian likelihood
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# Transition models
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# The fitted model
# --------------------------------------------------------------------------------------------


class WorldModel(NamedTuple):
    """A trained latent world model: transition, reward, and the standardisation of ``z``.

    Attributes:
        variant: ``"vanilla"`` or ``"factored"``.
        n_actions: ``|A|``.
        z_mean, z_std: ``float32 [K]`` training statistics (``z_std`` is 1 for constant dims).
        transition: transition parameters (:func:`init_transition`).
        reward: reward-model parameters (``None`` when no reward model was fitted).
        mask: ``float32 [K, K + 1]`` DBN mask of the factored variant (``None`` for vanilla).
        config: the :class:`WorldModelConfig` used.
        final_nll: mean training NLL (plain, not beta-weighted) over the last 10% of the steps,
            in standardised units.
    """

    variant: str
    n_actions: int
    z_mean: np.ndarray
    z_std: np.ndarray
    transition: Any
    reward: Any
    mask: np.ndarray | None
    config: WorldModelConfig
    final_nll: float


def _standardiser(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = z.mean(0)
    std = z.std(0)
    return mean.astype(np.float32), np.where(std > 1e-8, std, 1.0).astype(np.float32)


def fit_transition(z, a, z_next, *, variant: str, n_actions: int, mask=None,
                   config: WorldModelConfig = WorldModelConfig(), seed: int = 0,
                   progress: bool = False) -> WorldModel:
    """Fit a Gaussian transition model ``p(z' | z, a)`` by maximum likelihood (§3.4).

    Args:
        z, z_next: latents ``float [N, K]`` before and after each transition.
        a: actions ``int [N]``.
        variant: ``"vanilla"`` or ``"factored"``.
        n_actions: ``|A|``.
        mask: factored only, ``{0, 1}^{K x (K + 1)}`` (default: full).
        config, seed, progress: training settings.

    Returns:
        a :class:`WorldModel` without a reward model (see :func:`fit_reward`).
    """
    from actlib.train import fit

    _check_variant(variant)
    z, a, z_next, n_actions = _check_transitions(z, a, z_next, n_actions)
    k = z.shape[1]
    if variant == "vanilla":
        if mask is not None:
            raise ValueError("the vanilla model takes no mask (it predicts all of z' from all of [z, a])")
        mask_arr = None
    else:
        mask_arr = _check_mask(np.ones((k, k + 1)) if mask is None else mask, k)
    if config.batch_size > len(z):
        raise ValueError(f"batch_size ({config.batch_size}) is larger than the dataset (N = {len(z)})")
    mean, std = _standardiser(z)
    data = {"z": (z - mean) / std, "a": a, "z_next": (z_next - mean) / std}
    jmask = None if mask_arr is None else jnp.asarray(mask_arr)

    def loss(params, batch, key):
        return transition_loss(params, variant, batch, n_actions, jmask, config)

    result = fit(loss, lambda key: init_transition(key, variant, k, n_actions, config), data,
                 steps=config.steps, batch_size=config.batch_size, seed=seed,
                 learning_rate=config.learning_rate, weight_decay=config.weight_decay,
                 progress=progress, desc=f"{variant} transition")
    tail = max(1, config.steps // 10)
    return WorldModel(variant, n_actions, mean, std, result.params, None, mask_arr, config,
                      float(np.mean(result.aux["nll"][-tail:])))


def _init_reward(key, n_latent: int, n_actions: int, hidden: int):
    k1, k2, k3 = jax.random.split(key, 3)
    return {"l1": _dense(k1, n_latent + n_actions, hidden), "l2": _dense(k2, hidden, hidden),
            "l3": jax.tree_util.tree_map(jnp.zeros_like, _dense(k3, hidden, 1))}


def _reward_logit(params, zn, a, n_actions: int):
    x = jnp.concatenate([zn, jax.nn.one_hot(a, n_actions, dtype=zn.dtype)], axis=-1)
    h = jax.nn.relu(x @ params["l1"]["w"] + params["l1"]["b"])
    h = jax.nn.relu(h @ params["l2"]["w"] + params["l2"]["b"])
    return (h @ params["l3"]["w"] + params["l3"]["b"])[..., 0]


_reward_logit_jit = jax.jit(_reward_logit, static_argnums=3)


def fit_reward(model: WorldModel, z, a, reward, *, seed: int = 0, progress: bool = False) -> WorldModel:
    """Fit the Bernoulli reward model ``p(r = 1 | z, a)`` and attach it to ``model``.

    Rewards must lie in ``[0, 1]`` (Taxi: 1 for a delivery); the loss is the cross-entropy with
    positives weighted by ``config.reward_pos_weight`` (deliveries are ~0.3% of random-action
    Taxi transitions), so the output ranks states and actions by their chance of success rather
    than being a calibrated probability. The model is an MLP ``(K + |A|) -> H -> H -> 1`` on the
    standardised latent, shared by both variants (the factored structure concerns ``z'`` only).
    """
    from actlib.train import fit

    z = _check_latents("z", z)
    a = _check_actions(a, len(z), model.n_actions)
    r = np.asarray(reward, dtype=np.float32)
    if r.shape != (len(z),):
        raise ValueError(f"reward must be float [N] = [{len(z)}]; got shape {r.shape}")
    if not np.all(np.isfinite(r)) or r.min() < 0 or r.max() > 1:
        raise ValueError("rewards must lie in [0, 1] for the Bernoulli reward model "
                         f"(got range [{np.nanmin(r)}, {np.nanmax(r)}])")
    cfg = model.config
    data = {"z": (z - model.z_mean) / model.z_std, "a": a, "r": r}
    w_pos = float(cfg.reward_pos_weight)

    def loss(params, batch, key):
        logit = _reward_logit(params, batch["z"], batch["a"], model.n_actions)
        r = batch["r"]
        ce = -(w_pos * r * jax.nn.log_sigmoid(logit) + (1 - r) * jax.nn.log_sigmoid(-logit))
        return ce.mean()

    result = fit(loss, lambda key: _init_reward(key, z.shape[1], model.n_actions, cfg.hidden), data,
                 steps=cfg.reward_steps, batch_size=min(cfg.batch_size, len(z)), seed=seed,
                 learning_rate=cfg.learning_rate, weight_decay=cfg.weight_decay,
                 progress=progress, desc="reward model")
    return model._replace(reward=result.params)


def fit_world_model(z, a, z_next, reward, *, variant: str, n_actions: int, mask=None,
                    config: WorldModelConfig = WorldModelConfig(), seed: int = 0,
                    progress: bool = False) -> WorldModel:
    """:func:`fit_transition` then :func:`fit_reward` (the two models of §3.4)."""
    model = fit_transition(z, a, z_next, variant=variant, n_actions=n_actions, mask=mask,
                           config=config, seed=seed, progress=progress)
    return fit_reward(model, z, a, reward, seed=seed, progress=progress)


def predict(model: WorldModel, z, a):
    """Mean and std of ``p(z' | z, a)`` in the latent's own units.

    Args:
        z: ``float [B, K]``; a: ``int [B]``.

    Returns:
        ``(mean, std)``, each ``float [B, K]``.
    """
    zn = (jnp.asarray(z, jnp.float32) - model.z_mean) / model.z_std
    mask = None if model.mask is None else jnp.asarray(model.mask)
    mean, log_std = _apply_jit(model.transition, model.variant, zn, jnp.asarray(a, jnp.int32),
                               model.n_actions, mask, model.config)
    return mean * model.z_std + model.z_mean, jnp.exp(log_std) * model.z_std


def reward_prob(model: WorldModel, z, a):
    """``p(r = 1 | z, a)`` of the reward model, ``float [B]`` for ``z [B, K]``, ``a int [B]``."""
    if model.reward is None:
        raise ValueError("this WorldModel has no reward model: fit one with fit_reward()")
    zn = (jnp.asarray(z, jnp.float32) - model.z_mean) / model.z_std
    return jax.nn.sigmoid(_reward_logit_jit(model.reward, zn, jnp.asarray(a, jnp.int32), model.n_actions))


def model_step(model: WorldModel, *, terminal_reward: bool = True) -> StepFn:
    """A planner's ``step_fn(z [K], a []) -> (z', r, done)`` using the model's mean transition.

    ``r = p(r = 1 | z, a)`` from the reward model (0 if there is none). With ``terminal_reward``
    (Taxi: a delivery ends the episode), ``done = r``, so :func:`rollout_returns` scores a sequence
    by its (discounted) chance of a first success.
    """
    def step(z, a):
        mean, _ = predict(model, z[None], a[None])
        r = jnp.zeros((), jnp.float32) if model.reward is None else reward_prob(model, z[None], a[None])[0]
        return mean[0], r, (r if terminal_reward else jnp.zeros_like(r))

    return step


# --------------------------------------------------------------------------------------------
# Structure learning (ENCO for DBNs)
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# Multi-step prediction error (Figure 3.5b)
# --------------------------------------------------------------------------------------------


def rollout_means(model: WorldModel, z0, actions):
    """Open-loop mean predictions ``z_hat_{t+1..t+H}`` from ``z0`` under an action sequence.

    Args:
        z0: ``float [B, K]`` start latents.
        actions: ``int [B, H]``.

    Returns:
        ``float [B, H, K]``: entry ``h - 1`` is the prediction ``h`` steps ahead (each step feeds
        the previous mean back in, no sampling).
    """
    return _rollout(lambda z, a: predict(model, z, a)[0], z0, actions)


def _rollout(mean_fn, z0, actions):
    def body(z, a):
        mean = jnp.asarray(mean_fn(z, a), jnp.float32)
        return mean, mean

    _, preds = jax.lax.scan(body, jnp.asarray(z0, jnp.float32), jnp.asarray(actions, jnp.int32).T)
    return jnp.swapaxes(preds, 0, 1)


def nmse_over_horizon(model, z_traj, actions, horizon: int, *, valid=None) -> np.ndarray:
    """NMSE of open-loop ``h``-step predictions, ``h = 1..horizon`` (Figure 3.5b).

    Every start ``t`` of every held-out trajectory with ``t + horizon <= T`` is rolled out with the
    logged actions; for each ``h`` the predictions ``z_hat_{t+h}`` are scored against the encoded
    ``z_{t+h}`` by :func:`actlib.metrics.nmse` (squared error over the per-dimension variance of the
    targets, averaged over dimensions). Dimensions that are constant in the targets are left out.

    Args:
        model: a :class:`WorldModel` (its mean transition is used), or any callable
            ``mean_fn(z [B, K], a int [B]) -> z' [B, K]``.
        z_traj: ``float [E, T + 1, K]`` encoded trajectories (``z_traj[:, t + 1]`` follows
            ``actions[:, t]``).
        actions: ``int [E, T]``.
        horizon: ``H >= 1``, at most ``T``.
        valid: optional ``bool [E, T - H + 1]`` selecting the start points (e.g. windows that do
            not cross an episode end).

    Returns:
        ``float64 [H]``.
    """
    from actlib.metrics import nmse

    z_traj = np.asarray(z_traj, np.float32)
    actions = np.asarray(actions)
    if z_traj.ndim != 3 or actions.ndim != 2 or z_traj.shape[:2] != (actions.shape[0], actions.shape[1] + 1):
        raise ValueError(f"z_traj must be [E, T + 1, K] and actions [E, T]; got {z_traj.shape} and "
                         f"{actions.shape}")
    e, t = actions.shape
    horizon = checks.positive_int("horizon", horizon)
    if horizon > t:
        raise ValueError(f"horizon ({horizon}) exceeds the trajectory length T = {t}")
    if isinstance(model, WorldModel):
        _check_actions(actions.reshape(-1), e * t, model.n_actions)
        mean_fn = lambda z, a: predict(model, z, a)[0]  # noqa: E731
    elif callable(model):
        mean_fn = model
    else:
        raise ValueError(f"model must be a WorldModel or a callable (z, a) -> z'; got {type(model).__name__}")
    n_starts = t - horizon + 1
    starts = np.arange(n_starts)
    z0 = z_traj[:, :n_starts].reshape(-1, z_traj.shape[-1])
    acts = np.stack([actions[:, s:s + horizon] for s in starts], axis=1).reshape(-1, horizon)
    target = np.stack([z_traj[:, s + 1:s + 1 + horizon] for s in starts], axis=1)
    target = target.reshape(-1, horizon, z_traj.shape[-1])
    if valid is not None:
        valid = np.asarray(valid, bool)
        if valid.shape != (e, n_starts):
            raise ValueError(f"valid must be bool [E, T - H + 1] = [{e}, {n_starts}]; got {valid.shape}")
        keep = valid.reshape(-1)
        z0, acts, target = z0[keep], acts[keep], target[keep]
    if len(z0) < 2:
        raise ValueError("nmse_over_horizon needs at least 2 valid start points")
    pred = np.asarray(_rollout(mean_fn, z0, acts))
    out = np.empty(horizon)
    for h in range(horizon):
        varying = target[:, h].astype(np.float64).std(0) > 0
        if not varying.any():
            raise ValueError(f"every latent dimension is constant {h + 1} steps ahead; NMSE is undefined")
        out[h] = nmse(pred[:, h][:, varying], target[:, h][:, varying])
    return out


# --------------------------------------------------------------------------------------------
# Planners (Figure 3.5a)
# --------------------------------------------------------------------------------------------


def rollout_returns(step_fn: StepFn, z0, actions, *, discount: float = 0.99):
    """Discounted return of each action sequence from ``z0`` in a model, with terminations.

    ``G = sum_t discount^t alive_t r_t`` with ``alive_0 = 1`` and ``alive_{t+1} = alive_t (1 - d_t)``:
    with ``done = r = p(success)`` (see :func:`model_step`) ``G`` is the discounted probability
    that the first success happens within the horizon.

    Args:
        step_fn: ``(z [K], a []) -> (z' [K], r [], done [])``.
        z0: ``float [K]``.
        actions: ``int [P, H]`` candidate sequences.

    Returns:
        ``float [P]``.
    """
    def one(seq):
        def body(carry, a):
            z, alive, disc = carry
            z_next, r, d = step_fn(z, a)
            return (z_next, alive * (1 - d), disc * discount), disc * alive * r

        _, rewards = jax.lax.scan(body, (z0, jnp.ones(()), jnp.ones(())), seq)
        return rewards.sum()

    return jax.vmap(one)(actions)


def _check_planner(n_actions, horizon, population):
    return (checks.positive_int("n_actions", n_actions), checks.positive_int("horizon", horizon),
            checks.positive_int("population", population))


def random_shooting(step_fn: StepFn, z0, key, *, n_actions: int, horizon: int, population: int,
                    discount: float = 0.99):
    """Random shooting (Rao 2009; Nagabandi et al. 2018): the best of ``population`` uniform
    random action sequences of length ``horizon``, scored by :func:`rollout_returns`.

    Returns:
        ``(first_action int [], best_return float [], best_sequence int [H])``. Ties (e.g. no
        sequence reaches any reward) resolve to the first best sequence, itself uniformly random.
    """
    n_actions, horizon, population = _check_planner(n_actions, horizon, population)
    seqs = jax.random.randint(key, (population, horizon), 0, n_actions)
    returns = rollout_returns(step_fn, z0, seqs, discount=discount)
    best = jnp.argmax(returns)
    return seqs[best, 0], returns[best], seqs[best]


def cem(step_fn: StepFn, z0, key, *, n_actions: int, horizon: int, population: int,
        n_elites: int | None = None, iterations: int = 4, smoothing: float = 0.1,
        discount: float = 0.99):
    """Cross-entropy method over categorical action sequences (Rubinstein 1999; Busoniu et al.).

    Keeps independent per-step categorical distributions ``q_t(a)`` (``[H, |A|]``, uniform at
    first); each iteration samples ``population`` sequences, keeps the ``n_elites`` best by
    :func:`rollout_returns`, and sets ``q <- smoothing * q + (1 - smoothing) * freq(elites)``.

    Args:
        n_elites: default ``max(1, population // 10)``.
        iterations: CEM iterations (>= 1).
        smoothing: weight of the previous distribution in ``[0, 1)``.

    Returns:
        ``(first_action, best_return, best_sequence)``: the best sequence sampled over all
        iterations (not the mode of ``q``, which may never have been evaluated).
    """
    n_actions, horizon, population = _check_planner(n_actions, horizon, population)
    n_elites = max(1, population // 10) if n_elites is None else checks.positive_int("n_elites", n_elites)
    if n_elites > population:
        raise ValueError(f"n_elites ({n_elites}) exceeds population ({population})")
    iterations = checks.positive_int("iterations", iterations)
    checks.real("smoothing", smoothing, low=0.0, high=1.0, high_open=True)

    def body(carry, key):
        logp, best_ret, best_seq = carry
        seqs = jax.random.categorical(key, logp, shape=(population, horizon))
        returns = rollout_returns(step_fn, z0, seqs, discount=discount)
        top_ret, top = jax.lax.top_k(returns, n_elites)
        freq = jax.nn.one_hot(seqs[top], n_actions).mean(0)               # [H, |A|]
        probs = smoothing * jnp.exp(logp) + (1 - smoothing) * freq
        better = top_ret[0] > best_ret
        best_seq = jnp.where(better, seqs[top[0]], best_seq)
        best_ret = jnp.where(better, top_ret[0], best_ret)
        return (jnp.log(probs + 1e-12), best_ret, best_seq), None

    logp0 = jnp.full((horizon, n_actions), -math.log(n_actions))
    init = (logp0, jnp.array(-jnp.inf), jnp.zeros((horizon,), jnp.int32))
    (_, best_ret, best_seq), _ = jax.lax.scan(body, init, jax.random.split(key, iterations))
    return best_seq[0], best_ret, best_seq
