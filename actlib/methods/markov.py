"""Markov — Markov State Abstractions (Allen, Parikh, Gottesman & Konidaris 2021, NeurIPS; "MSA").

An encoder ``φ`` is trained so that the abstract state ``z = φ(x)`` is Markov, using two
conditions of the paper (§4-5): the inverse model ``p(a | z, z')`` must match the ground one, and
the density ratio ``p(z' | z) / p(z')`` must be preserved. Both are learned with classifiers on
the pair ``(z, z')``, plus a smoothness term (thesis §3.3 "Baselines", §4.6.3 item 4):

    L = λ_inv L_inv + λ_ratio L_ratio + λ_smooth L_smooth

* ``L_inv`` (inverse dynamics): cross-entropy of an MLP classifier ``I([z, z']) -> logits [|A|]``
  on the transition's action, ``-1/N Σ_n log softmax(I([z^n, z'^n]))[a^n]``;
* ``L_ratio`` (contrastive density ratio): an MLP discriminator ``D([z, z']) -> logit`` tells real
  pairs ``(z^n, z'^n)`` (label 1) from pairs ``(z^n, z'^j)`` whose next state comes from another
  transition of the batch (label 0), binary cross-entropy averaged over the 2N pairs. At the
  optimum ``D`` estimates ``p(z' | z) / (p(z' | z) + p(z'))``, i.e. the ratio of the paper;
* ``L_smooth``: ``1/N Σ_n ReLU(||z'^n − z^n||_2 − d_0)²``, penalising consecutive abstract states
  more than ``d_0`` apart.

Defaults: ``λ_inv = λ_ratio = 1`` (the authors' gridworld and DM Control runs), ``λ_smooth = 1``
with ``d_0 = 0.1`` (the ``max_dz = 0.1`` of the authors' gridworld ``distance_loss``, which
computes this same squared excess; their gridworld script leaves that loss off by default, set
``lambda_smooth = 0`` for that variant). Both heads have one hidden layer of 64 ReLU units (the
authors use 32 in the gridworld). The encoder is the library's (``tanh``-bounded, as the authors'
``PhiNet``); no noise is added to the latents.

How this follows the paper: the losses are the paper's ``L_Inv``, ``L_Ratio`` and ``L_Smooth`` on
the shared encoder. One departure: the authors draw the negatives with a random permutation of the
batch, which can pair a transition with its own next state (a "fake" that is real); here each
negative next state is drawn uniformly among the N − 1 *other* transitions. The representation is
not factored: nothing in the objective prefers axis-aligned latents, which is why the thesis uses it
as the non-disentangling reference (Table 3.2) and builds the "Factored Markov" ablation (Table 3.3)
by putting ACF's factored energies under these losses.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from actlib import checks
from actlib.methods._batch import batch_field, transition_init
from actlib.methods._config import check_config_numbers, check_loss_weights
from actlib.nn import make_encoder
from actlib.nn.encoders import ENCODER_KINDS

__all__ = ["MarkovConfig", "Markov", "MarkovModel", "markov", "markov_losses"]


@dataclasses.dataclass(frozen=True)
class MarkovConfig:
    """Settings of Markov State Abstractions.

    Attributes:
        n_factors: K, latent dimensions.
        n_actions: |A|, discrete actions (classes of the inverse model).
        lambda_inv, lambda_ratio, lambda_smooth: loss weights.
        smooth_threshold: ``d_0`` of the smoothness penalty.
        encoder: ``"mlp"`` (flattened observations, the default, as ACF) or ``"cnn"`` (images only).
        encoder_hidden: MLP hidden widths of the encoder (the CNN's dense part for images).
        encoder_bounded: ``tanh`` on the latents (the authors' ``PhiNet``, the default); False
            gives a linear output layer, whose latent space has no preferred axes.
        inverse_hidden: hidden widths of the inverse model ``I``.
        discriminator_hidden: hidden widths of the ratio discriminator ``D``.

    Raises:
        ValueError: a field of the wrong kind or out of range, naming it: a loss weight below 0
            (``"lambda_inv must be a finite number >= 0; got -1.0"``) or all of them 0, an
            unknown ``encoder``, a non-positive size.
    """

    n_factors: int
    n_actions: int
    lambda_inv: float = 1.0
    lambda_ratio: float = 1.0
    lambda_smooth: float = 1.0
    smooth_threshold: float = 0.1
    encoder: str = "mlp"
    encoder_hidden: Sequence[int] = (256, 256)
    encoder_bounded: bool = True
    inverse_hidden: Sequence[int] = (64,)
    discriminator_hidden: Sequence[int] = (64,)

    def __post_init__(self):
        check_config_numbers(self, sizes=('encoder_hidden', 'inverse_hidden', 'discriminator_hidden'))
        checks.positive_int("n_factors", self.n_factors)
        if checks.positive_int("n_actions", self.n_actions) < 2:
            raise ValueError(f"the inverse model needs at least 2 actions; got n_actions={self.n_actions}")
        check_loss_weights(self, ("lambda_inv", "lambda_ratio", "lambda_smooth"))
        checks.non_negative("smooth_threshold", self.smooth_threshold)
        checks.one_of("encoder", self.encoder, ENCODER_KINDS)


class _MLP(nn.Module):
    features: Sequence[int]

    @nn.compact
    def __call__(self, x):
        for width in self.features[:-1]:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(self.features[-1])(x)


class MarkovModel(nn.Module):
    """Encoder ``φ``, inverse model ``I([z, z'])`` and ratio discriminator ``D([z, z'])``."""

    config: MarkovConfig
    obs_shape: tuple[int, ...]
    input_mean: Any = None

    def setup(self):
        c = self.config
        self.encoder = make_encoder(self.obs_shape, c.n_factors, kind=c.encoder, hidden=tuple(c.encoder_hidden),
                                    bounded=c.encoder_bounded, input_mean=self.input_mean)
        self.inverse = _MLP((*c.inverse_hidden, c.n_actions))
        self.discriminator = _MLP((*c.discriminator_hidden, 1))

    def encode(self, obs):
        return self.encoder(obs)

    def heads(self, z, z_next, negatives):
        """Classifier outputs for latents ``z, z_next: [N, K]``.

        Args:
            negatives: ``int [N]``; pair ``z^n`` with the fake next state ``z'^{negatives[n]}``.

        Returns:
            inverse_logits ``[N, |A|]``, real_logit ``[N]`` (D on the real pairs), fake_logit ``[N]``.
        """
        inverse_logits = self.inverse(jnp.concatenate([z, z_next], axis=-1))
        real = self.discriminator(jnp.concatenate([z, z_next], axis=-1))[:, 0]
        fake = self.discriminator(jnp.concatenate([z, z_next[negatives]], axis=-1))[:, 0]
        return inverse_logits, real, fake

    def __call__(self, obs, actions, next_obs):
        z, z_next = self.encode(obs), self.encode(next_obs)
        return self.heads(z, z_next, jnp.zeros(z.shape[0], jnp.int32))


def markov_losses(inverse_logits, real_logit, fake_logit, actions, z, z_next, *,
                  smooth_threshold: float = 0.1) -> dict[str, jax.Array]:
    """The three MSA losses from the classifier outputs and the latents.

    Args:
        inverse_logits: ``[N, |A|]`` logits of ``I([z^n, z'^n])``.
        real_logit, fake_logit: ``[N]`` logits of ``D`` on the real and the shuffled pairs.
        actions: ``int [N]``.
        z, z_next: ``[N, K]`` latents (for the smoothness term).
        smooth_threshold: ``d_0``.

    Returns:
        ``{"inv", "ratio", "smooth"}``: inverse cross-entropy, ratio BCE (mean over the 2N pairs)
        and mean squared excess distance, each a scalar.
    """
    inv = optax.softmax_cross_entropy_with_integer_labels(inverse_logits, actions).mean()
    ratio = 0.5 * (jax.nn.softplus(-real_logit).mean() + jax.nn.softplus(fake_logit).mean())
    distance = jnp.sqrt(jnp.sum((z_next - z) ** 2, axis=-1) + 1e-12)
    smooth = (jax.nn.relu(distance - smooth_threshold) ** 2).mean()
    return {"inv": inv, "ratio": ratio, "smooth": smooth}


class Markov(NamedTuple):
    """Markov State Abstractions as pure functions.

    Attributes:
        config: the :class:`MarkovConfig`.
        model: the flax module.
        init: ``init(key) -> params``.
        encode: ``encode(params, obs) -> z: [N, K]``.
        loss: ``loss(params, batch, key) -> (loss, {"inv", "ratio", "smooth"})``; ``batch`` has
            ``obs``, ``action``, ``next_obs`` (a :class:`Transitions` or a dict), N >= 2.
    """

    config: MarkovConfig
    model: MarkovModel
    init: Any
    encode: Any
    loss: Any


def markov(config: MarkovConfig, obs_shape: Sequence[int], *, input_mean=None) -> Markov:
    """Build MSA for observations of shape ``obs_shape`` (``[d_x]`` features or ``[H, W, C]``)."""
    model = MarkovModel(config, tuple(int(d) for d in obs_shape), input_mean)

    init = transition_init(model)

    def encode(params, obs):
        return model.apply(params, obs, method=MarkovModel.encode)

    def loss(params, batch, key):
        obs, actions, next_obs = (batch_field(batch, k) for k in ("obs", "action", "next_obs"))
        z = encode(params, obs)
        z_next = encode(params, next_obs)
        n = z.shape[0]
        negatives = (jnp.arange(n) + jax.random.randint(key, (n,), 1, n)) % n
        heads = model.apply(params, z, z_next, negatives, method=MarkovModel.heads)
        parts = markov_losses(*heads, actions, z, z_next, smooth_threshold=config.smooth_threshold)
        total = (config.lambda_inv * parts["inv"] + config.lambda_ratio * parts["ratio"]
                 + config.lambda_smooth * parts["smooth"])
        return total, parts

    return Markov(config, model, init, encode, loss)
