"""ACF's run-to-run spread on the toy DBN domains, one ingredient at a time (Chapter 4, issue 19).

Seeds of one ACF setting span 0.55–0.90 of validation d̄ on the diagonal domain (stop 38), where the
thesis's Table 4.2 reports standard deviations of 0.04–0.26; :mod:`actlib.experiments.lost_factors`
finds the low seeds *split* a factor over two latents or lose it (*absent*, often beside a dead
latent). This controlled run asks which ingredient of our ACF makes a run split or lose a factor.

A :class:`SpreadRun` trains ACF's defaults (:func:`actlib.experiments.factorization.make_cell`,
all λ = 1) with one ingredient of :data:`INGREDIENTS` changed, with :data:`SEEDS` training seeds, on
the data and budget of the domain's ACF search (:func:`actlib.experiments.tuning.study_spec` on the
reference generator, :data:`actlib.experiments.nash.TABLE_4_1_GENERATOR`), and scores every seed on
the search's **validation** set (:class:`actlib.experiments.tuning.StudyData`): the corrected mean
diagonal d̄ (Eq. 4.32, the search's objective), the kind of every factor
(:func:`actlib.experiments.lost_factors.classify_factors`: held, split, mixed or absent, from the
per-latent R² matrix and the joint R² of all latents) and the number of dead latents. The evaluation
set is never touched: this picks nothing, but what it finds may pick a setting later.

:func:`compare` sets each ingredient's seeds against the defaults': the difference of the means
with a bootstrap 95% interval, and the standard deviations.

Results ``data/results/ch4_<domain>_acf_spread_<ingredient>.json``, values ``{"per_seed": [{"seed",
"corrected_diag", "diag", "r2", "joint_r2", "latent_std", "dead_latents", "factors"}], "timing_s"}``.
CLI: ``python -m actlib.reproduce ch4 --mode full --only ch4_dbn_diagonal_acf_spread_defaults ...``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from actlib.experiments.protocol import Run

__all__ = ["INGREDIENTS", "SEEDS", "REPLICATION_SEEDS", "REPLICATED", "replication", "SPREAD_ALPHA", "SPREAD_DOMAINS", "SpreadRun", "spread_runs", "stored_spread", "compare", "summarise"]

#: One change from ACF's defaults per ingredient (``make_cell`` overrides; ``method_config`` goes on
#: top of the defaults, so the 32 sampled negatives stay unless changed).
INGREDIENTS: dict[str, dict[str, Any]] = {
    "defaults": {},
    "linear_latents": {"method_config": {"encoder_bounded": False}},  # no tanh on z
    "all_negatives": {"method_config": {"n_negatives": None}},  # Algorithm 1's N - 1 in-batch negatives
    "no_noise": {"method_config": {"noise_std": 0.0}},  # Algorithm 1, line 3 off
    "more_noise": {"method_config": {"noise_std": 0.2}},
    "no_align": {"method_config": {"lambda_align": 0.0}},  # L_align off: what carries the factors?
    "strong_align": {"method_config": {"lambda_align": 4.0}},  # 4x the only term that favours a basis
    "batch_512": {"batch_size": 512},  # 4x the batch: less gradient noise per step
    "low_lr": {"learning_rate": 3e-4},
}
#: Training seeds of every ingredient (seed 0 is the searches' own, :data:`~actlib.experiments.tuning.TUNING_SEED`).
SEEDS = tuple(range(8))
#: Fresh seeds for a replication of the one lead of the first runs (:data:`REPLICATED`): the only
#: ingredient whose mean moved the same way on both domains, all in-batch negatives (Algorithm 1).
REPLICATION_SEEDS = tuple(range(8, 16))
REPLICATED = ("defaults", "all_negatives")
#: :func:`summarise` names an ingredient as narrowing the seeds' spread below this Brown–Forsythe p-value.
SPREAD_ALPHA = 0.05
#: The toy domains the spread is measured on: the two where the thesis's ACF is best (Table 4.2).
SPREAD_DOMAINS = ("dbn_diagonal", "dbn_dense_dag")


def _generator() -> str:
    from actlib.experiments.nash import TABLE_4_1_GENERATOR

    return TABLE_4_1_GENERATOR


@dataclasses.dataclass(frozen=True)
class SpreadRun(Run):
    """ACF's defaults with one ingredient changed, trained with several seeds (module docstring).

    Attributes:
        domain: a toy DBN domain.
        ingredient: a key of :data:`INGREDIENTS`.
        seeds: training seeds.
        steps, n_train, n_eval: the budget (None: the domain's ACF search's; small values for tests).
    """

    domain: str
    ingredient: str
    seeds: tuple[int, ...] = SEEDS
    steps: int | None = None
    n_train: int | None = None
    n_eval: int | None = None

    def __post_init__(self):
        from actlib.experiments.factorization import TOY_DBN_DOMAINS

        if self.domain not in TOY_DBN_DOMAINS:
            raise KeyError(f"domain must be a toy DBN domain {sorted(TOY_DBN_DOMAINS)}; got {self.domain!r}")
        if self.ingredient not in INGREDIENTS:
            raise KeyError(f"unknown ingredient {self.ingredient!r}; known: {sorted(INGREDIENTS)}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and at least one; got {self.seeds!r}")

    @property
    def name(self) -> str:
        """``ch4_<domain>_acf_spread_<ingredient>``; ``..._replication`` with :data:`REPLICATION_SEEDS`."""
        suffix = "_replication" if tuple(self.seeds) == REPLICATION_SEEDS else ""
        return f"ch4_{self.domain}_acf_spread_{self.ingredient}{suffix}"

    @property
    def spec(self):
        """The domain's ACF search's :class:`~actlib.experiments.tuning.StudySpec` (data, budget)."""
        from actlib.experiments.tuning import study_spec

        return study_spec("acf", self.domain, mode="quick", generator=_generator(), steps=self.steps,
                          n_train=self.n_train, n_eval=self.n_eval)

    def cell(self):
        """The :class:`~actlib.experiments.factorization.FactorizationCell` every seed trains."""
        from actlib.experiments.tuning import _trial_cell

        return _trial_cell(self.spec, INGREDIENTS[self.ingredient])

    def as_config(self) -> dict[str, Any]:
        from actlib.experiments.nash_report import HELD_R2

        cell = self.cell()
        return {"domain": self.domain, "ingredient": self.ingredient, "seeds": list(self.seeds),
                "spec": self.spec.attrs(), "cell": {**cell.as_config(), "config_hash": cell.config_hash},
                "scored_on": "validation", "held_r2": HELD_R2}

    @property
    def budget(self) -> str:
        return f"{len(self.seeds)} seed(s), {self.spec.steps} steps"

    def execute(self, *, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        """Train and score every seed on validation (module docstring)."""
        from actlib.experiments.lost_factors import classify_factors, dead_latents
        from actlib.experiments.nash_report import HELD_R2
        from actlib.experiments.tuning import TUNING_SEED, StudyData, cell_trainer
        from actlib.metrics import r2_matrix

        start = time.perf_counter()
        spec, cell = self.spec, self.cell()
        data = StudyData(spec)
        states = np.asarray(data.validation.state)
        rows = []
        for seed in self.seeds:
            trainer = cell_trainer(cell, data, seed=seed)
            finite = trainer.advance(spec.steps, math.gcd(*spec.report_steps, spec.steps))
            row: dict[str, Any] = {"seed": int(seed), "finite": bool(finite)}
            if finite:
                z = np.asarray(trainer.encode(data.validation.obs))
                entry = data.latent_scores(z)  # the search's scores and their R² matrix, fitted once
                scores, r2 = data.score(z, entry=entry), np.asarray(entry["r2"])
                joint = r2_matrix(z, states, z_blocks=[list(range(z.shape[1]))], seed=TUNING_SEED)[0]
                std = z.std(axis=0)
                row.update(corrected_diag=float(scores["value"]), diag=float(scores["diag"]), r2=r2.tolist(),
                           joint_r2=joint.tolist(), latent_std=std.tolist(), dead_latents=dead_latents(std),
                           factors=classify_factors(r2, joint, HELD_R2))
            rows.append(row)
            if progress:
                print(f"{self.name}: seed {seed}: d̄ {row.get('corrected_diag')} {row.get('factors')}", flush=True)
        return {"per_seed": rows, "timing_s": {"total": time.perf_counter() - start}}


def spread_runs(domains: Sequence[str] = SPREAD_DOMAINS) -> list[SpreadRun]:
    """Every ingredient's :class:`SpreadRun` on each of ``domains``, then the replication runs."""
    return [SpreadRun(domain, ingredient) for domain in domains for ingredient in INGREDIENTS] + [
        SpreadRun(domain, ingredient, seeds=REPLICATION_SEEDS) for domain in domains for ingredient in REPLICATED]


