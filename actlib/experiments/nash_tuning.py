"""Random search over Nash-ACF's adapter phase (Algorithm 2, lines 8-27), one study per variant.

The thesis reports the "best hyperparameter configuration per (method, domain) ... tuned by random
search" (Table 4.2), and Nash-ACF with its ablations (A+T, A, T; Nash product or weighted sum) are
methods of that table. Nash-ACF is ACF plus an adapter, so its search starts where ACF's ends:

1. **Pretraining**: the pick of ACF's own search on the domain
   (:func:`actlib.experiments.tuning.picked_cell`: the best of study ``ch4_<domain>_acf_<generator>_<mode>``
   and ACF's defaults scored as one more trial)
   is trained once with seed :data:`~actlib.experiments.tuning.TUNING_SEED` on the study's
   training data, exactly as a trial of that search trains; the frozen energies' signals
   (:func:`actlib.methods.nash_acf.sparsity_signals`) are computed at ``n_signal`` training
   transitions (:func:`actlib.experiments.factorization.training_subset`, as the Nash cells do).
2. **Trials**: each samples the adapter's settings from :func:`adapter_space` (learning rate,
   linear or coupling adapter, the factor players' disagreement point ``d_f``, and for the
   weighted sum with both players the action players' weight ``w``), trains the adapter from the
   identity for the Nash cell's adapter budget, and scores the adapted **validation** latents
   (``data_seed + 2``) with the corrected diagonal of Eq. 4.32, the objective of every other
   method's search. The reported evaluation set is never touched.

Equal effort: every variant gets :data:`~actlib.experiments.tuning.TRIALS` trials, as every
method of :mod:`actlib.experiments.tuning` does; the shared dimensions come first, so the ``k``-th
trial of every variant draws the same learning rate and adapter (common random numbers). Adapter
trials are not pruned: a whole trial costs about what ACF's pretraining costs in a few hundred
steps. Records, resuming and refusals are those of :func:`actlib.experiments.tuning.run_search`
(one Optuna journal per study, ``data/tuning/ch4_<domain>_<variant>_<generator>_<mode>.jsonl``).
Table 4.3's Taxi and DoorKey get the same search (``--domain taxi``, the A+T variant is the one
the table reports) on the pick of Chapter 3's ACF search.

:func:`tuned_nash_cell` turns finished searches into the Nash cell that trains ACF's pick with the
thesis's five seeds and every variant with its own pick (:attr:`~actlib.experiments.nash.NashCell.variant_settings`),
scored on the evaluation set.

Usage::

    python -m actlib.experiments.nash_tuning --domain dbn_diagonal --generator reference --trials 16
    python -m actlib.experiments.nash_tuning --domain dbn_diagonal --generator reference --summary
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from actlib.config import check_mode
from actlib.envs.toy_dbn import GENERATORS
from actlib.experiments import tuning
from actlib.experiments.factorization import TOY_DBN_DOMAINS, training_subset
from actlib.experiments.nash import (
    ADAPTER_FIELDS,
    TABLE_4_3_DOMAINS,
    VARIANTS,
    NashCell,
    make_nash_cell,
    train_adapter,
)
from actlib.experiments.tuning import (
    TUNING_SEED,
    Choice,
    LogUniform,
    StudyData,
    cell_trainer,
    run_search,
    study_spec,
)

__all__ = ["SEARCH_DOMAINS", "default_generator", "ADAPTER_SPACE", "ACTION_WEIGHT", "adapter_space", "AdapterStudySpec", "adapter_study_spec",
           "adapter_study_name", "adapter_journal_path", "AdapterSearchData", "run_adapter_study",
           "run_adapter_studies", "adapter_summary", "tuned_nash_cell", "main"]

_FORMAT = 1
#: Where the adapter searches run: the toy domains of Tables 4.1-4.2 and Table 4.3's Taxi and DoorKey.
SEARCH_DOMAINS = (*TOY_DBN_DOMAINS, *TABLE_4_3_DOMAINS)

#: Dimensions every variant searches (shared first, for common random numbers).
ADAPTER_SPACE: dict[str, LogUniform | Choice] = {
    "adapter_learning_rate": LogUniform(3e-4, 3e-2),  # AdamW, the cells' default 3e-3
    "adapter_layers": Choice((0, 2)),                 # invertible linear (LU) or two coupling layers
}
#: ``d_f`` of the factor players (variants with temporal players only).
_DISAGREEMENT = Choice(("K", "K-1"))
#: The weighted sum's action-player weight ``w`` (the weighted sum with both players only).
ACTION_WEIGHT = LogUniform(0.1, 10.0)


def adapter_space(variant: str) -> dict[str, LogUniform | Choice]:
    """The search space of ``variant`` (a key of :data:`~actlib.experiments.nash.VARIANTS`):
    :data:`ADAPTER_SPACE`, plus ``factor_disagreement`` where temporal players bargain, plus
    ``action_weight`` (:data:`ACTION_WEIGHT`) for the weighted sum of both players. A setting a
    variant cannot feel (``d_f`` without temporal players; a weight of one player kind alone,
    which only rescales the objective) is left out."""
    if variant not in VARIANTS:
        raise KeyError(f"variant: unknown {variant!r}; known: {sorted(VARIANTS)}")
    objective, players = VARIANTS[variant]
    space = dict(ADAPTER_SPACE)
    if players != "action":
        space["factor_disagreement"] = _DISAGREEMENT
    if objective == "weighted_sum" and players == "action+temporal":
        space["action_weight"] = ACTION_WEIGHT
    return space


@dataclasses.dataclass(frozen=True)
class AdapterStudySpec:
    """What fixes an adapter study: the domain, variant, budget, generator and pretraining.

    Attributes:
        domain: a toy DBN domain; variant: a key of :data:`~actlib.experiments.nash.VARIANTS`.
        mode: the budget's mode (:func:`~actlib.experiments.nash.make_nash_cell`, and the ACF search's).
        generator: the toy domains' generator (:data:`actlib.envs.toy_dbn.GENERATORS`).
        seed: the sampler's seed; adapter_steps, adapter_batch_size, adapter_hidden, n_signal: the budget.
        pretrain_study, pretrain_hash: the ACF search whose pick is pretrained, and that pick's config hash.
    """

    domain: str
    variant: str
    mode: str
    generator: str
    seed: int
    adapter_steps: int
    adapter_batch_size: int
    adapter_hidden: int
    n_signal: int
    pretrain_study: str
    pretrain_hash: str

    def attrs(self) -> dict[str, Any]:
        return {"format": _FORMAT, **dataclasses.asdict(self), "tuning_seed": TUNING_SEED,
                "space": {name: dim.describe() for name, dim in adapter_space(self.variant).items()}}


def _acf_pick(domain: str, mode: str, generator: str, directory, seeds: Sequence[int] = (TUNING_SEED,)):
    """ACF's pick (:func:`actlib.experiments.tuning.picked_cell`) trained with ``seeds``."""
    cell = tuning.picked_cell("acf", domain, seeds, mode=mode, generator=generator, directory=directory)
    if cell is None:
        raise ValueError(f"ACF's search on {domain!r} ({generator} generator, {mode}) has not finished its "
                         f"{tuning.TRIALS} trials, or its defaults trial is not stored: run python -m "
                         f"actlib.experiments.tuning --method acf --domain {domain} --generator {generator} "
                         f"--trials {tuning.TRIALS}, then python -m actlib.reproduce ch4 --mode full")
    return cell


