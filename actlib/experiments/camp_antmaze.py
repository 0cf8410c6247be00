"""Planning on Antmaze (thesis Fig. 5.3b): Algorithm 3 with the eight TD3 options against Double DQN
in the ground option MDP, 9 goals.

One :class:`AntmazePlanningCell` is one seed (about half an hour on one core), so the five seeds
of the figure are five stored results that a sitting can finish one at a time
(``ch5_antmaze_planning_seed{0..4}``). :func:`run_planning`

1. takes the option dataset of the representation cell (:class:`actlib.experiments.camp.AntmazeCell`:
   the same 3,000 probed executions, cached) and trains CAMP on the 29-d state with rewards scaled
   by ``reward_scale`` (:func:`actlib.experiments.camp.train_camp`);
2. for each goal (a disk at the centre of one of the maze's free cells, :func:`maze_goals`) runs
   Algorithm 3 (:func:`actlib.experiments.camp.camp_agent_curve`) and the ground DDQN baseline
   (:func:`actlib.experiments.camp.ground_ddqn_curve`) with the same evaluation episodes.

The ground side (:class:`actlib.envs.antmaze.AntmazeOptionBatch`) allows every option at every
decision: the true initiation sets cost 8 probe runs per decision. CAMP's agent masks its options
with its own initiation model (:class:`actlib.experiments.camp.ModelMaskedBatch`), as it does in
imagination; the ground DDQN learns which options fail from their cost. The DDQN observes the
state standardised by the dataset's mean and spread (the raw positions reach 26). The pretraining
offset counts the steps of the executed options; the probe runs that labelled the initiation sets
cost about 8 times as many and are not counted (the thesis states neither).
DreamerV2/V3 are not run (the chapter says why).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import jax
import numpy as np

from actlib.experiments.camp import (
    AntmazeCell,
    GroundTask,
    camp_agent_curve,
    ground_ddqn_curve,
    train_camp,
    transition_error,
)
from actlib.experiments.protocol import Run

__all__ = ["AntmazePlanningCell", "THESIS_FIG_5_3B", "antmaze_task", "make_planning_cells", "run_planning"]

#: Thesis Fig. 5.3b (Antmaze, 9 goals x 5 seeds), read off the published plot, qualitatively only.
THESIS_FIG_5_3B = {"goals": 9, "seeds": 5,
                   "claim": "the abstract model's agent learns faster in imagination than the baselines in ground steps"}


@dataclasses.dataclass(frozen=True)
class AntmazePlanningCell(Run):
    """One seed of Fig. 5.3b.

    Attributes:
        seed: CAMP's and both agents' seed.
        n_data, data_seed: the option dataset (that of :class:`AntmazeCell`, all of it for training).
        camp_steps, batch_size, learning_rate, latent_dim, noise_std, encoder: CAMP as in
            :class:`AntmazeCell` (``d_z = 16``, the MLP encoder on the state).
        n_goals, goal_radius, goal_seed: the goals (:func:`actlib.envs.antmaze.maze_goals`).
        rounds, imagination_decisions, rollout_decisions, ddqn_decisions, n_envs, n_eval,
            max_options: the planning budget, with the meaning of
            :class:`actlib.experiments.camp.CAMPCell`'s fields.
        reward_scale, goal_reward: ground rewards are ``reward_scale · (r^γ + γ^i goal_reward)``; the
            scaled goal reward is 1, the one the imagined task MDP pays.
    """

    seed: int = 0
    n_data: int = AntmazeCell.n_data
    data_seed: int = AntmazeCell.data_seed
    camp_steps: int = AntmazeCell.camp_steps
    batch_size: int = AntmazeCell.batch_size
    learning_rate: float = AntmazeCell.learning_rate
    latent_dim: int = AntmazeCell.latent_dim
    noise_std: float = AntmazeCell.noise_std
    encoder: str = "mlp"
    n_goals: int = 9
    goal_radius: float = 1.0
    goal_seed: int = 123
    rounds: int = 4
    imagination_decisions: int = 4_096
    rollout_decisions: int = 64
    ddqn_decisions: int = 1_024
    n_envs: int = 16
    n_eval: int = 8
    max_options: int = 60
    reward_scale: float = 1e-3
    goal_reward: float = 1_000.0

    def __post_init__(self):
        for name in ("n_data", "camp_steps", "batch_size", "n_goals", "rounds", "imagination_decisions",
                     "rollout_decisions", "ddqn_decisions", "n_envs", "n_eval", "max_options"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1; got {getattr(self, name)}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0; got {self.seed}")
        if not math.isclose(self.reward_scale * self.goal_reward, 1.0):
            raise ValueError(f"reward_scale * goal_reward must be 1 (the imagined goal reward); "
                             f"got {self.reward_scale} * {self.goal_reward}")

    @property
    def seeds(self) -> tuple[int, ...]:
        return (self.seed,)

    @property
    def steps(self) -> int:
        return self.camp_steps

    @property
    def name(self) -> str:
        return f"ch5_antmaze_planning_seed{self.seed}"

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """:func:`run_planning` (not resumable: ``resume`` is ignored)."""
        return run_planning(self, progress=progress)


def make_planning_cells(seeds=(0, 1, 2, 3, 4), **overrides) -> list[AntmazePlanningCell]:
    """Fig. 5.3b's cells, one per seed (the thesis's 5 seeds by default)."""
    return [AntmazePlanningCell(seed=int(s), **overrides) for s in seeds]


def antmaze_task(cell: AntmazePlanningCell, ant) -> GroundTask:
    """Antmaze's :class:`GroundTask` on the simulator ``ant``: CAMP reads the state itself, and its
    agent masks options with its initiation model."""
    from actlib.envs.antmaze import AntmazeOptionBatch, in_goal

    def batch(goal, **kwargs):
        return AntmazeOptionBatch(goal, max_options=cell.max_options, reward_scale=cell.reward_scale,
                                  goal_reward=cell.goal_reward, ant=ant, **kwargs)

    def goal_state(goal):
        return ant.reset(np.random.default_rng(0), xy=np.asarray(goal[:2]))[None].astype(np.float32)

    return GroundTask(batch=batch, view=lambda states, _rng: np.asarray(states, np.float32), in_goal=in_goal,
                      goal_state=goal_state, model_mask=True)


def run_planning(cell: AntmazePlanningCell, progress: bool = True) -> dict[str, Any]:
    """Train CAMP for ``cell.seed`` and run both agents on every goal. Returns a JSON-able dict with
    ``goals``, ``curves`` (per goal: ``camp`` and ``ddqn`` as ``(ground steps, success)`` per round,
    ``camp_rounds`` diagnostics, ``goal_labels_in_data``), ``pretrain_steps``, ``transition_error``,
    ``summary`` (final success rates over the goals) and ``timing_s``."""
    from actlib.envs.antmaze import Antmaze, collect_antmaze_options, maze_goals

    timing: dict[str, float] = {}
    start = time.perf_counter()
    data = collect_antmaze_options(cell.n_data, seed=cell.data_seed, cache=True, progress=progress)
    timing["collect"] = time.perf_counter() - start
    t = time.perf_counter()
    model, fitted = train_camp(cell, data, progress=progress)
    params = jax.tree_util.tree_map(lambda x: x[0], fitted.params)
    timing["camp"] = time.perf_counter() - t

    ant = Antmaze()
    task = antmaze_task(cell, ant)
    goals = maze_goals(cell.n_goals, cell.goal_radius, seed=cell.goal_seed, ant=ant)
    mean, spread = data.state.mean(0), data.state.std(0) + 1e-6
    standardise = lambda states, _rng: ((states - mean) / spread).astype(np.float32)  # noqa: E731
    gamma = float(data.gamma)
    t = time.perf_counter()
    curves = []
    for g, goal in enumerate(goals):
        tg = time.perf_counter()
        camp_curve, rounds = camp_agent_curve(cell, model, params, data, goal, cell.seed, task=task)
        ddqn_curve = ground_ddqn_curve(cell, goal, cell.seed, gamma=gamma, observe=standardise, obs_dim=29, task=task)
        curves.append({"camp": camp_curve, "ddqn": ddqn_curve, "camp_rounds": rounds,
                       "goal_labels_in_data": int(task.in_goal(data.next_state, goal).sum())})
        if progress:
            print(f"antmaze planning seed {cell.seed} goal {g + 1}/{len(goals)}: CAMP {camp_curve[-1][1]:.2f}, "
                  f"DDQN {ddqn_curve[-1][1]:.2f}, {time.perf_counter() - tg:.0f} s", flush=True)
    timing["planning"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - start
    final = {m: np.array([c[m][-1][1] for c in curves]) for m in ("camp", "ddqn")}
    summary = {f"{m}_success": [float(v.mean()), float(v.std())] for m, v in final.items()}
    summary.update(camp_ground_steps=float(np.mean([c["camp"][-1][0] for c in curves])),
                   ddqn_ground_steps=float(np.mean([c["ddqn"][-1][0] for c in curves])),
                   pretrain_steps=float(data.duration.sum()))
    return {"goals": goals.tolist(), "curves": curves, "pretrain_steps": float(data.duration.sum()),
            "transition_error": transition_error(model, params, data), "summary": summary, "timing_s": timing}
