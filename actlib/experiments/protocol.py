"""The book's experiment protocol: a :class:`Run` is one stored result, a :class:`ChapterPlan` a
chapter's list of them, and :data:`TABLES` says where each of the thesis's tables is computed.

Every experiment whose result lives in ``data/results/`` is a frozen dataclass deriving from
:class:`Run`. Its fields are its whole configuration; it knows its result's name, the hash that says
whether a stored result is current, and how to run itself::

    from actlib.experiments.factorization import make_cell
    run = make_cell("taxi", "acf", mode="quick")
    run.result_name("quick")      # 'ch3_taxi_acf_quick'  (data/results/<name>.json)
    run.config_hash               # digest of run.as_config() (actlib.data.config_hash)
    values = run.execute()        # a JSON-able dict with "timing_s" (what the store keeps)

Each chapter's module owns its list of runs (:func:`chapter_plan`): Chapter 3 in
:mod:`actlib.experiments.chapter3`, Chapter 4 in :mod:`actlib.experiments.nash`, Chapter 5 in
:mod:`actlib.experiments.camp`, Chapter 6 in :mod:`actlib.experiments.nms`, each as a module-level
``PLAN``. :mod:`actlib.reproduce` runs them through this protocol alone, and
:func:`actlib.results.lookup` tells a chapter whether a run's stored result is current.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from actlib.data import config_hash

__all__ = ["Run", "ChapterPlan", "Table", "CHAPTER_MODULES", "TABLES", "chapter_plan", "chapters", "table_runs"]


class Run:
    """One experiment of the book whose result is stored as ``data/results/<result_name>.json``.

    Subclasses are frozen dataclasses with a ``seeds`` field (or property) and a ``name`` (the
    full-mode result name), and implement :meth:`execute`. :meth:`as_config` (default: the
    dataclass's fields, ``seeds`` as a list) is what the store records and what
    :attr:`config_hash` hashes: a subclass that changes it changes which stored results are current.
    """

    name: str
    seeds: tuple[int, ...]

    def as_config(self) -> dict[str, Any]:
        """The run's whole configuration, JSON-able (what the store records beside the values)."""
        config = dataclasses.asdict(self)
        config["seeds"] = list(self.seeds)
        return config

    @property
    def config_hash(self) -> str:
        """Digest of :meth:`as_config` (:func:`actlib.data.config_hash`): a stored result is current
        when it was made with this hash."""
        return config_hash(self.as_config())

    def result_name(self, mode: str) -> str:
        """The stored result's name in ``mode``: ``name`` in full mode, ``<name>_quick`` in quick mode."""
        return self.name if mode == "full" else f"{self.name}_quick"

    @property
    def budget(self) -> str:
        """What a progress line says about the run's size, e.g. ``"5 seed(s), 20000 steps"``."""
        steps = getattr(self, "steps", None)
        return f"{len(self.seeds)} seed(s)" + (f", {steps} steps" if steps is not None else "")

    def training_state(self):
        """The :class:`actlib.training_state.TrainingState` a resumable run saves, or None (not resumable)."""
        return None

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """Run the experiment; return its JSON-able values, with ``timing_s["total"]`` in seconds.

        ``resume``: continue (and save) the training state of :meth:`training_state` where the run
        has one; ignored otherwise.
        """
        raise NotImplementedError(f"{type(self).__name__} does not implement Run.execute")


@dataclasses.dataclass(frozen=True)
class ChapterPlan:
    """A chapter's runs, and the names that select them on ``python -m actlib.reproduce``.

    Attributes:
        chapter: ``"ch3"`` … ``"ch6"``.
        domains, methods: the names ``--domains`` / ``--methods`` accept for this chapter.
        runs: ``runs(mode, domains, methods) -> list[Run]``, the chapter's runs at the budget of
            ``mode`` (``None`` selects every domain or method); the names are already checked.
    """

    chapter: str
    domains: tuple[str, ...]
    methods: tuple[str, ...]
    runs: Callable[[str, Sequence[str] | None, Sequence[str] | None], list[Run]]


#: Module holding each chapter's ``PLAN`` (a :class:`ChapterPlan`), in the order ``all`` runs them.
CHAPTER_MODULES: dict[str, str] = {
    "ch3": "actlib.experiments.chapter3",
    "ch4": "actlib.experiments.nash",
    "ch5": "actlib.experiments.camp",
    "ch6": "actlib.experiments.nms",
}


def chapters() -> tuple[str, ...]:
    """The chapters with stored runs, in order."""
    return tuple(CHAPTER_MODULES)


def chapter_plan(chapter: str) -> ChapterPlan:
    """The :class:`ChapterPlan` of ``chapter``.

    Raises:
        KeyError: ``chapter`` has no runs (naming the ones that do).
    """
    if chapter not in CHAPTER_MODULES:
        raise KeyError(f"unknown chapter {chapter!r}; reproducible chapters: {chapters()} or 'all'")
    plan = importlib.import_module(CHAPTER_MODULES[chapter]).PLAN
    if not isinstance(plan, ChapterPlan) or plan.chapter != chapter:
        raise TypeError(f"{CHAPTER_MODULES[chapter]}.PLAN must be the ChapterPlan of {chapter}; got {plan!r}")
    return plan


@dataclasses.dataclass(frozen=True)
class Table:
    """Where one of the thesis's tables (or figures) is computed.

    Attributes:
        chapter: the chapter whose runs fill it. title: what it shows.
        domains, methods: the selection of the chapter's runs that fill it (None: all).
        select: keeps the runs of that selection that belong to the table (None: all of them).
        shown_by: the function (dotted path) or chapter section that turns the stored results
            into the table.
    """

    chapter: str
    title: str
    shown_by: str
    domains: tuple[str, ...] | None = None
    methods: tuple[str, ...] | None = None
    select: Callable[[Run], bool] | None = None


def _is_cell(run) -> bool:
    return type(run).__name__ == "FactorizationCell"  # not a search's defaults trial


def _table_3_2(run) -> bool:
    return _is_cell(run) and not run.ablation and not run.checkpoint  # untuned and tuned


def _is_nash(run) -> bool:
    return type(run).__name__ == "NashCell"


_TOY = ("dbn_diagonal", "dbn_lower_triangular", "dbn_dense_dag", "dbn_two_cycle", "dbn_coupled_actions")

#: The thesis's tables and figures with stored runs: id -> :class:`Table`. ``table_runs("3.2",
#: "full")`` lists the runs of one, :attr:`Table.shown_by` where the chapter renders it.
TABLES: Mapping[str, Table] = {
    "3.2": Table("ch3", "factorization scores (diag, off-diagonal) of every method on four domains",
                 "chapters/ch03_acf.md, sections 'Results panel' and 'The harder domains (Table 3.2)'",
                 select=_table_3_2),
    "3.3": Table("ch3", "ACF ablations on DoorKey", "chapters/ch03_acf.md, section 'Ablation: which losses matter (Table 3.3)'",
                 domains=("doorkey",), methods=("acf",), select=lambda run: _is_cell(run) and bool(run.ablation)),
    "3.3-3.4 (figures)": Table("ch3", "latent traversals of one stored ACF encoder per pixel domain",
                               "chapters/ch03_acf.md, section 'Latent traversals on Taxi and DoorKey (Figures 3.3–3.4)'",
                               domains=("taxi", "doorkey"), methods=("checkpoint",)),
    "4.1": Table("ch4", "IQM over the toy DBN domains of each method's corrected scores",
                 "chapters/ch04_nash_acf.md, section 'Results'", domains=_TOY),
    "4.2": Table("ch4", "per-domain corrected scores of ACF, the adapter variants and the baselines",
                 "chapters/ch04_nash_acf.md, section 'Results'", domains=_TOY),
    "4.3": Table("ch4", "Nash-ACF (A+T) adapters on Chapter 3's Taxi and DoorKey ACF",
                 "chapters/ch04_nash_acf.md, section 'Taxi and DoorKey (Table 4.3)'", domains=("taxi", "doorkey"),
                 select=_is_nash),
    "5.2-5.3 (figures)": Table("ch5", "CAMP's MI matrices and planning curves on Pinball and Antmaze",
                               "chapters/ch05_camp.md, section 'The live run: CAMP, the MI matrix and planning in imagination'"),
    "6.1": Table("ch6", "Taxi: ACF, Nash-ACF and phase-conditioned NMS adapters",
                 "chapters/ch06_nms_acf.md, section 'Results'", domains=("taxi",)),
    "6.2": Table("ch6", "cube-double and cube-triple: ACF against NMS-ACF",
                 "chapters/ch06_nms_acf.md, section 'Results'", domains=("cube-double", "cube-triple")),
}


def table_runs(table: str, mode: str) -> list[Run]:
    """The runs whose stored results fill ``table`` (a key of :data:`TABLES`) in ``mode``.

    Raises:
        KeyError: an unknown table (naming the known ones).
    """
    if table not in TABLES:
        raise KeyError(f"unknown table {table!r}; tables with stored runs: {', '.join(TABLES)}")
    entry = TABLES[table]
    runs = chapter_plan(entry.chapter).runs(mode, entry.domains, entry.methods)
    return [run for run in runs if entry.select is None or entry.select(run)]
