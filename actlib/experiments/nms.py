"""Chapter 6's experiments (§6.5, §6.7): phases on Taxi and the cube domains, and a phase toy.

Three kinds of work:

* :class:`TaxiPhaseCell` (Table 6.1): ACF pretrained on Taxi as in Chapter 3, then two adapters
  on the same frozen ACF per seed: Nash-ACF (Chapter 4, Eq. 4.31, phases ignored) and NMS-ACF's
  phase-conditioned Nash product (Eq. 6.12) with the phase ``riding`` (Taxi's factor 4 at the
  start of the transition: the passenger rides with the taxi, the coupling phase of §6.7.3).
  All three representations are scored with the corrected R² of Eq. 4.32 (d̄, ō, o_max).
* :class:`CubeCell` (Table 6.2): OGBench cube-double / cube-triple with the noisy oracle
  (:mod:`actlib.envs.cube`), MLP-mixed states; the multi-time, phase-conditioned energy of §6.2
  (:mod:`actlib.methods.nms_acf`) is trained on segments of several κ; its encoder is the "ACF"
  column, and the phase-conditioned Nash adapter on the action-Jacobian and cross-Hessian
  signals (Eq. 6.3) with factor blocks of 3 is "+ NMS-ACF". Block R² (§6.7.2) per
  (latent block, factor block), corrected by the factor-block baselines, plus the object
  cross-contamination: the largest corrected R² between a latent block matched to one cube and
  another cube.
* :func:`run_phase_toy`: a controlled two-phase demo of §6.5 (exact signals of a linear-Gaussian
  DBN whose coupling edge exists only in a rare phase), comparing what the phase-conditioned
  product, the pooled (union) Nash product and the frequency-weighted sum keep.

Runs: :func:`runs` and :data:`PLAN` (:mod:`actlib.experiments.protocol`; ``python -m actlib.reproduce ch6``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from actlib.config import Mode, by_mode, check_mode
from actlib.experiments.factorization import FactorizationCell, make_cell, summarise, train_cell
from actlib.experiments.protocol import ChapterPlan, Run

__all__ = ["THESIS_TABLE_6_1", "THESIS_TABLE_6_2", "TAXI_RIDING", "TaxiPhaseCell", "CubeCell", "runs",
           "PLAN", "CubeProblem", "cube_problem", "encoder_signals", "adapter_scores", "train_cube", "score_cube_seed", "make_taxi_cell", "make_tuned_taxi_cell", "make_cube_cell", "cube_batch", "block_scores", "phase_toy_signals", "run_phase_toy", "TOY_FACTORS"]

# Thesis Table 6.1: Taxi (K = 6), corrected nonlinear R² per checkpoint seed (106, 107, 108, 110)
# and the mean ± std the thesis prints.
THESIS_TABLE_6_1: dict[str, dict[str, Any]] = {
    "seeds": [106, 107, 108, 110],
    "acf": {"diag": [0.680, 0.541, 0.459, 0.609], "off_mean": [0.004, 0.014, 0.002, 0.009],
            "off_max": [0.107, 0.242, 0.050, 0.185],
            "mean": {"diag": (0.602, 0.094), "off_mean": (0.006, 0.005), "off_max": (0.122, 0.082)}},
    "nash_acf": {"diag": [0.697, 0.636, 0.508, 0.633], "off_mean": [0.015, 0.021, 0.004, 0.025],
                 "off_max": [0.180, 0.181, 0.068, 0.234],
                 "mean": {"diag": (0.619, 0.069), "off_mean": (0.016, 0.008), "off_max": (0.166, 0.061)}},
    "nms_acf": {"diag": [0.717, 0.631, 0.496, 0.626], "off_mean": [0.004, 0.005, 0.002, 0.003],
                "off_max": [0.110, 0.058, 0.064, 0.057],
                "mean": {"diag": (0.646, 0.090), "off_mean": (0.003, 0.001), "off_max": (0.069, 0.020)}},
}
# Thesis Table 6.2: ACF baseline and NMS-ACF refinement on the cube domains (mean ± std) and the
# improvement the thesis prints (%).
THESIS_TABLE_6_2: dict[str, dict[str, dict[str, Any]]] = {
    "cube-double": {
        "diag": {"acf": (0.358, 0.047), "nms_acf": (0.368, 0.101), "improvement_pct": 2.7},
        "off_mean": {"acf": (0.057, 0.021), "nms_acf": (0.019, 0.014), "improvement_pct": 66.0},
        "off_max": {"acf": (0.187, 0.083), "nms_acf": (0.054, 0.040), "improvement_pct": 72.0},
    },
    "cube-triple": {
        "diag": {"acf": (0.211, 0.085), "nms_acf": (0.254, 0.060), "improvement_pct": 20.0},
        "off_mean": {"acf": (0.006, 0.004), "nms_acf": (0.001, 0.001), "improvement_pct": 83.0},
        "off_max": {"acf": (0.043, 0.030), "nms_acf": (0.014, 0.010), "improvement_pct": 64.4},
    },
}
#: Column of Taxi's state holding the phase: ``riding`` (:mod:`actlib.envs.taxi`).
TAXI_RIDING = 4
_KEYS = ("diag", "off_mean", "off_max")


def _as_tuple_items(mapping) -> tuple[tuple[str, Any], ...]:
    return tuple(sorted(dict(mapping).items()))


# ---------------------------------------------------------------------------------------------
# Table 6.1: Taxi


@dataclasses.dataclass(frozen=True)
class TaxiPhaseCell(Run):
    """ACF on Taxi, then Nash-ACF and phase-conditioned (riding) Nash adapters per seed.

    Attributes:
        pretrain: the ACF cell: Chapter 3's untuned Taxi ACF at 3k steps (``ch6_taxi_nms``), or
            Chapter 3's tuned Taxi ACF, the random search's pick with its five seeds
            (``ch6_taxi_nms_tuned``, :func:`make_tuned_taxi_cell`).
        adapter_steps, adapter_batch_size, adapter_learning_rate: each adapter's budget (AdamW).
        n_signal: training transitions at which the frozen signals are computed.
    """

    pretrain: FactorizationCell
    adapter_steps: int = 1_500
    adapter_batch_size: int = 256
    adapter_learning_rate: float = 3e-3
    n_signal: int = 8_192

    @property
    def name(self) -> str:
        return "ch6_taxi_nms" + ("_tuned" if self.pretrain.tuned else "")

    def __post_init__(self):
        if self.pretrain.domain != "taxi" or self.pretrain.method != "acf":
            raise ValueError(f"TaxiPhaseCell pretrains ACF on taxi; got {self.pretrain.method} on {self.pretrain.domain}")

    @property
    def seeds(self) -> tuple[int, ...]:
        return self.pretrain.seeds

    @property
    def steps(self) -> int:
        return self.pretrain.steps

    def as_config(self) -> dict[str, Any]:
        config = dataclasses.asdict(self)
        config["pretrain"] = self.pretrain.as_config()
        return config

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """Table 6.1's run (not resumable: ``resume`` is ignored)."""
        return _run_taxi(self, progress)


