"""Chapter 4's report of the tuned and untuned toy-domain runs (actlib.experiments.nash_report)."""

from __future__ import annotations

import numpy as np
import pytest

from actlib.experiments import nash, nash_report
from actlib.experiments.factorization import TOY_DBN_DOMAINS
from actlib.experiments.nash import table_cell
from actlib.metrics import iqm_iqr
from actlib.results import lookup


def _hand_scores(diags):
    """Scores of two methods with the given per-domain seed diags (off-diagonals 0)."""
    return {d: {m: [{"diag": v, "off_mean": 0.0, "off_max": 0.0} for v in values[i]] for m, values in diags.items()}
            for i, d in enumerate(TOY_DBN_DOMAINS)}


def test_aggregate_is_the_iqm_of_the_per_domain_means_and_needs_all_five():
    rng = np.random.default_rng(0)
    diags = {"acf": rng.uniform(size=(5, 3)).tolist(), "nash_at": rng.uniform(size=(5, 3)).tolist()}
    scores = _hand_scores(diags)
    row = nash_report.aggregate("acf", scores=scores)
    expected = iqm_iqr(np.array([np.mean(v) for v in diags["acf"]]))
    np.testing.assert_allclose(row["diag"], expected)
    assert row["off_max"][0] == 0.0
    del scores[next(iter(TOY_DBN_DOMAINS))]["acf"]
    assert nash_report.aggregate("acf", scores=scores) is None


def test_pairs_follow_the_seed_range_rule():
    diags = {"a": [[0.9, 0.8, 0.85]] * 5, "b": [[0.5, 0.6, 0.55]] * 4 + [[0.7, 0.95, 0.8]]}
    pairs = nash_report._pairs(_hand_scores(diags), "a", "b")
    assert list(pairs.values()) == ["beats"] * 4 + ["ties"]


@pytest.mark.parametrize("domain", TOY_DBN_DOMAINS)
def test_untuned_seed_scores_are_the_stored_corrected_scores(domain):
    scores = nash_report.seed_scores(domain, tuned=False)
    stored = lookup(table_cell(domain, mode="full"), "full").values
    if stored is None:
        pytest.skip(f"no current stored full Nash cell of {domain}")
    expected = [row["corrected"]["diag"] for row in stored["acf"]["per_seed"]]
    assert [r["diag"] for r in scores["acf"]] == pytest.approx(expected)
    gcl = lookup(table_cell(domain, "gcl", mode="full"), "full").values
    if gcl is not None:
        assert [r["diag"] for r in scores["gcl"]] == pytest.approx([r["corrected"]["diag"] for r in gcl["per_seed"]])


def test_verdicts_say_what_is_missing_and_every_key_is_a_sentence():
    out = nash_report.verdicts(tuned=False)
    assert set(out) == {"iqm", "at_vs_acf", "nash_vs_ws", "a_vs_t", "ranking"}
    assert all(isinstance(v, str) and v for v in out.values())
    assert "thesis 0.840" in out["iqm"]


def test_budget_matched_pairs_the_same_seed_and_budget():
    rows, sentence = nash_report.budget_matched()
    for row in rows:
        assert row["method"] in nash_report.MATCHED_METHODS
        assert 0.0 <= row["untuned (defaults), seed 0"] <= 1.0 and 0.0 <= row["tuned (pick), seed 0"] <= 1.0
    searched = [row for row in rows if row["pick"] == "a search trial"]
    assert all(row["method"] == "acf" for row in rows if row["pick"] == "the defaults")  # the adapters are always searched
    if searched:
        assert f"of {len(searched)} (domain, method) pairs whose pick differs" in sentence
    else:
        assert "no domain" in sentence
    # the untuned side is the diagnosis cell: the searches' budget exactly
    from actlib.experiments.toy_dbn_diagnosis import diagnosis_cell
    from actlib.experiments.tuning import study_spec

    cell, spec = diagnosis_cell("dbn_diagonal", "reference"), study_spec("acf", "dbn_diagonal", generator="reference")
    assert (cell.pretrain.steps, cell.pretrain.n_train, cell.pretrain.seeds) == (spec.steps, spec.n_train, (0,))
    assert cell.adapter_steps == nash.make_nash_cell("dbn_diagonal", mode="quick").adapter_steps


