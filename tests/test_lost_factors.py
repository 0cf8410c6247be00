"""Where ACF's lost factors go (:mod:`actlib.experiments.lost_factors`): the classification, a tiny
retrained cell, and the chapter's cells on the committed tuned Nash cells."""

from __future__ import annotations

import numpy as np
import pytest

from actlib.experiments import lost_factors
from actlib.experiments.factorization import TOY_DBN_DOMAINS, make_cell


def test_each_factor_is_held_split_mixed_or_absent():
    # columns: one latent explains s_0; s_1 is spread over two latents; s_2 only jointly; s_3 nowhere
    r2 = np.array([[0.95, 0.45, 0.10, 0.05],
                   [0.00, 0.40, 0.20, 0.10],
                   [0.02, 0.01, 0.30, 0.00]])
    joint = np.array([0.97, 0.90, 0.85, 0.30])
    assert lost_factors.classify_factors(r2, joint, 0.8) == ["held", "split", "mixed", "absent"]
    assert lost_factors.classify_factors(r2, joint, 0.2) == ["held", "held", "held", "mixed"]
    with pytest.raises(ValueError, match="joint_r2"):
        lost_factors.classify_factors(r2, joint[:3], 0.8)


def test_the_linear_oracle_undoes_an_affine_mixing_exactly():
    rng = np.random.default_rng(0)
    s_fit, s = rng.normal(size=(200, 3)), rng.normal(size=(50, 3))
    mixing, shift = rng.normal(size=(3, 3)), rng.normal(size=3)
    weights, bias = lost_factors.linear_oracle(s_fit @ mixing + shift, s_fit)
    np.testing.assert_allclose((s @ mixing + shift) @ weights + bias, s, atol=1e-9)
    np.testing.assert_allclose(weights, np.linalg.inv(mixing), atol=1e-9)
    with pytest.raises(ValueError, match="z_fit"):
        lost_factors.linear_oracle(s_fit, s_fit[:10])


def test_the_best_rescaling_finds_the_scales_a_scale_sensitive_objective_wants():
    # an objective of the Jacobian's row norms, highest when row i has norm i + 1: a rescaling reaches it
    jacobian = np.array([[2.0, 0.0], [0.5, 1.0]])
    target = np.array([1.0, 2.0])

    def objective(_signals, jac):
        return -float(np.square(np.linalg.norm(jac, axis=1) - target).sum())

    best, log_scales = lost_factors.best_rescaling(objective, None, jacobian)
    assert objective(None, jacobian) < best <= 0.0 and best > -1e-6
    assert best == pytest.approx(objective(None, np.exp(log_scales)[:, None] * jacobian))
    # a target beyond the bound is reached only up to it
    far = np.array([1.0, 1e3])
    _, bounded = lost_factors.best_rescaling(lambda _s, jac: -float(np.square(np.linalg.norm(jac, axis=1) - far).sum()),
                                             None, jacobian)
    assert np.all(np.abs(bounded) <= lost_factors.LOG_SCALE_BOUND + 1e-9)


def test_eq_4_31_does_not_see_a_relabelling_or_a_common_scale_of_the_coordinates():
    # every player's Hoyer measure is scale-free and the players are summed, so permuting the map's
    # outputs or scaling all of them alike leaves the objective unchanged; a per-coordinate scale does not
    from actlib.methods.nash_acf import SparsitySignals

    rng = np.random.default_rng(1)
    n, k, a = 64, 3, 4
    signals = SparsitySignals(z=None, z_next=None, cross_hessian=rng.normal(size=(n, k, k)),
                              score_difference=rng.normal(size=(n, a - 1, k)))
    jacobian = rng.normal(size=(k, k))
    for d_f in ("K", "K-1"):
        objective = lost_factors._objective_of(k, a, d_f)
        base = objective(signals, jacobian)
        assert objective(signals, jacobian[[2, 0, 1]]) == pytest.approx(base, rel=1e-4)
        assert objective(signals, 3.0 * jacobian) == pytest.approx(base, rel=1e-4)
        assert objective(signals, np.diag([1.0, 4.0, 0.25]) @ jacobian) != pytest.approx(base, rel=1e-3)


