"""Which difference from the reference generator explains Table 4.1? (issue 19, item 1).

A controlled experiment: for each of the five toy DBN domains (§4.6.2) and each generator of
:data:`actlib.envs.toy_dbn.GENERATORS` (``"current"``: 50-step rollouts, noise 0.1, coupling 0.6;
``"reference"``: Lachapelle et al.'s ingredients, i.i.d. ``N(0, I)`` starts with one transition,
noise 0.01, persistence 1 with a residual sin step, their graph shapes, standardised four-layer
mixing), run the same Nash-ACF cell (:func:`actlib.experiments.nash.make_nash_cell` in quick mode:
ACF pretraining, then the Nash A+T and weighted-sum A+T adapters of Algorithm 2) with the same
budgets and seeds, and score every representation with the raw and the corrected R² of Eq. 4.32
(d̄, ō, o_max of §4.6.1) against the baselines ``b_j`` of the evaluation states.

Only the generator differs between the two cells of a domain, so the difference of their scores
is the generator's effect at this budget.

Results are stored as ``ch4_diagnosis_<domain>_<generator>`` (e.g. ``ch4_diagnosis_dense_dag_reference``)
with :func:`actlib.results.save_result`; a copy of each record is first written to the backup
folder given by ``--backup-dir``. Command line::

    python -m actlib.experiments.toy_dbn_diagnosis [--domains dense_dag ...] [--generators ...]
        [--seeds 0] [--sigma S] [--step S] [--backup-dir DIR] [--list] [--resave DIR]

``--sigma S`` changes only the transition noise and ``--step S`` only the reference generator's
residual step (single-ingredient ablations, stored with the suffixes ``_sigma<S>``, ``_step<S>``).
``--adapter-layers L`` (coupling layers of the bijective adapter instead of the linear one,
suffix ``_layers<L>``) and ``--factor-disagreement K-1`` (Algorithm 2's ``d_f = K − 1``, suffix
``_dfK-1``) change only the adapter phase (issue 19, item 2). It skips every (domain, generator) whose stored result has the current configuration hash.
``--resave DIR`` stores the backups found in ``DIR`` (after a failed ``save_result``) instead of
running anything.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from actlib.envs.toy_dbn import DOMAIN_NAMES, GENERATORS, check_generator
from actlib.experiments.nash import NashCell, make_nash_cell, run_nash_cell

__all__ = ["DIAGNOSIS_VARIANTS", "DIAGNOSIS_MODE", "SCORES", "ADAPTER_OPTIONS", "diagnosis_cell", "result_name", "per_seed_scores",
           "run_diagnosis", "stored_diagnosis", "store_diagnosis", "main"]

#: The adapter variants compared (Table 4.1's Nash A+T and weighted-sum A+T rows).
DIAGNOSIS_VARIANTS: tuple[str, ...] = ("nash_at", "ws_at")
#: The budget of every cell (quick mode of :func:`make_nash_cell`).
DIAGNOSIS_MODE = "quick"
#: The scores kept per seed, raw and corrected: d̄, ō, o_max of §4.6.1.
SCORES: tuple[str, ...] = ("diag", "off_mean", "off_max")


#: Adapter settings a diagnosis cell may change (NashCell fields) -> their short name in result names.
ADAPTER_OPTIONS: dict[str, str] = {"adapter_layers": "layers", "factor_disagreement": "df"}


def result_name(domain: str, generator: str, overrides: Sequence[tuple[str, float]] = (),
                adapter: Sequence[tuple[str, Any]] = ()) -> str:
    """``ch4_diagnosis_<domain>_<generator>[_<parameter><value>...]`` (``domain`` with or without ``dbn_``),
    e.g. ``ch4_diagnosis_diagonal_current_sigma0.01`` for a single-ingredient ablation, or
    ``ch4_diagnosis_diagonal_reference_layers2`` for an adapter one (:data:`ADAPTER_OPTIONS`)."""
    suffix = "".join(f"_{key}{value:g}" for key, value in overrides) + "".join(
        f"_{ADAPTER_OPTIONS[key]}{value}" for key, value in adapter)
    return f"ch4_diagnosis_{domain.removeprefix('dbn_')}_{check_generator(generator)}{suffix}"


def diagnosis_cell(domain: str, generator: str, *, seeds: Sequence[int] = (0,),
                   overrides: Sequence[tuple[str, float]] = (), adapter: Sequence[tuple[str, Any]] = ()) -> NashCell:
    """The Nash-ACF cell of ``domain`` on ``generator``: quick-mode budget, :data:`DIAGNOSIS_VARIANTS`;
    ``overrides`` change domain parameters (``NashCell.domain_overrides``, e.g. ``[("sigma", 0.01)]``),
    ``adapter`` the adapter's settings (keys of :data:`ADAPTER_OPTIONS`, e.g. ``[("adapter_layers", 2)]``)."""
    name = domain.removeprefix("dbn_")
    if name not in DOMAIN_NAMES:
        raise KeyError(f"domain: unknown toy DBN domain {domain!r}; known: {', '.join(DOMAIN_NAMES)}")
    unknown = sorted(set(dict(adapter)) - set(ADAPTER_OPTIONS))
    if unknown:
        raise ValueError(f"adapter: unknown settings {unknown}; known: {sorted(ADAPTER_OPTIONS)}")
    return make_nash_cell(f"dbn_{name}", mode=DIAGNOSIS_MODE, variants=DIAGNOSIS_VARIANTS, seeds=tuple(seeds),
                          generator=check_generator(generator),
                          domain_overrides=tuple((str(k), float(v)) for k, v in overrides), **dict(adapter))


