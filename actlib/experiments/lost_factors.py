"""Where the factors ACF loses go (Chapter 4, issue 19): missing from the latents, or mixed in them.

:func:`actlib.experiments.nash_report.factor_status` calls a factor *lost* when the R² its latents
explain one at a time sums below :data:`~actlib.experiments.nash_report.HELD_R2`. That test reads
each latent alone, so it cannot tell two causes apart, and they call for different remedies:

* **absent**: the encoder has thrown the factor away; no regressor of all the latents together
  recovers it. No adapter on frozen latents can bring it back (Nash-ACF's second phase only
  re-expresses what the encoder holds); the pretraining objective or its budget is at fault.
* **mixed**: the latents hold the factor jointly but no single latent does, in a mixing that
  per-latent sums do not see (a rotation gives sums near 1; a nonlinear mixing need not). A
  bijective adapter can in principle undo it.

:class:`LostFactorsCell` retrains the pretraining phase of a stored tuned Nash cell (the same
cell, seeds and data, so the same encoders: :func:`actlib.experiments.factorization.train_cell`
is deterministic under a fixed seed) and scores, for every seed and factor ``s_j`` of the
evaluation set, the per-latent R² row of :func:`actlib.metrics.r2_matrix` (as the Nash cell
scored it; the result records the largest difference from the stored matrix) and the *joint*
R² of the regressor ``h_j: z -> s_j`` on all ``K`` latents (the same MLP family, split and seed,
one block of every latent column), and each latent's standard deviation (a latent whose spread
is below :data:`DEAD_STD` of the largest is *dead*).

It also scores a **supervised linear oracle**: the affine map from the latents to the true factors
fitted by least squares on the ``n_signal`` training transitions the adapter trains on, applied
to the evaluation latents and scored like every adapter (corrected d̄, Eq. 4.32). It uses the
ground truth, so no method can use it; it bounds what a linear adapter on these frozen latents
could reach, to set against what the A+T adapter's unsupervised objective reaches.

It also trains the Nash cell's A+T adapter (Algorithm 2's phase 2, the cell's own settings) on the
retrained encoders, so that every number of a seed comes from one pretraining: training is
deterministic on one machine, but not across CPU models (XLA's kernels round differently, and
3,000 steps amplify it), so the stored Nash cell's adapter need not match encoders retrained on
another machine; ``stored_r2_max_diff`` says how far the retrained ones are from the stored ones.

Last, the A+T objective (Eq. 4.31) is evaluated on the frozen signals of the ``n_signal``
transitions (:func:`actlib.methods.nash_acf.sparsity_signals`, as the Nash cell computes them) at
three maps: the identity, the oracle's linear part (a constant Jacobian), and the retrained A+T
adapter. If the objective scores the oracle above the
learned adapter, the adapter's optimisation stops short of a map its own objective prefers; if
below, the objective itself prefers maps that are not the factors. It is evaluated at both
disagreement points of :data:`~actlib.methods.nash_acf.FACTOR_DISAGREEMENTS`, whichever the A+T
pick trained with: with ``d_f = K − 1`` a row or column of the cross-Hessian with all ``K``
entries non-zero (the lower-triangular and dense graphs have some) has a negative gain, clipped
to zero, so the true factors' map may sit outside the bargaining set; ``d_f = K`` tests whether
that alone explains the ranking. The adapter is also trained :data:`LONGER_ADAPTER` times longer
from the identity, to see whether more steps reach what the objective prefers. And since rescaling a map's coordinates leaves its R² unchanged
but not its Hoyer measures, the oracle is also scored at its best per-coordinate scales
(:func:`best_rescaling`, log-scales within ±:data:`LOG_SCALE_BOUND`).

Two more starts of the same adapter training tell a bad start from a bad objective:

* **from the oracle**: the linear layer starts at the oracle's map, at its fitted scales
  (:func:`actlib.nn.starting_at`). If training keeps it there (d̄ near the
  oracle's), the objective holds the factors as a local optimum the identity start does not reach;
  if it walks away, the objective's ascent leads off the factors even from them.
* **from random rotations**: :data:`RESTARTS` random orthogonal matrices. Picking, among these and
  the identity start, the run whose objective is highest on the training signals is a method any
  user can run (no ground truth); its d̄ says whether restarts would help.

And since Eq. 4.31 can be raised by spreading the coordinates' scales apart (a Hoyer measure is
invariant to a common scale only), the adapter is also trained with the scale-free ablation of the
objective (``standardise_outputs``: the players read the outputs divided by their spread), an
ablation beside Algorithm 2, not the thesis's objective.

Result ``data/results/ch4_<domain>_acf_lost_factors.json`` (in the full plan of
``python -m actlib.reproduce ch4``), values ``{"per_seed": [{"seed", "r2", "joint_r2",
"latent_std", "dead_latents", "factors", "corrected_diag", "adapter_corrected_diag",
"oracle_corrected_diag", "objective": {d_f: {"identity", "oracle", "oracle_rescaled", "identity_rescaled", "adapter"}},
"oracle_log_scales", "longer_adapter": {"steps", "corrected_diag", "objective": {d_f}},
"oracle_start": {"start_objective", "objective": {d_f}, "corrected_diag"},
"restarts": [{"objective": {d_f}, "corrected_diag"}],
"standardised_adapter": {"objective": {d_f}, "corrected_diag"}}],
"stored_r2_max_diff", "timing_s"}``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from actlib.experiments.factorization import FactorizationCell, train_cell
from actlib.experiments.protocol import Run
from actlib.methods.nash_acf import FACTOR_DISAGREEMENTS

__all__ = ["DEAD_STD", "FACTOR_KINDS", "dead_latents", "LONGER_ADAPTER", "LOG_SCALE_BOUND", "RESTARTS", "LostFactorsCell", "best_rescaling", "classify_factors", "linear_oracle",
           "lost_factors_cell", "summarise", "oracle_gap", "objective_ranks", "longer_training", "other_starts",
           "scale_free"]

#: A latent whose standard deviation on the evaluation set is below this share of the largest
#: latent's is *dead*: it carries (almost) nothing.
DEAD_STD = 0.05
#: The second A+T adapter run trains this many times the Nash cell's adapter steps: does more
#: optimisation reach the maps the objective prefers?
LONGER_ADAPTER = 4
#: :func:`best_rescaling` searches log-scales in ``[-LOG_SCALE_BOUND, LOG_SCALE_BOUND]`` (a factor
#: of about 55 either way), so float32 Jacobians stay finite.
LOG_SCALE_BOUND = 4.0
#: Random orthogonal starts of the A+T adapter, beside the identity's.
RESTARTS = 4
#: What becomes of each factor, from the per-latent and joint R² (:func:`classify_factors`).
FACTOR_KINDS = ("held", "split", "mixed", "absent")


def dead_latents(latent_std) -> int:
    """How many latents of per-latent standard deviations ``latent_std`` ``[K]`` are *dead*
    (below :data:`DEAD_STD` of the largest)."""
    std = np.asarray(latent_std, dtype=float)
    return int((std < DEAD_STD * std.max()).sum())


def classify_factors(r2, joint_r2, threshold: float) -> list[str]:
    """One kind of :data:`FACTOR_KINDS` per factor (column) of a per-latent R² matrix ``r2``
    ``[K_z, K_s]`` and the joint R² ``joint_r2`` ``[K_s]``: *held* (one latent explains at least
    ``threshold``), *split* (no latent does, their sum does), *mixed* (neither, but all latents
    together do) or *absent* (not even all latents together)."""
    r2 = np.clip(np.asarray(r2, dtype=float), 0.0, 1.0)
    joint = np.clip(np.asarray(joint_r2, dtype=float), 0.0, 1.0)
    if r2.ndim != 2 or joint.shape != (r2.shape[1],):
        raise ValueError(f"r2 must be [K_z, K_s] and joint_r2 [K_s]; got shapes {r2.shape} and {joint.shape}")
    kinds = []
    for best, total, together in zip(r2.max(axis=0), r2.sum(axis=0), joint, strict=True):
        if best >= threshold:
            kinds.append("held")
        elif total >= threshold:
            kinds.append("split")
        else:
            kinds.append("mixed" if together >= threshold else "absent")
    return kinds


def linear_oracle(z_fit, s_fit) -> tuple[np.ndarray, np.ndarray]:
    """The supervised affine map ``z -> z @ weights + bias`` from latents to factors, fitted by
    least squares on ``(z_fit [N, K_z], s_fit [N, K_s])``: ``(weights [K_z, K_s], bias [K_s])``.
    Its Jacobian ``∂s/∂z`` is ``weights.T``."""
    z_fit, s_fit = (np.asarray(a, dtype=np.float64) for a in (z_fit, s_fit))
    if z_fit.ndim != 2 or s_fit.ndim != 2 or len(z_fit) != len(s_fit):
        raise ValueError(f"z_fit [N, K_z] and s_fit [N, K_s] expected; got shapes {z_fit.shape} and {s_fit.shape}")
    solution, *_ = np.linalg.lstsq(np.c_[z_fit, np.ones(len(z_fit))], s_fit, rcond=None)
    return solution[:-1], solution[-1]


@dataclasses.dataclass(frozen=True)
class LostFactorsCell(Run):
    """The pretraining of a Nash cell retrained and read factor by factor (module docstring).

    Attributes:
        domain: the toy DBN domain.
        pretrain: the Nash cell's pretraining cell (:attr:`actlib.experiments.nash.NashCell.pretrain`).
        generator, domain_overrides, n_signal: the Nash cell's data and the number of training
            transitions its adapters train on (:class:`~actlib.experiments.nash.NashCell`).
        adapter: the Nash cell's A+T adapter settings
            (:meth:`~actlib.experiments.nash.NashCell.adapter_settings`) as sorted items;
            its ``factor_disagreement`` marks the pick's ``d_f`` (the objective is evaluated at every one).
        adapter_steps, adapter_batch_size, adapter_hidden: the Nash cell's adapter budget and width.
        reference: the stored Nash cell whose ACF matrices the retrained ones are compared with
            (None: nothing to compare with, e.g. a test's tiny cell).
    """

    domain: str
    pretrain: FactorizationCell
    generator: str
    domain_overrides: tuple[tuple[str, float], ...]
    n_signal: int
    adapter: tuple[tuple[str, Any], ...]
    adapter_steps: int
    adapter_batch_size: int
    adapter_hidden: int
    reference: str | None

    @property
    def factor_disagreement(self) -> str:
        """The A+T pick's ``d_f`` setting."""
        return dict(self.adapter)["factor_disagreement"]

    @property
    def seeds(self) -> tuple[int, ...]:
        return tuple(self.pretrain.seeds)

    @property
    def name(self) -> str:
        return f"ch4_{self.domain}_acf_lost_factors"

    def as_config(self) -> dict[str, Any]:
        return {"domain": self.domain, "generator": self.generator, "domain_overrides": list(self.domain_overrides),
                "n_signal": self.n_signal, "oracle": "affine least squares on the n_signal training transitions",
                "adapter": dict(self.adapter), "adapter_steps": self.adapter_steps,
                "adapter_batch_size": self.adapter_batch_size, "adapter_hidden": self.adapter_hidden,
                "objective_disagreements": list(FACTOR_DISAGREEMENTS), "longer_adapter": LONGER_ADAPTER,
                "log_scale_bound": LOG_SCALE_BOUND, "restarts": RESTARTS,
                "maps_scored": ["identity", "oracle", "oracle_rescaled", "identity_rescaled", "adapter"],
                "adapter_runs": ["identity start", "longer", "oracle start (fitted scales)", "random rotations",
                                 "standardised outputs"],
                "pretrain": {**self.pretrain.as_config(), "config_hash": self.pretrain.config_hash},
                "reference": self.reference, "dead_std": DEAD_STD, "joint_regressor": "mlp, all latents as one block"}

    @property
    def budget(self) -> str:
        return f"{len(self.seeds)} seed(s), {self.pretrain.steps} + {self.adapter_steps} adapter steps"

    def _objectives(self, n_actions: int) -> dict[str, Any]:
        from actlib.experiments.factorization import n_factors

        return {d_f: _objective_of(n_factors(self.domain), n_actions, d_f) for d_f in FACTOR_DISAGREEMENTS}

    def _scored_adapter(self, steps: int, *, signals, z, seed: int, states, baseline, objectives, n_actions: int,
                        progress: bool, start=None, standardise_outputs: bool = False) -> tuple[dict[str, float], float]:
        """The A+T adapter trained ``steps`` steps on ``signals`` from the identity (or the linear
        ``start`` [K, K]; with the scale-free objective if ``standardise_outputs``): its objective
        at every ``d_f`` of ``objectives`` and the corrected d̄ of the adapted evaluation latents ``z``."""
        from actlib.experiments.factorization import score_latents
        from actlib.experiments.nash import train_adapter

        method, fitted = train_adapter("nash_at", signals, n_factors=z.shape[1], n_actions=n_actions, steps=steps,
                                       batch_size=self.adapter_batch_size, hidden=self.adapter_hidden, seed=seed,
                                       progress=progress, desc=f"nash_at on {self.domain} (seed {seed}, {steps} steps)",
                                       start=start, standardise_outputs=standardise_outputs, **dict(self.adapter))
        utilities = method.utilities(fitted.params, signals)
        adapted = np.asarray(method.adapt(fitted.params, z))
        return ({d_f: objective(None, None, utilities=utilities) for d_f, objective in objectives.items()},
                score_latents(adapted, states, seed=seed, baseline=baseline)["corrected"]["diag"])

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """Retrain the pretraining, score every seed (module docstring)."""
        from actlib.experiments.factorization import score_latents
        from actlib.experiments.nash_report import HELD_R2
        from actlib.methods.nash_acf import sparsity_signals
        from actlib.metrics import baseline_r2, r2_matrix
        from actlib.results import load_result

        start = time.perf_counter()
        trained = train_cell(dataclasses.replace(self.pretrain, generator=self.generator), progress=progress,
                             keep_train=self.n_signal, domain_overrides=self.domain_overrides)
        train_s = time.perf_counter() - start
        states = np.asarray(trained.evaluation.state)
        baseline = baseline_r2(states, seed=self.pretrain.data_seed)
        subset = trained.train_subset
        reference = None if self.reference is None else load_result(self.reference)["values"]
        stored = {} if reference is None else {row["seed"]: np.asarray(row["r2"]) for row in reference["acf"]["per_seed"]}
        n_actions = int(trained.method.config.n_actions)
        objectives = self._objectives(n_actions)
        rows, differences = [], []
        for index, seed in enumerate(self.seeds):
            z = trained.encode(index)
            r2 = r2_matrix(z, states, seed=seed)
            joint = r2_matrix(z, states, z_blocks=[list(range(z.shape[1]))], seed=seed)[0]
            if seed in stored:
                differences.append(float(np.abs(r2 - stored[seed]).max()))
            std = z.std(axis=0)
            z_fit = trained.encode(index, subset.obs)
            weights, bias = linear_oracle(z_fit, np.asarray(subset.state))
            signals = sparsity_signals(trained.method.energy, trained.seed_params(index), z_fit, subset.action,
                                       trained.encode(index, subset.next_obs), n_actions=n_actions,
                                       noop_action=trained.method.config.noop_action)
            scored = dict(signals=signals, z=z, seed=seed, states=states, baseline=baseline, objectives=objectives,
                          n_actions=n_actions, progress=progress)
            adapter_objective, adapter_diag = self._scored_adapter(self.adapter_steps, **scored)
            longer_objective, longer_diag = self._scored_adapter(LONGER_ADAPTER * self.adapter_steps, **scored)
            identity = np.eye(z.shape[1])
            rescaled = {d_f: best_rescaling(objective, signals, weights.T) for d_f, objective in objectives.items()}
            values = {d_f: {"identity": objective(signals, identity), "oracle": objective(signals, weights.T),
                            "oracle_rescaled": rescaled[d_f][0],
                            "identity_rescaled": best_rescaling(objective, signals, identity)[0],
                            "adapter": adapter_objective[d_f]}
                      for d_f, objective in objectives.items()}
            log_scales = rescaled[self.factor_disagreement][1]
            oracle_objective, oracle_diag = self._scored_adapter(self.adapter_steps, start=weights.T, **scored)
            restarts = []
            for rotation in _random_rotations(z.shape[1], RESTARTS, seed=seed):
                objective_at, diag = self._scored_adapter(self.adapter_steps, start=rotation, **scored)
                restarts.append({"objective": objective_at, "corrected_diag": diag})
            standardised_objective, standardised_diag = self._scored_adapter(self.adapter_steps, standardise_outputs=True,
                                                                             **scored)
            rows.append({"seed": int(seed), "r2": r2.tolist(), "joint_r2": joint.tolist(), "latent_std": std.tolist(),
                         "dead_latents": dead_latents(std),
                         "factors": classify_factors(r2, joint, HELD_R2),
                         "corrected_diag": score_latents(z, states, seed=seed, baseline=baseline)["corrected"]["diag"],
                         "adapter_corrected_diag": adapter_diag,
                         "longer_adapter": {"steps": LONGER_ADAPTER * self.adapter_steps, "corrected_diag": longer_diag,
                                            "objective": longer_objective},
                         "oracle_corrected_diag": score_latents(z @ weights + bias, states, seed=seed,
                                                                baseline=baseline)["corrected"]["diag"],
                         "objective": values, "oracle_log_scales": log_scales.tolist(),
                         "oracle_start": {"start_objective": values[self.factor_disagreement]["oracle"],
                                          "objective": oracle_objective, "corrected_diag": oracle_diag},
                         "restarts": restarts,
                         "standardised_adapter": {"objective": standardised_objective,
                                                  "corrected_diag": standardised_diag}})
        return {"per_seed": rows, "stored_r2_max_diff": max(differences, default=None),
                "timing_s": {"train": train_s, "total": time.perf_counter() - start}}


def best_rescaling(objective, signals, jacobian, *, max_evaluations: int = 400) -> tuple[float, np.ndarray]:
    """The largest ``objective(signals, diag(exp(u)) @ jacobian)`` over per-coordinate log-scales
    ``u`` [K] in ``[-LOG_SCALE_BOUND, LOG_SCALE_BOUND]`` (Nelder–Mead from ``u = 0``, so never below
    the unscaled map's value), and that ``u``.

    Rescaling the coordinates of a map leaves every R² (so its corrected d̄) unchanged but not the
    Hoyer measures of Eq. 4.31's rows and columns; this gives a factor-aligned map its best scales.
    """
    from scipy.optimize import minimize

    jacobian = np.asarray(jacobian, dtype=np.float64)
    start = objective(signals, jacobian)
    bounds = [(-LOG_SCALE_BOUND, LOG_SCALE_BOUND)] * len(jacobian)
    found = minimize(lambda u: -objective(signals, np.exp(u)[:, None] * jacobian), np.zeros(len(jacobian)),
                     method="Nelder-Mead", bounds=bounds,
                     options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-4})
    if -float(found.fun) <= start:
        return start, np.zeros(len(jacobian))
    return -float(found.fun), np.asarray(found.x, dtype=np.float64)


