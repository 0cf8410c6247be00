"""Regenerate the cached results of a chapter: ``python -m actlib.reproduce ch3 --mode full``.

Chapters: ``ch3`` (§3.3: every method on Grid2D, FourRooms, Taxi, DoorKey, and the ACF
ablations of Table 3.3 on DoorKey), ``ch4`` (§4.6:
on the five toy DBN domains, ACF pretraining plus the six adapter variants of Tables 4.1-4.2 in
one cell per domain, then the baselines GCL, Markov, DMS, VAE; and the Nash-ACF adapters of
Table 4.3 on ACF pretrained as in Chapter 3; ``--domains taxi doorkey`` picks those alone), ``ch5`` (§5.4: CAMP on
Pinball with the MI matrix and planning in imagination against DDQN in the ground MDP, and in full
mode the Antmaze representation cell and, method ``planning``, Antmaze's planning curves, one
cell per seed; ``--domains pinball antmaze``), ``ch6`` (§6.7: Tables
6.1-6.2, Taxi with the riding phase, cube-double, cube-triple) and ``all`` (every chapter in
turn). Each chapter's cells are :class:`~actlib.experiments.protocol.Run` objects listed by the
``PLAN`` of its module (:data:`actlib.experiments.protocol.CHAPTER_MODULES`), and this module runs
them through that protocol alone (``run.execute()``). ``--methods`` filters the method names (``nash`` is the Nash-ACF cell;
in ``ch3`` full mode, ``checkpoint`` is one ACF seed on Taxi and on DoorKey whose encoder is stored in
``data/checkpoints/`` for the traversals of Figs. 3.3-3.4).

Each experiment cell is written to ``data/results/<name>.json`` (with provenance) as soon as it
finishes. A rerun skips every cell whose stored config hash matches the cell's current config
(``--force`` reruns them), which makes long full-mode runs resumable across sittings. Within a cell,
full-mode training (the cells of Chapter 3 and Chapter 4's baselines) saves its state every two
minutes to ``$ACTLIB_CACHE/training/`` (:mod:`actlib.training_state`) and a rerun continues from
it, so an interrupted run loses minutes, not the cell: a 5-seed pixel cell takes longer than a
sitting. The saved state is deleted once the cell's result is stored. ``--workers N`` runs N cells at once, each in its own
process pinned to one core (on 2 cores, 2 workers). ``--backend ray`` sends the same cells to a Ray
cluster instead (``--ray-address``, or a local one of ``--workers`` CPUs; ``pip install 'actlib[ray]'``).
Either way the results come back to the driving process, which alone writes them and the manifest
(under a lock, so concurrent runs cannot drop each other's entries).

A run checks everything before its first cell: the whole plan (every chapter's cells, built at
once; a chapter, domain or method name the chapter does not have, a plan that selects no cell, or
one cell twice is a :class:`PlanError`, which the command line reports as a usage error listing
the known names; repeated names count once; under ``all``, each chapter takes the domains and
methods it has, so ``all --domains grid2d`` runs Chapter 3's Grid2D cells and nothing else); the
mode (``--mode``, else ``$ACTBOOK_MODE``, else ``full``; an invalid ``$ACTBOOK_MODE`` is an error
even beside ``--mode``); ``--workers`` (a positive integer); and the results store
(:func:`actlib.results.check_store`: a missing or malformed ``data/manifest.json`` stops the run
with its remedy, and a run first clears what killed writes left and checks that it can write).
``--only NAME ...`` keeps the cells of the plan with those result names (a name not in the plan
is a :class:`PlanError`). ``--dry-run`` prints the plan, or the error, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import time
import warnings
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, NamedTuple

from actlib.config import ENV_VAR, MODES, check_mode
from actlib.experiments.protocol import CHAPTER_MODULES, Run, chapter_plan, chapters
from actlib.results import (
    ResultIntegrityError,
    check_store,
    lookup,
    provenance,
    save_checkpoint,
    save_result,
)

CHAPTERS = chapters()


def _cells(chapter: str, mode: str, domains, methods) -> list[Run]:
    return list(chapter_plan(chapter).runs(mode, domains, methods))


def _first(value):
    return value[0] if isinstance(value, (list, tuple)) else value


def _summary_line(values) -> dict:
    if "variants" in values:
        return {name: round(block["summary"]["diag"][0], 3)
                for name, block in (("acf", values["acf"]), *values["variants"].items())}
    summary = values.get("summary_corrected", values.get("summary", {}))
    return {k: round(float(_first(v)), 3) for k, v in summary.items()
            if isinstance(_first(v), (int, float))}


def _stored_status(run: Run, mode: str) -> tuple[str, dict | None]:
    """``("stored" | "stale" | "missing", record)`` (:func:`actlib.results.lookup`); a record that
    fails its checksum is ``"stale"`` (rerun, never trusted) and comes back as ``None``."""
    found = lookup(run, mode)
    if found.problem is not None:
        print(f"  {found.name}: stored result is not trustworthy ({found.problem}); rerunning", file=sys.stderr)
    return found.status, found.record


def _store(chapter: str, mode: str, cell: Run, values: dict, origin: dict) -> tuple[str, float, dict]:
    """Write one finished cell's result (in this process); returns ``(name, seconds, summary)``."""
    name = cell.result_name(mode)
    config = {**cell.as_config(), "config_hash": cell.config_hash, "mode": mode}
    checkpoint = values.pop("checkpoint", None)
    if checkpoint is not None:  # arrays, stored beside the result (actlib.results.save_checkpoint)
        save_checkpoint(name, checkpoint, config={**config, "n_actions": values["n_actions"]},
                        command=f"python -m actlib.reproduce {chapter} --mode {mode} --methods checkpoint",
                        origin=origin)
    save_result(name, values, config=config, seeds=cell.seeds,
                wall_time_s=values["timing_s"]["total"],
                command=f"python -m actlib.reproduce {chapter} --mode {mode}", origin=origin)
    return name, float(values["timing_s"]["total"]), _summary_line(values)


