"""Whether a search fits its training seed (actlib.experiments.seed_selection): ranks, counts, verdicts."""

from __future__ import annotations

import pytest

from actlib.experiments import seed_selection


def test_seed_rank_counts_the_seeds_above_and_names_a_missing_seed():
    assert seed_selection.seed_rank({0: 0.9, 1: 0.5, 2: 0.95}) == 2
    assert seed_selection.seed_rank({0: 0.5, 1: 0.5}) == 1  # a tie counts in its favour
    with pytest.raises(KeyError, match="seed 0"):
        seed_selection.seed_rank({1: 0.5, 2: 0.6})


def test_rank_rows_skip_runs_without_the_seed_or_a_second_seed():
    rows = seed_selection.rank_rows({"a": {0: 0.8, 1: 0.4, 2: 0.6}, "b": {0: 0.5}, "c": {1: 0.5, 2: 0.6}}, source="t")
    assert [r["run"] for r in rows] == ["a"]
    assert rows[0]["rank of the search's seed"] == 1 and rows[0]["other seeds' mean"] == pytest.approx(0.5)


def _rows(ranks, seeds=5):
    return [{"rank of the search's seed": r, "seeds": seeds, "its score": 0.0, "other seeds' mean": 0.0} for r in ranks]


def test_the_verdict_follows_the_binomial_test_of_the_best_counts():
    lucky, fair = _rows([1] * 15 + [3] * 5), _rows([1, 2, 3, 4, 5] * 4)
    assert seed_selection.best_count_p(lucky) < seed_selection.SIGNIFICANCE < seed_selection.best_count_p(fair)
    assert "far more often than chance" in seed_selection.verdict(lucky, fair)
    assert "no sign" in seed_selection.verdict(fair, fair)
    assert "not the searches' doing" in seed_selection.verdict(lucky, lucky)
    assert "not both stored" in seed_selection.verdict([], fair)
    assert seed_selection.best_count_p(_rows([1, 2, 3, 4, 5])) == pytest.approx(1 - 0.8**5)  # P(X >= 1) in 5 runs, p = 1/5
    with pytest.raises(ValueError, match="rows"):
        seed_selection.best_count_p([])


def test_summary_compares_with_exchangeable_seeds():
    sentence = seed_selection.summary(_rows([1, 1, 3, 5]), "tuned")
    assert "in 4 tuned runs, seed 0 is the best of its run's seeds in 2 (exchangeable seeds: 0.8)" in sentence
    assert "mean rank 2.50 (exchangeable: 3.0)" in sentence
    assert seed_selection.summary([], "tuned").startswith("no tuned run")


def test_stored_runs_count_a_nash_cell_once_and_read_each_chapters_score():
    runs = seed_selection.stored_runs(tuned=True)
    assert not any(label.split()[1:2] == ["nash_at"] for label in runs)  # variants share ACF's encoders
    assert all(0.0 <= value <= 1.0 for scores in runs.values() for value in scores.values())
