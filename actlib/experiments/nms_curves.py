"""Learning curves and the κ ablation of Chapter 6's cube energies (issue 20, item 4).

Table 6.2's cells (:class:`actlib.experiments.nms.CubeCell`) train the multi-time energy model for
a fixed number of steps with κ ∈ {1, 5, 10}. Two questions decide whether those numbers say
anything about NMS-ACF: has the energy (and the adapter after it) stopped improving at that budget,
and do the multi-time energies (κ > 1) leave the one-step regime at all? A
:class:`CubeCurveCell` answers both for one κ set:

* the energy model is trained with one seed, step for step as :func:`actlib.train.fit` would
  (:class:`~actlib.experiments.tuning.SegmentTrainer`), to the last of its ``checkpoints``; at
  each, the encoder ("ACF") and the phase-conditioned Nash adapter fitted on that checkpoint's
  signals ("+ NMS-ACF", ``adapter_steps``) are scored with the corrected block R² of §6.7.2;
* at the last checkpoint the adapter is fitted again for each of ``adapter_checkpoints`` steps;
* everything is scored on a **validation** set (collected with ``data_seed + 2``), never on the
  reported evaluation set of Table 6.2 (``data_seed + 1``), so a budget read off a curve is chosen
  on held-out data. The raw block R² matrices of the last checkpoint are stored too.

One cell per κ set of :data:`KAPPA_SETS` and cube domain is the κ ablation: {1} (one-step
energies only), {1, 5} and Table 6.2's {1, 5, 10}. Results are
``data/results/ch6_curve_<domain>_k<κ...>.json`` with values ``{"steps", "validation": {"acf":
[...], "nms_acf": [...]}, "final_loss", "train_s", "adapter_steps", "adapter_validation",
"r2_last", "plateau"}``. Run them with ``python -m actlib.reproduce ch6 --mode full --methods curve``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

from actlib.experiments.learning_curves import PLATEAU_TOLERANCE, plateau
from actlib.experiments.protocol import Run

__all__ = ["CURVE_STEPS", "ADAPTER_STEPS", "KAPPA_SETS", "PLATEAU_TOLERANCE", "CubeCurveCell", "curve_cells",
           "stored_curves", "plateau"]

#: Energy-model checkpoints of a curve (training steps), doubling up to 8/3 of Table 6.2's 1.5k.
CURVE_STEPS = (250, 500, 1_000, 2_000, 4_000)
#: Adapter budgets tried at the last checkpoint, doubling around Table 6.2's 500.
ADAPTER_STEPS = (125, 250, 500, 1_000, 2_000)
#: The κ sets of the ablation: one-step only, and the multi-time sets (the last is Table 6.2's).
KAPPA_SETS = ((1,), (1, 5), (1, 5, 10))
_SCORES = ("diag", "off_mean", "off_max", "object_contamination")


@dataclasses.dataclass(frozen=True)
class CubeCurveCell(Run):
    """One seed of a cube domain's NMS-ACF energy model, scored on validation data as it trains.

    Attributes:
        env_name: ``"cube-double"`` or ``"cube-triple"``; kappas: the segment lengths trained together.
        checkpoints: energy steps at which both columns are scored (increasing).
        adapter_checkpoints: adapter budgets tried on the last checkpoint's signals.
        seed, n_train, n_validation, batch_size, learning_rate: as :class:`~actlib.experiments.nms.CubeCell`;
        adapter_steps, adapter_batch_size, adapter_learning_rate, n_signal: the adapter at every checkpoint.
    """

    env_name: str
    kappas: tuple[int, ...]
    checkpoints: tuple[int, ...] = CURVE_STEPS
    adapter_checkpoints: tuple[int, ...] = ADAPTER_STEPS
    seed: int = 0
    n_train: int = 15_000
    n_validation: int = 3_000
    batch_size: int = 128
    learning_rate: float = 1e-3
    adapter_steps: int = 500
    adapter_batch_size: int = 64
    adapter_learning_rate: float = 3e-3
    n_signal: int = 2_048
    data_seed: int = 0

    def __post_init__(self):
        if self.env_name not in ("cube-double", "cube-triple"):
            raise KeyError(f"unknown cube domain {self.env_name!r}; expected 'cube-double' or 'cube-triple'")
        for name in ("kappas", "checkpoints", "adapter_checkpoints"):
            values = getattr(self, name)
            if not values or min(values) < 1 or list(values) != sorted(set(values)):
                raise ValueError(f"{name} must be increasing positive integers; got {values}")

    @property
    def name(self) -> str:
        return f"ch6_curve_{self.env_name.replace('-', '_')}_k{'_'.join(map(str, self.kappas))}"

    @property
    def seeds(self) -> tuple[int, ...]:
        return (self.seed,)

    @property
    def steps(self) -> int:
        return max(self.checkpoints)

    def as_config(self) -> dict[str, Any]:
        config = dataclasses.asdict(self)
        for name in ("kappas", "checkpoints", "adapter_checkpoints"):
            config[name] = list(config[name])
        config["seeds"] = [self.seed]
        config["scored_on"] = "validation (data_seed + 2)"
        return config

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """Train and score the curve (not resumable: ``resume`` is ignored)."""
        return _run_curve(self, progress)


def _scores(row: dict[str, Any]) -> dict[str, float]:
    return {**{k: float(row["corrected"][k]) for k in _SCORES}, "raw_diag": float(row["raw"]["diag"])}


def _run_curve(cell: CubeCurveCell, progress: bool) -> dict[str, Any]:
    from actlib.experiments.nms import (
        adapter_scores,
        cube_problem,
        encoder_signals,
        score_cube_seed,
    )
    from actlib.experiments.tuning import SegmentTrainer

    began = start = time.perf_counter()
    problem = cube_problem(cell.env_name, n_train=cell.n_train, n_score=cell.n_validation, kappas=cell.kappas,
                           n_signal=cell.n_signal, data_seed=cell.data_seed, score_seed=cell.data_seed + 2)
    collect_s = time.perf_counter() - start
    trainer = SegmentTrainer(problem.method, problem.batch, seed=cell.seed, batch_size=cell.batch_size,
                             learning_rate=cell.learning_rate, execution={"loop": "scan", "seed_batching": "vmap"})
    adapter = {"adapter_batch_size": cell.adapter_batch_size, "adapter_learning_rate": cell.adapter_learning_rate}
    out: dict[str, Any] = {"steps": [], "validation": {"acf": [], "nms_acf": []}, "final_loss": [], "train_s": []}
    train_s = 0.0
    for step in cell.checkpoints:
        start = time.perf_counter()
        if not trainer.advance(step, chunk=min(cell.checkpoints[0], 250)):
            out["diverged_before"] = trainer.done
            break
        train_s += time.perf_counter() - start
        acf_row, nms_row = score_cube_seed(problem, trainer.params(), seed=cell.seed,
                                           adapter_steps=cell.adapter_steps, **adapter)
        out["steps"].append(step)
        out["validation"]["acf"].append(_scores(acf_row))
        out["validation"]["nms_acf"].append(_scores(nms_row))
        out["final_loss"].append(trainer.final_loss()[0])
        out["train_s"].append(train_s)
        if progress:
            print(f"{cell.name}: step {step}: ACF d̄ {out['validation']['acf'][-1]['diag']:.3f} o_max "
                  f"{out['validation']['acf'][-1]['off_max']:.3f}; NMS-ACF d̄ {out['validation']['nms_acf'][-1]['diag']:.3f}"
                  f" o_max {out['validation']['nms_acf'][-1]['off_max']:.3f}", flush=True)
    out["r2_last"] = {"acf": acf_row["r2"], "nms_acf": nms_row["r2"]}
    out["adapter_steps"], out["adapter_validation"] = [], []
    z, _, signals = encoder_signals(problem, trainer.params(), seed=cell.seed)  # the same for every budget
    for steps in cell.adapter_checkpoints:
        row = adapter_scores(problem, z, signals, seed=cell.seed, adapter_steps=steps, **adapter)
        out["adapter_steps"].append(steps)
        out["adapter_validation"].append(_scores(row))
    out["plateau"] = {"energy_steps": plateau(out["steps"], [r["diag"] for r in out["validation"]["nms_acf"]]),
                      "adapter_steps": plateau(out["adapter_steps"], [r["diag"] for r in out["adapter_validation"]])}
    out["factor_blocks"] = list(problem.factor_blocks)
    out["timing_s"] = {"collect": collect_s, "train": train_s, "total": time.perf_counter() - began}
    return out


def curve_cells(domains: Sequence[str]) -> list[CubeCurveCell]:
    """The curve of every κ set of :data:`KAPPA_SETS` on each cube domain of ``domains``."""
    return [CubeCurveCell(env_name=domain, kappas=kappas) for domain in domains
            if domain in ("cube-double", "cube-triple") for kappas in KAPPA_SETS]


def stored_curves(domain: str) -> dict[tuple[int, ...], dict[str, Any]]:
    """``{κ set: values}`` of ``domain``'s curves stored from the current configuration."""
    from actlib.results import lookup

    found = {cell.kappas: lookup(cell, "full") for cell in curve_cells([domain])}
    return {k: f.record["values"] for k, f in found.items() if f.status == "stored"}

