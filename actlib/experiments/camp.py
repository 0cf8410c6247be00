"""Chapter 5's experiments (§5.4): CAMP on Pinball, the MI matrix (Fig. 5.2) and planning in
imagination vs Double DQN in the ground option MDP (Fig. 5.3).

One :class:`CAMPCell` is one domain at one budget. :func:`run_cell`

1. collects the option dataset with a random executable option at each decision
   (:func:`actlib.envs.pinball.collect_pinball_options`, 32×32 noisy pixels, cached);
2. trains CAMP on it for every seed at once (:func:`actlib.train.fit`, vmap over seeds);
3. estimates the MI matrix between the ground features ``(x, y, ẋ, ẏ)`` and the latents on held-out
   executions (:func:`actlib.metrics.mi_matrix`, k-NN estimator, Fig. 5.2);
4. for every seed and goal, runs Algorithm 3: DDQN trains in the abstract task MDP
   (:class:`actlib.abstract_mdp.LatentBatchEnv`), then its greedy policy acts in the ground
   environment for a few options; those ground executions label latents as goal / not goal and
   refine ``G^φ_task`` (the only part of the model updated after pretraining, as §5.4.2 does);
5. runs the same DDQN directly in the ground option MDP (the baseline of §5.4.2);
6. after every round, evaluates both greedy policies on fresh ground episodes: success rate vs
   ground environment steps (Σ κ, primitive steps). CAMP's curve starts at the dataset's steps
   (the pretraining offset, the grey area of Fig. 5.3);
7. diagnoses where CAMP's plan can go wrong (issue 20): per round, the same greedy policy's success
   in imagination next to its ground success, and the goal model's recall and false-positive rate
   on the round's fresh ground labels (:func:`goal_accuracy`); per seed, the abstract transition
   model's one-option error on held-out executions (:func:`transition_error`).

What differs from the thesis, on purpose and said in the chapter: the ground DDQN baseline
observes the true state ``(x, y, ẋ, ẏ)`` instead of pixels (a *stronger* baseline;
:mod:`actlib.experiments.camp_controls` also runs it on pixels and on CAMP's latents); budgets are
far smaller (this runs on a 2-core CPU); DreamerV2/V3 are not run. On Antmaze, in full mode,
:class:`AntmazeCell` studies the representation (MI matrix, Fig. 5.2b, and the MDS projection,
Fig. 5.1) and :mod:`actlib.experiments.camp_antmaze` plans (Fig. 5.3b), one cell per seed.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from actlib.abstract_mdp import LatentBatchEnv, LatentGoal, abstract_state, initiation_mask
from actlib.config import Mode, by_mode, check_mode
from actlib.ddqn import BatchStep, DDQNConfig, ddqn, evaluate, train_ddqn
from actlib.experiments.protocol import ChapterPlan, Run
from actlib.methods.camp import CAMPConfig, camp, camp_batches
from actlib.metrics import mi_matrix
from actlib.train import fit

__all__ = ["AntmazeCell", "run_antmaze_cell", "CAMPCell", "DOMAINS", "METHODS", "THESIS_FIG_5_3", "THESIS_FIG_5_2", "PinballOptionBatch", "curve_arrays",
           "TupleBatch", "ModelMaskedBatch", "GroundTask", "pinball_task", "camp_agent_curve", "ground_ddqn_curve", "train_camp", "goal_accuracy", "transition_error", "runs", "PLAN", "make_cell", "run_cell", "collect_options", "pinball_goals"]

DOMAINS = ("pinball",)
METHODS = ("camp", "controls", "planning")

#: Thesis Fig. 5.3a (Pinball, 8 goals x 5 seeds): read off the published plot, qualitatively only:
#: planning in the abstract model reaches "similar performance" to DDQN in the ground MDP while
#: using far fewer ground steps after the pretraining offset. The thesis gives no table of numbers.
THESIS_FIG_5_3 = {"pinball": {"goals": 8, "seeds": 5,
                              "claim": "abstract-model planning matches ground DDQN's success with fewer ground steps"}}
#: Thesis Fig. 5.2a / §5.4.1: on Pinball only the latent dimensions aligned with the ball's
#: position (x, y) carry high MI; velocities carry little. No numbers are printed in the thesis.
THESIS_FIG_5_2 = {"pinball": "only the position rows (x, y) have high MI"}


class _CAMPRun(Run):
    """A Chapter 5 run: its size is CAMP's training steps."""

    @property
    def steps(self) -> int:
        return self.camp_steps


