"""PyTorch counterparts of two baselines, timed beside ours by ``python -m actlib.bench --only peers``.

The DMS authors' ILCM-VAE (slachapelle/disentanglement_via_mechanism_sparsity) and Markov State
Abstractions' FeatureNet (camall3n/markov-state-abstractions) are PyTorch models, trained one
eager step at a time. To compare frameworks rather than models, this module builds in PyTorch the
very networks and losses of :mod:`actlib.methods.dms` and :mod:`actlib.methods.markov` (written
from our definitions, not copied from theirs: same widths, same losses, AdamW at the same learning
rate) and times one training step on one thread, at the sizes of :data:`PEER_CASES`.
:func:`parameter_count` lets a test check that both sides train the same number of parameters.

Needs the optional ``peers`` extra (CPU PyTorch); nothing else in the library imports it.
"""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple

import numpy as np

try:
    import torch
    from torch import nn
except ImportError as error:  # pragma: no cover - exercised only without the extra
    raise ImportError("the peers benchmark needs PyTorch, an optional extra: pip install 'actlib[peers]' "
                      "(CPU wheels: --index-url https://download.pytorch.org/whl/cpu)") from error

__all__ = ["PEER_CASES", "PeerCase", "TorchDMS", "TorchMarkov", "parameter_count", "peer_step_seconds"]


class PeerCase(NamedTuple):
    """One row of the peers table: a method at one size.

    ``obs_shape`` is ``(d_x,)`` for features or ``(H, W, C)`` uint8 pixels; ``config`` holds the
    overrides of the method's config (widths), the same on both sides."""

    label: str
    method: str            # "dms" or "markov"
    obs_shape: tuple[int, ...]
    n_factors: int
    n_actions: int
    batch_size: int
    config: dict[str, Any]


#: The sizes the issue's table compares: DMS at our full toy-DBN cell and at the authors' defaults
#: (x 20, z 10, batch 1024, six hidden layers of 512 in every network), Markov on Grid2D and Taxi.
PEER_CASES = (
    PeerCase("DMS, our full mode (toy DBN: x 16, K 4, batch 128, 2x256)", "dms", (16,), 4, 5, 128, {}),
    PeerCase("DMS, the authors' defaults (x 20, z 10, batch 1024, 6x512)", "dms", (20,), 10, 11, 1024,
             {"encoder_hidden": (512,) * 6, "decoder_hidden": (512,) * 6, "transition_hidden": (512,) * 6}),
    PeerCase("Markov, Grid2D (18x18 pixels, batch 128)", "markov", (18, 18, 1), 2, 5, 128, {}),
    PeerCase("Markov, Taxi (48x48x3 pixels, batch 128)", "markov", (48, 48, 3), 6, 6, 128, {}),
)


