"""Aggregate statistics reported in the thesis's tables (over seeds and domains).

* :func:`iqm_iqr` -- interquartile mean and range (Table 4.1; Agarwal et al. 2021);
* :func:`mean_ci95` -- mean ± Student-t 95% confidence half-width (Tables 3.1-3.3);
* :func:`seed_spread` -- the mean with the spread that means something at that number of seeds;
* :func:`nmse` -- normalised mean squared error ``MSE / Var(target)`` of ``[N]`` or ``[N, D]``
  arrays (Figure 3.5b).
"""

from __future__ import annotations

import numpy as np

from actlib import checks

__all__ = ["iqm_iqr", "mean_ci95", "seed_spread", "nmse"]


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

    a = checks.vector("x", x)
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

    a = checks.vector("x", x)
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
    a = checks.vector("x", x)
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

    Raises:
        ValueError: arrays that are not finite, of unequal shapes, with ``N < 2`` or a constant
            target column, or ``per_column`` not ``True`` / ``False``.
    """
    per_column = checks.flag("per_column", per_column)
    p, t = checks.as_float("pred", pred), checks.as_float("target", target)
    if p.shape != t.shape:
        raise ValueError(f"pred and target must have the same shape; got {p.shape} and {t.shape}")
    if p.ndim == 1:
        p, t = p[:, None], t[:, None]
    p, _ = checks.samples("pred", p, allow_blocks=False)
    t, _ = checks.samples("target", t, allow_blocks=False)
    if t.shape[0] < 2:
        raise ValueError(f"nmse needs at least 2 samples; got N={t.shape[0]}")
    checks.nonconstant("target", t)
    per = ((p - t) ** 2).mean(0) / t.var(0)
    return per if per_column else float(per.mean())
