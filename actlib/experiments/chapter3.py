"""Chapter 3's runs (``python -m actlib.reproduce ch3``): what fills Tables 3.1-3.3 and Figs. 3.3-3.4.

* every method of :data:`~actlib.experiments.factorization.METHODS` on every domain of
  :data:`~actlib.experiments.factorization.DOMAINS`, untuned (Tables 3.1-3.2);
* the ACF ablations on DoorKey (Table 3.3);
* in full mode, one ACF seed per pixel domain whose encoder is stored for the traversals
  (method name ``checkpoint``, Figs. 3.3-3.4);
* in full mode, the *tuned* runs: for every (domain, method) whose random search
  (:mod:`actlib.experiments.tuning`, quick budget) has finished its
  :data:`~actlib.experiments.tuning.TRIALS` trials, the pick (the better of the search's best and the method's defaults, on validation)
  trained with the thesis's five seeds at
  the search's budget and scored on the reported evaluation set (``<domain>_<method>_tuned``).
  A method whose search has not finished has no tuned run, and the chapter says so;
* in full mode, where a tuned pick's validation learning curve plateaus past the search's budget
  (:func:`actlib.experiments.learning_curves.plateau_cell`), the same five seeds trained for the
  plateau's steps (``<domain>_<method>_tuned_plateau``);
* in full mode, every searched method's defaults trained and scored as one more trial of its search
  (:class:`~actlib.experiments.tuning.DefaultsTrial`, ``<study>_defaults``): the search table
  shows them beside the search's best, and each tuned run trains the better of the two on
  validation (:func:`actlib.experiments.tuning.picked_cell`).
"""

from __future__ import annotations

from collections.abc import Sequence

from actlib.config import check_mode
from actlib.experiments.factorization import ACF_ABLATIONS, DOMAINS, METHODS, make_cell
from actlib.experiments.learning_curves import plateau_cell
from actlib.experiments.protocol import ChapterPlan, Run
from actlib.experiments.tuning import DefaultsTrial, finished_trials, picked_cell

__all__ = ["CHECKPOINT_DOMAINS", "TUNED_SEEDS", "TUNED_MODE", "runs", "PLAN"]

#: Domains whose full run also stores one ACF encoder (``--methods checkpoint``) for Figs. 3.3-3.4.
CHECKPOINT_DOMAINS = ("taxi", "doorkey")
#: Seeds of the tuned runs (the thesis trains 5 seeds of each tuned method).
TUNED_SEEDS = (0, 1, 2, 3, 4)
#: Budget of the searches, and so of the tuned runs.
TUNED_MODE = "quick"


def runs(mode: str, domains: Sequence[str] | None = None, methods: Sequence[str] | None = None) -> list[Run]:
    """Chapter 3's runs at the budget of ``mode`` (module docstring), for the names selected."""
    mode = check_mode(mode)
    domains = tuple(domains or DOMAINS)
    chosen = tuple(method for method in (methods or METHODS) if method in METHODS)
    out: list[Run] = [make_cell(domain, method, mode=mode) for domain in domains for method in chosen]
    if "doorkey" in domains and "acf" in chosen:
        out += [make_cell("doorkey", "acf", mode=mode, ablation=ablation) for ablation in ACF_ABLATIONS]
    if mode == "full" and (methods is None or "checkpoint" in methods):
        out += [make_cell(domain, "acf", mode=mode, seeds=(0,), checkpoint=True)
                for domain in CHECKPOINT_DOMAINS if domain in domains]
    if mode == "full":
        out += [DefaultsTrial(method, domain, mode=TUNED_MODE) for domain in domains for method in chosen
                if finished_trials(method, domain, mode=TUNED_MODE)]
        tuned = (picked_cell(method, domain, TUNED_SEEDS, mode=TUNED_MODE) for domain in domains for method in chosen)
        out += [cell for cell in tuned if cell is not None]
        longer = (plateau_cell(domain, method, TUNED_SEEDS) for domain in domains for method in chosen)
        out += [cell for cell in longer if cell is not None]
    return out


PLAN = ChapterPlan("ch3", domains=tuple(DOMAINS), methods=(*METHODS, "checkpoint"), runs=runs)