def _random_rotations(k: int, count: int, *, seed: int) -> list[np.ndarray]:
    """``count`` random orthogonal ``[k, k]`` matrices (QR of Gaussian draws, signs fixed so that
    they are Haar-distributed), reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    rotations = []
    for _ in range(count):
        q, r = np.linalg.qr(rng.normal(size=(k, k)))
        rotations.append(q * np.sign(np.diag(r)))
    return rotations


def _objective_of(n_factors: int, n_actions: int, factor_disagreement: str):
    """``objective(signals, jacobian, utilities=None) -> float``: the A+T Nash objective (Eq. 4.31)
    at the disagreement point ``factor_disagreement`` of a map with the constant Jacobian ``jacobian`` [K, K] on ``signals``, or of given players'
    ``utilities``."""
    import jax.numpy as jnp

    from actlib.methods.nash_acf import (
        NashACFConfig,
        bargaining_objective,
        player_utilities,
        pull_back,
    )

    config = NashACFConfig(n_factors, n_actions, factor_disagreement=factor_disagreement)

    def objective(signals, jacobian, utilities=None) -> float:
        if utilities is None:
            jac = jnp.broadcast_to(jnp.asarray(jacobian, jnp.float32), signals.cross_hessian.shape)
            hessian, delta = pull_back(jac, jac, signals.cross_hessian, signals.score_difference)
            utilities = player_utilities(hessian, delta, eps=config.hoyer_eps)
        utilities = {k: jnp.asarray(v) for k, v in utilities.items()}
        return float(bargaining_objective(utilities, disagreement=config.disagreement, players=config.players,
                                          objective="nash", log_eps=config.log_eps,
                                          clip=config.factor_disagreement != "K"))

    return objective


def lost_factors_cell(domain: str) -> LostFactorsCell | None:
    """The cell of ``domain``'s tuned Nash cell (:func:`actlib.experiments.nash.tuned_table_cell`),
    or None while that cell's searches run."""
    from actlib.experiments.nash import tuned_table_cell

    nash = tuned_table_cell(domain)
    if nash is None:
        return None
    return LostFactorsCell(domain=domain, pretrain=nash.pretrain, generator=nash.generator,
                           domain_overrides=tuple(nash.domain_overrides), n_signal=nash.n_signal,
                           adapter=tuple(sorted(nash.adapter_settings("nash_at").items())),
                           adapter_steps=nash.adapter_steps, adapter_batch_size=nash.adapter_batch_size,
                           adapter_hidden=nash.adapter_hidden, reference=nash.name)


