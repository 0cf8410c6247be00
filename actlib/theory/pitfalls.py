"""Pitfalls of sparsity optimisation (thesis §4.2): numerical companions.

* (a) :func:`svd_pitfall` — Prop. 4.2.4 (Eqs. 4.7-4.9): the SVD pair ``A = U^T, B = V^T`` makes
  ``A H B^T = Sigma`` diagonal for *any* ``H``; :func:`offdiag_penalty` evaluates the penalties of
  Remark 4.2.5 (Eq. 4.10) and :func:`L_temp` the squared loss of Eq. 4.6.
* (b) :func:`temporal_descent` — plain gradient descent on ``L_temp(A, B)`` from ``(I, I)``: the
  loss goes to ~0 while ``A`` and ``B`` turn into mixing bases (:func:`mixing_index`).
* (c) :func:`eigenbasis_drift` — a linear encoder trained for temporal sparsity alone on a
  linear-Gaussian DBN drifts to the eigenbasis of the dynamics (§4.2.2 and its footnote).
* (d) :func:`action_pitfall` — Lemma 4.2.6 (Eq. 4.11): a Gram-Schmidt rotation concentrates any
  score difference on one coordinate.

Exact algebra (a, d) runs in float64 NumPy; the descents (b, c) are ``jax.jit``-compiled
``lax.scan`` loops in JAX's default float32.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import expm

from actlib import checks
from actlib.theory.rotation import _as_float_array, _hoyer_np

__all__ = [
    "DEFAULT_DBN_H",
    "DEFAULT_M",
    "PENALTIES",
    "EigenbasisDriftResult",
    "TemporalDescentResult",
    "L_temp",
    "action_pitfall",
    "eigenbasis_drift",
    "mixing_index",
    "offdiag_penalty",
    "svd_pitfall",
    "temporal_descent",
]

PENALTIES = ("squared", "l1", "hoyer", "l0")

DEFAULT_DBN_H = np.array([[1.0, 0.0, 0.0], [0.8, 0.6, 0.0], [0.5, 0.7, 0.9]])
"""Default cross-Hessian of :func:`temporal_descent`: a lower-triangular DBN
``s^1 -> s^2 -> s^3``, ``s^1 -> s^3`` (``H_ij != 0`` iff ``s_t^j`` is a parent of ``s_{t+1}^i``)."""

DEFAULT_M = np.array([[0.9, 0.3, 0.0], [0.3, 0.6, 0.2], [0.0, 0.2, 0.3]])
"""Transition matrix of the default linear-Gaussian DBN of :func:`eigenbasis_drift`: a chain
``s^1 <-> s^2 <-> s^3`` (sparse, symmetric, eigenvalues ~1.10, 0.58, 0.22, all distinct)."""


# ----------------------------------------------------------------------------- (a) SVD pitfall
def _offdiag_mask(K: int) -> np.ndarray:
    return ~np.eye(K, dtype=bool)


def L_temp(A, B, H) -> float:
    """Off-diagonal squared loss of Eq. 4.6: ``sum_{i != j} [A H B^T]_ij^2``.

    Args:
        A, B: ``[K, K]`` matrices (the roles of ``J(z_{t+1})^{-T}`` and ``J(z_t)^{-1}``).
        H: ``[K, K]`` cross-Hessian.

    Returns:
        float, ``>= 0``; ``L_temp(I, I, H)`` is the squared off-diagonal Frobenius norm of ``H``.
    """
    H = _as_float_array(H, "H", square=True)
    A = _as_float_array(A, "A", square=True)
    B = _as_float_array(B, "B", square=True)
    if A.shape != H.shape or B.shape != H.shape:
        raise ValueError(
            f"A, B and H must share one [K, K] shape, got {A.shape}, {B.shape}, {H.shape}"
        )
    M = A @ H @ B.T
    return float(np.square(M[_offdiag_mask(H.shape[0])]).sum())


def offdiag_penalty(M, penalty: str = "squared", *, tol: float = 1e-9, eps: float = 1e-12) -> float:
    """Off-diagonal sparsity penalty of Remark 4.2.5 (Eq. 4.10) on a square matrix.

    * ``"squared"``: ``sum_{i != j} M_ij^2`` (Eq. 4.6 when ``M = A H B^T``);
    * ``"l1"``: ``sum_{i != j} |M_ij|`` (LASSO);
    * ``"hoyer"``: ``sum_i M_hoyer(M_i,-i)``, the Hoyer measure (Eq. 4.20) of each row's ``K - 1``
      off-diagonal entries, summed over rows: the effective number of off-diagonal non-zeros.
      It is not an entrywise ``Omega``; with the ``eps`` of Eq. 4.20's implementation a row whose
      off-diagonal energy is far below ``eps`` scores ~0 (an all-zero row scores exactly 0), so
      float64 round-off (~1e-16) counts as zero;
    * ``"l0"``: number of off-diagonal entries with ``|M_ij| > tol * max|M|`` (relative threshold).

    Args:
        M: ``[K, K]`` matrix, e.g. ``A H B^T``.
        penalty: one of :data:`PENALTIES`.
        tol: relative zero threshold of ``"l0"``.
        eps: denominator guard of ``"hoyer"``.

    Returns:
        float, ``>= 0``, zero when every off-diagonal entry is (numerically) zero.
    """
    M = _as_float_array(M, "M", square=True)
    checks.one_of("penalty", penalty, PENALTIES)
    K = M.shape[0]
    mask = _offdiag_mask(K)
    off = M[mask]
    if penalty == "squared":
        return float(np.square(off).sum())
    if penalty == "l1":
        return float(np.abs(off).sum())
    if penalty == "l0":
        scale = np.abs(M).max()
        return float((np.abs(off) > tol * scale).sum())
    if K == 1:
        return 0.0
    rows = off.reshape(K, K - 1)  # row i without its diagonal entry
    return float(_hoyer_np(rows, eps=eps).sum())


def svd_pitfall(H) -> tuple[np.ndarray, np.ndarray]:
    """The SVD pair of Prop. 4.2.4: ``A* = U^T, B* = V^T`` (Eq. 4.8) for ``H = U Sigma V^T``.

    ``A* H B*^T = Sigma`` (Eq. 4.9) is diagonal, so every penalty of :func:`offdiag_penalty` is 0
    there (Remark 4.2.5), whatever the true DBN.

    Args:
        H: ``[K, K]`` finite cross-Hessian.

    Returns:
        ``(A, B)``, two orthogonal float64 ``[K, K]`` matrices.
    """
    H = _as_float_array(H, "H", square=True)
    U, _, Vt = np.linalg.svd(H)
    return U.T, Vt


# ----------------------------------------------------------------------------- mixing measure
def mixing_index(W) -> float:
    """How far the rows of ``W`` are from a signed permutation's: ``1 - mean_i max_j |W^_ij|``.

    ``W^`` has its rows scaled to unit Euclidean norm. 0 for a (scaled) signed permutation; for an
    orthogonal ``W`` at most ``1 - 1/sqrt(K)`` (all entries of equal magnitude).

    Args:
        W: ``[K, K]`` matrix without zero rows.

    Returns:
        float in ``[0, 1 - 1/sqrt(K)]``.
    """
    W = _as_float_array(W, "W", square=True)
    norms = np.linalg.norm(W, axis=1, keepdims=True)
    if np.any(norms == 0):
        raise ValueError(f"W must have no zero rows, got row norms {norms.ravel()}")
    return float(1.0 - np.abs(W / norms).max(axis=1).mean())


def _mixing_jnp(W):
    Wn = W / jnp.linalg.norm(W, axis=1, keepdims=True)
    return 1.0 - jnp.abs(Wn).max(axis=1).mean()


def _orthogonal(X):
    """``expm`` of the skew-symmetric part of ``X``: a smooth map onto SO(K), ``X = 0 -> I``."""
    return expm(0.5 * (X - X.T))


def _offdiag_sq_jnp(M):
    return jnp.sum(jnp.square(M)) - jnp.sum(jnp.square(jnp.diag(M)))


def _check_steps_lr(steps, lr):
    checks.positive_int("steps", steps)
    checks.positive("lr", lr)


# ----------------------------------------------------------------------------- (b) descent
class TemporalDescentResult(NamedTuple):
    """Trajectory of :func:`temporal_descent`.

    Attributes:
        loss: ``[steps + 1]`` ``L_temp(A_t, B_t)`` (Eq. 4.6), entry 0 at ``(I, I)``.
        mixing: ``[steps + 1]`` mean of :func:`mixing_index` of ``A_t`` and ``B_t``.
        A, B: final ``[K, K]`` orthogonal matrices.
    """

    loss: np.ndarray
    mixing: np.ndarray
    A: np.ndarray
    B: np.ndarray


@partial(jax.jit, static_argnames=("steps",))
def _temporal_descent_scan(Hn, lr, steps):
    K = Hn.shape[0]

    def loss_fn(params):
        A, B = _orthogonal(params[0]), _orthogonal(params[1])
        return _offdiag_sq_jnp(A @ Hn @ B.T)

    def record(params):
        A, B = _orthogonal(params[0]), _orthogonal(params[1])
        return loss_fn(params), 0.5 * (_mixing_jnp(A) + _mixing_jnp(B))

    def step(params, _):
        out = record(params)
        return params - lr * jax.grad(loss_fn)(params), out

    params0 = jnp.zeros((2, K, K), Hn.dtype)
    params, (losses, mixes) = jax.lax.scan(step, params0, None, length=steps)
    last = record(params)
    losses = jnp.concatenate([losses, last[0][None]])
    mixes = jnp.concatenate([mixes, last[1][None]])
    return losses, mixes, _orthogonal(params[0]), _orthogonal(params[1])


def temporal_descent(H=DEFAULT_DBN_H, steps: int = 300, lr: float = 0.5) -> TemporalDescentResult:
    """Gradient descent on ``L_temp(A, B)`` (Eq. 4.6) from ``(A, B) = (I, I)`` (§4.2.2).

    Parametrisation: ``A = expm(S_A)``, ``B = expm(S_B)`` with ``S = (X - X^T)/2`` skew-symmetric
    and ``X`` free, so ``A, B`` stay orthogonal (hence invertible, with no scale to shrink) along
    the whole path; ``X = 0`` is ``(I, I)``. No generality is lost for the pitfall: by
    Prop. 4.2.4 the infimum 0 is attained on ``O(K) x O(K)``. The descent runs on
    ``L_temp / ||H||_F^2`` (same minimisers, step size independent of the scale of ``H``);
    the returned trajectory is the unscaled Eq. 4.6.

    On the default ``H`` 300 steps bring ``L_temp`` from 1.38 to ~4e-7 while the mean mixing
    index goes from 0 to ~0.26. Plain descent on this non-convex problem can crawl on
    plateaus for other ``H`` (some random 4x4 lower-triangular ``H`` still sat at ~1e-3 of the
    start after 300 steps), so ask for more steps there.

    Args:
        H: ``[K, K]`` finite cross-Hessian with ``||H||_F > 0`` (default :data:`DEFAULT_DBN_H`).
        steps: number of gradient steps.
        lr: step size on the normalised loss.

    Returns:
        :class:`TemporalDescentResult` (loss and mixing trajectories, final ``A``, ``B``).
    """
    H = _as_float_array(H, "H", square=True)
    _check_steps_lr(steps, lr)
    scale = float(np.square(H).sum())
    if scale == 0:
        raise ValueError("H must not be the zero matrix")
    losses, mixes, A, B = _temporal_descent_scan(
        jnp.asarray(H / np.sqrt(scale)), float(lr), int(steps)
    )
    return TemporalDescentResult(
        loss=np.asarray(losses, dtype=np.float64) * scale,
        mixing=np.asarray(mixes, dtype=np.float64),
        A=np.asarray(A, dtype=np.float64),
        B=np.asarray(B, dtype=np.float64),
    )


# ----------------------------------------------------------------------------- (c) eigenbasis
class EigenbasisDriftResult(NamedTuple):
    """Trajectory of :func:`eigenbasis_drift`.

    Attributes:
        loss: ``[steps + 1]`` off-diagonal squared mass of the latent cross-Hessian ``W H W^T``.
        alignment_eigen: ``[steps + 1]`` ``min_i max_k |<w_i, v_k>|`` with ``v_k`` the unit
            eigenvectors of the true ``(M + M^T)/2`` — of ``M`` itself when it is symmetric
            (1: every latent is an eigen-direction).
        alignment_identity: ``[steps + 1]`` ``min_i max_j |W_ij|`` (1: every latent is a true
            factor up to sign).
        W: final ``[K, K]`` orthogonal encoder, rows = latent directions in factor space.
        eigenvectors: ``[K, K]`` columns = unit eigenvectors of ``(M + M^T)/2``.
        H: ``[K, K]`` the cross-Hessian used (``M / sigma^2``, or its estimate from samples).
    """

    loss: np.ndarray
    alignment_eigen: np.ndarray
    alignment_identity: np.ndarray
    W: np.ndarray
    eigenvectors: np.ndarray
    H: np.ndarray


@partial(jax.jit, static_argnames=("steps",))
def _eigen_drift_scan(Hn, V, lr, steps):
    K = Hn.shape[0]

    def loss_fn(X):
        W = _orthogonal(X)
        return _offdiag_sq_jnp(W @ Hn @ W.T)

    def record(X):
        W = _orthogonal(X)
        return (
            loss_fn(X),
            jnp.abs(W @ V).max(axis=1).min(),
            jnp.abs(W).max(axis=1).min(),
        )

    def step(X, _):
        return X - lr * jax.grad(loss_fn)(X), record(X)

    X, traj = jax.lax.scan(step, jnp.zeros((K, K), Hn.dtype), None, length=steps)
    last = record(X)
    traj = tuple(jnp.concatenate([t, x[None]]) for t, x in zip(traj, last, strict=True))
    return traj, _orthogonal(X)


def eigenbasis_drift(
    M=DEFAULT_M,
    sigma: float = 1.0,
    steps: int = 400,
    lr: float = 0.5,
    *,
    n_samples: int | None = None,
    seed: int = 0,
) -> EigenbasisDriftResult:
    """A linear encoder trained for temporal sparsity only drifts to the eigenbasis (§4.2.2).

    DBN: ``s' = M s + sigma * eps``, ``eps ~ N(0, I)``. Then ``log T(s'|s)`` has the constant
    cross-Hessian ``H = d^2 log T / ds' ds = M / sigma^2``. For the encoder ``z = W s`` Eq. 4.4
    gives ``H~ = W^{-T} H W^{-1}``, which for orthogonal ``W = expm(skew)`` (the parametrisation
    used, starting at ``W = I``, the ground truth) is ``W H W^T``. Gradient descent minimises its
    off-diagonal squared mass (Eq. 4.6 with ``A = B^{-T} = W``).

    What is minimised, exactly: ``off(W H W^T)^2 = off(W S W^T)^2 + ||Q||_F^2`` with ``S, Q`` the
    symmetric and antisymmetric parts of ``H`` (they are orthogonal in the Frobenius inner
    product and rotations cannot remove ``Q``), so the minimisers are the eigenbases of ``S``:
    the eigenbasis of ``M`` when ``M`` is symmetric with distinct eigenvalues (the footnote's
    condition; the default ``M`` is), of ``(M + M^T)/2`` otherwise. With a free ``W in GL(K)`` the
    congruence has a continuum of diagonalisers (any whitening followed by any rotation), so the
    "eigenbasis" answer is specific to norm-preserving encoders.

    Args:
        M: ``[K, K]`` transition matrix (default :data:`DEFAULT_M`).
        sigma: noise standard deviation, ``> 0``.
        steps, lr: gradient descent on the loss normalised by ``||H||_F^2``.
        n_samples: if given, simulate ``n_samples`` transitions from the DBN (seeded) and use the
            least-squares estimate ``H^ = M^ / sigma^2^`` instead of the exact ``M / sigma^2``.
        seed: seed of the simulation.

    Returns:
        :class:`EigenbasisDriftResult`; alignments are measured against the eigenvectors of the
        true ``(M + M^T)/2`` (not of the estimate), unique up to sign only for distinct
        eigenvalues.
    """
    M = _as_float_array(M, "M", square=True)
    checks.positive("sigma", sigma)
    _check_steps_lr(steps, lr)
    K = M.shape[0]
    if n_samples is None:
        H = M / sigma**2
    else:
        checks.integer("n_samples", n_samples, minimum=K + 1, note="more samples than K")
        rng = np.random.default_rng(seed)
        s = rng.standard_normal((n_samples, K))
        s_next = s @ M.T + sigma * rng.standard_normal((n_samples, K))
        M_hat = np.linalg.lstsq(s, s_next, rcond=None)[0].T
        resid = s_next - s @ M_hat.T
        H = M_hat / resid.var()
    scale = float(np.square(H).sum())
    if scale == 0:
        raise ValueError("M must not be the zero matrix")
    _, V = np.linalg.eigh(0.5 * (M + M.T))
    traj, W = _eigen_drift_scan(
        jnp.asarray(H / np.sqrt(scale)), jnp.asarray(V), float(lr), int(steps)
    )
    loss, al_eig, al_id = (np.asarray(t, dtype=np.float64) for t in traj)
    return EigenbasisDriftResult(
        loss=loss * scale,
        alignment_eigen=al_eig,
        alignment_identity=al_id,
        W=np.asarray(W, dtype=np.float64),
        eigenvectors=V,
        H=H,
    )


# ----------------------------------------------------------------------------- (d) action
def action_pitfall(delta, target: int = 0) -> np.ndarray:
    """Lemma 4.2.6 (Eq. 4.11): an orthogonal ``W`` with ``W Delta = ||Delta|| e_target``.

    Gram-Schmidt on ``(Delta / ||Delta||, e_1, ..., e_K)`` (vectors dependent on the ones already
    kept are skipped), then the first row is moved to position ``target``. Any dense score
    difference becomes one-hot: action sparsity alone cannot tell factors apart.

    Args:
        delta: ``[K]`` finite, non-zero score difference ``Delta_a``.
        target: index ``i*`` in ``[0, K)`` that receives all of ``Delta``.

    Returns:
        float64 orthogonal ``[K, K]``.
    """
    d = _as_float_array(delta, "delta", ndim=1)
    K = d.shape[0]
    if K == 0:
        raise ValueError("delta must have at least one entry, got shape (0,)")
    norm = np.linalg.norm(d)
    if norm == 0:
        raise ValueError("delta must be non-zero (Lemma 4.2.6 needs a score difference)")
    target = checks.index("target", target, K)
    rows = [d / norm]
    for e in np.eye(K):
        if len(rows) == K:
            break
        v = e.copy()
        for _ in range(2):  # re-orthogonalise once: Gram-Schmidt twice is enough
            for r in rows:
                v -= (r @ v) * r
        n = np.linalg.norm(v)
        if n > 1e-8:
            rows.append(v / n)
    rows.insert(int(target), rows.pop(0))
    return np.stack(rows)
