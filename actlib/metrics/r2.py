"""The factor-wise R² matrix, its baselines and their correction (§3.3, §4.6.1, Eq. 4.32).

* :func:`r2_matrix` -- ``R[i, j]`` = test-split R² of a regressor ``h_ij: z_i -> s_j``,
  ``float64 [K_z, K_s]`` (or ``[n_z_blocks, n_s_blocks]`` with blocks, §6.7.2);
* :func:`baseline_r2` -- ``b_j``, the R² of ``s_j`` from all other factors, ``[K_s]``;
* :func:`corrected_r2` -- ``max(R_ij - b_j, 0) / (1 - b_j)``, Eq. 4.32, ``[K_z, K_s]``.

The regressors and their settings (:class:`~actlib.metrics.regressors.RegressorSettings`) are in
:mod:`actlib.metrics.regressors`.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from actlib import checks
from actlib.metrics.regressors import Regressor, RegressorSettings, _check_n, _pair_r2

__all__ = ["BlockSpec", "r2_matrix", "baseline_r2", "corrected_r2"]

BlockSpec = int | Sequence[Sequence[int]] | None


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
        (``regressor`` to ``knn_neighbors`` are the fields of :class:`RegressorSettings`, which
        validates them and holds the same defaults.)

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
    opts = RegressorSettings(
        regressor=regressor,
        test_fraction=test_fraction,
        seed=seed,
        clip=clip,
        hidden=hidden,
        steps=steps,
        batch_size=batch_size,
        learning_rate=learning_rate,
        activation=activation,
        knn_neighbors=knn_neighbors,
    )
    z2, z_implied = checks.samples("z", z, allow_blocks=True)
    s2, s_implied = checks.samples("s", s, allow_blocks=True)
    n = checks.same_n(z=z2, s=s2)
    _check_n(n)
    zb = _blocks("z_blocks", z_blocks, z2.shape[1], z_implied)
    sb = _blocks("s_blocks", s_blocks, s2.shape[1], s_implied)
    checks.nonconstant("s", s2)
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
    opts = RegressorSettings(
        regressor=regressor,
        test_fraction=test_fraction,
        seed=seed,
        clip=clip,
        hidden=hidden,
        steps=steps,
        batch_size=batch_size,
        learning_rate=learning_rate,
        activation=activation,
        knn_neighbors=knn_neighbors,
    )
    s2, implied = checks.samples("s", s, allow_blocks=True)
    _check_n(s2.shape[0])
    sb = _blocks("s_blocks", s_blocks, s2.shape[1], implied)
    checks.nonconstant("s", s2)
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
        R: R² matrix ``[K_z, K_s]``: finite, every entry at most 1 (up to 1e-9 of rounding;
            unclipped negative entries are valid).
        s: ground-truth factors ``[N, K_s]``, used only when ``baseline`` is None.
        baseline: ``b`` of shape ``[K_s]`` with values in [0, 1].
        eps: threshold on ``1 - b_j`` below which a column is zeroed.
        **regressor_kwargs: forwarded to :func:`baseline_r2`.

    Returns:
        ``float64`` array ``[K_z, K_s]`` with values in [0, 1] when ``R`` is in [0, 1].

    Raises:
        ValueError: ``R`` not a finite matrix or above 1, ``baseline`` not ``[K_s]`` values in
            [0, 1], both or neither of ``s`` and ``baseline``, or ``eps`` not a finite number >= 0.
    """
    r = checks.matrix("R", R)
    checks.at_most_one("R", r)
    eps = checks.non_negative("eps", eps)
    if (baseline is None) == (s is None):
        raise ValueError("corrected_r2 needs exactly one of s (to compute baselines) or baseline=")
    if baseline is None:
        baseline = baseline_r2(s, **regressor_kwargs)
    elif regressor_kwargs:
        raise ValueError(
            f"regressor options {sorted(regressor_kwargs)} are only used with s=, not baseline="
        )
    b = checks.vector("baseline", baseline)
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