def _stored_cells(domains: Sequence[str]):
    """``(cell, values)`` for each of ``domains`` whose lost-factor cell is stored and
    current in full mode (a domain whose searches still run, or whose cell is not stored, is skipped)."""
    from actlib.results import lookup

    for domain in domains:
        cell = lost_factors_cell(domain)
        values = None if cell is None else lookup(cell, "full").values
        if values is not None:
            yield cell, values


def summarise(domains: Sequence[str]) -> tuple[list[dict[str, Any]], str]:
    """Rows (one per domain: how many factors of each kind, over every seed; dead latents; the
    median joint R² of the factors that are not held; the factor most often absent) and a
    sentence, from the stored, current cells."""
    rows, totals = [], dict.fromkeys(FACTOR_KINDS, 0)
    worst_diff = 0.0
    for cell, values in _stored_cells(domains):
        counts = dict.fromkeys(FACTOR_KINDS, 0)
        joint_not_held, absent_by_factor = [], np.zeros(len(values["per_seed"][0]["factors"]), dtype=int)
        for row in values["per_seed"]:
            for j, (kind, joint) in enumerate(zip(row["factors"], row["joint_r2"], strict=True)):
                counts[kind] += 1
                absent_by_factor[j] += kind == "absent"
                if kind != "held":
                    joint_not_held.append(joint)
        most = int(absent_by_factor.argmax())
        for kind in FACTOR_KINDS:
            totals[kind] += counts[kind]
        worst_diff = max(worst_diff, values["stored_r2_max_diff"] or 0.0)
        rows.append({"domain": cell.domain, **counts,
                     "dead latents": sum(row["dead_latents"] for row in values["per_seed"]),
                     "joint R² of the factors not held": (float(np.median(joint_not_held)) if joint_not_held else None),
                     "most often absent": (f"s_{most} ({absent_by_factor[most]} of {len(values['per_seed'])} seeds)"
                                           if absent_by_factor[most] else "none"),
                     "source": f"ours: {cell.name} (the tuned Nash cell's ACF, retrained)"})
    if not rows:
        return rows, "no lost-factor diagnosis is stored yet"
    n = sum(totals.values())
    not_held = {kind: totals[kind] for kind in FACTOR_KINDS if kind != "held"}
    most = max(not_held, key=not_held.get)
    conclusion = ("every factor is held by one latent" if not any(not_held.values()) else
                  f"so most of the factors not held ({not_held[most]} of {sum(not_held.values())}) are {most}: "
                  f"{_MEANING[most]}")
    sentence = (f"of the {n} (seed, factor) pairs of {len(rows)} domains, {totals['held']} are held by one latent, "
                f"{totals['split']} split over several, {totals['mixed']} mixed (no latent alone, but all together "
                f"explain them) and {totals['absent']} absent (not even all the latents together explain them); "
                f"the retrained encoders {_reproduction(worst_diff)}; {conclusion}")
    return rows, sentence


