"""GCL — Generalized Contrastive Learning (Hyvärinen, Sasaki & Turner 2019, AISTATS).

Nonlinear ICA with an auxiliary variable ``u``: the sources are conditionally independent given
``u``, and a feature extractor ``h`` is learned by logistic regression that tells real pairs
``(x, u)`` from pairs ``(x, u*)`` with ``u*`` drawn independently of ``x``, using the regression
function

    r(x, u) = Σ_k ψ_k(h_k(x), u)                                          (GCL, Eq. 7)

whose additive form over the components of ``h(x)`` is what makes them identifiable (Theorem 1).
In sequential decision making (thesis §3.3 "Baselines", §4.6.3 item 3) the observation is the next
frame, ``x = x_{t+1}``, and the auxiliary variable is the current latent with the action,
``u = (z_t, a_t)``, ``z_t = f(x_t)``. GCL is then "the most general version of ACF, without
leveraging the structure provided by the action's interventions".

Implementation, for a minibatch of N transitions with latents ``z^n = f(x^n)``, ``z'^n = f(x'^n)``:

* ``ψ_k(z'^k, u) = E^k(z'^k, a, z)``: the same per-factor networks as ACF
  (:class:`actlib.nn.FactorEnergies`), so ``r(x', u) = Σ_k E^k(z'^k, a, z)`` is exactly ACF's
  transition energy;
* positives: the real tuples ``(z^n, a^n, z'^n)``; negatives: for each n, ``n_negatives`` tuples
  ``(z^j, a^j, z'^n)`` whose auxiliary variable ``u^j = (z^j, a^j)`` comes from another transition
  ``j ≠ n`` of the batch, drawn uniformly (a shuffled pairing: ``u*`` independent of ``x'``);
* loss: binary cross-entropy of ``σ(r)``, with the negative terms averaged per positive so the two
  classes weigh equally (Hyvärinen et al. use as many negatives as positives):

      L = 1/N Σ_n [ softplus(−r(z'^n; z^n, a^n)) + 1/M Σ_m softplus(r(z'^n; z^{j_nm}, a^{j_nm})) ]

* Gaussian noise of std ``noise_std`` on ``z`` and ``z'`` during training, as ACF (Algorithm 1,
  line 3) on the same bounded (``tanh``) encoder; ``noise_std = 0`` gives plain GCL.

What differs from ACF: there is no contrast against the no-op ``a0`` (no density ratio
``log r_a``, no ``L_align``), no inverse model (``L_inv``), no policy head, and the contrast is a
binary logistic regression against shuffled auxiliary variables instead of ACF's InfoNCE over
in-batch next states (``L_fwd``). The auxiliary variable is learned (``z_t`` goes through the same
encoder and receives gradients), whereas in Hyvärinen et al. ``u`` is observed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp

from actlib import checks
from actlib.methods._batch import noisy_latent_pair, other_indices, transition_init
from actlib.methods._config import check_config_numbers
from actlib.nn import FactorEnergies, make_encoder
from actlib.nn.encoders import ENCODER_KINDS

__all__ = ["GCLConfig", "GCL", "GCLModel", "gcl", "gcl_loss"]


@dataclasses.dataclass(frozen=True)
class GCLConfig:
    """Settings of GCL.

    Attributes:
        n_factors: K, latent factors (one scalar latent per factor).
        n_actions: |A|, discrete actions (part of the auxiliary variable, one-hot).
        noise_std: std of the Gaussian noise added to z and z' during training (0: none).
        n_negatives: M, shuffled pairings per positive.
        encoder: ``"mlp"`` (flattened observations, the default, as ACF) or ``"cnn"`` (images only).
        encoder_hidden: MLP hidden widths of the encoder (the CNN's dense part for images).
        energy_width, context_hidden, next_hidden: sizes of each factor's ψ_k network
            (:class:`actlib.nn.FactorEnergies`, the same defaults as ACF).
    """

    n_factors: int
    n_actions: int
    noise_std: float = 0.05
    n_negatives: int = 1
    encoder: str = "mlp"
    encoder_hidden: Sequence[int] = (256, 256)
    energy_width: int = 64
    context_hidden: Sequence[int] = (64,)
    next_hidden: Sequence[int] = (32,)

    def __post_init__(self):
        check_config_numbers(self, sizes=('encoder_hidden', 'energy_width', 'context_hidden', 'next_hidden'))
        checks.positive_int("n_factors", self.n_factors)
        checks.positive_int("n_actions", self.n_actions)
        checks.non_negative("noise_std", self.noise_std)
        checks.positive_int("n_negatives", self.n_negatives)
        checks.one_of("encoder", self.encoder, ENCODER_KINDS)


class GCLModel(nn.Module):
    """Encoder + per-factor regression functions ψ_k (as :class:`actlib.nn.FactorEnergies`)."""

    config: GCLConfig
    obs_shape: tuple[int, ...]
    input_mean: Any = None

    def setup(self):
        c = self.config
        self.encoder = make_encoder(self.obs_shape, c.n_factors, kind=c.encoder, hidden=tuple(c.encoder_hidden),
                                    input_mean=self.input_mean)
        self.psi = FactorEnergies(c.n_factors, c.n_actions, context_hidden=tuple(c.context_hidden),
                                  width=c.energy_width, next_hidden=tuple(c.next_hidden))

    def encode(self, obs):
        return self.encoder(obs)

    def logits(self, z, actions, z_next, negatives):
        """Regression values ``r`` of the real tuples and of the shuffled pairings.

        Args:
            z, z_next: ``[N, K]`` latents of ``x_t`` and ``x_{t+1}``.
            actions: ``int [N]``.
            negatives: ``int [N, M]``; row n pairs ``z'^n`` with ``u^j = (z^j, a^j)``, ``j = negatives[n, m]``.

        Returns:
            ``(positive [N], negative [N, M])`` with ``r = Σ_k ψ_k(z'^k, u)``.
        """
        context = self.psi.context(z, actions)              # [N, K, W]: g^k(u^n), once per sample
        next_features = self.psi.next_state(z_next)         # [N, K, W]
        positive = self.psi.combine(context, next_features).sum(-1)
        negative = self.psi.combine(context[negatives], next_features[:, None]).sum(-1)
        return positive, negative

    def __call__(self, obs, actions, next_obs):
        z, z_next = self.encode(obs), self.encode(next_obs)
        return self.logits(z, actions, z_next, jnp.zeros((z.shape[0], 1), jnp.int32))


def gcl_loss(positive, negative) -> dict[str, jax.Array]:
    """Balanced logistic-regression loss of GCL from the regression values.

    Args:
        positive: ``[N]`` ``r`` of the real tuples (label 1).
        negative: ``[N, M]`` ``r`` of the shuffled pairings (label 0).

    Returns:
        ``{"bce", "accuracy"}``: ``mean_n [softplus(−r_n) + mean_m softplus(r_nm)]`` and the
        fraction of positives and negatives classified right (positives and negatives weighed
        equally), both scalars.
    """
    bce = jax.nn.softplus(-positive) + jax.nn.softplus(negative).mean(-1)
    accuracy = 0.5 * ((positive > 0).mean() + (negative < 0).mean())
    return {"bce": bce.mean(), "accuracy": accuracy}


class GCL(NamedTuple):
    """GCL as pure functions.

    Attributes:
        config: the :class:`GCLConfig`.
        model: the flax module.
        init: ``init(key) -> params``.
        encode: ``encode(params, obs) -> z: [N, K]`` (no noise).
        loss: ``loss(params, batch, key) -> (bce, {"bce", "accuracy"})``; ``batch`` has ``obs``,
            ``action``, ``next_obs`` (a :class:`Transitions` or a dict), N >= 2.
    """

    config: GCLConfig
    model: GCLModel
    init: Any
    encode: Any
    loss: Any


def gcl(config: GCLConfig, obs_shape: Sequence[int], *, input_mean=None) -> GCL:
    """Build GCL for observations of shape ``obs_shape`` (``[d_x]`` features or ``[H, W, C]``)."""
    model = GCLModel(config, tuple(int(d) for d in obs_shape), input_mean)

    init = transition_init(model)

    def encode(params, obs):
        return model.apply(params, obs, method=GCLModel.encode)

    def loss(params, batch, key):
        z, actions, z_next, negatives_key = noisy_latent_pair(encode, params, batch, key, config.noise_std)
        negatives = other_indices(negatives_key, z.shape[0], config.n_negatives)
        positive, negative = model.apply(params, z, actions, z_next, negatives, method=GCLModel.logits)
        parts = gcl_loss(positive, negative)
        return parts["bce"], parts

    return GCL(config, model, init, encode, loss)
