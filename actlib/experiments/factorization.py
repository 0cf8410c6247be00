"""Chapter 3's factorization experiments (§3.3): train a method on a domain, score its latents.

A :class:`FactorizationCell` names a domain, a method, the seeds and the budgets. :func:`run_cell`
collects the domain's data once (training set and a separate evaluation set, both with uniform
random actions), trains every seed at once with :func:`actlib.train.fit` (``jax.vmap`` over seeds),
encodes the evaluation set, and scores each seed's latents as in §3.3:

* the R² matrix of the MLP regressor (``actlib.metrics.r2_matrix``, default settings),
  Hungarian-aligned; its mean diagonal, the Chapter 3 off-diagonal score and the max
  off-diagonal (Table 3.2);
* modularity and compactness of the same matrix (Table 3.1).

The same cells run Chapter 4's baselines on the toy DBN domains (:data:`TOY_DBN_DOMAINS`), scored
with the baseline-corrected R² of Eq. 4.32 as well (:func:`score_latents` with ``baseline=``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from actlib.config import Mode, by_mode, check_mode
from actlib.envs import DBN_ENV_NAMES, describe
from actlib.experiments.protocol import Run
from actlib.training_state import TrainingState, training_state_dir

__all__ = ["DOMAINS", "TOY_DBN_DOMAINS", "METHODS", "ACF_ABLATIONS", "FactorizationCell", "TrainedCell", "make_cell", "cell_data",
           "train_cell", "training_subset", "training_state", "score_latents", "score_cell", "run_cell", "summarise", "chapter_of",
           "n_factors"]

#: Domains of §3.3 (Table 3.2) and their number of ground-truth factors K (also the latent
#: size), as each environment describes itself (:func:`actlib.envs.describe`).
DOMAINS: dict[str, int] = {name: describe(name).n_factors for name in ("grid2d", "fourrooms", "taxi", "doorkey")}
#: The toy DBN domains of §4.6.2 (:mod:`actlib.envs.toy_dbn`), K = 4 each.
TOY_DBN_DOMAINS: dict[str, int] = {name: describe(name).n_factors for name in DBN_ENV_NAMES}


def n_factors(domain: str) -> int:
    """K of ``domain``: any environment :func:`actlib.envs.make` knows, including ones added with
    :func:`actlib.envs.register` (KeyError naming the known ones otherwise)."""
    return describe(domain).n_factors


def chapter_of(domain: str) -> str:
    """``"ch4"`` for the toy DBN domains, ``"ch3"`` otherwise (the prefix of result names)."""
    return "ch4" if domain in TOY_DBN_DOMAINS else "ch3"


def _acf(n_factors: int, n_actions: int, obs_shape, *, input_mean=None, **kwargs):
    from actlib.methods.acf import ACFConfig, acf

    return acf(ACFConfig(n_factors=n_factors, n_actions=n_actions, **kwargs), obs_shape,
               input_mean=input_mean)


def _baseline(module_name: str, config_name: str, constructor_name: str):
    """Constructor of a baseline of ``actlib.methods``, with the same signature as :func:`_acf`."""

    def build(n_factors: int, n_actions: int, obs_shape, *, input_mean=None, **kwargs):
        import importlib

        module = importlib.import_module(f"actlib.methods.{module_name}")
        config = getattr(module, config_name)(n_factors=n_factors, n_actions=n_actions, **kwargs)
        return getattr(module, constructor_name)(config, obs_shape, input_mean=input_mean)

    return build


#: Method constructors ``(n_factors, n_actions, obs_shape, *, input_mean, **config) -> method``;
#: ``input_mean`` is the mean training observation, subtracted by every method's encoder.
METHODS: dict[str, Callable[..., Any]] = {
    "acf": _acf,
    "gcl": _baseline("gcl", "GCLConfig", "gcl"),
    "markov": _baseline("markov", "MarkovConfig", "markov"),
    "dms": _baseline("dms", "DMSConfig", "dms"),
    "vae": _baseline("vae", "VAEConfig", "vae"),
}


@dataclasses.dataclass(frozen=True)
class FactorizationCell(Run):
    """One cell of Tables 3.1-3.2: a method trained on a domain with several seeds (a :class:`Run`).

    Attributes:
        domain: a key of :data:`DOMAINS`.
        method: a key of :data:`METHODS`.
        seeds: training seeds (the data are the same for every seed).
        n_train: training transitions; n_eval: evaluation transitions (scored by the R² metric).
        steps, batch_size, learning_rate: optimisation budget.
        method_config: extra settings of the method's ``Config`` (as sorted key-value pairs).
        data_seed: seed of the data collection (evaluation data use ``data_seed + 1``).
        ablation: name of an ACF ablation of Table 3.3 (a key of :data:`ACF_ABLATIONS`, whose
            settings are in ``method_config``), or ``""`` for none.
        checkpoint: also return the first seed's trained parameters (under ``"checkpoint"`` in
            :func:`run_cell`'s values), which ``reproduce`` stores as ``data/checkpoints/<name>.npz``
            for the traversals of Figs. 3.3-3.4; such a cell is named ``<name>_checkpoint``.
        tuned: the random search whose best configuration the cell trains
            (:func:`actlib.experiments.tuning.tuned_cell`, e.g. ``"ch3_taxi_acf_quick"``); such a
            cell is named ``<name>_tuned``. ``""``: the untuned defaults.
        budget: where a tuned cell's ``steps`` come from when not from its search:
            ``"plateau"``, the plateau of the pick's validation learning curve
            (:func:`actlib.experiments.learning_curves.plateau_cell`); such a cell is named
            ``<name>_tuned_plateau``. ``""``: the search's (or the mode's) budget.
        selection: how a tuned cell's settings were picked when not by the search's one-seed
            validation score: ``"reranked"``, by the mean over three training seeds of the search's
            best trials and the defaults (:mod:`actlib.experiments.rerank`); such a cell is named
            ``<name>_tuned[_<budget>]_reranked``. ``""``: the search's own pick.
        generator: which generator of the toy DBN domains makes the data
            (:data:`actlib.envs.toy_dbn.GENERATORS`, through :func:`actlib.envs.collect.collect_domain`;
            toy domains only). The default ``"current"`` keeps the config (and hash) as before the
            option existed; another is named ``<name>_<generator>``.
    """

    domain: str
    method: str
    seeds: tuple[int, ...]
    n_train: int
    n_eval: int
    steps: int
    batch_size: int = 128
    learning_rate: float = 1e-3
    method_config: tuple[tuple[str, Any], ...] = ()
    data_seed: int = 0
    ablation: str = ""
    checkpoint: bool = False
    tuned: str = ""
    budget: str = ""
    selection: str = ""
    generator: str = "current"

    def __post_init__(self):
        try:
            n_factors(self.domain)
        except KeyError as unknown:
            raise KeyError(f"unknown domain {self.domain!r}: {unknown.args[0]}") from None
        if self.method not in METHODS:
            raise KeyError(f"unknown method {self.method!r}; known: {sorted(METHODS)}")
        if not self.seeds:
            raise ValueError("a cell needs at least one seed")
        if self.ablation and (self.method != "acf" or self.ablation not in ACF_ABLATIONS):
            raise KeyError(f"unknown ablation {self.ablation!r} for method {self.method!r}; ACF ablations: "
                           f"{sorted(ACF_ABLATIONS)}")
        if self.budget not in ("", "plateau") or (self.budget and not self.tuned):
            raise ValueError(f"budget must be '' or 'plateau' (of a tuned cell); got {self.budget!r}"
                             + ("" if self.tuned else " on an untuned cell"))
        if self.selection not in ("", "reranked") or (self.selection and not self.tuned):
            raise ValueError(f"selection must be '' or 'reranked' (of a tuned cell); got {self.selection!r}"
                             + ("" if self.tuned else " on an untuned cell"))
        from actlib.envs.toy_dbn import check_generator

        if check_generator(self.generator) != "current" and self.domain not in TOY_DBN_DOMAINS:
            raise ValueError(f"generator {self.generator!r} exists for the toy DBN domains only; "
                             f"got domain {self.domain!r}")

    @property
    def name(self) -> str:
        """Result name: ``ch3_<domain>_<method>[_<ablation>][_checkpoint][_tuned[_<budget>][_<selection>]]``
        (``ch4_`` for the toy DBN domains, ``_<generator>`` off the current generator)."""
        suffix = (f"_{self.ablation}" if self.ablation else "") + ("_checkpoint" if self.checkpoint else "") + (
            "_tuned" if self.tuned else "") + (f"_{self.budget}" if self.budget else "") + (
            f"_{self.selection}" if self.selection else "") + (
            "" if self.generator == "current" else f"_{self.generator}")
        return f"{chapter_of(self.domain)}_{self.domain}_{self.method}{suffix}"

    def as_config(self) -> dict[str, Any]:
        config = dataclasses.asdict(self)
        config["seeds"] = list(self.seeds)
        config["method_config"] = dict(self.method_config)
        # Cells without an ablation, a checkpoint, tuning or another generator keep the hashes they
        # had before those existed.
        for key in ("ablation", "checkpoint", "tuned", "budget", "selection"):
            if not config[key]:
                del config[key]
        if config["generator"] == "current":
            del config["generator"]
        return config

    def training_state(self) -> TrainingState:
        """Where a full-mode run saves its training (:func:`training_state`)."""
        return training_state(self)

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """:func:`run_cell`."""
        return run_cell(self, progress=progress, resume=resume)


#: The ACF ablations of Table 3.3 (§3.3.1): name -> ACFConfig settings changed from the full method.
#: "factored_markov" keeps ACF's factored energies but trains them with the forward and inverse
#: losses of Markov state abstractions only (no ratio classifiers, no policy head or correction).
ACF_ABLATIONS: dict[str, dict[str, Any]] = {
    "factored_markov": {"lambda_align": 0.0, "lambda_pi": 0.0, "policy_correction": False},
    "no_forward": {"lambda_fwd": 0.0},
    "no_inverse": {"lambda_inv": 0.0},
    "no_policy": {"policy_correction": False, "lambda_pi": 0.0},
    "no_ratio": {"lambda_align": 0.0},
}

#: Settings that differ from a method's defaults, per method (shared by all domains).
_METHOD_DEFAULTS: dict[str, dict[str, Any]] = {"acf": {"n_negatives": 32}}


def make_cell(domain: str, method: str, *, mode: Mode | None = None, seeds: Sequence[int] | None = None,
              ablation: str = "", **overrides) -> FactorizationCell:
    """The cell for ``domain`` x ``method`` at the budget of ``mode`` (default: the current mode).

    Quick mode: 20k training transitions, 3k training steps, one seed. Full mode: 100k transitions,
    20k steps, the thesis's five seeds; on the toy DBN domains (16-d observations, K = 4) full mode
    uses 50k transitions and 5k steps.
    """
    from actlib.config import seeds as mode_seeds

    current = check_mode(mode) if mode is not None else None
    toy = domain in TOY_DBN_DOMAINS
    budget = {
        "seeds": tuple(seeds) if seeds is not None else mode_seeds(current=current),
        "n_train": by_mode(20_000, 50_000 if toy else 100_000, current=current),
        "n_eval": 5_000,
        "steps": by_mode(3_000, 5_000 if toy else 20_000, current=current),
        "method_config": tuple(sorted({**_METHOD_DEFAULTS.get(method, {}),
                                       **ACF_ABLATIONS.get(ablation, {})}.items())),
        "ablation": ablation,
    }
    given = overrides.pop("method_config", {})
    budget.update(overrides)
    # method_config overrides go on top of the defaults: {"lambda_align": 0} keeps n_negatives=32
    budget["method_config"] = tuple(sorted({**dict(budget["method_config"]), **dict(given)}.items()))
    return FactorizationCell(domain=domain, method=method, **budget)


def _flat(x: np.ndarray) -> np.ndarray:
    return x.reshape(len(x), -1)


class TrainedCell(NamedTuple):
    """What :func:`train_cell` returns: the method, per-seed parameters and the data used."""

    cell: FactorizationCell
    method: Any
    params: Any          # pytree with a leading seed axis
    evaluation: Any      # actlib.data.Transitions, the held-out data the metrics score
    losses: np.ndarray   # [seeds, steps]
    collect_s: float
    train_s: float
    train_subset: Any = None  # Transitions: a random subset of the training data, if kept
    resumed_from: int = 0     # the step training resumed from (0: trained in one sitting)
    execution: dict[str, str] | None = None  # fit's loop and seed_batching (training_execution)

    def seed_params(self, index: int):
        """Parameters of the ``index``-th seed."""
        import jax

        return jax.tree_util.tree_map(lambda x: x[index], self.params)

    def encode(self, index: int, obs=None) -> np.ndarray:
        """Latents of seed ``index`` for ``obs`` (default: the evaluation observations)."""
        return np.asarray(self.method.encode(self.seed_params(index),
                                             self.evaluation.obs if obs is None else obs))


def training_state(cell: FactorizationCell) -> TrainingState:
    """The file where :func:`train_cell` saves ``cell``'s training between sittings (``resume=True``):
    ``$ACTLIB_CACHE/training/<name>-<config hash>.npz``, tagged with the same, so a changed config
    never resumes an old run."""
    tag = f"{cell.name}-{cell.config_hash}"
    return TrainingState(training_state_dir() / f"{tag}.npz", tag=tag)


def training_execution(method, obs_shape) -> dict[str, str]:
    """How :func:`actlib.train.fit` runs ``method`` on observations of ``obs_shape``: its
    ``loop`` and ``seed_batching`` arguments, chosen per backend (the same steps and keys either
    way, so the result changes only by rounding; see the README's benchmarks).

    On XLA's CPU backend: ``loop="python"`` for a method with a convolution, a CNN decoder (VAE,
    DMS on pixels) or a CNN encoder (``encoder="cnn"``): convolutions ran far slower inside a
    ``lax.scan`` body than as one jitted call per step (jax-ml/jax#12868; transposed convolutions
    2.5x; ACF with a 32-32-64 CNN encoder on DoorKey about 14x, 15 s against 1.1 s a step), and
    ``seed_batching="sequential"``, since the batched convolutions of a ``vmap`` over seeds ran
    1.4-1.7x slower than the seeds one after another. On an accelerator: ``"scan"`` and ``"vmap"``,
    which keep it busy.
    """
    import jax

    from actlib.nn.decoders import decoder_kind

    if jax.default_backend() != "cpu":
        return {"loop": "scan", "seed_batching": "vmap"}
    kind = getattr(method.config, "decoder", None)
    cnn_decoder = kind is not None and decoder_kind(obs_shape, kind) == "cnn"
    cnn_encoder = getattr(method.config, "encoder", "mlp") == "cnn"
    return {"loop": "python" if cnn_decoder or cnn_encoder else "scan", "seed_batching": "sequential"}


def cell_data(cell: FactorizationCell, n: int, *, seed: int, domain_overrides: Sequence[tuple[str, float]] = ()):
    """``n`` uniform-policy transitions of ``cell``'s domain collected with ``seed``: from the
    cell's generator on a toy DBN domain (:func:`actlib.envs.collect.collect_domain`, whose
    ``domain_overrides`` change the domain's parameters), else :func:`actlib.envs.collect`."""
    from actlib.envs import collect
    from actlib.envs.collect import collect_domain

    if cell.domain in TOY_DBN_DOMAINS:
        return collect_domain(cell.domain, n, seed=seed, generator=cell.generator, **dict(domain_overrides))
    if domain_overrides:
        raise ValueError(f"domain_overrides exist for the toy DBN domains only; got domain {cell.domain!r}")
    return collect(cell.domain, n, seed=seed)


