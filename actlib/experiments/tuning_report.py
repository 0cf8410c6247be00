"""Reading Chapter 3's random searches and tuned runs: table rows and verdicts.

Nothing here trains. The searches are the Optuna journals of :mod:`actlib.experiments.tuning`
(``data/tuning/``); the tuned runs are the stored results ``ch3_<domain>_<method>_tuned``
(:mod:`actlib.experiments.chapter3`), read only when current (:func:`actlib.results.lookup`), and
where a pick's validation learning curve plateaus past the search's budget, the run at the plateau
(``ch3_<domain>_<method>_tuned_plateau``, :func:`actlib.experiments.learning_curves.plateau_cell`).

Verdict rule (the one of :func:`actlib.experiments.ladder_report.compare`): tuned ACF *beats* a
tuned baseline when every ACF seed's mean diagonal R² on the reported evaluation set is above
every baseline seed's, *loses* when every one is below, and *ties* otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from actlib.experiments.chapter3 import TUNED_MODE, TUNED_SEEDS
from actlib.experiments.factorization import DOMAINS, METHODS, make_cell
from actlib.experiments.ladder_report import compare
from actlib.experiments.thesis_numbers import TABLE_3_2
from actlib.experiments.tuning import (
    TRIALS,
    TUNING_SEED,
    finished_trials,
    picked_cell,
    picked_source,
    stored_defaults_score,
    study_name,
    summary,
)
from actlib.results import lookup

__all__ = ["BASELINES", "tuned_diags", "budget_diags", "search_rows", "verdicts", "budget_verdicts", "acf_leads",
           "pick_against_seeds"]


def _seed_diags(values: dict[str, Any] | None) -> list[float] | None:
    return None if values is None else [float(row["diag"]) for row in values["per_seed"]]


def tuned_diags(domain: str, method: str) -> list[float] | None:
    """Per-seed mean diagonal R² of the stored, current tuned run, or None (no finished search,
    or the run is not stored with the search's current pick)."""
    cell = picked_cell(method, domain, TUNED_SEEDS, mode=TUNED_MODE)
    return None if cell is None else _seed_diags(lookup(cell, "full").values)


def budget_diags(domain: str, method: str) -> tuple[int, list[float]] | None:
    """``(steps, per-seed diags)`` of the tuned run at the budget the pick's learning curve
    justifies: the plateau run where the curve plateaus past the search's budget, else the tuned
    run itself. None while the curve or that run is not stored (current)."""
    from actlib.experiments import learning_curves

    if learning_curves.stored_curve(domain, method) is None:
        return None
    cell = learning_curves.plateau_cell(domain, method, TUNED_SEEDS) or picked_cell(method, domain, TUNED_SEEDS,
                                                                                    mode=TUNED_MODE)
    diags = None if cell is None else _seed_diags(lookup(cell, "full").values)
    return None if diags is None else (cell.steps, diags)


def _fmt(values: Sequence[float] | None) -> str | None:
    if not values:
        return None
    mean = sum(values) / len(values)
    return f"{mean:.3f}" if len(values) == 1 else f"{mean:.3f} ({min(values):.3f}–{max(values):.3f}, n = {len(values)})"


def search_rows(domains: Sequence[str] = tuple(DOMAINS), methods: Sequence[str] = tuple(METHODS)) -> list[dict[str, Any]]:
    """One row per (domain, method) with a search: trials finished, the best validation score and
    the defaults' scored as one more trial (:class:`~actlib.experiments.tuning.DefaultsTrial`),
    which of the two the tuned run trains (``picked``, :func:`~actlib.experiments.tuning.picked_source`), the
    search's speed (trials per hour; the share of the trials' full step budgets the pruner let
    them train),
    the tuned run's test score (mean, seed range) and the untuned quick and full cells', beside the
    thesis's."""
    rows = []
    for domain in domains:
        for method in methods:
            done = finished_trials(method, domain, mode=TUNED_MODE)
            if not done:
                continue
            table = summary(method, domain, mode=TUNED_MODE)
            best, speed = table["best_validation"], table["throughput"]
            untuned = {mode: _seed_diags(lookup(make_cell(domain, method, mode=mode), mode).values)
                       for mode in ("quick", "full")}
            defaults = stored_defaults_score(method, domain, mode=TUNED_MODE)
            source = picked_source(method, domain, mode=TUNED_MODE)
            rows.append({
                "domain": domain, "method": method, "trials": f"{min(done, TRIALS)}/{TRIALS}",
                "best validation diag": None if best is None else round(best["value"], 3),
                "defaults: validation diag": "not yet run" if defaults is None else round(defaults, 3),
                "picked": source[0] if source else ("search not finished" if done < TRIALS
                                                    else "defaults not yet run"),
                "trials per hour": speed["trials_per_hour"], "steps trained": speed["steps_share"],
                "tuned: test diag": _fmt(tuned_diags(domain, method)) or ("search not finished" if done < TRIALS
                                                                          else "not yet run"),
                "untuned quick: test diag": _fmt(untuned["quick"]) or "not stored",
                "untuned full: test diag": _fmt(untuned["full"]) or "not stored",
                "thesis diag": TABLE_3_2.get(method, {}).get(domain, {}).get("diag", (None,))[0],
                "source": f"ours: data/tuning/{study_name(method, domain, TUNED_MODE)}.jsonl, stored runs",
            })
    return rows


#: The baselines tuned ACF is compared with, in Table 3.2's order.
BASELINES = ("gcl", "markov", "dms", "vae")


def _comparisons(domain: str, diags_of) -> tuple[list[float], dict[str, list[float]]] | None:
    """ACF's per-seed diags and every stored baseline's on ``domain`` (``diags_of(domain, method)``
    gives a list or None), or None without ACF or without any baseline."""
    acf = diags_of(domain, "acf")
    others = {m: d for m in BASELINES if (d := diags_of(domain, m)) is not None}
    return None if acf is None or not others else (acf, others)


def _sentence(acf: list[float], others: dict[str, list[float]], domain: str) -> str:
    thesis = TABLE_3_2["acf"][domain]["diag"][0]
    against = "; ".join(f"tuned {_NAMES[m]} {_fmt(d)}: ACF {_VERB[compare(acf, d)]} it" for m, d in others.items())
    return f"tuned ACF reaches a mean diagonal R² of {_fmt(acf)} against the thesis's {thesis:.3f}; {against}"


def verdicts(domains: Sequence[str] = tuple(DOMAINS)) -> dict[str, str]:
    """``{domain: sentence}``: tuned ACF against every tuned baseline stored, on the reported data
    at the search's budget, for every domain where ACF and at least one baseline are stored (the
    module docstring's rule)."""
    out = {}
    for domain in domains:
        found = _comparisons(domain, tuned_diags)
        if found is not None:
            out[domain] = _sentence(*found, domain)
    return out


def _budget_seed_diags(domain: str, method: str) -> list[float] | None:
    """The per-seed diags of :func:`budget_diags`, without its step count."""
    found = budget_diags(domain, method)
    return None if found is None else found[1]


def budget_verdicts(domains: Sequence[str] = tuple(DOMAINS)) -> dict[str, str]:
    """``{domain: sentence}``: as :func:`verdicts`, with each method trained to the later of the
    search's budget and its own validation curve's plateau (:func:`budget_diags`)."""
    out = {}
    for domain in domains:
        budgets = {m: b for m in ("acf", *BASELINES) if (b := budget_diags(domain, m)) is not None}
        found = _comparisons(domain, lambda d, m, budgets=budgets: budgets[m][1] if m in budgets else None)
        if found is not None:
            steps = ", ".join(f"{_NAMES[m]} {budgets[m][0]:,}" for m in budgets)
            out[domain] = (f"each trained to the later of the search's budget and its validation curve's plateau "
                           f"(steps: {steps}), " + _sentence(*found, domain))
    return out


def acf_leads(domain: str, *, budgets: bool = False) -> bool | None:
    """Whether tuned ACF beats every stored tuned baseline on ``domain`` (every ACF seed above
    every baseline seed), at the search's budget or (``budgets``) at the curves' budgets; None
    when ACF or every baseline is missing."""
    found = _comparisons(domain, _budget_seed_diags if budgets else tuned_diags)
    return None if found is None else all(compare(found[0], d) == "beats" for d in found[1].values())


def pick_against_seeds(domain: str, method: str) -> str | None:
    """A sentence: the pick's validation score (one training seed) against its five seeds' test
    scores, or None when the tuned run is not stored."""
    diags = tuned_diags(domain, method)
    if diags is None:
        return None
    source, value = picked_source(method, domain, mode=TUNED_MODE)
    picked = "" if source == "search" else " (its defaults)"
    return (f"{_NAMES[method]}'s pick{picked} on {domain} scored {value:.3f} on the validation set with training "
            f"seed {TUNING_SEED}; its {len(diags)} seeds score {min(diags):.3f}–{max(diags):.3f} on the evaluation set")


_NAMES = {"acf": "ACF", "gcl": "GCL", "markov": "Markov", "dms": "DMS", "vae": "VAE"}
_VERB = {"beats": "beats", "loses": "loses to", "ties": "ties with", "above": "is above", "below": "is below"}
