"""Chapter 4's transcribed thesis tables (:mod:`actlib.experiments.thesis_numbers`).

Besides completeness and hand spot-checks against ``04_nash_acf.md``, these tests check the
tables against each other, asserting only what the printed numbers support:

* Table 4.1 vs Table 4.2.  For the five baselines (3-decimal rows of Table 4.2), IQM and IQR
  (:func:`actlib.metrics.iqm_iqr`: ``trim_mean(x, 0.25)``, linear-interpolation percentiles) of
  the five domain means reproduce Table 4.1 within rounding: 15/15 IQMs and 15/15 IQRs.  For the
  six Nash-ACF / weighted-sum rows (2-decimal in Table 4.2) they do not: only 6/18 IQMs and 2/18
  IQRs agree within rounding (largest gaps 0.056 and 0.278).  No other definition tried does much
  better: fractional trimming (1.25 values per side) 7/18 IQMs, the median 6/18, the mean 3/18;
  for the IQR, ``numpy.percentile`` methods equal to linear at n = 5 (lower, higher, midpoint,
  nearest, inverted_cdf) give 2/18, the others (hazen, weibull, *_unbiased, ...) 4/18 to 7/18
  but lose the baselines' 15/15.  Those rows' IQRs are mostly larger than the IQR of the domain
  means, as if they pooled the 25 per-seed values, but simulated pooled per-seed values (normal
  draws with Table 4.2's means and stds, 5-95% range) do not reproduce several of their IQMs
  either (e.g. ``nash_at`` ō: printed 0.009, pooled 0.015-0.016).  So those rows are not reproducible from
  Table 4.2; they are kept as printed.
* Table 4.3's "Mean" rows are the mean and the *population* std (``ddof=0``) of the four per-seed
  rows: 12/12 means and 12/12 stds agree within rounding (the stds even to the printed digit);
  the sample std (``ddof=1``) agrees for 1/12 only, DoorKey "after" ō, where both print 0.005.
"""

from __future__ import annotations

import numpy as np
import pytest

from actlib.experiments import thesis_numbers as tn
from actlib.metrics import iqm_iqr

BASELINES = ("gcl", "vae", "markov", "dms", "acf")
VARIANTS = ("nash_at", "nash_a", "nash_t", "ws_at", "ws_a", "ws_t")
METHODS = BASELINES + VARIANTS
DOMAINS = ("dbn_diagonal", "dbn_lower_triangular", "dbn_coupled_actions", "dbn_dense_dag",
           "dbn_two_cycle")
METRICS = ("diag", "off_mean", "off_max")
SEEDS = {"taxi": (106, 107, 108, 110), "doorkey": (142, 143, 144, 145)}
EPS = 1e-9


def _pair(v) -> bool:
    return isinstance(v, tuple) and len(v) == 2 and all(isinstance(x, float) for x in v)


def test_keys_match_the_code():
    from actlib.envs import DBN_ENV_NAMES
    from actlib.experiments.nash import VARIANTS as CODE_VARIANTS

    assert set(DOMAINS) == set(DBN_ENV_NAMES)
    assert set(VARIANTS) == set(CODE_VARIANTS)


def test_table_4_1_complete():
    assert tuple(tn.TABLE_4_1) == METHODS
    for method in METHODS:
        assert tuple(tn.TABLE_4_1[method]) == METRICS
        assert all(_pair(v) for v in tn.TABLE_4_1[method].values())


def test_table_4_2_complete():
    assert tuple(tn.TABLE_4_2) == METHODS
    for method in METHODS:
        assert tuple(tn.TABLE_4_2[method]) == DOMAINS
        for domain in DOMAINS:
            assert tuple(tn.TABLE_4_2[method][domain]) == METRICS
            assert all(_pair(v) for v in tn.TABLE_4_2[method][domain].values())


def test_table_4_3_complete():
    assert tn.TABLE_4_3_K == {"taxi": 6, "doorkey": 7}
    assert tuple(tn.TABLE_4_3_PER_SEED) == tuple(tn.TABLE_4_3_MEAN) == ("taxi", "doorkey")
    for domain, seeds in SEEDS.items():
        assert tuple(tn.TABLE_4_3_PER_SEED[domain]) == seeds
        for row in (*tn.TABLE_4_3_PER_SEED[domain].values(), tn.TABLE_4_3_MEAN[domain]):
            assert tuple(row) == ("before", "after")
            assert all(tuple(row[phase]) == METRICS for phase in row)
        for phase in ("before", "after"):
            assert all(_pair(v) for v in tn.TABLE_4_3_MEAN[domain][phase].values())