def training_subset(train, n: int, *, seed: int):
    """``n`` of the transitions ``train`` drawn without replacement with ``seed``, in their order
    (the transitions where Nash-ACF computes its frozen signals)."""
    chosen = np.random.default_rng(seed).permutation(len(train))[:n]
    return train.take(np.sort(chosen))


def train_cell(cell: FactorizationCell, *, progress: bool = True, keep_train: int = 0,
               resume: bool = False, domain_overrides: Sequence[tuple[str, float]] = ()) -> TrainedCell:
    """Collect the cell's data (:func:`cell_data`) and train all its seeds (in one ``vmap`` on an
    accelerator, one after another on CPU: :func:`training_execution`).

    ``keep_train``: keep this many training transitions (a random subset drawn with
    ``data_seed``) in :attr:`TrainedCell.train_subset`, e.g. for Nash-ACF's second phase.
    ``resume``: save the training every two minutes to :func:`training_state` and continue from
    what is saved there (the caller removes the file once the cell's result is stored).
    ``domain_overrides``: parameters of a toy DBN domain changed from its generator's (Nash-ACF's
    single-ingredient ablations).
    """
    from actlib.train import fit

    start = time.perf_counter()
    train = cell_data(cell, cell.n_train, seed=cell.data_seed, domain_overrides=domain_overrides)
    evaluation = cell_data(cell, cell.n_eval, seed=cell.data_seed + 1, domain_overrides=domain_overrides)
    n_actions = int(max(train.action.max(), evaluation.action.max())) + 1
    collect_s = time.perf_counter() - start
    from actlib.methods.acf import observation_mean

    method = METHODS[cell.method](n_factors(cell.domain), n_actions, train.obs.shape[1:],
                                  input_mean=observation_mean(train.obs), **dict(cell.method_config))
    data = {"obs": train.obs, "action": train.action, "next_obs": train.next_obs}
    execution = training_execution(method, train.obs.shape[1:])
    result = fit(method.loss, method.init, data, steps=cell.steps, batch_size=cell.batch_size,
                 seeds=cell.seeds, learning_rate=cell.learning_rate, progress=progress,
                 desc=f"{cell.method} on {cell.domain}", state=training_state(cell) if resume else None,
                 **execution)
    subset = training_subset(train, keep_train, seed=cell.data_seed) if keep_train else None
    return TrainedCell(cell, method, result.params, evaluation, result.losses, collect_s,
                       result.wall_time_s, subset, result.resumed_from, execution)


