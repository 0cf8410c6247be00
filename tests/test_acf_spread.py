"""ACF's run-to-run spread, one ingredient at a time (actlib.experiments.acf_spread)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from actlib.experiments import acf_spread, tuning
from actlib.experiments.lost_factors import FACTOR_KINDS

DOMAIN = "dbn_diagonal"
TINY = dict(steps=30, n_train=256, n_eval=128)


def test_each_ingredient_changes_only_its_own_settings_of_the_searchs_defaults_trial():
    defaults = acf_spread.SpreadRun(DOMAIN, "defaults").cell()
    search_defaults = tuning._trial_cell(tuning.study_spec("acf", DOMAIN, generator="reference"), {})
    assert defaults.config_hash == search_defaults.config_hash  # the search's own defaults trial
    base = {**defaults.as_config(), **dict(defaults.method_config)}
    for ingredient, overrides in acf_spread.INGREDIENTS.items():
        cell = acf_spread.SpreadRun(DOMAIN, ingredient).cell()
        changed = {k for k, v in {**cell.as_config(), **dict(cell.method_config)}.items() if base.get(k) != v}
        expected = {*overrides.get("method_config", {}), *(k for k in overrides if k != "method_config")}
        assert changed - {"method_config"} == expected, ingredient
        assert dict(cell.method_config)["n_negatives"] == (None if ingredient == "all_negatives" else 32)
    names = {run.name for run in acf_spread.spread_runs()}
    assert len(names) == (len(acf_spread.INGREDIENTS) + len(acf_spread.REPLICATED)) * len(acf_spread.SPREAD_DOMAINS)
    assert "ch4_dbn_dense_dag_acf_spread_no_noise" in names
    replication = acf_spread.SpreadRun(DOMAIN, "all_negatives", seeds=acf_spread.REPLICATION_SEEDS)
    assert replication.name == "ch4_dbn_diagonal_acf_spread_all_negatives_replication"
    assert not set(acf_spread.SEEDS) & set(acf_spread.REPLICATION_SEEDS)  # fresh seeds
    assert replication.as_config()["seeds"] == list(acf_spread.REPLICATION_SEEDS)


def test_a_spread_run_scores_each_seed_on_validation_as_the_search_does():
    run = acf_spread.SpreadRun(DOMAIN, "defaults", seeds=(0, 1), **TINY)
    values = run.execute(progress=False)
    rows = values["per_seed"]
    assert [row["seed"] for row in rows] == [0, 1] and all(row["finite"] for row in rows)
    data = tuning.StudyData(run.spec)
    for row in rows:
        trainer = tuning.cell_trainer(run.cell(), data, seed=row["seed"])
        trainer.advance(run.spec.steps, math.gcd(*run.spec.report_steps, run.spec.steps))
        assert row["corrected_diag"] == pytest.approx(data.score(trainer.encode(data.validation.obs))["value"], abs=1e-6)
        assert len(row["factors"]) == 4 and set(row["factors"]) <= set(FACTOR_KINDS)
        assert np.shape(row["r2"]) == (4, 4) and len(row["joint_r2"]) == 4
    assert rows[0]["corrected_diag"] != rows[1]["corrected_diag"]  # two trainings, not one copied


def test_compare_reports_differences_from_the_defaults_with_intervals():
    def values(scores, kinds=("held", "split", "held", "absent")):
        return {"per_seed": [{"seed": i, "finite": s is not None, "corrected_diag": s, "factors": list(kinds),
                              "dead_latents": 1} for i, s in enumerate(scores)]}

    rows = {r["ingredient"]: r for r in acf_spread.compare({
        "defaults": values([0.5, 0.6, 0.7, 0.6]),
        "better": values([0.8, 0.9, 0.85, 0.85], kinds=("held",) * 4),
        "diverging": values([0.6, None, 0.6, 0.6])})}
    assert rows["defaults"]["difference"] is None and rows["defaults"]["mean"] == pytest.approx(0.6)
    better = rows["better"]
    assert better["difference"] == pytest.approx(0.25)
    assert 0 < better["interval"][0] < 0.25 < better["interval"][1]
    assert better["kinds"] == {"held": 16, "split": 0, "mixed": 0, "absent": 0}
    diverging = rows["diverging"]
    assert diverging["diverged"] == 1 and diverging["mean"] == pytest.approx(0.45)  # a diverged seed scores 0
    assert sum(diverging["kinds"].values()) == 12 and diverging["dead_latents"] == 3
    assert rows["defaults"]["std"] == pytest.approx(np.std([0.5, 0.6, 0.7, 0.6], ddof=1))
    assert rows["defaults"]["spread_p"] is None and 0 < better["spread_p"] <= 1
    assert better["absent_p"] == pytest.approx(0.1012, abs=1e-4)  # Fisher: 0 of 16 absent against 4 of 16

    with pytest.raises(KeyError, match="defaults"):
        acf_spread.compare({"better": values([0.8])})


def test_bad_arguments_are_refused_by_name():
    with pytest.raises(KeyError, match="toy DBN"):
        acf_spread.SpreadRun("taxi", "defaults")
    with pytest.raises(KeyError, match="ingredient"):
        acf_spread.SpreadRun(DOMAIN, "bigger")
    with pytest.raises(ValueError, match="seeds"):
        acf_spread.SpreadRun(DOMAIN, "defaults", seeds=(1, 1))


def test_the_summary_names_the_ingredients_whose_interval_clears_zero(monkeypatch):
    def values(scores):
        return {"per_seed": [{"seed": i, "finite": True, "corrected_diag": s, "factors": ["held"] * 4,
                              "dead_latents": 0} for i, s in enumerate(scores)]}

    stored = {"defaults": values([0.5, 0.6, 0.7, 0.6]), "batch_512": values([0.8, 0.9, 0.85, 0.85]),
              "no_noise": values([0.55, 0.6, 0.65, 0.6]), "no_align": values([0.1, 0.2, 0.15, 0.15])}
    monkeypatch.setattr(acf_spread, "stored_spread", lambda domain, ingredient: (
        stored.get(ingredient) if domain == DOMAIN else None))
    rows, sentence = acf_spread.summarise((DOMAIN, "dbn_dense_dag"))
    assert [row["ingredient"] for row in rows] == ["defaults", "no_noise", "no_align", "batch_512"]
    assert "raised by batch_512 (+0.250" in sentence and "lowered by no_align (-0.450" in sentence
    assert "no_noise (" not in sentence.split("narrowest")[0]  # its interval holds zero
    assert "no ingredient narrows the seeds' spread at p < 0.05" in sentence  # four seeds: too few to tell
    assert "the narrowest, no_noise" in sentence
    assert f"({2 * len(acf_spread.INGREDIENTS) - 4} of {2 * len(acf_spread.INGREDIENTS)} runs not stored yet)" in sentence
    stored.clear()
    stored.update(defaults=values([0.5, 0.6, 0.7, 0.6]), no_noise=values([0.3, 0.6, 0.9, 0.6]))
    assert "no ingredient spreads the seeds less than the defaults" in acf_spread.summarise((DOMAIN,))[1]
    monkeypatch.setattr(acf_spread, "stored_spread", lambda domain, ingredient: None)
    assert acf_spread.summarise((DOMAIN,)) == ([], "the spread runs are not stored yet")


def test_a_clearly_narrower_ingredient_is_named_by_its_spread_test(monkeypatch):
    rng = np.random.default_rng(0)

    def values(scores):
        return {"per_seed": [{"seed": i, "finite": True, "corrected_diag": float(v), "factors": ["held"] * 4,
                              "dead_latents": 0} for i, v in enumerate(scores)]}

    stored = {"defaults": values(0.6 + 0.2 * rng.standard_normal(12)),
              "batch_512": values(0.6 + 0.01 * rng.standard_normal(12))}
    monkeypatch.setattr(acf_spread, "stored_spread", lambda domain, ingredient: stored.get(ingredient))
    _, sentence = acf_spread.summarise((DOMAIN,))
    assert "narrower seeds (Brown–Forsythe p < 0.05) with batch_512" in sentence


def test_an_ingredient_that_keeps_every_factor_is_named_by_its_absent_count(monkeypatch):
    def values(kinds):
        return {"per_seed": [{"seed": i, "finite": True, "corrected_diag": 0.5 + 0.01 * i, "factors": list(kinds),
                              "dead_latents": 0} for i in range(8)]}

    stored = {"defaults": values(("held", "absent", "split", "absent")), "no_align": values(("split",) * 4)}
    monkeypatch.setattr(acf_spread, "stored_spread", lambda domain, ingredient: stored.get(ingredient))
    _, sentence = acf_spread.summarise((DOMAIN,))
    assert "fewer absent factors (Fisher p < 0.05) with no_align (0 against 16 of 32" in sentence


def test_the_replication_reports_the_fresh_seeds_difference(monkeypatch):
    def values(scores):
        return {"per_seed": [{"seed": 8 + i, "finite": True, "corrected_diag": v, "factors": ["held"] * 4,
                              "dead_latents": 0} for i, v in enumerate(scores)]}

    stored = {"defaults": values([0.5, 0.6, 0.7, 0.6]), "all_negatives": values([0.8, 0.9, 0.85, 0.85])}
    seen = []

    def fake(domain, ingredient, seeds=acf_spread.SEEDS):
        seen.append(tuple(seeds))
        return stored[ingredient] if domain == DOMAIN else None

    monkeypatch.setattr(acf_spread, "stored_spread", fake)
    sentence = acf_spread.replication((DOMAIN, "dbn_dense_dag"))
    assert set(seen) == {acf_spread.REPLICATION_SEEDS}
    assert sentence.startswith("on 8 fresh seeds") and "on diagonal +0.250 (95% CI [" in sentence
    assert "clear of zero; 0.850 against 0.600" in sentence and "dense_dag" not in sentence
    monkeypatch.setattr(acf_spread, "stored_spread", lambda *args, **kwargs: None)
    assert acf_spread.replication() == "the replication is not stored yet"
