"""Encoders f_phi: X -> Z. Observations are ``[N, *obs_shape]``; latents ``z: [N, K]``.

Pixels are channels-last ``[N, H, W, C]`` (uint8 in [0, 255] or float in [0, 1]); features are
``[N, d_x]``. A bounded latent (``tanh`` output, the default) keeps the scale of ``z`` fixed so the
noise added to it during training (Algorithm 1, line 3) has a meaning.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax.numpy as jnp

from actlib import checks


def _as_float_pixels(x):
    return x.astype(jnp.float32) / 255.0 if x.dtype == jnp.uint8 else x.astype(jnp.float32)


class MLPEncoder(nn.Module):
    """``[N, ...] -> [N, latent_dim]``: flattens its input (uint8 pixels are scaled to [0, 1]),
    subtracts ``input_mean`` (a fixed ``[prod(obs_shape)]`` array, typically the training mean,
    not a parameter), then ReLU hidden layers and a linear (or tanh-bounded) output.

    Centring matters for images: most pixels are the same in every frame (walls, background),
    and without it their constant part swamps the first layer (measured on Taxi: no learning at
    all in 1,500 steps uncentred; clear progress once centred)."""

    latent_dim: int
    hidden: Sequence[int] = (256, 256)
    bounded: bool = True
    input_mean: Any = None

    @nn.compact
    def __call__(self, x):
        h = _as_float_pixels(x.reshape(x.shape[0], -1))  # uint8 pixels -> [0, 1]; floats unchanged
        if self.input_mean is not None:
            h = h - jnp.asarray(self.input_mean, jnp.float32).reshape(-1)
        for width in self.hidden:
            h = nn.relu(nn.Dense(width)(h))
        z = nn.Dense(self.latent_dim)(h)
        return jnp.tanh(z) if self.bounded else z


class CNNEncoder(nn.Module):
    """``[N, H, W, C] -> [N, latent_dim]``: strided 3x3 convolutions, then an MLP (``input_mean``
    as in :class:`MLPEncoder`, flattened or ``[H, W, C]``).

    The default stack (16, 32, 32 channels, each of stride 2: a 48 x 48 frame becomes 6 x 6 x 32)
    is CAMP's. A wider one (32, 32, 64 with strides 2, 2, 1) took 3.1x as long per gradient on
    256 DoorKey frames on one CPU core (0.80 s against 0.26 s; the MLP encoder: 0.075 s)."""

    latent_dim: int
    channels: Sequence[int] = (16, 32, 32)
    strides: Sequence[int] = (2, 2, 2)
    hidden: Sequence[int] = (256,)
    bounded: bool = True
    input_mean: Any = None

    @nn.compact
    def __call__(self, x):
        if x.ndim != 4:
            raise ValueError(f"CNNEncoder expects [N, H, W, C] images; got shape {x.shape}")
        h = _as_float_pixels(x)
        if self.input_mean is not None:
            h = h - jnp.asarray(self.input_mean, jnp.float32).reshape(x.shape[1:])
        for width, stride in zip(self.channels, self.strides, strict=True):
            h = nn.relu(nn.Conv(width, (3, 3), strides=(stride, stride))(h))
        h = h.reshape(h.shape[0], -1)
        for width in self.hidden:
            h = nn.relu(nn.Dense(width)(h))
        z = nn.Dense(self.latent_dim)(h)
        return jnp.tanh(z) if self.bounded else z


ENCODER_KINDS = ("mlp", "cnn")


def make_encoder(obs_shape: Sequence[int], latent_dim: int, *, kind: str = "mlp", **kwargs) -> nn.Module:
    """An encoder for observations of shape ``obs_shape`` (``[d_x]`` or ``[H, W, C]``).

    ``kind="mlp"`` flattens any observation (the default: on a CPU, dense layers on the small
    images of the book train several times faster than convolutions) and accepts
    ``input_mean``; ``kind="cnn"`` needs images.
    """
    checks.positive_int("latent_dim", latent_dim)
    if kind not in ENCODER_KINDS:
        raise ValueError(f"unknown encoder kind {kind!r}; expected one of {ENCODER_KINDS}")
    if len(obs_shape) not in (1, 3):
        raise ValueError(f"observations must be [d_x] features or [H, W, C] images; got shape {tuple(obs_shape)}")
    if kind == "cnn":
        if len(obs_shape) != 3:
            raise ValueError(f"a CNN encoder needs [H, W, C] images; got shape {tuple(obs_shape)}")
        return CNNEncoder(latent_dim, **kwargs)
    return MLPEncoder(latent_dim, **kwargs)
