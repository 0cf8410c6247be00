"""Chapter 5's controlled runs (:mod:`actlib.experiments.camp_controls`)."""

import dataclasses

import numpy as np
import pytest

from actlib.experiments import camp as ch5
from actlib.experiments.camp_controls import (
    CONTROLS,
    CAMPControlsCell,
    final_success,
    paired_gap,
    run_controls,
)


def _tiny_cell(**overrides):
    return dataclasses.replace(ch5.make_cell(mode="quick"), seeds=(0,), n_data=48, n_heldout=32, camp_steps=3,
                               batch_size=16, n_goals=1, rounds=2, imagination_decisions=8, rollout_decisions=8,
                               ddqn_decisions=8, n_envs=4, n_eval=4, max_options=3, **overrides)


def test_paired_gap_counts_pairs_and_brackets_the_mean():
    a = np.array([[0.5, 0.25], [0.0, 1.0]])
    b = np.array([[0.25, 0.25], [0.5, 0.5]])
    gap = paired_gap(a, b)
    assert gap["mean"] == pytest.approx(np.mean([0.25, 0.0, -0.5, 0.5]))
    assert (gap["pairs"], gap["above"], gap["level"], gap["below"]) == (4, 2, 1, 1)
    assert gap["low"] <= gap["mean"] <= gap["high"]
    assert paired_gap(a, a) == {"mean": 0.0, "low": 0.0, "high": 0.0, "pairs": 4, "above": 0, "level": 4, "below": 0}
    assert paired_gap(b, a)["mean"] == pytest.approx(-gap["mean"])
    with pytest.raises(ValueError, match="one shape"):
        paired_gap(a, b[:1])


def test_final_success_reads_controls_and_main_cell_curves():
    curves = [[[(10, 0.0), (20, 0.5)], [(10, 0.25), (30, 1.0)]]]
    np.testing.assert_array_equal(final_success(curves), [[0.5, 1.0]])
    np.testing.assert_array_equal(final_success([[{"curve": c} for c in curves[0]]]), [[0.5, 1.0]])


def test_controls_cell_checks_its_arguments_and_names_its_config():
    base = _tiny_cell()
    cell = CAMPControlsCell(base=base, short_options=2)
    assert cell.name == "ch5_pinball_camp_controls" and cell.seeds == base.seeds and cell.controls == CONTROLS
    assert cell.config_hash != CAMPControlsCell(base=base, short_options=1).config_hash
    assert cell.config_hash != CAMPControlsCell(base=dataclasses.replace(base, seeds=(1,)), short_options=2).config_hash
    with pytest.raises(ValueError, match="controls"):
        CAMPControlsCell(base=base, controls=("camp", "dreamer"), short_options=2)
    with pytest.raises(ValueError, match="controls"):
        CAMPControlsCell(base=base, controls=("camp", "camp"), short_options=2)
    with pytest.raises(ValueError, match="short_options"):
        CAMPControlsCell(base=base, short_options=base.max_options + 1)
    with pytest.raises(TypeError, match="base"):
        CAMPControlsCell(base={"seeds": (0,)})
    full = [run.name for run in ch5.runs("full", domains=["pinball"])]
    assert full == ["ch5_pinball_camp", "ch5_pinball_camp_controls", "ch5_pinball_camp_controls_validation"]
    validation = ch5.runs("full", domains=["pinball"])[2]
    assert not set(validation.seeds) & set(ch5.make_cell(mode="full").seeds)  # never the reported seeds
    assert CAMPControlsCell(base=base, short_options=2, split="validation").config_hash != cell.config_hash
    with pytest.raises(ValueError, match="split"):
        CAMPControlsCell(base=base, short_options=2, split="../x")
    assert [run.name for run in ch5.runs("quick", methods=["controls"])] == []  # full mode only


def test_the_camp_and_state_controls_replicate_the_main_cell():
    """Same data, CAMP training, goals and seeds: the controls ``camp`` and ``ddqn_state`` are the
    main cell's two curves, and the other controls run on the same pairs."""
    base = _tiny_cell()
    main = ch5.run_cell(base, progress=False)
    controls = run_controls(CAMPControlsCell(base=base, short_options=1), progress=False)
    assert controls["goals"] == main["goals"]
    for control, method in (("camp", "camp"), ("ddqn_state", "ddqn")):
        got = [[g["curve"] for g in row] for row in controls["controls"][control]]
        want = [[[tuple(p) for p in g[method]] for g in row] for row in main["curves"]]
        assert [[[tuple(p) for p in c] for c in row] for row in got] == want
    assert [[g["camp_rounds"] for g in row] for row in main["curves"]] == \
        [[g["rounds"] for g in row] for row in controls["controls"]["camp"]]
    for control in CONTROLS:
        rows = controls["controls"][control]
        assert final_success(rows).shape == (1, 1) and len(rows[0][0]["curve"]) == base.rounds
        assert controls["summary"][control]["success"][0] == pytest.approx(final_success(rows).mean())
