"""Re-ranking a search's best candidates on more training seeds (actlib.experiments.rerank)."""

from __future__ import annotations

import dataclasses

import numpy as np
import optuna
import pytest

from actlib.experiments import nash, rerank, tuning
from actlib.experiments.factorization import make_cell

DOMAIN, GENERATOR = "dbn_diagonal", "reference"


def test_candidates_are_the_searchs_best_complete_trials_and_the_defaults():
    found = rerank.candidates("acf", DOMAIN, generator=GENERATOR)
    study = optuna.load_study(study_name=tuning.study_name("acf", DOMAIN, generator=GENERATOR),
                              storage=tuning._storage(tuning.journal_path("acf", DOMAIN, generator=GENERATOR)))
    complete = [t for t in sorted(study.trials, key=lambda t: t.number)[:tuning.TRIALS]
                if t.state == optuna.trial.TrialState.COMPLETE]
    expected = {f"trial {t.number}": t.value for t in sorted(complete, key=lambda t: -t.value)[:rerank.TOP]}
    assert {c["label"]: c["seed0"] for c in found if c["label"] != "defaults"} == pytest.approx(expected)
    defaults = next(c for c in found if c["label"] == "defaults")
    assert defaults["overrides"] == {} and defaults["seed0"] == tuning.stored_defaults_score("acf", DOMAIN, generator=GENERATOR)
    assert [c["seed0"] for c in found] == sorted((c["seed0"] for c in found), reverse=True)
    run = rerank.rerank_run("acf", DOMAIN, generator=GENERATOR)
    assert run.name == "ch4_dbn_diagonal_acf_reference_quick_rerank" and run.seeds == (0, *rerank.RERANK_SEEDS)
    assert [c["label"] for c in run.as_config()["candidates"]] == [c["label"] for c in found]


def test_a_rerank_scores_every_candidate_on_the_extra_seeds_and_picks_the_best_mean(monkeypatch):
    tiny = tuning.study_spec("acf", DOMAIN, generator=GENERATOR, steps=20, n_train=256, n_eval=128)
    monkeypatch.setattr(rerank, "study_spec", lambda *args, **kwargs: tiny)
    monkeypatch.setattr(rerank, "RERANK_SEEDS", (1,))
    values = rerank.RerankRun("acf", DOMAIN, generator=GENERATOR).execute(progress=False)
    rows = values["candidates"]
    assert len(rows) == len(rerank.candidates("acf", DOMAIN, generator=GENERATOR))
    for row in rows:
        assert set(row["validation"]) == {"0", "1"}
        assert row["mean"] == pytest.approx(np.mean(list(row["validation"].values())))
    assert values["pick"] == max(rows, key=lambda r: r["mean"])["label"]
    # seed 1 trains differently from seed 0: the extra seed is a new training, not a copy
    data = tuning.StudyData(tiny)
    cell = tuning._trial_cell(tiny, {})
    z = [tuning.cell_trainer(cell, data, seed=s) for s in (0, 1)]
    for trainer in z:
        trainer.advance(tiny.steps, 10)
    assert not np.allclose(z[0].encode(data.validation.obs), z[1].encode(data.validation.obs))


def test_a_reranked_cell_is_named_for_its_selection_and_refused_untuned():
    cell = make_cell(DOMAIN, "acf", mode="quick", tuned="x", generator=GENERATOR, selection="reranked")
    assert cell.name == f"ch4_{DOMAIN}_acf_tuned_reranked_reference"
    assert "selection" not in dataclasses.replace(cell, selection="").as_config()
    with pytest.raises(ValueError, match="selection"):
        make_cell(DOMAIN, "acf", mode="quick", selection="reranked")
    with pytest.raises(ValueError, match="selection"):
        make_cell(DOMAIN, "acf", mode="quick", tuned="x", selection="best")
    nash_cell = nash.make_nash_cell(DOMAIN, mode="quick", generator=GENERATOR, tuned="y")
    assert dataclasses.replace(nash_cell, pretrain=cell).name == f"ch4_{DOMAIN}_nash_tuned_reranked_reference"
    with pytest.raises(KeyError, match="domain"):
        nash.reranked_table_cell("taxi")