@dataclasses.dataclass(frozen=True)
class CAMPCell(_CAMPRun):
    """One Chapter 5 experiment: dataset, CAMP training, MI matrix and planning curves.

    Attributes:
        domain: ``"pinball"``.
        layout: Pinball layout asset.
        seeds: CAMP / agent seeds.
        n_data: option executions in the pretraining dataset.
        n_heldout: extra executions for the MI matrix.
        camp_steps, batch_size, learning_rate: CAMP training budget (AdamW).
        latent_dim, encoder, noise_std: CAMP settings (:class:`CAMPConfig`). The encoder is the
            MLP on the flattened (centred) pixels, not the thesis's CNN, whose steps are far
            slower on a CPU and would leave no budget for planning.
        n_goals, goal_radius: goals (disks in free space, :func:`pinball_goals`).
        rounds: outer iterations of Algorithm 3 (one evaluation point each).
        imagination_decisions: imagined options DDQN executes per round.
        rollout_decisions: ground options CAMP's agent executes per round (to label goals).
        ddqn_decisions: ground options the baseline executes per round.
        n_envs: parallel episodes (imagined or ground) during training.
        n_eval: ground evaluation episodes per point.
        max_options: options per episode before truncation.
        reward_scale: rewards are multiplied by this (goal reward 10 000 -> 1).
        data_seed: seed of the dataset collection.
    """

    domain: str = "pinball"
    layout: str = "pinball_simple_single"
    seeds: tuple[int, ...] = (0,)
    n_data: int = 4_000
    n_heldout: int = 1_000
    camp_steps: int = 2_000
    batch_size: int = 128
    learning_rate: float = 1e-3
    latent_dim: int = 4
    encoder: str = "mlp"
    noise_std: float = 0.1
    n_goals: int = 2
    goal_radius: float = 0.05
    rounds: int = 4
    imagination_decisions: int = 2_048
    rollout_decisions: int = 64
    ddqn_decisions: int = 256
    n_envs: int = 16
    n_eval: int = 16
    max_options: int = 40
    reward_scale: float = 1e-4
    data_seed: int = 1_000

    def __post_init__(self):
        if self.domain not in DOMAINS:
            raise KeyError(f"unknown domain {self.domain!r}; Chapter 5 cells: {DOMAINS}")
        if not self.seeds:
            raise ValueError("seeds must not be empty")
        for name in ("n_data", "n_heldout", "camp_steps", "batch_size", "n_goals", "rounds",
                     "imagination_decisions", "rollout_decisions", "ddqn_decisions", "n_envs", "n_eval",
                     "max_options"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1; got {getattr(self, name)}")

    @property
    def name(self) -> str:
        return f"ch5_{self.domain}_camp"

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """:func:`run_cell` (not resumable: ``resume`` is ignored)."""
        return run_cell(self, progress=progress)


def make_cell(domain: str = "pinball", *, mode: Mode | None = None, seeds: Sequence[int] | None = None,
              **overrides) -> CAMPCell:
    """The cell of ``domain`` at the budget of ``mode``.

    Quick: 1 seed, 2 goals, 2 rounds. Full: the thesis's 5 seeds x 8 goals (Fig. 5.3a), 5 rounds,
    4k CAMP steps (the thesis states no budgets), about an hour on one core.
    """
    current = check_mode(mode) if mode is not None else None
    budget = dict(
        seeds=tuple(seeds) if seeds is not None else _seeds(current),
        n_data=by_mode(2_000, 8_000, current=current),
        n_heldout=by_mode(600, 2_000, current=current),
        camp_steps=by_mode(1_000, 4_000, current=current),
        n_goals=by_mode(2, 8, current=current),
        rounds=by_mode(2, 5, current=current),
        imagination_decisions=by_mode(1_024, 2_048, current=current),
        ddqn_decisions=by_mode(192, 384, current=current),
        max_options=by_mode(30, 40, current=current),
    )
    budget.update(overrides)
    return CAMPCell(domain=domain, **budget)


def runs(mode: str, domains: Sequence[str] | None = None, methods: Sequence[str] | None = None) -> list[_CAMPRun]:
    """Chapter 5's runs (``python -m actlib.reproduce ch5``): per domain the main cell (method
    ``camp``); in full mode also Antmaze (its representation cell, method ``camp``, and the five
    seeds of its planning curves, method ``planning``, :mod:`actlib.experiments.camp_antmaze`) and,
    on Pinball, the controlled runs (method ``controls``, :mod:`actlib.experiments.camp_controls`),
    unless ``domains`` / ``methods`` choose."""
    from actlib.experiments.camp_antmaze import make_planning_cells
    from actlib.experiments.camp_controls import make_controls_cell, make_validation_cell

    unknown = [m for m in (methods or ()) if m not in METHODS]
    if unknown:
        raise KeyError(f"unknown Chapter 5 methods {unknown}; known: {METHODS}")
    full = check_mode(mode) == "full"
    chosen = domains or (DOMAINS + (("antmaze",) if full else ()))
    unknown = [d for d in chosen if d not in DOMAINS + ("antmaze",)]
    if unknown:
        raise KeyError(f"unknown Chapter 5 domains {unknown}; known: {DOMAINS + ('antmaze',)}")
    wanted = methods or (METHODS if full else ("camp",))
    out: list[_CAMPRun] = []
    for d in chosen:
        if d == "antmaze":
            if "camp" in wanted:
                out.append(AntmazeCell(seeds=_seeds(check_mode(mode))))
            if "planning" in wanted and full:
                out += make_planning_cells(_seeds("full"))
            continue
        if "camp" in wanted:
            out.append(make_cell(d, mode=mode))
        if "controls" in wanted and full:
            out += [make_controls_cell(), make_validation_cell()]
    return out


PLAN = ChapterPlan("ch5", domains=(*DOMAINS, "antmaze"), methods=METHODS, runs=runs)


def _seeds(mode: Mode | None) -> tuple[int, ...]:
    """Seeds of every Chapter 5 cell: 1 in quick mode, 5 in full mode, as the thesis (``None``: the current mode)."""
    return by_mode((0,), (0, 1, 2, 3, 4), current=mode)


@dataclasses.dataclass(frozen=True)
class AntmazeCell(_CAMPRun):
    """Antmaze representation cell (Figs. 5.1 and 5.2b): CAMP on the 29-d state, MI matrix and MDS.

    Planning is :mod:`actlib.experiments.camp_antmaze`'s (its cells train CAMP again on all of the
    same data, with the rewards scaled for planning). The option dataset is
    :func:`actlib.envs.antmaze.collect_antmaze_options` (TD3 options, initiation by probing), split
    by episode into training and held-out executions.

    Attributes:
        seeds: CAMP seeds. n_data: executions collected (``data_seed``); the last ``heldout_fraction``
            of the episodes are held out. camp_steps, batch_size, learning_rate: training budget.
        latent_dim: deliberately larger than the 2-d position (§5.4.1 over-parameterises Z).
        n_mds: held-out latents projected by MDS (Fig. 5.1).
    """

    seeds: tuple[int, ...] = (0,)
    n_data: int = 3_000
    data_seed: int = 0
    heldout_fraction: float = 0.2
    camp_steps: int = 3_000
    batch_size: int = 128
    learning_rate: float = 1e-3
    latent_dim: int = 16
    noise_std: float = 0.1
    n_mds: int = 400

    @property
    def name(self) -> str:
        return "ch5_antmaze_camp"

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """:func:`run_antmaze_cell` (not resumable: ``resume`` is ignored)."""
        return run_antmaze_cell(self, progress=progress)


def run_antmaze_cell(cell: AntmazeCell, progress: bool = True) -> dict[str, Any]:
    """Train CAMP on Antmaze option data; return the MI matrix per seed, a 2-D MDS projection of
    held-out latents (seed 0) with their maze positions, and timings. JSON-able."""
    from sklearn.manifold import MDS

    from actlib.envs.antmaze import collect_antmaze_options

    timing: dict[str, float] = {}
    start = time.perf_counter()
    data = collect_antmaze_options(cell.n_data, seed=cell.data_seed, cache=True, progress=progress)
    timing["collect"] = time.perf_counter() - start
    cut = int(np.quantile(data.episode, 1.0 - cell.heldout_fraction))
    train, heldout = data.take(data.episode < cut), data.take(data.episode >= cut)
    t = time.perf_counter()
    config = CAMPConfig(latent_dim=cell.latent_dim, n_options=data.n_options, noise_std=cell.noise_std,
                        encoder="mlp")
    batches = camp_batches(train)
    model = camp(config, train.obs_shape, input_mean=train.obs.mean(0))
    fitted = fit(model.loss, model.init, batches, steps=cell.camp_steps, batch_size=cell.batch_size,
                 seeds=cell.seeds, learning_rate=cell.learning_rate, progress=progress, desc="CAMP antmaze")
    timing["camp"] = time.perf_counter() - t
    t = time.perf_counter()
    encode = jax.jit(model.encode)
    mi, mds = [], None
    for i in range(len(cell.seeds)):
        params = jax.tree_util.tree_map(lambda x, i=i: x[i], fitted.params)
        z = np.asarray(encode(params, jnp.asarray(heldout.obs)))
        mi.append(mi_matrix(heldout.state, z).tolist())
        if mds is None:
            m = min(cell.n_mds, len(z))
            xy = MDS(n_components=2, random_state=0, n_init=1, normalized_stress="auto").fit_transform(z[:m])
            mds = {"xy_latent": xy.round(4).tolist(), "maze_xy": heldout.state[:m, :2].round(4).tolist()}
    timing["mi_mds"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - start
    best = np.array(mi).max(axis=2)  # [seeds, 29]
    summary = {"mi_position": [float(best[:, :2].mean()), float(best[:, :2].std())],
               "mi_torso_orientation": [float(best[:, 3:7].mean()), float(best[:, 3:7].std())],
               "mi_joints_and_velocities": [float(best[:, 7:].mean()), float(best[:, 7:].std())],
               "info_loss_final": [float(fitted.aux["info"][:, -100:].mean()),
                                   float(fitted.aux["info"][:, -100:].std())],
               "n_train": len(train), "n_heldout": len(heldout)}
    return {"summary": summary, "mi_matrix": mi, "factor_names": list(data.factor_names), "mds": mds,
            "timing_s": timing, "config_hash": cell.config_hash}


# ------------------------------------------------------------------------------------------------
# Ground and encoded batch environments
# ------------------------------------------------------------------------------------------------
def pinball_goals(layout: str, n: int, radius: float, *, seed: int = 123) -> np.ndarray:
    """``float [n, 3]`` goal disks ``(x, y, radius)`` at free positions (deterministic in ``seed``),
    kept at least ``3 · radius`` apart."""
    from actlib.envs.pinball import free_positions, make_pinball

    env = make_pinball(layout)
    rng = np.random.default_rng(seed)
    goals: list[np.ndarray] = []
    for _ in range(10_000):
        p = env.sample_free_states(rng, 1)[0, :2]
        ring = p[None] + radius * np.array([[1, 0], [-1, 0], [0, 1], [0, -1]])
        if free_positions(ring, env.layout).all() and all(np.linalg.norm(p - g) > 3 * radius for g in goals):
            goals.append(p)
        if len(goals) == n:
            return np.concatenate([np.array(goals), np.full((n, 1), radius)], axis=1)
    raise RuntimeError(f"could not place {n} goals of radius {radius} in layout {layout!r}")


class PinballOptionBatch:
    """``n_envs`` ground Pinball episodes executing options (batch protocol of :mod:`actlib.ddqn`).

    Each decision runs the chosen PID option to termination for every episode at once
    (:func:`actlib.envs.pinball.run_options`). Reward ``reward_scale · r^γ`` (the option's thrust
    cost, and the goal reward when the ball enters the goal disk); ``terminated`` when it does.
    The mask is the true initiation set (all options if none is executable). Episodes start at
    uniform free positions at rest.

    Args:
        gamma: per-step discount (the option dataset's).
        observe: ``observe(states [B, 4], rng) -> float32 [B, d]`` (default: the state itself).
    """

    def __init__(self, layout: str, goal, *, n_envs: int, max_options: int, reward_scale: float,
                 gamma: float = 0.99, observe=None, obs_dim: int = 4):
        from actlib.envs.pinball import make_pinball

        self.env = make_pinball(layout, goal=tuple(goal), gamma=gamma)
        self.layout, self.goal = self.env.layout, tuple(float(g) for g in goal)
        self.n_envs, self.n_options, self.obs_dim = int(n_envs), 4, int(obs_dim)
        self.max_options, self.reward_scale, self.gamma = int(max_options), float(reward_scale), float(gamma)
        self.observe = observe or (lambda s, _rng: s.astype(np.float32))
        self._rng = np.random.default_rng(0)

    def _mask(self, states):
        from actlib.envs.pinball import initiation

        mask = initiation(self.layout, states, self.env.option_config)
        return np.where(mask.any(1, keepdims=True), mask, True)

    def reset(self, seed: int):
        self._rng = np.random.default_rng(seed)
        self.states = self.env.sample_free_states(self._rng, self.n_envs)
        self._count = np.zeros(self.n_envs, np.int64)
        return self.observe(self.states, self._rng), self._mask(self.states)

    def step(self, options) -> BatchStep:
        from actlib.envs.pinball import run_options

        e = self.env
        out = run_options(self.layout, self.states, np.asarray(options), e.option_config, gamma=self.gamma,
                          max_speed=e.max_speed, thrust_cost=e.thrust_cost, step_cost=e.step_cost, goal=self.goal,
                          goal_reward=e.goal_reward)
        nxt = out["next_state"]
        self._count += 1
        terminated = out["reached_goal"].astype(bool)
        truncated = (self._count >= self.max_options) & ~terminated
        next_obs, next_mask = self.observe(nxt, self._rng), self._mask(nxt)
        obs, mask = next_obs.copy(), next_mask.copy()
        ended = np.flatnonzero(terminated | truncated)
        self.states = nxt.copy()
        if ended.size:
            fresh = e.sample_free_states(self._rng, ended.size)
            self.states[ended] = fresh
            self._count[ended] = 0
            obs[ended], mask[ended] = self.observe(fresh, self._rng), self._mask(fresh)
        return BatchStep(next_obs, (self.reward_scale * out["reward"]).astype(np.float32),
                         out["duration"].astype(np.float32), terminated, truncated, next_mask, obs, mask)


class TupleBatch:
    """Turns a batch environment whose observations are latents ``z`` into one whose observations
    are CAMP's abstract states ``s̄ = (ẑ, ô, z)`` (:func:`actlib.abstract_mdp.abstract_state`),
    tracking the previous latent and option of every episode (``(z_⊥, o_⊥)`` after a reset)."""

    def __init__(self, inner, latent_dim: int):
        self.inner, self.latent_dim = inner, int(latent_dim)
        self.n_envs, self.n_options = inner.n_envs, inner.n_options
        self.obs_dim = 2 * latent_dim + inner.n_options + 1

    def reset(self, seed: int):
        z, mask = self.inner.reset(seed)
        self._z_prev, self._o_prev, self._z = np.zeros_like(z), np.full(self.n_envs, self.n_options), z
        return abstract_state(self._z_prev, self._o_prev, z, self.n_options), mask

    def step(self, options) -> BatchStep:
        options = np.array(options, np.int64)
        out = self.inner.step(options)
        next_obs = abstract_state(self._z, options, out.next_obs, self.n_options)
        ended = out.terminated | out.truncated
        self._z_prev = np.where(ended[:, None], 0.0, self._z).astype(np.float32)
        self._o_prev = np.where(ended, self.n_options, options)
        self._z = out.obs
        obs = abstract_state(self._z_prev, self._o_prev, self._z, self.n_options)
        return out._replace(next_obs=next_obs, obs=obs)


class ModelMaskedBatch:
    """A batch environment whose observations are latents, with every mask replaced by the one CAMP's
    initiation model predicts for them (``I_φ(z) > 0.5``, all options where none passes): how CAMP's
    agent acts on the ground where the true initiation sets are not observed (Antmaze)."""

    def __init__(self, inner, model, params):
        self.inner, self.params = inner, params
        self.n_envs, self.n_options, self.obs_dim = inner.n_envs, inner.n_options, inner.obs_dim
        self._mask_of = initiation_mask(model)

    def _mask(self, z):
        return np.asarray(self._mask_of(self.params, jnp.asarray(z)))

    def reset(self, seed: int):
        z, _ = self.inner.reset(seed)
        return z, self._mask(z)

    def step(self, options) -> BatchStep:
        out = self.inner.step(options)
        return out._replace(next_mask=self._mask(out.next_obs), mask=self._mask(out.obs))


class GroundTask(NamedTuple):
    """The ground side of Algorithm 3 on one domain: what :func:`camp_agent_curve` and
    :func:`ground_ddqn_curve` need besides a cell's budget.

    Attributes:
        batch: ``batch(goal, *, n_envs, observe, obs_dim) -> batch option environment`` with the
            cell's reward scale and option limit (``observe(states, rng)`` maps ground states to
            what the agent sees).
        view: ``view(states [B, d], rng) -> what CAMP's encoder reads`` (frames, or the state).
        in_goal: ``in_goal(states [B, d], goal) -> bool [B]``.
        goal_state: ``goal_state(goal) -> float [1, d]``, a ground state at the goal's centre.
        model_mask: CAMP's agent on the ground takes its options' masks from its initiation model
            (:class:`ModelMaskedBatch`) instead of the environment's.
    """

    batch: Callable[..., Any]
    view: Callable[[np.ndarray, np.random.Generator], np.ndarray]
    in_goal: Callable[[np.ndarray, Any], np.ndarray]
    goal_state: Callable[[Any], np.ndarray]
    model_mask: bool = False


def pinball_task(cell: CAMPCell, gamma: float) -> GroundTask:
    """Pinball's :class:`GroundTask`: :class:`PinballOptionBatch` (true initiation sets as masks),
    CAMP reading noisy 32×32 frames (:func:`_frames`), a goal state at rest at the disk's centre."""

    def batch(goal, **kwargs):
        return PinballOptionBatch(cell.layout, goal, max_options=cell.max_options, reward_scale=cell.reward_scale,
                                  gamma=gamma, **kwargs)

    return GroundTask(batch=batch, view=_frames(cell), in_goal=_in_goal,
                      goal_state=lambda goal: np.array([[goal[0], goal[1], 0.0, 0.0]]))


# ------------------------------------------------------------------------------------------------
# The pipeline
# ------------------------------------------------------------------------------------------------
def collect_options(cell: CAMPCell, n: int, seed: int):
    """``n`` Pinball option executions on ``cell``'s layout, collected with ``seed`` (cached)."""
    from actlib.envs.pinball import collect_pinball_options

    return collect_pinball_options(n, seed=seed, layout=cell.layout, cache=True)


def _in_goal(states, goal) -> np.ndarray:
    return np.hypot(states[:, 0] - goal[0], states[:, 1] - goal[1]) < goal[2]


def _frames(cell: CAMPCell):
    """``frames(states [B, 4], rng) -> float32 [B, 32, 32]``: the noisy frames CAMP's encoder reads."""
    from actlib.envs.pinball import load_layout, render_observations

    layout = load_layout(cell.layout)
    return lambda states, rng: render_observations(rng, layout, states, size=32, noise_std=0.05)


def _encoder(model, params, view):
    """``observe(states, rng)``: CAMP's latents of what ``view(states, rng)`` shows its encoder."""
    encode = jax.jit(model.encode)
    return lambda states, rng: np.asarray(encode(params, jnp.asarray(view(states, rng))))


def _rollout(env, agent, params, decisions: int, *, epsilon: float, seed: int):
    """Act ε-greedily in a batch env without learning; returns ``(latents, reached, steps)`` of every
    executed option (latent = the last d_z entries of the next abstract state)."""
    obs, mask = env.reset(seed)
    key = jax.random.key(seed)
    latents, reached, steps = [], [], 0.0
    for _ in range(-(-decisions // env.n_envs)):
        key, sub = jax.random.split(key)
        options = np.asarray(agent.act(params, jnp.asarray(obs), jnp.asarray(mask), sub, epsilon))
        out = env.step(options)
        latents.append(out.next_obs[:, -env.latent_dim:])
        reached.append(out.terminated)
        steps += float(out.duration.sum())
        obs, mask = out.obs, out.mask
    return np.concatenate(latents), np.concatenate(reached), steps


def _plan_one(cell: CAMPCell, model, params, data, goal, seed: int) -> dict[str, Any]:
    """Algorithm 3 for one (seed, goal), plus the ground DDQN baseline; both evaluated per round."""
    camp_curve, diagnostics = camp_agent_curve(cell, model, params, data, goal, seed)
    return {"camp": camp_curve, "ddqn": ground_ddqn_curve(cell, goal, seed, gamma=float(data.gamma)),
            "pretrain_steps": float(data.duration.sum()),
            "goal_labels_in_data": int(_in_goal(data.next_state, goal).sum()), "camp_rounds": diagnostics}


def camp_agent_curve(cell, model, params, data, goal, seed: int, *, sample: bool = True,
                     imagined_max_options: int | None = None,
                     task: GroundTask | None = None) -> tuple[list[tuple[float, float]], list[dict[str, Any]]]:
    """Algorithm 3 for one (seed, goal): ``cell.rounds`` rounds of DDQN in the abstract task MDP, each
    followed by ground executions that label latents for ``G^φ_task`` and a ground evaluation.

    Args:
        cell: the budget: ``rounds``, ``imagination_decisions``, ``rollout_decisions``, ``n_envs``,
            ``n_eval``, ``max_options``, ``latent_dim`` (a :class:`CAMPCell`, or any cell with them).
        sample: imagined next latents drawn from ``T̂(· | z, o)`` (True, Algorithm 3) or its mean.
        imagined_max_options: options per imagined episode (default ``cell.max_options``, as on the ground).
        task: the domain's :class:`GroundTask` (default: :func:`pinball_task`).

    Returns:
        ``(curve, diagnostics)``: ``(ground steps including the pretraining offset, ground success)``
        per round, and per round the same policy's imagined success and the goal model's scores
        (:func:`goal_accuracy`) on the round's fresh ground labels.
    """
    gamma = float(data.gamma)
    task = task if task is not None else pinball_task(cell, gamma)
    observe = _encoder(model, params, task.view)
    z_next = np.asarray(jax.jit(model.encode)(params, jnp.asarray(data.next_obs)))
    z_start = np.asarray(jax.jit(model.encode)(params, jnp.asarray(data.obs[::7])))
    labels = task.in_goal(data.next_state, goal)
    if not labels.any():  # no dataset execution entered the goal: seed the goal set with its centre
        centre = observe(task.goal_state(goal), np.random.default_rng(seed))
        z_next, labels = np.concatenate([z_next, centre]), np.concatenate([labels, [True]])
    goal_model = LatentGoal(z_next, labels, k=3)
    imagined_options = cell.max_options if imagined_max_options is None else int(imagined_max_options)

    def on_ground(n_envs: int):
        env = task.batch(goal, n_envs=n_envs, observe=observe, obs_dim=cell.latent_dim)
        return TupleBatch(ModelMaskedBatch(env, model, params) if task.model_mask else env, cell.latent_dim)

    camp_ground, camp_eval = on_ground(cell.n_envs), on_ground(cell.n_eval)
    total_imagined = cell.rounds * cell.imagination_decisions
    agent = ddqn(DDQNConfig(gamma=gamma, epsilon_decay=max(1, total_imagined // 2), train_every=4,
                            learning_starts=256), camp_ground.obs_dim, camp_ground.n_options)
    pretrain_steps = float(data.duration.sum())
    state, buffer, decisions, ground_steps = None, None, 0, 0.0
    camp_curve, diagnostics = [], []
    for r in range(cell.rounds):
        imagined = LatentBatchEnv(model, params, z_start, goal_model, n_envs=cell.n_envs,
                                  max_options=imagined_options, sample=sample)
        result = train_ddqn(imagined, agent, decisions=cell.imagination_decisions, seed=seed * 1_000 + r,
                            state=state, buffer=buffer, done_decisions=decisions)
        state, buffer, decisions = result.state, result.buffer, result.decisions
        z, reached, steps = _rollout(camp_ground, agent, state.params, cell.rollout_decisions, epsilon=0.1,
                                     seed=seed * 1_000 + 500 + r)
        ground_steps += steps
        # the abstract MDP the round planned in: its goal model on fresh ground labels, its own verdict on the policy
        goal_scores = goal_accuracy(goal_model(z), reached)
        dreamed = evaluate(LatentBatchEnv(model, params, z_start, goal_model, n_envs=cell.n_eval,
                                          max_options=imagined_options, sample=sample),
                           agent, state.params, seed=10_000 + seed * 100 + r, max_decisions=imagined_options)
        goal_model = goal_model.with_data(z, reached)
        success = evaluate(camp_eval, agent, state.params, seed=10_000 + seed * 100 + r,
                           max_decisions=cell.max_options)
        camp_curve.append((pretrain_steps + ground_steps, float(success.mean())))
        diagnostics.append({"round": r, "ground_success": float(success.mean()),
                            "imagined_success": float(dreamed.mean()), **goal_scores})
    return camp_curve, diagnostics


def ground_ddqn_curve(cell, goal, seed: int, *, gamma: float, observe=None, obs_dim: int = 4,
                      latent_dim: int | None = None, task: GroundTask | None = None) -> list[tuple[float, float]]:
    """The baseline of §5.4.2: Double DQN over the same options in the ground MDP, evaluated per round.

    Args:
        cell: the budget: ``rounds``, ``ddqn_decisions``, ``n_envs``, ``n_eval``, ``max_options``.
        gamma: per-step discount (the option dataset's).
        observe: ``observe(states [B, d], rng) -> float32 [B, obs_dim]`` (default: the true state).
        latent_dim: when given, ``observe`` returns latents and the agent sees CAMP's abstract states
            ``(ẑ, ô, z)`` (:class:`TupleBatch`), as CAMP's own agent does on the ground.
        task: the domain's :class:`GroundTask` (default: :func:`pinball_task`).

    Returns:
        ``(ground steps, ground success)`` per round.
    """
    task = task if task is not None else pinball_task(cell, gamma)

    def batch(n_envs: int):
        env = task.batch(goal, n_envs=n_envs, observe=observe, obs_dim=obs_dim)
        return env if latent_dim is None else TupleBatch(env, latent_dim)

    ground, ground_eval = batch(cell.n_envs), batch(cell.n_eval)
    base = ddqn(DDQNConfig(gamma=gamma, epsilon_decay=max(1, cell.rounds * cell.ddqn_decisions // 2),
                           train_every=1, learning_starts=128), ground.obs_dim, ground.n_options)
    state, buffer, decisions, steps_total = None, None, 0, 0.0
    curve = []
    for r in range(cell.rounds):
        result = train_ddqn(ground, base, decisions=cell.ddqn_decisions, seed=seed * 1_000 + r, state=state,
                            buffer=buffer, done_decisions=decisions)
        state, buffer, decisions = result.state, result.buffer, result.decisions
        steps_total += result.env_steps
        success = evaluate(ground_eval, base, state.params, seed=10_000 + seed * 100 + r,
                           max_decisions=cell.max_options)
        curve.append((steps_total, float(success.mean())))
    return curve


def goal_accuracy(predicted, reached) -> dict[str, Any]:
    """How well ``G^φ_task`` (the kNN goal model) labelled ground executions it had not seen.

    Args:
        predicted, reached: ``bool [M]``: the goal model's vote and whether the ground execution
            really ended in the goal.

    Returns:
        ``goal_recall`` (share of real goal arrivals voted "goal", None without any),
        ``goal_false_positive_rate`` (share of the others voted "goal"), ``goal_arrivals`` (M₊).
    """
    predicted, reached = np.asarray(predicted, bool), np.asarray(reached, bool)
    if predicted.shape != reached.shape or predicted.ndim != 1:
        raise ValueError(f"predicted and reached must be bool [M] of one shape; got {predicted.shape}, {reached.shape}")
    positives, negatives = int(reached.sum()), int((~reached).sum())
    return {"goal_recall": float(predicted[reached].mean()) if positives else None,
            "goal_false_positive_rate": float(predicted[~reached].mean()) if negatives else None,
            "goal_arrivals": positives}


def transition_error(model, params, data) -> dict[str, float]:
    """The abstract transition model's one-option error on option executions ``data``.

    ``model_nmse``: ``E||μ̂(z, o) − z'||² / E||z' − E z'||²`` with ``z, z'`` the encoded start and end
    observations and ``μ̂`` the mean of ``T̂(· | z, o)``; ``identity_nmse`` is the same for the
    predictor ``z' ≈ z`` (the residual model's starting point): a model that learned anything sits
    below it.
    """
    encode = jax.jit(model.encode)
    z, z_next = np.asarray(encode(params, jnp.asarray(data.obs))), np.asarray(encode(params, jnp.asarray(data.next_obs)))
    mean, _ = model.transition(params, jnp.asarray(z), jnp.asarray(data.option, jnp.int32))
    spread = float(((z_next - z_next.mean(0)) ** 2).sum(-1).mean())
    return {"model_nmse": float(((np.asarray(mean) - z_next) ** 2).sum(-1).mean()) / spread,
            "identity_nmse": float(((z - z_next) ** 2).sum(-1).mean()) / spread}


def train_camp(cell: CAMPCell, data, *, progress: bool = True):
    """CAMP trained on option executions ``data`` for every seed of ``cell`` at once (rewards scaled
    by ``cell.reward_scale``). Returns ``(model, fitted)`` (:func:`actlib.train.fit`'s result, the
    parameters stacked over seeds)."""
    config = CAMPConfig(latent_dim=cell.latent_dim, n_options=data.n_options, noise_std=cell.noise_std,
                        encoder=cell.encoder)
    batches = camp_batches(data)
    batches["reward"] = batches["reward"] * np.float32(cell.reward_scale)
    model = camp(config, data.obs_shape, input_mean=data.obs.mean(0))
    fitted = fit(model.loss, model.init, batches, steps=cell.camp_steps, batch_size=cell.batch_size,
                 seeds=cell.seeds, learning_rate=cell.learning_rate, progress=progress, desc="CAMP")
    return model, fitted


def run_cell(cell: CAMPCell, progress: bool = True) -> dict[str, Any]:
    """Run a :class:`CAMPCell` end to end (module docstring). Returns a JSON-able dict with
    ``summary`` (final success rates, steps, MI shares), ``mi_matrix`` per seed, ``curves`` per seed
    and goal, ``latent_sample`` (latents and states of 300 held-out executions, seed 0) and
    ``timing_s``."""
    timing: dict[str, float] = {}
    start = time.perf_counter()
    data = collect_options(cell, cell.n_data, cell.data_seed)
    heldout = collect_options(cell, cell.n_heldout, cell.data_seed + 1)
    timing["collect"] = time.perf_counter() - start

    t = time.perf_counter()
    model, fitted = train_camp(cell, data, progress=progress)
    timing["camp"] = time.perf_counter() - t
    per_seed = [jax.tree_util.tree_map(lambda x, i=i: x[i], fitted.params) for i in range(len(cell.seeds))]

    t = time.perf_counter()
    encode = jax.jit(model.encode)
    mi, sample, model_error = [], None, []
    for params in per_seed:
        z = np.asarray(encode(params, jnp.asarray(heldout.obs)))
        mi.append(mi_matrix(heldout.state, z).tolist())
        model_error.append(transition_error(model, params, heldout))
        if sample is None:
            sample = {"z": z[:300].round(4).tolist(), "state": heldout.state[:300].round(4).tolist()}
    timing["mi"] = time.perf_counter() - t

    t = time.perf_counter()
    goals = pinball_goals(cell.layout, cell.n_goals, cell.goal_radius)
    curves = [[_plan_one(cell, model, params, data, goal, seed) for goal in goals]
              for seed, params in zip(cell.seeds, per_seed, strict=True)]
    timing["planning"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - start

    final = lambda method: np.array([[g[method][-1][1] for g in row] for row in curves])  # noqa: E731
    camp_final, ddqn_final = final("camp"), final("ddqn")
    mi_arr = np.array(mi)  # [seeds, 4 ground features, d_z]
    best = mi_arr.max(axis=2)  # best latent per ground feature
    summary = {
        "camp_success": [float(camp_final.mean()), float(camp_final.std())],
        "ddqn_success": [float(ddqn_final.mean()), float(ddqn_final.std())],
        "camp_ground_steps": float(np.mean([[g["camp"][-1][0] for g in row] for row in curves])),
        "ddqn_ground_steps": float(np.mean([[g["ddqn"][-1][0] for g in row] for row in curves])),
        "pretrain_steps": float(data.duration.sum()),
        "mi_position": [float(best[:, :2].mean()), float(best[:, :2].std())],
        "mi_velocity": [float(best[:, 2:].mean()), float(best[:, 2:].std())],
        "info_loss_final": [float(fitted.aux["info"][:, -100:].mean()), float(fitted.aux["info"][:, -100:].std())],
        "initiation_accuracy": [float(fitted.aux["initiation_accuracy"][:, -100:].mean()),
                                float(fitted.aux["initiation_accuracy"][:, -100:].std())],
    }
    return {"summary": summary, "mi_matrix": mi, "transition_error": model_error, "factor_names": list(data.factor_names),
            "goals": goals.tolist(), "curves": curves, "latent_sample": sample,
            "loss_history": {k: fitted.aux[k][0, :: max(1, cell.camp_steps // 100)].tolist()
                             for k in ("info", "transition", "initiation", "reward", "duration")},
            "timing_s": timing, "config_hash": cell.config_hash}


def curve_arrays(result: dict[str, Any]) -> dict[str, dict[str, np.ndarray]]:
    """Mean and standard deviation over seeds x goals of each method's success-rate curve.

    Args:
        result: what :func:`run_cell` returns (or the ``values`` of its stored result).

    Returns:
        ``{method: {"steps": [rounds], "success_mean": [rounds], "success_std": [rounds]}}`` with
        ``steps`` the mean ground steps at each evaluation (CAMP's include the pretraining offset).
    """
    out = {}
    for method in ("camp", "ddqn"):
        arr = np.array([[g[method] for g in row] for row in result["curves"]], np.float64)  # [S, G, R, 2]
        flat = arr.reshape(-1, arr.shape[2], 2)
        out[method] = {"steps": flat[:, :, 0].mean(0), "success_mean": flat[:, :, 1].mean(0),
                       "success_std": flat[:, :, 1].std(0)}
    return out
