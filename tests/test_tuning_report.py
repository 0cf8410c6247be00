"""Chapter 3's search report (actlib.experiments.tuning_report): rows from the committed journals,
verdicts that follow the stated rule."""

from __future__ import annotations

import pytest

from actlib.experiments import tuning, tuning_report


def test_rows_read_the_committed_searches():
    rows = tuning_report.search_rows(domains=("grid2d", "taxi"), methods=("acf", "markov"))
    assert [(r["domain"], r["method"]) for r in rows] == [("grid2d", "acf"), ("grid2d", "markov"),
                                                          ("taxi", "acf"), ("taxi", "markov")]
    for row in rows:
        assert row["trials"] == f"{tuning.TRIALS}/{tuning.TRIALS}"
        best = tuning.summary(row["method"], row["domain"])["best_validation"]["value"]
        assert row["best validation diag"] == round(best, 3)
        assert 0.0 < row["thesis diag"] <= 1.0
        assert row["trials per hour"] > 0 and 0.0 < row["steps trained"] < 1.0  # the pruner saved steps


@pytest.mark.parametrize("acf, markov, verb", [
    ([0.6, 0.7, 0.65], [0.4, 0.5, 0.45], "beats"),
    ([0.4, 0.5, 0.45], [0.6, 0.7, 0.65], "loses to"),
    ([0.4, 0.7, 0.5], [0.6, 0.65, 0.5], "ties with"),
])
def test_verdicts_follow_the_seed_range_rule(monkeypatch, acf, markov, verb):
    monkeypatch.setattr(tuning_report, "tuned_diags", lambda domain, method: {"acf": acf, "markov": markov}[method])
    sentence = tuning_report.verdicts(domains=("taxi",))["taxi"]
    assert f"ACF {verb} it" in sentence and "n = 3" in sentence and "Markov" in sentence


def test_no_verdict_without_both_tuned_runs(monkeypatch):
    monkeypatch.setattr(tuning_report, "tuned_diags", lambda domain, method: None if method == "markov" else [0.5])
    assert tuning_report.verdicts(domains=("taxi",)) == {}


def test_pick_against_seeds_quotes_the_validation_score_and_the_seed_range(monkeypatch):
    monkeypatch.setattr(tuning_report, "tuned_diags", lambda domain, method: [0.4, 0.9, 0.5])
    sentence = tuning_report.pick_against_seeds("taxi", "acf")
    best = tuning.summary("acf", "taxi")["best_validation"]["value"]
    assert f"scored {best:.3f} on the validation set" in sentence and "0.400–0.900" in sentence
    monkeypatch.setattr(tuning_report, "tuned_diags", lambda domain, method: None)
    assert tuning_report.pick_against_seeds("taxi", "acf") is None
