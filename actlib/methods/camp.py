"""CAMP — Contrastive Abstract Model for Planning (thesis Chapter 5, §5.3.1).

CAMP learns an abstraction ``z = f_φ(s)`` of the ground observation and an abstract model
``M̂ = (T̂, R̂, Î, κ̂)`` over it from a dataset of option executions
``(s_t, o_t, r^γ_t, s_{t+1}, κ_t, I_t)``. For a minibatch of N executions, with noisy latents
``z̃ = f_φ(s) + σ ε`` and ``z̃' = f_φ(s') + σ ε'`` (the Gaussian smoothing of Appendix B.0.1, which
TPC also uses), the loss is

    L = λ_info L_info + λ_I L_I + λ_T L_T + λ_R L_R + λ_κ L_κ,        all λ = 1 (§5.3.1)

* ``L_info = −MI(Z'; Z, O) − MI(S'; Z')`` (§5.3.1, the decomposition of Eq. 5.3 derived in
  Appendix B.0.1), each MI estimated by InfoNCE with in-batch negatives (Oord et al. 2018):

  - ``MI(Z'; Z, O)``, *temporal critic*: the transition model's own log-density,
    ``c_T(i, j) = log T̂(z̃'_j | z̃_i, o_i)`` (a diagonal Gaussian). Row i scores its true next
    latent against the other N − 1 next latents of the batch,
    ``InfoNCE_T = 1/N Σ_i log softmax_j c_T(i, j)|_{j=i}``;
  - ``MI(S'; Z')``, *grounding critic*: the log-density of the smoothing channel
    ``p(z̃' | s') = N(z̃'; f_φ(s'), σ² I)``, i.e. ``c_G(i, j) = −‖z̃'_i − f_φ(s'_j)‖² / (2σ²)``.
    It can only be maximised by keeping different ground states apart in ``Z`` (no collapse).

  ``InfoNCE + log N`` lower-bounds each MI; the loss uses the InfoNCE values (the constant
  ``log N`` has no gradient) and ``aux`` reports the bounds ``mi_*`` with ``log N`` added.
* ``L_I = −log Î(I_t | f_φ(s_t))``: one logit per option (``I_θ(z) → n_options`` logits), a
  class-weighted binary cross-entropy: positives and negatives of option o are weighted by
  ``1 / (2 p_o)`` and ``1 / (2 (1 − p_o))``, ``p_o`` the fraction of the batch where o is
  executable, so rare classes count as much as frequent ones ("weighted negative log-likelihood",
  §5.3.1). The gradient reaches ``f_φ`` (the MI(I; Z) term of Eq. 5.3).
* ``L_T = −log T̂(f_φ(s_{t+1}) | f_φ(s_t), o_t)``: Gaussian NLL of the noisy next latent.
* ``L_R = (R̂(z_{t−1}, o_{t−1}, z_t, o_t) − r^γ_t)²`` and ``L_κ = (κ̂(·) − κ_t)²`` with ``f_φ``
  fixed (stop-gradient on the latents): the reward and duration of executing ``o_t`` from the
  abstract state ``s̄_t = (z_{t−1}, o_{t−1}, z_t)``. The first execution of an episode has no
  predecessor; its tuple uses the special values ``(z_⊥, o_⊥)`` of §5.2.2 (``z_⊥ = 0`` and a
  dedicated one-hot slot ``o_⊥ = n_options``).

Training everything in one :func:`actlib.train.fit` call is the same as the thesis's two stages
for the reward/duration heads (their gradient never reaches ``f_φ``); the heads simply see the
encoder as it evolves.

Batches are dicts (see :func:`camp_batches`) with ``obs, next_obs, prev_obs [N, *obs_shape]``,
``option, prev_option int32 [N]``, ``has_prev bool [N]``, ``initiation bool [N, n_options]``,
``reward float32 [N]`` (``r^γ``), ``duration float32 [N]`` (``κ``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from actlib import checks
from actlib.methods._config import check_config_numbers
from actlib.nn import make_encoder
from actlib.nn.encoders import ENCODER_KINDS

__all__ = ["CAMPConfig", "CAMP", "CAMPModel", "camp", "camp_batches", "info_nce",
           "weighted_bce", "gaussian_log_density_matrix", "previous_index", "CAMP_BATCH_FIELDS"]

CAMP_BATCH_FIELDS = ("obs", "next_obs", "prev_obs", "option", "prev_option", "has_prev",
                     "initiation", "reward", "duration")


@dataclasses.dataclass(frozen=True)
class CAMPConfig:
    """Settings of CAMP. Loss weights default to the thesis's (all 1, §5.3.1).

    Attributes:
        latent_dim: d_z. Pinball: 4 (the ground state is 4-D); Antmaze: deliberately larger than
            needed (§5.4.1 over-parameterises it to show that unused capacity is abstracted away).
        n_options: |O|.
        noise_std: σ of the Gaussian smoothing of z (Appendix B.0.1); also the grounding critic's
            bandwidth. With the bounded (tanh) encoder, latents live in [-1, 1].
        encoder: ``"cnn"`` for pixels (Pinball), ``"mlp"`` for state vectors (Antmaze).
        encoder_hidden: dense widths of the encoder (after the convolutions for ``"cnn"``).
        cnn_channels, cnn_strides: convolution stack of the CNN encoder.
        model_hidden: hidden widths of every model head (T̂, Î, R̂, κ̂).
        min_log_std: floor of T̂'s log standard deviation (keeps the NLL bounded).
        lambda_info, lambda_init, lambda_T, lambda_R, lambda_kappa: loss weights.
    """

    latent_dim: int = 4
    n_options: int = 4
    noise_std: float = 0.1
    encoder: str = "cnn"
    encoder_hidden: Sequence[int] = (256,)
    cnn_channels: Sequence[int] = (16, 32, 32)
    cnn_strides: Sequence[int] = (2, 2, 2)
    model_hidden: Sequence[int] = (128, 128)
    min_log_std: float = -4.0
    lambda_info: float = 1.0
    lambda_init: float = 1.0
    lambda_T: float = 1.0
    lambda_R: float = 1.0
    lambda_kappa: float = 1.0

    def __post_init__(self):
        check_config_numbers(self, sizes=('latent_dim', 'encoder_hidden', 'cnn_channels', 'cnn_strides', 'model_hidden'),
                             widths=('latent_dim', 'encoder_hidden', 'cnn_channels', 'model_hidden'))
        checks.positive_int("latent_dim", self.latent_dim)
        checks.positive_int("n_options", self.n_options)
        checks.positive("noise_std", self.noise_std)  # the grounding critic's bandwidth
        checks.one_of("encoder", self.encoder, ENCODER_KINDS)
        for name in ("lambda_info", "lambda_init", "lambda_T", "lambda_R", "lambda_kappa"):
            checks.non_negative(name, getattr(self, name))


class _MLP(nn.Module):
    """ReLU MLP ``[N, d_in] -> [N, out]``."""

    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x):
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(self.out)(x)


class CAMPModel(nn.Module):
    """Encoder f_φ and the heads T̂ (Gaussian mean, log std), Î (logits), R̂ and κ̂."""

    config: CAMPConfig
    obs_shape: tuple[int, ...]
    input_mean: Any = None

    def setup(self):
        c = self.config
        kwargs = dict(hidden=tuple(c.encoder_hidden), input_mean=self.input_mean)
        if c.encoder == "cnn":
            kwargs.update(channels=tuple(c.cnn_channels), strides=tuple(c.cnn_strides))
        shape = self.obs_shape + (1,) if len(self.obs_shape) == 2 else self.obs_shape  # [H, W] -> [H, W, 1]
        self.encoder = make_encoder(shape, c.latent_dim, kind=c.encoder, **kwargs)
        hidden = tuple(c.model_hidden)
        self.transition_head = _MLP(hidden, 2 * c.latent_dim)
        self.initiation_head = _MLP(hidden, c.n_options)
        self.reward_head = _MLP(hidden, 1)
        self.duration_head = _MLP(hidden, 1)

    def encode(self, obs):
        """``[N, *obs_shape] -> z [N, d_z]`` in [-1, 1] (grayscale ``[N, H, W]`` gets a channel axis)."""
        return self.encoder(obs[..., None] if len(self.obs_shape) == 2 else obs)

    def transition(self, z, option):
        """T̂(· | z, o): ``(mean [N, d_z], log_std [N, d_z])``; the mean is a residual ``z + Δ``."""
        c = self.config
        out = self.transition_head(jnp.concatenate([z, jax.nn.one_hot(option, c.n_options)], -1))
        delta, log_std = jnp.split(out, 2, axis=-1)
        return z + delta, jnp.maximum(log_std, c.min_log_std)

    def initiation_logits(self, z):
        """Î(z): ``[N, n_options]`` logits of "option o is executable at z"."""
        return self.initiation_head(z)

    def reward_duration(self, z_prev, option_prev, z, option):
        """``(R̂ [N], κ̂ [N])`` of executing ``option`` from ``s̄ = (z_prev, option_prev, z)``.

        ``option_prev`` may be ``n_options`` (o_⊥, no predecessor).
        """
        c = self.config
        h = jnp.concatenate([z_prev, jax.nn.one_hot(option_prev, c.n_options + 1), z,
                             jax.nn.one_hot(option, c.n_options)], -1)
        return self.reward_head(h)[:, 0], self.duration_head(h)[:, 0]

    def __call__(self, obs, option):
        z = self.encode(obs)
        self.transition(z, option)
        self.initiation_logits(z)
        return self.reward_duration(z, jnp.full_like(option, self.config.n_options), z, option)


def gaussian_log_density_matrix(x, mean, log_std):
    """``M[i, j] = log N(x_j; mean_i, diag(exp(log_std_i))²)``.

    Args:
        x: ``[N, d]`` points; mean, log_std: ``[N, d]`` one Gaussian per row.

    Returns:
        ``[N, N]`` log-densities (row i: Gaussian i evaluated at every point).
    """
    if jnp.ndim(x) != 2 or jnp.shape(mean) != jnp.shape(x) or jnp.shape(log_std) != jnp.shape(x):
        raise ValueError(f"x, mean and log_std must all be [N, d]; got shapes {jnp.shape(x)}, "
                         f"{jnp.shape(mean)} and {jnp.shape(log_std)}")
    inv_var = jnp.exp(-2.0 * log_std)                                    # [N, d]
    sq = (x[None, :, :] - mean[:, None, :]) ** 2                          # [N, N, d]
    return (-0.5 * (sq * inv_var[:, None, :]).sum(-1) - log_std.sum(-1)[:, None]
            - 0.5 * x.shape[-1] * math.log(2 * math.pi))


def info_nce(scores):
    """InfoNCE with in-batch negatives: ``1/N Σ_i log softmax_j scores[i, j] |_{j=i}``.

    ``scores[i, j]`` is a critic's value for the pair (context i, target j); the diagonal holds
    the true pairs. ``info_nce + log N`` is a lower bound on the mutual information.
    """
    shape = jnp.shape(scores)
    if len(shape) != 2 or shape[0] != shape[1] or shape[0] == 0:
        raise ValueError(f"scores must be a square [N, N] critic matrix with N >= 1; got shape {shape}")
    return jnp.mean(jnp.diagonal(jax.nn.log_softmax(scores, axis=1)))


def weighted_bce(logits, labels):
    """Class-weighted binary cross-entropy of the initiation classifier (``L_I``, §5.3.1).

    Args:
        logits: ``[N, n_options]``; labels: ``bool [N, n_options]``.

    Returns:
        scalar ``mean_o [ Σ_n w_no · BCE_no ] / N`` with ``w = 1/(2 p_o)`` for positives and
        ``1/(2 (1 − p_o))`` for negatives, ``p_o`` the batch's positive rate clipped to
        ``[1/N, 1 − 1/N]`` (treated as a constant).
    """
    if jnp.ndim(logits) != 2 or jnp.shape(labels) != jnp.shape(logits):
        raise ValueError(f"logits and labels must both be [N, n_options]; got shapes {jnp.shape(logits)} "
                         f"and {jnp.shape(labels)}")
    y = labels.astype(jnp.float32)
    n = y.shape[0]
    p = jax.lax.stop_gradient(jnp.clip(y.mean(0), 1.0 / n, 1.0 - 1.0 / n))
    weight = y / (2 * p) + (1 - y) / (2 * (1 - p))
    bce = jax.nn.softplus(logits) - y * logits                           # −log σ(±logit)
    return jnp.mean(jnp.mean(weight * bce, axis=0))


class CAMP(NamedTuple):
    """CAMP as pure functions.

    Attributes:
        config: the :class:`CAMPConfig`.
        model: the flax module.
        init: ``init(key) -> params``.
        encode: ``encode(params, obs [N, ...]) -> z [N, d_z]`` (no noise).
        transition: ``transition(params, z, option) -> (mean, log_std)`` of T̂.
        initiation: ``initiation(params, z) -> probabilities [N, n_options]`` of Î.
        reward_duration: ``reward_duration(params, z_prev, option_prev, z, option) -> (R̂, κ̂)``.
        loss: ``loss(params, batch, key) -> (L, aux)``; ``aux`` holds every term and the MI bounds.
            It checks the batch's fields and shapes (also under jit); the values (finite, options in
            range) are checked once, by :func:`camp_batches`.
    """

    config: CAMPConfig
    model: CAMPModel
    init: Any
    encode: Any
    transition: Any
    initiation: Any
    reward_duration: Any
    loss: Any


def camp(config: CAMPConfig, obs_shape: Sequence[int], *, input_mean=None) -> CAMP:
    """Build CAMP for observations of shape ``obs_shape``: ``[d_s]`` states (``encoder="mlp"``) or
    ``[H, W]`` / ``[H, W, C]`` pixels. ``input_mean`` (same shape) is subtracted inside the encoder."""
    if isinstance(obs_shape, str | bytes) or not hasattr(obs_shape, "__len__") or not 1 <= len(obs_shape) <= 3:
        raise ValueError(f"obs_shape must be a sequence of 1 to 3 positive ints ([d_s], [H, W] or [H, W, C]); "
                         f"got {obs_shape!r}")
    obs_shape = tuple(checks.positive_int(f"obs_shape[{i}]", d) for i, d in enumerate(obs_shape))
    if input_mean is not None:
        input_mean = checks.finite("input_mean", input_mean, dtype=np.float32)
        if input_mean.size != math.prod(obs_shape):
            raise ValueError(f"input_mean must have the observation shape {obs_shape} (or be its flattening); "
                             f"got shape {input_mean.shape}")
    model = CAMPModel(config, obs_shape, input_mean)
    c = config

    def check_batch(batch):
        """The batch's fields and shapes (static, so this also runs while tracing under jit)."""
        missing = [k for k in CAMP_BATCH_FIELDS if k not in batch]
        if missing:
            raise KeyError(f"CAMP batch is missing fields {missing}; expected {CAMP_BATCH_FIELDS} (see camp_batches)")
        if jnp.ndim(batch["option"]) != 1:
            raise ValueError(f"CAMP batch field option must be int [N]; got shape {jnp.shape(batch['option'])}")
        n = jnp.shape(batch["option"])[0]
        want = {"obs": (n, *obs_shape), "next_obs": (n, *obs_shape), "prev_obs": (n, *obs_shape),
                "prev_option": (n,), "has_prev": (n,), "reward": (n,), "duration": (n,),
                "initiation": (n, c.n_options)}
        for name, shape in want.items():
            if tuple(jnp.shape(batch[name])) != shape:
                raise ValueError(f"CAMP batch field {name} must have shape {shape} (N = {n} from option); got "
                                 f"{tuple(jnp.shape(batch[name]))}")
        if n < 2:
            raise ValueError(f"CAMP's InfoNCE needs at least 2 samples per batch; got {n}")

    def init(key):
        return model.init(key, jnp.zeros((2, *obs_shape), jnp.float32), jnp.zeros(2, jnp.int32))

    def encode(params, obs):
        if tuple(jnp.shape(obs)[1:]) != obs_shape:
            raise ValueError(f"obs must be [N, {', '.join(map(str, obs_shape))}]; got shape {tuple(jnp.shape(obs))}")
        return model.apply(params, obs, method=CAMPModel.encode)

    def transition(params, z, option):
        return model.apply(params, z, option, method=CAMPModel.transition)

    def initiation(params, z):
        return jax.nn.sigmoid(model.apply(params, z, method=CAMPModel.initiation_logits))

    def reward_duration(params, z_prev, option_prev, z, option):
        return model.apply(params, z_prev, option_prev, z, option, method=CAMPModel.reward_duration)

    def loss(params, batch, key):
        check_batch(batch)
        n = batch["option"].shape[0]
        k1, k2 = jax.random.split(key)
        z = encode(params, batch["obs"])
        z_next = encode(params, batch["next_obs"])
        z_tilde = z + c.noise_std * jax.random.normal(k1, z.shape)
        z_next_tilde = z_next + c.noise_std * jax.random.normal(k2, z_next.shape)

        mean, log_std = transition(params, z_tilde, batch["option"])
        c_t = gaussian_log_density_matrix(z_next_tilde, mean, log_std)  # [N, N] temporal critic
        c_g = -((z_next_tilde[:, None, :] - z_next[None, :, :]) ** 2).sum(-1) / (2 * c.noise_std ** 2)
        nce_t, nce_g = info_nce(c_t), info_nce(c_g)
        l_info = -(nce_t + nce_g)
        l_t = -jnp.mean(jnp.diagonal(c_t))

        logits = model.apply(params, z, method=CAMPModel.initiation_logits)
        l_init = weighted_bce(logits, batch["initiation"])

        # Reward and duration with f_φ fixed, on s̄_t = (z_{t-1}, o_{t-1}, z_t) (z_⊥ = 0, o_⊥ = n_options).
        has_prev = batch["has_prev"]
        z_prev = jnp.where(has_prev[:, None], encode(params, batch["prev_obs"]), 0.0)
        option_prev = jnp.where(has_prev, batch["prev_option"], c.n_options)
        r_hat, k_hat = reward_duration(params, jax.lax.stop_gradient(z_prev), option_prev,
                                       jax.lax.stop_gradient(z), batch["option"])
        l_r = jnp.mean((r_hat - batch["reward"]) ** 2)
        l_k = jnp.mean((k_hat - batch["duration"]) ** 2)

        total = (c.lambda_info * l_info + c.lambda_init * l_init + c.lambda_T * l_t
                 + c.lambda_R * l_r + c.lambda_kappa * l_k)
        init_acc = jnp.mean((logits > 0) == batch["initiation"])
        aux = {"info": l_info, "mi_transition": nce_t + math.log(n), "mi_grounding": nce_g + math.log(n),
               "initiation": l_init, "initiation_accuracy": init_acc, "transition": l_t,
               "reward": l_r, "duration": l_k}
        return total, aux

    return CAMP(config, model, init, encode, transition, initiation, reward_duration, loss)


