"""Argument checks shared by the world-model modules: latents, actions, transitions and DBN masks.
"""

from __future__ import annotations

import numpy as np

from actlib import checks

__all__ = []

def _check_latents(name: str, z) -> np.ndarray:
    a = np.asarray(z)
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"{name} must be a non-empty float array [N, K]; got shape {a.shape}")
    if a.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be numeric; got dtype {a.dtype}")
    a = a.astype(np.float32)
    checks.check_finite(name, a)
    return a


def _check_actions(a, n: int, n_actions: int) -> np.ndarray:
    a = checks.actions(a, n_actions)
    if a.shape != (n,):
        raise ValueError(f"actions must be an integer array [N] = [{n}]; got shape {a.shape}")
    return a.astype(np.int32)


def _check_transitions(z, a, z_next, n_actions):
    """Validated ``(z [N, K], a int [N], z_next [N, K], n_actions)`` of a transition dataset."""
    z = _check_latents("z", z)
    z_next = _check_latents("z_next", z_next)
    if z.shape != z_next.shape:
        raise ValueError(f"z and z_next must have the same shape; got {z.shape} and {z_next.shape}")
    n_actions = checks.positive_int("n_actions", n_actions)
    return z, _check_actions(a, len(z), n_actions), z_next, n_actions


def _check_mask(mask, n_latent: int) -> np.ndarray:
    m = np.asarray(mask)
    if m.shape != (n_latent, n_latent + 1):
        raise ValueError(f"mask must have shape [K, K + 1] = [{n_latent}, {n_latent + 1}] "
                         f"(parents z^1..z^K then the action); got {m.shape}")
    if not np.all((m == 0) | (m == 1)):
        raise ValueError("mask entries must be 0 or 1")
    return m.astype(np.float32)
