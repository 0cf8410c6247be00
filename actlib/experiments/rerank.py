"""Picking on several training seeds: a search's best candidates retrained with more seeds.

:mod:`actlib.experiments.seed_selection` finds that the searches fit their training seed: every
trial trains one seed (:data:`~actlib.experiments.tuning.TUNING_SEED`), and the pick keeps that
seed's luck. This is the controlled remedy: the :data:`TOP` best complete trials among a finished
search's first :data:`~actlib.experiments.tuning.TRIALS` (fewer where the pruner let fewer
complete), and the method's defaults (scored as one
more trial, :class:`~actlib.experiments.tuning.DefaultsTrial`), are each trained with the seeds
:data:`RERANK_SEEDS` as well, on the search's training data at its budget, and scored on its
**validation** set. A candidate's score is the mean over the search's seed (the trial's own
score) and those seeds; the best mean is the *re-ranked pick*. The evaluation set is never touched.

A :class:`RerankRun` stores every candidate's per-seed scores
(``<study>_rerank``, e.g. ``ch4_dbn_diagonal_acf_reference_quick_rerank``), and
:func:`reranked_cell` is the tuned run of the re-ranked pick (five seeds, the evaluation set,
``<name>_tuned_reranked``). The re-ranking costs at most ``(TOP + 1) * len(RERANK_SEEDS)`` trainings
at the search's budget beyond the search's trials. Chapter 4 re-ranks ACF's searches on the toy
domains (:func:`actlib.experiments.nash.reranked_table_cell` pretrains the Nash cell on the
re-ranked pick); a comparison between methods needs every method re-ranked alike.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from actlib.experiments.factorization import FactorizationCell, make_cell
from actlib.experiments.protocol import Run
from actlib.experiments.tuning import (
    TUNING_SEED,
    StudyData,
    _search_trials,
    _study,
    _trial_cell,
    cell_trainer,
    config_from_params,
    journal_path,
    stored_defaults_score,
    study_name,
    study_spec,
)

__all__ = ["TOP", "RERANK_SEEDS", "candidates", "RerankRun", "rerank_run", "reranked_pick", "pick_changed",
           "reranked_cell"]

#: How many of the search's best complete trials are retrained (the defaults come on top).
TOP = 3
#: The training seeds each candidate gets beyond the search's own.
RERANK_SEEDS = (1, 2)


def candidates(method: str, domain: str, *, mode: str = "quick", generator: str = "current",
               top: int = TOP) -> list[dict[str, Any]] | None:
    """The candidates of the re-ranking, best first by their seed-0 validation score:
    ``[{"label", "overrides", "seed0"}]`` (``label``: ``"trial <n>"`` or ``"defaults"``). None while
    the search has not finished its trials or its defaults trial is not stored."""
    if not journal_path(method, domain, mode, None, generator).is_file():
        return None
    complete = _search_trials(_study(method, domain, mode, None, generator))
    defaults = stored_defaults_score(method, domain, mode=mode, generator=generator)
    if complete is None or defaults is None:
        return None
    best = sorted(complete, key=lambda t: -t.value)[:top]
    found = [{"label": f"trial {t.number}", "overrides": config_from_params(method, t.params), "seed0": float(t.value)}
             for t in best]
    found.append({"label": "defaults", "overrides": {}, "seed0": defaults})
    return sorted(found, key=lambda c: -c["seed0"])


def _jsonable(overrides: dict[str, Any]) -> dict[str, Any]:
    return {k: (dict(v) if k == "method_config" else v) for k, v in overrides.items()}


@dataclasses.dataclass(frozen=True)
class RerankRun(Run):
    """The re-ranking of one finished search (a :class:`Run`; module docstring).

    Its config names the study, its budget and every candidate's settings and seed-0 score, so a
    record made from other candidates reads as stale.
    """

    method: str
    domain: str
    mode: str = "quick"
    generator: str = "current"

    @property
    def seeds(self) -> tuple[int, ...]:
        return (TUNING_SEED, *RERANK_SEEDS)

    @property
    def name(self) -> str:
        return f"{study_name(self.method, self.domain, self.mode, self.generator)}_rerank"

    @property
    def spec(self):
        """The search's :class:`~actlib.experiments.tuning.StudySpec` (budget, data seeds)."""
        return study_spec(self.method, self.domain, mode=self.mode, generator=self.generator)

    def candidates(self) -> list[dict[str, Any]] | None:
        """:func:`candidates` of the search."""
        return candidates(self.method, self.domain, mode=self.mode, generator=self.generator)

    def as_config(self) -> dict[str, Any]:
        found, spec = self.candidates() or [], self.spec
        return {"spec": spec.attrs(), "seeds": list(self.seeds), "top": TOP, "rerank_seeds": list(RERANK_SEEDS),
                "candidates": [{**c, "overrides": _jsonable(c["overrides"])} for c in found]}

    @property
    def budget(self) -> str:
        return f"{len(self.candidates() or [])} candidates x {len(RERANK_SEEDS)} seeds, {self.spec.steps} steps each"

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """Train every candidate with :data:`RERANK_SEEDS` and score validation:
        ``{"candidates": [{"label", "overrides", "validation": {seed: value}, "mean"}], "pick"}``."""
        found = self.candidates()
        if found is None:
            raise LookupError(f"{self.name}: the search has not finished or its defaults trial is not stored")
        start = time.perf_counter()
        spec = self.spec
        data = StudyData(spec)
        rows = []
        for candidate in found:
            cell = _trial_cell(spec, candidate["overrides"])
            scores = {str(TUNING_SEED): candidate["seed0"]}
            for seed in RERANK_SEEDS:
                trainer = cell_trainer(cell, data, seed=seed)
                finite = trainer.advance(spec.steps, math.gcd(*spec.report_steps, spec.steps))
                scores[str(seed)] = float(data.score(trainer.encode(data.validation.obs))["value"]) if finite else None
                if progress:
                    print(f"{self.name}: {candidate['label']} seed {seed}: {scores[str(seed)]}", flush=True)
            usable = [v for v in scores.values() if v is not None and math.isfinite(v)]
            mean = float(np.mean(usable)) if len(usable) == len(scores) else -math.inf
            rows.append({"label": candidate["label"], "overrides": _jsonable(candidate["overrides"]),
                         "validation": scores, "mean": mean if math.isfinite(mean) else None})
        pick = max(rows, key=lambda r: -math.inf if r["mean"] is None else r["mean"])
        return {"candidates": rows, "pick": pick["label"], "timing_s": {"total": time.perf_counter() - start}}