def per_seed_scores(values: dict[str, Any]) -> dict[str, list[dict[str, Any]]]:
    """``{representation: [{"seed", "raw": {d̄, ō, o_max}, "corrected": {...}}, ...]}`` from the
    values of :func:`run_nash_cell` (representations: ``"acf"`` and each adapter variant)."""
    blocks = {"acf": values["acf"], **values["variants"]}
    return {name: [{"seed": row["seed"], "raw": {k: row[k] for k in SCORES},
                    "corrected": {k: row["corrected"][k] for k in SCORES}} for row in block["per_seed"]]
            for name, block in blocks.items()}


def run_diagnosis(cell: NashCell, *, progress: bool = False) -> dict[str, Any]:
    """Run ``cell`` (:func:`run_nash_cell`); JSON-ready values: ``generator``, ``baseline_r2``
    (``b_j``, ``[K]``), ``scores`` (:func:`per_seed_scores`), and the full ``nash`` output."""
    values = run_nash_cell(cell, progress=progress)
    return {"domain": cell.domain, "generator": cell.generator, "baseline_r2": values["baseline_r2"],
            "scores": per_seed_scores(values), "nash": values}


def _adapter(cell: NashCell) -> list[tuple[str, Any]]:
    """The adapter settings of ``cell`` that differ from a plain diagnosis cell's (name order)."""
    plain = make_nash_cell(cell.domain, mode=DIAGNOSIS_MODE)
    return [(key, getattr(cell, key)) for key in ADAPTER_OPTIONS if getattr(cell, key) != getattr(plain, key)]


def stored_diagnosis(cell: NashCell) -> dict[str, Any] | None:
    """The stored record of ``cell`` if it exists with the same configuration hash, else None."""
    from actlib.results import ResultIntegrityError, load_result

    try:
        record = load_result(result_name(cell.domain, cell.generator, cell.domain_overrides, _adapter(cell)))
    except (FileNotFoundError, ResultIntegrityError):
        return None
    return record if record["config"].get("config_hash") == cell.config_hash else None


def store_diagnosis(cell: NashCell, values: dict[str, Any], *, wall_time_s: float, command: str,
                    origin: dict[str, Any], backup_dir: Path | None) -> Path:
    """Write the record to ``backup_dir`` (if given) first, then store it with ``save_result``.

    If ``save_result`` fails, the backup stays (``--resave`` stores it later) and the error is re-raised.
    """
    from actlib.results import save_result

    name = result_name(cell.domain, cell.generator, cell.domain_overrides, _adapter(cell))
    config = {**cell.as_config(), "config_hash": cell.config_hash}
    record = {"name": name, "values": values, "config": config, "seeds": list(cell.seeds),
              "wall_time_s": wall_time_s, "command": command, "provenance": origin}
    if backup_dir is not None:
        backup_dir.mkdir(parents=True, exist_ok=True)
        (backup_dir / f"{name}.json").write_text(json.dumps(record, indent=1))
    return save_result(name, values, config=config, seeds=cell.seeds, wall_time_s=wall_time_s,
                       command=command, origin=origin)


