"""Decoders p_theta(x | z) for the VAE-based methods (VAE, DMS): ``z: [N, d_z] -> [N, *obs_shape]``.

Each decoder returns one unconstrained value per observation entry: the Bernoulli logits for
pixels or the Gaussian mean for features; the likelihood is chosen by the method (see
:mod:`actlib.methods.vae`). They mirror the encoders of :mod:`actlib.nn.encoders`:

* :class:`MLPDecoder` for feature vectors ``[d_x]``: ReLU hidden layers, linear output;
* :class:`CNNDecoder` for images ``[H, W, C]``: an MLP to a small ``[h0, w0, c0]`` feature map,
  then two stride-2 3x3 transposed convolutions that undo the encoder's strides
  (``h0 = ceil(H / 4)``), the last one with ``C`` linear output channels, and a crop to ``H x W``
  (the encoder's 'SAME' padding rounds odd sizes up, e.g. 18 -> 9 -> 5; the decoder gives 20).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import flax.linen as nn
import jax.numpy as jnp

__all__ = ["MLPDecoder", "CNNDecoder", "make_decoder", "DECODER_KINDS"]


class MLPDecoder(nn.Module):
    """``[N, d_z] -> [N, *obs_shape]``: ReLU hidden layers, linear output reshaped to ``obs_shape``."""

    obs_shape: Sequence[int]
    hidden: Sequence[int] = (256, 256)

    @nn.compact
    def __call__(self, z):
        h = z.astype(jnp.float32)
        for width in self.hidden:
            h = nn.relu(nn.Dense(width)(h))
        out = nn.Dense(math.prod(self.obs_shape))(h)
        return out.reshape(z.shape[0], *self.obs_shape)


class CNNDecoder(nn.Module):
    """``[N, d_z] -> [N, H, W, C]``: MLP, reshape, strided 3x3 transposed convolutions, crop.

    The last transposed convolution outputs the ``C`` channels directly (as in DCGAN's generator),
    so no convolution runs at full resolution with many channels: on the book's 2-core CPU, the
    weight gradients of full-resolution convolutions dominated a VAE step (a variant with a
    16- then 8-channel map at 10x10 / 20x20 and a final 3x3 convolution measured ~115 ms per
    batch-128 VAE step on Grid2D, this form ~47 ms, an MLP decoder ~14 ms).

    Attributes:
        obs_shape: ``(H, W, C)`` of the images to reconstruct.
        channels: channels of the feature map entering each strided transposed convolution; the
            first map is ``[ceil(H / S), ceil(W / S), channels[0]]`` with ``S = prod(strides)``.
        strides: strides of the transposed convolutions (the encoder's 2, 2 by default).
        hidden: widths of the dense layers before the first feature map.
    """

    obs_shape: Sequence[int]
    channels: Sequence[int] = (32, 16)
    strides: Sequence[int] = (2, 2)
    hidden: Sequence[int] = (256,)

    @nn.compact
    def __call__(self, z):
        if len(self.obs_shape) != 3:
            raise ValueError(f"CNNDecoder reconstructs [H, W, C] images; got obs_shape {tuple(self.obs_shape)}")
        if len(self.channels) != len(self.strides) or not self.strides:
            raise ValueError(f"channels and strides must be non-empty and of equal length; got {self.channels}, {self.strides}")
        height, width, out_channels = self.obs_shape
        scale = math.prod(self.strides)
        h0, w0 = -(-height // scale), -(-width // scale)
        h = z.astype(jnp.float32)
        for units in self.hidden:
            h = nn.relu(nn.Dense(units)(h))
        h = nn.relu(nn.Dense(h0 * w0 * self.channels[0])(h)).reshape(z.shape[0], h0, w0, self.channels[0])
        outputs = (*self.channels[1:], out_channels)
        for depth, (units, stride) in enumerate(zip(outputs, self.strides, strict=True)):
            h = nn.ConvTranspose(units, (3, 3), strides=(stride, stride), padding="SAME")(h)
            if depth < len(outputs) - 1:
                h = nn.relu(h)
        return h[:, :height, :width]


#: Decoder kinds accepted by :func:`make_decoder`.
DECODER_KINDS = ("auto", "mlp", "cnn")


def decoder_kind(obs_shape: Sequence[int], kind: str = "auto") -> str:
    """The decoder :func:`make_decoder` builds for ``obs_shape`` and ``kind``: ``"cnn"`` or ``"mlp"``."""
    shape = tuple(int(d) for d in obs_shape)
    if kind not in DECODER_KINDS:
        raise ValueError(f"unknown decoder kind {kind!r}; expected one of {DECODER_KINDS}")
    if len(shape) not in (1, 3):
        raise ValueError(f"observations must be [d_x] features or [H, W, C] images; got shape {shape}")
    if kind == "cnn" and len(shape) != 3:
        raise ValueError(f"a CNN decoder needs [H, W, C] images; got shape {shape}")
    return "cnn" if kind == "cnn" or (kind == "auto" and len(shape) == 3) else "mlp"


def make_decoder(obs_shape: Sequence[int], *, kind: str = "auto", **kwargs) -> nn.Module:
    """A decoder for observations of shape ``obs_shape`` (``[d_x]`` or ``[H, W, C]``).

    ``kind="auto"`` (default): the transposed-conv :class:`CNNDecoder` for images (rank 3), the
    :class:`MLPDecoder` for feature vectors. ``"mlp"`` decodes any shape with dense layers (about
    3x cheaper per VAE step than the CNN on Grid2D's 18x18 images on the book's CPU); ``"cnn"``
    needs images.
    """
    shape = tuple(int(d) for d in obs_shape)
    if decoder_kind(shape, kind) == "cnn":
        return CNNDecoder(shape, **kwargs)
    return MLPDecoder(shape, **kwargs)
