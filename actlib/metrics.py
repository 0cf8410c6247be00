"""Evaluation metrics of the thesis, as pure functions of arrays.

Everything here takes NumPy-compatible arrays and returns NumPy ``float64`` arrays or Python
floats; nothing depends on a training run.  Array conventions follow the rest of ``actlib``:
samples on the leading axis, latents ``z: [N, K_z]`` (or ``[N, K_z, d_block]`` for block
latents), ground-truth factors ``s: [N, K_s]`` (or ``[N, K_s, d_block]``).

Contents, by thesis section:

* :func:`r2_matrix` -- the factor-wise regression matrix ``R_ij`` of the evaluation protocol
  (§3.3 "Evaluation Protocol", §4.6.1, block version §6.7.2).
* :func:`hungarian_align` -- the permutation that maximises the diagonal (§3.3 "Quantitative
  results", Kuhn 1955).
* :func:`baseline_r2`, :func:`corrected_r2` -- the correlation-corrected matrix, Eq. 4.32.
* :func:`factorization_scores` -- mean diagonal, the Chapter 3 off-diagonal score, the Chapter 4
  mean/max off-diagonal (Tables 3.2, 4.2).
* :func:`modularity`, :func:`compactness` -- Table 3.1 (Ridgeway & Mozer 2018; DCI completeness,
  Eastwood & Williams 2018).
* :func:`axis_leak` -- a regressor-free check on transitions (see docs/ARCHITECTURE.md "Metrics notes").
* :func:`mi_matrix` -- k-NN mutual information matrix of §5.4.1 (Figure 5.2).
* :func:`iqm_iqr`, :func:`mean_ci95`, :func:`seed_spread`, :func:`nmse` -- the aggregate statistics reported in the
  tables (IQM/IQR of Table 4.1, mean ± 95% CI of Tables 3.1-3.3, NMSE of Figure 3.5b).

Every function validates its inputs before doing any expensive work and raises ``ValueError``
saying what it expected and what it received.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
import optax

__all__ = [
    "REGRESSORS",
    "r2_matrix",
    "hungarian_align",
    "baseline_r2",
    "corrected_r2",
    "factorization_scores",
    "off_ch3_lower_bound",
    "modularity",
    "compactness",
    "axis_leak",
    "mi_matrix",
    "iqm_iqr",
    "mean_ci95",
    "seed_spread",
    "nmse",
]

#: Regressor families accepted by :func:`r2_matrix` and :func:`baseline_r2`.
REGRESSORS: tuple[str, ...] = ("mlp", "linear", "knn")
#: Fewest samples :func:`r2_matrix` accepts (so that both splits hold a few points).
MIN_SAMPLES = 8
_ACTIVATIONS = ("tanh", "relu")

Regressor = Literal["mlp", "linear", "knn"]
BlockSpec = int | Sequence[Sequence[int]] | None


# --------------------------------------------------------------------------------------------
# validation helpers (shared by every public function; the methods, agents and environments
# reuse _as_float, _check_finite, _finite and _as_index for their own array arguments)
# --------------------------------------------------------------------------------------------


def _as_float(name: str, x) -> np.ndarray:
    if isinstance(x, (str, bytes)):
        raise ValueError(f"{name} must be a numeric array; got {type(x).__name__} {x[:20]!r}")
    if np.iscomplexobj(x):
        raise ValueError(f"{name} must be a real-valued numeric array; got complex dtype {np.asarray(x).dtype}")
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"{name} must be a numeric array; got {type(x).__name__} that cannot be converted"
        ) from err
    return a


def _check_finite(name: str, a: np.ndarray) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} must be finite; found {int(bad.sum())} NaN/Inf value(s), first at index {first}"
        )


def _finite(name: str, x, *, dtype=np.float64) -> np.ndarray:
    """``x`` as a finite, real ``dtype`` array (text, complex, object and NaN/Inf refused)."""
    a = _as_float(name, x)
    _check_finite(name, a)
    return a.astype(dtype, copy=False)


def _as_index(name: str, x, *, high: int | None = None) -> np.ndarray:
    """``x`` as an ``int64`` array of indices in ``[0, high)`` (any ``>= 0`` when ``high`` is None).

    Integer dtypes only: a float, bool, complex, text or object array is refused, not cast.
    """
    try:
        a = None if isinstance(x, (str, bytes)) else np.asarray(x)
    except (TypeError, ValueError):
        a = None
    if a is None or a.dtype.kind not in "iu":
        got = f"dtype {a.dtype}" if a is not None else f"{type(x).__name__} {str(x)[:20]!r}"
        raise ValueError(f"{name} must be an array of integer indices; got {got}")
    if a.size and (a.min() < 0 or (high is not None and a.max() >= high)):
        allowed = f"[0, {high})" if high is not None else "[0, inf)"
        raise ValueError(f"{name} must lie in {allowed}; got values in [{a.min()}, {a.max()}]")
    return a.astype(np.int64)


def _samples(name: str, x, *, allow_blocks: bool) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """``x`` as a finite ``[N, C]`` float64 array, plus the blocks implied by a rank-3 input."""
    a = _as_float(name, x)
    implied = None
    if a.ndim == 3 and allow_blocks:
        n, k, d = a.shape
        if k == 0 or d == 0:
            raise ValueError(f"{name} must have K >= 1 blocks of size >= 1; got shape {a.shape}")
        implied = [np.arange(i * d, (i + 1) * d) for i in range(k)]
        a = a.reshape(n, k * d)
    elif a.ndim != 2:
        want = "[N, K] or [N, K, d_block]" if allow_blocks else "[N, K]"
        raise ValueError(f"{name} must have shape {want}; got shape {a.shape} (rank {a.ndim})")
    if a.shape[1] == 0:
        raise ValueError(f"{name} must have at least one column (K >= 1); got shape {a.shape}")
    if a.shape[0] == 0:
        raise ValueError(f"{name} must have at least one sample (N >= 1); got shape {a.shape}")
    _check_finite(name, a)
    return a, implied


def _same_n(**arrays: np.ndarray) -> int:
    sizes = {k: v.shape[0] for k, v in arrays.items()}
    if len(set(sizes.values())) != 1:
        got = ", ".join(f"{k} has N={n}" for k, n in sizes.items())
        raise ValueError(f"all inputs must have the same number of samples N; got {got}")
    return next(iter(sizes.values()))


def _matrix(name: str, m, *, nonneg: bool = False) -> np.ndarray:
    a = _as_float(name, m)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix [K_z, K_s]; got shape {a.shape}")
    if 0 in a.shape:
        raise ValueError(f"{name} must be non-empty (K >= 1 rows and columns); got shape {a.shape}")
    _check_finite(name, a)
    if nonneg and (a < 0).any():
        raise ValueError(
            f"{name} must be non-negative (an importance / R² matrix); found minimum {a.min():.4g} "
            "(use r2_matrix(..., clip=True) or clip the matrix at 0)"
        )
    return a


def _vector(name: str, x, *, min_len: int = 1) -> np.ndarray:
    a = _as_float(name, x)
    if a.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array; got shape {a.shape}")
    if a.size < min_len:
        raise ValueError(f"{name} must hold at least {min_len} value(s); got {a.size}")
    _check_finite(name, a)
    return a


def _nonconstant(name: str, a: np.ndarray) -> None:
    const = np.flatnonzero(a.std(0) == 0)
    if const.size:
        raise ValueError(
            f"every column of {name} must vary (R² of a constant target is undefined); columns "
            f"{const.tolist()} are constant"
        )


def _blocks(name: str, spec: BlockSpec, n_cols: int, implied: list[np.ndarray] | None):
    """Resolve a block specification into a list of column-index arrays."""
    if implied is not None:
        if spec is not None:
            raise ValueError(
                f"{name} must be None when the array is rank 3 [N, K, d_block] (the blocks are "
                f"implied by its shape); got {spec!r}"
            )
        return implied
    if spec is None:
        return [np.array([c]) for c in range(n_cols)]
    if isinstance(spec, int | np.integer) and not isinstance(spec, bool):
        size = int(spec)
        if size < 1 or n_cols % size:
            raise ValueError(
                f"{name}={size} must be a positive block size dividing the number of columns "
                f"({n_cols})"
            )
        return [np.arange(i, i + size) for i in range(0, n_cols, size)]
    try:
        blocks = [np.asarray(b, dtype=np.int64).reshape(-1) for b in spec]
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"{name} must be None, an int block size, or a sequence of index lists; got {spec!r}"
        ) from err
    if not blocks:
        raise ValueError(f"{name} must hold at least one block; got an empty sequence")
    for b, idx in enumerate(blocks):
        if idx.size == 0:
            raise ValueError(f"{name}[{b}] is empty; every block needs at least one column")
        if idx.min() < 0 or idx.max() >= n_cols:
            raise ValueError(
                f"{name}[{b}]={idx.tolist()} has indices outside [0, {n_cols}) (the array has "
                f"{n_cols} columns)"
            )
        if np.unique(idx).size != idx.size:
            raise ValueError(f"{name}[{b}]={idx.tolist()} repeats a column index")
    return blocks


def _check_n(n: int) -> None:
    if n < MIN_SAMPLES:
        raise ValueError(
            f"need at least N={MIN_SAMPLES} samples to fit on a train split and score on a "
            f"held-out test split; got N={n}"
        )


def _split(n: int, test_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic random train/test split of ``range(n)`` (indices, both sorted)."""
    _check_n(n)
    n_test = min(max(2, round(n * float(test_fraction))), n - 2)
    perm = np.random.default_rng(seed).permutation(n)
    return np.sort(perm[n_test:]), np.sort(perm[:n_test])