def test_a_tiny_cell_scores_every_seed_and_factor():
    pretrain = make_cell("dbn_diagonal", "acf", mode="quick", seeds=(0, 1), steps=30, n_train=512, n_eval=256,
                         generator="reference")
    adapter = (("action_weight", 1.0), ("adapter_layers", 0), ("adapter_learning_rate", 3e-3),
               ("factor_disagreement", "K"))
    cell = lost_factors.LostFactorsCell(domain="dbn_diagonal", pretrain=pretrain, generator="reference",
                                        domain_overrides=(), n_signal=256, adapter=adapter, adapter_steps=20,
                                        adapter_batch_size=64, adapter_hidden=16, reference=None)
    assert cell.name == "ch4_dbn_diagonal_acf_lost_factors" and cell.seeds == (0, 1)
    values = cell.execute(progress=False)
    again = cell.execute(progress=False)
    assert [row["seed"] for row in values["per_seed"]] == [0, 1] and values["stored_r2_max_diff"] is None
    for row, repeat in zip(values["per_seed"], again["per_seed"], strict=True):
        r2, joint = np.asarray(row["r2"]), np.asarray(row["joint_r2"])
        assert r2.shape == (4, 4) and joint.shape == (4,) and len(row["latent_std"]) == 4
        assert set(row["factors"]) <= set(lost_factors.FACTOR_KINDS) and len(row["factors"]) == 4
        assert all(0.0 <= row[key] <= 1.0 for key in ("corrected_diag", "adapter_corrected_diag", "oracle_corrected_diag"))
        assert set(row["objective"]) == {"K", "K-1"}
        for scores in row["objective"].values():
            assert set(scores) == {"identity", "oracle", "oracle_rescaled", "identity_rescaled", "adapter"}
            assert all(np.isfinite(list(scores.values()))) and scores["oracle_rescaled"] >= scores["oracle"]
            assert scores["identity_rescaled"] >= scores["identity"]
        # d_f = K never clips a gain, so the smaller disagreement point can only lower the objective
        assert all(row["objective"]["K-1"][m] < row["objective"]["K"][m] for m in ("identity", "oracle"))
        longer = row["longer_adapter"]
        assert longer["steps"] == lost_factors.LONGER_ADAPTER * 20 and 0.0 <= longer["corrected_diag"] <= 1.0
        assert set(longer["objective"]) == {"K", "K-1"} and all(np.isfinite(list(longer["objective"].values())))
        assert len(row["oracle_log_scales"]) == 4
        assert all(abs(u) <= lost_factors.LOG_SCALE_BOUND + 1e-9 for u in row["oracle_log_scales"])
        started = row["oracle_start"]
        assert started["start_objective"] == row["objective"]["K"]["oracle"]
        assert 0.0 <= started["corrected_diag"] <= 1.0 and set(started["objective"]) == {"K", "K-1"}
        assert len(row["restarts"]) == lost_factors.RESTARTS
        assert all(0.0 <= r["corrected_diag"] <= 1.0 and set(r["objective"]) == {"K", "K-1"} for r in row["restarts"])
        standardised = row["standardised_adapter"]
        assert 0.0 <= standardised["corrected_diag"] <= 1.0 and set(standardised["objective"]) == {"K", "K-1"}
        assert row == repeat  # the same seed, data and regressor: the same numbers


