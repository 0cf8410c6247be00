"""Chapter 3's diagnosis ladder (issue 18, item 1): why ACF does not beat Markov on Taxi and DoorKey.

Each *rung* changes one thing from the Table 3.2 cell (:func:`actlib.experiments.factorization.make_cell`
at the quick budget: 20k training transitions, 3k steps, the same batch, learning rate and
evaluation) and is stored as ``data/results/ch3_ladder_<rung>_<domain>_<variant>.json``:

* (a) ``mixed_factors``: no perception. The observation is the domain's true factors ``s [N, K]``,
  standardised with the training mean and std, through a random injective MLP mixing
  (:func:`actlib.data.random_mlp_mixing`, ``x = g(s)``, ``[N, K] -> [N, 4K]``, the 4x width of the
  toy DBN domains of §4.6.2); if ACF cannot identify ``s`` from ``g(s)``, perception is not the gap.
* (d) the data protocol: our collector (100-step uniform-policy episodes from our exploring starts)
  against the reference's (Taxi: visgrid's exploring starts, passenger on any of 25 cells,
  drop-off anywhere, one random step per fresh start; DoorKey: Minigrid/NAVIX-like starts with
  NAVIX's irreversible door). Each protocol's factor dependence ``b_j`` and marginals are stored.
* (c) all ``N - 1`` in-batch negatives (Algorithm 1, line 4) instead of 31 sampled ones.
* (b) a CNN encoder instead of the flattened-pixel MLP (:class:`actlib.nn.encoders.CNNEncoder`'s
  default stack): ACF alone on Taxi; ACF and Markov on DoorKey, where rung (a) says both identify
  more without perception. And (both domains, ACF) linear latents instead of ``tanh``
  (``encoder_bounded=False``): the stored full-budget DoorKey encoder has every latent at
  ``|z| > 0.99`` on every evaluation frame, a binary code; on DoorKey also linear latents with all
  in-batch negatives (rung c), the two together.
* (e) the latent noise std of Algorithm 1 (line 3) and the weight ``λ_align``.
* (f) the two readings of ζ (Eq. 3.13), Taxi and DoorKey: ``zeta="as_written"`` (Algorithm 1,
  line 8: the transition's own action in ζ for every classifier) against the Table 3.2 cell's
  density-ratio reading (:class:`actlib.methods.acf.ACFConfig`).
* (h) the encoder's ceiling (DoorKey, Taxi and FourRooms): ACF's encoder trained with the true factors as
  targets (:mod:`actlib.methods.supervised`, method name ``"supervised"``) on rung (d)'s data at
  the same budget: how much of each factor that encoder can read off these images at all; on
  FourRooms also a CNN in its place (``supervised_cnn``).
* (g) the Markov baseline's own settings, one at a time (Grid2D and Taxi): ``tanh`` latents
  against a linear output (a bounded box has preferred axes, a linear latent space has none),
  the smoothness term off (the MSA authors' gridworld default), and on Grid2D the authors'
  gridworld model (32-unit layers, batch 2048, learning rate 3e-3, no smoothness). Our Markov
  scores far above the thesis's on both (quick Grid2D and Taxi diag against Table 3.2's 0.521 and
  0.281); these say which setting, if any, is the difference.

FourRooms (where the thesis's ACF scores 0.792 and every baseline at most 0.151) gets rungs (a), (d)
and (h) on our protocol: with and without perception, and the encoder's ceiling; and rung (d) with
one fixed layout (``fixed_layout``): with a layout drawn per episode, the background alone tells a
transition from contrastive negatives drawn from other episodes, a shortcut that needs no factor.

A rung that changes the data (a, d) trains the Markov baseline beside ACF on the same data with the
same budget and seeds; a rung that changes ACF only (b, c, e) is compared with ACF of rung (d) on
our protocol, which has the same data, seeds and budget; rung (g) is compared with Markov of rung
(d) on our protocol (Grid2D has only ours, and its rung (d) is the untuned quick cell of both methods).

``b_j`` (:func:`cell_mean_r2`) is the held-out R² of predicting factor j by its mean within the
cell of the other factors' joint value (the statistic of ``docs/reference/taxi_grid_reference.md``);
``b_mlp`` is :func:`actlib.metrics.baseline_r2`, the same MLP regressor family as the R² metric.

CLI: ``python -m actlib.experiments.ladder a d --domains taxi --seeds 0 1`` runs every variant of
the named rungs, one after another, skipping any stored with the same configuration; each result
is written to ``/tmp/ladder_backup/<name>.json`` first, then with :func:`actlib.results.save_result`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from actlib.data import Transitions, config_hash
from actlib.experiments.factorization import (
    METHODS,
    FactorizationCell,
    make_cell,
    n_factors,
    score_latents,
    summarise,
    training_execution,
)
from actlib.methods.supervised import SupervisedConfig, supervised

__all__ = ["RUNG_TITLES", "PROTOCOLS", "REFERENCE_PROTOCOL", "MIXING_WIDTH_PER_FACTOR", "MIXING_DEPTH",
           "Protocol", "Rung", "ladder", "collect_protocol", "mixed_inputs", "cell_mean_r2", "marginals",
           "data_statistics", "run_rung", "store_rung", "stored_result", "main"]

#: What each rung changes (issue 18, item 1).
RUNG_TITLES: dict[str, str] = {
    "a": "true factors through a random MLP mixing (no perception)",
    "d": "data protocol: ours vs the reference's",
    "c": "all in-batch negatives vs 31 sampled",
    "b": "CNN vs flattened-MLP encoder",
    "e": "latent noise and λ weights",
    "f": "the two readings of ζ",
    "g": "the Markov baseline's settings",
    "h": "the encoder's ceiling: trained on the true factors",
}
#: The probe of rung (h): ACF's encoder regressing the true factors (not a method of Table 3.2).
PROBE = "supervised"
#: The probe's encoder settings: those of the ACF cell it is compared with.
_PROBE_FIELDS = ("encoder", "encoder_hidden")
#: The observation of rung (a) is ``4 K`` wide (as the toy DBN's 16 for K = 4) and 3 layers deep.
MIXING_WIDTH_PER_FACTOR = 4
MIXING_DEPTH = 3
BACKUP_DIR = Path("/tmp/ladder_backup")


@dataclasses.dataclass(frozen=True)
class Protocol:
    """How transitions are collected: env keyword arguments and the episode length (None: 100)."""

    env: tuple[tuple[str, Any], ...] = ()
    episode_length: int | None = None
    description: str = ""


#: Data protocols per domain; ``"ours"`` is what the Table 3.2 cells collect.
PROTOCOLS: dict[str, dict[str, Protocol]] = {
    "grid2d": {
        "ours": Protocol(description="100-step uniform-policy episodes from uniform exploring starts"),
    },
    "taxi": {
        "ours": Protocol(description="100-step uniform-policy episodes; passenger at a depot or riding "
                                     "(P(riding) = 0.5 at reset)"),
        "visgrid": Protocol(env=(("dropoff", "anywhere"), ("starts", "visgrid")), episode_length=1,
                            description="visgrid exploring starts (passenger on any cell, P(riding) = 1/4), "
                                        "drop-off anywhere, one uniform step per fresh start"),
    },
    "fourrooms": {
        "ours": Protocol(description="100-step uniform-policy episodes from Minigrid's random start; "
                                     "gaps and goal drawn anew per episode"),
        "fixed_layout": Protocol(env=(("layout", "fixed"),),
                                 description="the same, with one layout (gaps and goal) for every episode"),
    },
    "doorkey": {
        "ours": Protocol(description="100-step uniform-policy episodes from our staged exploring starts"),
        "navix": Protocol(env=(("exploring_starts", False), ("reclosable_door", False)),
                          description="100-step uniform-policy episodes from Minigrid's start, "
                                      "NAVIX's irreversible door"),
    },
}
#: The reference protocol of each domain (rungs a and d).
REFERENCE_PROTOCOL: dict[str, str] = {"taxi": "visgrid", "doorkey": "navix"}
_INPUTS = ("pixels", "mixed_factors")
_BUDGET_FIELDS = ("n_train", "n_eval", "steps", "batch_size", "learning_rate")


@dataclasses.dataclass(frozen=True)
class Rung:
    """One stored result of the ladder: a rung, a domain, a variant.

    Attributes:
        rung: a key of :data:`RUNG_TITLES`; domain: a key of :data:`PROTOCOLS`.
        variant: the variant's name (the protocol for rungs a and d).
        protocol: a key of ``PROTOCOLS[domain]``.
        inputs: ``"pixels"`` (the rendered observations) or ``"mixed_factors"`` (rung a).
        methods: ``(method, ACF/Markov config overrides)`` pairs, trained in order.
        seeds: training seeds (the data are the same for every seed).
        budget: overrides of the quick cell's training fields (``n_train``, ``n_eval``, ``steps``,
            ``batch_size``, ``learning_rate``), e.g. for a smoke test or rung (g)'s reference model.
        tuned_reference: for a rung on a tuned pick (:func:`tuned_rung`), the stored Chapter 3
            tuned cell it pairs with seed by seed, instead of rung (d); it describes how the rung
            is read, not what it trains, so it is not part of :meth:`as_config`.
    """

    rung: str
    domain: str
    variant: str
    protocol: str = "ours"
    inputs: str = "pixels"
    methods: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = (("acf", ()), ("markov", ()))
    seeds: tuple[int, ...] = (0, 1)
    budget: tuple[tuple[str, float], ...] = ()
    tuned_reference: str = ""

    def __post_init__(self):
        if self.rung not in RUNG_TITLES:
            raise ValueError(f"rung must be one of {sorted(RUNG_TITLES)}; got {self.rung!r}")
        if self.domain not in PROTOCOLS:
            raise ValueError(f"domain must be one of {sorted(PROTOCOLS)}; got {self.domain!r}")
        if self.protocol not in PROTOCOLS[self.domain]:
            raise ValueError(f"protocol must be one of {sorted(PROTOCOLS[self.domain])} for {self.domain}; "
                             f"got {self.protocol!r}")
        if self.inputs not in _INPUTS:
            raise ValueError(f"inputs must be one of {_INPUTS}; got {self.inputs!r}")
        if not self.seeds:
            raise ValueError("seeds must name at least one seed")
        for method, _ in self.methods:
            if method not in METHODS and method != PROBE:
                raise ValueError(f"methods: unknown method {method!r}; known: {sorted(METHODS)} and {PROBE!r}")
        unknown = set(dict(self.budget)) - set(_BUDGET_FIELDS)
        if unknown:
            raise ValueError(f"budget: unknown fields {sorted(unknown)}; allowed: {_BUDGET_FIELDS}")

    @property
    def name(self) -> str:
        return f"ch3_ladder_{self.rung}_{self.domain}_{self.variant}"

    def cell(self, method: str) -> FactorizationCell:
        """The quick-mode Table 3.2 cell of ``method`` with this rung's overrides and seeds (for
        the probe, ACF's cell: its data, budget and encoder settings)."""
        overrides = dict(dict(self.methods)[method])
        cell = make_cell(self.domain, "acf" if method == PROBE else method, mode="quick", seeds=self.seeds,
                         **dict(self.budget))
        config = {**dict(cell.method_config), **overrides}
        if method == PROBE:
            defaults = dataclasses.asdict(SupervisedConfig(n_factors(self.domain)))
            config = {k: config.get(k, defaults[k]) for k in _PROBE_FIELDS}
        return dataclasses.replace(cell, method_config=tuple(sorted(config.items())))

    def method_config(self, method: str) -> dict[str, Any]:
        """The JSON-ready cell of ``method`` (the probe's says ``"method": "supervised"``)."""
        config = self.cell(method).as_config()
        return {**config, "method": PROBE} if method == PROBE else config

    def as_config(self) -> dict[str, Any]:
        protocol = PROTOCOLS[self.domain][self.protocol]
        config = {"rung": self.rung, "domain": self.domain, "variant": self.variant, "inputs": self.inputs,
                  "protocol": {"name": self.protocol, "env": dict(protocol.env),
                               "episode_length": protocol.episode_length},
                  "seeds": list(self.seeds),
                  "cells": {method: self.method_config(method) for method, _ in self.methods}}
        if self.inputs == "mixed_factors":
            config["mixing"] = {"width_per_factor": MIXING_WIDTH_PER_FACTOR, "depth": MIXING_DEPTH}
        return config

    @property
    def config_hash(self) -> str:
        return config_hash(self.as_config())


