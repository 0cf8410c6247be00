"""Learning curves of the tuned factorization cells (issues 18 and 19, item 3): how many steps a pick needs.

For a (domain, method) whose random search has finished (:func:`actlib.experiments.tuning.picked_cell`),
the pick is trained with one seed (:data:`~actlib.experiments.tuning.TUNING_SEED`) on the search's
own training data, step for step as :func:`actlib.train.fit` would
(:class:`~actlib.experiments.tuning.SegmentTrainer`), to the last of :data:`CURVE_STEPS`, and
scored on the search's **validation** set (:class:`~actlib.experiments.tuning.StudyData`) at each of
them. The reported evaluation set of Table 3.2 is never touched, so a budget read off a curve is
chosen as the configuration was: on validation data.

What a curve says (:func:`plateau_step`): the first checkpoint whose validation mean diagonal R²
is within :data:`PLATEAU_TOLERANCE` of the curve's best. A budget at or beyond it loses less than
that tolerance to longer training; the search's budget (3,000 steps) is judged against it. Where the
plateau lies past the search's budget, :func:`plateau_cell` is the tuned run at the plateau's
budget (five seeds, the reported evaluation set, ``ch3_<domain>_<method>_tuned_plateau``): the
budget each method's own curve justifies (issue 18, item 3).

The toy DBN domains of Chapter 4 get the same curves and plateau cells, of the picks of their
searches on Table 4.1's generator (:data:`~actlib.experiments.nash.TABLE_4_1_GENERATOR`), named
``ch4_<domain>_<method>_tuned_plateau_reference``; ACF's plateau is the pretraining budget of the
plateau Nash cell (:func:`actlib.experiments.nash.plateau_table_cell`).

Results are ``data/results/<ch>_curve_<domain>_<method>.json`` (:func:`result_name`; ``ch4`` on the
toy domains), values
``{"steps": [...], "validation": [{diag, off_mean, off_max, ...}, ...], "final_loss": [...],
"train_s": [...]}``. Command line::

    python -m actlib.experiments.learning_curves --domains taxi grid2d --methods acf markov
    python -m actlib.experiments.learning_curves --domains dbn_diagonal --methods acf
    python -m actlib.experiments.learning_curves --list
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

from actlib.experiments.factorization import (
    METHODS,
    TOY_DBN_DOMAINS,
    chapter_of,
    n_factors,
    training_execution,
)
from actlib.experiments.nash import TABLE_4_1_GENERATOR
from actlib.experiments.tuning import (
    TUNING_SEED,
    SegmentTrainer,
    StudyData,
    picked_cell,
    study_spec,
)

__all__ = ["CURVE_STEPS", "PLATEAU_TOLERANCE", "CURVE_DOMAINS", "TOY_CURVE_DOMAINS", "curve_generator", "result_name", "curve_cell", "run_curve",
           "plateau", "plateau_step", "stored_curve", "plateau_cell", "main"]

#: Checkpoints of a curve (training steps), doubling from an eighth of the search's budget to 4x it.
CURVE_STEPS = (375, 750, 1_500, 3_000, 6_000, 12_000)
#: A checkpoint within this much of the curve's best validation diag counts as the plateau.
PLATEAU_TOLERANCE = 0.02
#: Chapter 3's domains with searches (its pixel domains and Grid2D).
CURVE_DOMAINS = ("grid2d", "taxi", "doorkey")
#: Chapter 4's: the toy DBN domains, whose searches run on Table 4.1's generator.
TOY_CURVE_DOMAINS = tuple(TOY_DBN_DOMAINS)


def curve_generator(domain: str) -> str:
    """The generator whose searches a curve follows: Table 4.1's on the toy domains, else ``"current"``."""
    return TABLE_4_1_GENERATOR if domain in TOY_DBN_DOMAINS else "current"


def result_name(domain: str, method: str) -> str:
    """``ch3_curve_<domain>_<method>``, or ``ch4_curve_...`` on the toy DBN domains."""
    return f"{chapter_of(domain)}_curve_{domain}_{method}"


def curve_cell(domain: str, method: str, steps: Sequence[int] = CURVE_STEPS, *, directory=None):
    """The tuned cell of (``domain``, ``method``) with one seed, trained to ``max(steps)``; None
    while its search (journal in ``directory``, default ``data/tuning/``) has not finished."""
    cell = picked_cell(method, domain, (TUNING_SEED,), directory=directory, generator=curve_generator(domain))
    return None if cell is None else dataclasses.replace(cell, steps=int(max(steps)))


def _config(cell, steps: Sequence[int]) -> dict[str, Any]:
    return {"cell": {**cell.as_config(), "config_hash": cell.config_hash}, "seeds": [TUNING_SEED],
            "checkpoints": sorted(int(s) for s in steps),
            "scored_on": "validation (data_seed + 2)"}