def adapter_study_spec(domain: str, variant: str, *, mode: str = "quick", generator: str = "reference",
                       seed: int = 0, directory: str | Path | None = None, adapter_steps: int | None = None,
                       n_signal: int | None = None) -> AdapterStudySpec:
    """The :class:`AdapterStudySpec` of ``variant`` on ``domain`` (ACF's search read from
    ``directory``); ``adapter_steps`` and ``n_signal`` override the mode's budget (small values for tests).

    Raises:
        KeyError: an unknown domain or variant. ValueError: a bad mode, or ACF's search unfinished.
    """
    if domain not in SEARCH_DOMAINS:
        raise KeyError(f"domain: the adapter searches run on {list(SEARCH_DOMAINS)}; got {domain!r}")
    if domain in TABLE_4_3_DOMAINS and generator != "current":
        raise ValueError(f"generator: {domain!r} has one generator, 'current'; got {generator!r}")
    adapter_space(variant)  # checks the variant
    mode = check_mode(mode)
    pick = _acf_pick(domain, mode, generator, directory)
    budget = make_nash_cell(domain, mode=mode, generator=generator)
    sizes = {"adapter_steps": budget.adapter_steps if adapter_steps is None else adapter_steps,
             "n_signal": budget.n_signal if n_signal is None else n_signal}
    for name, value in sizes.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1; got {value!r}")
    if sizes["n_signal"] > pick.n_train:
        raise ValueError(f"n_signal ({sizes['n_signal']}) exceeds ACF's training set ({pick.n_train})")
    return AdapterStudySpec(domain=domain, variant=variant, mode=mode, generator=generator, seed=int(seed),
                            adapter_batch_size=budget.adapter_batch_size, adapter_hidden=budget.adapter_hidden,
                            pretrain_study=pick.tuned, pretrain_hash=pick.config_hash, **sizes)