def _resave(folder: Path) -> int:
    from actlib.results import save_result

    backups = sorted(folder.glob("ch4_diagnosis_*.json"))
    if not backups:
        raise FileNotFoundError(f"--resave: no ch4_diagnosis_*.json backups in {folder}")
    for path in backups:
        record = json.loads(path.read_text())
        stored = save_result(record["name"], record["values"], config=record["config"], seeds=record["seeds"],
                             wall_time_s=record["wall_time_s"], command=record["command"],
                             origin=record["provenance"])
        print(f"{record['name']}: stored at {stored}", flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: run the chosen (domain, generator) cells one after another, skipping stored ones."""
    from actlib.results import provenance

    parser = argparse.ArgumentParser(prog="python -m actlib.experiments.toy_dbn_diagnosis",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--domains", nargs="+", choices=DOMAIN_NAMES, default=list(DOMAIN_NAMES))
    parser.add_argument("--generators", nargs="+", choices=GENERATORS, default=list(GENERATORS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--sigma", type=float, default=None,
                        help="override the transition noise std (a single-ingredient ablation)")
    parser.add_argument("--step", type=float, default=None,
                        help="override the reference generator's residual step (0: linear dynamics)")
    parser.add_argument("--adapter-layers", type=int, default=None,
                        help="coupling layers of the bijective adapter (default: the linear one)")
    parser.add_argument("--factor-disagreement", choices=("K", "K-1"), default=None,
                        help="the factor players' disagreement point d_f (default: K)")
    parser.add_argument("--backup-dir", type=Path, default=None, help="write each record here before storing it")
    parser.add_argument("--list", action="store_true", help="list the cells and whether they are stored")
    parser.add_argument("--force", action="store_true",
                        help="rerun and replace stored cells (e.g. so that ablations and their reference share code)")
    parser.add_argument("--resave", type=Path, default=None, metavar="DIR",
                        help="store the backups in DIR instead of running")
    args = parser.parse_args(argv)
    if args.resave is not None:
        return _resave(args.resave)
    for domain in args.domains:
        for generator in args.generators:
            overrides = [(key, value) for key, value in (("sigma", args.sigma), ("step", args.step))
                         if value is not None]
            adapter = [(key, value) for key, value in (("adapter_layers", args.adapter_layers),
                                                       ("factor_disagreement", args.factor_disagreement))
                       if value is not None]
            cell = diagnosis_cell(domain, generator, seeds=args.seeds, overrides=overrides, adapter=adapter)
            name = result_name(domain, generator, cell.domain_overrides, _adapter(cell))
            if stored_diagnosis(cell) is not None and not args.force:
                print(f"{name}: stored, skipped", flush=True)
                continue
            if args.list:
                print(f"{name}: not stored", flush=True)
                continue
            origin = provenance()
            command = (f"python -m actlib.experiments.toy_dbn_diagnosis --domains {domain} "
                       f"--generators {generator} --seeds {' '.join(map(str, args.seeds))}"
                       + "".join(f" --{key} {value:g}" for key, value in overrides)
                       + "".join(f" --{key.replace('_', '-')} {value}" for key, value in adapter))
            start = time.perf_counter()
            values = run_diagnosis(cell)
            path = store_diagnosis(cell, values, wall_time_s=time.perf_counter() - start, command=command,
                                   origin=origin, backup_dir=args.backup_dir)
            acf, nash = values["scores"]["acf"], values["scores"]["nash_at"]
            print(f"{name}: stored at {path} (b_j max {max(values['baseline_r2']):.2f}; corrected d̄ ACF "
                  f"{acf[0]['corrected']['diag']:.3f}, Nash A+T {nash[0]['corrected']['diag']:.3f}; "
                  f"{time.perf_counter() - start:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