def ladder(seeds: Sequence[int] = (0, 1)) -> dict[str, Rung]:
    """Every defined rung variant, by result name, in the priority order of issue 18."""
    seeds = tuple(int(s) for s in seeds)
    rungs: list[Rung] = []
    for rung, inputs in (("a", "mixed_factors"), ("d", "pixels")):
        for domain in ("taxi", "doorkey"):
            for protocol in ("ours", REFERENCE_PROTOCOL[domain]):
                rungs.append(Rung(rung, domain, protocol, protocol=protocol, inputs=inputs, seeds=seeds))
    acf_only = {
        ("c", "all_negatives"): (("n_negatives", None),),
        ("b", "cnn"): (("encoder", "cnn"),),
        ("e", "noise0"): (("noise_std", 0.0),),
        ("e", "noise02"): (("noise_std", 0.2),),
        ("e", "align5"): (("lambda_align", 5.0),),
    }
    for (rung, variant), overrides in acf_only.items():
        rungs.append(Rung(rung, "taxi", variant, methods=(("acf", overrides),), seeds=seeds))
    # DoorKey: rung (a) identifies more from the true factors than rung (d) from pixels, for both
    # methods, so the encoder of pixels is tried for both.
    cnn = (("encoder", "cnn"),)
    rungs.append(Rung("b", "doorkey", "cnn", methods=(("acf", cnn), ("markov", cnn)), seeds=seeds))
    for domain in ("doorkey", "taxi", "fourrooms"):  # saturated tanh latents: a linear output instead
        rungs.append(Rung("b", domain, "unbounded", methods=(("acf", (("encoder_bounded", False),)),), seeds=seeds))
    # the two largest single changes on pixels together, on DoorKey
    both = (("encoder_bounded", False), ("n_negatives", None))
    rungs.append(Rung("b", "doorkey", "unbounded_all_negatives", methods=(("acf", both),), seeds=seeds))
    for domain in ("taxi", "doorkey"):  # Algorithm 1's line 8 as written
        rungs.append(Rung("f", domain, "zeta_as_written", methods=(("acf", (("zeta", "as_written"),)),), seeds=seeds))
    rungs += [rung for rung in (tuned_rung("f", domain, "zeta_as_written_tuned", (("zeta", "as_written"),), seeds)
                                for domain in ("taxi", "doorkey")) if rung is not None]
    rungs.append(Rung("d", "grid2d", "ours", seeds=seeds))
    for domain in ("doorkey", "taxi", "fourrooms"):
        rungs.append(Rung("h", domain, PROBE, methods=((PROBE, ()),), seeds=seeds))
    # FourRooms' MLP probe stays below the thesis's ACF: does a CNN read the 3 px agent better?
    rungs.append(Rung("h", "fourrooms", f"{PROBE}_cnn", methods=((PROBE, cnn),), seeds=seeds))
    # it does (probe 0.999): so both methods are trained with it, as on DoorKey
    rungs.append(Rung("b", "fourrooms", "cnn", methods=(("acf", cnn), ("markov", cnn)), seeds=seeds))
    # FourRooms (thesis: ACF 0.792, every baseline <= 0.151): our protocol with and without perception
    for rung, inputs in (("a", "mixed_factors"), ("d", "pixels")):
        rungs.append(Rung(rung, "fourrooms", "ours", inputs=inputs, seeds=seeds))
    # a background that differs per episode tells a transition from negatives of other episodes
    rungs.append(Rung("d", "fourrooms", "fixed_layout", protocol="fixed_layout", seeds=seeds))
    markov_only = {
        "unbounded": ((("encoder_bounded", False),), ()),
        "no_smooth": ((("lambda_smooth", 0.0),), ()),
    }
    msa_gridworld = ((("discriminator_hidden", (32,)), ("encoder_hidden", (32,)), ("inverse_hidden", (32,)),
                      ("lambda_smooth", 0.0)), (("batch_size", 2048), ("learning_rate", 3e-3)))
    for domain in ("grid2d", "taxi"):
        variants = {**markov_only, **({"msa_gridworld": msa_gridworld} if domain == "grid2d" else {})}
        for variant, (overrides, budget) in variants.items():
            rungs.append(Rung("g", domain, variant, methods=(("markov", overrides),), seeds=seeds, budget=budget))
    return {r.name: r for r in rungs}