def adapter_study_name(domain: str, variant: str, mode: str = "quick", generator: str = "reference") -> str:
    """``ch4_<domain>_<variant>_<generator>_<mode>``, e.g. ``ch4_dbn_diagonal_nash_at_reference_quick``
    (no ``_<generator>`` on the current one: ``ch4_taxi_nash_at_quick``)."""
    return f"ch4_{domain}_{variant}" + ("" if generator == "current" else f"_{generator}") + f"_{mode}"


def default_generator(domain: str) -> str:
    """The generator of ``domain``'s Chapter 4 tables: the reference one on the toy domains
    (:data:`~actlib.experiments.nash.TABLE_4_1_GENERATOR`), the only one on Taxi and DoorKey."""
    from actlib.experiments.nash import TABLE_4_1_GENERATOR

    return TABLE_4_1_GENERATOR if domain in TOY_DBN_DOMAINS else "current"


def adapter_journal_path(domain: str, variant: str, mode: str = "quick", generator: str = "reference",
                         directory: str | Path | None = None) -> Path:
    """``<directory>/<study>.jsonl`` (default ``data/tuning``, as :func:`actlib.experiments.tuning.journal_path`)."""
    if directory is None:
        from actlib.results import data_dir

        directory = data_dir() / "tuning"
    return Path(directory) / f"{adapter_study_name(domain, variant, mode, generator)}.jsonl"


class AdapterSearchData:
    """ACF's pick pretrained once (seed :data:`TUNING_SEED`), its frozen signals at ``n_signal``
    training transitions and its validation latents: what every adapter trial on a domain shares."""

    def __init__(self, domain: str, *, mode: str = "quick", generator: str = "reference", n_signal: int = 8_192,
                 directory: str | Path | None = None):
        from actlib.methods.nash_acf import sparsity_signals

        start = time.perf_counter()
        self.domain, self.mode, self.generator = domain, check_mode(mode), generator
        self.cell = _acf_pick(domain, self.mode, generator, directory)
        self.data = StudyData(study_spec("acf", domain, mode=self.mode, generator=generator, steps=self.cell.steps,
                                         n_train=self.cell.n_train, n_eval=self.cell.n_eval))
        trainer = cell_trainer(self.cell, self.data)
        if not trainer.advance(self.cell.steps, chunk=min(self.cell.steps, 1_000)):
            raise FloatingPointError(f"ACF's pick on {domain!r} diverged in pretraining")
        method, params = trainer.method, trainer.params()
        subset = training_subset(self.data.train, n_signal, seed=self.cell.data_seed)
        self.signals = sparsity_signals(method.energy, params, trainer.encode(subset.obs), subset.action,
                                        trainer.encode(subset.next_obs), n_actions=self.data.n_actions,
                                        noop_action=method.config.noop_action)
        self.n_factors = int(self.data.validation.state.shape[1])
        self.n_actions = self.data.n_actions
        self.validation_latents = trainer.encode(self.data.validation.obs)
        #: validation scores of ACF's pick itself (the identity adapter)
        self.before = self.data.score(self.validation_latents)
        self.pretrain_s = time.perf_counter() - start


def _objective(trial, spec: AdapterStudySpec, shared: AdapterSearchData) -> float:
    """Train and score one sampled adapter; a diverging one is pruned (``diverged`` recorded)."""
    import optuna

    from actlib.train import TrainingDivergedError

    start, start_cpu = time.perf_counter(), time.process_time()
    settings = {name: dim.decode(dim.suggest(trial, name)) for name, dim in adapter_space(spec.variant).items()}
    full = {"factor_disagreement": "K", "action_weight": 1.0, **settings}
    record = {"settings": full, "steps": spec.adapter_steps, "final_objective": None,
              "validation_before": shared.before}
    try:
        method, result = train_adapter(spec.variant, shared.signals, n_factors=shared.n_factors,
                                       n_actions=shared.n_actions, steps=spec.adapter_steps,
                                       batch_size=spec.adapter_batch_size, hidden=spec.adapter_hidden,
                                       seed=TUNING_SEED, **full)
    except TrainingDivergedError:  # fit stops at the first NaN/Inf objective
        diverged = True
    else:
        diverged = not np.isfinite(np.asarray(result.losses)).all()
    if not diverged:
        losses = np.asarray(result.losses).reshape(-1)
        record["final_objective"] = float(-np.mean(losses[-100:]))
        scores = shared.data.score(np.asarray(method.adapt(result.params, shared.validation_latents)))
        record["validation"] = scores
    record.update(diverged=diverged, wall_s=time.perf_counter() - start, cpu_s=time.process_time() - start_cpu)
    for key, value in record.items():
        trial.set_user_attr(key, value)
    if diverged:
        raise optuna.TrialPruned("the adapter's objective became NaN/Inf")
    return scores["value"]