def stored_spread(domain: str, ingredient: str, seeds: Sequence[int] = SEEDS) -> dict[str, Any] | None:
    """The stored, current full-mode values of ``SpreadRun(domain, ingredient, seeds)``, or None."""
    from actlib.results import lookup

    return lookup(SpreadRun(domain, ingredient, seeds=tuple(seeds)), "full").values


def replication(domains: Sequence[str] = SPREAD_DOMAINS) -> str:
    """A sentence: on :data:`REPLICATION_SEEDS`, the mean difference of all in-batch negatives from
    the defaults with its bootstrap 95% interval, per domain stored, from the stored, current runs."""
    clauses = []
    for domain in domains:
        stored = {ingredient: stored_spread(domain, ingredient, REPLICATION_SEEDS) for ingredient in REPLICATED}
        if None in stored.values():
            continue
        defaults, row = compare(stored)
        low, high = row["interval"]
        verdict = "clear of zero" if low > 0 or high < 0 else "holding zero"
        clauses.append(f"on {domain.removeprefix('dbn_')} {row['difference']:+.3f} (95% CI [{low:+.3f}, {high:+.3f}], "
                       f"{verdict}; {row['mean']:.3f} against {defaults['mean']:.3f})")
    if not clauses:
        return "the replication is not stored yet"
    return (f"on {len(REPLICATION_SEEDS)} fresh seeds, all in-batch negatives against the defaults: "
            + "; ".join(clauses))


