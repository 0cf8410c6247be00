"""A supervised encoder: the probe of the diagnosis ladder's rung (h), not a method of the thesis.

ACF's encoder (:func:`actlib.nn.make_encoder`: the same kind, widths and ``K``-dimensional tanh
latent) trained to regress the true factors ``s [N, K]``, each mapped onto the latent's range
``[-1, 1]`` by the training range of that factor, with the mean squared error

    L(θ) = mean_{n, k} (z_θ(x_n)^k - (2 (s_n^k - lo^k) / (hi^k - lo^k) - 1))².

Trained at a run's budget and scored as every run is (the R² matrix after alignment, §3.3), its
mean diagonal R² says how much of each factor *that* encoder can be taught to read off the
observations with that data and budget: a ceiling for any objective training the same encoder,
which separates "the images do not show it to this encoder" from "the objective does not ask
for it".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from actlib import checks
from actlib.nn import ENCODER_KINDS, make_encoder

__all__ = ["SupervisedConfig", "Supervised", "supervised"]


@dataclasses.dataclass(frozen=True)
class SupervisedConfig:
    """The encoder of the probe (ACF's defaults).

    Attributes:
        n_factors: ``K``, the latent size (the number of true factors).
        encoder: ``"mlp"`` (flattened pixels) or ``"cnn"``.
        encoder_hidden: hidden widths of the MLP (the CNN's dense part).
    """

    n_factors: int
    encoder: str = "mlp"
    encoder_hidden: Sequence[int] = (256, 256)

    def __post_init__(self):
        checks.positive_int("n_factors", self.n_factors)
        checks.one_of("encoder", self.encoder, ENCODER_KINDS)
        for width in self.encoder_hidden:
            checks.positive_int("encoder_hidden", width)


class Supervised(NamedTuple):
    """``init(key) -> params``, ``encode(params, obs) -> z [N, K]``, ``loss(params, batch, key)``;
    ``batch`` holds ``obs`` and the true ``state [B, K]``."""

    config: SupervisedConfig
    init: Any
    encode: Any
    loss: Any


def supervised(config: SupervisedConfig, obs_shape: Sequence[int], *, state_low, state_high,
               input_mean=None) -> Supervised:
    """Build the probe for observations of shape ``obs_shape``.

    Args:
        config: the encoder.
        obs_shape: ``[d_x]`` features or ``[H, W, C]`` pixels.
        state_low, state_high: ``[K]`` the training range of each factor (a constant factor's
            target is -1).
        input_mean: optional mean subtracted from the flattened observations (as ACF's).
    """
    low = np.asarray(state_low, np.float32)
    high = np.asarray(state_high, np.float32)
    if low.shape != (config.n_factors,) or high.shape != low.shape:
        raise ValueError(f"state_low and state_high must both have shape ({config.n_factors},); "
                         f"got {low.shape} and {high.shape}")
    span = jnp.asarray(np.where(high > low, high - low, 1.0))
    low = jnp.asarray(low)
    obs_shape = tuple(int(d) for d in obs_shape)
    encoder = make_encoder(obs_shape, config.n_factors, kind=config.encoder,
                           hidden=tuple(config.encoder_hidden), input_mean=input_mean)

    def init(key):
        return encoder.init(key, jnp.zeros((2, *obs_shape), jnp.float32))

    def encode(params, obs):
        return encoder.apply(params, obs)

    def loss(params, batch, key):
        del key  # deterministic
        target = 2.0 * (batch["state"] - low) / span - 1.0
        mse = jnp.mean((encode(params, batch["obs"]) - target) ** 2)
        return mse, {"mse": mse}

    return Supervised(config, init, encode, loss)