def run_adapter_study(domain: str, variant: str, trials: int, *, mode: str = "quick", generator: str = "reference",
                      seed: int = 0, directory: str | Path | None = None, adapter_steps: int | None = None,
                      n_signal: int | None = None, shared: AdapterSearchData | None = None,
                      progress: bool = True) -> Path:
    """Run (or resume) the adapter search of ``variant`` on ``domain`` until ``trials`` trials finished.

    ``shared``: the domain's :class:`AdapterSearchData`, built here when a trial is missing and
    none is given. Returns the journal's path.

    Raises:
        KeyError/ValueError: as :func:`adapter_study_spec`; ValueError: a journal of another budget.
        RuntimeError: another process holds the study.
    """
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ValueError(f"trials must be an integer >= 1; got {trials!r}")
    spec = adapter_study_spec(domain, variant, mode=mode, generator=generator, seed=seed, directory=directory,
                              adapter_steps=adapter_steps, n_signal=n_signal)
    holder = [shared] if shared is not None else []

    def objective(trial) -> float:
        if not holder:
            holder.append(AdapterSearchData(domain, mode=spec.mode, generator=generator, n_signal=spec.n_signal,
                                            directory=directory))
        return _objective(trial, spec, holder[0])

    return run_search(adapter_journal_path(domain, variant, spec.mode, generator, directory),
                      adapter_study_name(domain, variant, spec.mode, generator), spec.attrs(), trials, objective,
                      seed=spec.seed, progress=progress)


def run_adapter_studies(domain: str, trials: int, *, variants: Sequence[str] = tuple(VARIANTS), step: int = 2,
                        **kwargs) -> list[Path]:
    """Advance the adapter searches of ``variants`` on ``domain`` in turn, ``step`` trials at a time
    (equal effort when a sitting may end at any moment, as
    :func:`actlib.experiments.tuning.run_in_turn`), pretraining ACF's pick once for all of them.

    Raises:
        ValueError: no or repeated variants, or ``step < 1``. KeyError: an unknown variant.
    """
    variants = list(variants)
    if not variants or len(set(variants)) != len(variants):
        raise ValueError(f"variants: give distinct variants of {sorted(VARIANTS)}; got {variants}")
    for variant in variants:
        adapter_space(variant)
    if isinstance(step, bool) or not isinstance(step, int) or step < 1:
        raise ValueError(f"step must be an integer >= 1; got {step!r}")
    spec = adapter_study_spec(domain, variants[0], **{k: v for k, v in kwargs.items() if k != "progress"})
    shared = AdapterSearchData(domain, mode=spec.mode, generator=spec.generator, n_signal=spec.n_signal,
                               directory=kwargs.get("directory"))
    paths: list[Path] = []
    for target in [*range(step, trials, step), trials]:
        paths = [run_adapter_study(domain, variant, target, shared=shared, **kwargs) for variant in variants]
    return paths


def _load(domain: str, variant: str, mode: str, generator: str, directory):
    import optuna

    path = adapter_journal_path(domain, variant, mode, generator, directory)
    if not path.is_file() or path.stat().st_size == 0:
        return None
    return optuna.load_study(study_name=adapter_study_name(domain, variant, mode, generator),
                             storage=tuning._storage(path))


def _first_finished(study) -> list:
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(deepcopy=False) if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
    return sorted(done, key=lambda t: t.number)[:tuning.TRIALS]


def _pick(study):
    """The best complete trial among the first :data:`~actlib.experiments.tuning.TRIALS` finished, or None before then."""
    from optuna.trial import TrialState

    first = _first_finished(study)
    complete = [t for t in first if t.state == TrialState.COMPLETE and t.value is not None and math.isfinite(t.value)]
    if len(first) < tuning.TRIALS or not complete:
        return None
    return max(complete, key=lambda t: t.value)