#: Largest R² entry difference between retrained and stored encoders read as "the same encoders".
SAME_ENCODERS_R2 = 0.01


def _reproduction(worst_diff: float) -> str:
    if worst_diff <= SAME_ENCODERS_R2:
        return f"reproduce the stored R² matrices to within {worst_diff:.3f}"
    return (f"differ from the stored ones by up to {worst_diff:.2f} in an R² entry (training is deterministic on "
            f"one machine, not across CPU models), so these counts describe the retrained encoders, each seed's "
            f"numbers all from one pretraining")


_MEANING = {
    "split": "spread over several latents, the mixing a bijective adapter is built to undo",
    "mixed": "in the latents jointly but in a nonlinear mixing, which a bijective adapter could in principle undo",
    "absent": "missing from the encoder itself, out of reach of any adapter on frozen latents: that part of the "
              "gap lies in ACF's pretraining",
}


def oracle_gap(domains: Sequence[str]) -> tuple[list[dict[str, Any]], str]:
    """Rows (one per domain: the mean corrected d̄ over the seeds of tuned ACF, of its A+T adapter
    and of the linear oracle, all on the cell's retrained encoders) and a sentence with the IQMs
    over the domains, as Table 4.1
    aggregates, and the share of the oracle's gain over ACF that A+T realises."""
    from actlib.metrics import iqm_iqr

    rows = []
    for cell, values in _stored_cells(domains):
        mean = {key: float(np.mean([row[key] for row in values["per_seed"]]))
                for key in ("corrected_diag", "adapter_corrected_diag", "oracle_corrected_diag")}
        rows.append({"domain": cell.domain, "ACF": mean["corrected_diag"], "Nash A+T": mean["adapter_corrected_diag"],
                     "linear oracle": mean["oracle_corrected_diag"],
                     "source": f"ours: {cell.name} (retrained {cell.reference})"})
    if not rows:
        return rows, "no oracle is stored yet"
    iqm = {key: iqm_iqr([row[key] for row in rows])[0] for key in ("ACF", "Nash A+T", "linear oracle")}
    gain = iqm["linear oracle"] - iqm["ACF"]
    share = (f"; A+T realises {(iqm['Nash A+T'] - iqm['ACF']) / gain:.0%} of the oracle's gain over ACF"
             if gain > 0 else "; the oracle gains nothing over ACF")
    return rows, (f"over {len(rows)} domains the IQM of the corrected d̄ is {iqm['ACF']:.3f} for tuned ACF, "
                  f"{iqm['Nash A+T']:.3f} with its A+T adapter and {iqm['linear oracle']:.3f} with the linear "
                  f"oracle" + share)


