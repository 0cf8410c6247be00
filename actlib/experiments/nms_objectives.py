"""Chapter 6's controlled run on the cube domains (issue 20): is it the phases that raise leakage?

In Table 6.2's cells (:class:`actlib.experiments.nms.CubeCell`) the phase-conditioned Nash adapter
(Eq. 6.12) does not lower the worst off-diagonal block R² ``o_max`` of the energy model's encoder as
the thesis reports. A :class:`CubeObjectivesCell` trains the same energy models (same data, seeds
and budgets as the table's cell) and fits, on the same signals of every seed's encoder, one adapter
per way of combining the phases' players (:data:`actlib.methods.phase_nash.PHASE_OBJECTIVES`):

* ``phase_nash``: Eq. 6.12, every phase's players in the product (NMS-ACF, the table's column);
* ``union_nash``: Nash-ACF on the pooled data, phases ignored (Eq. 4.31);
* ``weighted_sum``: the frequency-weighted sum of the players' utilities.

If the pooled objectives move ``o_max`` as the phase product does, what moves it is the adapter
game itself, not the phase conditioning. Scores: the table's corrected block R² (§6.7.2).
:func:`leakage_by_factor` reads, from any such stored result, which factor block's column the
adapter changes and where the corrected scores' mass and worst entry sit.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from actlib.experiments.factorization import summarise
from actlib.experiments.nms import (
    CubeCell,
    adapter_scores,
    encoder_signals,
    make_cube_cell,
    train_cube,
)
from actlib.experiments.protocol import Run
from actlib.methods.phase_nash import PHASE_OBJECTIVES

__all__ = ["CubeObjectivesCell", "make_objectives_cell", "run_objectives", "lowers_off_max", "leakage_by_factor",
           "SCORES"]

#: The corrected block scores summarised per objective.
SCORES: tuple[str, ...] = ("diag", "off_mean", "off_max", "object_contamination")


@dataclasses.dataclass(frozen=True)
class CubeObjectivesCell(Run):
    """Table 6.2's cell ``cube`` with one adapter per objective on every seed's encoder.

    Attributes:
        cube: the :class:`~actlib.experiments.nms.CubeCell` whose data, energy training, signals and
            adapter budget every objective shares.
        objectives: any of :data:`actlib.methods.phase_nash.PHASE_OBJECTIVES`.
    """

    cube: CubeCell
    objectives: tuple[str, ...] = PHASE_OBJECTIVES

    def __post_init__(self):
        if not isinstance(self.cube, CubeCell):
            raise TypeError(f"cube must be a CubeCell; got {type(self.cube).__name__}")
        unknown = [o for o in self.objectives if o not in PHASE_OBJECTIVES]
        if unknown or not self.objectives or len(set(self.objectives)) != len(self.objectives):
            raise ValueError(f"objectives must be distinct names from {PHASE_OBJECTIVES}; got {self.objectives!r}")

    @property
    def name(self) -> str:
        return f"{self.cube.name}_objectives"

    @property
    def seeds(self) -> tuple[int, ...]:
        return self.cube.seeds

    @property
    def steps(self) -> int:
        return self.cube.steps

    def as_config(self) -> dict[str, Any]:
        return {"cube": self.cube.as_config(), "objectives": list(self.objectives)}

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """:func:`run_objectives` (not resumable: ``resume`` is ignored)."""
        return run_objectives(self, progress=progress)


def make_objectives_cell(env_name: str) -> CubeObjectivesCell:
    """The objectives on Table 6.2's full-mode cell of ``env_name`` (about ten minutes on one core)."""
    return CubeObjectivesCell(cube=make_cube_cell(env_name, "full"))