def adapter_summary(domain: str, variant: str, *, mode: str = "quick", generator: str = "reference",
                    directory: str | Path | None = None) -> dict[str, Any] | None:
    """The study as a JSON-able table (None without a journal): ``{"study", "spec", "trials",
    "best"}``, each trial ``{"number", "state", "value", "settings", "validation", "wall_s"}``,
    ``best`` the pick :func:`tuned_nash_cell` uses (None before :data:`~actlib.experiments.tuning.TRIALS` trials finished)."""
    study = _load(domain, variant, mode, generator, directory)
    if study is None:
        return None
    rows = [{"number": t.number, "state": t.state.name, "value": t.value, "settings": t.user_attrs.get("settings"),
             "validation": t.user_attrs.get("validation"), "wall_s": t.user_attrs.get("wall_s")}
            for t in study.get_trials(deepcopy=False)]
    best = _pick(study)
    return {"study": study.study_name, "spec": study.user_attrs.get("spec"), "trials": rows,
            "best": None if best is None else {"number": best.number, "value": best.value,
                                                "settings": best.user_attrs["settings"]}}


def tuned_nash_cell(domain: str, seeds: Sequence[int], *, mode: str = "quick", generator: str = "reference",
                    variants: Sequence[str] = tuple(VARIANTS), directory: str | Path | None = None) -> NashCell | None:
    """The Nash cell of the searches' picks, or None until ACF's search and every variant's have
    finished :data:`~actlib.experiments.tuning.TRIALS` trials.

    Phase 1 trains ACF's pick (:func:`actlib.experiments.tuning.picked_cell`) with ``seeds``; each
    variant's adapter uses its own study's best validation trial among the first ``TRIALS``
    (:attr:`~actlib.experiments.nash.NashCell.variant_settings`), at the studies' budget. A pick
    made on another pretraining than today's ACF pick is refused. The cell is named
    ``ch4_<domain>_nash_tuned_<generator>`` and scored on the evaluation set.
    """
    pretrain = tuning.picked_cell("acf", domain, tuple(seeds), mode=mode, generator=generator, directory=directory)
    if pretrain is None:
        return None
    pick_hash = _acf_pick(domain, mode, generator, directory).config_hash
    settings, spec = [], None
    for variant in variants:
        study = _load(domain, variant, mode, generator, directory)
        best = None if study is None else _pick(study)
        if best is None:
            return None
        spec = study.user_attrs["spec"]
        if spec["pretrain_hash"] != pick_hash:
            raise ValueError(f"{study.study_name} tuned the adapter on another ACF pick ({spec['pretrain_hash']}) "
                             f"than today's ({pick_hash}); rerun it in another directory")
        chosen = {k: v for k, v in best.user_attrs["settings"].items() if k in ADAPTER_FIELDS}
        settings.append((variant, tuple(sorted(chosen.items()))))
    return NashCell(pretrain=pretrain, variants=tuple(variants), adapter_steps=spec["adapter_steps"],
                    adapter_batch_size=spec["adapter_batch_size"], adapter_hidden=spec["adapter_hidden"],
                    n_signal=spec["n_signal"], generator=generator, variant_settings=tuple(settings),
                    tuned=adapter_study_name(domain, "*", mode, generator))


def main(argv: list[str] | None = None) -> int:
    """Command line: run (or resume) a domain's adapter searches, or print their summaries as JSON."""
    parser = argparse.ArgumentParser(prog="python -m actlib.experiments.nash_tuning",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--domain", required=True, choices=SEARCH_DOMAINS)
    parser.add_argument("--variants", default=",".join(VARIANTS),
                        help=f"variants separated by commas (default all: {','.join(VARIANTS)})")
    parser.add_argument("--trials", type=int, default=tuning.TRIALS,
                        help=f"finished trials wanted (default {tuning.TRIALS})")
    parser.add_argument("--step", type=int, default=2, help="trials each variant advances per turn (default 2)")
    parser.add_argument("--mode", default="quick", help="budget: quick or full (default quick, as the ACF search)")
    parser.add_argument("--generator", default=None, choices=GENERATORS,
                        help="the domain's generator (default: reference on the toy domains, as Tables "
                             "4.1-4.2; current on Taxi and DoorKey)")
    parser.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    parser.add_argument("--directory", default=None, help="journal folder (default data/tuning)")
    parser.add_argument("--summary", action="store_true", help="print the studies' tables and exit")
    args = parser.parse_args(argv)
    args.generator = args.generator or default_generator(args.domain)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or not variants:
        parser.error(f"--variants: unknown {unknown or args.variants!r}; known: {', '.join(VARIANTS)}")
    if not args.summary:
        try:
            run_adapter_studies(args.domain, args.trials, variants=variants, step=args.step, mode=args.mode,
                                generator=args.generator, seed=args.seed, directory=args.directory)
        except ValueError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
    print(json.dumps([adapter_summary(args.domain, v, mode=args.mode, generator=args.generator,
                                      directory=args.directory) for v in variants], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
