"""The Hoyer measure and its smooth l0 surrogate (thesis §4.5.3, Eqs. 4.20-4.22).

``M_hoyer(v) = ||v||_1^2 / ||v||_2^2`` is the *effective number of non-zeros* of ``v`` (the
inverse participation ratio): 1 for a one-hot vector, ``n`` for a vector whose ``n`` entries share
one magnitude, and it is scale invariant. ``l0_hoyer(v) = n - M_hoyer(v)`` is the smooth count of
zeros that Nash-ACF's players maximise.

The ratio is undefined at ``v = 0``. Here ``eps`` is added to the denominator, so the zero
vector gets ``M_hoyer(0) = 0`` (no effective non-zeros) and finite gradients; for ``||v||_2^2``
far above ``eps`` the value is the exact ratio.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["hoyer_measure", "hoyer_l0"]


def hoyer_measure(v, *, axis: int = -1, eps: float = 1e-12):
    """``M_hoyer`` of Eq. 4.20 along ``axis``: ``[..., n] -> [...]``, values in ``[0, n]``."""
    v = jnp.asarray(v)
    l1 = jnp.abs(v).sum(axis=axis)
    l2_squared = jnp.square(v).sum(axis=axis)
    return jnp.square(l1) / (l2_squared + eps)


def hoyer_l0(v, *, axis: int = -1, eps: float = 1e-12):
    """Smooth count of zeros, Eqs. 4.21-4.22: ``n - M_hoyer(v)``, ``[..., n] -> [...]``."""
    v = jnp.asarray(v)
    return v.shape[axis] - hoyer_measure(v, axis=axis, eps=eps)
