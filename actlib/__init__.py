"""actlib: the shared JAX library of the book *Action-driven Learning of Structured Representations*.

Public API (stable names used by the chapters and tests):

* run modes: :func:`mode`, :func:`by_mode`, :func:`seeds`
* data: :class:`Transitions`, :func:`train_test_split`, :func:`minibatches`,
  :func:`random_mlp_mixing`, :func:`cached_dataset`
* training: :func:`fit`, :class:`FitResult`, :class:`TrainingDivergedError`
* metrics: :func:`r2_matrix`, :func:`hungarian_align`, :func:`baseline_r2`,
  :func:`corrected_r2`, :func:`factorization_scores`, :func:`modularity`, :func:`compactness`,
  :func:`axis_leak`, :func:`mi_matrix`, :func:`iqm_iqr`, :func:`mean_ci95`, :func:`seed_spread`, :func:`nmse`
* submodules: :mod:`actlib.assets` (external files), :mod:`actlib.checks` (the argument checks
  every package uses, one error style), :mod:`actlib.results` (cached full runs),
  :mod:`actlib.tabular` (tabular dynamic programming), :mod:`actlib.envs`, :mod:`actlib.nn`,
  :mod:`actlib.methods`, :mod:`actlib.viz` (imported on demand: they pull in matplotlib,
  gymnasium or minigrid)
"""

from actlib import assets, checks, results, tabular
from actlib._version import __version__
from actlib.config import by_mode, mode, seeds
from actlib.data import (
    MLPMixing,
    Transitions,
    cached_dataset,
    minibatches,
    random_mlp_mixing,
    train_test_split,
)
from actlib.metrics import (
    REGRESSORS,
    axis_leak,
    baseline_r2,
    compactness,
    corrected_r2,
    factorization_scores,
    hungarian_align,
    iqm_iqr,
    mean_ci95,
    mi_matrix,
    modularity,
    nmse,
    r2_matrix,
    seed_spread,
)
from actlib.train import FitResult, TrainingDivergedError, fit

__all__ = [
    "__version__",
    "assets",
    "checks",
    "results",
    "tabular",
    "by_mode",
    "mode",
    "seeds",
    "MLPMixing",
    "Transitions",
    "cached_dataset",
    "minibatches",
    "random_mlp_mixing",
    "train_test_split",
    "FitResult",
    "TrainingDivergedError",
    "fit",
    "REGRESSORS",
    "axis_leak",
    "baseline_r2",
    "compactness",
    "corrected_r2",
    "factorization_scores",
    "hungarian_align",
    "iqm_iqr",
    "mean_ci95",
    "seed_spread",
    "mi_matrix",
    "modularity",
    "nmse",
    "r2_matrix",
]