def objective_ranks(domains: Sequence[str]) -> str:
    """A sentence: on how many seeds the A+T objective (Eq. 4.31, at each cell's own disagreement
    point) scores the linear oracle's map above the adapter the cell learned and above the
    identity, as fitted and with the oracle and the identity each at its best per-coordinate scales;
    how many of those best scales sit at :data:`LOG_SCALE_BOUND`; and the rescaled comparison at
    each ``d_f`` of :data:`FACTOR_DISAGREEMENTS` on every cell, from the stored cells."""
    own, by_disagreement, at_bound, n_scales = [], {d_f: [] for d_f in FACTOR_DISAGREEMENTS}, 0, 0
    for cell, values in _stored_cells(domains):
        for row in values["per_seed"]:
            own.append(row["objective"][cell.factor_disagreement])
            for d_f, scores in row["objective"].items():
                by_disagreement[d_f].append(scores)
            scales = np.abs(row["oracle_log_scales"])
            at_bound += int((scales >= LOG_SCALE_BOUND - 1e-3).sum())
            n_scales += len(scales)
    if not own:
        return "no objective check is stored yet"

    def above(scores: list[dict[str, float]], better: str, than: str) -> int:
        return sum(s[better] > s[than] for s in scores)

    n = len(own)
    fitted = above(own, "oracle", "adapter")
    fair = above(own, "oracle_rescaled", "identity_rescaled")
    verdict = ("at the scales it is fitted at, the factors' map is not what the objective prefers"
               if fitted <= n / 2 else "the objective prefers the factors' map at the scales it is fitted at")
    fairness = ("but with both maps at their best scales it does prefer the factors' map" if fair > n / 2 else
                "and with both maps at their best scales it still does not prefer the factors' map")
    rescaled_identity = above(own, "identity_rescaled", "adapter")
    scale = (f"; {at_bound} of the oracle's {n_scales} best log-scales sit at the search's bound ±{LOG_SCALE_BOUND:g}, "
             f"and rescaling alone lifts the identity above the learned adapter on {rescaled_identity} of {n} seeds "
             f"with its d̄ unchanged: Eq. 4.31 rises as the coordinates' scales spread apart (a Hoyer measure is "
             f"invariant to a common scale only), whatever the map does to the factors"
             if at_bound > n_scales / 2 else "")
    fixed = "; ".join(f"at d_f = {d_f.replace('-', ' − ')} on every cell, the rescaled oracle is above the rescaled "
                      f"identity on {above(scores, 'oracle_rescaled', 'identity_rescaled')}"
                      for d_f, scores in by_disagreement.items())
    return (f"the A+T objective scores the oracle's map above the learned adapter on {fitted} of {n} seeds and above "
            f"the identity on {above(own, 'oracle', 'identity')} (the learned adapter is above the identity on "
            f"{above(own, 'adapter', 'identity')}): {verdict}; {fairness} (above the identity, both at their best "
            f"scales, on {fair} of {n}; {fixed}){scale}")