def run_objectives(cell: CubeObjectivesCell, progress: bool = True) -> dict[str, Any]:
    """Train ``cell.cube``'s energy models, then per seed score the encoder (``"acf"``) and one
    adapter per objective fitted on its signals.

    Returns:
        JSON-able ``{"methods": {"acf" | objective: {"per_seed": [block scores], "summary": {score:
        [mean, std]}}}, "summary": {"<method>_<score>": [mean, std]}, "timing_s"}``.
    """
    import jax

    cube = cell.cube
    problem, fitted, timing = train_cube(cube, progress)
    timing.update(signals=0.0, adapter=0.0, score=0.0)
    rows: dict[str, list[dict[str, Any]]] = {"acf": [], **{o: [] for o in cell.objectives}}
    for index, seed in enumerate(cube.seeds):
        params = jax.tree_util.tree_map(lambda x, i=index: x[i], fitted.params)
        z, acf_row, signals = encoder_signals(problem, params, seed=seed, timing=timing)
        rows["acf"].append({"seed": int(seed), **acf_row})
        for objective in cell.objectives:
            row = adapter_scores(problem, z, signals, seed=seed, adapter_steps=cube.adapter_steps,
                                 adapter_batch_size=cube.adapter_batch_size,
                                 adapter_learning_rate=cube.adapter_learning_rate, objective=objective,
                                 timing=timing)
            rows[objective].append({"seed": int(seed), **row})
    timing["total"] = sum(timing.values())
    methods = {k: {"per_seed": v, "summary": summarise([r["corrected"] for r in v], keys=SCORES)} for k, v in rows.items()}
    return {"domain": cube.env_name, "methods": methods,
            "summary": {f"{k}_{m}": methods[k]["summary"][m] for k in methods for m in SCORES},
            "timing_s": timing}


def lowers_off_max(values: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per objective of a stored :func:`run_objectives` result: mean ``o_max`` of the encoder and
    of the adapter, the relative change, and on how many seeds the adapter lowered it."""
    off_max = {name: np.array([r["corrected"]["off_max"] for r in method["per_seed"]])
               for name, method in values["methods"].items()}
    acf = off_max.pop("acf")
    return {name: {"acf": float(acf.mean()), "adapted": float(adapted.mean()),
                   "change": float(adapted.mean() / acf.mean() - 1.0), "lowered_on": int((adapted < acf).sum()),
                   "seeds": len(acf)}
            for name, adapted in off_max.items()}


def leakage_by_factor(values: dict[str, Any], *, before: str = "acf", after: str = "nms_acf") -> dict[str, Any]:
    """Which factor block's column of the block R² matrix an adapter moves, in a stored Table 6.2 cell
    (:class:`actlib.experiments.nms.CubeCell`).

    Rows of every matrix are latent blocks and columns factor blocks (``values["factor_blocks"]``);
    ``o_max`` is the largest off-diagonal entry of the corrected matrix aligned by the Hungarian match.

    Returns:
        ``factors``: the factor block names; ``raw_change``: per factor, the mean over seeds and
        latent blocks of ``R²_after − R²_before`` (raw block R²); ``corrected_share``: per method, per
        factor, the mean over seeds of that column's share of the corrected matrix's total (0 where
        the whole matrix is 0); ``o_max_column``: per method, per factor, on how many seeds the
        ``o_max`` entry lies in that column, and under ``None`` the seeds whose ``o_max`` is 0 (no
        entry is worst); ``seeds``.
    """
    methods = values["methods"]
    factors = list(values["factor_blocks"])
    rows = {m: methods[m]["per_seed"] for m in (before, after)}
    if len(rows[before]) != len(rows[after]) or not rows[before]:
        raise ValueError(f"{before!r} and {after!r} must hold the same, non-empty list of seeds")
    change = np.mean([np.asarray(b["r2"]) - np.asarray(a["r2"]) for a, b in zip(rows[before], rows[after], strict=True)],
                     axis=0).mean(0)
    share, o_max_column = {}, {}
    for m, per_seed in rows.items():
        corrected = [np.asarray(r["corrected"]["r2"]) for r in per_seed]
        share[m] = np.mean([c.sum(0) / c.sum() if c.sum() > 0 else np.zeros(len(factors)) for c in corrected], axis=0)
        counts: dict[str | None, int] = {**dict.fromkeys(factors, 0), None: 0}
        for r in per_seed:
            aligned = np.asarray(r["corrected"]["r2_aligned"])
            off = np.where(np.eye(*aligned.shape, dtype=bool), -np.inf, aligned)
            worst = np.unravel_index(np.argmax(off), off.shape)
            counts[factors[worst[1]] if off[worst] > 0 else None] += 1
        o_max_column[m] = counts
    return {"factors": factors, "raw_change": dict(zip(factors, change.tolist(), strict=True)),
            "corrected_share": {m: dict(zip(factors, v.tolist(), strict=True)) for m, v in share.items()},
            "o_max_column": o_max_column, "seeds": len(rows[before])}