def test_the_chapter_s_cells_retrain_the_tuned_nash_cells_pretraining():
    from actlib.experiments.nash import tuned_table_cell

    for domain in TOY_DBN_DOMAINS:
        cell, nash = lost_factors.lost_factors_cell(domain), tuned_table_cell(domain)
        assert cell.pretrain == nash.pretrain and cell.generator == nash.generator == "reference"
        assert cell.reference == nash.name and cell.seeds == nash.pretrain.seeds and cell.n_signal == nash.n_signal
        assert dict(cell.adapter) == nash.adapter_settings("nash_at")
        assert cell.factor_disagreement == nash.adapter_settings("nash_at")["factor_disagreement"]
        assert (cell.adapter_steps, cell.adapter_batch_size, cell.adapter_hidden) == (
            nash.adapter_steps, nash.adapter_batch_size, nash.adapter_hidden)


def test_random_rotations_are_orthogonal_distinct_and_reproducible():
    rotations = lost_factors._random_rotations(4, 3, seed=5)
    for q in rotations:
        np.testing.assert_allclose(q @ q.T, np.eye(4), atol=1e-12)
    assert not np.allclose(rotations[0], rotations[1])
    np.testing.assert_array_equal(rotations[2], lost_factors._random_rotations(4, 3, seed=5)[2])


def _row(*, oracle_diag, started_diag, started_objective, adapter_objective, adapter_diag, restarts):
    return {"oracle_corrected_diag": oracle_diag, "adapter_corrected_diag": adapter_diag,
            "objective": {"K-1": {"adapter": adapter_objective}},
            "oracle_start": {"corrected_diag": started_diag, "objective": {"K-1": started_objective}},
            "restarts": [{"objective": {"K-1": o}, "corrected_diag": d} for o, d in restarts]}


def test_other_starts_reads_the_start_and_the_restart_picked_by_the_objective(monkeypatch):
    class Cell:
        factor_disagreement = "K-1"

    def stored(rows):
        monkeypatch.setattr(lost_factors, "_stored_cells", lambda domains: iter([(Cell(), {"per_seed": rows})]))

    # from the oracle the adapter stays and beats the identity start; the best restart by objective (5.0) has d̄ 0.9
    stays = _row(oracle_diag=0.8, started_diag=0.79, started_objective=6.0, adapter_objective=4.0, adapter_diag=0.5,
                 restarts=[(3.0, 0.99), (5.0, 0.9)])
    stored([stays, stays])
    sentence = lost_factors.other_starts(["any"])
    assert "on 2 of 2 seeds" in sentence and "the start is what falls short" in sentence
    assert "is the identity on 0 of 2 seeds" in sentence and "+0.400" in sentence and "is a remedy" in sentence
    # it walks away from the oracle's map, and the identity start has the highest objective
    leaves = _row(oracle_diag=0.8, started_diag=0.5, started_objective=6.0, adapter_objective=7.0, adapter_diag=0.5,
                  restarts=[(3.0, 0.99)])
    stored([leaves])
    sentence = lost_factors.other_starts(["any"])
    assert "leads off the factors' map" in sentence and "is the identity on 1 of 1 seeds" in sentence
    assert "does not help" in sentence
    stored([])
    assert lost_factors.other_starts(["any"]).startswith("no adapter run")


def test_scale_free_compares_the_ablation_with_algorithm_2_seed_by_seed(monkeypatch):
    def row(acf, adapter, standardised):
        return {"corrected_diag": acf, "adapter_corrected_diag": adapter,
                "standardised_adapter": {"corrected_diag": standardised, "objective": {}}}

    rows = [row(0.5, 0.6, 0.8), row(0.5, 0.6, 0.7), row(0.5, 0.6, 0.5)]
    monkeypatch.setattr(lost_factors, "_stored_cells", lambda domains: iter([(None, {"per_seed": rows})]))
    sentence = lost_factors.scale_free(["any"])
    assert "of 0.667, against 0.600" in sentence and "on 2 of 3 seeds" in sentence and "helps the adapter" in sentence
    monkeypatch.setattr(lost_factors, "_stored_cells", lambda domains: iter([]))
    assert lost_factors.scale_free(["any"]).startswith("no scale-free")
