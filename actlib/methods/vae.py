"""VAE — variational autoencoder (Kingma & Welling 2014), with the β-VAE weight (Higgins et al. 2017).

The baseline of thesis §4.6.3 (item 5): a Gaussian posterior with diagonal covariance and a
factorised ``N(0, I)`` prior, the usual inductive bias for "factored" latents in model-based RL.
It never looks at actions or at the temporal order: every observation of the batch, ``obs`` and
``next_obs`` alike, is one i.i.d. sample.

Model: ``q_phi(z | x) = N(μ_phi(x), diag σ²_phi(x))`` (:class:`GaussianEncoder`: the shared
:func:`actlib.nn.make_encoder` trunk with a linear output of ``2K`` units, read as the mean and the
log-variance heads), a decoder ``p_theta(x | z)`` (:func:`actlib.nn.decoders.make_decoder`) and the
prior ``p(z) = N(0, I)``. For the 2N observations ``x^n`` of a batch the loss is the negative β-ELBO
averaged over samples,

    L = 1/2N Σ_n [ -log p_theta(x^n | z^n) + β KL(q_phi(z | x^n) || N(0, I)) ],
    z^n = μ_phi(x^n) + σ_phi(x^n) ⊙ ε^n,   ε^n ~ N(0, I)        (reparameterisation)

with the closed-form KL between diagonal Gaussians (:func:`diag_gaussian_kl`),
``KL(N(μ, σ²) || N(0, 1)) = ½ Σ_k (μ_k² + σ_k² − log σ_k² − 1)``, and one sample ``ε`` per
observation. ``β = 1`` is the VAE of Kingma & Welling; ``β > 1`` the β-VAE.

Likelihoods (``VAEConfig.likelihood``; "auto" picks by the observation's rank):

* ``"bernoulli"`` (default for images ``[H, W, C]``): the decoder returns logits and
  ``-log p(x | z) = Σ_pixels BCE(logits, x)`` with targets ``x`` in [0, 1] (uint8 pixels are divided
  by 255). Grey-level targets make this the usual cross-entropy surrogate rather than a
  normalised density (the continuous-Bernoulli correction is not applied), as in most VAE code;
* ``"gaussian"`` (default for features ``[d_x]``): ``N(x; decoder(z), diag σ²_x)`` with one learned
  ``log σ_x`` per observation entry (initialised to 0; floored at ``log 1e-3``), so the
  reconstruction/KL balance does not depend on the scale of the features.

How this follows the papers: the objective is Kingma & Welling's Eq. 10 (one sample per
datapoint, analytic KL) with Higgins et al.'s β. The encoder and decoder architectures are this
library's (the encoder is the one every method of the book uses, with its ``tanh`` bound removed
so the posterior mean is unconstrained). ``encode`` returns the posterior mean ``μ_phi(x)``, the
deterministic representation the metrics are computed on.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from actlib import checks
from actlib.methods._batch import batch_field
from actlib.methods._config import check_config_numbers
from actlib.nn import make_encoder
from actlib.nn.decoders import DECODER_KINDS, make_decoder
from actlib.nn.encoders import ENCODER_KINDS

__all__ = [
    "VAEConfig",
    "VAE",
    "VAEModel",
    "vae",
    "GaussianEncoder",
    "diag_gaussian_kl",
    "reconstruction_nll",
    "LIKELIHOODS",
]

#: Observation likelihoods accepted by :class:`VAEConfig` (and :class:`actlib.methods.dms.DMSConfig`).
LIKELIHOODS = ("auto", "bernoulli", "gaussian")
_MIN_LOG_STD = math.log(1e-3)


def _as_targets(x):
    """Observations as float32 reconstruction targets (uint8 pixels to [0, 1])."""
    return x.astype(jnp.float32) / 255.0 if x.dtype == jnp.uint8 else x.astype(jnp.float32)


def resolve_likelihood(likelihood: str, obs_shape: Sequence[int]) -> str:
    """"auto" -> "bernoulli" for images (rank 3), "gaussian" for feature vectors."""
    if likelihood != "auto":
        return likelihood
    return "bernoulli" if len(obs_shape) == 3 else "gaussian"


def diag_gaussian_kl(mean_q, logvar_q, mean_p=0.0, logvar_p=0.0):
    """``KL(N(mean_q, diag e^logvar_q) || N(mean_p, diag e^logvar_p))``, summed over the last axis.

    ``½ Σ_k [logvar_p − logvar_q + (e^logvar_q + (mean_q − mean_p)²) / e^logvar_p − 1]``; the
    defaults of ``mean_p``/``logvar_p`` give the KL to ``N(0, I)``. All arguments broadcast.

    Returns:
        ``[...]``: one KL per leading index (e.g. ``[N]`` for ``[N, K]`` inputs).
    """
    mean_p = jnp.asarray(mean_p)
    logvar_p = jnp.asarray(logvar_p)
    terms = (logvar_p - logvar_q + (jnp.exp(logvar_q) + (mean_q - mean_p) ** 2) * jnp.exp(-logvar_p) - 1.0)
    return 0.5 * jnp.sum(terms, axis=-1)


def reconstruction_nll(decoded, x, likelihood: str, log_std=None):
    """``-log p(x | z)`` per sample: ``[N, *obs_shape]`` decoder output and targets -> ``[N]``.

    Args:
        decoded: Bernoulli logits (``"bernoulli"``) or Gaussian means (``"gaussian"``).
        x: the observations (uint8 pixels or floats; uint8 is scaled to [0, 1]).
        likelihood: ``"bernoulli"`` or ``"gaussian"``.
        log_std: ``log σ_x`` broadcastable to ``obs_shape`` (Gaussian only).
    """
    target = _as_targets(x)
    if likelihood == "bernoulli":
        per_entry = optax.sigmoid_binary_cross_entropy(decoded, target)
    elif likelihood == "gaussian":
        log_std = jnp.maximum(jnp.asarray(log_std), _MIN_LOG_STD)
        per_entry = 0.5 * ((target - decoded) * jnp.exp(-log_std)) ** 2 + log_std + 0.5 * math.log(2 * math.pi)
    else:
        raise ValueError(f"likelihood must be 'bernoulli' or 'gaussian'; got {likelihood!r}")
    return per_entry.reshape(per_entry.shape[0], -1).sum(-1)


def _check_common(config) -> None:
    """Validation shared by the VAE-based configs (VAE, DMS)."""
    checks.positive_int("n_factors", config.n_factors)
    checks.non_negative("beta", config.beta)
    checks.one_of("likelihood", config.likelihood, LIKELIHOODS)
    checks.one_of("encoder", config.encoder, ENCODER_KINDS)
    checks.one_of("decoder", config.decoder, DECODER_KINDS)


@dataclasses.dataclass(frozen=True)
class VAEConfig:
    """Settings of the VAE / β-VAE baseline.

    Attributes:
        n_factors: K, latent dimensions.
        n_actions: |A| (unused by the loss; kept so every method shares the same constructor
            arguments).
        beta: weight of the KL term (1: VAE, Kingma & Welling 2014; > 1: β-VAE, Higgins et al. 2017).
        likelihood: ``"auto"`` (Bernoulli for images, Gaussian for features), ``"bernoulli"`` or
            ``"gaussian"``.
        encoder: ``"mlp"`` (flattened observations, the default, as ACF) or ``"cnn"`` (images only).
        encoder_hidden: MLP hidden widths of the encoder (the CNN's dense part for images).
        decoder: ``"auto"`` (transposed convolutions for images, an MLP for features), ``"mlp"``
            or ``"cnn"`` (see :func:`actlib.nn.decoders.make_decoder`).
        decoder_hidden: dense widths of the decoder (before the transposed convolutions for images).
    """

    n_factors: int
    n_actions: int = 1
    beta: float = 1.0
    likelihood: str = "auto"
    encoder: str = "mlp"
    decoder: str = "auto"
    encoder_hidden: Sequence[int] = (256, 256)
    decoder_hidden: Sequence[int] = (256, 256)

    def __post_init__(self):
        check_config_numbers(self, sizes=('encoder_hidden', 'decoder_hidden'))
        _check_common(self)
        checks.positive_int("n_actions", self.n_actions)


class GaussianEncoder(nn.Module):
    """``q(z | x) = N(mean, diag exp(logvar))``: the shared encoder trunk with a ``2K`` linear output.

    ``make_encoder(obs_shape, 2K, kind=kind, bounded=False)`` ends in one dense layer of ``2K`` units on top of
    the trunk: its first K outputs are the mean head, the last K the log-variance head.

    Returns:
        ``(mean, logvar)``, each ``[N, K]``.
    """

    latent_dim: int
    obs_shape: tuple[int, ...]
    hidden: Sequence[int] = (256, 256)
    input_mean: Any = None
    kind: str = "mlp"

    @nn.compact
    def __call__(self, x):
        out = make_encoder(self.obs_shape, 2 * self.latent_dim, kind=self.kind, hidden=tuple(self.hidden),
                           bounded=False, input_mean=self.input_mean)(x)
        return out[:, :self.latent_dim], out[:, self.latent_dim:]


class VAEModel(nn.Module):
    """Gaussian encoder + decoder (+ the learned ``log σ_x`` of a Gaussian likelihood)."""

    config: VAEConfig
    obs_shape: tuple[int, ...]
    input_mean: Any = None

    def setup(self):
        c = self.config
        self.likelihood = resolve_likelihood(c.likelihood, self.obs_shape)
        self.encoder = GaussianEncoder(c.n_factors, self.obs_shape, hidden=tuple(c.encoder_hidden),
                                      input_mean=self.input_mean, kind=c.encoder)
        self.decoder = make_decoder(self.obs_shape, kind=c.decoder, hidden=tuple(c.decoder_hidden))
        if self.likelihood == "gaussian":
            self.obs_log_std = self.param("obs_log_std", nn.initializers.zeros, self.obs_shape)

    def posterior(self, x):
        return self.encoder(x)

    def decode(self, z):
        return self.decoder(z)

    def nll(self, z, x):
        """``-log p(x | z)`` per sample, ``[N]``."""
        log_std = self.obs_log_std if self.likelihood == "gaussian" else None
        return reconstruction_nll(self.decoder(z), x, self.likelihood, log_std)

    def __call__(self, x):
        mean, _ = self.encoder(x)
        return self.nll(mean, x)


class VAE(NamedTuple):
    """VAE as pure functions.

    Attributes:
        config: the :class:`VAEConfig`.
        model: the flax module.
        init: ``init(key) -> params``.
        encode: ``encode(params, obs) -> z: [N, K]``, the posterior mean.
        loss: ``loss(params, batch, key) -> (loss, {"recon", "kl"})``; ``batch`` has ``obs`` and
            ``next_obs`` (``action`` is ignored), as a :class:`Transitions` or a dict.
    """

    config: VAEConfig
    model: VAEModel
    init: Any
    encode: Any
    loss: Any


def vae(config: VAEConfig, obs_shape: Sequence[int], *, input_mean=None) -> VAE:
    """Build the VAE for observations of shape ``obs_shape`` (``[d_x]`` features or ``[H, W, C]``)."""
    model = VAEModel(config, tuple(int(d) for d in obs_shape), input_mean)

    def init(key):
        return model.init(key, jnp.zeros((2, *model.obs_shape), jnp.float32))

    def encode(params, obs):
        return model.apply(params, obs, method=VAEModel.posterior)[0]

    def loss(params, batch, key):
        x = jnp.concatenate([batch_field(batch, "obs"), batch_field(batch, "next_obs")], axis=0)
        mean, logvar = model.apply(params, x, method=VAEModel.posterior)
        z = mean + jnp.exp(0.5 * logvar) * jax.random.normal(key, mean.shape)
        recon = model.apply(params, z, x, method=VAEModel.nll).mean()
        kl = diag_gaussian_kl(mean, logvar).mean()
        return recon + config.beta * kl, {"recon": recon, "kl": kl}

    return VAE(config, model, init, encode, loss)
