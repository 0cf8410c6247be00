"""Determinism: the same seed gives bitwise-identical results, a different seed different ones.

Already covered elsewhere: one loss evaluation is deterministic for ACF (test_acf.py), the four
baselines (test_baselines.py) and NMS-ACF (test_nms_acf.py); ``fit`` on a toy regression is
seed-deterministic (test_train.py); CAMP's *loss history* repeats under one seed
(test_camp.py::test_fit_is_deterministic_and_info_loss_decreases); initial ACF parameters depend
on the seed (test_reliability.py). Missing, and tested here:

* every training method, for a few steps with tiny networks, twice with one seed and once with
  another: every parameter leaf, the loss history and every auxiliary metric are
  ``np.array_equal`` for the repeat, and the other seed's parameters differ. NMS-ACF, the
  phase-conditioned adapter and the Nash-ACF adapter are fitted directly; ACF, GCL, DMS, Markov and
  the VAE through Chapter 3's runner (``train_cell``); DDQN through its online loop;
* the chapters' quick-mode runners at a shrunken budget (``dataclasses.replace`` on the cell),
  twice with seed 0 and once with seed 1: Chapter 3's ``train_cell`` + ``score_cell``, Chapter 4's
  ``run_nash_cell``, Chapter 5's ``run_cell`` (CAMP's training and loss history, the MI matrix,
  planning with DDQN: CAMP's metrics are checked here), Chapter 6's ``run_phase_toy``; their
  JSON-ready results must be equal with floats compared exactly (timings aside) and differ
  between the seeds;
* every stored result in ``data/results`` records its seeds.

Not run, for the time budget (each would add a minute on one core): Chapter 6's reproduce cells
(``CubeCell`` needs a MuJoCo collection long enough for the cubes to move, ``TaxiPhaseCell`` a
Taxi ACF pretraining); Chapter 6's live NMS-ACF training is the ``fit`` above.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import jax
import numpy as np
import pytest
from test_ddqn import TinySMDP

from actlib import results
from actlib.ddqn import DDQNConfig, GymBatch, ddqn, train_ddqn
from actlib.methods import (
    NashACFConfig,
    NMSACFConfig,
    PhaseNashConfig,
    nash_acf,
    nms_acf,
    phase_nash,
    segment_batch,
)
from actlib.methods.phase_nash import stratify
from actlib.train import fit

ROOT = Path(__file__).resolve().parents[1]
SEEDS = (3, 4)
N, D, A, K = 64, 6, 4, 2


def _rng(seed=0):
    return np.random.default_rng(seed)


def _signals(k=K, columns=A - 1, n=N):
    rng = _rng(1)
    return {"z": rng.normal(size=(n, k)).astype(np.float32), "z_next": rng.normal(size=(n, k)).astype(np.float32),
            "cross_hessian": rng.normal(size=(n, k, k)).astype(np.float32),
            "score_difference": rng.normal(size=(n, columns, k)).astype(np.float32)}


def _segments():
    rng = _rng(3)
    return segment_batch(rng.normal(size=(N, D)), rng.normal(size=(N, 3, 2)), rng.normal(size=(N, D)),
                         phase=rng.integers(0, 2, N), kappa=rng.integers(1, 4, N), n_phases=2)


def _phase_signals():
    arrays, _ = stratify(_signals(k=2 * K, columns=2), np.arange(N) % 2, n_phases=2, rows=32, seed=0)
    return arrays


METHODS = {
    "nash_acf": lambda: (nash_acf(NashACFConfig(K, A)), _signals()),
    "nms_acf": lambda: (nms_acf(NMSACFConfig(n_factors=K, action_dim=2, max_steps=3, n_phases=2, n_negatives=4,
                                             encoder_hidden=(8,), energy_width=4, context_hidden=(4,),
                                             next_hidden=(4,), summary_features=4, head_dim=2,
                                             decoder_hidden=(4,)), D), _segments()),
    "phase_nash": lambda: (phase_nash(PhaseNashConfig(K, 2, 2, (0.5, 0.5), block=2)), _phase_signals()),
}


def _leaves(tree) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


def _equal(a, b) -> bool:
    la, lb = _leaves(a), _leaves(b)
    return len(la) == len(lb) and all(np.array_equal(x, y) for x, y in zip(la, lb, strict=True))


# --------------------------------------------------------------------------------------------
# the runs, in one child process that shares compiled programs between a run and its repeat
# --------------------------------------------------------------------------------------------
#
# Compiling dominates these tiny runs, and every ``fit`` call compiles anew (its step function is a
# fresh closure). To stay within the time budget the child (1) enables JAX's persistent
# compilation cache, so the repeat of a run (and the same program under another seed) loads what
# the first execution compiled, and (2) compiles at XLA's backend optimisation level 0. Both only
# change how fast programs are built: what is checked is that a run is a deterministic function
# of its seed (keys, minibatches, data collection, host-side loops, scoring). That two fresh,
# fully optimised compilations agree is checked once here, in this process, with the default flags
# and no cache (:func:`test_training_recompiled_from_scratch_repeats_bitwise`), and for whole
# chapters by ``tools/chapter_determinism.py`` (fresh kernels).


def _same_json(a, b, path="result") -> str | None:
    """``None`` when two JSON-ready trees are equal with floats compared exactly (NaN equal to
    NaN, timings skipped), else the path of the first difference."""
    skip = ("timing_s", "seconds", "wall_time_s")
    if isinstance(a, dict) and isinstance(b, dict):
        if {k for k in a if k not in skip} != {k for k in b if k not in skip}:
            return f"{path} (keys)"
        return next((d for k in a if k not in skip for d in [_same_json(a[k], b[k], f"{path}.{k}")] if d), None)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            return f"{path} (length)"
        return next((d for i, (x, y) in enumerate(zip(a, b, strict=True))
                     for d in [_same_json(x, y, f"{path}[{i}]")] if d), None)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return None if np.array_equal(a, b, equal_nan=True) else path
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return None
    return None if a == b and type(a) is type(b) else f"{path}: {a!r} != {b!r}"


def _fit_runs(name: str) -> dict[str, object]:
    """One method trained for 4 steps with seed 3, again with seed 3, and with seed 4."""
    method, data = METHODS[name]()
    first, again, other = (fit(method.loss, method.init, data, steps=4, batch_size=16, seed=seed, chunk_size=2,
                               progress=False) for seed in (SEEDS[0], SEEDS[0], SEEDS[1]))
    return {"same": _equal(first.params, again.params) and np.array_equal(first.losses, again.losses)
            and first.aux.keys() == again.aux.keys()
            and all(np.array_equal(first.aux[k], again.aux[k]) for k in first.aux),
            "finite": bool(np.all(np.isfinite(first.losses))),
            "seeds_differ": not _equal(first.params, other.params) and not np.array_equal(first.losses, other.losses)}


def _ddqn_runs() -> dict[str, object]:
    agent = ddqn(DDQNConfig(gamma=0.9, hidden=(8,), batch_size=8, learning_starts=8, target_period=4,
                            epsilon_decay=20), 4, 3)

    def run(seed):
        out = train_ddqn(GymBatch([TinySMDP() for _ in range(3)]), agent, decisions=30, seed=seed)
        return out.state, out.buffer.data, out.episode_successes, out.env_steps

    (s1, b1, e1, t1), (s2, b2, e2, t2), (s3, b3, _, _) = run(0), run(0), run(1)
    return {"same": _equal(s1, s2) and _equal(b1, b2) and e1 == e2 and t1 == t2, "finite": True,
            "seeds_differ": not _equal(s1.params, s3.params) and not _equal(b1, b3)}


def _cell_runs(run, cell, other) -> dict[str, object]:
    """A runner twice on a single-seed cell, and once on the same cell with another seed."""
    first, again = run(cell), run(cell)
    return {"same": _same_json(first, again) is None, "detail": _same_json(first, again), "finite": True,
            "seeds_differ": _same_json(first, run(other)) is not None}


_TINY_PRETRAIN = dict(n_train=256, n_eval=128, steps=4, batch_size=32, seeds=(0,))


_LIVE_NASH_DOMAIN = "dbn_lower_triangular"  # Chapter 4's live domain (ch04_nash_acf.md, LIVE_DOMAIN)


def _factorization_runs(method: str, *, domain: str = "grid2d", score: bool = False) -> dict[str, object]:
    """Chapter 3's live runner (``train_cell``, and ``score_cell`` for its summary) at a tiny budget:
    seed 0 twice, seed 1 once (same program, so the persistent cache serves the repeats)."""
    from actlib.experiments.factorization import make_cell, score_cell, train_cell

    cell = dataclasses.replace(make_cell(domain, method, mode="quick"), **_TINY_PRETRAIN)
    first, again = train_cell(cell, progress=False), train_cell(cell, progress=False)
    other = train_cell(dataclasses.replace(cell, seeds=(1,)), progress=False)
    scores = _same_json(score_cell(first), score_cell(again)) if score else None
    return {"same": _equal(first.params, again.params) and np.array_equal(first.losses, again.losses)
            and scores is None, "detail": scores, "finite": bool(np.all(np.isfinite(first.losses))),
            "seeds_differ": not _equal(first.params, other.params)}


def _chapter_runs(chapter: str) -> dict[str, object]:
    if chapter == "ch4":
        from actlib.experiments.nash import make_nash_cell, run_nash_cell

        pretrain = {k: v for k, v in _TINY_PRETRAIN.items() if k != "seeds"}
        def nash_cell(seed):
            return make_nash_cell(_LIVE_NASH_DOMAIN, mode="quick", variants=("nash_at",), seeds=(seed,),
                                  pretrain_overrides=pretrain, adapter_steps=4, adapter_batch_size=32, n_signal=64)

        return _cell_runs(lambda c: run_nash_cell(c, progress=False), nash_cell(0), nash_cell(1))
    if chapter == "ch5":
        from actlib.experiments import camp as ch5

        cell = dataclasses.replace(ch5.make_cell(mode="quick"), seeds=(0,), n_data=48, n_heldout=32, camp_steps=3,
                                   batch_size=16, n_goals=1, rounds=1, imagination_decisions=8, rollout_decisions=8,
                                   ddqn_decisions=8, n_envs=4, n_eval=4, max_options=2)
        return _cell_runs(lambda c: ch5.run_cell(c, progress=False), cell, dataclasses.replace(cell, seeds=(1,)))
    # Chapter 6 runs the phase toy live, and an NMS-ACF fit (``fit:nms_acf`` above)
    from actlib.experiments.nms import run_phase_toy

    return _cell_runs(lambda seed: run_phase_toy(0.1, objectives=("phase_nash",), n=256, steps=3, batch_size=32,
                                                 seed=seed), 0, 1)


CHECKS = {**{f"fit:{name}": (lambda name=name: _fit_runs(name)) for name in ("nms_acf", "phase_nash")},
          "ddqn": _ddqn_runs,
          # ACF on Chapter 4's live domain: its tiny cell is then exactly Chapter 4's pretraining below
          "ch3:acf": lambda: _factorization_runs("acf", domain=_LIVE_NASH_DOMAIN, score=True),
          **{f"ch3:{m}": (lambda m=m: _factorization_runs(m)) for m in ("gcl", "dms", "markov", "vae")},
          "ch4:nash": lambda: _chapter_runs("ch4"), "ch5:camp_ddqn": lambda: _chapter_runs("ch5"),
          "ch6:phase_toy": lambda: _chapter_runs("ch6")}


def _child_main(out: str) -> None:
    """Run every check of :data:`CHECKS` and write their verdicts (and CPU seconds) to ``out``."""
    import json
    import resource

    report = {}
    for name, check in CHECKS.items():
        before = resource.getrusage(resource.RUSAGE_SELF)
        verdict = check()
        after = resource.getrusage(resource.RUSAGE_SELF)
        verdict["cpu_s"] = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
        report[name] = {k: (v if isinstance(v, str | float | type(None)) else bool(v)) for k, v in verdict.items()}
        Path(out).write_text(json.dumps(report, indent=1))  # after every check: a crash keeps the others


@pytest.fixture(scope="module")
def verdicts(tmp_path_factory):
    import json
    import os
    import subprocess
    import sys

    tmp = tmp_path_factory.mktemp("determinism")
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": str(tmp / "xla"), "ACTLIB_CACHE": str(tmp / "cache"),
           "XLA_FLAGS": f"{os.environ.get('XLA_FLAGS', '')} --xla_backend_optimization_level=0".strip(),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "-1",
           "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])}
    code = f"import test_determinism; test_determinism._child_main({str(tmp / 'report.json')!r})"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads((tmp / "report.json").read_text())


@pytest.mark.parametrize("name", list(CHECKS))
def test_same_seed_repeats_bitwise_and_other_seeds_differ(verdicts, name):
    verdict = verdicts[name]
    assert verdict["same"], f"{name}: the repeat differs at {verdict.get('detail')}"
    assert verdict["finite"] and verdict["seeds_differ"], verdict


def test_training_recompiled_from_scratch_repeats_bitwise():
    """No compilation cache in this process: two fresh compilations of one training run agree."""
    verdict = _fit_runs("nash_acf")  # the adapter starts at the identity: seeds differ by their minibatches
    assert verdict["same"] and verdict["finite"] and verdict["seeds_differ"], verdict


# --------------------------------------------------------------------------------------------
# stored results record their seeds
# --------------------------------------------------------------------------------------------


def _per_seed_seeds(values) -> list[int]:
    """Every ``"seed"`` recorded in a ``per_seed`` list anywhere under ``values``."""
    found = []
    if isinstance(values, dict):
        for key, value in values.items():
            if key == "per_seed" and isinstance(value, list):
                found += [row["seed"] for row in value if isinstance(row, dict) and "seed" in row]
            else:
                found += _per_seed_seeds(value)
    elif isinstance(values, list):
        for value in values:
            found += _per_seed_seeds(value)
    return found


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "data" / "results").glob("*.json")))
def test_stored_results_record_their_seeds(name):
    record = results.load_result(name)
    seeds = record["seeds"]
    assert isinstance(seeds, list) and seeds and all(isinstance(s, int) for s in seeds), seeds
    assert len(set(seeds)) == len(seeds)
    config = record["config"]
    # the seeds sit at the top, or in the nested cell a run wraps (a Nash cell's pretraining, a
    # defaults trial's cell, a control's base cell, an objective control's cube cell)
    wrapped = next((config[key] for key in ("pretrain", "cell", "base", "cube") if key in config), {})
    configured = config.get("seeds", wrapped.get("seeds"))
    assert configured is not None and list(configured) == seeds, f"config seeds {configured} != {seeds}"
    assert set(_per_seed_seeds(record["values"])) <= set(seeds)
