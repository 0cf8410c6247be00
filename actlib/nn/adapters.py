"""Bijective latent adapters ``f_phi: Z~ -> Z`` for Nash-ACF's second phase (thesis §4.5.4).

:class:`CouplingAdapter` is an invertible map of ``R^K`` built from

1. an invertible linear layer in LU form, ``W = L U`` with ``L`` unit lower triangular and ``U``
   upper triangular with a positive diagonal ``exp(log_diag)`` (so ``det W > 0`` always), then
2. ``n_layers`` affine coupling layers (Dinh et al. 2017): the coordinates of one parity class
   pass through unchanged and condition a shift and a bounded log-scale (``tanh``) of the
   other class; the classes alternate between layers.

Every parameter vector gives a bijection with a closed-form inverse (:meth:`CouplingAdapter.inverse`),
and all parameters start at the identity map, so phase 2 starts from the ACF representation
(:func:`starting_at` starts the linear layer at another matrix instead, up to a relabelling and
sign flips of the output coordinates, which no score of this book sees).
The linear layer can rotate and shear the latent space globally; the coupling layers bend it
locally, which is the freedom §4.2.2 warns about and the Nash objective must keep in check.
"""

from __future__ import annotations

import flax.linen as nn
import jax.numpy as jnp
import numpy as np

__all__ = ["CouplingAdapter", "starting_at"]


class CouplingAdapter(nn.Module):
    """``z: [..., K] -> [..., K]``, a bijection initialised at the identity.

    Attributes:
        n_factors: K (>= 2, so that the coupling layers have two classes to exchange).
        n_layers: affine coupling layers after the linear layer (0: linear adapter only).
        hidden: width of each coupling layer's conditioner (one tanh hidden layer).
    """

    n_factors: int
    n_layers: int = 4
    hidden: int = 64

    def setup(self):
        k = self.n_factors
        if k < 2:
            raise ValueError(f"CouplingAdapter needs n_factors >= 2; got {k}")
        self.lower = self.param("lower", nn.initializers.zeros, (k, k))
        self.upper = self.param("upper", nn.initializers.zeros, (k, k))
        self.log_diag = self.param("log_diag", nn.initializers.zeros, (k,))
        self.conditioners = [
            nn.Sequential([nn.Dense(self.hidden), nn.tanh,
                           nn.Dense(2 * k, kernel_init=nn.initializers.zeros)])
            for _ in range(self.n_layers)
        ]

    def linear(self):
        """The matrix ``W = L U`` of the linear layer, ``[K, K]``."""
        k = self.n_factors
        lower = jnp.tril(self.lower, -1) + jnp.eye(k)
        upper = jnp.triu(self.upper, 1) + jnp.diag(jnp.exp(self.log_diag))
        return lower @ upper

    def _mask(self, layer: int):
        return (jnp.arange(self.n_factors) % 2 == layer % 2).astype(jnp.float32)

    def _shift_log_scale(self, layer: int, kept):
        shift, raw = jnp.split(self.conditioners[layer](kept), 2, axis=-1)
        return shift, jnp.tanh(raw)

    def __call__(self, z):
        h = z @ self.linear().T
        for layer in range(self.n_layers):
            mask = self._mask(layer)
            kept = h * mask
            shift, log_scale = self._shift_log_scale(layer, kept)
            h = kept + (1.0 - mask) * (h * jnp.exp(log_scale) + shift)
        return h

    def inverse(self, z):
        """The exact inverse map ``f_phi^{-1}``: ``[..., K] -> [..., K]``."""
        h = z
        for layer in reversed(range(self.n_layers)):
            mask = self._mask(layer)
            kept = h * mask
            shift, log_scale = self._shift_log_scale(layer, kept)
            h = kept + (1.0 - mask) * (h - shift) * jnp.exp(-log_scale)
        return jnp.linalg.solve(self.linear(), h.reshape(-1, self.n_factors).T).T.reshape(h.shape)


def starting_at(params, matrix):
    """``params`` of a :class:`CouplingAdapter` with its linear layer set to ``D Pᵀ matrix`` [K, K].

    ``W = L U`` with a positive diagonal reaches only matrices whose leading principal minors are
    positive. Partial pivoting (``matrix = P L U``, ``P`` a permutation) and the sign flip ``D`` of
    the rows whose pivot is negative bring any invertible matrix there:
    ``D Pᵀ matrix = (D L D)(D U)``, unit lower triangular times upper with a positive diagonal.
    Permuting and flipping output coordinates changes no R² (so no d̄) and no term of Eq. 4.31, so
    the adapter then starts, for every score here, at ``matrix``. The coupling layers keep their
    parameters (zero-initialised ones stay the identity).

    Raises:
        ValueError: ``matrix`` is not square of the adapter's size, or is singular.
    """
    from scipy.linalg import lu

    inner = params["params"]
    k = inner["log_diag"].shape[0]
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.shape != (k, k):
        raise ValueError(f"matrix must be [{k}, {k}] for this adapter; got shape {matrix.shape}")
    _, lower, upper = lu(matrix)
    pivots = np.diag(upper)
    if np.any(np.abs(pivots) <= 1e-12 * max(1.0, np.abs(matrix).max())):
        raise ValueError("matrix is singular: no bijective linear layer equals it")
    flips = np.sign(pivots)
    lower, upper = flips[:, None] * lower * flips[None, :], flips[:, None] * upper
    linear = {"lower": jnp.asarray(np.tril(lower, -1), jnp.float32),
              "upper": jnp.asarray(np.triu(upper, 1), jnp.float32),
              "log_diag": jnp.asarray(np.log(np.diag(upper)), jnp.float32)}
    return {**params, "params": {**inner, **linear}}
