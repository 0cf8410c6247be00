"""Random search over the hyperparameters of Chapter 3's factorization runs (§3.3), with Optuna.

The thesis: "We tune all methods via random search in their respective hyperparameter space and
train 5 seeds for each method." This module runs that search, one Optuna study per
(method, domain), with equal effort for every method: the same number of trials, the same step
budget per trial and the same pruning rule.

What a trial does (:func:`run_study`):

1. :class:`optuna.samplers.RandomSampler` draws a configuration from the method's space in
   :data:`SEARCH_SPACES`. The sampler of the ``k``-th trial to finish is seeded with
   ``(seed, k)`` (:func:`slot_seed`), so a search gives the same configurations whether it runs in
   one sitting or is resumed, and a trial killed midway is retried with the configuration it had.
   The shared dimensions come first in every space, so the ``k``-th trial of every method and
   domain has the same learning rate, batch size and encoder widths (common random numbers: the
   methods are compared on the same draws of what they share).
2. The configuration becomes a :class:`~actlib.experiments.factorization.FactorizationCell` of the
   study's mode (:func:`actlib.experiments.factorization.make_cell`, one training seed,
   :data:`TUNING_SEED`) and trains on the cell's training data (``data_seed``) exactly as
   :func:`actlib.train.fit` would (same initialisation, minibatches and keys), in segments.
3. After ``r0 = steps // 10`` and ``3 r0`` steps, the latents of the **validation** set are scored
   and reported to :class:`optuna.pruners.SuccessiveHalvingPruner` (reduction factor 3): a trial
   continues only while its score is in the top third of the trials that reached the same step
   (Optuna's asynchronous rule; the first trials are compared with fewer), so most steps go to
   promising configurations. A trial whose loss turns NaN/Inf is pruned (``diverged``).
4. The score is the mean diagonal R² of the Hungarian-aligned R² matrix
   (:func:`actlib.experiments.factorization.score_latents`); on the toy DBN domains of Chapter 4
   it is the corrected diagonal of Eq. 4.32, the score Chapter 4 reports there.

Validation, never test. The cells of Table 3.2 train on data collected with ``data_seed`` and
report scores on data collected with ``data_seed + 1``. Trials are scored on a third set,
collected with ``data_seed + 2`` (:data:`VALIDATION_SEED_OFFSET`), of the same size and from the
same distribution (uniform random actions); the reported evaluation set is never collected here.

Records. Everything lives in an Optuna journal, ``data/tuning/<study>.jsonl`` with
``<study> = <chapter>_<domain>_<method>_<mode>`` (:func:`study_name`), one JSON object a line,
appended and fsynced per operation (:class:`optuna.storages.JournalStorage` over a
:class:`optuna.storages.journal.JournalFileBackend`). Per trial: the sampled parameters, the
full cell configuration and its hash, the validation score at every report step, the final
validation scores, the final training loss (mean of the last 100 steps) and its unweighted terms,
the steps trained, the wall time and the process's CPU time (they differ on a shared core). The
study records its budget, seeds and space; resuming it with another budget is refused.

Resuming. Run the same command again: the trials that finished (complete or pruned) are counted
and only the missing ones run. A trial left ``RUNNING`` by a killed process is marked ``FAIL``
(never counted; its rung scores, like every trial's, stay visible to the pruner). An unfinished
last line (a process killed while appending) is ignored by Optuna's reader; :func:`run_study`
drops it before appending, which would otherwise turn it into an error in the middle of the file.
A corrupt line elsewhere raises ``ValueError`` naming it (Optuna cannot read such a journal). One process per study: a second one is refused
(an exclusive ``flock`` on the journal while a search runs).

Usage::

    python -m actlib.experiments.tuning --method acf --domain taxi --trials 16 --mode quick
    python -m actlib.experiments.tuning --method acf --domain taxi --summary   # print the table
    python -m actlib.experiments.tuning --method acf,markov,gcl,dms,vae --domain taxi --trials 16 --step 2

    from actlib.experiments.tuning import best_config, summary
    from actlib.experiments.factorization import make_cell
    cell = make_cell("taxi", "acf", mode="full", **best_config("acf", "taxi"))

:func:`best_config` returns the winning trial's ``learning_rate``, ``batch_size`` and
``method_config`` (the make-cell defaults with the tuned values on top): the overrides of
:func:`~actlib.experiments.factorization.make_cell`, so full mode runs the tuned configuration
at its own budget and seeds. The stored cells of ``actlib.reproduce`` do not read it (that would
change their config hashes); wiring it in is the caller's decision. :func:`summary` gives every
trial as a JSON-able table, with the configuration the validation score picks and the one the
lowest final training loss would pick (an unsupervised criterion; note that the loss of one
configuration is a sum weighted by its own λs, so it compares poorly across configurations).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import fcntl
import json
import math
import sys
import time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from actlib.config import check_mode
from actlib.envs.toy_dbn import GENERATORS
from actlib.experiments.factorization import (
    DOMAINS,
    METHODS,
    TOY_DBN_DOMAINS,
    FactorizationCell,
    chapter_of,
    make_cell,
    n_factors,
    score_latents,
)
from actlib.experiments.protocol import Run

__all__ = ["LogUniform", "Choice", "Widths", "SEARCH_SPACES", "CELL_FIELDS", "TUNING_SEED",
           "VALIDATION_SEED_OFFSET", "REDUCTION_FACTOR", "StudySpec", "study_spec", "study_name",
           "journal_path", "slot_seed", "config_from_params", "run_study", "run_in_turn", "best_config", "summary",
           "TRIALS", "finished_trials", "tuned_cell", "picked_cell", "picked_source", "stored_defaults_score", "DefaultsTrial", "StudyData",
           "SegmentTrainer", "cell_trainer", "run_search", "main"]

#: Training seed of every trial (the first seed of the reported cells).
TUNING_SEED = 0
#: Validation data are collected with ``data_seed + 2``: the cells train on ``data_seed`` and
#: report on ``data_seed + 1``.
VALIDATION_SEED_OFFSET = 2
#: Reduction factor η of the successive-halving pruner: reports after ``steps // 10`` and
#: ``η * (steps // 10)`` steps, a third of the trials surviving each.
REDUCTION_FACTOR = 3
#: Version of what :func:`run_study` records (``format`` in the study's ``spec`` attribute).
_FORMAT = 1
#: Steps whose losses are averaged into ``final_loss`` (as ``score_cell``).
_LOSS_WINDOW = 100


# ---------------------------------------------------------------------------------------------
# Search spaces
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class LogUniform:
    """A float drawn log-uniformly from ``[low, high]``."""

    low: float
    high: float

    def suggest(self, trial, name: str) -> float:
        return trial.suggest_float(name, self.low, self.high, log=True)

    def decode(self, value) -> float:
        return float(value)

    def describe(self) -> dict[str, Any]:
        return {"log_uniform": [self.low, self.high]}


@dataclasses.dataclass(frozen=True)
class Choice:
    """One of ``choices`` (ints, floats, strings or None), uniformly."""

    choices: tuple

    def suggest(self, trial, name: str):
        return trial.suggest_categorical(name, self.choices)

    def decode(self, value):
        return value

    def describe(self) -> dict[str, Any]:
        return {"choice": list(self.choices)}


@dataclasses.dataclass(frozen=True)
class Widths:
    """Hidden widths, one tuple of ``choices`` uniformly; Optuna stores the label ``"256x256"``."""

    choices: tuple[tuple[int, ...], ...]

    @staticmethod
    def label(widths: tuple[int, ...]) -> str:
        return "x".join(str(w) for w in widths)

    def suggest(self, trial, name: str) -> str:
        return trial.suggest_categorical(name, tuple(self.label(c) for c in self.choices))

    def decode(self, value: str) -> tuple[int, ...]:
        return tuple(int(w) for w in value.split("x"))

    def describe(self) -> dict[str, Any]:
        return {"choice": [self.label(c) for c in self.choices]}


#: Fields of :class:`~actlib.experiments.factorization.FactorizationCell` a space may tune; every
#: other name in a space is a field of the method's ``Config``.
CELL_FIELDS = ("learning_rate", "batch_size")

_LAMBDA = LogUniform(0.1, 10.0)
_COMMON = {
    "learning_rate": LogUniform(1e-4, 3e-3),                       # AdamW, default 1e-3
    "batch_size": Choice((64, 128, 256)),                          # default 128
    "encoder_hidden": Widths(((128, 128), (256, 256), (512, 512), (256, 256, 256))),  # default 256x256
}
_NOISE = LogUniform(0.01, 0.3)                                     # latent noise, default 0.05

#: The space of each method: parameter name (a config field) -> distribution. Every method
#: shares the optimiser, batch and encoder dimensions; the rest are its own loss weights and
#: settings, around the defaults of its ``Config`` (all λ = 1). ACF's ``n_negatives`` None means
#: every other sample of the batch (Algorithm 1); the stored cells use 32.
SEARCH_SPACES: dict[str, dict[str, LogUniform | Choice | Widths]] = {
    "acf": {**_COMMON, "noise_std": _NOISE, "n_negatives": Choice((8, 16, 32, 64, None)),
            "lambda_align": _LAMBDA, "lambda_fwd": _LAMBDA, "lambda_inv": _LAMBDA, "lambda_pi": _LAMBDA},
    "gcl": {**_COMMON, "noise_std": _NOISE, "n_negatives": Choice((1, 2, 4, 8))},
    "markov": {**_COMMON, "lambda_inv": _LAMBDA, "lambda_ratio": _LAMBDA, "lambda_smooth": _LAMBDA,
               "smooth_threshold": LogUniform(0.01, 1.0)},
    "dms": {**_COMMON, "beta": _LAMBDA, "lambda_z": LogUniform(0.01, 1.0), "lambda_a": LogUniform(0.01, 1.0)},
    "vae": {**_COMMON, "beta": _LAMBDA},
}

_ALL_DOMAINS = {**DOMAINS, **TOY_DBN_DOMAINS}


def config_from_params(method: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """The :func:`make_cell` overrides of Optuna ``params`` (names of :data:`SEARCH_SPACES`):
    ``{"learning_rate", "batch_size", "method_config"}``, the method config being the cell's
    defaults with the sampled values on top."""
    space = SEARCH_SPACES[method]
    unknown = sorted(set(params) - set(space))
    if unknown:
        raise KeyError(f"parameters {unknown} are not in the {method!r} search space {sorted(space)}")
    values = {name: space[name].decode(value) for name, value in params.items()}
    defaults = dict(make_cell("grid2d", method, mode="quick").method_config)  # the same on every domain
    return {**{name: values[name] for name in CELL_FIELDS if name in values},
            "method_config": {**defaults, **{k: v for k, v in values.items() if k not in CELL_FIELDS}}}


# ---------------------------------------------------------------------------------------------
# Studies
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class StudySpec:
    """What fixes a study: the (method, domain), the budget of every trial and the seeds.

    Attributes:
        method, domain: keys of ``METHODS`` and of ``DOMAINS`` / ``TOY_DBN_DOMAINS``.
        mode: the budget's mode (``make_cell``); steps, n_train, n_eval: the budget itself.
        seed: seed of the sampler (:func:`slot_seed`).
        data_seed: the cells' data seed; validation data use ``data_seed + 2``.
        generator: the toy DBN domains' generator (:data:`actlib.envs.toy_dbn.GENERATORS`);
            another than ``"current"`` names the study (:func:`study_name`) and enters its record.
    """

    method: str
    domain: str
    mode: str
    steps: int
    n_train: int
    n_eval: int
    seed: int
    data_seed: int
    generator: str = "current"

    @property
    def validation_seed(self) -> int:
        return self.data_seed + VALIDATION_SEED_OFFSET

    @property
    def report_steps(self) -> tuple[int, int]:
        """Steps at which the validation score goes to the pruner: ``r0`` and ``η r0``."""
        first = max(1, self.steps // 10)
        return first, REDUCTION_FACTOR * first

    def attrs(self) -> dict[str, Any]:
        """What the study stores as its user attribute ``spec`` (JSON). The current generator is
        left out, so the studies stored before the field existed still match their record."""
        fields = dataclasses.asdict(self)
        if fields["generator"] == "current":
            del fields["generator"]
        return {"format": _FORMAT, **fields, "validation_seed": self.validation_seed,
                "tuning_seed": TUNING_SEED, "report_steps": list(self.report_steps),
                "reduction_factor": REDUCTION_FACTOR,
                "space": {name: dim.describe() for name, dim in SEARCH_SPACES[self.method].items()}}


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def study_spec(method: str, domain: str, *, mode: str = "quick", seed: int = 0, steps: int | None = None,
               n_train: int | None = None, n_eval: int | None = None, generator: str = "current") -> StudySpec:
    """The :class:`StudySpec` of ``method`` on ``domain`` at ``mode``'s budget (``make_cell``);
    ``steps``, ``n_train``, ``n_eval`` override it (small values for tests). ``generator``: the
    toy DBN domains' generator (another than ``"current"`` only on those domains).

    Raises:
        KeyError: unknown method or domain (named). ValueError: a bad mode or budget (named).
    """
    if method not in METHODS:
        raise KeyError(f"unknown method {method!r}; known: {sorted(METHODS)}")
    if domain not in _ALL_DOMAINS:
        raise KeyError(f"unknown domain {domain!r}; known: {sorted(_ALL_DOMAINS)}")
    mode = check_mode(mode)
    cell = make_cell(domain, method, mode=mode, generator=generator)
    budget = {"steps": cell.steps if steps is None else steps,
              "n_train": cell.n_train if n_train is None else n_train,
              "n_eval": cell.n_eval if n_eval is None else n_eval}
    for name, value in budget.items():
        _check_int(name, value, 1)
    return StudySpec(method=method, domain=domain, mode=mode, seed=_check_int("seed", seed, 0),
                     data_seed=cell.data_seed, generator=cell.generator, **budget)


def study_name(method: str, domain: str, mode: str = "quick", generator: str = "current") -> str:
    """``<chapter>_<domain>_<method>_<mode>``, e.g. ``ch3_taxi_acf_quick``; off the current
    generator ``<chapter>_<domain>_<method>_<generator>_<mode>``."""
    variant = "" if generator == "current" else f"_{generator}"
    return f"{chapter_of(domain)}_{domain}_{method}{variant}_{mode}"


def journal_path(method: str, domain: str, mode: str = "quick", directory: str | Path | None = None,
                 generator: str = "current") -> Path:
    """``<directory>/<study>.jsonl``; the default directory is ``data/tuning`` (``$ACTLIB_DATA``)."""
    if directory is None:
        from actlib.results import data_dir

        directory = data_dir() / "tuning"
    return Path(directory) / f"{study_name(method, domain, mode, generator)}.jsonl"


def slot_seed(seed: int, slot: int) -> int:
    """Seed of the sampler that draws the ``slot``-th finished trial's configuration."""
    return int(np.random.SeedSequence([seed, slot]).generate_state(1)[0])