def rerank_run(method: str, domain: str, *, mode: str = "quick", generator: str = "current") -> RerankRun | None:
    """The :class:`RerankRun` of the search, or None while it has no candidates (:func:`candidates`)."""
    if candidates(method, domain, mode=mode, generator=generator) is None:
        return None
    return RerankRun(method, domain, mode=mode, generator=generator)


def reranked_pick(method: str, domain: str, *, mode: str = "quick", generator: str = "current") -> dict[str, Any] | None:
    """The stored, current re-ranking's values, or None (not run, or made from other candidates)."""
    from actlib.results import lookup

    run = rerank_run(method, domain, mode=mode, generator=generator)
    return None if run is None else lookup(run, "full").values


def pick_changed(method: str, domain: str, *, mode: str = "quick", generator: str = "current") -> bool | None:
    """Whether the re-ranked pick differs from the one-seed pick (the candidate with the best seed-0
    score, which :func:`actlib.experiments.tuning.picked_cell` trains); None until the re-ranking
    is stored."""
    values = reranked_pick(method, domain, mode=mode, generator=generator)
    if values is None:
        return None
    return values["pick"] != candidates(method, domain, mode=mode, generator=generator)[0]["label"]


def reranked_cell(method: str, domain: str, seeds: Sequence[int], *, mode: str = "quick",
                  generator: str = "current") -> FactorizationCell | None:
    """The tuned run of the re-ranked pick with ``seeds`` at the search's budget, scored on the
    evaluation set (``<name>_tuned_reranked``); None until the re-ranking is stored, and None when
    it keeps the one-seed pick (:func:`pick_changed`): the tuned cell already trains those settings."""
    if not pick_changed(method, domain, mode=mode, generator=generator):
        return None
    values = reranked_pick(method, domain, mode=mode, generator=generator)
    # the settings as the journal holds them (the record's JSON copy would turn tuples into lists)
    found = candidates(method, domain, mode=mode, generator=generator)
    overrides = next(c["overrides"] for c in found if c["label"] == values["pick"])
    spec = study_spec(method, domain, mode=mode, generator=generator)
    return make_cell(domain, method, mode=mode, seeds=tuple(seeds), tuned=study_name(method, domain, mode, generator),
                     selection="reranked", generator=generator, steps=spec.steps, n_train=spec.n_train,
                     n_eval=spec.n_eval, **overrides)

