"""NMS-ACF multi-time, phase-conditioned energies (thesis Chapter 6, §6.1-6.2, Eqs. 6.1-6.6).

A *segment* is ``(x_t, a_{t:t+κ}, x_{t+κ}, φ, κ)``: a start observation, the ``κ`` continuous
actions taken from it, the observation ``κ`` steps later, the phase label ``φ`` and the length.
The model (§6.2.1) has

1. an **encoder** ``z = f(x)`` onto ``K`` factor blocks of ``block`` dims (``[N, K * block]``);
2. **phase embeddings** ``m_φ ∈ R^{d_m}``, one table shared by every component (summary,
   subgoal, energies);
3. the **summary network** (:class:`actlib.nn.summary.SegmentSummary`): temporal attention over
   the action sequence plus a gated subgoal, giving ``summary(z_t, a_{t:t+κ}, φ, κ)``;
4. **separate per-factor energy heads** (:class:`actlib.nn.FactorEnergies`, one network per
   factor) on ``(z_{t+κ}^k, [summary, m_φ, κ/κ_max])``, so that (Eq. 6.4)

       E(z_{t+κ}, a, z_t, φ, κ) = Σ_k E_k(z_{t+κ}^k, summary(z_t, a, φ, κ), φ, κ);

5. an **action decoder** ``[summary, z_t] -> a_{t:t+κ}``, a masked-MSE regulariser that keeps the
   summary from collapsing to the phase label (§6.2.1).

Losses for a minibatch of N segments, with ``C[n]`` the candidate indices of row n (column 0 is
n itself, the others drawn from the batch, :func:`actlib.methods.acf.candidate_index`):

* forward InfoNCE, Eq. 6.5: ``−log softmax_c E(z^n, a^c, z'^c)|_{c=n}`` — as printed, the
  negative swaps the action *and* the next state of another segment (context ``z^n``, ``φ^n``,
  ``κ^n``);
* inverse InfoNCE, Eqs. 6.1 / 6.6: ``−log softmax_c E(z^n, a^c, z'^n)|_{c=n}``, in-batch negative
  actions instead of an enumerated action set;
* decoder: masked mean squared error of the reconstructed action sequence;
* subgoal: mean squared error of ``ĝ(z_t, m_φ, κ)`` against the **stop-gradient** endpoint
  displacement ``sg(z_{t+κ} − z_t)``. The stop-gradient is what keeps the subgoal from
  collapsing the representation: without it the encoder could shrink ``z`` to make the target
  trivially predictable. (The thesis computes the subgoal "from the start and end states ... and
  stop-gradients it"; it does not say how the endpoint reaches the summary. Feeding the
  positive's own ``z_{t+κ}`` into the summary would leak it into every negative's context, so
  here the endpoint is the *target* of a predictor whose output, gated, enters the summary.)

Both InfoNCE losses need the ``N x M`` summaries of ``(z^n, a^c)``; they share them, and the
pairwise energy stays separable as in Chapter 3: the context features are computed once per
``(n, c)`` pair, the next-state features once per segment, and the two are combined with one
``tanh`` layer (docs/ARCHITECTURE.md, performance notes).

Gaussian noise of std ``noise_std`` is added to ``z`` and ``z'`` during training (Algorithm 1,
line 3).

:func:`score_signals` gives the sparsity signals Nash-ACF needs for continuous actions: the
cross-Hessian ``∂²E/∂z'∂z`` and the **action-Jacobian of the score** ``J_ψ^a = ∂ψ/∂a_t`` with
``ψ = ∇_{z'} E`` (Eq. 6.3, the limit of the finite difference of Eq. 6.2), taken with respect to
the segment's initial action ``a_t``.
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
from actlib.methods._batch import batch_field, noisy_latent_pair
from actlib.methods._config import check_config_numbers, check_loss_weights
from actlib.methods.acf import candidate_index
from actlib.methods.nash_acf import SparsitySignals
from actlib.nn import FactorEnergies, make_encoder
from actlib.nn.summary import SegmentSummary

__all__ = ["NMSACFConfig", "NMSACF", "NMSACFModel", "nms_acf", "nms_losses", "score_signals", "segment_batch"]


@dataclasses.dataclass(frozen=True)
class NMSACFConfig:
    """Settings of the NMS-ACF energy model. The thesis (§6.2) fixes the architecture but gives
    no sizes or weights; the defaults below are ours (all loss weights 1, as in Algorithm 1).

    Attributes:
        n_factors: K, factor blocks of the latent.
        block: dimensions per factor block (1: scalar factors; 3 for the cube positions).
        action_dim: d_a, continuous action dimensions.
        max_steps: κ_max, the padded length of the action sequences.
        n_phases: |Φ|, number of phase labels.
        phase_dim: d_m, size of the shared phase embedding.
        summary_features, heads, head_dim: the summary network (:class:`SegmentSummary`).
        noise_std: std of the Gaussian noise on z and z' during training.
        n_negatives: candidates per positive in both InfoNCE losses, the positive included
            (None: the whole batch).
        lambda_fwd, lambda_inv, lambda_decoder, lambda_subgoal: loss weights.
        encoder_hidden, energy_width, context_hidden, next_hidden, decoder_hidden: network sizes.

    Raises:
        ValueError: a field of the wrong kind or out of range, naming it: a loss weight below 0
            (``"lambda_fwd must be a finite number >= 0; got -1.0"``) or all of them 0, a
            non-positive size.
    """

    n_factors: int
    action_dim: int
    max_steps: int
    n_phases: int = 1
    block: int = 1
    phase_dim: int = 8
    summary_features: int = 64
    heads: int = 2
    head_dim: int = 16
    noise_std: float = 0.05
    n_negatives: int | None = 16
    lambda_fwd: float = 1.0
    lambda_inv: float = 1.0
    lambda_decoder: float = 1.0
    lambda_subgoal: float = 1.0
    encoder_hidden: Sequence[int] = (256, 256)
    energy_width: int = 64
    context_hidden: Sequence[int] = (64,)
    next_hidden: Sequence[int] = (32,)
    decoder_hidden: Sequence[int] = (64,)

    def __post_init__(self):
        check_config_numbers(self, sizes=('phase_dim', 'summary_features', 'heads', 'head_dim', 'encoder_hidden', 'energy_width', 'context_hidden', 'next_hidden', 'decoder_hidden'))
        for name in ("n_factors", "action_dim", "max_steps", "n_phases", "block", "phase_dim",
                     "summary_features", "heads", "head_dim"):
            checks.positive_int(name, getattr(self, name))
        if self.n_negatives is not None:
            checks.positive_int("n_negatives", self.n_negatives, minimum=2)
        checks.non_negative("noise_std", self.noise_std)
        check_loss_weights(self, ("lambda_fwd", "lambda_inv", "lambda_decoder", "lambda_subgoal"))

    @property
    def latent_dim(self) -> int:
        return self.n_factors * self.block


class NMSACFModel(nn.Module):
    """Encoder, shared phase embeddings, summary network, per-factor energies, action decoder."""

    config: NMSACFConfig
    obs_dim: int

    def setup(self):
        c = self.config
        self.encoder = make_encoder((self.obs_dim,), c.latent_dim, hidden=tuple(c.encoder_hidden))
        self.phase_embedding = nn.Embed(c.n_phases, c.phase_dim)
        self.summary = SegmentSummary(c.latent_dim, c.max_steps, c.summary_features, c.heads, c.head_dim)
        # n_actions=1: the heads' "action" input is a constant; the context is [summary, m_φ, κ].
        self.energies = FactorEnergies(c.n_factors, 1, block=c.block, context_hidden=tuple(c.context_hidden),
                                       width=c.energy_width, next_hidden=tuple(c.next_hidden))
        self.decoder = nn.Sequential([*(layer for w in c.decoder_hidden for layer in (nn.Dense(w), nn.relu)),
                                      nn.Dense(c.max_steps * c.action_dim)])

    def encode(self, obs):
        return self.encoder(obs)

    def _kappa_frac(self, kappa):
        return jnp.asarray(kappa, jnp.float32) / self.config.max_steps

    def _head_context(self, summary, m, frac):
        """Energy-head context features ``[..., K, W]`` from ``[summary, m_φ, κ/κ_max]``."""
        joint = jnp.concatenate([summary, jnp.broadcast_to(m, (*summary.shape[:-1], m.shape[-1])),
                                 jnp.broadcast_to(frac[..., None], (*summary.shape[:-1], 1))], axis=-1)
        flat = joint.reshape(-1, joint.shape[-1])
        features = self.energies.context(flat, jnp.zeros((flat.shape[0],), jnp.int32))
        return features.reshape(*joint.shape[:-1], *features.shape[-2:])

    def factor_energies(self, z_next, actions, mask, phase, kappa, z):
        """``E_k(z'^k, summary(z, a, φ, κ), φ, κ)`` for matching rows: ``[N, K]`` (Eq. 6.4)."""
        m, frac = self.phase_embedding(phase), self._kappa_frac(kappa)
        summary, _ = self.summary(z, actions, mask, m, frac)
        return self.energies.combine(self._head_context(summary, m, frac), self.energies.next_state(z_next))

    def terms(self, z, actions, mask, phase, kappa, z_next, candidates):
        """Energies of both InfoNCE losses plus the regularisers' predictions.

        Returns:
            fwd: ``[N, M]``, ``E(z^n, a^c, z'^c)`` for ``c = candidates[n, m]`` (Eq. 6.5);
            inv: ``[N, M]``, ``E(z^n, a^c, z'^n)`` (Eq. 6.6); column 0 is the positive in both;
            subgoal: ``[N, D]`` the predicted displacement ``ĝ``;
            recon: ``[N, T, d_a]`` the decoded action sequence.
        """
        actions, mask = jnp.asarray(actions), jnp.asarray(mask)
        m, frac = self.phase_embedding(phase), self._kappa_frac(kappa)
        keys, values = self.summary.action_features(actions)                      # [N, T, H, d]
        summaries, subgoal, _ = self.summary.summarise(z, m, frac, keys[candidates], values[candidates],
                                                       mask[candidates])           # [N, M, S]
        features = self._head_context(summaries, m[:, None], frac[:, None])        # [N, M, K, W]
        next_features = self.energies.next_state(z_next)                           # [N, K, W]
        fwd = self.energies.combine(features, next_features[candidates]).sum(-1)
        inv = self.energies.combine(features, next_features[:, None]).sum(-1)
        recon = self.decoder(jnp.concatenate([summaries[:, 0], z], axis=-1))
        return fwd, inv, subgoal, recon.reshape(actions.shape)

    def __call__(self, obs, actions, mask, phase, kappa, next_obs):
        z, z_next = self.encode(obs), self.encode(next_obs)
        return self.terms(z, actions, mask, phase, kappa, z_next, candidate_index(None, z.shape[0], None))


def nms_losses(fwd, inv, subgoal, recon, *, z, z_next, actions, mask) -> dict[str, jax.Array]:
    """The four NMS-ACF losses (module docstring) from :meth:`NMSACFModel.terms`'s arrays.

    Args:
        fwd, inv: ``[N, M]`` with the positive in column 0.
        subgoal: ``[N, D]``; recon: ``[N, T, d_a]``.
        z, z_next: ``[N, D]`` latents (the subgoal target ``sg(z_next − z)``).
        actions: ``[N, T, d_a]``; mask: ``[N, T]``.

    Returns:
        ``{"fwd", "inv", "decoder", "subgoal"}``, scalars averaged over the batch.
    """
    if jnp.ndim(fwd) != 2 or jnp.shape(inv) != jnp.shape(fwd):
        raise ValueError(f"fwd and inv must both be [N, M] energies; got shapes {jnp.shape(fwd)} and {jnp.shape(inv)}")
    labels = jnp.zeros(fwd.shape[0], jnp.int32)
    target = jax.lax.stop_gradient(z_next - z)
    weights = mask.astype(jnp.float32)
    decoder = (jnp.square(recon - actions).mean(-1) * weights).sum(-1) / jnp.maximum(weights.sum(-1), 1.0)
    return {"fwd": optax.softmax_cross_entropy_with_integer_labels(fwd, labels).mean(),
            "inv": optax.softmax_cross_entropy_with_integer_labels(inv, labels).mean(),
            "decoder": decoder.mean(),
            "subgoal": jnp.square(subgoal - target).sum(-1).mean()}


def segment_batch(obs, actions, next_obs, *, phase=None, kappa=None, mask=None,
                  n_phases: int | None = None) -> dict[str, Any]:
    """Validate segments and pack them as the dict :func:`nms_acf`'s loss reads.

    Args:
        obs, next_obs: ``[M, d_x]``; actions: ``[M, T, d_a]`` (``M, T, d_a >= 1``), all finite;
        phase: int ``[M]`` (default all 0), in ``[0, n_phases)`` when ``n_phases`` is given (the
            model's phase embedding has ``n_phases`` rows: a larger label would read NaN);
        kappa: int ``[M]`` real lengths in ``[1, T]`` (default ``T``);
        mask: ``[M, T]`` weights in ``[0, 1]`` (default: ``1`` for the first ``kappa`` steps).

    Returns:
        ``{"obs", "action", "next_obs", "mask", "phase", "kappa"}`` (float32 / int32 arrays).

    Raises:
        ValueError: naming the argument that is not numeric, not finite, empty, of the wrong shape,
            or out of range (integer fields must have an integer dtype).
    """
    import numpy as np

    obs, next_obs, actions = (checks.finite(k, x, dtype=np.float32)
                              for k, x in (("obs", obs), ("next_obs", next_obs), ("actions", actions)))
    if obs.ndim != 2 or obs.shape != next_obs.shape or 0 in obs.shape:
        raise ValueError(f"obs and next_obs must both be [M, d_x] with M, d_x >= 1; got {obs.shape} and {next_obs.shape}")
    if actions.ndim != 3 or actions.shape[0] != obs.shape[0] or 0 in actions.shape:
        raise ValueError(f"actions must be [M, T, d_a] with M = {obs.shape[0]} and T, d_a >= 1; got {actions.shape}")
    m, t = actions.shape[:2]
    kappa = np.full(m, t, np.int32) if kappa is None else checks.as_index("kappa", kappa).astype(np.int32)
    phase = np.zeros(m, np.int32) if phase is None else checks.as_index("phase", phase, high=n_phases).astype(np.int32)
    if kappa.shape != (m,) or kappa.min() < 1 or kappa.max() > t:
        raise ValueError(f"kappa must be int [M] = [{m}] with values in [1, T = {t}]; got shape {kappa.shape}, "
                         f"values in [{kappa.min() if kappa.size else None}, {kappa.max() if kappa.size else None}]")
    if phase.shape != (m,):
        raise ValueError(f"phase must be int [M] = [{m}]; got shape {phase.shape}")
    if mask is None:
        mask = (np.arange(t)[None] < kappa[:, None]).astype(np.float32)
    mask = checks.finite("mask", mask, dtype=np.float32)
    if mask.shape != (m, t) or mask.min() < 0 or mask.max() > 1:
        raise ValueError(f"mask must be [M, T] = {(m, t)} with values in [0, 1]; got shape {mask.shape}")
    return {"obs": obs, "action": actions, "next_obs": next_obs, "mask": mask, "phase": phase, "kappa": kappa}


def _check_segments(batch, config: NMSACFConfig, obs_dim: int) -> int:
    """``N`` of a :func:`segment_batch` dict after checking its fields and shapes against the model
    (shapes are static, so this also runs while tracing under jit)."""
    fields = ("obs", "action", "next_obs", "mask", "phase", "kappa")
    missing = [k for k in fields if k not in batch] if isinstance(batch, dict) else []
    if missing:
        raise KeyError(f"NMS-ACF batch is missing fields {missing}; expected {fields} (see segment_batch)")
    shapes = {k: tuple(jnp.shape(batch_field(batch, k))) for k in fields}
    n = shapes["obs"][0] if shapes["obs"] else 0
    t, d_a = config.max_steps, config.action_dim
    want = {"obs": (n, obs_dim), "next_obs": (n, obs_dim), "action": (n, t, d_a), "mask": (n, t),
            "phase": (n,), "kappa": (n,)}
    for name, shape in want.items():
        if shapes[name] != shape:
            raise ValueError(f"NMS-ACF batch field {name} must have shape {shape} (obs_dim = {obs_dim}, "
                             f"max_steps = {t}, action_dim = {d_a}); got {shapes[name]}")
    return n


class NMSACF(NamedTuple):
    """NMS-ACF energies as pure functions.

    Attributes:
        config: the :class:`NMSACFConfig`; model: the flax module.
        init: ``init(key) -> params``.
        encode: ``encode(params, obs [N, d_x]) -> z [N, K * block]``.
        energy: ``energy(params, z_next, actions, mask, phase, kappa, z) -> [N, K]`` (Eq. 6.4).
        loss: ``loss(params, batch, key) -> (loss, aux)`` for :func:`actlib.train.fit`, ``batch`` a
            :func:`segment_batch` dict (or a minibatch of it).
    """

    config: NMSACFConfig
    model: NMSACFModel
    init: Any
    encode: Any
    energy: Any
    loss: Any


def nms_acf(config: NMSACFConfig, obs_dim: int) -> NMSACF:
    """Build NMS-ACF for ``[d_x]`` feature observations (e.g. the MLP-mixed cube states)."""
    obs_dim = checks.positive_int("obs_dim", obs_dim)
    model = NMSACFModel(config, obs_dim)
    t, d_a = config.max_steps, config.action_dim

    def init(key):
        obs = jnp.zeros((2, int(obs_dim)), jnp.float32)
        ints = jnp.zeros(2, jnp.int32)
        return model.init(key, obs, jnp.zeros((2, t, d_a)), jnp.ones((2, t)), ints, ints + 1, obs)

    def encode(params, obs):
        return model.apply(params, obs, method=NMSACFModel.encode)

    def energy(params, z_next, actions, mask, phase, kappa, z):
        return model.apply(params, z_next, actions, mask, phase, kappa, z, method=NMSACFModel.factor_energies)

    def loss(params, batch, key):
        n = _check_segments(batch, config, obs_dim)
        if n < 2:
            raise ValueError(f"NMS-ACF's InfoNCE needs at least 2 segments per batch; got {n}")
        z, actions, z_next, negatives_key = noisy_latent_pair(encode, params, batch, key, config.noise_std)
        actions = jnp.asarray(actions)
        mask, phase, kappa = (jnp.asarray(batch_field(batch, k)) for k in ("mask", "phase", "kappa"))
        candidates = candidate_index(negatives_key, z.shape[0], config.n_negatives)
        terms = model.apply(params, z, actions, mask, phase, kappa, z_next, candidates, method=NMSACFModel.terms)
        parts = nms_losses(*terms, z=z, z_next=z_next, actions=actions, mask=mask)
        total = (config.lambda_fwd * parts["fwd"] + config.lambda_inv * parts["inv"]
                 + config.lambda_decoder * parts["decoder"] + config.lambda_subgoal * parts["subgoal"])
        return total, parts

    return NMSACF(config, model, init, encode, energy, loss)


def score_signals(method: NMSACF, params, batch, *, chunk_size: int = 1024) -> SparsitySignals:
    """Nash-ACF's signals for continuous actions at the segments of ``batch`` (no noise).

    Returns a :class:`actlib.methods.nash_acf.SparsitySignals` with
    ``cross_hessian[n] = ∂²E / ∂z'∂z`` ``[N, D, D]`` (Eq. 4.23) and ``score_difference[n] =
    (J_ψ^a)^T`` ``[N, d_a, D]``, the action-Jacobian of the score ``ψ = ∇_{z'} E`` with respect to
    the initial action ``a_t`` (Eq. 6.3), transposed so that :func:`actlib.methods.nash_acf.pull_back`
    moves it like the discrete score differences (row i of the pulled-back ``Δ``: factor i's
    response to each action dimension).
    """
    chunk_size = checks.positive_int("chunk_size", chunk_size)
    if _check_segments(batch, method.config, method.model.obs_dim) < 1:
        raise ValueError("score_signals needs at least one segment; got an empty batch")
    z = method.encode(params, jnp.asarray(batch_field(batch, "obs")))
    z_next = method.encode(params, jnp.asarray(batch_field(batch, "next_obs")))
    actions, mask, phase, kappa = (jnp.asarray(batch_field(batch, k)) for k in ("action", "mask", "phase", "kappa"))

    def total(z_next_row, first_action, z_row, rest, mask_row, phase_row, kappa_row):
        seq = rest.at[0].set(first_action)
        return method.energy(params, z_next_row[None], seq[None], mask_row[None], phase_row[None],
                             kappa_row[None], z_row[None]).sum()

    score = jax.grad(total, argnums=0)

    def one(z_row, actions_row, z_next_row, mask_row, phase_row, kappa_row):
        args = (z_next_row, actions_row[0], z_row, actions_row, mask_row, phase_row, kappa_row)
        hessian = jax.jacfwd(score, argnums=2)(*args)                   # [D, D]: ∂ψ_i / ∂z_j
        jac_action = jax.jacfwd(score, argnums=1)(*args)                # [D, d_a]: Eq. 6.3
        return hessian, jac_action.T

    batched = jax.jit(jax.vmap(one))
    parts = [batched(z[i:i + chunk_size], actions[i:i + chunk_size], z_next[i:i + chunk_size],
                     mask[i:i + chunk_size], phase[i:i + chunk_size], kappa[i:i + chunk_size])
             for i in range(0, z.shape[0], chunk_size)]
    return SparsitySignals(z, z_next, jnp.concatenate([p[0] for p in parts]), jnp.concatenate([p[1] for p in parts]))