def _bootstrap_difference(a: np.ndarray, b: np.ndarray, *, seed: int, n: int = 10_000) -> tuple[float, float]:
    """95% percentile interval of ``mean(a) - mean(b)``, each resampled with replacement."""
    rng = np.random.default_rng(seed)
    draws = rng.choice(a, (n, len(a))).mean(axis=1) - rng.choice(b, (n, len(b))).mean(axis=1)
    low, high = np.percentile(draws, [2.5, 97.5])
    return float(low), float(high)


def _equal_spread_p(a: np.ndarray, b: np.ndarray) -> float:
    """Brown–Forsythe p-value (Levene's test about the medians) that ``a`` and ``b`` spread alike."""
    from scipy.stats import levene

    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return 1.0
    return float(levene(a, b, center="median").pvalue)


def _absent_p(kinds: Mapping[str, int], reference: Mapping[str, int]) -> float:
    """Two-sided Fisher exact p-value that absent factors are as frequent as in ``reference``."""
    from scipy.stats import fisher_exact

    table = [[kinds["absent"], sum(kinds.values()) - kinds["absent"]],
             [reference["absent"], sum(reference.values()) - reference["absent"]]]
    return float(fisher_exact(table).pvalue)


def _kinds(values: Mapping[str, Any]) -> dict[str, int]:
    """How many factors of each :data:`~actlib.experiments.lost_factors.FACTOR_KINDS` a run's
    finite seeds have."""
    from actlib.experiments.lost_factors import FACTOR_KINDS

    kinds = dict.fromkeys(FACTOR_KINDS, 0)
    for row in values["per_seed"]:
        for kind in row["factors"] if row["finite"] else ():
            kinds[kind] += 1
    return kinds


