"""Chapter 4's Nash-ACF experiments (§4.6): pretrain ACF, bargain over an adapter, score both.

A :class:`NashCell` pairs one ACF pretraining cell (:class:`~actlib.experiments.factorization.FactorizationCell`,
method ``"acf"``) with the adapter phase of Algorithm 2 for one or more *variants*
(:data:`VARIANTS`: Nash or weighted-sum objective, with action and temporal players, action only,
or temporal only). :func:`run_nash_cell`

1. trains ACF on the domain for every seed at once (phase 1);
2. per seed, computes the frozen energies' cross-Hessians and score differences at
   ``n_signal`` training transitions (:func:`actlib.methods.nash_acf.sparsity_signals`);
3. per variant, trains a bijective adapter from the identity on those signals (phase 2);
4. scores the ACF latents ("before") and every adapted representation ("after") on held-out data
   with the corrected R² of Eq. 4.32 (d̄, ō, o_max of §4.6.1), and records the players' mean
   Hoyer utilities before and after.

All variants of a seed share the same pretrained ACF, so their differences are due to the
adapter's objective alone.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from actlib.config import Mode, by_mode, check_mode
from actlib.experiments.factorization import (
    TOY_DBN_DOMAINS,
    FactorizationCell,
    TrainedCell,
    make_cell,
    score_latents,
    summarise,
    train_cell,
)
from actlib.experiments.protocol import ChapterPlan, Run

__all__ = ["VARIANTS", "ADAPTER_FIELDS", "NashCell", "train_adapter", "make_nash_cell", "run_nash_cell", "TABLE_4_3_DOMAINS", "BASELINES",
           "TABLE_4_1_GENERATOR", "TUNED_SEEDS", "TUNED_MODE", "TUNED_VARIANTS", "table_cell", "tuned_table_cell",
           "plateau_table_cell", "reranked_table_cell", "runs", "PLAN"]

#: Adapter variants of Tables 4.1-4.2: name -> (objective, players).
VARIANTS: dict[str, tuple[str, str]] = {
    "nash_at": ("nash", "action+temporal"),
    "nash_a": ("nash", "action"),
    "nash_t": ("nash", "temporal"),
    "ws_at": ("weighted_sum", "action+temporal"),
    "ws_a": ("weighted_sum", "action"),
    "ws_t": ("weighted_sum", "temporal"),
}
_SUMMARY_KEYS = ("diag", "off_mean", "off_max")
#: Adapter settings a variant may set apart from the cell's (:attr:`NashCell.variant_settings`).
ADAPTER_FIELDS = ("adapter_learning_rate", "adapter_layers", "factor_disagreement", "action_weight")


@dataclasses.dataclass(frozen=True)
class NashCell(Run):
    """ACF pretraining plus the adapter phase of Algorithm 2 for some variants (a :class:`Run`).

    Attributes:
        pretrain: the ACF cell of phase 1 (its domain, seeds, data and budget).
        variants: keys of :data:`VARIANTS` to train.
        adapter_steps, adapter_batch_size, adapter_learning_rate: phase 2 budget (AdamW).
        adapter_layers, adapter_hidden: the coupling adapter's size (:class:`actlib.nn.CouplingAdapter`).
            The default 0 is the invertible linear (LU) adapter, cheaper to train than coupling
            layers.
        n_signal: training transitions at which the frozen signals are computed.
        generator: which generator of the toy DBN domains makes the data
            (:data:`actlib.envs.toy_dbn.GENERATORS`). The default ``"current"`` is the environment
            ``dbn_<name>`` and keeps the cell's config (and hash) as it was before the option existed;
            ``"reference"`` collects :class:`actlib.envs.toy_dbn.ReferenceToyDBN` instead (toy
            domains only) and enters the config.
        domain_overrides: ``(name, value)`` pairs of domain parameters changed from the generator's
            values (the environment's keyword arguments, e.g. ``(("sigma", 0.01),)`` for
            :class:`actlib.envs.toy_dbn.ToyDBN`); the default ``()`` keeps the config (and hash).
        factor_disagreement: the factor players' ``d_f`` (:data:`actlib.methods.nash_acf.FACTOR_DISAGREEMENTS`);
            the default ``"K"`` keeps the config (and hash) as before the option existed.
        variant_settings: ``(variant, ((field, value), ...))`` pairs: per variant, adapter settings
            of :data:`ADAPTER_FIELDS` that replace the cell's (a tuned cell's searched picks,
            :mod:`actlib.experiments.nash_tuning`); ``action_weight`` is the weighted sum's ``w``
            (:class:`actlib.methods.nash_acf.NashACFConfig`). The default ``()`` keeps the config.
        tuned: the adapter searches whose picks ``variant_settings`` hold (their common study
            prefix, e.g. ``"ch4_dbn_diagonal_nash_reference_quick"``); such a cell is named
            ``ch4_<domain>_nash_tuned[_<generator>]``. ``""``: untuned.
    """

    pretrain: FactorizationCell
    variants: tuple[str, ...] = tuple(VARIANTS)
    adapter_steps: int = 2_000
    adapter_batch_size: int = 256
    adapter_learning_rate: float = 3e-3
    adapter_layers: int = 0
    adapter_hidden: int = 64
    n_signal: int = 8_192
    generator: str = "current"
    factor_disagreement: str = "K"
    domain_overrides: tuple[tuple[str, float], ...] = ()
    variant_settings: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    tuned: str = ""

    def __post_init__(self):
        if self.pretrain.method != "acf":
            raise ValueError(f"Nash-ACF pretrains with ACF; got a {self.pretrain.method!r} cell")
        from actlib.envs.toy_dbn import check_generator
        from actlib.methods.nash_acf import FACTOR_DISAGREEMENTS

        check_generator(self.generator)
        if self.factor_disagreement not in FACTOR_DISAGREEMENTS:
            raise ValueError(f"factor_disagreement must be one of {FACTOR_DISAGREEMENTS}; got "
                             f"{self.factor_disagreement!r}")
        if (self.generator != "current" or self.domain_overrides) and self.pretrain.domain not in TOY_DBN_DOMAINS:
            raise ValueError(f"generator {self.generator!r} and domain_overrides exist for the toy DBN domains "
                             f"only; got domain {self.pretrain.domain!r}")
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown or not self.variants:
            raise KeyError(f"unknown or missing variants {unknown}; known: {sorted(VARIANTS)}")
        for variant, settings in self.variant_settings:
            if variant not in self.variants:
                raise KeyError(f"variant_settings: {variant!r} is not a variant of the cell {list(self.variants)}")
            unknown = sorted({field for field, _ in settings} - set(ADAPTER_FIELDS))
            if unknown:
                raise KeyError(f"variant_settings of {variant!r}: {unknown} are not adapter settings {ADAPTER_FIELDS}")
        if self.n_signal > self.pretrain.n_train:
            raise ValueError(f"n_signal ({self.n_signal}) exceeds the training set ({self.pretrain.n_train})")

    @property
    def domain(self) -> str:
        return self.pretrain.domain

    @property
    def seeds(self) -> tuple[int, ...]:
        return self.pretrain.seeds

    @property
    def name(self) -> str:
        """Result name: ``ch4_<domain>_nash[_tuned[_<budget>][_<selection>]]`` (``_<generator>`` added off the
        current generator; ``_<budget>`` when the pretraining's steps come from ACF's learning curve,
        ``_<selection>`` when its settings are ACF's re-ranked pick)."""
        suffix = ("_tuned" if self.tuned else "") + (f"_{self.pretrain.budget}" if self.pretrain.budget else "") + (
            f"_{self.pretrain.selection}" if self.pretrain.selection else "") + ("" if self.generator == "current" else f"_{self.generator}") + "".join(
            f"_{key}{value:g}" for key, value in self.domain_overrides)
        return f"ch4_{self.domain}_nash{suffix}"

    def as_config(self) -> dict[str, Any]:
        config = dataclasses.asdict(self)
        config["pretrain"] = self.pretrain.as_config()
        config["variants"] = list(self.variants)
        config["domain_overrides"] = [list(pair) for pair in self.domain_overrides]
        config["variant_settings"] = {variant: dict(settings) for variant, settings in self.variant_settings}
        for key, default in (("generator", "current"), ("factor_disagreement", "K"), ("domain_overrides", []),
                             ("variant_settings", {}), ("tuned", "")):
            if config[key] == default:  # cells with the defaults keep the hashes they had before the option
                del config[key]
        return config

    def adapter_settings(self, variant: str) -> dict[str, Any]:
        """The adapter settings of ``variant`` (:data:`ADAPTER_FIELDS`): the cell's, with the
        variant's own from ``variant_settings`` on top."""
        base = {"adapter_learning_rate": self.adapter_learning_rate, "adapter_layers": self.adapter_layers,
                "factor_disagreement": self.factor_disagreement, "action_weight": 1.0}
        return {**base, **dict(dict(self.variant_settings).get(variant, ()))}

    @property
    def budget(self) -> str:
        return f"{len(self.seeds)} seed(s), {self.pretrain.steps} + {self.adapter_steps} adapter steps"

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """:func:`run_nash_cell` (not resumable: ``resume`` is ignored)."""
        return run_nash_cell(self, progress=progress)


def make_nash_cell(domain: str, *, mode: Mode | None = None, variants: Sequence[str] | None = None,
                   seeds: Sequence[int] | None = None, pretrain_overrides: dict[str, Any] | None = None,
                   **overrides) -> NashCell:
    """The Nash-ACF cell of ``domain`` at the budget of ``mode`` (default: the current mode).

    Phase 1 uses :func:`~actlib.experiments.factorization.make_cell` for ``(domain, "acf")``
    (``pretrain_overrides`` change it); phase 2 runs 1,500 adapter steps in quick mode and 5,000
    in full mode.
    """
    current = check_mode(mode) if mode is not None else None
    pretrain = make_cell(domain, "acf", mode=current, seeds=seeds, **(pretrain_overrides or {}))
    budget = {"adapter_steps": by_mode(1_500, 5_000, current=current)}
    if variants is not None:
        budget["variants"] = tuple(variants)
    budget.update(overrides)
    return NashCell(pretrain=pretrain, **budget)


def _pretrain(cell: NashCell, *, progress: bool) -> TrainedCell:
    """Phase 1: :func:`~actlib.experiments.factorization.train_cell` of the pretraining cell on the
    Nash cell's generator and domain parameters, keeping ``n_signal`` training transitions."""
    pretrain = dataclasses.replace(cell.pretrain, generator=cell.generator)
    trained = train_cell(pretrain, progress=progress, keep_train=cell.n_signal, domain_overrides=cell.domain_overrides)
    return trained._replace(cell=cell.pretrain)


def train_adapter(variant: str, signals, *, n_factors: int, n_actions: int, steps: int, batch_size: int,
                  adapter_learning_rate: float, adapter_layers: int, factor_disagreement: str,
                  action_weight: float = 1.0, hidden: int = 64, seed: int = 0, progress: bool = False,
                  desc: str = "", start=None, standardise_outputs: bool = False):
    """Phase 2 of Algorithm 2 for one variant: the adapter trained on frozen signals from the identity
    (or from ``start``).

    Args:
        variant: a key of :data:`VARIANTS`.
        signals: :class:`actlib.methods.nash_acf.SparsitySignals` of ``N`` training transitions.
        n_factors, n_actions: K and |A|.
        steps, batch_size, adapter_learning_rate: AdamW budget (``batch_size`` capped at ``N``).
        adapter_layers, hidden, factor_disagreement, action_weight: the adapter and the objective
            (:class:`actlib.methods.nash_acf.NashACFConfig`); ``action_weight`` counts for the
            weighted sums only (1 for the Nash variants).
        seed: the minibatch seed.
        start: None (Algorithm 2: the identity) or a ``[K, K]`` matrix the linear layer starts at
            (:func:`actlib.nn.starting_at`; the coupling layers still start at the identity).
        standardise_outputs: the scale-free ablation of the objective
            (:class:`actlib.methods.nash_acf.NashACFConfig`); False is Algorithm 2.

    Returns:
        ``(method, result)``: the :class:`actlib.methods.nash_acf.NashACF` and :func:`actlib.train.fit`'s result.
    """
    from actlib.methods.nash_acf import NashACFConfig, nash_acf
    from actlib.nn import starting_at
    from actlib.train import fit

    objective, players = VARIANTS[variant]
    method = nash_acf(NashACFConfig(n_factors, n_actions, players=players, objective=objective,
                                    adapter_layers=adapter_layers, adapter_hidden=hidden,
                                    factor_disagreement=factor_disagreement, action_weight=action_weight,
                                    standardise_outputs=standardise_outputs))
    n = int(signals.cross_hessian.shape[0])
    init = method.init if start is None else (lambda key: starting_at(method.init(key), start))
    result = fit(method.loss, init, signals._asdict(), steps=steps, batch_size=min(batch_size, n), seed=seed,
                 learning_rate=adapter_learning_rate, progress=progress, desc=desc or f"{variant} adapter")
    return method, result


def _summaries(rows: list[dict[str, Any]]) -> dict[str, Any]:
    return {"per_seed": rows, "summary": summarise([r["corrected"] for r in rows], keys=_SUMMARY_KEYS)}


def run_nash_cell(cell: NashCell, *, progress: bool = True) -> dict[str, Any]:
    """Run both phases of ``cell`` and score them (see the module docstring). JSON-ready."""
    import jax

    from actlib.methods.nash_acf import sparsity_signals
    from actlib.metrics import baseline_r2

    trained = _pretrain(cell, progress=progress)
    states = trained.evaluation.state
    baseline = baseline_r2(states, seed=cell.pretrain.data_seed)
    subset = trained.train_subset
    n_factors = int(states.shape[1])
    n_actions = int(trained.method.config.n_actions)

    timing = {"collect": trained.collect_s, "pretrain": trained.train_s, "signals": 0.0, "adapter": 0.0,
              "score": 0.0}
    before_rows: list[dict[str, Any]] = []
    after_rows: dict[str, list[dict[str, Any]]] = {v: [] for v in cell.variants}
    for index, seed in enumerate(cell.seeds):
        params = trained.seed_params(index)
        start = time.perf_counter()
        z = trained.encode(index, subset.obs)
        z_next = trained.encode(index, subset.next_obs)
        signals = sparsity_signals(trained.method.energy, params, z, subset.action, z_next,
                                   n_actions=n_actions, noop_action=trained.method.config.noop_action)
        jax.block_until_ready(signals.cross_hessian)
        timing["signals"] += time.perf_counter() - start

        start = time.perf_counter()
        z_eval = trained.encode(index)
        before = score_latents(z_eval, states, seed=seed, baseline=baseline)
        timing["score"] += time.perf_counter() - start
        before_rows.append({"seed": int(seed), **before})

        utilities_before = None  # the players' utilities at the identity adapter: the same for every variant
        for variant in cell.variants:
            start = time.perf_counter()
            method, result = train_adapter(variant, signals, n_factors=n_factors, n_actions=n_actions,
                                           steps=cell.adapter_steps, batch_size=cell.adapter_batch_size,
                                           hidden=cell.adapter_hidden, seed=seed, progress=progress,
                                           desc=f"{variant} on {cell.domain} (seed {seed})",
                                           **cell.adapter_settings(variant))
            timing["adapter"] += time.perf_counter() - start
            if utilities_before is None:
                utilities_before = method.utilities(method.init(jax.random.key(0)), signals)
            start = time.perf_counter()
            utilities_after = method.utilities(result.params, signals)
            after = score_latents(np.asarray(method.adapt(result.params, z_eval)), states, seed=seed,
                                  baseline=baseline)
            timing["score"] += time.perf_counter() - start
            after_rows[variant].append({
                "seed": int(seed), **after,
                "utilities_before": {k: np.asarray(v).tolist() for k, v in utilities_before.items()},
                "utilities_after": {k: np.asarray(v).tolist() for k, v in utilities_after.items()},
                "final_objective": float(-np.mean(result.losses[-100:])),
            })
    timing["total"] = sum(timing.values())
    return {
        "domain": cell.domain,
        **({} if cell.generator == "current" else {"generator": cell.generator}),
        "baseline_r2": [float(b) for b in baseline],
        "acf": _summaries(before_rows),
        "variants": {v: _summaries(rows) for v, rows in after_rows.items()},
        "timing_s": timing,
    }


# ---------------------------------------------------------------------------------------------
# Chapter 4's runs (python -m actlib.reproduce ch4)
# ---------------------------------------------------------------------------------------------

#: Chapter 3 domains of Table 4.3 (§4.6.5): Nash-ACF adapters on ACF pretrained as in Chapter 3.
TABLE_4_3_DOMAINS = ("taxi", "doorkey")
#: Baselines of §4.6.3 run on the toy DBN domains (ACF itself is the Nash cell's phase 1).
BASELINES = ("gcl", "markov", "dms", "vae")
#: The generator of Tables 4.1-4.2's toy domains (:data:`actlib.envs.toy_dbn.GENERATORS`): the
#: reference one, rebuilt from Lachapelle et al.'s ingredients (issue 19); the current one stays a
#: named variant, stored as ``ch4_<domain>_<method>`` and read by the chapter's diagnosis.
TABLE_4_1_GENERATOR = "reference"


def table_cell(domain: str, method: str = "nash", *, mode: Mode | None = None) -> Run:
    """Chapter 4's cell of ``method`` (``"nash"`` or a baseline of :data:`BASELINES`) on ``domain``:
    on a toy domain from :data:`TABLE_4_1_GENERATOR` (the Nash cell with every variant of Tables
    4.1-4.2); on Taxi and DoorKey (Table 4.3) the Nash cell with the A+T adapter only."""
    if domain in TABLE_4_3_DOMAINS:
        if method != "nash":
            raise ValueError(f"method: Table 4.3 runs the Nash cell only on {domain!r}; got {method!r}")
        return make_nash_cell(domain, mode=mode, variants=("nash_at",))
    if domain not in TOY_DBN_DOMAINS:
        raise KeyError(f"domain: unknown Chapter 4 domain {domain!r}; known: "
                       f"{', '.join((*TOY_DBN_DOMAINS, *TABLE_4_3_DOMAINS))}")
    if method == "nash":
        return make_nash_cell(domain, mode=mode, generator=TABLE_4_1_GENERATOR)
    if method not in BASELINES:
        raise ValueError(f"method: one of 'nash', {', '.join(map(repr, BASELINES))}; got {method!r}")
    return make_cell(domain, method, mode=mode, generator=TABLE_4_1_GENERATOR)


#: Seeds of the tuned runs (the thesis: "mean ± std over 5 seeds (tuned by random search)").
TUNED_SEEDS = (0, 1, 2, 3, 4)
#: Budget of the searches, and so of the tuned runs (as Chapter 3's).
TUNED_MODE = "quick"
#: Adapter variants of the tuned toy-domain Nash cells: the A+T product (Table 4.1's Nash-ACF),
#: the weighted sum it is compared with, and the two player sets alone. Each has its own search of
#: the same size; the weighted sums of one player set (``ws_a``, ``ws_t``) are not tuned yet.
TUNED_VARIANTS = ("nash_at", "ws_at", "nash_a", "nash_t")


def tuned_table_cell(domain: str, method: str = "nash") -> Run | None:
    """The tuned cell of ``method`` on a toy domain of Tables 4.1-4.2, or None while its searches
    run: a baseline's pick (:func:`actlib.experiments.tuning.tuned_cell`, named
    ``ch4_<domain>_<method>_tuned_reference``), or for ``"nash"`` ACF's pick with each adapter
    variant's pick (:func:`actlib.experiments.nash_tuning.tuned_nash_cell`,
    ``ch4_<domain>_nash_tuned_reference``), trained with :data:`TUNED_SEEDS` at the searches' budget.
    On Taxi and DoorKey (Table 4.3): Chapter 3's ACF pick with the A+T adapter's pick
    (``ch4_<domain>_nash_tuned``)."""
    from actlib.experiments.nash_tuning import tuned_nash_cell

    if domain in TABLE_4_3_DOMAINS:
        if method != "nash":
            raise ValueError(f"method: Table 4.3 runs the Nash cell only on {domain!r}; got {method!r}")
        return tuned_nash_cell(domain, TUNED_SEEDS, mode=TUNED_MODE, generator="current", variants=("nash_at",))
    if domain not in TOY_DBN_DOMAINS:
        raise KeyError(f"domain: tuned Chapter 4 cells exist on {[*TOY_DBN_DOMAINS, *TABLE_4_3_DOMAINS]}; "
                       f"got {domain!r}")
    if method == "nash":
        return tuned_nash_cell(domain, TUNED_SEEDS, mode=TUNED_MODE, generator=TABLE_4_1_GENERATOR,
                               variants=TUNED_VARIANTS)
    if method not in BASELINES:
        raise ValueError(f"method: one of 'nash', {', '.join(map(repr, BASELINES))}; got {method!r}")
    from actlib.experiments.tuning import picked_cell

    return picked_cell(method, domain, TUNED_SEEDS, mode=TUNED_MODE, generator=TABLE_4_1_GENERATOR)


def plateau_table_cell(domain: str, method: str = "nash") -> Run | None:
    """The tuned cell of ``method`` on a toy domain trained for the plateau of its pick's validation
    learning curve (:func:`actlib.experiments.learning_curves.plateau_cell`), or None while the curve
    is not stored or plateaus within the search's 3,000 steps. For ``"nash"``: the tuned Nash cell
    (:func:`tuned_table_cell`) whose ACF pretraining runs for ACF's plateau, each adapter variant with
    the pick of its search (made on the 3,000-step pretraining), named ``ch4_<domain>_nash_tuned_plateau_reference``."""
    from actlib.experiments.learning_curves import plateau_cell

    if domain not in TOY_DBN_DOMAINS:
        raise KeyError(f"domain: plateau cells exist on the toy DBN domains {list(TOY_DBN_DOMAINS)}; got {domain!r}")
    if method != "nash":
        if method not in BASELINES:
            raise ValueError(f"method: one of 'nash', {', '.join(map(repr, BASELINES))}; got {method!r}")
        return plateau_cell(domain, method, TUNED_SEEDS)
    tuned, longer = tuned_table_cell(domain), plateau_cell(domain, "acf", TUNED_SEEDS)
    return None if tuned is None or longer is None else dataclasses.replace(tuned, pretrain=longer)


def reranked_table_cell(domain: str) -> Run | None:
    """The tuned Nash cell of a toy domain (:func:`tuned_table_cell`) whose ACF pretraining is ACF's
    re-ranked pick (:func:`actlib.experiments.rerank.reranked_cell`: the search's best candidates
    scored on three training seeds), each adapter variant with the pick of its search; named
    ``ch4_<domain>_nash_tuned_reranked_reference``. None until ACF's re-ranking is stored, and None
    when it keeps the one-seed pick (the tuned Nash cell is then that cell)."""
    from actlib.experiments.rerank import reranked_cell

    if domain not in TOY_DBN_DOMAINS:
        raise KeyError(f"domain: re-ranked cells exist on the toy DBN domains {list(TOY_DBN_DOMAINS)}; got {domain!r}")
    tuned = tuned_table_cell(domain)
    pretrain = reranked_cell("acf", domain, TUNED_SEEDS, mode=TUNED_MODE, generator=TABLE_4_1_GENERATOR)
    return None if tuned is None or pretrain is None else dataclasses.replace(tuned, pretrain=pretrain)


def runs(mode: str, domains: Sequence[str] | None = None, methods: Sequence[str] | None = None) -> list[Run]:
    """Chapter 4's runs (:func:`table_cell`): on each toy DBN domain, the Nash cell (ACF plus the
    six adapter variants of Tables 4.1-4.2) then the baselines; on Taxi and DoorKey (Table 4.3),
    the A+T adapter only. In full mode also, on the toy domains, every searched method's defaults
    scored as a trial of its search (:class:`actlib.experiments.tuning.DefaultsTrial`), the
    tuned cells of every (method, domain) whose searches have finished (:func:`tuned_table_cell`),
    the same trained for their learning curves' plateaus where those lie past the searches' budget
    (:func:`plateau_table_cell`), ACF's searches re-ranked on three training seeds and the Nash cells
    pretrained on those picks (:func:`reranked_table_cell`), where the factors the tuned ACF loses go
    (:mod:`actlib.experiments.lost_factors`) and ACF's run-to-run spread ingredient by ingredient
    (:mod:`actlib.experiments.acf_spread`)."""
    wanted = tuple(methods or ("nash", *BASELINES))
    chosen = tuple(domains or (*TOY_DBN_DOMAINS, *TABLE_4_3_DOMAINS))
    out: list[Run] = []
    if "nash" in wanted:  # the Nash cells first: they give ACF and every adapter variant
        out += [table_cell(domain, mode=mode) for domain in chosen]
    out += [table_cell(domain, method, mode=mode) for domain in chosen if domain in TOY_DBN_DOMAINS
            for method in wanted if method != "nash"]
    if check_mode(mode) == "full":
        from actlib.experiments.tuning import DefaultsTrial

        searched = [("acf" if method == "nash" else method) for method in wanted]
        out += [DefaultsTrial(method, domain, generator=TABLE_4_1_GENERATOR) for domain in chosen
                if domain in TOY_DBN_DOMAINS for method in searched]
        tuned = (tuned_table_cell(domain, method) for domain in chosen for method in wanted
                 if domain in TOY_DBN_DOMAINS or method == "nash")
        out += [cell for cell in tuned if cell is not None]
        longer = (plateau_table_cell(domain, method) for domain in chosen if domain in TOY_DBN_DOMAINS
                  for method in wanted)
        out += [cell for cell in longer if cell is not None]
        if "nash" in wanted:  # ACF's picks re-ranked on three seeds, and the Nash cells pretrained on them
            from actlib.experiments.rerank import rerank_run

            toy = [domain for domain in chosen if domain in TOY_DBN_DOMAINS]
            reranks = (rerank_run("acf", domain, mode=TUNED_MODE, generator=TABLE_4_1_GENERATOR) for domain in toy)
            out += [run for run in reranks if run is not None]
            out += [cell for cell in map(reranked_table_cell, toy) if cell is not None]
        if "nash" in wanted:  # where the factors tuned ACF loses go
            from actlib.experiments.lost_factors import lost_factors_cell

            lost = (lost_factors_cell(domain) for domain in chosen if domain in TOY_DBN_DOMAINS)
            out += [cell for cell in lost if cell is not None]
            from actlib.experiments.acf_spread import SPREAD_DOMAINS, spread_runs

            out += spread_runs([domain for domain in SPREAD_DOMAINS if domain in chosen])
    return out


PLAN = ChapterPlan("ch4", domains=(*TOY_DBN_DOMAINS, *TABLE_4_3_DOMAINS), methods=("nash", *BASELINES), runs=runs)