# Read off 04_nash_acf.md by hand.
@pytest.mark.parametrize("got, printed", [
    (tn.TABLE_4_1["gcl"]["diag"], (0.799, 0.121)),
    (tn.TABLE_4_1["nash_at"]["off_max"], (0.045, 0.174)),
    (tn.TABLE_4_1["ws_t"]["off_mean"], (0.063, 0.072)),
    (tn.TABLE_4_2["dms"]["dbn_dense_dag"]["diag"], (0.558, 0.341)),
    (tn.TABLE_4_2["markov"]["dbn_coupled_actions"]["off_max"], (0.723, 0.098)),
    (tn.TABLE_4_2["acf"]["dbn_two_cycle"]["diag"], (0.758, 0.263)),
    (tn.TABLE_4_2["nash_at"]["dbn_diagonal"]["diag"], (0.98, 0.00)),
    (tn.TABLE_4_2["ws_a"]["dbn_dense_dag"]["off_mean"], (0.00, 0.01)),
    (tn.TABLE_4_2["nash_t"]["dbn_two_cycle"]["off_max"], (0.49, 0.12)),
    (tn.TABLE_4_3_PER_SEED["taxi"][110]["before"]["off_max"], 0.519),
    (tn.TABLE_4_3_PER_SEED["doorkey"][143]["after"]["off_max"], 0.196),
    (tn.TABLE_4_3_MEAN["doorkey"]["before"]["off_max"], (0.399, 0.187)),
])
def test_spot_checks(got, printed):
    assert got == printed


def _table_4_1_agreement(methods):
    """(IQM agreements, IQR agreements, cells) of Table 4.2's domain means vs Table 4.1."""
    n_iqm = n_iqr = n = 0
    for method in methods:
        # Table 4.2 rounding h per value; Table 4.1 adds 0.0005.  IQM of 5 = mean of the middle 3
        # (error <= h); the IQR's quartiles are order statistics x[1], x[3] (error <= 2h).
        h = 0.0005 if method in BASELINES else 0.005
        for metric in METRICS:
            means = [tn.TABLE_4_2[method][d][metric][0] for d in DOMAINS]
            iqm, iqr = iqm_iqr(means)
            printed_iqm, printed_iqr = tn.TABLE_4_1[method][metric]
            n_iqm += abs(iqm - printed_iqm) <= h + 0.0005 + EPS
            n_iqr += abs(iqr - printed_iqr) <= 2 * h + 0.0005 + EPS
            n += 1
    return n_iqm, n_iqr, n


def test_table_4_1_baselines_are_iqm_iqr_of_table_4_2_domain_means():
    assert _table_4_1_agreement(BASELINES) == (15, 15, 15)


def test_table_4_1_variants_not_reproducible_from_table_4_2():
    # Documented finding, not a property of the method: see the module docstring.
    assert _table_4_1_agreement(VARIANTS) == (6, 2, 18)


def test_table_4_3_mean_rows_use_population_std():
    n_mean = n_pop = n_sample = n = 0
    for domain, rows in tn.TABLE_4_3_PER_SEED.items():
        for phase in ("before", "after"):
            for metric in METRICS:
                x = np.array([row[phase][metric] for row in rows.values()])
                mean, std = tn.TABLE_4_3_MEAN[domain][phase][metric]
                # Per-seed values are rounded to 3 decimals (moves the mean and the population
                # std by <= 0.0005); the printed row adds 0.0005.
                n_mean += abs(x.mean() - mean) <= 0.001 + EPS
                n_pop += abs(x.std(ddof=0) - std) <= 0.001 + EPS
                n_sample += abs(x.std(ddof=1) - std) <= 0.001 + EPS
                n += 1
    # Sample std agrees only for DoorKey "after" o-bar (0.0047 vs 0.0054, both print as 0.005).
    assert (n_mean, n_pop, n_sample, n) == (12, 12, 1, 12)