def tuned_rung(rung: str, domain: str, variant: str, overrides: tuple[tuple[str, Any], ...],
               seeds: Sequence[int]) -> Rung | None:
    """A rung that trains Chapter 3's tuned ACF on ``domain`` (its search's pick: learning rate,
    batch and method settings, :func:`actlib.experiments.tuning.picked_cell`) with one change,
    ``overrides``, at the search's budget and data; None while the search has not finished. Its
    seeds score on the same evaluation set as the stored tuned cell, so the two pair seed by seed."""
    from actlib.experiments.tuning import picked_cell

    cell = picked_cell("acf", domain, tuple(seeds))
    if cell is None:
        return None
    budget = (("batch_size", cell.batch_size), ("learning_rate", cell.learning_rate), ("n_eval", cell.n_eval),
              ("n_train", cell.n_train), ("steps", cell.steps))
    return Rung(rung, domain, variant, methods=(("acf", (*cell.method_config, *overrides)),), seeds=tuple(seeds),
                budget=budget, tuned_reference=cell.name)


def collect_protocol(domain: str, protocol: str, n: int, *, seed: int) -> Transitions:
    """``n`` transitions of ``domain`` under ``PROTOCOLS[domain][protocol]`` (uniform actions)."""
    from actlib.envs import collect

    if domain not in PROTOCOLS or protocol not in PROTOCOLS[domain]:
        raise ValueError(f"protocol: unknown ({domain!r}, {protocol!r}); known: "
                         f"{ {d: sorted(p) for d, p in PROTOCOLS.items()} }")
    spec = PROTOCOLS[domain][protocol]
    return collect(domain, n, seed=seed, episode_length=spec.episode_length, **dict(spec.env))