def _scores(values: Mapping[str, Any]) -> np.ndarray:
    """Every seed's validation d̄, a diverged seed's as 0."""
    return np.array([row["corrected_diag"] if row["finite"] else 0.0 for row in values["per_seed"]])


def compare(per_ingredient: Mapping[str, Mapping[str, Any]], *, seed: int = 0) -> list[dict[str, Any]]:
    """One row per ingredient of ``{ingredient: values}`` (a :class:`SpreadRun`'s values), the
    defaults first: ``{"ingredient", "n", "mean", "std", "min", "max", "difference", "interval",
    "spread_p", "kinds", "absent_p", "dead_latents", "diverged"}``.

    ``difference`` is the mean minus the defaults' mean, with its bootstrap 95% ``interval``;
    ``spread_p`` is the Brown–Forsythe p-value that the seeds spread as the defaults' do, and
    ``absent_p`` Fisher's exact p-value that a factor is absent as often as with the defaults (all
    None for the defaults; each per comparison, not corrected for the several ingredients).
    ``kinds`` counts the factors of the seeds that trained to finite losses; a seed that
    ``diverged`` scores d̄ = 0. Raises KeyError without a ``"defaults"`` entry.
    """
    if "defaults" not in per_ingredient:
        raise KeyError(f"compare needs the 'defaults' entry; got {sorted(per_ingredient)}")
    reference, reference_kinds = _scores(per_ingredient["defaults"]), _kinds(per_ingredient["defaults"])
    rows = []
    for ingredient in ["defaults", *(name for name in per_ingredient if name != "defaults")]:
        values = per_ingredient[ingredient]
        d, kinds = _scores(values), _kinds(values)
        finite = [row for row in values["per_seed"] if row["finite"]]
        is_reference = ingredient == "defaults"
        rows.append({"ingredient": ingredient, "n": len(d), "mean": float(d.mean()),
                     "std": float(d.std(ddof=1)) if len(d) > 1 else 0.0, "min": float(d.min()), "max": float(d.max()),
                     "difference": None if is_reference else float(d.mean() - reference.mean()),
                     "interval": None if is_reference else _bootstrap_difference(d, reference, seed=seed),
                     "spread_p": None if is_reference else _equal_spread_p(d, reference),
                     "kinds": kinds, "absent_p": None if is_reference else _absent_p(kinds, reference_kinds),
                     "dead_latents": sum(row["dead_latents"] for row in finite),
                     "diverged": len(values["per_seed"]) - len(finite)})
    return rows


def _describe(row: Mapping[str, Any]) -> str:
    low, high = row["interval"]
    return f"{row['ingredient']} ({row['difference']:+.3f}, 95% CI [{low:+.3f}, {high:+.3f}])"