@dataclass(frozen=True)
class _Opts:
    """Regressor settings shared by :func:`r2_matrix` and :func:`baseline_r2` (validated)."""

    regressor: str
    test_fraction: float
    seed: int
    clip: bool
    hidden: int
    steps: int
    batch_size: int
    learning_rate: float
    activation: str
    knn_neighbors: int

    def __post_init__(self) -> None:
        if self.regressor not in REGRESSORS:
            raise ValueError(f"unknown regressor {self.regressor!r}: expected one of {REGRESSORS}")
        if self.activation not in _ACTIVATIONS:
            raise ValueError(
                f"unknown activation {self.activation!r}: expected one of {_ACTIVATIONS}"
            )
        for key in ("hidden", "steps", "batch_size", "knn_neighbors"):
            val = getattr(self, key)
            if not isinstance(val, int | np.integer) or isinstance(val, bool) or val < 1:
                raise ValueError(f"{key} must be a positive integer; got {val!r}")
        lr, tf = self.learning_rate, self.test_fraction
        if not _is_real(lr) or not np.isfinite(lr) or lr <= 0:
            raise ValueError(f"learning_rate must be a positive finite number; got {lr!r}")
        if not _is_real(tf) or not 0 < tf < 1:
            raise ValueError(f"test_fraction must lie in (0, 1); got {tf!r}")


def _is_real(x) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


# --------------------------------------------------------------------------------------------
# regressors: each returns the test-split SSE of every (input block, output block) pair
# --------------------------------------------------------------------------------------------