def run_curve(domain: str, method: str, steps: Sequence[int] = CURVE_STEPS, *, directory=None) -> dict[str, Any]:
    """Train the tuned pick once to ``max(steps)``, scoring the validation set at every checkpoint.

    Returns the result's values (module docstring). Raises ``LookupError`` before the search ends.
    """
    steps = sorted(int(s) for s in steps)
    if not steps or steps[0] < 1:
        raise ValueError(f"steps must be positive training steps; got {steps}")
    cell = curve_cell(domain, method, steps, directory=directory)
    if cell is None:
        raise LookupError(f"the {method} search on {domain} has not finished: no tuned pick to train "
                          f"(python -m actlib.experiments.tuning --method {method} --domain {domain} --trials 16)")
    # the search's data: its training set and its validation set, at the search's sizes
    data = StudyData(study_spec(method, domain, mode="quick", n_train=cell.n_train, n_eval=cell.n_eval,
                                generator=curve_generator(domain)))
    model = METHODS[method](n_factors(domain), data.n_actions, data.train.obs.shape[1:],
                            input_mean=data.input_mean, **dict(cell.method_config))
    batch = {"obs": data.train.obs, "action": data.train.action, "next_obs": data.train.next_obs}
    trainer = SegmentTrainer(model, batch, seed=TUNING_SEED, batch_size=cell.batch_size,
                             learning_rate=cell.learning_rate,
                             execution=training_execution(model, data.train.obs.shape[1:]))
    start = time.perf_counter()
    out: dict[str, Any] = {"steps": [], "validation": [], "final_loss": [], "train_s": []}
    for step in steps:
        if not trainer.advance(step, chunk=min(steps[0], 375)):
            out["diverged_before"] = trainer.done
            break
        scores = data.score(trainer.encode(data.validation.obs))
        out["steps"].append(step)
        out["validation"].append({k: float(v) for k, v in scores.items()})
        out["final_loss"].append(trainer.final_loss()[0])
        out["train_s"].append(time.perf_counter() - start)
    return out


def plateau(steps: Sequence[int], diags: Sequence[float], tolerance: float = PLATEAU_TOLERANCE) -> int | None:
    """The first of ``steps`` whose validation d̄ is within ``tolerance`` of the best (None if empty)."""
    if len(steps) != len(diags):
        raise ValueError(f"steps and diags differ in length: {len(steps)} and {len(diags)}")
    if not diags:
        return None
    best = max(diags)
    return int(next(s for s, d in zip(steps, diags, strict=True) if d >= best - tolerance))


def plateau_step(values: Mapping[str, Any], tolerance: float = PLATEAU_TOLERANCE) -> int | None:
    """The first checkpoint of a stored curve whose validation diag is within ``tolerance`` of its best."""
    diags = [row["diag"] for row in values.get("validation", [])]
    return plateau(values["steps"], diags, tolerance) if diags else None


def stored_curve(domain: str, method: str, steps: Sequence[int] = CURVE_STEPS) -> dict[str, Any] | None:
    """The stored values of the curve if it was made from the current pick and checkpoints, else None."""
    cell = curve_cell(domain, method, steps)
    return None if cell is None else _stored_values(result_name(domain, method), cell, steps)


def _stored_values(name: str, cell, steps: Sequence[int]) -> dict[str, Any] | None:
    """The values stored under ``name`` if they were made from ``cell`` at ``steps``, else None."""
    from actlib.results import load_result

    try:
        record = load_result(name)
    except FileNotFoundError:
        return None
    current = (record["config"].get("cell", {}).get("config_hash") == cell.config_hash
               and record["config"].get("checkpoints") == sorted(int(s) for s in steps))
    return record["values"] if current else None


def plateau_cell(domain: str, method: str, seeds: Sequence[int], *, directory=None):
    """The tuned cell of (``domain``, ``method``) with ``seeds``, trained for its curve's plateau step.

    None while the search has not finished, while its curve is not stored (from the current pick,
    at :data:`CURVE_STEPS`), or when the curve plateaus within the search's own budget: then the
    tuned cell (:func:`~actlib.experiments.tuning.picked_cell`) already trains as long as the curve
    justifies. Otherwise the cell is the tuned one with ``steps`` = the plateau and
    ``budget="plateau"`` (named ``<name>_tuned_plateau``).
    """
    cell = picked_cell(method, domain, tuple(seeds), directory=directory, generator=curve_generator(domain))
    if cell is None:
        return None
    one_seed = dataclasses.replace(cell, seeds=(TUNING_SEED,), steps=int(max(CURVE_STEPS)))
    values = _stored_values(result_name(domain, method), one_seed, CURVE_STEPS)
    plateau = None if values is None else plateau_step(values)
    if plateau is None or plateau <= cell.steps:
        return None
    return dataclasses.replace(cell, steps=plateau, budget="plateau")


def main(argv: Sequence[str] | None = None) -> int:
    from actlib.results import provenance, save_result

    parser = argparse.ArgumentParser(prog="python -m actlib.experiments.learning_curves",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--domains", nargs="+", choices=(*CURVE_DOMAINS, *TOY_CURVE_DOMAINS), default=list(CURVE_DOMAINS))
    parser.add_argument("--methods", nargs="+", choices=sorted(METHODS), default=sorted(METHODS))
    parser.add_argument("--list", action="store_true", help="say which curves are stored, missing or not yet possible")
    args = parser.parse_args(argv)
    for domain in args.domains:
        for method in args.methods:
            name, cell = result_name(domain, method), curve_cell(domain, method)
            if cell is None:
                print(f"{name}: no finished search, skipped")
                continue
            if _stored_values(name, cell, CURVE_STEPS) is not None:  # the journal is read once
                print(f"{name}: stored, skipped")
                continue
            if args.list:
                print(f"{name}: not stored")
                continue
            origin, start = provenance(), time.perf_counter()
            values = run_curve(domain, method)
            command = f"python -m actlib.experiments.learning_curves --domains {domain} --methods {method}"
            save_result(name, values, config=_config(cell, CURVE_STEPS), seeds=(TUNING_SEED,),
                        wall_time_s=time.perf_counter() - start, command=command, origin=origin)
            diags = ", ".join(f"{s}: {v['diag']:.3f}" for s, v in zip(values["steps"], values["validation"], strict=True))
            print(f"{name}: stored ({diags}); plateau at {plateau_step(values)} steps", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