def test_defaults_against_picks_counts_only_finished_searches_with_scored_defaults(monkeypatch):
    from actlib.experiments import tuning

    monkeypatch.setattr(tuning, "picked_source", lambda method, domain, **kwargs: (
        ("defaults", 0.5) if method == "acf" else ("search", 0.6)))
    sentence = nash_report.defaults_against_picks()
    assert "on 5 of 25 finished searches (acf on 5)" in sentence
    assert nash_report.picked_defaults("dbn_diagonal", "acf") and not nash_report.picked_defaults("dbn_diagonal", "gcl")
    assert nash_report.picked_defaults("dbn_diagonal", "nash_at") is None  # an adapter variant has no defaults trial
    monkeypatch.setattr(tuning, "picked_source", lambda method, domain, **kwargs: None)  # unfinished
    assert nash_report.defaults_against_picks().startswith("no finished search")
    assert nash_report.picked_defaults("dbn_diagonal", "acf") is None


def test_budget_effect_compares_the_defaults_at_both_budgets_where_the_pick_is_the_defaults(monkeypatch):
    def scores(domain, *, tuned=True):
        values = [0.5, 0.55, 0.6] if tuned else [0.7, 0.8, 0.9]
        return {m: [{"seed": i, "diag": v} for i, v in enumerate(values)] for m in ("acf", "gcl")}

    monkeypatch.setattr(nash_report, "seed_scores", scores)
    monkeypatch.setattr(nash_report, "picked_defaults", lambda d, m: m == "acf" and d == "dbn_diagonal")
    rows, sentence = nash_report.budget_effect()
    assert [(r["domain"], r["method"]) for r in rows] == [("diagonal", "acf")]  # only the defaults' picks
    assert rows[0]["full against searches' budget"] == "beats"
    assert rows[0]["difference of means"] == pytest.approx(0.25)
    assert "in 1 of 1 (domain, method) pairs (mean difference +0.250; every seed above every seed of the other in 1" in sentence
    monkeypatch.setattr(nash_report, "picked_defaults", lambda d, m: None)
    assert nash_report.budget_effect()[1].startswith("no (domain, method)")


def test_factor_status_tells_a_held_a_split_and_a_lost_factor_apart():
    held = np.eye(4) * 0.97
    split = held.copy()
    split[:2, :2] = [[0.6, 0.34], [0.31, 0.66]]        # two latents share two factors: a mixing
    lost = held.copy()
    lost[0] = [0.0, 0.06, 0.12, 0.24]                   # no latent carries factor 0
    assert [nash_report.factor_status(m) for m in (held, split, lost)] == ["held", "split", "lost"]
    assert nash_report.factor_status(np.eye(3)[:, :2]) == "held"  # more latents than factors
    with pytest.raises(ValueError, match="r2_aligned"):
        nash_report.factor_status(np.ones(4))


@pytest.mark.parametrize("tuned", [True, False])
def test_failure_modes_classify_every_stored_acf_seed_once(tuned):
    rows, sentence = nash_report.failure_modes(tuned=tuned)
    scores = {d: nash_report.seed_scores(d, tuned=tuned) for d in nash_report.TOY_DBN_DOMAINS}
    seeds = sum(len(s["acf"]) for s in scores.values() if "acf" in s and "nash_at" in s)
    assert sum(r["count"] for r in rows) == seeds and f"of the {seeds} " in sentence
    for row in rows:
        assert row["seeds improved"] <= row["count"]