def _parses(line: bytes) -> bool:
    try:
        json.loads(line)
    except ValueError:  # JSONDecodeError, UnicodeDecodeError
        return False
    return True


def _drop_unfinished_last_line(path: Path) -> None:
    """Remove a last line that Optuna's reader skips (no newline, or not JSON): left by a process
    killed while appending, it would become a mid-file error once another line follows.

    Raises:
        ValueError: a line other than the last is not JSON (Optuna cannot read the journal).
    """
    if not path.is_file():
        return
    content = path.read_bytes()
    *complete, tail = content.split(b"\n")  # tail: b"" after a final newline, else the unfinished line
    lines = [line + b"\n" for line in complete] + ([tail] if tail else [])
    bad = [i for i, line in enumerate(lines) if not (line.endswith(b"\n") and _parses(line))]
    if not bad:
        return
    if bad != [len(lines) - 1]:
        raise ValueError(f"{path}: journal line {bad[0] + 1} of {len(lines)} is not JSON; Optuna cannot read "
                         "the study (restore the file from git)")
    warnings.warn(f"{path}: dropping an unfinished last journal line ({len(lines[-1])} bytes), "
                  "which Optuna ignores", RuntimeWarning, stacklevel=3)
    with path.open("r+b") as f:
        f.truncate(len(content) - len(lines[-1]))


