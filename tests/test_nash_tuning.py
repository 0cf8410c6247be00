"""The adapter searches of Nash-ACF (actlib.experiments.nash_tuning): spaces, pretraining on ACF's
pick, validation scores, picks, and the tuned Nash cell they give.

The searches here are tiny: a 2-trial ACF search on the reference diagonal domain (20 steps, 400
transitions) and 2-trial adapter searches of 5 steps on 128 signals.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from actlib.experiments import nash, nash_tuning, tuning
from actlib.experiments.factorization import training_subset
from actlib.methods.nash_acf import NashACFConfig, bargaining_objective

DOMAIN = "dbn_diagonal"
TINY_ACF = {"steps": 20, "n_train": 400, "n_eval": 300}
TINY_ADAPTER = {"adapter_steps": 5, "n_signal": 128}
VARIANTS = ("nash_at", "ws_at")


@pytest.fixture(scope="module")
def searched(tmp_path_factory):
    """ACF's finished 2-trial search and 2 trials of the A+T adapter searches, in one directory."""
    directory = tmp_path_factory.mktemp("adapter_search")
    patch = pytest.MonkeyPatch()
    patch.setattr(tuning, "TRIALS", 2)
    tuning.run_study("acf", DOMAIN, 2, directory=directory, progress=False, generator="reference", **TINY_ACF)
    nash_tuning.run_adapter_studies(DOMAIN, 2, variants=VARIANTS, directory=directory, progress=False, **TINY_ADAPTER)
    yield directory
    patch.undo()


def test_spaces_share_their_first_dimensions_and_leave_out_what_a_variant_cannot_feel():
    spaces = {v: nash_tuning.adapter_space(v) for v in nash.VARIANTS}
    for space in spaces.values():
        assert list(space)[:2] == list(nash_tuning.ADAPTER_SPACE)  # common random numbers
        assert set(space) <= set(nash.ADAPTER_FIELDS)
    assert "action_weight" in spaces["ws_at"] and all("action_weight" not in spaces[v] for v in nash.VARIANTS
                                                      if v != "ws_at")
    assert "factor_disagreement" not in spaces["nash_a"] and "factor_disagreement" not in spaces["ws_a"]
    assert "factor_disagreement" in spaces["nash_t"] and "factor_disagreement" in spaces["nash_at"]
    with pytest.raises(KeyError, match="variant"):
        nash_tuning.adapter_space("nash_everything")


def test_the_weighted_sum_weighs_the_action_players_and_the_nash_product_refuses_weights():
    u = {"action": np.array([1.0, 2.0]), "row": np.array([1.0, 1.5]), "col": np.array([2.0, 1.0])}
    weighted = bargaining_objective(u, disagreement=(4.0, 2.0), objective="weighted_sum", action_weight=0.5)
    np.testing.assert_allclose(weighted, 0.5 * (3.0 + 2.0) + (1.0 + 0.5 + 0.0 + 1.0), rtol=1e-6)
    unit = bargaining_objective(u, disagreement=(4.0, 2.0), objective="weighted_sum")
    np.testing.assert_allclose(unit, 3.0 + 2.0 + 1.0 + 0.5 + 0.0 + 1.0, rtol=1e-6)
    nash_value = bargaining_objective(u, disagreement=(4.0, 2.0), action_weight=0.5)  # ignored by the product
    np.testing.assert_allclose(nash_value, bargaining_objective(u, disagreement=(4.0, 2.0)), rtol=1e-6)
    with pytest.raises(ValueError, match="action_weight"):
        NashACFConfig(4, 9, objective="nash", action_weight=2.0)
    with pytest.raises(ValueError, match="action_weight"):
        NashACFConfig(4, 9, objective="weighted_sum", action_weight=0.0)


def test_an_adapter_search_needs_acf_s_finished_search(tmp_path):
    with pytest.raises(ValueError, match="python -m actlib.experiments.tuning --method acf"):
        nash_tuning.adapter_study_spec(DOMAIN, "nash_at", directory=tmp_path)
    with pytest.raises(KeyError, match="domain"):
        nash_tuning.adapter_study_spec("grid2d", "nash_at", directory=tmp_path)
    with pytest.raises(ValueError, match="generator"):
        nash_tuning.adapter_study_spec("taxi", "nash_at", generator="reference", directory=tmp_path)