def test_curve_budget_scores_take_each_method_at_its_curves_plateau(monkeypatch):
    """A curve that plateaus past the searches' budget takes the plateau cell's seeds (for every adapter
    variant, ACF's curve decides); one that plateaus within it keeps the tuned cell; no curve, no row."""
    steps = [1_500, nash_report.TUNED_STEPS, 4 * nash_report.TUNED_STEPS]
    rising = {"steps": steps, "validation": [{"diag": d} for d in (0.5, 0.6, 0.8)]}
    flat = {"steps": steps, "validation": [{"diag": d} for d in (0.6, 0.6, 0.6)]}
    curves = {"acf": rising, "gcl": flat}
    monkeypatch.setattr(nash_report, "_curve", lambda d, m: curves.get("acf" if m in nash.VARIANTS else m))

    def rows(values):
        return [{"seed": i, "diag": v, "off_mean": 0.0, "off_max": 0.0} for i, v in enumerate(values)]

    tuned = {m: rows([0.5, 0.6]) for m in nash_report.METHODS}
    longer = {"acf": rows([0.7, 0.9]), "nash_at": rows([0.8, 0.9]), "gcl": rows([0.1, 0.1])}
    monkeypatch.setattr(nash_report, "seed_scores", lambda d, tuned_=True, **kw: tuned)
    monkeypatch.setattr(nash_report, "_plateau_scores", lambda d: longer)
    scores = nash_report.curve_budget_scores("dbn_diagonal")
    assert scores["acf"] == longer["acf"] and scores["nash_at"] == longer["nash_at"]
    assert scores["gcl"] == tuned["gcl"]  # its curve is flat: 3,000 steps suffice
    assert "ws_at" not in scores  # its plateau cell is not stored
    assert "markov" not in scores  # no curve
    table, sentence = nash_report.curve_rows(domains=("dbn_diagonal",), methods=("acf", "gcl", "markov"))
    assert [(r["method"], r["plateau (steps)"]) for r in table] == [("acf", 12_000), ("gcl", 1_500)]
    assert table[1]["test d̄ at the plateau"] == "(the same cell)"
    assert sentence.startswith("1 of 2 curves are still rising")
    assert "changes by +0.250 on average over 1 (domain, method) pairs (seed by seed; higher in 1)" in sentence


def test_rerank_rows_compare_the_one_seed_and_three_seed_picks(monkeypatch):
    from actlib.experiments import rerank

    def rows(values):
        return [{"seed": i, "diag": v, "off_mean": 0.0, "off_max": 0.0} for i, v in enumerate(values)]

    picks = {d: ("trial 3" if i == 0 else "defaults") for i, d in enumerate(TOY_DBN_DOMAINS)}
    monkeypatch.setattr(rerank, "candidates", lambda m, d, **kw: [{"label": "defaults", "overrides": {}, "seed0": 0.9},
                                                                  {"label": "trial 3", "overrides": {}, "seed0": 0.8}])
    monkeypatch.setattr(rerank, "reranked_pick", lambda m, d, **kw: {
        "pick": picks[d], "candidates": [{"label": "defaults", "mean": 0.6}, {"label": "trial 3", "mean": 0.7}]})
    tuned = {"acf": rows([0.5, 0.5]), "nash_at": rows([0.6, 0.6])}
    monkeypatch.setattr(nash_report, "seed_scores", lambda d, **kw: tuned)
    better = {"acf": rows([0.7, 0.7]), "nash_at": rows([0.8, 0.8])}
    monkeypatch.setattr(nash_report, "reranked_scores", lambda d: better if picks[d] != "defaults" else tuned)
    table, sentence = nash_report.rerank_rows()
    assert [r["3-seed pick"] for r in table] == list(picks.values())
    assert table[0]["its 3-seed validation d̄"] == 0.6 and table[0]["3-seed pick's validation d̄"] == 0.7
    assert sentence.startswith(f"re-ranking on three seeds changes ACF's pick on 1 of {len(TOY_DBN_DOMAINS)} domains")
    assert "ACF's IQM of the test d̄ goes from 0.500 to 0.500" in sentence  # one domain of five moves: the IQM keeps 0.5
    monkeypatch.setattr(nash_report, "reranked_scores", lambda d: None)
    assert "not stored yet" in nash_report.rerank_rows()[1]
