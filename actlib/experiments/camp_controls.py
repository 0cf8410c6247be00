"""Chapter 5's controlled runs (issue 20): where CAMP's plan is lost between imagination and the ground.

In the main cell (:class:`actlib.experiments.camp.CAMPCell`) CAMP's agent succeeds far more often in
its abstract MDP than on the ground. A :class:`CAMPControlsCell` reruns the main cell's budget on a
subset of its seeds and goals (the same data, the same CAMP training, the same goals, so every
(seed, goal) pairs with the main cell's) and changes one thing per *control*:

* ``camp``: Algorithm 3 exactly as the main cell runs it (a replication);
* ``camp_mean``: imagined next latents take the mean of ``T̂(· | z, o)`` instead of a sample: does
  the agent win in imagination by riding the model's noise?
* ``camp_short``: imagined episodes end after ``short_options`` options (the ground's stay at
  ``max_options``): does the agent win by compounding the model's error over long plans?
* ``ddqn_state``: the main cell's baseline, Double DQN over the same options in the ground MDP,
  seeing the true state ``(x, y, ẋ, ẏ)``;
* ``ddqn_latent``: the same DDQN on the ground, seeing CAMP's abstract states ``(ẑ, ô, z)`` from the
  frozen encoder, as CAMP's own agent does: is the representation enough for the task?
* ``ddqn_pixels``: the same DDQN on the flattened noisy 32×32 frames that CAMP's encoder reads
  (the thesis's baseline reads pixels on Pinball; the main cell's reads the state).

Every DDQN control runs the main baseline's schedule (``ddqn_decisions`` ground options per round);
every CAMP control the main cell's imagination budget. :func:`paired_gap` compares two methods
over the same (seed, goal) pairs.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import jax
import numpy as np

from actlib.experiments.camp import (
    CAMPCell,
    _CAMPRun,
    _encoder,
    _frames,
    camp_agent_curve,
    collect_options,
    ground_ddqn_curve,
    pinball_goals,
    train_camp,
)

__all__ = ["CONTROLS", "VALIDATION_SEEDS", "CAMPControlsCell", "make_controls_cell", "make_validation_cell", "run_controls", "final_success", "paired_gap"]

#: The controls a :class:`CAMPControlsCell` can run (module docstring).
CONTROLS: tuple[str, ...] = ("camp", "camp_mean", "camp_short", "ddqn_state", "ddqn_latent", "ddqn_pixels")


@dataclasses.dataclass(frozen=True)
class CAMPControlsCell(_CAMPRun):
    """The main cell's budget on ``base.seeds`` x the first ``base.n_goals`` goals, once per control.

    Attributes:
        base: the :class:`~actlib.experiments.camp.CAMPCell` whose data, CAMP training, goals and
            planning budget every control shares (its seeds and goal count select the pairs).
        controls: any of :data:`CONTROLS`, each run on every (seed, goal).
        short_options: imagined options per episode of ``camp_short``.
        split: ``""`` for the controls read beside the reported cell, or a name (e.g.
            ``"validation"``: seeds the reported cell never uses) that becomes the result name's suffix.
    """

    base: CAMPCell = dataclasses.field(default_factory=CAMPCell)
    controls: tuple[str, ...] = CONTROLS
    short_options: int = 10
    split: str = ""

    def __post_init__(self):
        if not isinstance(self.base, CAMPCell):
            raise TypeError(f"base must be a CAMPCell; got {type(self.base).__name__}")
        unknown = [c for c in self.controls if c not in CONTROLS]
        if unknown or not self.controls or len(set(self.controls)) != len(self.controls):
            raise ValueError(f"controls must be distinct names from {CONTROLS}; got {self.controls!r}")
        if self.split and not self.split.isidentifier():
            raise ValueError(f"split must be empty or a name of letters, digits and _; got {self.split!r}")
        if not 1 <= self.short_options <= self.base.max_options:
            raise ValueError(f"short_options must lie in [1, base.max_options = {self.base.max_options}]; "
                             f"got {self.short_options}")

    @property
    def seeds(self) -> tuple[int, ...]:
        return self.base.seeds

    @property
    def camp_steps(self) -> int:
        return self.base.camp_steps

    @property
    def name(self) -> str:
        return f"ch5_{self.base.domain}_camp_controls" + (f"_{self.split}" if self.split else "")

    def as_config(self) -> dict[str, Any]:
        config = {"base": self.base.as_config(), "controls": list(self.controls), "short_options": self.short_options}
        return {**config, "split": self.split} if self.split else config

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """:func:`run_controls` (not resumable: ``resume`` is ignored)."""
        return run_controls(self, progress=progress)


#: Seeds of the validation controls: none of them is among the reported cell's seeds (0-4).
VALIDATION_SEEDS: tuple[int, ...] = (5, 6, 7)


def make_controls_cell(seeds=(0, 1, 2), n_goals: int = 4, **overrides) -> CAMPControlsCell:
    """The controls at the main cell's full-mode budget on ``seeds`` x its first ``n_goals`` goals
    (:func:`actlib.experiments.camp.pinball_goals` places goals one after another, so the first
    ``n_goals`` are the main cell's). About 40 minutes on one core at the defaults."""
    from actlib.experiments.camp import make_cell

    return CAMPControlsCell(base=make_cell("pinball", mode="full", seeds=seeds, n_goals=n_goals), **overrides)


def make_validation_cell() -> CAMPControlsCell:
    """Algorithm 3 against its best-looking change (``camp_mean``) on :data:`VALIDATION_SEEDS`: a
    change is adopted for the reported cell only if it also wins on seeds that cell never uses.
    About 20 minutes on one core."""
    return make_controls_cell(seeds=VALIDATION_SEEDS, controls=("camp", "camp_mean"), split="validation")


def _pixels(cell: CAMPCell):
    """``observe(states, rng)``: the flattened noisy frames CAMP's encoder reads (``float32 [B, 1024]``)."""
    frames = _frames(cell)
    return lambda states, rng: frames(states, rng).reshape(len(states), -1)


def _one_control(control: str, cell: CAMPControlsCell, model, params, data, goal, seed: int) -> dict[str, Any]:
    base, gamma = cell.base, float(data.gamma)
    if control.startswith("camp"):
        options = {"camp_short": cell.short_options}.get(control)
        curve, rounds = camp_agent_curve(base, model, params, data, goal, seed, sample=control != "camp_mean",
                                         imagined_max_options=options)
        return {"curve": curve, "rounds": rounds}
    if control == "ddqn_state":
        return {"curve": ground_ddqn_curve(base, goal, seed, gamma=gamma)}
    if control == "ddqn_latent":
        return {"curve": ground_ddqn_curve(base, goal, seed, gamma=gamma, observe=_encoder(model, params, _frames(base)),
                                           obs_dim=base.latent_dim, latent_dim=base.latent_dim)}
    return {"curve": ground_ddqn_curve(base, goal, seed, gamma=gamma, observe=_pixels(base), obs_dim=32 * 32)}


def run_controls(cell: CAMPControlsCell, progress: bool = True) -> dict[str, Any]:
    """Run every control of ``cell`` on every (seed, goal).

    Returns:
        JSON-able ``{"controls": {name: [[{"curve": [(steps, success)] per round, "rounds":
        diagnostics (CAMP controls)}] per goal] per seed}, "summary": {name: final success
        [mean, std] and steps}, "goals", "pretrain_steps", "timing_s", "config_hash"}``.
    """
    base = cell.base
    timing: dict[str, float] = {}
    start = time.perf_counter()
    data = collect_options(base, base.n_data, base.data_seed)
    model, fitted = train_camp(base, data, progress=progress)
    timing["camp"] = time.perf_counter() - start
    per_seed = [jax.tree_util.tree_map(lambda x, i=i: x[i], fitted.params) for i in range(len(base.seeds))]
    goals = pinball_goals(base.layout, base.n_goals, base.goal_radius)
    out: dict[str, list] = {}
    for control in cell.controls:
        t = time.perf_counter()
        out[control] = [[_one_control(control, cell, model, params, data, goal, seed) for goal in goals]
                        for seed, params in zip(base.seeds, per_seed, strict=True)]
        timing[control] = time.perf_counter() - t
        if progress:
            print(f"{control}: final success {final_success(out[control]).mean():.3f} ({timing[control]:.0f} s)", flush=True)
    timing["total"] = time.perf_counter() - start
    finals = {name: final_success(rows) for name, rows in out.items()}
    summary = {name: {"success": [float(finals[name].mean()), float(finals[name].std())],
                      "ground_steps": float(np.mean([[g["curve"][-1][0] for g in row] for row in rows]))}
               for name, rows in out.items()}
    return {"controls": out, "summary": summary, "goals": goals.tolist(), "pretrain_steps": float(data.duration.sum()),
            "timing_s": timing, "config_hash": cell.config_hash}


def final_success(rows) -> np.ndarray:
    """``float [seeds, goals]``: the last round's ground success of every (seed, goal).

    Args:
        rows: per seed, per goal, a dict with ``"curve"`` (a control of :func:`run_controls`) or a
            ``[(steps, success)]`` curve (a method of the main cell's ``curves``).
    """
    return np.array([[(g["curve"] if isinstance(g, dict) else g)[-1][1] for g in row] for row in rows], np.float64)


def paired_gap(a, b, *, n_boot: int = 10_000, seed: int = 0) -> dict[str, float]:
    """``a − b`` over the same (seed, goal) pairs: the mean difference of final success, its 95%
    bootstrap interval (pairs resampled), and the pairs where ``a`` is above, level, below.

    Args:
        a, b: ``float [seeds, goals]`` final successes (:func:`final_success`) of one shape.
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape or a.ndim != 2 or a.size == 0:
        raise ValueError(f"a and b must be final successes [seeds, goals] of one shape; got {a.shape}, {b.shape}")
    diff = (a - b).ravel()
    rng = np.random.default_rng(seed)
    boot = diff[rng.integers(len(diff), size=(n_boot, len(diff)))].mean(1)
    low, high = np.quantile(boot, [0.025, 0.975])
    return {"mean": float(diff.mean()), "low": float(low), "high": float(high), "pairs": len(diff),
            "above": int((diff > 0).sum()), "level": int((diff == 0).sum()), "below": int((diff < 0).sum())}