def score_latents(z, states, *, seed: int, baseline=None) -> dict[str, Any]:
    """Scores of one representation (§3.3, and Eq. 4.32 when ``baseline`` is given).

    Args:
        z: latents ``[N, K]``; states: ground-truth factors ``[N, K_s]``.
        seed: seed of the R² regressor's split and initialisation.
        baseline: optional ``b`` of :func:`actlib.metrics.baseline_r2` (``[K_s]``); adds a
            ``"corrected"`` entry with the corrected matrix and its scores (d̄, ō, o_max of §4.6.1
            are its ``diag``, ``off_mean``, ``off_max``).

    Returns:
        JSON-ready dict: the R² matrix, its aligned form and permutation, ``diag``, ``off_ch3``,
        ``off_mean``, ``off_max``, modularity and compactness.
    """
    from actlib.metrics import (
        compactness,
        corrected_r2,
        factorization_scores,
        hungarian_align,
        modularity,
        r2_matrix,
    )

    R = r2_matrix(z, states, seed=seed)
    aligned, perm = hungarian_align(R)
    entry = {"r2": R.tolist(), "r2_aligned": aligned.tolist(), "perm": [int(p) for p in perm],
             **{k: float(v) for k, v in factorization_scores(R).items()},
             "modularity": float(modularity(R)), "compactness": float(compactness(R))}
    if baseline is not None:
        corrected = corrected_r2(R, baseline=baseline)
        entry["corrected"] = {"r2": corrected.tolist(),
                              **{k: float(v) for k, v in factorization_scores(corrected).items()}}
    return entry


