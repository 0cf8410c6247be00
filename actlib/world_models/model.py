"""A fitted world model: transition and reward models trained on frozen latents, prediction and the
model's step function.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from actlib.world_models._validation import (
    _check_actions,
    _check_latents,
    _check_mask,
    _check_transitions,
)
from actlib.world_models.transition import (
    WorldModelConfig,
    _apply_jit,
    _check_variant,
    _dense,
    init_transition,
    transition_loss,
)

__all__ = [
    "WorldModel", "fit_transition", "fit_reward", "fit_world_model", "predict", "reward_prob",
    "model_step",
]

StepFn = Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array, jax.Array]]
"""``step_fn(z [K], a []) -> (z' [K], reward [], done [])`` for one state (planners vmap it)."""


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