def _pad(blocks: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack ragged index lists into ``idx [P, d_max]`` (padded with 0) and a 0/1 mask."""
    width = max(b.size for b in blocks)
    idx = np.zeros((len(blocks), width), np.int32)
    mask = np.zeros((len(blocks), width), np.float32)
    for p, b in enumerate(blocks):
        idx[p, : b.size] = b
        mask[p, : b.size] = 1.0
    return idx, mask


@functools.partial(
    jax.jit, static_argnames=("hidden", "steps", "batch_size", "activation", "chunk")
)
def _mlp_fit_sse(
    key,
    pair_ids,
    x_tr,
    y_tr,
    x_te,
    y_te,
    w_te,
    in_idx,
    in_mask,
    out_idx,
    out_mask,
    learning_rate,
    *,
    hidden,
    steps,
    batch_size,
    activation,
    chunk,
):
    """Train one MLP per pair jointly and return the test SSE per pair and output column.

    Shapes: ``x_tr [n_tr, Cz]``, ``y_tr [n_tr, Cs]``, ``x_te [n_te_pad, Cz]`` (rows padded to a
    multiple of ``chunk``, padded rows have weight ``w_te = 0``), ``in_idx/in_mask [P, dz]``,
    ``out_idx/out_mask [P, ds]``.  Returns ``sse [P, ds]``.

    Pair ``p`` has its own parameters, initialised from ``fold_in(key, pair_ids[p])``, and its own
    loss term; the losses are summed, so each pair's gradient involves only its own parameters and
    Adam (a per-coordinate method) makes the joint fit identical, up to float rounding, to fitting
    each pair alone with the same minibatch sequence.  All pairs see the same minibatch rows.
    """
    dz, ds = in_idx.shape[1], out_idx.shape[1]
    act = jnp.tanh if activation == "tanh" else jax.nn.relu
    k_init, k_batch = jax.random.split(key)

    def init_one(pid, n_in):
        k1, k2 = jax.random.split(jax.random.fold_in(k_init, pid))
        return {
            "w1": jax.random.normal(k1, (dz, hidden)) / jnp.sqrt(n_in),
            "b1": jnp.zeros((hidden,)),
            "w2": jax.random.normal(k2, (hidden, ds)) / jnp.sqrt(hidden),
            "b2": jnp.zeros((ds,)),
        }

    params = jax.vmap(init_one)(pair_ids, in_mask.sum(1))
    n_out = out_mask.sum(1)

    def predict(prm, xb):  # xb [B, Cz] -> [P, B, ds]
        xp = jnp.take(xb, in_idx, axis=1) * in_mask  # [B, P, dz]
        h = act(jnp.einsum("bpd,pdh->pbh", xp, prm["w1"]) + prm["b1"][:, None, :])
        return jnp.einsum("pbh,phe->pbe", h, prm["w2"]) + prm["b2"][:, None, :]

    def targets(yb):  # yb [B, Cs] -> [P, B, ds]
        return jnp.moveaxis(jnp.take(yb, out_idx, axis=1), 0, 1)

    def loss(prm, xb, yb):
        err = (predict(prm, xb) - targets(yb)) ** 2 * out_mask[:, None, :]
        return jnp.sum(err.sum((1, 2)) / (xb.shape[0] * n_out))

    opt = optax.adam(optax.cosine_decay_schedule(learning_rate, steps, alpha=0.1))
    n_tr = x_tr.shape[0]

    def step(carry, k):
        prm, state = carry
        if batch_size >= n_tr:
            xb, yb = x_tr, y_tr
        else:
            rows = jax.random.randint(k, (batch_size,), 0, n_tr)
            xb, yb = x_tr[rows], y_tr[rows]
        grads = jax.grad(loss)(prm, xb, yb)
        updates, state = opt.update(grads, state, prm)
        return (optax.apply_updates(prm, updates), state), None

    (params, _), _ = jax.lax.scan(
        step, (params, opt.init(params)), jax.random.split(k_batch, steps)
    )

    def chunk_sse(args):
        xc, yc, wc = args
        err = (predict(params, xc) - targets(yc)) ** 2 * out_mask[:, None, :]
        return jnp.sum(err * wc[None, :, None], axis=1)  # [P, ds]

    cz, cs = x_te.shape[1], y_te.shape[1]
    per_chunk = jax.lax.map(
        chunk_sse,
        (x_te.reshape(-1, chunk, cz), y_te.reshape(-1, chunk, cs), w_te.reshape(-1, chunk)),
    )
    return per_chunk.sum(0)


def _sse_mlp(x_tr, y_tr, x_te, y_te, in_blocks, out_blocks, pair_ids, opts: _Opts):
    in_idx, in_mask = _pad(in_blocks)
    out_idx, out_mask = _pad(out_blocks)
    n_pairs = len(in_blocks)
    n_te = x_te.shape[0]
    # evaluate the test split in chunks so that [P, chunk, hidden] stays around 4M floats
    chunk = int(min(max(64, (1 << 22) // max(1, n_pairs * opts.hidden)), n_te))
    n_pad = -n_te % chunk
    w_te = np.concatenate([np.ones(n_te), np.zeros(n_pad)])
    x_te = np.concatenate([x_te, np.zeros((n_pad, x_te.shape[1]))])
    y_te = np.concatenate([y_te, np.zeros((n_pad, y_te.shape[1]))])
    f32 = np.float32
    sse = _mlp_fit_sse(
        jax.random.PRNGKey(opts.seed),
        np.asarray(pair_ids, np.int32),
        *(a.astype(f32) for a in (x_tr, y_tr, x_te, y_te, w_te)),
        in_idx,
        in_mask,
        out_idx,
        out_mask,
        f32(opts.learning_rate),
        hidden=int(opts.hidden),
        steps=int(opts.steps),
        batch_size=int(opts.batch_size),
        activation=opts.activation,
        chunk=chunk,
    )
    sse = np.asarray(sse, np.float64)
    return [sse[p, : b.size] for p, b in enumerate(out_blocks)]


def _sse_per_input(x_tr, y_tr, x_te, y_te, in_blocks, out_blocks, fit_predict):
    """Linear / k-NN: fit each distinct input block once against all target columns."""
    cache: dict[tuple[int, ...], np.ndarray] = {}
    out = []
    for bi, bo in zip(in_blocks, out_blocks, strict=True):
        key = tuple(bi.tolist())
        if key not in cache:
            pred = fit_predict(x_tr[:, bi], y_tr, x_te[:, bi])
            cache[key] = ((pred - y_te) ** 2).sum(0)
        out.append(cache[key][bo])
    return out


def _linear_fit_predict(xa, ya, xb):
    design = np.column_stack([xa, np.ones(len(xa))])
    coef, *_ = np.linalg.lstsq(design, ya, rcond=None)
    return np.column_stack([xb, np.ones(len(xb))]) @ coef


def _pair_r2(x, y, in_blocks, out_blocks, pair_ids, opts: _Opts) -> np.ndarray:
    """R² of predicting ``y[:, out_blocks[p]]`` from ``x[:, in_blocks[p]]`` for every pair p."""
    tr, te = _split(x.shape[0], opts.test_fraction, opts.seed)
    mu_x, sd_x = x[tr].mean(0), x[tr].std(0)
    mu_y, sd_y = y[tr].mean(0), y[tr].std(0)
    # a column constant on the train split (e.g. a dead latent) carries no information
    sd_x = np.where(sd_x > 0, sd_x, 1.0)
    sd_y = np.where(sd_y > 0, sd_y, 1.0)
    xs, ys = (x - mu_x) / sd_x, (y - mu_y) / sd_y
    x_tr, x_te, y_tr, y_te = xs[tr], xs[te], ys[tr], ys[te]

    if opts.regressor == "mlp":
        sse = _sse_mlp(x_tr, y_tr, x_te, y_te, in_blocks, out_blocks, pair_ids, opts)
    elif opts.regressor == "linear":
        sse = _sse_per_input(x_tr, y_tr, x_te, y_te, in_blocks, out_blocks, _linear_fit_predict)
    else:
        from sklearn.neighbors import KNeighborsRegressor

        k = min(opts.knn_neighbors, len(tr))

        def knn_fit_predict(xa, ya, xb):
            return KNeighborsRegressor(n_neighbors=k).fit(xa, ya).predict(xb).reshape(len(xb), -1)

        sse = _sse_per_input(x_tr, y_tr, x_te, y_te, in_blocks, out_blocks, knn_fit_predict)

    sst_col = ((y_te - y_te.mean(0)) ** 2).sum(0)
    # a column constant on the test split has SST = 0 exactly: its standardised mean can round,
    # leaving ~1e-32 that would turn 1 - SSE / SST into -1e32 instead of "nothing to explain"
    sst_col[np.ptp(y[te], axis=0) == 0] = 0.0
    r2 = np.empty(len(out_blocks))
    for p, bo in enumerate(out_blocks):
        sst = sst_col[bo].sum()
        r2[p] = 1.0 - sse[p].sum() / sst if sst > 0 else 0.0
    return np.clip(r2, 0.0, None) if opts.clip else r2


# --------------------------------------------------------------------------------------------
# R² matrix, baselines and correction
# --------------------------------------------------------------------------------------------


def r2_matrix(
    z,
    s,
    *,
    z_blocks: BlockSpec = None,
    s_blocks: BlockSpec = None,
    regressor: Regressor = "mlp",
    test_fraction: float = 0.25,
    seed: int = 0,
    clip: bool = True,
    hidden: int = 32,
    steps: int = 1000,
    batch_size: int = 256,
    learning_rate: float = 1e-2,
    activation: str = "tanh",
    knn_neighbors: int = 10,
) -> np.ndarray:
    r"""Factor-wise regression matrix ``R[i, j]`` = R² of a regressor ``h_ij: z_i -> s_j``.

    The evaluation protocol of §3.3 ("Evaluation Protocol") and §4.6.1: for every latent ``z_i``
    and ground-truth factor ``s_j`` a regressor is fitted on a random train split and its
    coefficient of determination is measured on the held-out test split.  A perfectly factored
    representation gives a permutation of the identity (Figure 3.2).  With blocks (§6.7.2) the
    pair is a block of latent columns and a block of factor columns.

    Procedure (deterministic given ``seed``):

    1. split the N samples at random (``numpy.random.default_rng(seed)``) into a train part and a
       test part holding ``round(test_fraction * N)`` samples;
    2. standardise every column of ``z`` and ``s`` with the *train* mean and standard deviation
       (a column constant on the train split is only centred);
    3. fit ``h_ij`` on the train split for every pair, predict the test split;
    4. ``R_ij = 1 - SSE_ij / SST_j`` on the test split, where ``SST_j`` is the sum of squares of
       the (standardised) test targets around their test mean, as ``sklearn.metrics.r2_score``.
       For a block target ``SSE`` and ``SST`` are summed over the block's standardised columns,
       ``R_ij = 1 - sum_c SSE_ijc / sum_c SST_jc``, i.e. the variance-weighted mean of the
       per-column R² (all columns weigh about equally since each has unit train variance).
       A target block constant on the test split (``SST = 0``, nothing to explain there) scores 0.

    Regressors (always report which one produced a number, see Notes):

    * ``"mlp"`` (default): a feed-forward network ``d_in -> hidden (tanh) -> d_out`` per pair,
      the family used by the thesis.  All pairs are trained together in one jitted JAX program
      (parameters stacked on a pair axis, ``lax.scan`` over ``steps`` Adam steps on minibatches
      of ``batch_size`` rows drawn with replacement, full batch when the train split is smaller;
      learning rate ``learning_rate`` with cosine decay to a tenth).  Each pair has its own
      parameters and loss, so the joint fit equals separate fits.  Defaults: 32 tanh units,
      1000 steps, batch 256, lr 1e-2: enough to fit smooth monotone or U-shaped maps of a
      standardised input to R² > 0.99, and cheap (K=10, N=10,000 in about a second here).
    * ``"linear"``: ordinary least squares with intercept (closed form, ``numpy.linalg.lstsq``),
      each input block fitted once against all target columns.  Equals
      ``sklearn.linear_model.LinearRegression`` scored on the same split.
    * ``"knn"``: ``sklearn.neighbors.KNeighborsRegressor(n_neighbors=knn_neighbors)`` on the
      standardised inputs, for comparison (one fit per input block, Python loop).

    Args:
        z: latents, ``[N, K_z]`` or ``[N, K_z, d_block]`` (then each latent block is one row).
        s: ground-truth factors, ``[N, K_s]`` or ``[N, K_s, d_block]``.
        z_blocks: ``None`` (one column per latent), an ``int`` block size, or a sequence of
            column-index lists; each block is one row of the result.  Must be ``None`` for a rank-3
            ``z``.
        s_blocks: same for the factors; each block is one column of the result.
        regressor: ``"mlp"``, ``"linear"`` or ``"knn"``.
        test_fraction: fraction of samples held out for scoring, in (0, 1).
        seed: seeds the split, the MLP initialisation and its minibatches.
        clip: clip negative test R² (worse than predicting the test mean, which happens for a
            latent that carries no information about the factor, by overfitting noise) to 0.
        hidden, steps, batch_size, learning_rate, activation: MLP settings (``activation`` is
            ``"tanh"`` or ``"relu"``).
        knn_neighbors: ``k`` of the k-NN regressor.

    Returns:
        ``float64`` array ``[n_z_blocks, n_s_blocks]`` (``[K_z, K_s]`` without blocks).

    Raises:
        ValueError: on NaN/Inf, wrong rank, mismatched N, ``N < 8``, ``K = 0``, a constant factor
            column, invalid blocks, an unknown regressor or invalid MLP settings.

    Notes:
        The number depends on the regressor's capacity, so always report the regressor with it.
        On a *discrete* grid every state is a distinct point of a slightly rotated latent, so a
        flexible enough 1-D regressor can "predict" the other factor from the tiny offsets
        between states (docs/ARCHITECTURE.md, "Metrics notes").  Measured on a 6x6 grid, N=2000, seeds 0-2
        (``tests/test_metrics.py::test_rotated_grid_leakage``), max off-diagonal R²:

        ==========  =========  ===========  =========
        rotation    k-NN (10)  MLP default  linear
        ==========  =========  ===========  =========
        0.05 rad    1.00       0.001-0.008  0.00-0.01
        0.1 rad     1.00       0.03-0.06    0.01-0.02
        0.2 rad     1.00       0.10         0.04-0.08
        ==========  =========  ===========  =========

        (the linear value is about sin² of the angle, the share of the other factor's variance
        in the latent).  The default MLP is smooth at the scale of the grid spacing; larger
        learning rates, ReLU units or many more steps fit the discrete structure more (lr 3e-2
        gave 0.04-0.12 at 0.05 rad) at the benefit of fitting steep warps such as
        ``tanh(3 s)`` better -- the defaults trade a little fit (R² about 0.97-0.99 on such
        warps) for not reading grid structure.  k-NN is also sensitive to float rounding: a 45°
        rotation built from ``cos(pi/4) != sin(pi/4)`` (they differ in the last bit) gave k-NN
        R² about 0.9 on a grid latent that only carries ``x - y``.  A continuous 45° rotation is
        detected by every regressor (R² about 0.5 everywhere).  :func:`axis_leak` measures the
        mixing directly from transitions, without a regressor.
    """
    opts = _Opts(
        regressor,
        test_fraction,
        seed,
        clip,
        hidden,
        steps,
        batch_size,
        learning_rate,
        activation,
        knn_neighbors,
    )
    z2, z_implied = _samples("z", z, allow_blocks=True)
    s2, s_implied = _samples("s", s, allow_blocks=True)
    n = _same_n(z=z2, s=s2)
    _check_n(n)
    zb = _blocks("z_blocks", z_blocks, z2.shape[1], z_implied)
    sb = _blocks("s_blocks", s_blocks, s2.shape[1], s_implied)
    _nonconstant("s", s2)
    in_blocks = [b for b in zb for _ in sb]
    out_blocks = [b for _ in zb for b in sb]
    r2 = _pair_r2(z2, s2, in_blocks, out_blocks, np.arange(len(in_blocks)), opts)
    return r2.reshape(len(zb), len(sb))


def baseline_r2(
    s,
    *,
    s_blocks: BlockSpec = None,
    regressor: Regressor = "mlp",
    test_fraction: float = 0.25,
    seed: int = 0,
    clip: bool = True,
    hidden: int = 32,
    steps: int = 1000,
    batch_size: int = 256,
    learning_rate: float = 1e-2,
    activation: str = "tanh",
    knn_neighbors: int = 10,
) -> np.ndarray:
    """Baselines ``b_j`` of Eq. 4.32: R² of predicting factor ``s_j`` from all *other* factors.

    Same protocol and regressor family as :func:`r2_matrix` (the regressor's input is the
    ``K_s - 1`` other factor columns, or all columns outside block ``j``).  For independent
    factors ``b_j`` is about 0; for Taxi the passenger position is partly predictable from the
    taxi position (§4.6.1).  With a single factor (nothing else to predict from) ``b = [0]``.

    Args:
        s: ground-truth factors ``[N, K_s]`` or ``[N, K_s, d_block]``.
        s_blocks, regressor, ...: as in :func:`r2_matrix`.

    Returns:
        ``float64`` array ``[n_s_blocks]``.
    """
    opts = _Opts(
        regressor,
        test_fraction,
        seed,
        clip,
        hidden,
        steps,
        batch_size,
        learning_rate,
        activation,
        knn_neighbors,
    )
    s2, implied = _samples("s", s, allow_blocks=True)
    _check_n(s2.shape[0])
    sb = _blocks("s_blocks", s_blocks, s2.shape[1], implied)
    _nonconstant("s", s2)
    all_cols = np.arange(s2.shape[1])
    others = [np.setdiff1d(all_cols, b) for b in sb]
    todo = [j for j, o in enumerate(others) if o.size]
    b = np.zeros(len(sb))
    if todo:
        ins, outs = [others[j] for j in todo], [sb[j] for j in todo]
        b[todo] = _pair_r2(s2, s2, ins, outs, np.asarray(todo), opts)
    return b


def corrected_r2(R, s=None, *, baseline=None, eps: float = 1e-6, **regressor_kwargs) -> np.ndarray:
    r"""Baseline-corrected R² matrix, Eq. 4.32.

    .. math:: R^2_{\mathrm{corr},ij} = \frac{\max(R^2_{ij} - b_j, 0)}{1 - b_j}

    where ``b_j`` is the R² achievable for factor ``j`` from all other ground-truth factors
    (:func:`baseline_r2`).  A latent that only knows what the other factors already reveal about
    ``s_j`` gets 0; a latent that determines ``s_j`` keeps 1.

    Give either the baselines (``baseline=``) or the factors ``s`` (then ``baseline_r2(s,
    **regressor_kwargs)`` is computed, which should use the same regressor as ``R``).

    A factor fully predictable from the others (``1 - b_j <= eps``) has no information left to
    attribute to any latent: its column is set to 0 and a ``RuntimeWarning`` names it.  (0 rather
    than NaN so that Hungarian alignment and the scores stay defined; the warning says that this
    factor's diagonal entry is not meaningful.)

    Args:
        R: R² matrix ``[K_z, K_s]`` (finite).
        s: ground-truth factors ``[N, K_s]``, used only when ``baseline`` is None.
        baseline: ``b`` of shape ``[K_s]`` with values in [0, 1].
        eps: threshold on ``1 - b_j`` below which a column is zeroed.
        **regressor_kwargs: forwarded to :func:`baseline_r2`.

    Returns:
        ``float64`` array ``[K_z, K_s]`` with values in [0, 1] when ``R`` is in [0, 1].
    """
    r = _matrix("R", R)
    if (baseline is None) == (s is None):
        raise ValueError("corrected_r2 needs exactly one of s (to compute baselines) or baseline=")
    if baseline is None:
        baseline = baseline_r2(s, **regressor_kwargs)
    elif regressor_kwargs:
        raise ValueError(
            f"regressor options {sorted(regressor_kwargs)} are only used with s=, not baseline="
        )
    b = _vector("baseline", baseline)
    if b.size != r.shape[1]:
        raise ValueError(
            f"baseline must have one value per column of R ({r.shape[1]}); got {b.size}"
        )
    if (b < 0).any() or (b > 1).any():
        raise ValueError(
            f"baseline values must lie in [0, 1]; got min {b.min():.4g}, max {b.max():.4g}"
        )
    full = 1.0 - b <= eps
    if full.any():
        warnings.warn(
            f"factor column(s) {np.flatnonzero(full).tolist()} are fully predictable from the other "
            f"factors (b_j >= 1 - {eps:g}); their corrected R² is set to 0",
            RuntimeWarning,
            stacklevel=2,
        )
    denom = np.where(full, 1.0, 1.0 - b)
    out = np.maximum(r - b, 0.0) / denom
    out[:, full] = 0.0
    return out


# --------------------------------------------------------------------------------------------
# alignment and aggregate scores
# --------------------------------------------------------------------------------------------


def hungarian_align(R) -> tuple[np.ndarray, np.ndarray]:
    """Permute the rows (latents) of ``R`` to maximise the diagonal (§3.3, Kuhn 1955).

    Solved exactly with ``scipy.optimize.linear_sum_assignment(R, maximize=True)``.

    * ``K_z >= K_s``: ``K_s`` latents are matched, one per factor; row ``j < K_s`` of the result
      is the latent matched to factor ``j``, and the ``K_z - K_s`` unmatched latents follow in
      their original order.  Shape ``[K_z, K_s]``.
    * ``K_z < K_s``: every latent is matched, and a factor without a latent gets a row of zeros
      (it is captured by no latent), marked ``-1`` in ``perm``.  Shape ``[K_s, K_s]``.

    Args:
        R: ``[K_z, K_s]`` finite matrix (larger = better match).

    Returns:
        ``(R_aligned, perm)`` with ``R_aligned[k] = R[perm[k]]`` (zeros where ``perm[k] = -1``);
        ``perm`` is an ``int64`` array of length ``max(K_z, K_s)``.
    """
    from scipy.optimize import linear_sum_assignment

    r = _matrix("R", R)
    kz, ks = r.shape
    rows, cols = linear_sum_assignment(r, maximize=True)
    match = np.full(ks, -1, np.int64)
    match[cols] = rows
    unmatched = np.setdiff1d(np.arange(kz), rows)
    perm = np.concatenate([match, unmatched]).astype(np.int64)
    aligned = np.zeros((perm.size, ks))
    aligned[perm >= 0] = r[perm[perm >= 0]]
    return aligned, perm


def factorization_scores(R, *, align: bool = True) -> dict[str, float]:
    r"""Aggregate scores of an R² matrix (Tables 3.2, 3.3, 4.2).

    With ``K = K_s`` factors and ``R`` aligned (row ``i < K`` matched to factor ``i``):

    * ``diag`` -- mean diagonal :math:`\frac1K \sum_i R_{ii}` (§3.3; ideal 1);
    * ``off_ch3`` -- the Chapter 3 off-diagonal score
      :math:`\frac1K \sum_i (1 - R_{ii} / \sum_j R_{ij})`, the share of each matched latent's
      R² mass lying off its diagonal (ideal 0).  A matched latent whose row is all zero holds no
      off-diagonal information: its term is 0 (its failure shows in ``diag``);
    * ``off_mean`` -- mean of the off-diagonal entries (the :math:`\bar o` of §4.6.1);
    * ``off_max`` -- the largest off-diagonal entry (:math:`\bar o_{max}`, "Max" in Table 3.2).

    "Off-diagonal" means every entry except the matched ``R_ii`` (``i < K``): entries of
    unmatched extra latents (``K_z > K_s``) count as off-diagonal for ``off_mean``/``off_max``;
    ``off_ch3`` follows the thesis formula over the ``K`` matched latents.  With
    ``K_z < K_s`` missing latents are zero rows (see :func:`hungarian_align`).  With a single
    entry (1x1) ``off_mean = off_max = 0``.

    Args:
        R: non-negative ``[K_z, K_s]`` matrix (e.g. :func:`r2_matrix` or :func:`corrected_r2`).
        align: align rows with :func:`hungarian_align` first; otherwise row ``i`` is taken as the
            latent of factor ``i``.

    Returns:
        ``{"diag", "off_ch3", "off_mean", "off_max"}`` as Python floats.
    """
    r = _matrix("R", R, nonneg=True)
    if align:
        r, _ = hungarian_align(r)
    elif r.shape[0] < r.shape[1]:
        r = np.vstack([r, np.zeros((r.shape[1] - r.shape[0], r.shape[1]))])
    k = r.shape[1]
    d = np.diag(r[:k])
    rowsum = r[:k].sum(1)
    share = np.divide(d, rowsum, out=np.ones_like(d), where=rowsum > 0)
    off = np.ones(r.shape, bool)
    off[np.arange(k), np.arange(k)] = False
    offv = r[off]
    return {
        "diag": float(d.mean()),
        "off_ch3": float(np.mean(1.0 - share)),
        "off_mean": float(offv.mean()) if offv.size else 0.0,
        "off_max": float(offv.max()) if offv.size else 0.0,
    }


def off_ch3_lower_bound(off_max, k: int):
    r"""The least ``off_ch3`` a square ``K x K`` matrix with entries in ``[0, 1]`` and largest
    off-diagonal entry ``off_max`` can have: ``off_max / (2 K)``.

    The row holding the largest off-diagonal entry ``m`` contributes
    :math:`1 - R_{ii} / \sum_j R_{ij} \ge m / (R_{ii} + m) \ge m / (1 + m) \ge m / 2` (for
    ``m <= 1``) to the sum, and the other rows at least 0; the bound is reached by
    ``[[1, 1], [0, 1]]``. Being linear in ``m``, it holds for means over seeds too: the mean
    ``off_ch3`` of several matrices is at least ``mean(off_max) / (2 K)``. It assumes one latent per
    factor (``K_z = K_s``, so every row is a matched latent's; with extra latents the largest
    entry may sit in an unmatched row, which ``off_ch3`` ignores). A reported ("Off", "Max") pair
    below the bound cannot come from the ``off_ch3`` formula.

    Args:
        off_max: the largest off-diagonal entry, in ``[0, 1]`` (a float or an array of them).
        k: the number of factors ``K >= 2``.
    """
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 2:
        raise ValueError(f"k must be an integer number of factors >= 2; got {k!r}")
    m = np.asarray(off_max, dtype=float)
    if not np.all(np.isfinite(m)) or np.any((m < 0) | (m > 1)):
        raise ValueError(f"off_max must lie in [0, 1]; got {off_max!r}")
    return m / (2 * k)


def modularity(importance) -> float:
    r"""Modularity of Ridgeway & Mozer (2018), reported in Table 3.1 ("M").

    For a non-negative importance matrix ``I [K_z, K_s]`` (e.g. the R² matrix; R&M use mutual
    information), per latent ``i`` with :math:`\theta_i = \max_j I_{ij}` and the template
    :math:`t_{ij} = 1` at the argmax ``j`` (0 elsewhere):

    .. math::
        \delta_i = \frac{\sum_j (I_{ij} - \theta_i t_{ij})^2}{\theta_i^2 (K_s - 1)}, \qquad
        m_i = 1 - \delta_i .

    So a latent informative about one factor only scores 1, one equally informative about all
    factors scores 0.  The result is the unweighted mean over latents, as in
    ``disentanglement_lib``; a latent whose row is all zero scores 0 there (so dead latents lower
    the score), and with ``K_s = 1`` every informative latent scores 1.

    Args:
        importance: non-negative finite ``[K_z, K_s]`` matrix.

    Returns:
        modularity in [0, 1].
    """
    m = _matrix("importance", importance, nonneg=True)
    ks = m.shape[1]
    theta = m.max(1)
    live = theta > 0
    scores = np.zeros(m.shape[0])
    if ks == 1:
        scores[live] = 1.0
        return float(scores.mean())
    # divide each row by theta first: delta_i = sum_j (I_ij / theta_i - t_ij)^2 / (K_s - 1),
    # algebraically the same and safe from under/overflow of theta_i^2
    rel = m[live] / theta[live, None]
    template = np.zeros_like(rel)
    template[np.arange(rel.shape[0]), rel.argmax(1)] = 1.0
    scores[live] = 1.0 - ((rel - template) ** 2).sum(1) / (ks - 1)
    return float(scores.mean())


def compactness(importance) -> float:
    r"""Compactness, i.e. DCI *completeness* of Eastwood & Williams (2018), Table 3.1 ("C").

    For a non-negative importance matrix ``I [K_z, K_s]``, per factor ``j``:

    .. math::
        p_{ij} = \frac{I_{ij}}{\sum_{i'} I_{i'j}}, \qquad
        C_j = 1 - H_{K_z}(p_{\cdot j}) = 1 + \sum_i p_{ij} \log_{K_z} p_{ij},

    (entropy in base ``K_z``, so ``C_j = 1`` when one latent captures the factor and 0 when all
    latents share it equally), aggregated with the factor weights
    :math:`\rho_j = \sum_i I_{ij} / \sum_{ij} I_{ij}` (as ``disentanglement_lib``'s
    ``dci.completeness``): :math:`C = \sum_j \rho_j C_j`.  A factor with an all-zero column has
    weight 0; an all-zero matrix gives 0 (nothing is captured); with ``K_z = 1`` every
    captured factor has ``C_j = 1``.

    Args:
        importance: non-negative finite ``[K_z, K_s]`` matrix.

    Returns:
        compactness in [0, 1].
    """
    m = _matrix("importance", importance, nonneg=True)
    total = m.sum()
    if total == 0:
        return 0.0
    colsum = m.sum(0)
    rho = colsum / total
    if m.shape[0] == 1:
        return float(rho[colsum > 0].sum())
    p = np.divide(m, colsum, out=np.zeros_like(m), where=colsum > 0)
    plogp = np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)
    c = 1.0 + plogp.sum(0) / np.log(m.shape[0])
    return float(np.sum(rho * c))


def axis_leak(z, z_next, s, s_next, *, atol: float = 1e-8) -> np.ndarray:
    r"""Regressor-free leak check: how far each latent moves when one factor moves.

    Over the transitions in which exactly one ground-truth factor ``s_j`` changes (``|Δs| > atol``
    only in column ``j``), the mean movement of latent ``i`` per unit move of ``s_j``,
    :math:`M_{ij} = \mathrm{mean}\,|\Delta z_i| / |\Delta s_j|`, is normalised per latent:

    .. math:: L_{ij} = M_{ij} / \sum_{j'} M_{ij'} ,

    the share of latent ``i``'s movement caused by factor ``j`` (scale free).  For a latent space
    rotated by angle :math:`\phi` from a grid, :math:`L = |\cos\phi| / (|\cos\phi| + |\sin\phi|)`
    on the matched entries: a 0.05-rad rotation leaks 4.8%, no matter how a regressor would read
    the discrete grid (docs/ARCHITECTURE.md "Metrics notes").  A latent that never moves gets a zero row.
    A factor that never changes alone cannot be assessed: its column is NaN (with a
    ``RuntimeWarning``; replace it, e.g. ``np.nan_to_num``, before :func:`hungarian_align`).

    Args:
        z, z_next: latents before/after each transition, ``[N, K_z]``.
        s, s_next: ground-truth factors before/after, ``[N, K_s]``.
        atol: a factor counts as changed when ``|Δs_j| > atol``.

    Returns:
        ``float64`` array ``[K_z, K_s]``, rows summing to 1 (over assessable factors).
    """
    z0, _ = _samples("z", z, allow_blocks=False)
    z1, _ = _samples("z_next", z_next, allow_blocks=False)
    s0, _ = _samples("s", s, allow_blocks=False)
    s1, _ = _samples("s_next", s_next, allow_blocks=False)
    _same_n(z=z0, z_next=z1, s=s0, s_next=s1)
    if z0.shape != z1.shape or s0.shape != s1.shape:
        raise ValueError(
            f"z/z_next and s/s_next must have equal shapes; got {z0.shape}/{z1.shape} and "
            f"{s0.shape}/{s1.shape}"
        )
    dz, ds = np.abs(z1 - z0), np.abs(s1 - s0)
    moved = ds > atol
    single = moved.sum(1) == 1
    which = moved.argmax(1)
    m = np.full((z0.shape[1], s0.shape[1]), np.nan)
    for j in range(s0.shape[1]):
        rows = single & (which == j)
        if rows.any():
            m[:, j] = (dz[rows] / ds[rows, j][:, None]).mean(0)
    missing = np.flatnonzero(np.isnan(m[0]))
    if missing.size:
        warnings.warn(
            f"factor(s) {missing.tolist()} never change alone in these transitions; their "
            "axis_leak column is NaN",
            RuntimeWarning,
            stacklevel=2,
        )
    total = np.nansum(m, axis=1, keepdims=True)
    return np.divide(m, total, out=np.where(np.isnan(m), np.nan, 0.0), where=total > 0)


# --------------------------------------------------------------------------------------------
# mutual information (Chapter 5)
# --------------------------------------------------------------------------------------------


def mi_matrix(s, z, *, n_neighbors: int = 3, seed: int = 0) -> np.ndarray:
    """k-NN mutual information between every ground feature and every latent (§5.4.1, Fig. 5.2).

    ``MI[j, i]`` estimates :math:`I(s_j; z_i)` in nats with the Kraskov-Stögbauer-Grassberger
    estimator of ``sklearn.feature_selection.mutual_info_regression`` (as the thesis, which cites
    Kozachenko & Leonenko 1987 and scikit-learn).  One call per ground feature estimates it
    against all latents at once; scikit-learn scales each variable to unit variance and adds
    ``1e-10``-scale noise (seeded by ``random_state=seed``) to break ties, so the result is
    deterministic.  Estimates are clipped at 0 by scikit-learn, and a constant column (feature or
    latent) carries no information: its MI is 0.

    Args:
        s: ground features ``[N, K_s]``.
        z: latents ``[N, K_z]``.
        n_neighbors: ``k`` of the estimator (scikit-learn's default 3).
        seed: ``random_state`` for the tie-breaking noise.

    Returns:
        ``float64`` array ``[K_s, K_z]`` (note the order: rows are ground features).
    """
    from sklearn.feature_selection import mutual_info_regression

    s2, _ = _samples("s", s, allow_blocks=False)
    z2, _ = _samples("z", z, allow_blocks=False)
    n = _same_n(s=s2, z=z2)
    if not isinstance(n_neighbors, int | np.integer) or n_neighbors < 1:
        raise ValueError(f"n_neighbors must be a positive integer; got {n_neighbors!r}")
    if n <= n_neighbors:
        raise ValueError(f"need more samples than n_neighbors={n_neighbors}; got N={n}")
    out = np.empty((s2.shape[1], z2.shape[1]))
    for j in range(s2.shape[1]):
        out[j] = mutual_info_regression(
            z2,
            s2[:, j],
            discrete_features=False,
            n_neighbors=int(n_neighbors),
            random_state=seed,
        )
    return out


# --------------------------------------------------------------------------------------------
# aggregate statistics
# --------------------------------------------------------------------------------------------


def iqm_iqr(x) -> tuple[float, float]:
    """Interquartile mean and interquartile range (Table 4.1; Agarwal et al. 2021).

    ``iqm = scipy.stats.trim_mean(x, 0.25)`` (mean of the middle 50% after cutting the lowest
    and highest quarter), ``iqr = p75 - p25`` (``numpy.percentile``, linear interpolation).

    Args:
        x: 1-D finite array of scores (e.g. one per seed and domain), at least one value.

    Returns:
        ``(iqm, iqr)`` as floats.
    """
    from scipy.stats import trim_mean

    a = _vector("x", x)
    p25, p75 = np.percentile(a, [25, 75])
    return float(trim_mean(a, 0.25)), float(p75 - p25)


def mean_ci95(x) -> tuple[float, float]:
    """Mean and half-width of its Student-t 95% confidence interval (Tables 3.1-3.3).

    ``half = t_{0.975, n-1} * std(x, ddof=1) / sqrt(n)``.  With a single value the spread is
    unknown: the half-width is ``nan`` (never 0, so one seed is not mistaken for a precise one).

    Args:
        x: 1-D finite array (e.g. one value per seed).

    Returns:
        ``(mean, half_width)`` as floats.
    """
    from scipy.stats import t

    a = _vector("x", x)
    if a.size == 1:
        return float(a[0]), float("nan")
    half = t.ppf(0.975, a.size - 1) * a.std(ddof=1) / np.sqrt(a.size)
    return float(a.mean()), float(half)


def seed_spread(x) -> tuple[float, float, str]:
    """Mean over seeds with the spread that means something at that number of seeds.

    With 3 or more values: the Student-t 95% half-width of :func:`mean_ci95`. With 2, that
    interval is ``12.7 * std / sqrt(2)`` wide and routinely runs past [0, 1] for an R², which a
    reader takes for a bug: the sample standard deviation (``ddof=1``) is reported instead, and
    the label says so. With 1 value the spread is ``nan``.

    Args:
        x: 1-D finite array, one value per seed.

    Returns:
        ``(mean, spread, label)``, ``label`` one of ``"95% CI, n = N"``, ``"std, n = 2"``, ``"one seed"``.
    """
    a = _vector("x", x)
    if a.size >= 3:
        mean, half = mean_ci95(a)
        return mean, half, f"95% CI, n = {a.size}"
    if a.size == 2:
        return float(a.mean()), float(a.std(ddof=1)), "std, n = 2"
    return float(a[0]), float("nan"), "one seed"


def nmse(pred, target, *, per_column: bool = False):
    """Normalised mean squared error (Figure 3.5b): ``MSE / Var(target)`` per column.

    For column ``d``: ``mean_n (pred_nd - target_nd)^2 / var_n(target_nd)`` with the population
    variance (``ddof=0``), so predicting the target's mean scores exactly 1 and a perfect model 0.
    The overall value is the mean over columns, each factor weighing equally whatever its scale.

    Args:
        pred, target: equal shapes ``[N]`` or ``[N, D]``, ``N >= 2``.
        per_column: return the ``[D]`` array instead of its mean.

    Returns:
        a float, or a ``float64`` array ``[D]`` when ``per_column``.
    """
    p, t = _as_float("pred", pred), _as_float("target", target)
    if p.shape != t.shape:
        raise ValueError(f"pred and target must have the same shape; got {p.shape} and {t.shape}")
    if p.ndim == 1:
        p, t = p[:, None], t[:, None]
    p, _ = _samples("pred", p, allow_blocks=False)
    t, _ = _samples("target", t, allow_blocks=False)
    if t.shape[0] < 2:
        raise ValueError(f"nmse needs at least 2 samples; got N={t.shape[0]}")
    _nonconstant("target", t)
    per = ((p - t) ** 2).mean(0) / t.var(0)
    return per if per_column else float(per.mean())
