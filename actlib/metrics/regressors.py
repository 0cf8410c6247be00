"""The regressors ``h_ij`` behind the R² matrix: settings, train/test split, test-split SSE.

:func:`actlib.metrics.r2_matrix` and :func:`actlib.metrics.baseline_r2` (§3.3 "Evaluation
Protocol", §4.6.1, Eq. 4.32) fit one regressor per (input block, output block) pair.  This module
holds what they share:

* :class:`RegressorSettings` -- the regressor family (``"mlp"``, ``"linear"``, ``"knn"``) and its
  settings, validated, with the defaults of both functions' keyword arguments;
* :func:`_split` -- the deterministic random train/test split of ``N`` samples;
* the back ends, each returning the test-split SSE of every pair: one jitted JAX program that
  trains all pairs' MLPs at once (:func:`_mlp_fit_sse`, shapes ``x [n, Cz]``, ``y [n, Cs]``,
  pairs ``[P, d]``), closed-form least squares and scikit-learn's k-NN;
* :func:`_pair_r2` -- standardise, split, fit, and return ``R² = 1 - SSE / SST`` per pair ``[P]``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
import optax

from actlib import checks

__all__ = ["REGRESSORS", "MIN_SAMPLES", "Regressor", "RegressorSettings"]

#: Regressor families accepted by :func:`r2_matrix` and :func:`baseline_r2`.
REGRESSORS: tuple[str, ...] = ("mlp", "linear", "knn")
#: Fewest samples :func:`r2_matrix` accepts (so that both splits hold a few points).
MIN_SAMPLES = 8
_ACTIVATIONS = ("tanh", "relu")

Regressor = Literal["mlp", "linear", "knn"]


@dataclass(frozen=True)
class RegressorSettings:
    """The regressor ``h_ij`` of :func:`r2_matrix` and :func:`baseline_r2`, with its settings.

    The two functions take these fields as keyword arguments of the same names and defaults (a
    test checks that the defaults agree) and build one ``RegressorSettings`` from them, which
    validates them all.  ``corrected_r2(R, s, **kwargs)`` forwards the same keywords.  To pass a
    fixed choice around: ``r2_matrix(z, s, **dataclasses.asdict(settings))``.

    Attributes:
        regressor: ``"mlp"`` (default, the thesis's small feed-forward networks), ``"linear"``
            or ``"knn"`` (see :func:`r2_matrix`).
        test_fraction: fraction of samples held out for scoring, in (0, 1).
        seed: seeds the split, the MLP initialisation and its minibatches.
        clip: clip negative test R² to 0.
        hidden, steps, batch_size, learning_rate, activation: MLP settings (``activation`` is
            ``"tanh"`` or ``"relu"``).
        knn_neighbors: ``k`` of the k-NN regressor.

    Raises:
        ValueError: on an unknown regressor or activation, a non-positive integer setting, a
            non-positive learning rate or ``test_fraction`` outside (0, 1).
    """

    regressor: str = "mlp"
    test_fraction: float = 0.25
    seed: int = 0
    clip: bool = True
    hidden: int = 32
    steps: int = 1000
    batch_size: int = 256
    learning_rate: float = 1e-2
    activation: str = "tanh"
    knn_neighbors: int = 10

    def __post_init__(self) -> None:
        checks.fields(self)
        if self.regressor not in REGRESSORS:
            raise ValueError(f"unknown regressor {self.regressor!r}: expected one of {REGRESSORS}")
        if self.activation not in _ACTIVATIONS:
            raise ValueError(
                f"unknown activation {self.activation!r}: expected one of {_ACTIVATIONS}"
            )
        for key in ("hidden", "steps", "batch_size", "knn_neighbors"):
            checks.positive_int(key, getattr(self, key))
        lr, tf = self.learning_rate, self.test_fraction
        checks.positive("learning_rate", lr)
        if not checks.is_real(tf) or not 0 < tf < 1:
            raise ValueError(f"test_fraction must lie in (0, 1); got {tf!r}")


#: The name this class had in the single-file ``actlib.metrics`` (kept for existing callers).
_Opts = RegressorSettings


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


def _sse_mlp(x_tr, y_tr, x_te, y_te, in_blocks, out_blocks, pair_ids, opts: RegressorSettings):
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


def _standardise(a: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """Columns of ``a [N, D]`` centred and scaled by the mean and std of the rows ``tr``.

    A column constant on those rows (e.g. a dead latent) carries no information and is only
    centred. A column so large that its squares overflow (|a| ~ 1e200) or so small that they
    underflow (~1e-170) is divided by its largest magnitude first, so R² does not depend on the
    scale of either argument; other columns take the direct route, unchanged.
    """
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        mu, sd = a[tr].mean(0), a[tr].std(0)
        extreme = ~np.isfinite(mu) | ~np.isfinite(sd) | ((sd == 0) & (np.ptp(a[tr], axis=0) > 0))
    out = (a - mu) / np.where(sd > 0, sd, 1.0) if not extreme.any() else np.empty_like(a, dtype=np.float64)
    if extreme.any():
        plain = ~extreme
        out[:, plain] = (a[:, plain] - mu[plain]) / np.where(sd[plain] > 0, sd[plain], 1.0)
        b = a[:, extreme] / np.abs(a[tr][:, extreme]).max(0)
        mb, sb = b[tr].mean(0), b[tr].std(0)
        out[:, extreme] = (b - mb) / np.where(sb > 0, sb, 1.0)
    return out


def _pair_r2(x, y, in_blocks, out_blocks, pair_ids, opts: RegressorSettings) -> np.ndarray:
    """R² of predicting ``y[:, out_blocks[p]]`` from ``x[:, in_blocks[p]]`` for every pair p."""
    tr, te = _split(x.shape[0], opts.test_fraction, opts.seed)
    xs, ys = _standardise(x, tr), _standardise(y, tr)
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