def _score(z, states, *, seed: int, baseline, z_blocks=None, s_blocks=None) -> dict[str, Any]:
    from actlib.metrics import corrected_r2, factorization_scores, hungarian_align, r2_matrix

    R = r2_matrix(z, states, z_blocks=z_blocks, s_blocks=s_blocks, seed=seed)
    corrected = corrected_r2(R, baseline=baseline)
    aligned, perm = hungarian_align(corrected)
    return {"r2": R.tolist(), "raw": {k: float(v) for k, v in factorization_scores(R).items()}, "corrected": {"r2": corrected.tolist(), "r2_aligned": aligned.tolist(),
                                            "perm": [int(p) for p in perm],
                                            **{k: float(v) for k, v in factorization_scores(corrected).items()}}}


def _run_taxi(cell: TaxiPhaseCell, progress: bool) -> dict[str, Any]:
    import jax

    from actlib.methods.nash_acf import NashACFConfig, nash_acf, sparsity_signals
    from actlib.methods.phase_nash import PhaseNashConfig, phase_nash, stratify
    from actlib.metrics import baseline_r2
    from actlib.train import fit

    trained = train_cell(cell.pretrain, progress=progress, keep_train=cell.n_signal)
    states = trained.evaluation.state
    baseline = baseline_r2(states, seed=cell.pretrain.data_seed)
    subset = trained.train_subset
    phase = (np.asarray(subset.state)[:, TAXI_RIDING] > 0.5).astype(np.int32)
    n_factors, n_actions = int(states.shape[1]), int(trained.method.config.n_actions)
    timing = {"collect": trained.collect_s, "pretrain": trained.train_s, "signals": 0.0, "adapter": 0.0, "score": 0.0}
    rows: dict[str, list[dict[str, Any]]] = {"acf": [], "nash_acf": [], "nms_acf": []}
    for index, seed in enumerate(cell.seeds):
        params = trained.seed_params(index)
        start = time.perf_counter()
        z, z_next = trained.encode(index, subset.obs), trained.encode(index, subset.next_obs)
        signals = sparsity_signals(trained.method.energy, params, z, subset.action, z_next,
                                   n_actions=n_actions, noop_action=trained.method.config.noop_action)
        jax.block_until_ready(signals.cross_hessian)
        timing["signals"] += time.perf_counter() - start
        z_eval = trained.encode(index)
        start = time.perf_counter()
        rows["acf"].append({"seed": int(seed), **_score(z_eval, states, seed=seed, baseline=baseline)})
        timing["score"] += time.perf_counter() - start

        nash = nash_acf(NashACFConfig(n_factors, n_actions))
        start = time.perf_counter()
        fitted = fit(nash.loss, nash.init, signals._asdict(), steps=cell.adapter_steps,
                     batch_size=min(cell.adapter_batch_size, cell.n_signal), seed=seed,
                     learning_rate=cell.adapter_learning_rate, progress=progress, desc=f"Nash-ACF seed {seed}")
        arrays, freq = stratify(signals, phase, n_phases=2, rows=cell.n_signal, seed=seed)
        phased = phase_nash(PhaseNashConfig(n_factors, n_actions - 1, 2, tuple(float(f) for f in freq)))
        fitted_phase = fit(phased.loss, phased.init, arrays, steps=cell.adapter_steps,
                           batch_size=min(cell.adapter_batch_size // 2, cell.n_signal), seed=seed,
                           learning_rate=cell.adapter_learning_rate, progress=progress, desc=f"NMS-ACF seed {seed}")
        timing["adapter"] += time.perf_counter() - start
        start = time.perf_counter()
        rows["nash_acf"].append({"seed": int(seed), **_score(np.asarray(nash.adapt(fitted.params, z_eval)), states,
                                                             seed=seed, baseline=baseline)})
        rows["nms_acf"].append({"seed": int(seed), "phase_frequencies": [float(f) for f in freq],
                                **_score(np.asarray(phased.adapt(fitted_phase.params, z_eval)), states,
                                         seed=seed, baseline=baseline)})
        timing["score"] += time.perf_counter() - start
    timing["total"] = sum(timing.values())
    return {"domain": "taxi", "phase": "riding", "baseline_r2": [float(b) for b in baseline],
            "methods": {k: {"per_seed": v, "summary": summarise([r["corrected"] for r in v], keys=_KEYS)}
                        for k, v in rows.items()},
            "summary": {f"{k}_{m}": summarise([r["corrected"] for r in v], keys=_KEYS)[m]
                        for k, v in rows.items() for m in _KEYS},
            "timing_s": timing}


# ---------------------------------------------------------------------------------------------
# Table 6.2: cubes


@dataclasses.dataclass(frozen=True)
class CubeCell(Run):
    """NMS-ACF energies on a cube domain, then the phase-conditioned Nash adapter, per seed.

    Attributes:
        env_name: ``"cube-double"`` or ``"cube-triple"``.
        seeds: training seeds (same data for all).
        n_train, n_eval: collected transitions for training and scoring (data seeds
            ``data_seed`` and ``data_seed + 1``); kappas: segment lengths trained together.
        steps, batch_size, learning_rate: the energy model's budget.
        adapter_steps, adapter_batch_size, adapter_learning_rate, n_signal: the adapter's.
        model_config: extra :class:`actlib.methods.nms_acf.NMSACFConfig` settings.
    """

    env_name: str
    seeds: tuple[int, ...]
    n_train: int
    n_eval: int
    kappas: tuple[int, ...]
    steps: int
    batch_size: int = 128
    learning_rate: float = 1e-3
    adapter_steps: int = 1_000
    adapter_batch_size: int = 64
    adapter_learning_rate: float = 3e-3
    n_signal: int = 4_096
    model_config: tuple[tuple[str, Any], ...] = ()
    data_seed: int = 0

    def __post_init__(self):
        if self.env_name not in ("cube-double", "cube-triple"):
            raise KeyError(f"unknown cube domain {self.env_name!r}; expected 'cube-double' or 'cube-triple'")
        if not self.seeds or not self.kappas or min(self.kappas) < 1:
            raise ValueError(f"need seeds and kappas >= 1; got {self.seeds}, {self.kappas}")

    @property
    def name(self) -> str:
        return f"ch6_{self.env_name.replace('-', '_')}_nms"

    def as_config(self) -> dict[str, Any]:
        config = dataclasses.asdict(self)
        config["seeds"], config["kappas"] = list(self.seeds), list(self.kappas)
        config["model_config"] = dict(self.model_config)
        return config

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """Table 6.2's run (not resumable: ``resume`` is ignored)."""
        return _run_cube(self, progress)


def block_scores(z, states, *, block: int, s_blocks, baseline, seed: int, cube_columns: Sequence[int]) -> dict[str, Any]:
    """Corrected block R² scores (§6.7.2) and the object cross-contamination.

    Args:
        z: ``[N, K * block]`` latents; states: ``[N, d_s]``; s_blocks: factor column blocks.
        baseline: factor-block baselines (:func:`actlib.metrics.baseline_r2` with ``s_blocks``).
        cube_columns: indices of the cube factor blocks among ``s_blocks``.

    Returns:
        :func:`_score`'s dict with ``corrected["object_contamination"]``: the largest aligned
        corrected R² between the latent block matched to one cube and any *other* cube.
    """
    entry = _score(z, states, seed=seed, baseline=baseline, z_blocks=block, s_blocks=s_blocks)
    aligned = np.asarray(entry["corrected"]["r2_aligned"])
    cubes = list(cube_columns)
    entry["corrected"]["object_contamination"] = float(max(aligned[i, j] for i in cubes for j in cubes if i != j))
    return entry


def cube_batch(data, kappas):
    """NMS-ACF's training batch of a cube dataset: its segments of every length in ``kappas``
    (:func:`actlib.methods.nms_acf.segment_batch`), and the segments."""
    from actlib.envs.cube import concat_segments, segments
    from actlib.methods.nms_acf import segment_batch

    seg = concat_segments([segments(data, k) for k in kappas])
    return segment_batch(seg.obs, seg.actions, seg.next_obs, phase=seg.phase, kappa=seg.kappa,
                         mask=seg.action_mask), seg


class CubeProblem(NamedTuple):
    """A cube domain made ready for NMS-ACF (:func:`cube_problem`): its training segments, its
    scoring set, its factor blocks and baselines, and the segments its adapters are fitted on.

    Attributes:
        batch: the training segments (:func:`cube_batch`); method: the energy model (untrained).
        scoring: the collected data the blocks are scored on (``state [N, d_s]``, ``obs``).
        blocks: factor column blocks; baseline: their baselines b_j (Eq. 4.32 on blocks).
        signal_batch: ``n_signal`` training segments for the adapter's signals; phase_index: their
            phases relabelled ``0..P-1`` over ``present``, the phases seen; names: every phase's name.
        factor_blocks: the factor blocks' names (``effector``, ``cube0``, ...);
        phase_counts_train: transitions of each phase in the training data.
    """

    batch: dict[str, np.ndarray]
    method: Any
    scoring: Any
    blocks: list[list[int]]
    baseline: np.ndarray
    signal_batch: dict[str, np.ndarray]
    phase_index: np.ndarray
    present: np.ndarray
    names: tuple[str, ...]
    factor_blocks: tuple[str, ...]
    phase_counts_train: list[int]


def cube_problem(env_name: str, *, n_train: int, n_score: int, kappas: Sequence[int], n_signal: int,
                 data_seed: int, score_seed: int, model_config: Mapping[str, Any] = ()) -> CubeProblem:
    """Collect ``env_name``'s training data (seed ``data_seed``) and scoring data (``score_seed``:
    ``data_seed + 1`` for the reported set, ``data_seed + 2`` for a validation set) and set up the
    energy model and the adapter's signal segments."""
    from actlib.envs.cube import collect_cube, phase_names
    from actlib.methods.nms_acf import NMSACFConfig, nms_acf
    from actlib.metrics import baseline_r2

    train = collect_cube(env_name, n_train, seed=data_seed)
    scoring = collect_cube(env_name, n_score, seed=score_seed)
    batch, seg = cube_batch(train, kappas)
    names = phase_names(len(train.factor_blocks) - 1)
    blocks = [list(b) for b in train.factor_blocks.values()]
    config = NMSACFConfig(n_factors=len(blocks), block=3, action_dim=batch["action"].shape[-1],
                          max_steps=max(kappas), n_phases=len(names), **dict(model_config))
    chosen = np.sort(np.random.default_rng(data_seed).permutation(len(seg))[:n_signal])
    signal_batch = {k: v[chosen] for k, v in batch.items()}
    present = np.unique(signal_batch["phase"])
    return CubeProblem(batch=batch, method=nms_acf(config, batch["obs"].shape[1]), scoring=scoring, blocks=blocks,
                       baseline=baseline_r2(scoring.state, s_blocks=blocks, seed=data_seed),
                       signal_batch=signal_batch,
                       phase_index=np.searchsorted(present, signal_batch["phase"]).astype(np.int32),
                       present=present, names=tuple(names), factor_blocks=tuple(train.factor_blocks),
                       phase_counts_train=np.bincount(train.phase, minlength=len(names)).tolist())


def encoder_signals(problem: CubeProblem, params, *, seed: int, timing: dict[str, float] | None = None):
    """One trained energy model's encoder on ``problem``: its latents of the scoring set, their block
    scores (the "ACF" column) and the action-Jacobian / cross-Hessian signals of the adapter's
    segments. Returns ``(z, acf_row, signals)``; ``timing`` (if given) gains ``score`` and ``signals`` seconds."""
    import jax

    from actlib.methods.nms_acf import score_signals

    timing = {} if timing is None else timing
    start = time.perf_counter()
    z = np.asarray(problem.method.encode(params, problem.scoring.obs))
    acf_row = block_scores(z, problem.scoring.state, **_block_score_args(problem, seed))
    timing["score"] = timing.get("score", 0.0) + time.perf_counter() - start
    start = time.perf_counter()
    signals = score_signals(problem.method, params, problem.signal_batch)
    jax.block_until_ready(signals.cross_hessian)
    timing["signals"] = timing.get("signals", 0.0) + time.perf_counter() - start
    return z, acf_row, signals


def adapter_scores(problem: CubeProblem, z, signals, *, seed: int, adapter_steps: int, adapter_batch_size: int,
                   adapter_learning_rate: float, objective: str = "phase_nash", progress: bool = False,
                   timing: dict[str, float] | None = None) -> dict[str, Any]:
    """The phase-conditioned Nash adapter fitted on ``signals`` (:func:`encoder_signals`), applied to
    the latents ``z`` and block-scored (the "+ NMS-ACF" column); ``timing`` gains ``adapter`` and ``score``.

    ``objective``: how the phases' players are combined (:data:`actlib.methods.phase_nash.PHASE_OBJECTIVES`;
    Eq. 6.12's ``"phase_nash"`` is NMS-ACF's)."""
    from actlib.methods.phase_nash import PhaseNashConfig, phase_nash, stratify
    from actlib.train import fit

    timing = {} if timing is None else timing
    start = time.perf_counter()
    n_factors, d_a, n_signal = len(problem.blocks), problem.batch["action"].shape[-1], len(problem.phase_index)
    arrays, freq = stratify(signals, problem.phase_index, n_phases=len(problem.present), rows=n_signal, seed=seed)
    adapter = phase_nash(PhaseNashConfig(n_factors, d_a, len(problem.present), tuple(float(f) for f in freq), block=3,
                                         objective=objective))
    fitted = fit(adapter.loss, adapter.init, arrays, steps=adapter_steps, batch_size=min(adapter_batch_size, n_signal),
                 seed=seed, learning_rate=adapter_learning_rate, progress=progress, desc=f"phase Nash seed {seed}")
    timing["adapter"] = timing.get("adapter", 0.0) + time.perf_counter() - start
    start = time.perf_counter()
    row = {"phases": [problem.names[p] for p in problem.present], "phase_frequencies": [float(f) for f in freq],
           **block_scores(np.asarray(adapter.adapt(fitted.params, z)), problem.scoring.state,
                          **_block_score_args(problem, seed))}
    timing["score"] = timing.get("score", 0.0) + time.perf_counter() - start
    return row


def _block_score_args(problem: CubeProblem, seed: int) -> dict[str, Any]:
    return dict(block=3, s_blocks=problem.blocks, baseline=problem.baseline, seed=seed,
                cube_columns=list(range(1, len(problem.blocks))))


def score_cube_seed(problem: CubeProblem, params, *, seed: int, adapter_steps: int, adapter_batch_size: int,
                    adapter_learning_rate: float, progress: bool = False,
                    timing: dict[str, float] | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Block scores of one trained energy model's encoder ("ACF") and of the phase-conditioned Nash
    adapter fitted on its signals ("+ NMS-ACF"), on ``problem``'s scoring set.

    Returns ``(acf_row, nms_row)`` (:func:`block_scores` entries); ``timing`` (if given) gains the
    seconds spent in ``score``, ``signals`` and ``adapter``.
    """
    z, acf_row, signals = encoder_signals(problem, params, seed=seed, timing=timing)
    return acf_row, adapter_scores(problem, z, signals, seed=seed, adapter_steps=adapter_steps,
                                   adapter_batch_size=adapter_batch_size,
                                   adapter_learning_rate=adapter_learning_rate, progress=progress, timing=timing)


def train_cube(cell: CubeCell, progress: bool = False):
    """``cell``'s problem (:func:`cube_problem`, scored on seed ``data_seed + 1``) and its energy
    model trained for every seed at once. Returns ``(problem, fitted, timing)`` (:func:`actlib.train.fit`'s
    result; ``timing`` holds ``collect`` and ``train`` seconds)."""
    from actlib.train import fit

    start = time.perf_counter()
    problem = cube_problem(cell.env_name, n_train=cell.n_train, n_score=cell.n_eval, kappas=cell.kappas,
                           n_signal=cell.n_signal, data_seed=cell.data_seed, score_seed=cell.data_seed + 1,
                           model_config=dict(cell.model_config))
    timing = {"collect": time.perf_counter() - start}
    method = problem.method
    result = fit(method.loss, method.init, problem.batch, steps=cell.steps, batch_size=cell.batch_size, seeds=cell.seeds,
                 learning_rate=cell.learning_rate, progress=progress, desc=f"NMS-ACF energies on {cell.env_name}")
    timing["train"] = result.wall_time_s
    return problem, result, timing


def _run_cube(cell: CubeCell, progress: bool) -> dict[str, Any]:
    import jax

    problem, result, timing = train_cube(cell, progress)
    timing.update(signals=0.0, adapter=0.0, score=0.0)
    rows: dict[str, list[dict[str, Any]]] = {"acf": [], "nms_acf": []}
    for index, seed in enumerate(cell.seeds):
        params = jax.tree_util.tree_map(lambda x, i=index: x[i], result.params)
        acf_row, nms_row = score_cube_seed(problem, params, seed=seed, adapter_steps=cell.adapter_steps,
                                           adapter_batch_size=cell.adapter_batch_size,
                                           adapter_learning_rate=cell.adapter_learning_rate, progress=progress,
                                           timing=timing)
        rows["acf"].append({"seed": int(seed), **acf_row})
        rows["nms_acf"].append({"seed": int(seed), **nms_row, "final_loss": float(np.mean(result.losses[index, -50:]))})
    timing["total"] = sum(timing.values())
    keys = (*_KEYS, "object_contamination")
    methods = {k: {"per_seed": v, "summary": summarise([r["corrected"] for r in v], keys=keys)} for k, v in rows.items()}
    return {"domain": cell.env_name, "factor_blocks": list(problem.factor_blocks), "phase_names": list(problem.names),
            "phase_counts_train": problem.phase_counts_train,
            "baseline_r2": [float(b) for b in problem.baseline], "methods": methods,
            "summary": {f"{k}_{m}": methods[k]["summary"][m] for k in methods for m in keys},
            "timing_s": timing}


# ---------------------------------------------------------------------------------------------
# Reproduce protocol


def make_taxi_cell(mode: str, seeds=None) -> TaxiPhaseCell:
    """Table 6.1's run at the budget of ``mode``: ACF on Taxi for 3k steps on 20k transitions, then the adapters."""
    pretrain = make_cell("taxi", "acf", mode=mode, seeds=seeds, steps=3_000, n_train=20_000)
    return TaxiPhaseCell(pretrain=pretrain, adapter_steps=by_mode(500, 1_000, current=mode))


def make_tuned_taxi_cell() -> TaxiPhaseCell | None:
    """Table 6.1 from Chapter 3's tuned Taxi ACF (its search's pick, trained with the five tuned
    seeds at the search's budget, :func:`actlib.experiments.tuning.picked_cell`), with the full
    adapters; None while that search has not finished."""
    from actlib.experiments.chapter3 import TUNED_MODE, TUNED_SEEDS
    from actlib.experiments.tuning import picked_cell

    pretrain = picked_cell("acf", "taxi", TUNED_SEEDS, mode=TUNED_MODE)
    return None if pretrain is None else TaxiPhaseCell(pretrain=pretrain, adapter_steps=1_000)


def make_cube_cell(env_name: str, mode: str, seeds=None) -> CubeCell:
    """Table 6.2's run on ``env_name`` at the budget of ``mode`` (:func:`runs` documents the budgets)."""
    return CubeCell(env_name=env_name,
                    seeds=tuple(seeds) if seeds is not None else by_mode((0,), (0, 1, 2, 3, 4), current=mode),
                    n_train=by_mode(3_000, 15_000, current=mode), n_eval=by_mode(2_000, 3_000, current=mode),
                    kappas=by_mode((1, 5), (1, 5, 10), current=mode), steps=by_mode(300, 1_500, current=mode),
                    adapter_steps=by_mode(200, 500, current=mode), n_signal=by_mode(512, 2_048, current=mode))


#: The domains of :func:`runs`.
DOMAINS: tuple[str, ...] = ("taxi", "cube-double", "cube-triple")


def runs(mode: Mode | str | None = None, domains: Sequence[str] | None = None,
         methods: Sequence[str] | None = None) -> list[Run]:
    """Chapter 6's runs at the budget of ``mode`` (default: the current mode).

    ``methods``: ``"nms"`` selects the tables' cells (each runs all the methods of its table),
    ``"curve"`` the cube energies' learning curves and κ ablation
    (:mod:`actlib.experiments.nms_curves`, full mode only), ``"objectives"`` the cube adapters'
    objective control (:mod:`actlib.experiments.nms_objectives`, full mode only); None selects all. Quick mode: Taxi ACF
    3k steps and 1 seed (the same pretraining budget as Chapter 3's quick Taxi cell), 500 adapter
    steps; cube-double only, 3k collected steps, κ ∈ {1, 5}, 300 energy steps. Full mode (ours,
    sized to about an hour on the book's shared 2-core CPU): Taxi 3k ACF steps with two seeds
    (0, 1) and 1k adapter steps; cubes 15k transitions, κ ∈ {1, 5, 10}, 1.5k energy steps, 500
    adapter steps, the thesis's five seeds; Table 6.1 again from Chapter 3's tuned Taxi ACF with its five seeds
    (``ch6_taxi_nms_tuned``, once that search has finished); one curve per cube domain and κ set.
    """
    from actlib.config import mode as current_mode
    from actlib.experiments.nms_curves import curve_cells
    from actlib.experiments.nms_objectives import make_objectives_cell

    mode = check_mode(mode) if mode is not None else current_mode()
    chosen = set(methods) if methods is not None else set(PLAN_METHODS)
    if chosen - set(PLAN_METHODS):
        raise KeyError(f"Chapter 6's methods are {list(PLAN_METHODS)} (the tables' cells, the cube curves, the cube adapters' objectives); "
                       f"got {methods}")
    wanted = tuple(domains) if domains is not None else by_mode(("taxi", "cube-double"), DOMAINS, current=mode)
    unknown = set(wanted) - set(DOMAINS)
    if unknown:
        raise KeyError(f"unknown Chapter 6 domains {sorted(unknown)}; known: {DOMAINS}")
    out: list[Run] = []
    for domain in wanted if "nms" in chosen else ():
        if domain == "taxi":
            out.append(make_taxi_cell(mode, seeds=by_mode((0,), (0, 1), current=mode)))
            tuned = make_tuned_taxi_cell() if mode == "full" else None
            out += [tuned] if tuned is not None else []
        else:
            out.append(make_cube_cell(domain, mode))
    if "curve" in chosen and mode == "full":
        out += curve_cells(wanted)
    if "objectives" in chosen and mode == "full":
        out += [make_objectives_cell(d) for d in wanted if d != "taxi"]
    return out


#: The names ``--methods`` selects Chapter 6's runs by (:func:`runs`).
PLAN_METHODS = ("nms", "curve", "objectives")
PLAN = ChapterPlan("ch6", domains=DOMAINS, methods=PLAN_METHODS, runs=runs)


# ---------------------------------------------------------------------------------------------
# The phase toy of §6.5

#: Factors of the toy: an arm and two cubes (the coupling phase grasps cube 1).
TOY_FACTORS = ("arm", "cube1", "cube2")
_TOY_A = {0: np.eye(3), 1: np.array([[1.0, 0.0, 0.0], [0.8, 1.0, 0.0], [0.0, 0.0, 1.0]])}


def phase_toy_signals(n: int, rare_fraction: float, *, noise: float = 0.05, angle: float = 0.6,
                      leak: float = 0.2, seed: int = 0):
    """Exact temporal signals of a two-phase linear-Gaussian DBN seen through a linear mixing.

    Ground truth ``s = (arm, cube1, cube2)``; phase 0 ("free", frequency ``1 − rare_fraction``):
    ``s' = s + noise`` (no edge between factors); phase 1 ("grasp", rare): ``cube1' = cube1 +
    0.8 arm``, the coupling edge arm → cube1 exists only here. For ``E = −||s' − A_φ s||² / 2`` the
    cross-Hessian is ``∂²E/∂s'∂s = A_φ``. The representation to be adapted is ``z~ = M s`` with
    ``M`` rotating the two cubes by ``angle`` and leaking ``leak`` of the arm into them, so
    ``H~ = M^{-T} A_φ M^{-1}``. Each transition's ``A_φ`` gets iid Gaussian noise of std
    ``noise`` (a stand-in for the estimation error of a learned energy). The action signal is
    zero (one silent column): the demo isolates the temporal players.

    Returns:
        ``(signals, phase [n], M [3, 3])`` with ``signals`` a
        :class:`actlib.methods.nash_acf.SparsitySignals`.
    """
    from actlib.methods.nash_acf import SparsitySignals

    if not 0.0 < rare_fraction < 1.0:
        raise ValueError(f"rare_fraction must lie in (0, 1); got {rare_fraction}")
    rng = np.random.default_rng(seed)
    phase = (rng.random(n) < rare_fraction).astype(np.int32)
    phase[:2] = (0, 1)  # both phases occur
    c, s = np.cos(angle), np.sin(angle)
    mixing = np.array([[1.0, 0.0, 0.0], [leak, c, -s], [leak / 2, s, c]])
    inverse = np.linalg.inv(mixing)
    a = np.stack([_TOY_A[int(p)] for p in phase]) + noise * rng.normal(size=(n, 3, 3))
    hessian = np.einsum("ji,njk,kl->nil", inverse, a, inverse)
    z = rng.normal(size=(n, 3)) @ mixing.T
    zeros = np.zeros((n, 1, 3))
    f32 = np.float32
    return SparsitySignals(z.astype(f32), z.astype(f32), hessian.astype(f32), zeros.astype(f32)), phase, mixing


def _linear_r2(transform: np.ndarray) -> np.ndarray:
    """R²[i, j] of latent i from factor j for ``z = T s`` with independent unit-variance ``s``."""
    power = np.square(transform)
    return power / power.sum(1, keepdims=True)


def run_phase_toy(rare_fraction: float, *, objectives: Sequence[str] | None = None, n: int = 4_096, steps: int = 600,
                  batch_size: int = 128, learning_rate: float = 3e-3, seed: int = 0, **signal_kwargs) -> dict[str, Any]:
    """Train a linear adapter with each objective of :data:`actlib.methods.phase_nash.PHASE_OBJECTIVES`.

    Returns, per objective: the players' utilities per phase after training (``[|Φ|, K]`` for
    ``row`` and ``col``), the smallest gain ``d_f − ℓ`` among the rare phase's players (how close
    the worst-off rare player is to its disagreement point), the exact R² matrix of the adapted
    latents against the true factors, and the cube–cube contamination
    ``max(R²[cube1, cube2], R²[cube2, cube1])``; plus ``"truth"``, the same quantities at the
    ground-truth adapter ``M^{-1}``.
    """
    import jax.numpy as jnp

    from actlib.methods.nash_acf import pull_back
    from actlib.methods.phase_nash import (
        PHASE_OBJECTIVES,
        PhaseNashConfig,
        phase_nash,
        phase_utilities,
        stratify,
    )
    from actlib.train import fit

    signals, phase, mixing = phase_toy_signals(n, rare_fraction, seed=seed, **signal_kwargs)
    arrays, freq = stratify(signals, phase, n_phases=2, rows=n, seed=seed)
    weights = tuple(float(f) for f in freq)
    probe = {k: v[:1024] for k, v in arrays.items()}
    out: dict[str, Any] = {"rare_fraction": float(freq[1]), "objectives": {}}

    def describe(utilities, transform):
        row, col = np.asarray(utilities["row"]), np.asarray(utilities["col"])
        r2 = _linear_r2(transform)
        return {"row": row.tolist(), "col": col.tolist(),
                "rare_min_gain": float(3.0 - max(row[1].max(), col[1].max())),
                "free_mean_ell": float((row[0].mean() + col[0].mean()) / 2),
                "r2": r2.tolist(), "cube_contamination": float(max(r2[1, 2], r2[2, 1])),
                "arm_contamination": float(max(r2[1:, 0].max(), r2[0, 1:].max()))}

    for objective in objectives or PHASE_OBJECTIVES:
        method = phase_nash(PhaseNashConfig(3, 1, 2, weights, objective=objective, players="temporal"))
        start = time.perf_counter()
        fitted = fit(method.loss, method.init, arrays, steps=steps, batch_size=batch_size, seed=seed,
                     learning_rate=learning_rate, progress=False)
        adapter_matrix = np.asarray(method.adapt(fitted.params, jnp.eye(3))).T          # z = W z~
        out["objectives"][objective] = {**describe(method.utilities(fitted.params, probe), adapter_matrix @ mixing),
                                        "seconds": time.perf_counter() - start}
    # the ground-truth adapter W = M^{-1}: its constant Jacobian pulls the signals back to A_φ + noise
    jac = np.broadcast_to(np.linalg.inv(mixing).astype(np.float32), probe["cross_hessian"].shape)
    hessian, delta = pull_back(jac, jac, probe["cross_hessian"], probe["score_difference"])
    out["truth"] = describe(phase_utilities(hessian, delta), np.eye(3))
    return out