def previous_index(episode) -> tuple[np.ndarray, np.ndarray]:
    """Predecessor of every option execution in a time-ordered dataset.

    Args:
        episode: ``int [N]`` episode id per execution, consecutive executions of an episode
            stored in order.

    Returns:
        ``(prev int64 [N], has_prev bool [N])``: ``prev[t] = t − 1`` where execution ``t − 1``
        belongs to the same episode, else ``t`` (and ``has_prev[t] = False``).
    """
    episode = checks.as_index("episode", episode)
    if episode.ndim != 1 or episode.size == 0:
        raise ValueError(f"episode must be a non-empty int [N] array; got shape {episode.shape}")
    has_prev = np.zeros(episode.shape[0], bool)
    has_prev[1:] = episode[1:] == episode[:-1]
    index = np.arange(episode.shape[0])
    return np.where(has_prev, index - 1, index), has_prev


def _field(data, name):
    value = data[name] if isinstance(data, dict) else getattr(data, name, None)
    if value is None:
        raise KeyError(f"option dataset has no field {name!r} (expected an OptionTransitions or a dict)")
    return np.asarray(value)


def camp_batches(data) -> dict[str, np.ndarray]:
    """The training arrays of :func:`camp` from an option dataset.

    Args:
        data: an :class:`actlib.envs.options.OptionTransitions` (or a dict with the same fields:
            ``obs, next_obs, option, reward, duration, initiation, episode``), time-ordered within
            each episode.

    Returns:
        a dict of ``[N, ...]`` arrays with the fields :data:`CAMP_BATCH_FIELDS`.

    Raises:
        KeyError: a missing field. ValueError: a field that is not numeric, not finite, of the
            wrong shape or length, an option outside ``[0, n_options)`` (``n_options`` is the width
            of ``initiation``), an initiation entry other than 0/1, or a duration below 1.
    """
    obs, next_obs = (checks.finite(k, _field(data, k), dtype=np.float32) for k in ("obs", "next_obs"))
    initiation = checks.finite("initiation", _field(data, "initiation"))
    if initiation.ndim != 2 or initiation.shape[1] == 0 or not np.isin(initiation, (0, 1)).all():
        raise ValueError(f"initiation must be a bool [N, n_options] array (0/1 entries); got shape "
                         f"{initiation.shape}")
    option = checks.as_index("option", _field(data, "option"), high=initiation.shape[1]).astype(np.int32)
    reward, duration = (checks.finite(k, _field(data, k), dtype=np.float32) for k in ("reward", "duration"))
    episode = _field(data, "episode")
    n = option.shape[0] if option.ndim == 1 else -1
    shapes = {"obs": obs.shape[:1], "next_obs": next_obs.shape[:1], "initiation": initiation.shape[:1],
              "option": option.shape, "reward": reward.shape, "duration": duration.shape, "episode": np.shape(episode)}
    if obs.ndim < 2 or obs.shape != next_obs.shape or any(s != (n,) for s in shapes.values()):
        raise ValueError(f"option data fields must share N (obs and next_obs [N, ...] of one shape, the others [N]); "
                         f"got obs {obs.shape}, next_obs {next_obs.shape}, "
                         + ", ".join(f"{k} {np.shape(_field(data, k))}" for k in shapes if k not in ("obs", "next_obs")))
    if duration.size and duration.min() < 1:
        raise ValueError(f"duration (kappa) must be >= 1; got minimum {duration.min()}")
    prev, has_prev = previous_index(episode)
    return {"obs": obs, "next_obs": next_obs, "prev_obs": obs[prev], "option": option, "prev_option": option[prev],
            "has_prev": has_prev, "initiation": initiation.astype(bool), "reward": reward, "duration": duration}
