"""Does a random search fit its training seed? The rank of the search's seed among a tuned run's seeds.

Every trial of a search (:mod:`actlib.experiments.tuning`, :mod:`actlib.experiments.nash_tuning`)
trains one seed, :data:`~actlib.experiments.tuning.TUNING_SEED`, and the tuned run trains the pick
with five seeds, that one among them, on the same training data. If the seeds were exchangeable
the search's seed would be the best of five in a fifth of the runs and its mean rank would be 3.
A pick chosen for how well *that seed* trained under it (a lucky initialisation, lucky minibatches)
keeps that luck on the evaluation set, so the search's seed ranks higher, and the other four seeds
say what the settings give a new seed. The luck is that of one floating-point path: training is
deterministic on one machine, not across CPU models (``docs/ARCHITECTURE.md``, "Determinism"), and a
toy-domain ACF run is sensitive enough that the same trial retrained on another machine can land
elsewhere in its seeds' spread, so the tuned run keeps the trial's draw only where both ran alike. The untuned runs, whose settings no seed chose, are the
control.

Nothing here trains: it reads the stored, current runs of Chapters 3 and 4 (Chapter 3's tuned and
plateau cells, Chapter 4's tuned toy cells by :func:`actlib.experiments.nash_report.seed_scores`).
A Nash cell counts once, by its ACF pretraining: its adapter variants start from the same encoders,
so their seeds' ranks are not independent of it. Scores are each chapter's reported one: the mean
diagonal R² (Table 3.2), the corrected d̄ (Table 4.2). The R² regressor is seeded with the
training seed; the untuned runs score with the same regressor seeds, so the control covers it too.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from actlib.experiments.tuning import TUNING_SEED

__all__ = ["SIGNIFICANCE", "seed_rank", "rank_rows", "summary", "best_count_p", "verdict", "stored_runs"]

#: One-sided level at which the search's seed is "the best more often than chance" (:func:`verdict`).
SIGNIFICANCE = 0.01

#: Runs: ``{label: {seed: score}}``.
Runs = Mapping[str, Mapping[int, float]]


def seed_rank(scores: Mapping[int, float], seed: int = TUNING_SEED) -> int:
    """The rank of ``seed`` among ``scores`` (1: the best; ties count in its favour).

    Raises:
        KeyError: ``seed`` is not among the scores (named).
    """
    if seed not in scores:
        raise KeyError(f"seed {seed} is not among the run's seeds {sorted(scores)}")
    return 1 + sum(value > scores[seed] for value in scores.values())


def rank_rows(runs: Runs, seed: int = TUNING_SEED, *, source: str) -> list[dict[str, Any]]:
    """One row per run with at least two seeds including ``seed``: the seed's rank, its score and
    the mean of the other seeds."""
    rows = []
    for label, scores in runs.items():
        if seed not in scores or len(scores) < 2:
            continue
        others = [value for s, value in scores.items() if s != seed]
        rows.append({"run": label, "seeds": len(scores), "rank of the search's seed": seed_rank(scores, seed),
                     "its score": float(scores[seed]), "other seeds' mean": float(np.mean(others)),
                     "source": source})
    return rows


def summary(rows: Sequence[dict[str, Any]], kind: str) -> str:
    """A sentence on ``rows`` (:func:`rank_rows`): how often the search's seed is the best, against
    the share exchangeable seeds would give, its mean rank and its lead over the other seeds."""
    if not rows:
        return f"no {kind} run with several seeds is stored yet"
    best = sum(r["rank of the search's seed"] == 1 for r in rows)
    expected = sum(1 / r["seeds"] for r in rows)
    lead = float(np.mean([r["its score"] - r["other seeds' mean"] for r in rows]))
    rank = float(np.mean([r["rank of the search's seed"] for r in rows]))
    middle = float(np.mean([(r["seeds"] + 1) / 2 for r in rows]))
    return (f"in {len(rows)} {kind} runs, seed {TUNING_SEED} is the best of its run's seeds in {best} "
            f"(exchangeable seeds: {expected:.1f}), with mean rank {rank:.2f} (exchangeable: {middle:.1f}), and "
            f"scores {lead:+.3f} above the mean of the other seeds on average")


def best_count_p(rows: Sequence[dict[str, Any]]) -> float:
    """One-sided binomial p-value of the search's seed being the best in as many of ``rows`` as it is,
    were the seeds exchangeable (success probability: the mean of ``1 / seeds`` over the rows)."""
    from scipy.stats import binomtest

    if not rows:
        raise ValueError("rows: no run to test")
    best = sum(r["rank of the search's seed"] == 1 for r in rows)
    chance = float(np.mean([1 / r["seeds"] for r in rows]))
    return float(binomtest(best, len(rows), chance, alternative="greater").pvalue)


def verdict(tuned: Sequence[dict[str, Any]], untuned: Sequence[dict[str, Any]]) -> str:
    """What the ranks say (at :data:`SIGNIFICANCE`): whether the search's seed is the best of the tuned
    runs' seeds more often than chance, and whether the untuned runs (the control) show the same."""
    if not tuned or not untuned:
        return "the tuned and the untuned runs are not both stored yet"
    p_tuned, p_untuned = best_count_p(tuned), best_count_p(untuned)
    if p_tuned >= SIGNIFICANCE:
        return (f"the search's seed is not the best more often than chance (one-sided binomial p = {p_tuned:.2g}): "
                "no sign that the searches fit their training seed")
    if p_untuned < SIGNIFICANCE:
        return (f"the same seed leads the untuned runs too (p = {p_untuned:.2g} there, {p_tuned:.2g} in the tuned "
                "runs), so the lead is not the searches' doing")
    return (f"the search's seed is the best far more often than chance (one-sided binomial p = {p_tuned:.1g}) while "
            f"in the untuned runs it is not (p = {p_untuned:.2g}): a search that scores each trial on one training "
            "seed partly selects that seed's luck rather than the settings, and the five-seed means pay for it")


def stored_runs(*, tuned: bool = True) -> dict[str, dict[int, float]]:
    """``{label: {seed: score}}`` of every stored, current run of Chapters 3 and 4: the tuned ones
    (``tuned``; Chapter 3's at the search's budget and at a curve's plateau) or the untuned full ones."""
    from actlib.experiments import nash_report
    from actlib.experiments.chapter3 import TUNED_MODE, TUNED_SEEDS
    from actlib.experiments.factorization import DOMAINS, METHODS, TOY_DBN_DOMAINS, make_cell
    from actlib.experiments.learning_curves import plateau_cell
    from actlib.experiments.nash import VARIANTS
    from actlib.experiments.tuning import picked_cell
    from actlib.results import lookup

    found: dict[str, dict[int, float]] = {}
    for domain in DOMAINS:
        for method in METHODS:
            cells = ([picked_cell(method, domain, TUNED_SEEDS, mode=TUNED_MODE), plateau_cell(domain, method, TUNED_SEEDS)]
                     if tuned else [make_cell(domain, method, mode="full")])
            for cell in cells:
                values = None if cell is None else lookup(cell, "full").values
                if values is not None:
                    found[cell.name] = {int(row["seed"]): float(row["diag"]) for row in values["per_seed"]}
    for domain in TOY_DBN_DOMAINS:
        for method, rows in nash_report.seed_scores(domain, tuned=tuned).items():
            if method in VARIANTS:  # the same encoders as the cell's ACF
                continue
            found[f"{domain} {method}{' tuned' if tuned else ''}"] = {int(r["seed"]): float(r["diag"]) for r in rows}
    return found