def longer_training(domains: Sequence[str]) -> str:
    """A sentence: what :data:`LONGER_ADAPTER` times the adapter steps does to the A+T objective
    (at each cell's own ``d_f``, against the oracle at its best scales) and to the corrected d̄,
    from the stored cells."""
    from actlib.metrics import iqm_iqr

    rises, beats_oracle, changes, n = 0, 0, [], 0
    for cell, values in _stored_cells(domains):
        for row in values["per_seed"]:
            own = row["objective"][cell.factor_disagreement]
            longer = row["longer_adapter"]["objective"][cell.factor_disagreement]
            rises += longer > own["adapter"]
            beats_oracle += longer > own["oracle_rescaled"]
            changes.append(row["longer_adapter"]["corrected_diag"] - row["adapter_corrected_diag"])
            n += 1
    if not n:
        return "no longer adapter run is stored yet"
    median = float(np.median(changes))
    verdict = ("so the budget is a small part of the shortfall" if median > 0.01 else
               "so more steps of the same optimisation do not move d̄")
    return (f"trained {LONGER_ADAPTER}× longer, the adapter raises its objective on {rises} of {n} seeds and passes the "
            f"rescaled oracle's on {beats_oracle}; its corrected d̄ changes by a median of {median:+.3f} "
            f"(IQM {iqm_iqr(changes)[0]:+.3f}), {verdict}")