@contextlib.contextmanager
def _exclusive(path: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on the journal, refusing a second process on the same study."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("ab") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RuntimeError(f"another process is running the study in {path}") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _storage(path: Path):
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    return JournalStorage(JournalFileBackend(str(path)))


def _load(path: Path, name: str):
    import optuna

    if not path.is_file() or path.stat().st_size == 0:
        raise FileNotFoundError(f"no tuning journal at {path}; run: python -m actlib.experiments.tuning "
                                f"--method ... --domain ... --trials 16")
    return optuna.load_study(study_name=name, storage=_storage(path))


# ---------------------------------------------------------------------------------------------
# Training in segments
# ---------------------------------------------------------------------------------------------

class SegmentTrainer:
    """:func:`actlib.train.fit`'s training of one seed, advanced step by step to report scores.

    The same initialisation, optimiser (AdamW), minibatches and per-step keys as
    ``fit(method.loss, method.init, data, steps=..., seed=seed, ...)`` (step ``i`` uses
    ``fold_in(key, i)``, so segments of any length give fit's result, up to the rounding of an
    initialisation run outside ``jit``), from fit's own chunk runner.
    """

    def __init__(self, method, data: dict[str, np.ndarray], *, seed: int, batch_size: int,
                 learning_rate: float, execution: Mapping[str, str]):
        import jax
        import jax.numpy as jnp

        from actlib.train import chunk_runner, default_optimizer

        optimizer = default_optimizer(learning_rate)
        device_data = jax.tree_util.tree_map(jnp.asarray, data)

        # fit's init_one, run eagerly on one seed (compiling it took ~7 s a trial) with the seed axis added
        init_key, train_key = jax.random.split(jax.random.key(seed))
        params = method.init(init_key)
        self.carry = jax.tree_util.tree_map(lambda x: x[None], (params, optimizer.init(params)))
        self.keys = train_key[None]
        self.run_chunk = chunk_runner(method.loss, optimizer, device_data, batch_size=batch_size,
                                      loop=execution["loop"], seed_batching=execution["seed_batching"])
        self.method = method
        self.done = 0
        self.losses: list[np.ndarray] = []
        self.aux: list[dict[str, np.ndarray]] = []

    def advance(self, to: int, chunk: int) -> bool:
        """Train up to step ``to`` in chunks of ``chunk`` steps; False if a loss became NaN/Inf."""
        while self.done < to:
            length = min(chunk, to - self.done)
            self.carry, (losses, aux) = self.run_chunk(self.carry, self.keys, self.done, length)
            losses = np.asarray(losses)[0]
            self.losses.append(losses)
            self.aux.append({k: np.asarray(v)[0] for k, v in aux.items()})
            self.done += length
            if not np.isfinite(losses).all():
                return False
        return True

    def params(self):
        import jax

        return jax.tree_util.tree_map(lambda x: x[0], self.carry[0])

    def encode(self, obs) -> np.ndarray:
        """Latents ``[N, K]`` of ``obs`` under the current parameters."""
        return np.asarray(self.method.encode(self.params(), obs))

    def final_loss(self) -> tuple[float, dict[str, float]]:
        """Mean loss and mean auxiliary terms of the last :data:`_LOSS_WINDOW` steps."""
        losses = np.concatenate(self.losses)[-_LOSS_WINDOW:]
        aux = {k: float(np.mean(np.concatenate([a[k] for a in self.aux])[-_LOSS_WINDOW:])) for k in self.aux[0]}
        return float(np.mean(losses)), aux


# ---------------------------------------------------------------------------------------------
# The search
# ---------------------------------------------------------------------------------------------

class StudyData:
    """A study's training data (``data_seed``) and validation data (``data_seed + 2``)."""

    def __init__(self, spec: StudySpec):
        from actlib.experiments.factorization import cell_data
        from actlib.methods.acf import observation_mean

        cell = _trial_cell(spec, {})  # its generator decides where the data come from
        self.train = cell_data(cell, spec.n_train, seed=spec.data_seed)
        self.validation = cell_data(cell, spec.n_eval, seed=spec.validation_seed)
        self.n_actions = int(max(self.train.action.max(), self.validation.action.max())) + 1
        self.input_mean = observation_mean(self.train.obs)
        self.baseline = None
        if spec.domain in TOY_DBN_DOMAINS:
            from actlib.metrics import baseline_r2

            self.baseline = baseline_r2(self.validation.state, seed=spec.data_seed)

    def latent_scores(self, z: np.ndarray) -> dict[str, Any]:
        """:func:`~actlib.experiments.factorization.score_latents` of latents ``z`` ``[N, K]`` on the
        validation set (the R² matrix and every score, corrected on the toy domains)."""
        return score_latents(z, self.validation.state, seed=TUNING_SEED, baseline=self.baseline)

    def score(self, z: np.ndarray, *, entry: dict[str, Any] | None = None) -> dict[str, Any]:
        """Validation scores of latents ``z`` ``[N, K]``; ``value`` is the search's objective.
        ``entry``: :meth:`latent_scores` of ``z``, when the caller has it."""
        entry = self.latent_scores(z) if entry is None else entry
        scores = {k: entry[k] for k in ("diag", "off_ch3", "off_mean", "off_max")}
        if self.baseline is not None:
            scores["corrected_diag"] = entry["corrected"]["diag"]
        return {**scores, "value": scores.get("corrected_diag", scores["diag"])}


def _trial_cell(spec: StudySpec, overrides: Mapping[str, Any]) -> FactorizationCell:
    return make_cell(spec.domain, spec.method, mode=spec.mode, seeds=(TUNING_SEED,), steps=spec.steps,
                     n_train=spec.n_train, n_eval=spec.n_eval, generator=spec.generator, **overrides)


def cell_trainer(cell: FactorizationCell, data: StudyData, *, seed: int = TUNING_SEED) -> SegmentTrainer:
    """A :class:`SegmentTrainer` of ``cell``'s method and configuration on ``data``'s training set,
    with training seed ``seed`` (by default :data:`TUNING_SEED`: what a trial trains, and what the
    adapter searches pretrain)."""
    from actlib.experiments.factorization import training_execution

    method = METHODS[cell.method](n_factors(cell.domain), data.n_actions, data.train.obs.shape[1:],
                                  input_mean=data.input_mean, **dict(cell.method_config))
    batch = {"obs": data.train.obs, "action": data.train.action, "next_obs": data.train.next_obs}
    return SegmentTrainer(method, batch, seed=seed, batch_size=cell.batch_size,
                          learning_rate=cell.learning_rate,
                          execution=training_execution(method, data.train.obs.shape[1:]))


def _objective(trial, spec: StudySpec, data: StudyData) -> float:
    """Train and score one sampled configuration; raises ``optuna.TrialPruned`` when pruned."""
    import optuna

    start, start_cpu = time.perf_counter(), time.process_time()
    space = SEARCH_SPACES[spec.method]
    cell = _trial_cell(spec, config_from_params(spec.method, {n: d.suggest(trial, n) for n, d in space.items()}))
    trial.set_user_attr("config", {**cell.as_config(), "config_hash": cell.config_hash})
    trainer = cell_trainer(cell, data)
    chunk = math.gcd(*spec.report_steps, spec.steps)

    def record(**extra) -> None:
        loss, aux = trainer.final_loss()
        for key, value in {"final_loss": loss, "final_aux": aux, "steps": trainer.done,
                           "wall_s": time.perf_counter() - start, "cpu_s": time.process_time() - start_cpu,
                           **extra}.items():
            trial.set_user_attr(key, _finite(value))

    for step in spec.report_steps:
        if step >= spec.steps:
            break
        if not trainer.advance(step, chunk):
            record(diverged=True)
            raise optuna.TrialPruned(f"loss became NaN/Inf before step {trainer.done}")
        trial.report(data.score(trainer.encode(data.validation.obs))["value"], step)
        if trial.should_prune():
            record(diverged=False)
            raise optuna.TrialPruned(f"pruned at step {step}")
    if not trainer.advance(spec.steps, chunk):
        record(diverged=True)
        raise optuna.TrialPruned(f"loss became NaN/Inf before step {trainer.done}")
    scores = data.score(trainer.encode(data.validation.obs))
    record(diverged=False, validation=scores)
    return scores["value"]


def _finite(value):
    """``value`` with every NaN/Inf float (in nested dicts too) replaced by None, for JSON."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _finished(study) -> int:
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)))


def run_study(method: str, domain: str, trials: int, *, mode: str = "quick", seed: int = 0,
              directory: str | Path | None = None, steps: int | None = None, n_train: int | None = None,
              n_eval: int | None = None, progress: bool = True, generator: str = "current") -> Path:
    """Run the random search of ``method`` on ``domain`` until ``trials`` trials have finished.

    Resumes the journal :func:`journal_path` ``(method, domain, mode, directory)``: finished
    trials (complete or pruned) count, a trial left running by a killed process is marked failed,
    and only the missing trials run. ``steps``, ``n_train``, ``n_eval`` override the mode's
    budget (:func:`study_spec`); a journal made with another budget or seed is refused.
    ``generator``: the toy DBN domains' generator; another than ``"current"`` is its own study.

    Returns:
        The journal's path.

    Raises:
        KeyError: unknown ``method``/``domain``. ValueError: ``trials < 1``, a bad budget, or a
        journal of another budget. RuntimeError: another process holds the study.
    """
    import optuna

    trials = _check_int("trials", trials, 1)
    spec = study_spec(method, domain, mode=mode, seed=seed, steps=steps, n_train=n_train, n_eval=n_eval,
                      generator=generator)
    pruner = optuna.pruners.SuccessiveHalvingPruner(min_resource=spec.report_steps[0],
                                                    reduction_factor=REDUCTION_FACTOR)
    data: list[StudyData] = []  # collected once, when the first missing trial starts

    def objective(trial) -> float:
        if not data:
            data.append(StudyData(spec))
        return _objective(trial, spec, data[0])

    return run_search(journal_path(method, domain, spec.mode, directory, spec.generator),
                      study_name(method, domain, spec.mode, spec.generator), spec.attrs(), trials, objective,
                      seed=spec.seed, pruner=pruner, progress=progress)


def run_search(path: Path, name: str, attrs: dict[str, Any], trials: int, objective, *, seed: int,
               pruner=None, progress: bool = True) -> Path:
    """The journaled random search under :func:`run_study` (and the adapter searches of
    :mod:`actlib.experiments.nash_tuning`): run ``objective(trial) -> value`` until ``trials`` trials
    of the study ``name`` in the journal ``path`` have finished.

    The study records ``attrs`` as its ``spec`` and refuses to resume under other ones; the
    ``k``-th finished trial's sampler is seeded with :func:`slot_seed` ``(seed, k)``; a trial left
    running by a killed process is marked failed; ``objective`` raising ``optuna.TrialPruned``
    prunes its trial, any other exception fails it and propagates. One process per journal.

    Returns:
        ``path``.
    """
    import optuna
    from optuna.trial import TrialState

    with _exclusive(path):
        _drop_unfinished_last_line(path)
        storage = _storage(path)
        # create_study(load_if_exists=True) would append a duplicate creation record every sitting
        if name in optuna.get_all_study_names(storage):
            study = optuna.load_study(study_name=name, storage=storage)
        else:
            study = optuna.create_study(study_name=name, storage=storage, direction="maximize")
        if "spec" not in study.user_attrs:
            study.set_user_attr("spec", attrs)
        elif study.user_attrs["spec"] != json.loads(json.dumps(attrs)):
            raise ValueError(f"{path} holds a study with another budget, seed or space "
                             f"({study.user_attrs['spec']}), not {attrs}: use another directory")
        for stale in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            study.tell(stale.number, state=TrialState.FAIL)
        while (done := _finished(study)) < trials:
            sampler = optuna.samplers.RandomSampler(seed=slot_seed(seed, done))
            study = optuna.load_study(study_name=name, storage=storage, sampler=sampler, pruner=pruner)
            trial = study.ask()
            try:
                value = objective(trial)
            except optuna.TrialPruned:
                study.tell(trial, state=TrialState.PRUNED)
            except BaseException:
                study.tell(trial, state=TrialState.FAIL)
                raise
            else:
                study.tell(trial, value)
            if progress:
                row = _row(study.trials[trial.number])
                print(f"{name} trial {row['number']} ({done + 1}/{trials}): {row['state']}, value "
                      f"{row['value']}, {row['steps']} steps, {row['wall_s']:.1f} s ({row['cpu_s']:.1f} s CPU)",
                      file=sys.stderr)
    return path


def run_in_turn(methods: list[str] | tuple[str, ...], domain: str, trials: int, *, step: int = 2,
                **kwargs) -> list[Path]:
    """Advance the studies of several ``methods`` on ``domain`` in turn, ``step`` trials at a time.

    Equal effort when a sitting may end at any moment: each round brings every method to the same
    number of finished trials (``step``, ``2 step``, ... up to ``trials``) before any goes further,
    so a search stopped midway leaves the methods at most ``step`` trials apart. Resumes like
    :func:`run_study` (whose keyword arguments ``kwargs`` takes).

    Raises:
        ValueError: empty ``methods``, a repeated method, ``trials < 1`` or ``step < 1``.
        KeyError: an unknown method.
    """
    methods = list(methods)
    if not methods:
        raise ValueError("methods: give at least one method")
    if len(set(methods)) != len(methods):
        raise ValueError(f"methods: {methods} names a method twice")
    for method in methods:
        if method not in SEARCH_SPACES:
            raise KeyError(f"methods: unknown method {method!r}; known: {sorted(SEARCH_SPACES)}")
    trials = _check_int("trials", trials, 1)
    step = _check_int("step", step, 1)
    paths = []
    for target in [*range(step, trials, step), trials]:
        paths = [run_study(method, domain, target, **kwargs) for method in methods]
    return paths


@dataclasses.dataclass(frozen=True)
class DefaultsTrial(Run):
    """The method's default settings trained and scored exactly as one trial of its search (a :class:`Run`).

    What the search would have scored had it drawn the defaults (the ``make_cell`` settings of the
    untuned cells, every λ = 1): training seed :data:`TUNING_SEED`, the study's budget and
    training data, the **validation** data. A pick below this score means the search's random
    draws found nothing as good as the defaults. Named ``<study>_defaults``
    (e.g. ``ch4_dbn_diagonal_acf_reference_quick_defaults``).
    """

    method: str
    domain: str
    mode: str = "quick"
    generator: str = "current"

    @property
    def seeds(self) -> tuple[int, ...]:
        return (TUNING_SEED,)

    @property
    def spec(self) -> StudySpec:
        return study_spec(self.method, self.domain, mode=self.mode, generator=self.generator)

    @property
    def name(self) -> str:
        return f"{study_name(self.method, self.domain, self.mode, self.generator)}_defaults"

    def as_config(self) -> dict[str, Any]:
        cell = _trial_cell(self.spec, {})
        return {"spec": self.spec.attrs(), "cell": {**cell.as_config(), "config_hash": cell.config_hash}}

    @property
    def budget(self) -> str:
        return f"1 seed, {self.spec.steps} steps (the search's trial budget)"

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """Train the defaults as a trial and score the validation set: ``{"validation", "final_loss", "timing_s"}``."""
        start = time.perf_counter()
        spec = self.spec
        data = StudyData(spec)
        trainer = cell_trainer(_trial_cell(spec, {}), data)
        finite = trainer.advance(spec.steps, math.gcd(*spec.report_steps, spec.steps))
        scores = data.score(trainer.encode(data.validation.obs)) if finite else None
        return {"validation": scores, "diverged": not finite, "final_loss": _finite(trainer.final_loss()[0]),
                "timing_s": {"total": time.perf_counter() - start}}


# ---------------------------------------------------------------------------------------------
# Reading the records
# ---------------------------------------------------------------------------------------------

def _row(trial) -> dict[str, Any]:
    """One trial as a JSON-able dict (``value``: its last validation score)."""
    attrs = trial.user_attrs
    return {"number": trial.number, "state": trial.state.name, "params": dict(trial.params),
            "value": trial.value if trial.value is None or math.isfinite(trial.value) else None,
            "intermediate": {str(step): v for step, v in sorted(trial.intermediate_values.items())},
            "validation": attrs.get("validation"), "final_loss": attrs.get("final_loss"),
            "final_aux": attrs.get("final_aux"), "steps": attrs.get("steps"),
            "wall_s": attrs.get("wall_s"), "cpu_s": attrs.get("cpu_s"), "diverged": attrs.get("diverged"),
            "config_hash": attrs.get("config", {}).get("config_hash")}


def _study(method: str, domain: str, mode: str, directory, generator: str = "current"):
    spec = study_spec(method, domain, mode=mode, generator=generator)
    return _load(journal_path(method, domain, spec.mode, directory, generator),
                 study_name(method, domain, spec.mode, generator))


def best_config(method: str, domain: str, *, mode: str = "quick", directory: str | Path | None = None,
                generator: str = "current") -> dict[str, Any]:
    """The overrides of the complete trial with the best validation score:
    ``{"learning_rate", "batch_size", "method_config"}``, for
    ``make_cell(domain, method, mode="full", **best_config(method, domain))``.

    Raises:
        FileNotFoundError: no journal. ValueError: no trial completed yet.
    """
    from optuna.trial import TrialState

    study = _study(method, domain, mode, directory, generator)
    if not study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        raise ValueError(f"study {study.study_name!r} has no complete trial yet")
    return config_from_params(method, study.best_trial.params)


#: Finished trials a study needs before its best configuration is trained and reported
#: (:func:`tuned_cell`): the same for every method, so every method gets the same effort.
TRIALS = 16


def finished_trials(method: str, domain: str, *, mode: str = "quick", directory: str | Path | None = None,
                    generator: str = "current") -> int:
    """How many trials of the study have finished (complete or pruned); 0 without a journal."""
    if not journal_path(method, domain, mode, directory, generator).is_file():
        return 0
    return _finished(_study(method, domain, mode, directory, generator))


def _search_trials(study) -> list | None:
    """The complete trials with a finite validation score among the study's first :data:`TRIALS`
    finished ones, or None while fewer have finished."""
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(deepcopy=False) if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
    if len(done) < TRIALS:
        return None
    first = sorted(done, key=lambda t: t.number)[:TRIALS]
    return [t for t in first if t.state == TrialState.COMPLETE and t.value is not None and math.isfinite(t.value)]


def _search_best(study):
    """The complete trial with the best validation score among the study's first :data:`TRIALS`
    finished ones, or None while fewer have finished or none of them completed."""
    complete = _search_trials(study)
    return None if complete is None else max(complete, key=lambda t: t.value, default=None)


def _defaults_win(defaults: float | None, best: float) -> bool:
    """The pick rule: the defaults are trained only when they scored strictly above the search's best."""
    return defaults is not None and defaults > best


def tuned_cell(method: str, domain: str, seeds: Sequence[int], *, mode: str = "quick",
               directory: str | Path | None = None, generator: str = "current",
               defaults: float | None = None) -> FactorizationCell | None:
    """The cell that trains the search's pick on the reported data, or None before the search ends.

    The pick is the complete trial with the best validation score (:func:`best_config`) among the
    first :data:`TRIALS` finished ones once that many have finished, so the cell cannot change
    while a search goes on. ``defaults``: the validation score of the method's defaults trained
    as one more trial of the search (:func:`stored_defaults_score`); when it is above the
    search's best, the pick is the defaults (the random draws found nothing as good). None: the
    search's trials alone. The cell is trained at the search's own budget (``mode``) with
    ``seeds`` and scored on the evaluation set of the untuned cells (``data_seed + 1``), never on
    the validation set it was picked on; it is named ``<domain>_<method>_tuned`` and records the
    study's name in ``tuned``.
    """
    if not journal_path(method, domain, mode, directory, generator).is_file():
        return None
    study = _study(method, domain, mode, directory, generator)  # read once
    best = _search_best(study)
    if best is None:
        return None
    overrides = {} if _defaults_win(defaults, best.value) else config_from_params(method, best.params)
    spec = study.user_attrs["spec"]  # the search's budget: the mode's, unless a test shrank it
    return make_cell(domain, method, mode=mode, seeds=tuple(seeds), tuned=study_name(method, domain, mode, generator),
                     generator=generator,
                     steps=spec["steps"], n_train=spec["n_train"], n_eval=spec["n_eval"], **overrides)


def stored_defaults_score(method: str, domain: str, *, mode: str = "quick", generator: str = "current") -> float | None:
    """The validation score of the stored, current :class:`DefaultsTrial` of the study, for
    :func:`tuned_cell`'s ``defaults``: ``-inf`` when the defaults diverged, None when no current
    record is stored (the trial has not run)."""
    from actlib.results import lookup

    found = lookup(DefaultsTrial(method, domain, mode=mode, generator=generator), "full")
    if found.values is None:
        return None
    scores = found.values["validation"]
    return -math.inf if scores is None else float(scores["value"])


def picked_cell(method: str, domain: str, seeds: Sequence[int], *, mode: str = "quick",
                generator: str = "current", directory: str | Path | None = None) -> FactorizationCell | None:
    """The cell of the pick every chapter trains: :func:`tuned_cell` made against the method's
    defaults, or None while the search has not finished or its defaults trial is not stored.

    For a study in the committed journal folder (``directory`` None), the pick is the better, on
    validation, of the search's first :data:`TRIALS` trials and the method's defaults trained and
    scored as one more trial (:class:`DefaultsTrial`, :func:`stored_defaults_score`): every method
    gets its random draws and its defaults, the same effort, and a search that found nothing as
    good as the defaults trains the defaults. For a study in another ``directory`` (a test's, an
    ad hoc search's) there is no stored defaults trial: the search's trials alone.
    """
    defaults = None
    if directory is None:
        defaults = stored_defaults_score(method, domain, mode=mode, generator=generator)
        if defaults is None:
            return None
    return tuned_cell(method, domain, tuple(seeds), mode=mode, generator=generator, directory=directory,
                      defaults=defaults)


def picked_source(method: str, domain: str, *, mode: str = "quick",
                  generator: str = "current") -> tuple[str, float] | None:
    """Where :func:`picked_cell`'s pick comes from, and the validation score it was picked on:
    ``("search", best trial's score)`` or ``("defaults", the defaults trial's score)``; None while
    the search has not finished or its defaults trial is not stored."""
    defaults = stored_defaults_score(method, domain, mode=mode, generator=generator)
    if defaults is None or not journal_path(method, domain, mode, None, generator).is_file():
        return None
    best = _search_best(_study(method, domain, mode, None, generator))
    if best is None:
        return None
    return ("defaults", defaults) if _defaults_win(defaults, best.value) else ("search", float(best.value))


def summary(method: str, domain: str, *, mode: str = "quick", directory: str | Path | None = None,
            generator: str = "current") -> dict[str, Any]:
    """Every trial of the study as a JSON-able table, and the picks of two criteria.

    Returns:
        ``{"study", "spec", "counts", "trials", "throughput", "best_validation",
        "best_training_loss"}``: ``spec`` is the study's budget and space; ``counts`` the trials
        per state; ``trials`` one row per trial (:func:`_row`); ``throughput`` the finished
        trials per hour of wall time and the share of their full step budgets they trained; ``best_validation`` the complete trial with the highest
        validation score and ``best_training_loss`` the complete trial with the lowest final
        training loss (None when no trial completed), each ``{"number", "value", "final_loss",
        "config"}``.
    """
    study = _study(method, domain, mode, directory, generator)
    rows = [_row(t) for t in study.get_trials(deepcopy=False)]
    complete = [r for r in rows if r["state"] == "COMPLETE" and r["value"] is not None]

    def pick(row):
        if row is None:
            return None
        return {"number": row["number"], "value": row["value"], "final_loss": row["final_loss"],
                "config": config_from_params(method, row["params"])}

    counts: dict[str, int] = {}
    for row in rows:
        counts[row["state"]] = counts.get(row["state"], 0) + 1
    by_loss = [r for r in complete if r["final_loss"] is not None]
    return {"study": study.study_name, "spec": study.user_attrs["spec"], "counts": counts, "trials": rows,
            "throughput": _throughput(rows, study.user_attrs["spec"]["steps"]),
            "best_validation": pick(max(complete, key=lambda r: r["value"], default=None)),
            "best_training_loss": pick(min(by_loss, key=lambda r: r["final_loss"], default=None))}


def _throughput(rows: list[dict[str, Any]], budget: int) -> dict[str, Any]:
    """Trials per hour of the finished trials, and the share of their full budgets they trained
    (what the pruner saved: 1.0 would be every trial run to the end)."""
    done = [r for r in rows if r["state"] in ("COMPLETE", "PRUNED") and r["wall_s"] is not None]
    hours = sum(r["wall_s"] for r in done) / 3600
    steps = sum(r["steps"] or 0 for r in done)
    return {"finished": len(done), "wall_h": round(hours, 3),
            "trials_per_hour": round(len(done) / hours, 2) if hours > 0 else None,
            "steps_share": round(steps / (budget * len(done)), 3) if done else None}


def main(argv: list[str] | None = None) -> int:
    """Command line: run (or resume) studies, or print their :func:`summary` as JSON.

    ``--method`` takes one method or several separated by commas; several advance in turn,
    ``--step`` trials at a time (:func:`run_in_turn`).
    """
    parser = argparse.ArgumentParser(prog="python -m actlib.experiments.tuning", description=__doc__.split("\n")[0])
    parser.add_argument("--method", required=True,
                        help=f"one method or several separated by commas, of {', '.join(sorted(METHODS))}")
    parser.add_argument("--domain", required=True, choices=sorted(_ALL_DOMAINS))
    parser.add_argument("--trials", type=int, default=16, help="finished trials wanted (default 16)")
    parser.add_argument("--step", type=int, default=2,
                        help="with several methods: trials each advances per turn (default 2)")
    parser.add_argument("--mode", default="quick", help="budget of each trial: quick or full (default quick)")
    parser.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    parser.add_argument("--directory", default=None, help="journal folder (default data/tuning)")
    parser.add_argument("--generator", default="current", choices=GENERATORS,
                        help="the toy DBN domains' generator (default current; Chapter 4's tables use reference)")
    parser.add_argument("--summary", action="store_true", help="print the studies' tables and exit")
    args = parser.parse_args(argv)
    methods = [m.strip() for m in args.method.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        parser.error(f"--method: unknown {unknown or args.method!r}; known: {', '.join(sorted(METHODS))}")
    if not args.summary:
        run_in_turn(methods, args.domain, args.trials, step=args.step, mode=args.mode, seed=args.seed,
                    directory=args.directory, generator=args.generator)
    tables = [summary(m, args.domain, mode=args.mode, directory=args.directory, generator=args.generator)
              for m in methods]
    print(json.dumps(tables[0] if len(tables) == 1 else tables, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
