"""DMS — Disentanglement via Mechanism Sparsity (Lachapelle et al. 2022, CLeaR).

A VAE whose prior is a learned latent transition model with sparse, learned causal graphs: the
temporal graph ``G^z`` (which latents of ``z_t`` each ``z_{t+1}^k`` depends on) and the action graph
``G^a`` (which actions affect each ``z_{t+1}^k``). Sparsity of these graphs is the principle that
drives disentanglement (thesis §3.3 "Baselines", §4.6.3 item 2).

Model, for one transition ``(x_t, a_t, x_{t+1})`` with K latents and |A| discrete actions:

* encoder ``q(z | x) = N(μ(x), diag σ²(x))`` (:class:`actlib.methods.vae.GaussianEncoder`, shared by
  both time steps) and decoder ``p(x | z)`` (:func:`actlib.nn.decoders.make_decoder`);
* prior of the first step ``p(z_t) = N(0, I)``;
* transition prior ``p(z_{t+1} | z_t, a_t) = Π_k N(z_{t+1}^k; μ_k(G^z_k ⊙ z_t, G^a_k ⊙ onehot(a_t)), σ_k²)``
  with one network ``μ_k`` per latent (K independent MLPs, :class:`actlib.nn.StackedMLP`) and one
  learned variance ``σ_k²`` per latent (not input-dependent, the authors' ``var_p_mode="independent"``);
  row ``k`` of ``G^z [K, K]`` and ``G^a [K, |A|]`` lists the parents of ``z_{t+1}^k``
  (``G^z[k, j] = 1``: ``z_t^j -> z_{t+1}^k``; ``G^a[k, a] = 1``: action ``a`` acts on ``z^k``);
* each mask entry is ``Bernoulli(sigmoid(γ))`` with learned logits ``γ``, sampled per transition with
  the Gumbel-sigmoid (binary Concrete) estimator (:func:`gumbel_sigmoid`):
  ``G = sigmoid((γ + log U − log(1 − U)) / τ)``, ``U ~ Uniform(0, 1)``.

Loss (the negative ELBO of the two-step sequence, plus the sparsity penalty), averaged over the
batch, with ``z_t ~ q(z_t | x_t)`` reparameterised and ``G`` sampled:

    L = −log p(x_t | z_t) − log p(x_{t+1} | z_{t+1})
        + β KL(q(z_t | x_t) || N(0, I))
        + β KL(q(z_{t+1} | x_{t+1}) || p(z_{t+1} | z_t, a_t))
        + λ_z Σ_{k,j} sigmoid(γ^z_{kj}) + λ_a Σ_{k,a} sigmoid(γ^a_{ka})

Both KLs are closed-form between diagonal Gaussians (:func:`actlib.methods.vae.diag_gaussian_kl`);
the second uses one sample of ``z_t`` and one mask sample per transition. The penalty is the
expected number of edges, the regularised ("penalty") form of DMS; the constrained form of the
later JMLR version (an augmented Lagrangian on the edge count) is not implemented.

How this follows the paper and the authors' code (github.com/slachapelle/disentanglement_via_mechanism_sparsity):

* masks: relaxed Gumbel-sigmoid with temperature τ = 1 by default (``straight_through=False``),
  which is the authors' default (``drawhard`` off); ``straight_through=True`` gives hard 0/1 masks
  forward and the relaxed gradient backward. Mask logits start at ``init_graph_logit = 2``
  (probability 0.88, every edge present). The authors start at 5 (probability 0.993) for runs of
  several 10^5 steps; under AdamW a logit moves by about the learning rate per step at most, and in
  a few thousand steps at lr 1e-3 graphs started at 5 stayed dense on Grid2D (every edge > 0.99
  after 3,000 steps with λ = 0.1), while from 2 the temporal graph became diagonal and the no-op's
  column of ``G^a`` was pruned first. Masked inputs are
  replaced by 0 (the authors replace them by learned "dummy" constants, frozen at 0 by default);
* actions: one mask entry per (latent, action value) on the one-hot action, as in the thesis's
  description of ``G^a ∈ {0,1}^{K × |A|}``; the authors' code masks the whole discrete action per
  latent (one entry per latent);
* the transition mean is ``μ_k(·)`` itself (the authors' default; their ``output_delta`` option
  ``z_t^k + Δ_k(·)`` is not used); ``σ_k²`` starts at ``prior_init_std²``;
* the likelihood is Bernoulli for pixels and Gaussian with learned per-entry variance for
  features, as in :mod:`actlib.methods.vae`; the encoder is the library's shared encoder (unbounded).

``encode`` returns the posterior mean. :func:`dms_graphs` returns the edge probabilities.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from actlib import checks
from actlib.methods._batch import batch_field
from actlib.methods._config import check_config_numbers
from actlib.methods.vae import (
    GaussianEncoder,
    _check_common,
    diag_gaussian_kl,
    reconstruction_nll,
    resolve_likelihood,
)
from actlib.nn import StackedMLP
from actlib.nn.decoders import make_decoder

__all__ = ["DMSConfig", "DMS", "DMSModel", "dms", "dms_graphs", "gumbel_sigmoid"]


def gumbel_sigmoid(key, logits, shape, *, temperature: float = 1.0, straight_through: bool = False):
    """Samples of ``Bernoulli(sigmoid(logits))`` masks via the Gumbel-sigmoid (binary Concrete).

    ``soft = sigmoid((logits + L) / temperature)`` with logistic noise ``L = log U − log(1 − U)``.
    The hard sample ``1[soft > 0.5] = 1[logits + L > 0]`` is exactly ``Bernoulli(sigmoid(logits))``.

    Args:
        key: PRNG key.
        logits: ``[...]`` mask logits γ.
        shape: output shape, ``(*batch, *logits.shape)`` (one independent sample per batch entry).
        temperature: τ > 0 of the relaxation.
        straight_through: return the hard 0/1 sample forward with the gradient of ``soft``;
            otherwise return ``soft`` itself (values in (0, 1)).
    """
    u = jax.random.uniform(key, shape, minval=1e-6, maxval=1.0 - 1e-6)
    soft = jax.nn.sigmoid((logits + jnp.log(u) - jnp.log1p(-u)) / temperature)
    if not straight_through:
        return soft
    hard = (soft > 0.5).astype(soft.dtype)
    return soft + jax.lax.stop_gradient(hard - soft)


@dataclasses.dataclass(frozen=True)
class DMSConfig:
    """Settings of DMS.

    Attributes:
        n_factors: K, latent dimensions.
        n_actions: |A|, discrete actions (one-hot encoded in the transition prior).
        beta: weight of both KL terms (1: the ELBO).
        lambda_z: penalty per expected edge of the temporal graph ``G^z``.
        lambda_a: penalty per expected edge of the action graph ``G^a``.
        gumbel_temperature: τ of the Gumbel-sigmoid.
        straight_through: hard masks forward (True) or the relaxed masks (False, the authors' default).
        init_graph_logit: initial logit of every edge (2: probability 0.88; the authors use 5).
        prior_init_std: initial std ``σ_k`` of the transition prior (learned afterwards).
        likelihood: ``"auto"`` (Bernoulli for images, Gaussian for features), ``"bernoulli"``, ``"gaussian"``.
        encoder: ``"mlp"`` (flattened observations, the default, as ACF) or ``"cnn"`` (images only).
        encoder_hidden: MLP hidden widths of the encoder (the CNN's dense part for images).
        decoder: ``"auto"`` (transposed convolutions for images, an MLP for features), ``"mlp"``
            or ``"cnn"`` (see :func:`actlib.nn.decoders.make_decoder`).
        decoder_hidden: dense widths of the decoder.
        transition_hidden: hidden widths of each latent's transition network ``μ_k``.
    """

    n_factors: int
    n_actions: int
    beta: float = 1.0
    lambda_z: float = 0.1
    lambda_a: float = 0.1
    gumbel_temperature: float = 1.0
    straight_through: bool = False
    init_graph_logit: float = 2.0
    prior_init_std: float = 0.1
    likelihood: str = "auto"
    encoder: str = "mlp"
    decoder: str = "auto"
    encoder_hidden: Sequence[int] = (256, 256)
    decoder_hidden: Sequence[int] = (256, 256)
    transition_hidden: Sequence[int] = (64, 64)

    def __post_init__(self):
        check_config_numbers(self, sizes=('encoder_hidden', 'decoder_hidden', 'transition_hidden'))
        _check_common(self)
        checks.positive_int("n_actions", self.n_actions)
        for name in ("lambda_z", "lambda_a"):
            checks.non_negative(name, getattr(self, name))
        checks.positive("gumbel_temperature", self.gumbel_temperature)
        checks.positive("prior_init_std", self.prior_init_std)
        checks.real("init_graph_logit", self.init_graph_logit)


class DMSModel(nn.Module):
    """Gaussian encoder, decoder, K masked transition networks, graph logits and prior variances."""

    config: DMSConfig
    obs_shape: tuple[int, ...]
    input_mean: Any = None

    def setup(self):
        c = self.config
        k, n_actions = c.n_factors, c.n_actions
        self.likelihood = resolve_likelihood(c.likelihood, self.obs_shape)
        self.encoder = GaussianEncoder(k, self.obs_shape, hidden=tuple(c.encoder_hidden),
                                      input_mean=self.input_mean, kind=c.encoder)
        self.decoder = make_decoder(self.obs_shape, kind=c.decoder, hidden=tuple(c.decoder_hidden))
        if self.likelihood == "gaussian":
            self.obs_log_std = self.param("obs_log_std", nn.initializers.zeros, self.obs_shape)
        self.transition = StackedMLP(k, (*c.transition_hidden, 1))
        init_logit = nn.initializers.constant(c.init_graph_logit)
        self.graph_z_logits = self.param("graph_z_logits", init_logit, (k, k))
        self.graph_a_logits = self.param("graph_a_logits", init_logit, (k, n_actions))
        self.prior_logvar = self.param("prior_logvar", nn.initializers.constant(2 * math.log(c.prior_init_std)), (k,))

    def posterior(self, x):
        return self.encoder(x)

    def nll(self, z, x):
        """``-log p(x | z)`` per sample, ``[N]``."""
        log_std = self.obs_log_std if self.likelihood == "gaussian" else None
        return reconstruction_nll(self.decoder(z), x, self.likelihood, log_std)

    def graph_logits(self):
        return self.graph_z_logits, self.graph_a_logits

    def prior_mean(self, z, actions, mask_z, mask_a):
        """``μ_k(G^z_k ⊙ z, G^a_k ⊙ onehot(a))`` for all k.

        Args:
            z: ``[N, K]`` latents at time t.
            actions: ``int [N]``.
            mask_z: ``[N, K, K]`` (or ``[K, K]``) temporal masks, row k = parents of ``z'^k``.
            mask_a: ``[N, K, |A|]`` (or ``[K, |A|]``) action masks.

        Returns:
            ``[N, K]`` means of ``p(z_{t+1} | z_t, a_t)``.
        """
        onehot = jax.nn.one_hot(actions, self.config.n_actions)
        inputs = jnp.concatenate([mask_z * z[:, None, :], mask_a * onehot[:, None, :]], axis=-1)  # [N, K, K+|A|]
        return self.transition(inputs)[..., 0]

    def __call__(self, x, actions):
        mean, _ = self.encoder(x)
        ones_z, ones_a = jnp.ones_like(self.graph_z_logits), jnp.ones_like(self.graph_a_logits)
        return self.nll(mean, x), self.prior_mean(mean, actions, ones_z, ones_a), self.prior_logvar


class DMS(NamedTuple):
    """DMS as pure functions.

    Attributes:
        config: the :class:`DMSConfig`.
        model: the flax module.
        init: ``init(key) -> params``.
        encode: ``encode(params, obs) -> z: [N, K]``, the posterior mean.
        loss: ``loss(params, batch, key) -> (loss, aux)`` with aux ``{"recon", "kl_first",
            "kl_transition", "sparsity", "edges_z", "edges_a"}`` (``sparsity`` is the weighted
            penalty term; ``edges_*`` the expected numbers of edges).
    """

    config: DMSConfig
    model: DMSModel
    init: Any
    encode: Any
    loss: Any


def dms_graphs(params) -> tuple[jax.Array, jax.Array]:
    """Edge probabilities ``(sigmoid(γ^z) [K, K], sigmoid(γ^a) [K, |A|])``; row k = parents of ``z'^k``."""
    inner = params["params"]
    return jax.nn.sigmoid(inner["graph_z_logits"]), jax.nn.sigmoid(inner["graph_a_logits"])


def dms(config: DMSConfig, obs_shape: Sequence[int], *, input_mean=None) -> DMS:
    """Build DMS for observations of shape ``obs_shape`` (``[d_x]`` features or ``[H, W, C]``)."""
    model = DMSModel(config, tuple(int(d) for d in obs_shape), input_mean)

    def init(key):
        return model.init(key, jnp.zeros((2, *model.obs_shape), jnp.float32), jnp.zeros(2, jnp.int32))

    def encode(params, obs):
        return model.apply(params, obs, method=DMSModel.posterior)[0]

    def loss(params, batch, key):
        obs, actions, next_obs = (batch_field(batch, k) for k in ("obs", "action", "next_obs"))
        n = obs.shape[0]
        eps_key, mask_z_key, mask_a_key = jax.random.split(key, 3)
        x = jnp.concatenate([obs, next_obs], axis=0)
        mean, logvar = model.apply(params, x, method=DMSModel.posterior)
        z = mean + jnp.exp(0.5 * logvar) * jax.random.normal(eps_key, mean.shape)
        recon = model.apply(params, z, x, method=DMSModel.nll).reshape(2, n).sum(0).mean()

        logits_z, logits_a = model.apply(params, method=DMSModel.graph_logits)
        gumbel = dict(temperature=config.gumbel_temperature, straight_through=config.straight_through)
        mask_z = gumbel_sigmoid(mask_z_key, logits_z, (n, *logits_z.shape), **gumbel)
        mask_a = gumbel_sigmoid(mask_a_key, logits_a, (n, *logits_a.shape), **gumbel)
        prior_mean = model.apply(params, z[:n], actions, mask_z, mask_a, method=DMSModel.prior_mean)
        prior_logvar = params["params"]["prior_logvar"]

        kl_first = diag_gaussian_kl(mean[:n], logvar[:n]).mean()
        kl_transition = diag_gaussian_kl(mean[n:], logvar[n:], prior_mean, prior_logvar).mean()
        edges_z = jax.nn.sigmoid(logits_z).sum()
        edges_a = jax.nn.sigmoid(logits_a).sum()
        sparsity = config.lambda_z * edges_z + config.lambda_a * edges_a
        total = recon + config.beta * (kl_first + kl_transition) + sparsity
        aux = {"recon": recon, "kl_first": kl_first, "kl_transition": kl_transition,
               "sparsity": sparsity, "edges_z": edges_z, "edges_a": edges_a}
        return total, aux

    return DMS(config, model, init, encode, loss)