def test_a_trial_is_the_adapter_trained_on_acf_s_pick_and_scored_on_validation(searched, monkeypatch):
    monkeypatch.setattr(tuning, "TRIALS", 2)
    shared = nash_tuning.AdapterSearchData(DOMAIN, n_signal=TINY_ADAPTER["n_signal"], directory=searched)
    pick = tuning.tuned_cell("acf", DOMAIN, (tuning.TUNING_SEED,), generator="reference", directory=searched)
    assert shared.cell == pick and shared.data.validation.obs.shape[0] == TINY_ACF["n_eval"]
    # the signals sit at the Nash cells' subset of the training data
    subset = training_subset(shared.data.train, TINY_ADAPTER["n_signal"], seed=pick.data_seed)
    assert shared.signals.z.shape == (TINY_ADAPTER["n_signal"], 4) and subset.obs.shape[0] == TINY_ADAPTER["n_signal"]
    summary = nash_tuning.adapter_summary(DOMAIN, "ws_at", directory=searched)
    assert summary["study"] == "ch4_dbn_diagonal_ws_at_reference_quick" and len(summary["trials"]) == 2
    assert summary["spec"]["pretrain_hash"] == pick.config_hash
    row = summary["trials"][0]
    assert set(row["settings"]) == set(nash.ADAPTER_FIELDS)
    method, result = nash.train_adapter("ws_at", shared.signals, n_factors=4, n_actions=shared.n_actions,
                                        steps=TINY_ADAPTER["adapter_steps"], batch_size=256, seed=tuning.TUNING_SEED,
                                        **row["settings"])
    again = shared.data.score(np.asarray(method.adapt(result.params, shared.validation_latents)))
    assert row["value"] == pytest.approx(again["value"], abs=1e-6)   # deterministic, on validation data
    assert summary["best"]["value"] == max(r["value"] for r in summary["trials"])
    json.dumps(summary)


def test_the_tuned_nash_cell_trains_acf_s_pick_with_each_variant_s_own_pick(searched, monkeypatch):
    monkeypatch.setattr(tuning, "TRIALS", 3)
    assert nash_tuning.tuned_nash_cell(DOMAIN, (0, 1), variants=VARIANTS, directory=searched) is None
    monkeypatch.setattr(tuning, "TRIALS", 2)
    assert nash_tuning.tuned_nash_cell(DOMAIN, (0, 1), directory=searched) is None  # other variants unsearched
    cell = nash_tuning.tuned_nash_cell(DOMAIN, (0, 1), variants=VARIANTS, directory=searched)
    assert cell.name == "ch4_dbn_diagonal_nash_tuned_reference" and cell.seeds == (0, 1)
    assert cell.pretrain == tuning.tuned_cell("acf", DOMAIN, (0, 1), generator="reference", directory=searched)
    for variant in VARIANTS:
        best = nash_tuning.adapter_summary(DOMAIN, variant, directory=searched)["best"]["settings"]
        assert cell.adapter_settings(variant) == best
    assert (cell.adapter_steps, cell.n_signal) == (TINY_ADAPTER["adapter_steps"], TINY_ADAPTER["n_signal"])
    values = nash.run_nash_cell(cell, progress=False)
    assert set(values["variants"]) == set(VARIANTS) and values["generator"] == "reference"