def _mlp(d_in: int, hidden, d_out: int) -> nn.Sequential:
    """Dense layers with ReLU between them and a linear output (as flax's ``Dense`` stacks)."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(d_in, width), nn.ReLU()]
        d_in = width
    return nn.Sequential(*layers, nn.Linear(d_in, d_out))


class _StackedMLP(nn.Module):
    """K independent MLPs on ``[N, K, d_in]`` (one batched matmul per layer), as
    :class:`actlib.nn.StackedMLP`."""

    def __init__(self, n_nets: int, d_in: int, features):
        super().__init__()
        self.kernels, self.biases = nn.ParameterList(), nn.ParameterList()
        for width in features:
            self.kernels.append(nn.Parameter(torch.randn(n_nets, d_in, width) / math.sqrt(d_in)))
            self.biases.append(nn.Parameter(torch.zeros(n_nets, 1, width)))
            d_in = width

    def forward(self, x):                       # [N, K, d_in] -> [N, K, out]
        h = x.transpose(0, 1)                   # [K, N, d_in]
        for depth, (kernel, bias) in enumerate(zip(self.kernels, self.biases, strict=True)):
            h = torch.baddbmm(bias, h, kernel)
            if depth < len(self.kernels) - 1:
                h = torch.relu(h)
        return h.transpose(0, 1)


def _diag_gaussian_kl(mean_q, logvar_q, mean_p=0.0, logvar_p=0.0):
    """As :func:`actlib.methods.vae.diag_gaussian_kl`."""
    logvar_p = torch.as_tensor(logvar_p)
    return 0.5 * (logvar_p - logvar_q + (logvar_q.exp() + (mean_q - mean_p) ** 2) * torch.exp(-logvar_p) - 1).sum(-1)


class TorchDMS(nn.Module):
    """DMS on features (:mod:`actlib.methods.dms` with a Gaussian likelihood and MLP decoder):
    the negative ELBO of the two-step sequence with Gumbel-sigmoid masks, plus the edge penalty."""

    def __init__(self, d_x: int, k: int, n_actions: int, encoder_hidden=(256, 256), decoder_hidden=(256, 256),
                 transition_hidden=(64, 64), lambda_z: float = 0.1, lambda_a: float = 0.1):
        super().__init__()
        self.k, self.n_actions, self.lambdas = k, n_actions, (lambda_z, lambda_a)
        self.encoder = _mlp(d_x, encoder_hidden, 2 * k)
        self.decoder = _mlp(k, decoder_hidden, d_x)
        self.obs_log_std = nn.Parameter(torch.zeros(d_x))
        self.transition = _StackedMLP(k, k + n_actions, (*transition_hidden, 1))
        self.graph_z_logits = nn.Parameter(torch.full((k, k), 2.0))
        self.graph_a_logits = nn.Parameter(torch.full((k, n_actions), 2.0))
        self.prior_logvar = nn.Parameter(torch.full((k,), 2 * math.log(0.1)))

    def _mask(self, logits, n):
        u = torch.rand(n, *logits.shape).clamp(1e-6, 1 - 1e-6)
        return torch.sigmoid(logits + u.log() - torch.log1p(-u))

    def loss(self, obs, actions, next_obs):
        n = obs.shape[0]
        x = torch.cat([obs, next_obs])
        mean, logvar = self.encoder(x).chunk(2, dim=-1)
        z = mean + torch.exp(0.5 * logvar) * torch.randn_like(mean)
        log_std = self.obs_log_std
        nll = (0.5 * ((x - self.decoder(z)) * torch.exp(-log_std)) ** 2 + log_std + 0.5 * math.log(2 * math.pi)).sum(-1)
        recon = nll.reshape(2, n).sum(0).mean()
        mask_z, mask_a = self._mask(self.graph_z_logits, n), self._mask(self.graph_a_logits, n)
        onehot = nn.functional.one_hot(actions, self.n_actions).float()
        inputs = torch.cat([mask_z * z[:n, None, :], mask_a * onehot[:, None, :]], dim=-1)
        prior_mean = self.transition(inputs)[..., 0]
        kl = _diag_gaussian_kl(mean[:n], logvar[:n]).mean()
        kl = kl + _diag_gaussian_kl(mean[n:], logvar[n:], prior_mean, self.prior_logvar).mean()
        sparsity = (self.lambdas[0] * torch.sigmoid(self.graph_z_logits).sum()
                    + self.lambdas[1] * torch.sigmoid(self.graph_a_logits).sum())
        return recon + kl + sparsity


class TorchMarkov(nn.Module):
    """Markov State Abstractions on pixels (:mod:`actlib.methods.markov`): the MLP encoder on
    flattened, centred pixels with a ``tanh`` latent, the inverse model and the ratio
    discriminator on ``[z, z']``, one negative per transition, and the smoothness term."""

    def __init__(self, obs_shape, k: int, n_actions: int, input_mean, encoder_hidden=(256, 256),
                 inverse_hidden=(64,), discriminator_hidden=(64,), max_dz: float = 0.1):
        super().__init__()
        d_x = int(np.prod(obs_shape))
        self.register_buffer("input_mean", torch.as_tensor(np.asarray(input_mean, np.float32)))
        self.encoder = _mlp(d_x, encoder_hidden, k)
        self.inverse = _mlp(2 * k, inverse_hidden, n_actions)
        self.discriminator = _mlp(2 * k, discriminator_hidden, 1)
        self.max_dz = max_dz

    def encode(self, obs):
        return torch.tanh(self.encoder(obs.reshape(obs.shape[0], -1).float() / 255.0 - self.input_mean))

    def loss(self, obs, actions, next_obs):
        z, z_next = self.encode(obs), self.encode(next_obs)
        n = z.shape[0]
        others = (torch.arange(n) + torch.randint(1, n, (n,))) % n
        inv = nn.functional.cross_entropy(self.inverse(torch.cat([z, z_next], -1)), actions)
        logits = torch.cat([self.discriminator(torch.cat([z, z_next], -1)),
                            self.discriminator(torch.cat([z, z_next[others]], -1))])[:, 0]
        labels = torch.cat([torch.ones(n), torch.zeros(n)])
        ratio = nn.functional.binary_cross_entropy_with_logits(logits, labels)
        smooth = torch.relu((z_next - z).norm(dim=-1) - self.max_dz).pow(2).mean()
        return inv + ratio + smooth


def parameter_count(model: nn.Module) -> int:
    """Trainable parameters of a PyTorch model."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def build_peer(case: PeerCase, data: dict[str, np.ndarray]) -> nn.Module:
    """The PyTorch model of ``case`` (``data``: the arrays the JAX side trains on), initialised
    from seed 0."""
    torch.manual_seed(0)
    if case.method == "dms":
        return TorchDMS(case.obs_shape[0], case.n_factors, case.n_actions, **case.config)
    if case.method == "markov":
        flat = data["obs"].reshape(len(data["obs"]), -1)
        return TorchMarkov(case.obs_shape, case.n_factors, case.n_actions, flat.mean(0) / 255.0, **case.config)
    raise KeyError(f"case.method: unknown method {case.method!r}; known: 'dms', 'markov'")


def peer_step_seconds(model: nn.Module, data: dict[str, np.ndarray], batch_size: int, repeats: int,
                      iters: int = 5, learning_rate: float = 1e-3) -> float:
    """Median seconds of one eager PyTorch training step of ``model`` (loss, backward, AdamW) on
    one thread, on the fixed minibatch ``data[:batch_size]``, after a warm-up step."""
    torch.set_num_threads(1)
    optimizer = torch.optim.AdamW(model.parameters(), lr=learning_rate)
    obs, next_obs = (torch.as_tensor(data[k][:batch_size]) for k in ("obs", "next_obs"))
    actions = torch.as_tensor(data["action"][:batch_size]).long()

    def step():
        optimizer.zero_grad(set_to_none=True)
        model.loss(obs, actions, next_obs).backward()
        optimizer.step()

    step()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(iters):
            step()
        times.append((time.perf_counter() - start) / iters)
    return float(np.median(times))