def summarise(domains: Sequence[str] = SPREAD_DOMAINS) -> tuple[list[dict[str, Any]], str]:
    """Table rows (one per stored (domain, ingredient): mean ± std, range, difference from the
    defaults with its interval, the spread's p-value, factor kinds) and a sentence saying, per domain
    with its defaults stored, which ingredients move the mean with an interval clear of zero, which
    narrow the seeds' spread and which change how often a factor is absent (p < :data:`SPREAD_ALPHA`),
    from the stored, current runs."""
    from actlib.experiments.thesis_numbers import TABLE_4_2

    rows, clauses, missing = [], [], 0
    for domain in domains:
        stored = {ingredient: stored_spread(domain, ingredient) for ingredient in INGREDIENTS}
        missing += sum(values is None for values in stored.values())
        if stored["defaults"] is None:
            continue
        compared = compare({k: v for k, v in stored.items() if v is not None})
        for row in compared:
            interval = row["interval"]
            rows.append({"domain": domain, "ingredient": row["ingredient"], "seeds": row["n"],
                         "mean d̄": row["mean"], "std": row["std"], "min": row["min"], "max": row["max"],
                         "Δ mean": row["difference"], "spread p": row["spread_p"],
                         "95% CI of Δ": "" if interval is None else f"[{interval[0]:+.3f}, {interval[1]:+.3f}]",
                         **{kind: count for kind, count in row["kinds"].items()}, "absent p": row["absent_p"],
                         "dead latents": row["dead_latents"],
                         "source": f"ours: {SpreadRun(domain, row['ingredient']).name} (validation)"})
        defaults, others = compared[0], compared[1:]
        raise_ = [_describe(r) for r in others if r["interval"][0] > 0]
        lower = [_describe(r) for r in others if r["interval"][1] < 0]
        narrower = [r for r in others if r["std"] < defaults["std"] and r["spread_p"] < SPREAD_ALPHA]
        narrowest = min(others, key=lambda r: r["std"], default=None)
        held = defaults["kinds"]["held"], sum(defaults["kinds"].values())
        thesis_mean, thesis_std = TABLE_4_2["acf"][domain]["diag"]
        clause = (f"on {domain.removeprefix('dbn_')} the defaults' {defaults['n']} seeds score {defaults['mean']:.3f} ± {defaults['std']:.3f} "
                  f"({defaults['min']:.3f}–{defaults['max']:.3f}; {held[0]} of {held[1]} factors held; the thesis's "
                  f"tuned ACF, Table 4.2: {thesis_mean:.3f} ± {thesis_std:.3f} on its test set); "
                  + (f"raised by {', '.join(raise_)}" if raise_ else "no ingredient raises the mean clear of zero")
                  + (f"; lowered by {', '.join(lower)}" if lower else ""))
        if narrower:
            clause += "; narrower seeds (Brown–Forsythe p < {:g}) with {}".format(SPREAD_ALPHA, ", ".join(
                f"{r['ingredient']} (std {r['std']:.3f} against {defaults['std']:.3f}, p = {r['spread_p']:.2f})"
                for r in narrower))
        elif narrowest is not None and narrowest["std"] >= defaults["std"]:
            clause += "; no ingredient spreads the seeds less than the defaults"
        elif narrowest is not None:
            clause += (f"; no ingredient narrows the seeds' spread at p < {SPREAD_ALPHA:g} (Brown–Forsythe; the "
                       f"narrowest, {narrowest['ingredient']}: std {narrowest['std']:.3f} against "
                       f"{defaults['std']:.3f}, p = {narrowest['spread_p']:.2f})")
        fewer = [r for r in others if r["kinds"]["absent"] < defaults["kinds"]["absent"] and r["absent_p"] < SPREAD_ALPHA]
        more = [r for r in others if r["kinds"]["absent"] > defaults["kinds"]["absent"] and r["absent_p"] < SPREAD_ALPHA]
        for label, found in (("fewer", fewer), ("more", more)):
            if found:
                clause += f"; {label} absent factors (Fisher p < {SPREAD_ALPHA:g}) with " + ", ".join(
                    f"{r['ingredient']} ({r['kinds']['absent']} against {defaults['kinds']['absent']} of "
                    f"{sum(r['kinds'].values())}, p = {r['absent_p']:.3f})" for r in found)
        clauses.append(clause)
    if not clauses:
        return rows, "the spread runs are not stored yet"
    sentence = "; ".join(clauses)
    if missing:
        sentence += f" ({missing} of {len(domains) * len(INGREDIENTS)} runs not stored yet)"
    return rows, sentence