def compute_cell(chapter: str, module: str, mode: str, domains, methods, name: str,
                 resume: bool = False) -> dict:
    """Rebuild ``chapter``'s cells and run the one whose result is called ``name``; return its values.

    This is what a worker runs, wherever it is (a local process or a Ray task on another machine):
    it needs only the installed library, and writes no result (with ``resume``, only its training
    state in the cache). ``module`` is the module holding the chapter's plan in the driver
    (:data:`actlib.experiments.protocol.CHAPTER_MODULES`), so that a worker imports the same code.
    """
    CHAPTER_MODULES[chapter] = module
    cell = next(c for c in _cells(chapter, mode, domains, methods) if c.result_name(mode) == name)
    return cell.execute(progress=False, resume=resume)


def _single_threaded_xla_flags() -> str:
    """``XLA_FLAGS`` with Eigen's own thread pool off (XLA accepts this flag; JAX 0.10.2 silently
    ignored the ``intra_op_parallelism_threads=1`` we also used to pass, so it is gone)."""
    return " ".join(filter(None, (os.environ.get("XLA_FLAGS"), "--xla_cpu_multi_thread_eigen=false")))


def _one_core_worker(counter, cores: tuple[int, ...]) -> None:
    """Initialise a local worker process: one core of ``cores`` (round-robin over the workers), and
    XLA without Eigen's thread pool.

    The flags alone left a "single-threaded" training step spreading its CPU time over five or more
    threads (read from ``/proc/self/task``). The affinity is set before the worker's first
    computation creates XLA's CPU backend, which sizes its thread pools by the cores it may use, so
    the process can never use more than one core (CPU time / wall time <= 1).
    """
    with counter.get_lock():
        index = counter.value
        counter.value += 1
    if cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cores[index % len(cores)]})
    os.environ["XLA_FLAGS"] = _single_threaded_xla_flags()


def _allowed_cores() -> tuple[int, ...]:
    """The cores this process may run on (all of them where the OS cannot say)."""
    if hasattr(os, "sched_getaffinity"):
        return tuple(sorted(os.sched_getaffinity(0)))
    return tuple(range(os.cpu_count() or 1))


