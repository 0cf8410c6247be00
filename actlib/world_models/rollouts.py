"""Open-loop rollouts and their NMSE over the horizon (Figure 3.5b).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from actlib import checks
from actlib.world_models._validation import _check_actions
from actlib.world_models.model import WorldModel, predict

__all__ = ["rollout_means", "nmse_over_horizon"]

def rollout_means(model: WorldModel, z0, actions):
    """Open-loop mean predictions ``z_hat_{t+1..t+H}`` from ``z0`` under an action sequence.

    Args:
        z0: ``float [B, K]`` start latents.
        actions: ``int [B, H]``.

    Returns:
        ``float [B, H, K]``: entry ``h - 1`` is the prediction ``h`` steps ahead (each step feeds
        the previous mean back in, no sampling).
    """
    return _rollout(lambda z, a: predict(model, z, a)[0], z0, actions)


def _rollout(mean_fn, z0, actions):
    def body(z, a):
        mean = jnp.asarray(mean_fn(z, a), jnp.float32)
        return mean, mean

    _, preds = jax.lax.scan(body, jnp.asarray(z0, jnp.float32), jnp.asarray(actions, jnp.int32).T)
    return jnp.swapaxes(preds, 0, 1)


def nmse_over_horizon(model, z_traj, actions, horizon: int, *, valid=None) -> np.ndarray:
    """NMSE of open-loop ``h``-step predictions, ``h = 1..horizon`` (Figure 3.5b).

    Every start ``t`` of every held-out trajectory with ``t + horizon <= T`` is rolled out with the
    logged actions; for each ``h`` the predictions ``z_hat_{t+h}`` are scored against the encoded
    ``z_{t+h}`` by :func:`actlib.metrics.nmse` (squared error over the per-dimension variance of the
    targets, averaged over dimensions). Dimensions that are constant in the targets are left out.

    Args:
        model: a :class:`WorldModel` (its mean transition is used), or any callable
            ``mean_fn(z [B, K], a int [B]) -> z' [B, K]``.
        z_traj: ``float [E, T + 1, K]`` encoded trajectories (``z_traj[:, t + 1]`` follows
            ``actions[:, t]``).
        actions: ``int [E, T]``.
        horizon: ``H >= 1``, at most ``T``.
        valid: optional ``bool [E, T - H + 1]`` selecting the start points (e.g. windows that do
            not cross an episode end).

    Returns:
        ``float64 [H]``.
    """
    from actlib.metrics import nmse

    z_traj = np.asarray(z_traj, np.float32)
    actions = np.asarray(actions)
    if z_traj.ndim != 3 or actions.ndim != 2 or z_traj.shape[:2] != (actions.shape[0], actions.shape[1] + 1):
        raise ValueError(f"z_traj must be [E, T + 1, K] and actions [E, T]; got {z_traj.shape} and "
                         f"{actions.shape}")
    e, t = actions.shape
    horizon = checks.positive_int("horizon", horizon)
    if horizon > t:
        raise ValueError(f"horizon ({horizon}) exceeds the trajectory length T = {t}")
    if isinstance(model, WorldModel):
        _check_actions(actions.reshape(-1), e * t, model.n_actions)
        mean_fn = lambda z, a: predict(model, z, a)[0]  # noqa: E731
    elif callable(model):
        mean_fn = model
    else:
        raise ValueError(f"model must be a WorldModel or a callable (z, a) -> z'; got {type(model).__name__}")
    n_starts = t - horizon + 1
    starts = np.arange(n_starts)
    z0 = z_traj[:, :n_starts].reshape(-1, z_traj.shape[-1])
    acts = np.stack([actions[:, s:s + horizon] for s in starts], axis=1).reshape(-1, horizon)
    target = np.stack([z_traj[:, s + 1:s + 1 + horizon] for s in starts], axis=1)
    target = target.reshape(-1, horizon, z_traj.shape[-1])
    if valid is not None:
        valid = np.asarray(valid, bool)
        if valid.shape != (e, n_starts):
            raise ValueError(f"valid must be bool [E, T - H + 1] = [{e}, {n_starts}]; got {valid.shape}")
        keep = valid.reshape(-1)
        z0, acts, target = z0[keep], acts[keep], target[keep]
    if len(z0) < 2:
        raise ValueError("nmse_over_horizon needs at least 2 valid start points")
    pred = np.asarray(_rollout(mean_fn, z0, acts))
    out = np.empty(horizon)
    for h in range(horizon):
        varying = target[:, h].astype(np.float64).std(0) > 0
        if not varying.any():
            raise ValueError(f"every latent dimension is constant {h + 1} steps ahead; NMSE is undefined")
        out[h] = nmse(pred[:, h][:, varying], target[:, h][:, varying])
    return out
