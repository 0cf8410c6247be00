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
        defaults = tuning.stored_defaults_score(row["method"], row["domain"])
        assert row["defaults: validation diag"] == ("not yet run" if defaults is None else round(defaults, 3))
        assert 0.0 < row["thesis diag"] <= 1.0
        assert row["trials per hour"] > 0 and 0.0 < row["steps trained"] < 1.0  # the pruner saved steps


@pytest.mark.parametrize("acf, markov, verb", [
    ([0.6, 0.7, 0.65], [0.4, 0.5, 0.45], "beats"),
    ([0.4, 0.5, 0.45], [0.6, 0.7, 0.65], "loses to"),
    ([0.4, 0.7, 0.5], [0.6, 0.65, 0.5], "ties with"),
])
def test_verdicts_follow_the_seed_range_rule(monkeypatch, acf, markov, verb):
    monkeypatch.setattr(tuning_report, "tuned_diags",
                        lambda domain, method: {"acf": acf, "markov": markov}.get(method))
    sentence = tuning_report.verdicts(domains=("taxi",))["taxi"]
    assert f"tuned Markov {tuning_report._fmt(markov)}: ACF {verb} it" in sentence and "n = 3" in sentence
    assert "GCL" not in sentence  # a baseline without a tuned run is not mentioned
    assert tuning_report.acf_leads("taxi") is (verb == "beats")


def test_acf_leads_only_when_it_beats_every_tuned_baseline(monkeypatch):
    diags = {"acf": [0.6, 0.7], "markov": [0.4, 0.5], "gcl": [0.65, 0.8]}
    monkeypatch.setattr(tuning_report, "tuned_diags", lambda domain, method: diags.get(method))
    sentence = tuning_report.verdicts(domains=("taxi",))["taxi"]
    assert "tuned GCL 0.725 (0.650–0.800, n = 2): ACF ties with it" in sentence
    assert "tuned Markov 0.450 (0.400–0.500, n = 2): ACF beats it" in sentence
    assert tuning_report.acf_leads("taxi") is False
    del diags["gcl"]
    assert tuning_report.acf_leads("taxi") is True


def test_budget_verdicts_name_each_methods_budget(monkeypatch):
    budgets = {"acf": (6000, [0.6, 0.7]), "markov": (3000, [0.4, 0.5])}
    monkeypatch.setattr(tuning_report, "budget_diags", lambda domain, method: budgets.get(method))
    sentence = tuning_report.budget_verdicts(domains=("taxi",))["taxi"]
    assert "(steps: ACF 6,000, Markov 3,000)" in sentence and "ACF beats it" in sentence
    assert tuning_report.acf_leads("taxi", budgets=True) is True


def test_no_verdict_without_acf_and_a_baseline(monkeypatch):
    monkeypatch.setattr(tuning_report, "tuned_diags", lambda domain, method: None if method != "acf" else [0.5])
    assert tuning_report.verdicts(domains=("taxi",)) == {}
    assert tuning_report.acf_leads("taxi") is None
    monkeypatch.setattr(tuning_report, "tuned_diags", lambda domain, method: None if method == "acf" else [0.5])
    assert tuning_report.verdicts(domains=("taxi",)) == {}


@pytest.mark.parametrize("method, source", [("acf", "defaults"), ("markov", "search")])
def test_pick_against_seeds_quotes_the_pick_s_validation_score_and_the_seed_range(method, source, monkeypatch):
    # committed Taxi searches: ACF's pick is its defaults (validation 0.528 against the search's 0.463)
    monkeypatch.setattr(tuning_report, "tuned_diags", lambda domain, method: [0.4, 0.9, 0.5])
    sentence = tuning_report.pick_against_seeds("taxi", method)
    picked, value = tuning.picked_source(method, "taxi")
    assert picked == source and f"scored {value:.3f} on the validation set" in sentence and "0.400–0.900" in sentence
    assert ("(its defaults)" in sentence) == (source == "defaults")
    monkeypatch.setattr(tuning_report, "tuned_diags", lambda domain, method: None)
    assert tuning_report.pick_against_seeds("taxi", method) is None