def one_core_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` fresh (spawned) local processes, each pinned to its own core of those
    this process may use, round-robin, with XLA single-threaded (:func:`_one_core_worker`): the
    workers of ``--workers N``, and of ``python -m actlib.bench --only workers``, which measures
    each one's CPU time per wall second."""
    context = multiprocessing.get_context("spawn")
    counter = context.Value("i", 0)
    return ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_one_core_worker,
                               initargs=(counter, _allowed_cores()))


def _process_pool(tasks: dict, workers: int):
    """Run ``compute_cell(*args)`` for each ``key: args`` in :func:`one_core_pool` processes; yield
    ``(key, values, error)``."""
    with one_core_pool(min(workers, len(tasks))) as pool:
        futures = {pool.submit(compute_cell, *args): key for key, args in tasks.items()}
        print(f"{len(futures)} cell(s) on {min(workers, len(tasks))} worker process(es), one core each",
              flush=True)
        for future in as_completed(futures):
            try:
                yield futures[future], future.result(), None
            except Exception as error:  # one failed cell must not lose the others
                yield futures[future], None, error


#: Environment variables a Ray worker inherits from the driver (assets, data folder, import path).
RAY_WORKER_ENV = ("ACTLIB_ASSETS", "ACTLIB_DATA", "ACTBOOK_MODE", "PYTHONPATH")


def _ray_cluster(tasks: dict, workers: int, address: str | None):
    """Run ``compute_cell(*args)`` for each ``key: args`` as Ray tasks; yield ``(key, values, error)``.

    ``address`` (or ``RAY_ADDRESS``) names a running cluster, whose CPUs then set the parallelism;
    without one, a local cluster of ``workers`` CPUs is started and shut down again. Each task asks
    for one CPU and runs XLA single-threaded; values come back to this process, which stores them.
    """
    try:
        import ray
    except ImportError as error:
        raise ImportError("--backend ray needs Ray, an optional extra: pip install 'actlib[ray]' "
                          "(or pip install ray)") from error
    address = address or os.environ.get("RAY_ADDRESS")
    env_vars = {key: os.environ[key] for key in RAY_WORKER_ENV if key in os.environ}
    env_vars["XLA_FLAGS"] = _single_threaded_xla_flags()
    options = {"address": address, "runtime_env": {"env_vars": env_vars},
               "include_dashboard": False, "log_to_driver": False}
    if address is None:
        options["num_cpus"] = workers
    owns_cluster = not ray.is_initialized()
    if owns_cluster:
        with warnings.catch_warnings():
            # Ray starts its daemons with fork+exec, which JAX's fork warning cannot tell from a bare fork.
            warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
            ray.init(**options)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(compute_cell)
        pending = {remote.remote(*args): key for key, args in tasks.items()}
        print(f"{len(pending)} cell(s) as Ray tasks on {int(ray.cluster_resources().get('CPU', 0))} "
              f"CPU(s)", flush=True)
        while pending:
            (ready,), _ = ray.wait(list(pending), num_returns=1)
            key = pending.pop(ready)
            try:
                yield key, ray.get(ready), None
            except Exception as error:  # one failed cell must not lose the others
                yield key, None, error
    finally:
        if owns_cluster:
            ray.shutdown()


BACKENDS = ("local", "ray")


class PlanError(ValueError):
    """A run's plan is invalid: a name its chapter does not have, no cell selected, a cell twice.
    Raised before any cell runs; the command line reports it as a usage error."""


class _Part(NamedTuple):
    """One chapter's share of a plan: the names that select its cells, and the cells."""

    chapter: str
    domains: tuple[str, ...] | None
    methods: tuple[str, ...] | None
    cells: list


def _known_names(chapter: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(domains, methods)``: the names that select ``chapter``'s cells."""
    plan = chapter_plan(chapter)
    return plan.domains, plan.methods


def _asked(kind: str, names: Sequence[str] | None) -> tuple[str, ...] | None:
    """The ``kind`` names asked for, each once, in order (None: all)."""
    if names is None:
        return None
    if not isinstance(names, list | tuple) or not all(isinstance(name, str) for name in names):
        raise PlanError(f"{kind} must be a list of names; got {names!r}")
    if not names:
        raise PlanError(f"{kind} is empty: leave it out to select every {kind[:-1]}")
    return tuple(dict.fromkeys(names))


def _selection(chapter: str, domains, methods) -> str:
    return " ".join([chapter, *(f"--{kind} {' '.join(names)}" for kind, names
                                in (("domains", domains), ("methods", methods)) if names)])


def _plan(chapter: str, mode: str, domains, methods, only=None) -> list[_Part]:
    """Every cell a run of ``chapter`` (or ``"all"``) would visit, checked whole: see the module
    docstring. ``mode`` is already checked; ``only``: result names to keep (each must be in the plan)."""
    if chapter != "all" and chapter not in CHAPTERS:
        raise KeyError(f"unknown chapter {chapter!r}; reproducible chapters: {CHAPTERS} or 'all'")
    chapters = CHAPTERS if chapter == "all" else (chapter,)
    domains, methods = _asked("domains", domains), _asked("methods", methods)
    filtered = domains is not None or methods is not None
    known = {each: _known_names(each) for each in chapters} if filtered else {}
    for kind, asked, index in (("domain", domains, 0), ("method", methods, 1)):
        unknown = [name for name in asked or () if not any(name in names[index] for names in known.values())]
        if unknown:
            listing = "; ".join(f"{each}: {', '.join(names[index])}" for each, names in known.items())
            raise PlanError(f"unknown {kind}(s) {', '.join(map(repr, unknown))} for {chapter}; known "
                            f"{kind}s: {listing}")
    parts = []
    for each in chapters:
        own = [None if asked is None else tuple(n for n in asked if n in known[each][index])
               for index, asked in enumerate((domains, methods))]
        if () not in own:  # under "all", a chapter with none of the names asked has no cell
            parts.append(_Part(each, *own, _cells(each, mode, *own)))
    names = [cell.result_name(mode) for part in parts for cell in part.cells]
    if filtered and not names:
        hint = ""
        if domains is not None and methods is not None:  # say what the domains alone select
            alone = [cell.result_name(mode) for part in _plan(chapter, mode, domains, None)
                     for cell in part.cells]
            hint = f"; {_selection(chapter, domains, None)} selects {', '.join(alone) or 'no cell either'}"
        raise PlanError(f"{_selection(chapter, domains, methods)} selects no cell in {mode} mode{hint} "
                        f"(python -m actlib.reproduce {chapter} --mode {mode} --dry-run lists them all)")
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise PlanError(f"the plan of {chapter} holds the cell(s) {repeated} more than once")
    if only is not None:
        only = _asked("names", only)
        unknown = [name for name in only if name not in names]
        if unknown:
            raise PlanError(f"--only {' '.join(unknown)}: not in the plan of {_selection(chapter, domains, methods)} "
                            f"in {mode} mode, whose cells are {', '.join(names)}")
        parts = [part._replace(cells=kept) for part in parts
                 if (kept := [cell for cell in part.cells if cell.result_name(mode) in only])]
    return parts


def plan(chapter: str, *, mode: str, domains=None, methods=None, only=None) -> list[dict]:
    """What :func:`run` would do, without running anything: one row per cell.

    Each row has ``chapter``, ``name``, ``status`` (``"stored"``: up to date, skipped by a run;
    ``"stale"``: stored with another config hash or failing its checksum, rerun;
    ``"missing"``: never run) and, for stored cells, ``wall_time_s`` and ``created_utc``. A full-mode
    cell not stored whose training was saved part-way also has ``saved_step`` and ``steps``.

    Raises:
        PlanError: the plan is invalid (module docstring). ManifestError: the store is unusable.
    """
    mode = check_mode(mode)
    parts = _plan(chapter, mode, domains, methods, only)
    check_store()
    rows = []
    for part in parts:
        for cell in part.cells:
            name = cell.result_name(mode)
            status, record = _stored_status(cell, mode)
            row: dict[str, Any] = {"chapter": part.chapter, "name": name, "status": status}
            if record is not None:
                row.update(wall_time_s=float(record["wall_time_s"]),
                           created_utc=record.get("provenance", {}).get("created_utc"))
            state = cell.training_state()
            if status != "stored" and mode == "full" and state is not None:
                saved = state.saved_steps()
                if saved is not None:
                    row.update(saved_step=saved, steps=int(cell.steps))
            rows.append(row)
    return rows


def _print_plan(rows: list[dict]) -> None:
    for row in rows:
        stored = f"{row['wall_time_s'] / 3600:6.2f} h  {row['created_utc']}" if "wall_time_s" in row else ""
        if "saved_step" in row:
            stored += f"training saved at step {row['saved_step']}/{row['steps']}, a rerun resumes it"
        print(f"{row['chapter']}  {row['status']:<8} {row['name']:<40} {stored}")
    for chapter in dict.fromkeys(row["chapter"] for row in rows):
        mine = [row for row in rows if row["chapter"] == chapter]
        done = [row for row in mine if row["status"] == "stored"]
        hours = sum(row["wall_time_s"] for row in done) / 3600
        print(f"{chapter}: {len(done)}/{len(mine)} cell(s) stored and current ({hours:.1f} h of runs), "
              f"{len(mine) - len(done)} to run")


def run(chapter: str, *, mode: str, domains=None, methods=None, only=None, force: bool = False,
        progress: bool = True, workers: int = 1, backend: str = "local",
        address: str | None = None) -> list[str]:
    """Run every cell of ``chapter`` (or of every chapter, ``"all"``) not already stored.

    The whole plan and the store are checked first (module docstring), so a bad name or an unusable
    manifest stops the run before any cell, never hours into it.

    Args:
        only: result names to run, of the cells the chapter, domains and methods select (each must
            be one of them: a :class:`PlanError` otherwise); None: all of them.
        workers: cells run at once, each in its own process pinned to one core (1 with the local
            backend: in this process, one after the other). With ``backend="ray"`` and no
            ``address``, the size of the local Ray cluster.
        backend: ``"local"`` (this machine's processes) or ``"ray"`` (Ray tasks, see
            :func:`_ray_cluster`). Either way every cell is stored here, by this process, as soon
            as it finishes, so an interrupted run loses at most the cells in progress.
        address: a running Ray cluster's address (``backend="ray"`` only; default ``RAY_ADDRESS``).

    Returns the names of the result files written (in completion order).

    Raises:
        PlanError, ManifestError: as :func:`plan`. PermissionError: the store cannot be written.
    """
    if chapter != "all" and chapter not in CHAPTERS:
        raise KeyError(f"unknown chapter {chapter!r}; reproducible chapters: {CHAPTERS} or 'all'")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer; got {workers!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}; got {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError(f"address is for backend='ray'; got backend={backend!r}")
    mode = check_mode(mode)
    parts = _plan(chapter, mode, domains, methods, only)
    for note in check_store(writable=True):
        print(f"data: {note}", flush=True)
    return [name for part in parts
            for name in _run_part(part, mode, force=force, progress=progress, workers=workers,
                                  backend=backend, address=address)]


def _run_part(part: _Part, mode: str, *, force: bool, progress: bool, workers: int, backend: str,
              address: str | None) -> list[str]:
    """Run one chapter's share of a checked plan (see :func:`run`)."""
    chapter, domains, methods, cells = part
    started = time.perf_counter()
    pending = []
    for index, cell in enumerate(cells, 1):
        name = cell.result_name(mode)
        if not force and _stored_status(cell, mode)[0] == "stored":
            print(f"[{index}/{len(cells)}] {name}: up to date, skipped")
        else:
            pending.append(cell)
    written, failures = [], []
    # Full-mode training resumes across sittings, on this machine (a Ray task may land elsewhere).
    resume = mode == "full" and backend == "local"

    def store(cell, values: dict, origin: dict) -> None:
        name, seconds, summary = _store(chapter, mode, cell, values, origin)
        state = cell.training_state()
        if state is not None:  # the stored result now holds what the saved training made
            state.remove()
        written.append(name)
        print(f"    {name} done in {seconds:.0f} s: {json.dumps(summary)} "
              f"[{len(written)}/{len(pending)} run, {time.perf_counter() - started:.0f} s elapsed]",
              flush=True)

    if backend == "local" and workers == 1:
        for cell in pending:
            print(f"{cell.result_name(mode)}: running {cell.budget}")
            origin = provenance()
            store(cell, cell.execute(progress=progress, resume=resume), origin)
    elif pending:
        origin = provenance()  # of the code this process sent out
        by_name = {cell.result_name(mode): cell for cell in pending}
        tasks = {name: (chapter, CHAPTER_MODULES[chapter], mode, domains, methods, name, resume)
                 for name in by_name}
        finished = (_process_pool(tasks, workers) if backend == "local"
                    else _ray_cluster(tasks, workers, address))
        for name, values, error in finished:
            if error is None:
                store(by_name[name], values, origin)
            else:
                failures.append(f"{name}: {error!r}")
                print(f"    FAILED {failures[-1]}", file=sys.stderr, flush=True)
    if failures:
        raise RuntimeError(f"{len(failures)} cell(s) failed (the others are stored): {failures}")
    print(f"{chapter} ({mode}): {len(written)} cell(s) run, {len(cells) - len(pending)} up to date, "
          f"{time.perf_counter() - started:.0f} s")
    return written


def _positive_int(text: str) -> int:
    """argparse type of ``--workers``."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer; got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer; got {value}")
    return value


def _mode(parser: argparse.ArgumentParser, given: str | None) -> str:
    """``--mode``, else ``$ACTBOOK_MODE``, else ``full``; an invalid ``$ACTBOOK_MODE`` is an error."""
    raw = os.environ.get(ENV_VAR, "")
    try:
        from_env = check_mode(raw) if raw.strip() else None
    except ValueError:
        parser.error(f"${ENV_VAR}={raw!r} is not a valid mode: expected one of {MODES} (or unset it; "
                     f"--mode chooses the mode of a run, full by default)")
    if given is None and from_env is not None:
        print(f"mode {from_env} (from ${ENV_VAR}; --mode overrides it)", file=sys.stderr)
    return given or from_env or "full"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("chapter", choices=(*CHAPTERS, "all"))
    parser.add_argument("--mode", choices=MODES, default=None,
                        help=f"budgets (default: ${ENV_VAR} if set, else full)")
    parser.add_argument("--domains", nargs="+", help="subset of domains (default: all)")
    parser.add_argument("--methods", nargs="+", help="subset of methods (default: all)")
    parser.add_argument("--only", nargs="+", metavar="NAME",
                        help="run only these cells, by result name (as --dry-run lists them)")
    parser.add_argument("--force", action="store_true", help="rerun cells that are up to date")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--workers", type=_positive_int, default=1,
                        help="cells run in parallel, one process pinned to its own core each (default 1); "
                             "with --backend ray, the size of a local Ray cluster")
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="local processes, or Ray tasks (optional extra: pip install 'actlib[ray]')")
    parser.add_argument("--ray-address", default=None,
                        help="address of a running Ray cluster (default: RAY_ADDRESS, else a local one)")
    parser.add_argument("--dry-run", action="store_true",
                        help="list every cell as stored / stale / missing (with stored wall times); run nothing")
    args = parser.parse_args(argv)
    if args.ray_address is not None and args.backend != "ray":
        parser.error("--ray-address needs --backend ray")
    mode = _mode(parser, args.mode)
    try:
        if args.dry_run:
            _print_plan(plan(args.chapter, mode=mode, domains=args.domains, methods=args.methods, only=args.only))
        else:
            run(args.chapter, mode=mode, domains=args.domains, methods=args.methods, only=args.only, force=args.force,
                progress=not args.no_progress, workers=args.workers, backend=args.backend,
                address=args.ray_address)
    except PlanError as error:
        parser.error(str(error))
    except (ResultIntegrityError, PermissionError) as error:
        print(f"{parser.prog}: error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
