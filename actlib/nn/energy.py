"""Per-factor energies E^k_theta(z'^k, a, z), one independent network per factor k (Chapter 3).

The transition model is ``T(z' | z, a) ∝ exp(sum_k E^k(z'^k, a, z))`` (§3.2.1). Each factor's
energy is a one-hidden-layer network on the concatenation ``[g^k(z, a), h^k(z'^k)]``:

    E^k(z'^k, a, z) = w_k · tanh(g^k(z, a) + h^k(z'^k)) + b_k,

where the context network ``g^k`` and the next-state network ``h^k`` are small MLPs with linear
outputs. Because the hidden layer is linear in its inputs before the nonlinearity, this is exactly
an MLP on the concatenated inputs whose first block is split in two; the split lets the losses
compute ``g`` once per (sample, action) and ``h`` once per sample, and combine them cheaply for
the ``N x N`` in-batch pairs that InfoNCE needs (docs/ARCHITECTURE.md, performance notes). All K networks
are evaluated at once from stacked parameters ``[K, ...]``: separate weights, one einsum.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np


class StackedMLP(nn.Module):
    """K independent MLPs evaluated together.

    Input ``x: [..., K, d_in]`` (one input per network) or ``[..., d_in]`` with ``shared=True``
    (the same input for all K). Output ``[..., K, features[-1]]``. ReLU between layers, linear
    output.
    """

    n_nets: int
    features: Sequence[int]
    shared: bool = False

    @nn.compact
    def __call__(self, x):
        lead = x.shape[:-1] if self.shared else x.shape[:-2]
        rows = int(np.prod(lead, dtype=np.int64))
        # Computed network-major, [K, rows, width]: each layer is then one batched matmul with the
        # network as its leading batch axis (the [..., K, width] layout made XLA transpose at
        # every layer, ~2x slower on CPU); one transpose back at the end.
        h = x.reshape(rows, x.shape[-1]) if self.shared else x.reshape(rows, self.n_nets, x.shape[-1])
        for depth, width in enumerate(self.features):
            d_in = h.shape[-1]
            kernel = self.param(f"kernel_{depth}", nn.initializers.lecun_normal(batch_axis=(0,)),
                                (self.n_nets, d_in, width))
            bias = self.param(f"bias_{depth}", nn.initializers.zeros, (self.n_nets, width))
            spec = ("ri,kio->kro" if self.shared else "rki,kio->kro") if depth == 0 else "kri,kio->kro"
            h = jnp.einsum(spec, h, kernel) + bias[:, None]
            if depth < len(self.features) - 1:
                h = nn.relu(h)
        return jnp.moveaxis(h, 0, 1).reshape(*lead, self.n_nets, h.shape[-1])


class FactorEnergies(nn.Module):
    """The K per-factor energies of §3.2.1 with the split form described in the module docstring.

    Attributes:
        n_factors: K, the number of latent factors (``z: [N, K * block]``).
        n_actions: |A| (discrete actions, one-hot encoded in the context).
        block: dimensions per factor (1 for scalar factors).
        context_hidden: hidden widths of ``g^k`` before its output layer.
        width: width of the combining hidden layer (and of ``g^k``, ``h^k`` outputs).
        next_hidden: hidden widths of ``h^k`` before its output layer.
    """

    n_factors: int
    n_actions: int
    block: int = 1
    context_hidden: Sequence[int] = (64,)
    width: int = 64
    next_hidden: Sequence[int] = (32,)

    def setup(self):
        self.context_net = StackedMLP(self.n_factors, (*self.context_hidden, self.width), shared=True)
        self.next_net = StackedMLP(self.n_factors, (*self.next_hidden, self.width))
        self.out_w = self.param("out_w", nn.initializers.lecun_normal(), (self.n_factors, self.width))
        self.out_b = self.param("out_b", nn.initializers.zeros, (self.n_factors,))

    def context(self, z, actions):
        """``g^k(z, a)``: ``z: [N, K*block]``, ``actions: int [...] broadcastable to [N, ...]``.

        Returns ``[N, ..., K, width]``; e.g. ``actions = jnp.arange(|A|)[None]`` gives
        ``[N, |A|, K, width]`` (every action for every sample).
        """
        onehot = jax.nn.one_hot(actions, self.n_actions)
        extra = onehot.ndim - 2
        lead = jnp.broadcast_shapes(onehot.shape[:-1], (z.shape[0],) + (1,) * extra)
        onehot = jnp.broadcast_to(onehot, (*lead, self.n_actions))
        z_b = jnp.broadcast_to(z.reshape(z.shape[0], *([1] * extra), z.shape[-1]), (*lead, z.shape[-1]))
        return self.context_net(jnp.concatenate([z_b, onehot], axis=-1))

    def next_state(self, z_next):
        """``h^k(z'^k)``: ``z_next: [N, K*block] -> [N, K, width]``."""
        per_factor = z_next.reshape(z_next.shape[0], self.n_factors, self.block)
        return self.next_net(per_factor)

    def combine(self, context, next_features):
        """Per-factor energies ``[..., K]`` from broadcastable ``[..., K, width]`` operands."""
        # A broadcast multiply-and-sum lowers to a fused loop on CPU; the equivalent einsum was
        # measured 2.4x slower for the [N, N, K, W] in-batch pairs.
        return (jnp.tanh(context + next_features) * self.out_w).sum(-1) + self.out_b

    def __call__(self, z_next, actions, z):
        """``E^k(z'^k, a, z)`` for matching rows: ``[N, K*block], int [N], [N, K*block] -> [N, K]``."""
        return self.combine(self.context(z, actions), self.next_state(z_next))
