"""Chapter 3's planning experiment (§3.4, Figure 3.5): world models on a frozen representation.

:func:`run_planning` takes a representation of Taxi (an encoder of its pixel observations, or the
ground-truth "expert" factors) and:

1. collects Taxi data with uniform random actions (fixed ``data_seed``; a training set and a set of
   held-out trajectories), and encodes it with the frozen encoder;
2. learns a DBN mask on the representation with ENCO (:func:`actlib.world_models.learn_structure`);
3. fits a *vanilla* and a *factored* Gaussian transition model, and one Bernoulli reward model
   ``p(delivery | z, a)`` shared by both (:mod:`actlib.world_models`);
4. scores open-loop NMSE over horizons ``1..H`` on the held-out trajectories (Figure 3.5b);
5. plans in each model with random shooting and CEM, replanning at every step (MPC), and counts
   deliveries over ``n_episodes`` episodes of the real environment (Figure 3.5a).

Task and success: the environment's own reward. :class:`actlib.envs.taxi.Taxi` pays 1.0 when a
riding passenger is dropped at its goal depot (``info["delivered"]``) and, with
``terminate_on_delivery=True``, ends the episode there. An episode is a success when the passenger
is delivered within ``max_steps`` steps. Starts follow the environment's exploring starts (taxi
anywhere, goal any depot, the passenger riding with probability ``p_riding``, else waiting at a
depot); ``p_riding = 0`` gives the classic task, which needs a pickup before any reward is visible
to the planner.

Results are JSON-ready dicts (lists and floats only).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from actlib import checks
from actlib.config import Mode, by_mode, check_mode

__all__ = ["PLANNERS", "TAXI_DBN_MASK", "PlanningConfig", "make_planning_config", "encode_in_chunks",
           "evaluate_planner", "run_planning"]

#: Planners of Figure 3.5a.
PLANNERS: tuple[str, ...] = ("rs", "cem")

#: The DBN of Taxi's ground-truth factors under :mod:`actlib.envs.taxi`'s dynamics, ``[6, 7]``:
#: rows are the children ``taxi_x', taxi_y', passenger_x', passenger_y', riding', goal'``, columns
#: the parents ``taxi_x, taxi_y, passenger_x, passenger_y, riding, goal, action``. Walls make
#: ``taxi_x'`` depend on ``taxi_y``; a riding passenger moves with the taxi; a pickup needs the
#: taxi on the passenger's cell and a drop-off a depot under the taxi. This is the parent set read
#: off the code; ``tests/test_world_models.py`` checks on all 500 states x 6 actions that each
#: child is a function of it, and that every edge is needed except ``taxi_x -> passenger_x'`` and
#: ``taxi_y -> passenger_y'`` (redundant: the passenger sits on the taxi's cell while riding).
TAXI_DBN_MASK = np.array([[1, 1, 0, 0, 0, 0, 1],
                          [0, 1, 0, 0, 0, 0, 1],
                          [1, 1, 1, 0, 1, 0, 1],
                          [0, 1, 0, 1, 1, 0, 1],
                          [1, 1, 1, 1, 1, 0, 1],
                          [0, 0, 0, 0, 0, 1, 0]], dtype=np.int32)
TAXI_DBN_MASK.setflags(write=False)

Encoder = Callable[[np.ndarray], np.ndarray]
"""``encode_fn(obs uint8 [N, H, W, 3]) -> z float [N, K]`` (frozen)."""


@dataclasses.dataclass(frozen=True)
class PlanningConfig:
    """Budgets of one §3.4 run (see :func:`make_planning_config` for the per-mode values).

    Attributes:
        seeds: model seeds (structure, models and planning episodes); the data are shared.
        n_train: random-action training transitions (episodes of ``episode_length`` steps).
        n_eval_trajectories: held-out trajectories of ``episode_length`` steps for the NMSE.
        episode_length: steps per collected episode.
        nmse_horizon: ``H`` of Figure 3.5b.
        model_steps, reward_steps, structure_steps: optimisation steps of the transition models,
            the reward model and ENCO.
        hidden: hidden width of the vanilla model and the reward model (factored heads: half).
        sparsity: ENCO's sparsity weight ``lambda``.
        planners: any of :data:`PLANNERS`.
        horizons: planning horizons tried (the best one is reported, as in Figure 3.5a).
        population: sequences per planning step (RS), per CEM iteration (CEM).
        cem_iterations, cem_elites: CEM settings.
        n_episodes: evaluation episodes per seed (20 in the thesis).
        max_steps: steps allowed per evaluation episode.
        p_riding: probability that an evaluation episode starts with the passenger riding.
        discount: discount of the planning objective.
        data_seed: seed of the data collection (held-out trajectories use ``data_seed + 1``).
    """

    seeds: tuple[int, ...] = (0,)
    n_train: int = 10_000
    n_eval_trajectories: int = 20
    episode_length: int = 100
    nmse_horizon: int = 10
    model_steps: int = 1_000
    reward_steps: int = 1_000
    structure_steps: int = 1_000
    hidden: int = 128
    sparsity: float = 0.01
    planners: tuple[str, ...] = PLANNERS
    horizons: tuple[int, ...] = (10,)
    population: int = 256
    cem_iterations: int = 3
    cem_elites: int = 25
    n_episodes: int = 20
    max_steps: int = 30
    p_riding: float = 0.5
    discount: float = 0.95
    data_seed: int = 0

    def __post_init__(self):
        checks.fields(self)
        if not self.seeds:
            raise ValueError("a planning run needs at least one seed")
        for name in ("n_train", "n_eval_trajectories", "episode_length", "nmse_horizon",
                     "model_steps", "reward_steps", "structure_steps", "hidden", "population",
                     "cem_iterations", "cem_elites", "n_episodes", "max_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
                raise ValueError(f"{name} must be a positive integer; got {value!r}")
        if self.nmse_horizon > self.episode_length:
            raise ValueError(f"nmse_horizon ({self.nmse_horizon}) exceeds episode_length "
                             f"({self.episode_length})")
        unknown = [p for p in self.planners if p not in PLANNERS]
        if unknown or not self.planners:
            raise ValueError(f"planners must be a non-empty subset of {PLANNERS}; got {self.planners!r}")
        if not self.horizons or any(isinstance(h, bool) or not isinstance(h, int | np.integer) or h <= 0
                                    for h in self.horizons):
            raise ValueError(f"horizons must be positive integers; got {self.horizons!r}")
        if self.cem_elites > self.population:
            raise ValueError(f"cem_elites ({self.cem_elites}) exceeds population ({self.population})")
        if not 0 <= self.p_riding <= 1:
            raise ValueError(f"p_riding must be a probability; got {self.p_riding!r}")
        if not 0 < self.discount <= 1:
            raise ValueError(f"discount must lie in (0, 1]; got {self.discount!r}")

    def as_config(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}


def make_planning_config(*, mode: Mode | None = None, seeds: Sequence[int] | None = None,
                         **overrides) -> PlanningConfig:
    """The §3.4 budget of ``mode`` (default: the current mode), with ``overrides``.

    Quick: 10k transitions, 1k steps per model and for ENCO, one seed, horizon 10, population
    256, CEM with 3 iterations, 20 episodes of 30 steps. Full: 100k transitions, 10k model steps,
    5k ENCO steps, the thesis's five seeds, horizons 5, 10, 15, 20, population 500, CEM with 4
    iterations, 20 episodes of 50 steps per seed; the planning dominates the cost.
    """
    from actlib.config import seeds as mode_seeds

    current = check_mode(mode) if mode is not None else None
    budget = {
        "seeds": tuple(seeds) if seeds is not None else mode_seeds(current=current),
        "n_train": by_mode(10_000, 100_000, current=current),
        "n_eval_trajectories": by_mode(20, 50, current=current),
        "nmse_horizon": by_mode(10, 20, current=current),
        "model_steps": by_mode(1_000, 10_000, current=current),
        "reward_steps": by_mode(1_000, 10_000, current=current),
        "structure_steps": by_mode(1_000, 5_000, current=current),
        "hidden": by_mode(128, 256, current=current),
        "horizons": by_mode((10,), (5, 10, 15, 20), current=current),
        "population": by_mode(256, 500, current=current),
        "cem_iterations": by_mode(3, 4, current=current),
        "cem_elites": by_mode(25, 50, current=current),
        "max_steps": by_mode(30, 50, current=current),
    }
    unknown = set(overrides) - {f.name for f in dataclasses.fields(PlanningConfig)}
    if unknown:
        raise ValueError(f"unknown PlanningConfig fields {sorted(unknown)}")
    budget.update(overrides)
    for key in ("seeds", "planners", "horizons"):
        if key in budget:
            budget[key] = tuple(budget[key])
    return PlanningConfig(**budget)


def encode_in_chunks(encode_fn: Encoder | None, obs: np.ndarray, state: np.ndarray,
                     chunk: int = 2_048) -> np.ndarray:
    """``encode_fn(obs)`` in chunks as ``float32 [N, K]``; the ground-truth ``state`` if it is None."""
    if encode_fn is None:
        return np.asarray(state, np.float32)
    parts = [np.asarray(encode_fn(obs[i:i + chunk])) for i in range(0, len(obs), chunk)]
    z = np.concatenate(parts, axis=0)
    if z.ndim != 2 or len(z) != len(obs):
        raise ValueError(f"encode_fn must map [N, ...] observations to latents [N, K]; got shape "
                         f"{z.shape} for N = {len(obs)}")
    if not np.all(np.isfinite(z)):
        raise ValueError("encode_fn returned NaN or Inf latents")
    return z.astype(np.float32)


def _make_planner(model, planner: str, horizon: int, config: PlanningConfig):
    """A jitted ``plan(z [E, K], keys [E]) -> actions int [E]``, one MPC step for every episode."""
    import jax

    from actlib import world_models as wm

    step = wm.model_step(model)
    n_actions = model.n_actions
    if planner == "rs":
        def one(z, key):
            return wm.random_shooting(step, z, key, n_actions=n_actions, horizon=horizon,
                                      population=config.population, discount=config.discount)[0]
    elif planner == "cem":
        def one(z, key):
            return wm.cem(step, z, key, n_actions=n_actions, horizon=horizon,
                          population=config.population, n_elites=config.cem_elites,
                          iterations=config.cem_iterations, discount=config.discount)[0]
    else:
        raise ValueError(f"unknown planner {planner!r}; expected one of {PLANNERS}")
    return jax.jit(jax.vmap(one))


def evaluate_planner(model, encode_fn: Encoder | None, *, planner: str, horizon: int,
                     config: PlanningConfig, seed: int) -> dict[str, Any]:
    """MPC in the real Taxi: plan in ``model`` from the encoded observation at every step.

    ``config.n_episodes`` episodes run side by side (the environment's batch API), each with its
    own start drawn from ``numpy.random.default_rng(seed)`` and up to ``config.max_steps`` steps;
    at every step each unfinished episode's observation is encoded, the planner returns the first
    action of its best sequence, and the environment steps. Success = a delivery.

    Returns:
        ``{"success_rate", "successes": [bool] * n_episodes, "steps_to_success": [int or None],
        "wall_s"}``.
    """
    import jax

    from actlib.envs.taxi import Taxi

    start = time.perf_counter()
    env = Taxi(p_riding=config.p_riding, terminate_on_delivery=True, max_steps=config.max_steps)
    plan = _make_planner(model, planner, horizon, config)
    rng = np.random.default_rng(seed)
    n = config.n_episodes
    st = env.batch_reset(rng, n)
    success = np.zeros(n, bool)
    steps = np.full(n, -1)
    key = jax.random.key(seed)
    for t in range(config.max_steps):
        z = encode_in_chunks(encode_fn, env.batch_observe(rng, st), env.batch_factors(st))
        key, sub = jax.random.split(key)
        actions = np.asarray(plan(z, jax.random.split(sub, n))).astype(np.int64)
        actions[success] = 0                           # finished episodes idle
        st, reward, _ = env.batch_step(rng, st, actions)
        new = (reward > 0) & ~success
        steps[new] = t + 1
        success |= new
        if success.all():
            break
    return {"success_rate": float(success.mean()), "successes": success.tolist(),
            "steps_to_success": [int(s) if s > 0 else None for s in steps],
            "wall_s": time.perf_counter() - start}


def _trajectories(data, z: np.ndarray, z_next: np.ndarray, length: int):
    """Episode-major transitions -> ``z_traj [E, T + 1, K]``, ``actions [E, T]``, ``valid``."""
    e = len(z) // length
    k = z.shape[1]
    z_traj = np.concatenate([z[:e * length].reshape(e, length, k),
                             z_next[:e * length].reshape(e, length, k)[:, -1:]], axis=1)
    actions = np.asarray(data.action[:e * length]).reshape(e, length)
    done = (np.zeros((e, length), bool) if data.done is None
            else np.asarray(data.done[:e * length]).reshape(e, length))
    return z_traj, actions, done


def run_planning(representation_name: str, encode_fn: Encoder | None = None, *,
                 config: PlanningConfig | None = None, mode: Mode | None = None, mask=None,
                 progress: bool = False, **overrides) -> dict[str, Any]:
    """Run §3.4 on one representation of Taxi: structure, models, NMSE, RS/CEM success.

    Args:
        representation_name: a label for the results (``"expert"``, ``"acf"``, ``"gcl"``...).
        encode_fn: frozen encoder ``obs uint8 [N, 48, 48, 3] -> z [N, K]`` (e.g.
            ``lambda obs: trained.encode(0, obs)`` for a
            :class:`actlib.experiments.factorization.TrainedCell`); ``None`` uses the ground-truth
            factors ``info["state"]`` (the expert representation of Figure 3.5).
        config: a :class:`PlanningConfig`; default :func:`make_planning_config` of ``mode``
            with ``overrides``.
        mask: optional fixed DBN mask ``[K, K + 1]`` for the factored model instead of ENCO's
            (e.g. :data:`TAXI_DBN_MASK` with the expert representation).
        progress: progress bars while training.

    Returns:
        JSON-ready dict: ``representation``, ``config``, ``per_seed`` (for each seed: the learned
        ``structure`` (ENCO's edge probabilities and mask ``[K, K + 1]``, or the given mask;
        for the expert also ``hamming_to_true``, the number of entries that differ from
        :data:`TAXI_DBN_MASK`), ``nmse[variant]`` ``[H]``,
        ``planning[variant][planner][str(horizon)]`` from :func:`evaluate_planner`,
        ``best[variant][planner]`` = best success rate over horizons and its horizon,
        ``reward_model`` diagnostics and timings), and ``summary`` (mean and 95% CI over seeds
        of the NMSE curves and the best success rates).
    """
    from actlib import world_models as wm
    from actlib.envs import collect
    from actlib.metrics import mean_ci95

    if not isinstance(representation_name, str) or not representation_name:
        raise ValueError(f"representation_name must be a non-empty string; got {representation_name!r}")
    if encode_fn is not None and not callable(encode_fn):
        raise ValueError("encode_fn must be a callable obs -> z, or None for the expert factors")
    if config is None:
        config = make_planning_config(mode=mode, **overrides)
    elif overrides:
        raise ValueError("pass either config=... or keyword overrides, not both")
    if mask is not None:
        mask = np.asarray(mask)
        if mask.ndim != 2 or mask.shape[1] != mask.shape[0] + 1 or not np.all((mask == 0) | (mask == 1)):
            raise ValueError(f"mask must be a {{0, 1}} array [K, K + 1]; got shape {mask.shape}")
    total_start = time.perf_counter()

    start = time.perf_counter()
    train = collect("taxi", config.n_train, seed=config.data_seed, episode_length=config.episode_length)
    held_out = collect("taxi", config.n_eval_trajectories * config.episode_length,
                       seed=config.data_seed + 1, episode_length=config.episode_length)
    collect_s = time.perf_counter() - start
    start = time.perf_counter()
    z = encode_in_chunks(encode_fn, train.obs, train.state)
    z_next = encode_in_chunks(encode_fn, train.next_obs, train.next_state)
    ez = encode_in_chunks(encode_fn, held_out.obs, held_out.state)
    ez_next = encode_in_chunks(encode_fn, held_out.next_obs, held_out.next_state)
    encode_s = time.perf_counter() - start
    n_actions = 6
    if mask is not None and mask.shape[0] != z.shape[1]:
        raise ValueError(f"mask has {mask.shape[0]} rows but the representation has K = {z.shape[1]} dimensions")
    z_traj, actions, done = _trajectories(held_out, ez, ez_next, config.episode_length)
    h = config.nmse_horizon
    n_starts = config.episode_length - h + 1
    valid = np.stack([~done[:, s:s + h - 1].any(1) for s in range(n_starts)], axis=1)
    model_cfg = wm.WorldModelConfig(hidden=config.hidden, steps=config.model_steps,
                                    reward_steps=config.reward_steps)

    per_seed = []
    for seed in config.seeds:
        timing: dict[str, float] = {}
        t0 = time.perf_counter()
        if mask is None:
            learned = wm.learn_structure(z, train.action, z_next, n_actions=n_actions,
                                         steps=config.structure_steps, sparsity=config.sparsity,
                                         config=model_cfg, seed=seed, progress=progress)
            seed_mask = learned.mask
            structure = {"source": "enco", "edge_prob": learned.edge_prob.tolist()}
        else:
            seed_mask = mask.astype(np.int32)
            structure = {"source": "given"}
        structure.update(mask=seed_mask.tolist(), n_edges=int(seed_mask.sum()))
        if encode_fn is None:
            structure["hamming_to_true"] = int((seed_mask != TAXI_DBN_MASK).sum())
        timing["structure"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        models = {"vanilla": wm.fit_world_model(z, train.action, z_next, train.reward,
                                                variant="vanilla", n_actions=n_actions,
                                                config=model_cfg, seed=seed, progress=progress)}
        models["factored"] = wm.fit_transition(z, train.action, z_next, variant="factored",
                                               n_actions=n_actions, mask=seed_mask,
                                               config=model_cfg, seed=seed, progress=progress
                                               )._replace(reward=models["vanilla"].reward)
        timing["models"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        nmse = {name: wm.nmse_over_horizon(m, z_traj, actions, h, valid=valid).tolist()
                for name, m in models.items()}
        reward_diag = _reward_diagnostics(models["vanilla"], ez, held_out)
        timing["nmse"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        planning: dict[str, Any] = {}
        best: dict[str, Any] = {}
        for name, m in models.items():
            planning[name], best[name] = {}, {}
            for planner in config.planners:
                runs = {str(hz): evaluate_planner(m, encode_fn, planner=planner, horizon=hz,
                                                  config=config, seed=10_000 + seed)
                        for hz in config.horizons}
                planning[name][planner] = runs
                top = max(runs, key=lambda k: runs[k]["success_rate"])
                best[name][planner] = {"horizon": int(top), "success_rate": runs[top]["success_rate"]}
        timing["planning"] = time.perf_counter() - t0
        per_seed.append({
            "seed": int(seed),
            "structure": structure,
            "final_nll": {name: m.final_nll for name, m in models.items()},
            "nmse": nmse, "planning": planning, "best": best, "reward_model": reward_diag,
            "timing_s": timing,
        })

    def ci(values):
        mean, half = mean_ci95(np.asarray(values, dtype=float))
        return [float(mean), None if not np.isfinite(half) else float(half)]

    summary = {
        "nmse": {name: [ci([row["nmse"][name][i] for row in per_seed]) for i in range(h)]
                 for name in wm.VARIANTS},
        "best_success": {name: {p: ci([row["best"][name][p]["success_rate"] for row in per_seed])
                                for p in config.planners} for name in wm.VARIANTS},
    }
    return {
        "representation": representation_name,
        "expert": encode_fn is None,
        "config": config.as_config(),
        "latent_dim": int(z.shape[1]),
        "per_seed": per_seed,
        "summary": summary,
        "timing_s": {"collect": collect_s, "encode": encode_s,
                     "total": time.perf_counter() - total_start},
    }


def _reward_diagnostics(model, ez: np.ndarray, held_out) -> dict[str, Any]:
    """How the shared reward model ranks held-out deliveries among all held-out transitions."""
    from actlib import world_models as wm

    p = np.asarray(wm.reward_prob(model, ez, held_out.action))
    positive = np.asarray(held_out.reward) > 0
    out: dict[str, Any] = {"n_positive": int(positive.sum()),
                           "mean_p_negative": float(p[~positive].mean())}
    if positive.any():
        out["mean_p_positive"] = float(p[positive].mean())
        # Probability that a random delivery outranks a random non-delivery (ROC AUC).
        ranks = np.argsort(np.argsort(p))
        n_pos, n_neg = positive.sum(), (~positive).sum()
        out["auc"] = float((ranks[positive].sum() - n_pos * (n_pos - 1) / 2) / (n_pos * n_neg))
    return out