#: An adapter started at the oracle's map "stays" when its d̄ falls by less than this.
STAYS_DIAG = 0.05


def other_starts(domains: Sequence[str]) -> str:
    """A sentence: what the A+T adapter reaches from the oracle's map as fitted (its d̄ against the oracle's,
    its objective against the identity start's) and what picking among the identity and
    :data:`RESTARTS` random rotations by the objective (at each cell's own ``d_f``) does to d̄,
    from the stored cells."""
    drops, above_identity, picked_changes, picked_identity, n = [], 0, [], 0, 0
    for cell, values in _stored_cells(domains):
        d_f = cell.factor_disagreement
        for row in values["per_seed"]:
            started = row["oracle_start"]
            drops.append(started["corrected_diag"] - row["oracle_corrected_diag"])
            above_identity += started["objective"][d_f] > row["objective"][d_f]["adapter"]
            runs = [(row["objective"][d_f]["adapter"], row["adapter_corrected_diag"])]
            runs += [(r["objective"][d_f], r["corrected_diag"]) for r in row["restarts"]]
            best = max(range(len(runs)), key=lambda i: runs[i][0])
            picked_identity += best == 0
            picked_changes.append(runs[best][1] - row["adapter_corrected_diag"])
            n += 1
    if not n:
        return "no adapter run from other starts is stored yet"
    drop, change = float(np.median(drops)), float(np.median(picked_changes))
    stays = sum(d > -STAYS_DIAG for d in drops)
    if stays <= n / 2:
        start_verdict = "the objective's ascent leads off the factors' map even when it starts there"
    elif above_identity > n / 2:
        start_verdict = ("the factors' map is close to a local optimum of the objective, higher than the one the "
                         "identity start reaches: the start is what falls short")
    else:
        start_verdict = ("the factors' map is close to a local optimum of the objective, but a lower one than the "
                         "identity start reaches: the objective prefers other maps")
    restart_verdict = ("picking restarts by the objective is a remedy" if change > 0.01 else
                       "picking restarts by the objective does not help")
    return (f"started at the oracle's map, the adapter keeps its d̄ within {STAYS_DIAG} of the "
            f"oracle's on {stays} of {n} seeds (median change {drop:+.3f}) and ends with a higher objective than the "
            f"identity start on {above_identity}: {start_verdict}; among the identity and {RESTARTS} random "
            f"rotations, the run with the highest objective is the identity on {picked_identity} of {n} seeds and changes "
            f"d̄ by a median of {change:+.3f}: {restart_verdict}")