def score_cell(trained: TrainedCell, *, baseline=None) -> dict[str, Any]:
    """Score every seed of a trained cell (§3.3); JSON-ready values, per seed and summarised.

    With ``baseline`` (:func:`actlib.metrics.baseline_r2` of the evaluation states), each seed
    also gets the corrected scores of Eq. 4.32 and the result a ``"summary_corrected"``.
    """
    start = time.perf_counter()
    cell = trained.cell
    per_seed = []
    for index, seed in enumerate(cell.seeds):
        entry = score_latents(trained.encode(index), trained.evaluation.state, seed=seed, baseline=baseline)
        per_seed.append({"seed": int(seed), **entry,
                         "final_loss": float(np.mean(trained.losses[index, -100:]))})
    score_s = time.perf_counter() - start
    result = {
        "domain": cell.domain, "method": cell.method, "per_seed": per_seed,
        "summary": summarise(per_seed),
        "timing_s": {"collect": trained.collect_s, "train": trained.train_s, "score": score_s,
                     "steps_per_s": cell.steps / trained.train_s,
                     "transitions_per_s": cell.steps * cell.batch_size * len(cell.seeds) / trained.train_s,
                     "total": trained.collect_s + trained.train_s + score_s},
    }
    if trained.execution:
        result["execution"] = dict(trained.execution)
    if trained.resumed_from:  # trained over several sittings; train_s counts all of them
        result["resumed_from_step"] = trained.resumed_from
    if baseline is not None:
        result["baseline_r2"] = [float(b) for b in baseline]
        result["summary_corrected"] = summarise([row["corrected"] for row in per_seed],
                                                keys=("diag", "off_mean", "off_max"))
    return result