def mixed_inputs(train: Transitions, evaluation: Transitions, *, seed: int) -> tuple[Transitions, Transitions]:
    """Rung (a)'s observations ``x = g((s - μ) / σ)`` for both sets: ``[N, K] -> float32 [N, 4K]``.

    ``μ, σ`` are the training states' per-factor mean and std (1 where a factor is constant);
    ``g`` is :func:`actlib.data.random_mlp_mixing` drawn with ``seed``. States are unchanged.
    """
    from actlib.data import random_mlp_mixing

    k = train.state.shape[1]
    mu = train.state.mean(axis=0)
    sd = train.state.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    mixing = random_mlp_mixing(seed, k, MIXING_WIDTH_PER_FACTOR * k, depth=MIXING_DEPTH)

    def mix(data: Transitions) -> Transitions:
        return dataclasses.replace(data, obs=mixing((data.state - mu) / sd).astype(np.float32),
                                   next_obs=mixing((data.next_state - mu) / sd).astype(np.float32))

    return mix(train), mix(evaluation)


def cell_mean_r2(states, *, seed: int) -> np.ndarray:
    """``b_j``: held-out R² of predicting factor j by its mean in the cell of the other factors.

    The samples are split in halves (``numpy.random.default_rng(seed)``); on the first half the
    mean of ``s_j`` is taken within each joint value of ``s_{-j}``, and on the second half
    ``b_j = 1 - Σ (s_j - m(s_{-j}))² / Σ (s_j - mean s_j)²``, with the first half's overall mean
    for a cell it never saw, clipped to [0, 1]. A constant factor gets 0.

    Args:
        states: discrete factors ``[N, K]`` (N >= 2).

    Returns:
        ``float64 [K]``.
    """
    s = np.asarray(states, np.float64)
    if s.ndim != 2 or len(s) < 2:
        raise ValueError(f"states must be [N, K] with N >= 2; got shape {s.shape}")
    order = np.random.default_rng(seed).permutation(len(s))
    fit, test = s[order[:len(s) // 2]], s[order[len(s) // 2:]]
    out = np.zeros(s.shape[1])
    for j in range(s.shape[1]):
        others = [i for i in range(s.shape[1]) if i != j]
        means: dict[tuple, list[float]] = {}
        for key, value in zip(map(tuple, fit[:, others]), fit[:, j], strict=True):
            means.setdefault(key, []).append(value)
        table = {key: float(np.mean(v)) for key, v in means.items()}
        default = float(fit[:, j].mean())
        pred = np.array([table.get(key, default) for key in map(tuple, test[:, others])])
        total = np.sum((test[:, j] - test[:, j].mean()) ** 2)
        out[j] = 0.0 if total == 0 else float(np.clip(1 - np.sum((test[:, j] - pred) ** 2) / total, 0, 1))
    return out


def marginals(domain: str, states) -> dict[str, float]:
    """Probabilities of the events the references quote, over states ``[N, K]`` of ``domain``.

    Taxi: riding, taxi on the passenger's cell, a waiting passenger on a depot. DoorKey: key held,
    door locked / closed / open. Grid2D and FourRooms: none (their factors are the agent's pose).
    """
    from actlib.envs import doorkey, taxi

    s = np.asarray(states)
    if domain == "taxi":
        riding = s[:, 4] == 1
        waiting = s[~riding, 2:4].astype(np.int64)
        on_depot = (waiting[:, None, :] == taxi.DEPOTS[None]).all(-1).any(-1)
        return {"riding": float(riding.mean()), "taxi_on_passenger": float(np.all(s[:, 0:2] == s[:, 2:4], 1).mean()),
                "waiting_on_depot": float(on_depot.mean()) if len(waiting) else 0.0}
    if domain == "doorkey":
        names = doorkey.DoorKey.factor_names
        door = s[:, names.index("door_state")]
        from actlib.envs import _minigrid as mg

        return {"has_key": float(s[:, names.index("has_key")].mean()),
                "door_locked": float((door == mg.DOOR_LOCKED).mean()),
                "door_closed": float((door == mg.DOOR_CLOSED).mean()),
                "door_open": float((door == mg.DOOR_OPEN).mean())}
    if domain in ("grid2d", "fourrooms"):
        return {}
    raise ValueError(f"domain must be one of {sorted(PROTOCOLS)}; got {domain!r}")


def data_statistics(domain: str, states, *, seed: int) -> dict[str, Any]:
    """``b_j`` (cell mean and MLP), marginals and factor names of a set of states ``[N, K]``."""
    from actlib.envs import make
    from actlib.metrics import baseline_r2

    return {"factor_names": list(make(domain).factor_names),
            "b_cell_mean": cell_mean_r2(states, seed=seed).tolist(),
            "b_mlp": [float(b) for b in baseline_r2(np.asarray(states), seed=seed)],
            "marginals": marginals(domain, states)}


def _rung_data(rung: Rung) -> tuple[Transitions, Transitions]:
    first = rung.cell(rung.methods[0][0])
    train = collect_protocol(rung.domain, rung.protocol, first.n_train, seed=first.data_seed)
    evaluation = collect_protocol(rung.domain, rung.protocol, first.n_eval, seed=first.data_seed + 1)
    if rung.inputs == "mixed_factors":
        train, evaluation = mixed_inputs(train, evaluation, seed=first.data_seed)
    return train, evaluation


def run_rung(rung: Rung, *, progress: bool = False) -> dict[str, Any]:
    """Collect the rung's data, train every method's seeds, score them (§3.3).

    Returns JSON-ready values: ``data`` (statistics of the training states), and per method its
    ``per_seed`` scores (:func:`score_latents`: R² matrix, aligned form, diag, off-diagonals,
    modularity, compactness; plus ``final_loss``), ``summary`` and ``train_s``; ``timing_s``.
    """
    from actlib.methods.acf import observation_mean
    from actlib.train import fit

    start = time.perf_counter()
    train, evaluation = _rung_data(rung)
    collect_s = time.perf_counter() - start
    first = rung.cell(rung.methods[0][0])
    values: dict[str, Any] = {"rung": rung.rung, "domain": rung.domain, "variant": rung.variant,
                              "data": data_statistics(rung.domain, train.state, seed=first.data_seed),
                              "methods": {}}
    n_actions = int(max(train.action.max(), evaluation.action.max())) + 1
    for method_name, _ in rung.methods:
        cell = rung.cell(method_name)
        if method_name == PROBE:
            method = supervised(SupervisedConfig(n_factors(rung.domain), **dict(cell.method_config)),
                                train.obs.shape[1:], state_low=train.state.min(0), state_high=train.state.max(0),
                                input_mean=observation_mean(train.obs))
            data = {"obs": train.obs, "state": train.state.astype(np.float32)}
        else:
            method = METHODS[method_name](n_factors(rung.domain), n_actions, train.obs.shape[1:],
                                          input_mean=observation_mean(train.obs), **dict(cell.method_config))
            data = {"obs": train.obs, "action": train.action, "next_obs": train.next_obs}
        result = fit(method.loss, method.init, data, steps=cell.steps, batch_size=cell.batch_size,
                     seeds=cell.seeds, learning_rate=cell.learning_rate, progress=progress,
                     desc=f"{rung.name} {method_name}", **training_execution(method, train.obs.shape[1:]))
        per_seed = []
        for index, seed in enumerate(cell.seeds):
            import jax

            params = jax.tree_util.tree_map(lambda x, i=index: x[i], result.params)
            z = np.asarray(method.encode(params, evaluation.obs))
            per_seed.append({"seed": int(seed), **score_latents(z, evaluation.state, seed=seed),
                             "final_loss": float(np.mean(result.losses[index, -100:]))})
        values["methods"][method_name] = {"per_seed": per_seed, "summary": summarise(per_seed),
                                          "train_s": float(result.wall_time_s)}
        print(f"{rung.name} {method_name}: diag " + ", ".join(f"{row['diag']:.3f}" for row in per_seed)
              + f" ({result.wall_time_s:.0f} s)", flush=True)
    values["timing_s"] = {"collect": collect_s, "total": time.perf_counter() - start}
    return values


def stored_result(rung: Rung) -> dict[str, Any] | None:
    """The stored result of ``rung`` if one exists with the same configuration hash, else None."""
    from actlib.results import ResultIntegrityError, load_result

    try:
        record = load_result(rung.name)
    except (FileNotFoundError, ResultIntegrityError):
        return None
    return record if record["config"].get("config_hash") == rung.config_hash else None


def store_rung(rung: Rung, values: dict[str, Any], *, wall_time_s: float, command: str,
               origin: dict[str, Any]) -> Path:
    """Write the record to :data:`BACKUP_DIR` first, then store it with ``save_result``.

    If ``save_result`` fails, the backup stays and the error is re-raised.
    """
    from actlib.results import save_result

    config = {**rung.as_config(), "config_hash": rung.config_hash}
    record = {"name": rung.name, "values": values, "config": config, "seeds": list(rung.seeds),
              "wall_time_s": wall_time_s, "command": command, "provenance": origin}
    BACKUP_DIR.mkdir(parents=True, exist_ok=True)
    (BACKUP_DIR / f"{rung.name}.json").write_text(json.dumps(record, indent=1))
    return save_result(rung.name, values, config=config, seeds=rung.seeds, wall_time_s=wall_time_s,
                       command=command, origin=origin)


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: run the named rungs' variants one after another, skipping stored ones."""
    from actlib.results import provenance

    parser = argparse.ArgumentParser(prog="python -m actlib.experiments.ladder", description=__doc__.split("\n")[0])
    # no argparse ``choices`` here: Python 3.11 checks an empty ``nargs="*"`` list against them and refuses it
    parser.add_argument("rungs", nargs="*", help=f"rungs to run, of {sorted(RUNG_TITLES)} (default: all)")
    parser.add_argument("--domains", nargs="+", choices=sorted(PROTOCOLS), default=sorted(PROTOCOLS))
    parser.add_argument("--variants", nargs="+", default=None, help="only these variant names")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("--list", action="store_true", help="list the variants and whether they are stored")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.rungs) - set(RUNG_TITLES))
    if unknown:
        parser.error(f"unknown rungs {unknown}; choose from {sorted(RUNG_TITLES)}")
    chosen = [r for r in ladder(args.seeds).values()
              if (not args.rungs or r.rung in args.rungs) and r.domain in args.domains
              and (args.variants is None or r.variant in args.variants)]
    for rung in chosen:
        if stored_result(rung) is not None:
            print(f"{rung.name}: stored, skipped", flush=True)
            continue
        if args.list:
            print(f"{rung.name}: not stored", flush=True)
            continue
        origin = provenance()
        command = (f"python -m actlib.experiments.ladder {rung.rung} --domains {rung.domain} "
                   f"--variants {rung.variant} --seeds {' '.join(map(str, rung.seeds))}")
        start = time.perf_counter()
        values = run_rung(rung)
        path = store_rung(rung, values, wall_time_s=time.perf_counter() - start, command=command, origin=origin)
        print(f"{rung.name}: stored at {path}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
