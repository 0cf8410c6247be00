"""Evaluation metrics of the thesis, as pure functions of arrays.

Everything here takes NumPy-compatible arrays and returns NumPy ``float64`` arrays or Python
floats; nothing depends on a training run.  Array conventions follow the rest of ``actlib``:
samples on the leading axis, latents ``z: [N, K_z]`` (or ``[N, K_z, d_block]`` for block
latents), ground-truth factors ``s: [N, K_s]`` (or ``[N, K_s, d_block]``).

Contents, by thesis section (one submodule per job; import the names from ``actlib.metrics``):

* :mod:`~actlib.metrics.r2`: :func:`r2_matrix` -- the factor-wise regression matrix ``R_ij`` of
  the evaluation protocol (§3.3 "Evaluation Protocol", §4.6.1, block version §6.7.2);
  :func:`baseline_r2`, :func:`corrected_r2` -- the correlation-corrected matrix, Eq. 4.32.
* :mod:`~actlib.metrics.regressors`: the regressors ``h_ij`` behind them and their settings,
  :class:`RegressorSettings` (``"mlp"``, ``"linear"``, ``"knn"``, :data:`REGRESSORS`).
* :mod:`~actlib.metrics.alignment`: :func:`hungarian_align` -- the permutation that maximises the
  diagonal (§3.3 "Quantitative results", Kuhn 1955); :func:`factorization_scores` -- mean
  diagonal, the Chapter 3 off-diagonal score, the Chapter 4 mean/max off-diagonal (Tables 3.2,
  4.2); :func:`off_ch3_lower_bound`.
* :mod:`~actlib.metrics.dci`: :func:`modularity`, :func:`compactness` -- Table 3.1 (Ridgeway &
  Mozer 2018; DCI completeness, Eastwood & Williams 2018).
* :mod:`~actlib.metrics.leak`: :func:`axis_leak` -- a regressor-free check on transitions (see
  docs/ARCHITECTURE.md "Metrics notes").
* :mod:`~actlib.metrics.mi`: :func:`mi_matrix` -- k-NN mutual information matrix of §5.4.1
  (Figure 5.2).
* :mod:`~actlib.metrics.stats`: :func:`iqm_iqr`, :func:`mean_ci95`, :func:`seed_spread`,
  :func:`nmse` -- the aggregate statistics reported in the tables (IQM/IQR of Table 4.1, mean ±
  95% CI of Tables 3.1-3.3, NMSE of Figure 3.5b).

Every function validates its inputs before doing any expensive work (with the shared checks of
:mod:`actlib.checks`) and raises ``ValueError`` naming the argument, what it expected and what it
received.
"""

# The public names of __all__, then (``name as name``) names outside it that the former
# single-module ``actlib.metrics`` also offered, so that ``from actlib.metrics import X`` keeps
# working for every X it had: the type aliases and MIN_SAMPLES, and the regressors' private
# helpers (the tests use ``_split``, ``_Opts`` and ``_pair_r2``).  The input checks that used to be
# re-exported here (``_as_index``, ``_finite``...) are public in :mod:`actlib.checks`.
from actlib.metrics.alignment import factorization_scores, hungarian_align, off_ch3_lower_bound
from actlib.metrics.dci import compactness, modularity
from actlib.metrics.leak import axis_leak
from actlib.metrics.mi import mi_matrix
from actlib.metrics.r2 import BlockSpec as BlockSpec
from actlib.metrics.r2 import _blocks as _blocks
from actlib.metrics.r2 import baseline_r2, corrected_r2, r2_matrix
from actlib.metrics.regressors import _ACTIVATIONS as _ACTIVATIONS
from actlib.metrics.regressors import MIN_SAMPLES as MIN_SAMPLES
from actlib.metrics.regressors import REGRESSORS, RegressorSettings
from actlib.metrics.regressors import Regressor as Regressor
from actlib.metrics.regressors import _check_n as _check_n
from actlib.metrics.regressors import _linear_fit_predict as _linear_fit_predict
from actlib.metrics.regressors import _mlp_fit_sse as _mlp_fit_sse
from actlib.metrics.regressors import _Opts as _Opts
from actlib.metrics.regressors import _pad as _pad
from actlib.metrics.regressors import _pair_r2 as _pair_r2
from actlib.metrics.regressors import _split as _split
from actlib.metrics.regressors import _sse_mlp as _sse_mlp
from actlib.metrics.regressors import _sse_per_input as _sse_per_input
from actlib.metrics.stats import iqm_iqr, mean_ci95, nmse, seed_spread

__all__ = [
    "REGRESSORS",
    "RegressorSettings",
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