def run_cell(cell: FactorizationCell, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
    """Train and score ``cell`` (:func:`train_cell`, with ``resume``, then :func:`score_cell`).

    Toy DBN cells (Chapter 4) are also scored with the corrected R² of Eq. 4.32. A checkpoint cell
    adds ``"checkpoint"``: the first seed's parameters (a pytree of arrays, not JSON), which the
    caller stores with :func:`actlib.results.save_checkpoint`.
    """
    trained = train_cell(cell, progress=progress, resume=resume)
    baseline = None
    if cell.domain in TOY_DBN_DOMAINS:
        from actlib.metrics import baseline_r2

        baseline = baseline_r2(trained.evaluation.state, seed=cell.data_seed)
    values = score_cell(trained, baseline=baseline)
    if cell.checkpoint:
        import jax

        values["n_actions"] = int(trained.method.config.n_actions)
        values["checkpoint"] = {"params": jax.tree_util.tree_map(np.asarray, trained.seed_params(0)),
                                "input_mean": np.asarray(trained.method.model.input_mean, np.float32)}
    return values


def load_trained_checkpoint(cell: FactorizationCell) -> TrainedCell:
    """The stored checkpoint of ``cell`` as a one-seed :class:`TrainedCell`, no training needed.

    The evaluation data are collected again (deterministic, and cached); the training data are not
    needed, since the checkpoint stores the observation mean the encoder subtracts and the number
    of actions. Raises ``FileNotFoundError`` naming the command that makes the checkpoint, and
    ``ValueError`` when the stored one was made with a different configuration.
    """
    import jax

    from actlib.results import load_checkpoint

    if not cell.checkpoint:
        raise ValueError(f"cell {cell.name!r} is not a checkpoint cell (make_cell(..., checkpoint=True))")
    hint = (f"python -m actlib.reproduce {chapter_of(cell.domain)} --mode full --domains {cell.domain} "
            f"--methods checkpoint")
    start = time.perf_counter()
    evaluation = cell_data(cell, cell.n_eval, seed=cell.data_seed + 1)
    collect_s = time.perf_counter() - start

    def build(meta):
        if meta["config"].get("config_hash") != cell.config_hash:
            raise ValueError(f"checkpoint {cell.name!r} was made with another configuration "
                             f"(hash {meta['config'].get('config_hash')}, the cell's is {cell.config_hash}); "
                             f"regenerate it with: {hint}")
        n_actions, obs_shape = int(meta["config"]["n_actions"]), evaluation.obs.shape[1:]
        method = METHODS[cell.method](n_factors(cell.domain), n_actions, obs_shape,
                                      **dict(cell.method_config))
        mean = jax.ShapeDtypeStruct((int(np.prod(obs_shape)),), np.float32)
        # shapes and dtypes only: running init op by op compiled ~90 small programs (~35 s on Taxi)
        return {"params": jax.eval_shape(method.init, jax.random.key(0)), "input_mean": mean}

    stored, meta = load_checkpoint(cell.name, build, regenerate_hint=hint)
    method = METHODS[cell.method](n_factors(cell.domain), int(meta["config"]["n_actions"]),
                                  evaluation.obs.shape[1:], input_mean=stored["input_mean"],
                                  **dict(cell.method_config))
    params = jax.tree_util.tree_map(lambda x: x[None], stored["params"])  # a leading seed axis of 1
    one_seed = dataclasses.replace(cell, seeds=cell.seeds[:1])
    return TrainedCell(one_seed, method, params, evaluation, np.zeros((1, 0)), collect_s, 0.0)


_SCORE_KEYS = ("diag", "off_ch3", "off_mean", "off_max", "modularity", "compactness")


def summarise(per_seed: Sequence[dict[str, Any]], keys: Sequence[str] = _SCORE_KEYS) -> dict[str, list[float]]:
    """Mean and Student-t 95% CI half-width over seeds of each scalar score in ``keys``."""
    from actlib.metrics import mean_ci95

    out = {}
    for key in keys:
        mean, half = mean_ci95(np.array([row[key] for row in per_seed], dtype=float))
        out[key] = [float(mean), None if not np.isfinite(half) else float(half)]
    return out