def test_variant_settings_enter_the_config_only_when_given():
    cell = nash.make_nash_cell(DOMAIN, mode="quick", generator="reference")
    assert "variant_settings" not in cell.as_config() and "tuned" not in cell.as_config()
    assert cell.adapter_settings("ws_at") == {"adapter_learning_rate": cell.adapter_learning_rate,
                                              "adapter_layers": 0, "factor_disagreement": "K", "action_weight": 1.0}
    tuned = nash.make_nash_cell(DOMAIN, mode="quick", generator="reference",
                                variant_settings=(("ws_at", (("action_weight", 2.0),)),))
    assert tuned.adapter_settings("ws_at")["action_weight"] == 2.0 and tuned.config_hash != cell.config_hash
    assert tuned.adapter_settings("nash_at")["action_weight"] == 1.0
    with pytest.raises(KeyError, match="adapter settings"):
        nash.make_nash_cell(DOMAIN, mode="quick", variant_settings=(("ws_at", (("steps", 2),)),))
    with pytest.raises(KeyError, match="not a variant"):
        nash.make_nash_cell(DOMAIN, mode="quick", variants=("nash_at",),
                            variant_settings=(("ws_at", (("action_weight", 2.0),)),))


@pytest.mark.parametrize("domain, defaults_win", [("dbn_diagonal", True), ("dbn_dense_dag", False)])
def test_chapter_4_s_pick_is_the_better_of_the_search_and_the_defaults_trial(domain, defaults_win, monkeypatch):
    # committed journals and defaults trials: on diagonal ACF's defaults (validation d̄ 0.894) beat
    # the 16 random trials' best (0.785); on dense_dag the search wins (0.767 against 0.647)
    monkeypatch.setattr(tuning, "TRIALS", 16)  # the committed searches' size (the `searched` fixture shrinks it)
    best = tuning.summary("acf", domain, generator="reference")["best_validation"]["value"]
    defaults = tuning.stored_defaults_score("acf", domain, generator="reference")
    assert (defaults > best) == defaults_win
    pick = tuning.picked_cell("acf", domain, (0, 1), generator="reference")
    search = tuning.tuned_cell("acf", domain, (0, 1), generator="reference")
    untuned = nash.make_nash_cell(domain, mode="quick", generator="reference").pretrain
    assert (pick == search) != defaults_win
    assert (dict(pick.method_config) == dict(untuned.method_config)) == defaults_win


def test_a_search_in_another_folder_is_picked_on_its_trials_alone(searched, monkeypatch):
    monkeypatch.setattr(tuning, "TRIALS", 2)
    assert tuning.picked_cell("acf", DOMAIN, (0,), generator="reference", directory=searched) == tuning.tuned_cell(
        "acf", DOMAIN, (0,), generator="reference", directory=searched)


def test_table_4_3_s_tuned_cell_waits_for_its_adapter_search(tmp_path):
    # Chapter 3's Taxi ACF search is finished and committed; without an adapter search no tuned
    # Table 4.3 cell exists, and a baseline has none at all.
    import shutil

    shutil.copy(tuning.journal_path("acf", "taxi"), tmp_path)
    assert tuning.tuned_cell("acf", "taxi", (0,), directory=tmp_path) is not None
    assert nash_tuning.tuned_nash_cell("taxi", (0,), generator="current", variants=("nash_at",),
                                       directory=tmp_path) is None
    with pytest.raises(ValueError, match="method"):
        nash.tuned_table_cell("taxi", "gcl")
    with pytest.raises(KeyError, match="domain"):
        nash.tuned_table_cell("grid2d")


def test_a_diverging_adapter_is_pruned_not_retried_forever(searched, monkeypatch, tmp_path):
    import shutil

    from actlib.train import TrainingDivergedError

    monkeypatch.setattr(tuning, "TRIALS", 2)
    for name in ("acf",):
        shutil.copy(tuning.journal_path(name, DOMAIN, directory=searched, generator="reference"), tmp_path)

    def diverge(*args, **kwargs):
        raise TrainingDivergedError("loss became nan at step 3 (seed 0)", None)

    monkeypatch.setattr(nash_tuning, "train_adapter", diverge)
    nash_tuning.run_adapter_study(DOMAIN, "nash_t", 2, directory=tmp_path, progress=False, **TINY_ADAPTER)
    rows = nash_tuning.adapter_summary(DOMAIN, "nash_t", directory=tmp_path)["trials"]
    assert [r["state"] for r in rows] == ["PRUNED", "PRUNED"]
    assert nash_tuning.adapter_summary(DOMAIN, "nash_t", directory=tmp_path)["best"] is None
