"""Chapter 6's cube objective control (:mod:`actlib.experiments.nms_objectives`)."""

import dataclasses

import pytest

from actlib.experiments.nms import _run_cube, make_cube_cell
from actlib.experiments.nms_objectives import CubeObjectivesCell, lowers_off_max, run_objectives
from actlib.methods.phase_nash import PHASE_OBJECTIVES


def _tiny_cube():
    return dataclasses.replace(make_cube_cell("cube-double", "quick"), n_train=400, n_eval=300, steps=5,
                               adapter_steps=3, n_signal=64)


def test_objectives_cell_checks_its_arguments_and_names_its_config():
    cube = _tiny_cube()
    cell = CubeObjectivesCell(cube=cube)
    assert cell.name == "ch6_cube_double_nms_objectives" and cell.seeds == cube.seeds and cell.steps == cube.steps
    assert cell.objectives == PHASE_OBJECTIVES
    assert cell.config_hash != CubeObjectivesCell(cube=cube, objectives=("phase_nash",)).config_hash
    assert cell.config_hash != CubeObjectivesCell(cube=dataclasses.replace(cube, adapter_steps=4)).config_hash
    with pytest.raises(ValueError, match="objectives"):
        CubeObjectivesCell(cube=cube, objectives=("phase_nash", "sum"))
    with pytest.raises(ValueError, match="objectives"):
        CubeObjectivesCell(cube=cube, objectives=())
    with pytest.raises(TypeError, match="cube"):
        CubeObjectivesCell(cube="cube-double")


def test_the_phase_product_replicates_table_6_2s_cell():
    """Same data, energies, signals and adapter budget: the encoder's and Eq. 6.12's scores are
    the table cell's, and every objective is scored on every seed."""
    cube = _tiny_cube()
    table = _run_cube(cube, progress=False)
    values = run_objectives(CubeObjectivesCell(cube=cube), progress=False)
    for score in ("diag", "off_mean", "off_max"):
        assert values["summary"][f"acf_{score}"] == table["summary"][f"acf_{score}"]
        assert values["summary"][f"phase_nash_{score}"] == table["summary"][f"nms_acf_{score}"]
    moves = lowers_off_max(values)
    assert set(moves) == set(PHASE_OBJECTIVES)
    for name, move in moves.items():
        assert move["seeds"] == len(cube.seeds) and 0 <= move["lowered_on"] <= move["seeds"]
        assert move["change"] == pytest.approx(move["adapted"] / move["acf"] - 1.0)
        assert move["adapted"] == pytest.approx(values["summary"][f"{name}_off_max"][0])


@pytest.mark.parametrize("env_name", ["cube-double", "cube-triple"])
def test_stored_cube_cells_were_computed_on_the_data_collected_today(env_name):
    """A config hash names the settings, not the collector's code: the stored Table 6.2 cell must
    hold the phase counts of the training data the current code collects (cells stored from an
    older collector once read as current)."""
    import numpy as np

    from actlib.envs.cube import collect_cube
    from actlib.results import load_result

    cell = make_cube_cell(env_name, "full")
    counts = np.bincount(collect_cube(env_name, cell.n_train, seed=cell.data_seed).phase).tolist()
    stored = load_result(cell.name)["values"]["phase_counts_train"]
    assert counts == stored[:len(counts)] and not any(stored[len(counts):])


@pytest.mark.parametrize("tuned", [False, True])
def test_stored_taxi_cells_were_computed_on_the_data_collected_today(tuned):
    """Table 6.1's stored cells, like the cube cells, must come from today's collector: the
    factor baselines b_j of the evaluation states they stored are recomputed from a fresh collection."""
    import numpy as np

    from actlib.experiments.factorization import cell_data
    from actlib.experiments.nms import make_taxi_cell, make_tuned_taxi_cell
    from actlib.metrics import baseline_r2
    from actlib.results import load_result

    cell = make_tuned_taxi_cell() if tuned else make_taxi_cell("full", seeds=(0, 1))
    if cell is None:
        pytest.skip("Chapter 3's Taxi ACF search has not picked a configuration")
    pretrain = cell.pretrain
    states = cell_data(pretrain, pretrain.n_eval, seed=pretrain.data_seed + 1).state
    stored = load_result(cell.name)
    assert stored["config"]["config_hash"] == cell.config_hash
    np.testing.assert_allclose(baseline_r2(states, seed=pretrain.data_seed), stored["values"]["baseline_r2"],
                               atol=1e-6)


def test_leakage_by_factor_finds_the_column_an_adapter_moves():
    """Two seeds of 2 latent blocks x 2 factor blocks: the adapter raises factor "a"'s column only."""
    import numpy as np

    from actlib.experiments.nms_objectives import leakage_by_factor
    from actlib.metrics import hungarian_align

    def row(seed, raw, corrected):
        aligned, _ = hungarian_align(np.asarray(corrected))
        return {"seed": seed, "r2": raw, "corrected": {"r2": corrected, "r2_aligned": aligned.tolist()}}

    values = {"factor_blocks": ["a", "b"], "methods": {
        "acf": {"per_seed": [row(0, [[0.5, 0.2], [0.3, 0.2]], [[0.2, 0.0], [0.0, 0.0]]),
                             row(1, [[0.5, 0.2], [0.3, 0.2]], [[0.0, 0.0], [0.0, 0.0]])]},
        "nms_acf": {"per_seed": [row(0, [[0.7, 0.2], [0.5, 0.2]], [[0.4, 0.0], [0.2, 0.0]]),
                                 row(1, [[0.6, 0.2], [0.4, 0.2]], [[0.3, 0.0], [0.1, 0.0]])]}}}
    found = leakage_by_factor(values)
    assert found["factors"] == ["a", "b"] and found["seeds"] == 2
    assert found["raw_change"]["a"] == pytest.approx(0.15) and found["raw_change"]["b"] == pytest.approx(0.0)
    assert found["corrected_share"]["acf"] == {"a": 0.5, "b": 0.0}  # seed 1's all-zero matrix counts as no share
    assert found["corrected_share"]["nms_acf"] == {"a": 1.0, "b": 0.0}
    assert found["o_max_column"]["acf"] == {"a": 0, "b": 0, None: 2}
    assert found["o_max_column"]["nms_acf"] == {"a": 2, "b": 0, None: 0}
    values["methods"]["nms_acf"]["per_seed"].pop()
    with pytest.raises(ValueError, match="same"):
        leakage_by_factor(values)
