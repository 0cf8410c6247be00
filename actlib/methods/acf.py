"""ACF — Action Controllable Factorization (thesis Chapter 3, Algorithm 1).

Model: an encoder ``f_phi``, K per-factor energies ``E^k_theta(z'^k, a, z)``
(:class:`actlib.nn.FactorEnergies`) and a policy head ``pi_w(a | z)``. For a minibatch of N
transitions ``(x^n, a^n, x'^n)`` the loss (Algorithm 1, lines 2-13) is

    L = λ_align L_align + λ_fwd L_fwd + λ_inv L_inv + λ_π L_π

with, writing ``E_ij(a) = Σ_k E^k(z'^{k,j}, a, z^i)`` for noisy latents (line 3):

* ``L_fwd`` (Eq. 3.6, line 10): InfoNCE over the in-batch next states,
  ``-1/N Σ_n log softmax_j E_nj(a^n) |_{j=n}``. By default every other transition of the batch is
  a negative (Algorithm 1, line 4); ``n_negatives = M`` instead scores each positive against
  ``M - 1`` next states drawn from the rest of the batch, which cuts the ``N x N x K`` pairwise
  energies to ``N x M x K`` (the dominant cost of a step);
* ``L_inv`` (Eq. 3.5, line 11): the inverse model of Eq. 3.4 with a stop-gradient policy prior,
  ``-1/N Σ_n log softmax_a (E_nn(a) + sg(log π(a | z^n))) |_{a=a^n}``;
* ``L_align`` (Eqs. 3.11-3.13, line 9): one binary classifier per action ``a ≠ a0`` on the logit
  ``log r_a + sg(ζ_a)``, with ``log r_a = E_nn(a) − E_nn(a0)`` and
  ``ζ_a = log π(a | z^n) − log π(a0 | z^n)``; transitions of action ``a`` are its positives,
  transitions of every other action its negatives;
* ``L_π`` (line 12): cross-entropy of the policy head on the data's actions (the behaviour policy
  is estimated from the dataset, §3.2.2).

A note on ζ: Algorithm 1 (line 8) writes ``π(a_n | z^n)`` in the numerator. The Bayes-optimal
logit of "this transition was produced by ``a`` rather than ``a0``" is
``log r_a + log π(a | z) − log π(a0 | z)``, which uses the classifier's own action ``a``; the two
readings agree on the positive term (``a = a^n``). We implement the density-ratio reading by
default; ``zeta="as_written"`` gives every classifier of transition n the same
``ζ^n = log π(a^n | z^n) − log π(a0 | z^n)`` of line 8 (Chapter 3's diagnosis ladder, rung f).
The classifier of ``a0`` itself has the constant logit 0 and is left out (|A| − 1 classifiers).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from actlib import checks
from actlib.methods._batch import noisy_latent_pair, other_indices, transition_init
from actlib.methods._config import check_config_numbers, check_loss_weights
from actlib.nn import FactorEnergies, PolicyHead, make_encoder
from actlib.nn.encoders import ENCODER_KINDS

__all__ = ["ACFConfig", "ACF", "acf", "acf_losses", "ACFModel", "candidate_index", "observation_mean",
           "ZETA_READINGS"]

#: Readings of ζ (Eq. 3.13) in L_align; see the module docstring.
ZETA_READINGS = ("density_ratio", "as_written")


@dataclasses.dataclass(frozen=True)
class ACFConfig:
    """Settings of ACF. Defaults follow Algorithm 1 with all loss weights 1.

    Attributes:
        n_factors: K, latent factors (one scalar latent per factor).
        n_actions: |A|, discrete actions; ``noop_action`` is a0.
        noise_std: std of the Gaussian noise added to z and z' during training (line 3).
        n_negatives: InfoNCE candidates per positive, the positive included (None: the whole batch).
        lambda_align, lambda_fwd, lambda_inv, lambda_pi: loss weights (line 13).
        policy_correction: use ζ_a in L_align and the policy prior in L_inv ("No Policy" ablation
            of Table 3.3 sets it to False).
        encoder: ``"mlp"`` (flattened observations, the default) or ``"cnn"`` (images only).
        encoder_hidden: MLP hidden widths of the encoder (the CNN's dense part for images).
        encoder_bounded: ``tanh`` on the latents (the default, as the Markov baseline's encoder);
            False leaves them linear (Algorithm 1 does not say which).
        zeta: the reading of ζ (Eq. 3.13) in L_align, one of :data:`ZETA_READINGS`:
            ``"density_ratio"`` (default, ζ_a with the classifier's own action) or ``"as_written"``
            (Algorithm 1, line 8: ζ^n with the transition's action, the same for every classifier).
        energy_width, context_hidden, next_hidden: sizes of each factor's energy network.
        policy_hidden: hidden widths of the policy head.

    Raises:
        ValueError: a field of the wrong kind or out of range, naming it: a loss weight below 0
            (``"lambda_fwd must be a finite number >= 0; got -1.0"``) or all of them 0, an
            ``encoder`` not in :data:`actlib.nn.ENCODER_KINDS`, a non-positive size.
    """

    n_factors: int
    n_actions: int
    noop_action: int = 0
    noise_std: float = 0.05
    n_negatives: int | None = None
    lambda_align: float = 1.0
    lambda_fwd: float = 1.0
    lambda_inv: float = 1.0
    lambda_pi: float = 1.0
    policy_correction: bool = True
    encoder: str = "mlp"
    encoder_hidden: Sequence[int] = (256, 256)
    encoder_bounded: bool = True
    zeta: str = "density_ratio"
    energy_width: int = 64
    context_hidden: Sequence[int] = (64,)
    next_hidden: Sequence[int] = (32,)
    policy_hidden: Sequence[int] = (64,)

    def __post_init__(self):
        check_config_numbers(self, sizes=('encoder_hidden', 'energy_width', 'context_hidden', 'next_hidden', 'policy_hidden'))
        checks.positive_int("n_factors", self.n_factors)
        if checks.positive_int("n_actions", self.n_actions) < 2:
            raise ValueError(f"ACF needs a no-op and at least one other action; got n_actions={self.n_actions}")
        checks.index("noop_action", self.noop_action, self.n_actions)
        if self.n_negatives is not None:
            checks.positive_int("n_negatives", self.n_negatives, minimum=2)
        checks.non_negative("noise_std", self.noise_std)
        check_loss_weights(self, ("lambda_align", "lambda_fwd", "lambda_inv", "lambda_pi"))
        checks.one_of("encoder", self.encoder, ENCODER_KINDS)
        checks.one_of("zeta", self.zeta, ZETA_READINGS)


class ACFModel(nn.Module):
    """Encoder + per-factor energies + policy head, with one method per quantity of Algorithm 1."""

    config: ACFConfig
    obs_shape: tuple[int, ...]
    input_mean: Any = None

    def setup(self):
        c = self.config
        self.encoder = make_encoder(self.obs_shape, c.n_factors, kind=c.encoder, hidden=tuple(c.encoder_hidden),
                                    bounded=c.encoder_bounded, input_mean=self.input_mean)
        self.energies = FactorEnergies(c.n_factors, c.n_actions, context_hidden=tuple(c.context_hidden),
                                       width=c.energy_width, next_hidden=tuple(c.next_hidden))
        self.policy = PolicyHead(c.n_actions, hidden=tuple(c.policy_hidden))

    def encode(self, obs):
        return self.encoder(obs)

    def factor_energies(self, z_next, actions, z):
        """``E^k(z'^k, a, z)`` for matching rows: ``[N, K], int [N], [N, K] -> [N, K]``."""
        return self.energies(z_next, actions, z)

    def terms(self, z, actions, z_next, candidates):
        """The energy arrays the losses need, for latents ``z, z_next: [N, K]``.

        Args:
            candidates: ``int [N, M]``, the next states scored against row n's context; column 0
                must be n itself (the positive), see :func:`candidate_index`.

        Returns:
            pair_energy: ``[N, M]``, ``E_{n c}(a^n) = Σ_k E^k(z'^{k,c}, a^n, z^n)`` for
                ``c = candidates[n, m]`` (column 0: the real transition);
            action_energy: ``[N, |A|]``, ``E_nn(a)`` for every action;
            policy_logits: ``[N, |A|]``, ``π_w(· | z^n)``.
        """
        n_actions = self.config.n_actions
        next_features = self.energies.next_state(z_next)                        # [N, K, W]
        context_all = self.energies.context(z, jnp.arange(n_actions)[None])     # [N, A, K, W]
        action_energy = self.energies.combine(context_all, next_features[:, None]).sum(-1)
        context_taken = jnp.take_along_axis(context_all, actions[:, None, None, None], axis=1)[:, 0]
        pair_energy = self.energies.combine(context_taken[:, None], next_features[candidates]).sum(-1)
        return pair_energy, action_energy, self.policy(z)

    def __call__(self, obs, actions, next_obs):
        z, z_next = self.encode(obs), self.encode(next_obs)
        return self.terms(z, actions, z_next, candidate_index(None, z.shape[0], None))


def candidate_index(key, n: int, n_negatives: int | None) -> jax.Array:
    """``int [N, M]`` InfoNCE candidates: row n starts with n (the positive), then M - 1 others.

    With ``n_negatives`` None (or >= N) the row holds every index of the batch, rolled so that n
    comes first (the full in-batch negatives of Algorithm 1, line 4). Otherwise the M - 1 negatives
    are drawn uniformly, with replacement, among the N - 1 other transitions.
    """
    rows = jnp.arange(n)[:, None]
    if n_negatives is None or n_negatives >= n:
        return (rows + jnp.arange(n)[None]) % n
    return jnp.concatenate([rows, other_indices(key, n, n_negatives - 1)], axis=1)


def acf_losses(pair_energy, action_energy, policy_logits, actions, *, noop_action: int = 0,
               policy_correction: bool = True, zeta: str = "density_ratio") -> dict[str, jax.Array]:
    """The four losses of Algorithm 1 (lines 7-12) from the energy arrays.

    Args:
        pair_energy: ``[N, M]`` InfoNCE scores of row n's context against M candidate next
            states, column 0 being the real transition (see :meth:`ACFModel.terms`).
        action_energy: ``[N, |A|]`` with ``E_nn(a)``.
        policy_logits: ``[N, |A|]`` logits of ``π_w(a | z^n)``.
        actions: ``int [N]`` actions of the transitions.
        noop_action: index of a0.
        policy_correction: include ``sg(ζ_a)`` and the ``sg(π)`` prior (False: "No Policy").
        zeta: ``"density_ratio"`` (``ζ_a = log π(a | z^n) − log π(a0 | z^n)``, ``[N, |A|]``) or
            ``"as_written"`` (``ζ^n = log π(a^n | z^n) − log π(a0 | z^n)``, ``[N, 1]``, line 8).

    Returns:
        ``{"align", "fwd", "inv", "pi"}``, each a scalar averaged over the batch.
    """
    n_actions = action_energy.shape[-1]
    log_pi = jax.nn.log_softmax(policy_logits, axis=-1)
    prior = jax.lax.stop_gradient(log_pi) if policy_correction else jnp.zeros_like(log_pi)

    fwd = optax.softmax_cross_entropy_with_integer_labels(pair_energy, jnp.zeros(pair_energy.shape[0], jnp.int32))
    inv = optax.softmax_cross_entropy_with_integer_labels(action_energy + prior, actions)
    pi = optax.softmax_cross_entropy_with_integer_labels(policy_logits, actions)

    log_ratio = action_energy - action_energy[:, noop_action:noop_action + 1]     # log r_a
    zeta_a = prior - prior[:, noop_action:noop_action + 1]                          # ζ_a  [N, A]
    if zeta == "as_written":                                                        # ζ^n  [N, 1]
        zeta_a = jnp.take_along_axis(zeta_a, actions[:, None], axis=-1)
    labels = jax.nn.one_hot(actions, n_actions)
    per_classifier = optax.sigmoid_binary_cross_entropy(log_ratio + zeta_a, labels)  # [N, A]
    keep = jnp.arange(n_actions) != noop_action
    align = jnp.sum(jnp.where(keep, per_classifier, 0.0), axis=-1)
    return {"align": align.mean(), "fwd": fwd.mean(), "inv": inv.mean(), "pi": pi.mean()}


def observation_mean(obs) -> np.ndarray:
    """Mean of the flattened observations, uint8 pixels scaled to [0, 1]: ``[prod(obs_shape)]``."""
    flat = np.asarray(obs).reshape(len(obs), -1)
    scale = 255.0 if flat.dtype == np.uint8 else 1.0
    return (flat.mean(axis=0, dtype=np.float64) / scale).astype(np.float32)


class ACF(NamedTuple):
    """ACF as pure functions.

    Attributes:
        config: the :class:`ACFConfig`.
        model: the flax module (for ``model.apply(params, ..., method=...)``).
        init: ``init(key) -> params``.
        encode: ``encode(params, obs) -> z: [N, K]`` (no noise).
        energy: ``energy(params, z_next, actions, z) -> [N, K]``, the per-factor energies
            ``E^k(z'^k, a, z)`` of matching rows (what Nash-ACF differentiates, §4.5.4).
        loss: ``loss(params, batch, key) -> (loss, aux)`` for :func:`actlib.train.fit`;
            ``batch`` has ``obs``, ``action``, ``next_obs`` (a :class:`Transitions` or a dict).
    """

    config: ACFConfig
    model: ACFModel
    init: Any
    encode: Any
    loss: Any
    energy: Any


def acf(config: ACFConfig, obs_shape: Sequence[int], *, input_mean=None) -> ACF:
    """Build ACF for observations of shape ``obs_shape`` (``[d_x]`` features or ``[H, W, C]``).

    ``input_mean``: optional fixed mean subtracted from the flattened (pixel-scaled)
    observations by the MLP encoder, e.g. :func:`observation_mean` of the training data.
    """
    model = ACFModel(config, tuple(int(d) for d in obs_shape), input_mean)

    init = transition_init(model)

    def encode(params, obs):
        return model.apply(params, obs, method=ACFModel.encode)

    def energy(params, z_next, actions, z):
        return model.apply(params, z_next, actions, z, method=ACFModel.factor_energies)

    def loss(params, batch, key):
        z, actions, z_next, negatives_key = noisy_latent_pair(encode, params, batch, key, config.noise_std)
        candidates = candidate_index(negatives_key, z.shape[0], config.n_negatives)
        terms = model.apply(params, z, actions, z_next, candidates, method=ACFModel.terms)
        parts = acf_losses(*terms, actions, noop_action=config.noop_action,
                           policy_correction=config.policy_correction, zeta=config.zeta)
        total = (config.lambda_align * parts["align"] + config.lambda_fwd * parts["fwd"]
                 + config.lambda_inv * parts["inv"] + config.lambda_pi * parts["pi"])
        return total, parts

    return ACF(config, model, init, encode, loss, energy)