def scale_free(domains: Sequence[str]) -> str:
    """A sentence: the corrected d̄ of the A+T adapter trained with the scale-free ablation of the
    objective (``standardise_outputs``) against Algorithm 2's adapter and tuned ACF, as IQMs over
    the domains of the seed means (as Table 4.1 aggregates) and seed by seed, from the stored cells."""
    from actlib.metrics import iqm_iqr

    means, higher, n = {"ACF": [], "A+T": [], "scale-free A+T": []}, 0, 0
    for _cell, values in _stored_cells(domains):
        rows = values["per_seed"]
        means["ACF"].append(float(np.mean([r["corrected_diag"] for r in rows])))
        means["A+T"].append(float(np.mean([r["adapter_corrected_diag"] for r in rows])))
        means["scale-free A+T"].append(float(np.mean([r["standardised_adapter"]["corrected_diag"] for r in rows])))
        higher += sum(r["standardised_adapter"]["corrected_diag"] > r["adapter_corrected_diag"] for r in rows)
        n += len(rows)
    if not n:
        return "no scale-free adapter run is stored yet"
    iqm = {key: iqm_iqr(value)[0] for key, value in means.items()}
    gain = iqm["scale-free A+T"] - iqm["A+T"]
    verdict = ("removing the scale freedom helps the adapter" if gain > 0.01 and higher >= 2 * n / 3 else
               "removing the scale freedom costs the adapter" if gain < -0.01 and higher <= n / 3 else
               "removing the scale freedom changes little (no clear majority of seeds either way)")
    return (f"with the scale-free objective the adapter's corrected d̄ has an IQM over {len(means['ACF'])} domains of "
            f"{iqm['scale-free A+T']:.3f}, against {iqm['A+T']:.3f} with Algorithm 2's objective and {iqm['ACF']:.3f} "
            f"for tuned ACF, and is higher than Algorithm 2's on {higher} of {n} seeds: {verdict}")
