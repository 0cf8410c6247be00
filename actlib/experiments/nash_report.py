"""Reading Chapter 4's random searches and tuned runs on the toy DBN domains: rows and verdicts.

Nothing here trains. The searches are the Optuna journals of :mod:`actlib.experiments.tuning`
(ACF and the baselines) and :mod:`actlib.experiments.nash_tuning` (the adapter variants), on the
generator of Tables 4.1-4.2 (:data:`actlib.experiments.nash.TABLE_4_1_GENERATOR`); the tuned runs
are the stored results of :func:`actlib.experiments.nash.tuned_table_cell`, read only when current
(:func:`actlib.results.lookup`). Every score is the corrected diagonal d̄ of Eq. 4.32 on the
reported evaluation set, per seed.

Verdict rule (:func:`actlib.experiments.ladder_report.compare`): a method *beats* another on a
domain when every one of its seeds is above every seed of the other, *loses* when every one is
below, and *ties* otherwise (the seeds' ranges overlap).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from actlib.experiments import nash_tuning, tuning
from actlib.experiments.factorization import TOY_DBN_DOMAINS, make_cell
from actlib.experiments.ladder_report import compare
from actlib.experiments.nash import (
    BASELINES,
    TABLE_4_1_GENERATOR,
    TUNED_MODE,
    VARIANTS,
    table_cell,
    tuned_table_cell,
)
from actlib.experiments.thesis_numbers import TABLE_4_1, TABLE_4_2
from actlib.metrics import iqm_iqr
from actlib.results import lookup

__all__ = ["METHODS", "MATCHED_METHODS", "seed_scores", "search_rows", "aggregate", "verdicts", "adapter_effect",
           "budget_matched", "budget_effect", "defaults_against_picks", "picked_defaults", "HELD_R2", "factor_status",
           "failure_modes", "TUNED_STEPS", "curve_budget_scores", "curve_rows", "reranked_scores", "rerank_rows"]

#: The searches' budget (training steps of every trial and of the tuned cells).
TUNED_STEPS = make_cell(next(iter(TOY_DBN_DOMAINS)), "acf", mode=TUNED_MODE).steps
#: The rows of Tables 4.1-4.2: ACF, the adapter variants and the baselines.
METHODS = ("acf", *VARIANTS, *BASELINES)
_KEYS = ("diag", "off_mean", "off_max")


def _from_nash(values: dict[str, Any] | None) -> dict[str, list[dict[str, float]]]:
    if values is None:
        return {}
    blocks = {"acf": values["acf"], **values["variants"]}
    return {m: [{"seed": int(row["seed"]), **{k: float(row["corrected"][k]) for k in _KEYS}} for row in b["per_seed"]]
            for m, b in blocks.items()}


def _from_baseline(values: dict[str, Any] | None) -> list[dict[str, float]] | None:
    return None if values is None else [{"seed": int(row["seed"]), **{k: float(row["corrected"][k]) for k in _KEYS}}
                                        for row in values["per_seed"]]


def seed_scores(domain: str, *, tuned: bool = True) -> dict[str, list[dict[str, float]]]:
    """``{method: [{"seed", "diag", "off_mean", "off_max"} per seed]}`` of the stored, current runs of
    ``domain``: the tuned cells (``tuned``) or the untuned ones of the full plan. ACF's rows are
    the Nash cell's pretraining (the same seeds as its adapters)."""
    nash = tuned_table_cell(domain) if tuned else table_cell(domain, mode="full")
    found = _from_nash(None if nash is None else lookup(nash, "full").values)
    for method in BASELINES:
        cell = tuned_table_cell(domain, method) if tuned else table_cell(domain, method, mode="full")
        rows = None if cell is None else _from_baseline(lookup(cell, "full").values)
        if rows is not None:
            found[method] = rows
    return found


def _mean(rows: list[dict[str, float]] | None, key: str = "diag") -> float | None:
    return None if not rows else float(np.mean([r[key] for r in rows]))


def _fmt(rows: list[dict[str, float]] | None) -> str | None:
    if not rows:
        return None
    values = [r["diag"] for r in rows]
    return f"{np.mean(values):.3f} ({min(values):.3f}–{max(values):.3f}, n = {len(values)})"


def _search(domain: str, method: str) -> tuple[int, float | None, dict[str, Any] | None, str]:
    """(finished trials, best validation value, the adapter pick's settings, the journal's name)."""
    generator = TABLE_4_1_GENERATOR
    if method in VARIANTS:
        table = nash_tuning.adapter_summary(domain, method, mode=TUNED_MODE, generator=generator)
        name = nash_tuning.adapter_study_name(domain, method, TUNED_MODE, generator)
        if table is None:
            return 0, None, None, name
        done = [r for r in table["trials"] if r["state"] in ("COMPLETE", "PRUNED")]
        values = [r["value"] for r in done if r["value"] is not None]
        best = table["best"]
        return len(done), max(values, default=None), None if best is None else best["settings"], name
    name = tuning.study_name(method, domain, TUNED_MODE, generator)
    done = tuning.finished_trials(method, domain, mode=TUNED_MODE, generator=generator)
    if not done:
        return 0, None, None, name
    best = tuning.summary(method, domain, mode=TUNED_MODE, generator=generator)["best_validation"]
    return done, None if best is None else best["value"], None, name


def _defaults_validation(domain: str, method: str) -> float | None:
    """The validation d̄ of ``method``'s default settings trained as a trial of its search
    (:class:`actlib.experiments.tuning.DefaultsTrial`), when stored, current and finite; None otherwise
    (and for the adapter variants, whose defaults are not scored on their own)."""
    if method in VARIANTS:
        return None
    score = tuning.stored_defaults_score(method, domain, mode=TUNED_MODE, generator=TABLE_4_1_GENERATOR)
    return None if score is None or not np.isfinite(score) else score


def picked_defaults(domain: str, method: str) -> bool | None:
    """Whether the tuned cell of ``method`` (``"acf"`` or a baseline) trains its defaults, which
    scored above every trial of its finished search on validation
    (:func:`actlib.experiments.tuning.picked_source`); None while the search or its defaults trial
    is missing, and for the adapter variants."""
    if method in VARIANTS:
        return None
    source = tuning.picked_source(method, domain, mode=TUNED_MODE, generator=TABLE_4_1_GENERATOR)
    return None if source is None else source[0] == "defaults"


def defaults_against_picks(domains: Sequence[str] = tuple(TOY_DBN_DOMAINS)) -> str:
    """A sentence: on how many studies the search's best validation d̄ falls below its method's
    defaults scored the same way (so the tuned cell trains the defaults), and for which methods."""
    below: dict[str, int] = {}
    n = 0
    for domain in domains:
        for method in ("acf", *BASELINES):
            picked = picked_defaults(domain, method)
            if picked is None:
                continue
            n += 1
            if picked:
                below[method] = below.get(method, 0) + 1
    if not n:
        return "no finished search has its defaults scored yet"
    detail = ", ".join(f"{m} on {k}" for m, k in below.items()) or "none"
    return (f"the search's best validation d̄ falls below the default settings' (trained as one more trial) on "
            f"{sum(below.values())} of {n} finished searches ({detail}), and those tuned cells train the defaults")


def search_rows(domains: Sequence[str] = tuple(TOY_DBN_DOMAINS)) -> list[dict[str, Any]]:
    """One row per (domain, method) with a search: trials finished, the best validation d̄, the
    defaults' validation d̄ scored as a trial (:func:`_defaults_validation`), the adapter's pick (variants), the tuned and untuned runs' test d̄ (mean, seed range) and the
    thesis's."""
    rows = []
    for domain in domains:
        tuned, untuned = seed_scores(domain), seed_scores(domain, tuned=False)
        for method in METHODS:
            done, best, settings, name = _search(domain, method)
            if not done:
                continue
            defaults = _defaults_validation(domain, method)
            picked = None if method in VARIANTS else picked_defaults(domain, method)
            rows.append({
                "domain": domain.removeprefix("dbn_"), "method": method,
                "trials": f"{min(done, tuning.TRIALS)}/{tuning.TRIALS}",
                "best validation d̄": None if best is None else round(best, 3),
                "defaults: validation d̄": "—" if defaults is None else round(defaults, 3),
                "picked": "search" if method in VARIANTS else {True: "defaults", False: "search", None: "—"}[picked],
                "pick": "" if settings is None else ", ".join(
                    f"{k.removeprefix('adapter_')}={v:.3g}" if isinstance(v, float) else f"{k.removeprefix('adapter_')}={v}"
                    for k, v in sorted(settings.items())),
                "tuned: test d̄": _fmt(tuned.get(method)) or ("search not finished" if done < tuning.TRIALS
                                                              else "not yet run"),
                "untuned: test d̄": _fmt(untuned.get(method)) or "not stored",
                "thesis d̄": TABLE_4_2[method][domain]["diag"][0],
                "source": f"data/tuning/{name}.jsonl",
            })
    return rows


def aggregate(method: str, *, tuned: bool = True,
              scores: dict[str, dict[str, list[dict[str, float]]]] | None = None) -> dict[str, tuple[float, float]] | None:
    """Table 4.1's row of ``method``: the IQM and IQR over the five domains of its per-domain mean
    d̄, ō and o_max; None unless all five are stored. ``scores``: :func:`seed_scores` per domain,
    when the caller has them."""
    scores = scores or {d: seed_scores(d, tuned=tuned) for d in TOY_DBN_DOMAINS}
    if not all(method in scores[d] for d in TOY_DBN_DOMAINS):
        return None
    return {k: iqm_iqr(np.array([_mean(scores[d][method], k) for d in TOY_DBN_DOMAINS])) for k in _KEYS}


def _pairs(scores, a: str, b: str) -> dict[str, str]:
    """``{domain: "beats"/"loses"/"ties"}`` of ``a`` against ``b`` where both are stored."""
    return {d: compare([r["diag"] for r in s[a]], [r["diag"] for r in s[b]])
            for d, s in scores.items() if a in s and b in s}


def _count(results: dict[str, str], word: str) -> int:
    return sum(v == word for v in results.values())


def verdicts(*, tuned: bool = True, scores: dict[str, dict[str, list[dict[str, float]]]] | None = None,
             kind: str | None = None) -> dict[str, str]:
    """Glue-ready sentences on the tuned (or untuned) runs: ``"iqm"`` (ACF and Nash-ACF A+T
    against the thesis's Table 4.1), ``"at_vs_acf"`` (A+T against its own pretraining, per domain),
    ``"nash_vs_ws"`` (Nash product against weighted sum, A+T), ``"a_vs_t"`` (action only against
    temporal only), ``"ranking"`` (every method with five domains, by IQM). Each says what is
    missing when its runs are not stored. ``scores`` and ``kind`` (the word naming the runs):
    other runs' scores per domain, e.g. :func:`curve_budget_scores`."""
    scores = scores or {d: seed_scores(d, tuned=tuned) for d in TOY_DBN_DOMAINS}
    kind = kind or ("tuned" if tuned else "untuned")
    out: dict[str, str] = {}
    parts = []
    for method, label in (("acf", "ACF"), ("nash_at", "Nash-ACF A+T")):
        row = aggregate(method, scores=scores)
        thesis = TABLE_4_1[method]["diag"][0]
        parts.append(f"{label} {row['diag'][0]:.3f} (thesis {thesis:.3f})" if row else
                     f"{label}: not all five {kind} cells stored (thesis {thesis:.3f})")
    out["iqm"] = f"IQM of the {kind} d̄ over the five domains: " + "; ".join(parts)
    for key, (a, b, label_a, label_b) in {"at_vs_acf": ("nash_at", "acf", "Nash-ACF A+T", "its ACF pretraining"),
                                          "nash_vs_ws": ("nash_at", "ws_at", "the Nash product (A+T)",
                                                         "the weighted sum (A+T)"),
                                          "a_vs_t": ("nash_a", "nash_t", "Nash-ACF A", "Nash-ACF T")}.items():
        pairs = _pairs(scores, a, b)
        if not pairs:
            out[key] = f"no domain has {kind} runs of both {label_a} and {label_b} stored yet"
            continue
        higher = sum(_mean(scores[d][a]) > _mean(scores[d][b]) for d in pairs)
        out[key] = (f"{label_a} has the higher mean {kind} d̄ than {label_b} on {higher} of {len(pairs)} domains; "
                    f"with every seed above every seed of the other it beats it on {_count(pairs, 'beats')}, "
                    f"loses on {_count(pairs, 'loses')} and ties on {_count(pairs, 'ties')}")
    ranked = {m: row["diag"][0] for m in METHODS if (row := aggregate(m, scores=scores)) is not None}
    out["ranking"] = "; ".join(f"{m} {v:.3f}" for m, v in sorted(ranked.items(), key=lambda kv: -kv[1])) or (
        f"no method has all five {kind} cells stored yet")
    return out


def adapter_effect(values: dict[str, Any], variant: str = "nash_at") -> str:
    """A sentence on what ``variant``'s adapter does to its own ACF pretraining in one stored Nash
    cell's ``values``, seed by seed (the seeds are paired: each adapter starts from its seed's
    ACF): on how many seeds it lowers the worst leak o_max and raises d̄, with the means."""
    before = values["acf"]["per_seed"]
    after = values["variants"][variant]["per_seed"]
    if [r["seed"] for r in before] != [r["seed"] for r in after]:
        raise ValueError("the ACF and adapter rows must hold the same seeds in the same order")
    n = len(before)

    def column(rows, key):
        return np.array([r["corrected"][key] for r in rows])

    parts = []
    for key, label, better in (("off_max", "the worst leak o_max", np.less), ("diag", "d̄", np.greater)):
        b, a = column(before, key), column(after, key)
        verb = "lowers" if key == "off_max" else "raises"
        parts.append(f"{verb} {label} on {int(better(a, b).sum())} of {n} seeds (mean {b.mean():.3f} → {a.mean():.3f})")
    return "the adapter " + " and ".join(parts)


#: Methods of the untuned runs at the searches' own budget: Chapter 4's diagnosis cells on the
#: reference generator (:func:`actlib.experiments.toy_dbn_diagnosis.diagnosis_cell`, seed 0).
MATCHED_METHODS = ("acf", "nash_at", "ws_at")


def _diagnosis_seed0(domain: str) -> dict[str, float]:
    """Seed 0's corrected test d̄ of the untuned diagnosis cell of ``domain`` (the searches'
    budget), per method of :data:`MATCHED_METHODS`; {} when it is not stored with its current config."""
    from actlib.experiments.toy_dbn_diagnosis import diagnosis_cell, result_name
    from actlib.results import load_result

    cell = diagnosis_cell(domain, TABLE_4_1_GENERATOR)
    try:
        record = load_result(result_name(domain, TABLE_4_1_GENERATOR))
    except FileNotFoundError:
        return {}
    if record["config"].get("config_hash") != cell.config_hash:
        return {}
    return {m: float(rows[0]["corrected"]["diag"]) for m, rows in record["values"]["scores"].items()
            if m in MATCHED_METHODS and rows[0]["seed"] == 0}


def budget_matched() -> tuple[list[dict[str, Any]], str]:
    """Tuned against untuned at the same budget, seed and data: the rows (domain, method, untuned
    seed-0 test d̄ at the searches' budget, tuned seed-0 test d̄) and a sentence counting where the
    search's pick scores higher. Only the settings differ between the two numbers of a row."""
    rows = []
    for domain in TOY_DBN_DOMAINS:
        untuned = _diagnosis_seed0(domain)
        tuned = seed_scores(domain)
        for method in MATCHED_METHODS:
            mine = next((r["diag"] for r in tuned.get(method, []) if r["seed"] == 0), None)
            if method in untuned and mine is not None:
                same = method == "acf" and picked_defaults(domain, "acf")  # the pick is the defaults themselves
                rows.append({"domain": domain.removeprefix("dbn_"), "method": method,
                             "untuned (defaults), seed 0": untuned[method], "tuned (pick), seed 0": mine,
                             "pick": "the defaults" if same else "a search trial",
                             "source": "ours: the diagnosis cell (defaults) and the tuned cell, both stored"})
    searched = [r for r in rows if r["pick"] == "a search trial"]
    if not searched:
        return rows, "no domain has both a tuned run picked from the search and the untuned run at the searches' budget stored yet"
    higher = sum(r["tuned (pick), seed 0"] > r["untuned (defaults), seed 0"] for r in searched)
    gap = float(np.mean([r["tuned (pick), seed 0"] - r["untuned (defaults), seed 0"] for r in searched]))
    return rows, (f"at the searches' budget, with the same seed and data, the pick scores a higher test d̄ than the "
                  f"default settings in {higher} of {len(searched)} (domain, method) pairs whose pick differs from "
                  f"the defaults (mean difference {gap:+.3f})")


def budget_effect(domains: Sequence[str] = tuple(TOY_DBN_DOMAINS)) -> tuple[list[dict[str, Any]], str]:
    """The budget alone, where a search's pick is its method's defaults (:func:`picked_defaults`):
    the tuned cell then trains the defaults at the searches' budget and the untuned full cell
    trains the same settings with the same seeds at the full budget, so only the budget (steps
    and training transitions) differs. Rows (domain, method, both runs' test d̄ as mean and seed
    range, the seed-range verdict) and a sentence counting where the full budget scores higher."""
    rows = []
    for domain in domains:
        quick, full = seed_scores(domain), seed_scores(domain, tuned=False)
        for method in ("acf", *BASELINES):
            if not picked_defaults(domain, method) or method not in quick or method not in full:
                continue
            a, b = [r["diag"] for r in full[method]], [r["diag"] for r in quick[method]]
            rows.append({"domain": domain.removeprefix("dbn_"), "method": method,
                         "searches' budget": _fmt(quick[method]), "full budget": _fmt(full[method]),
                         "full against searches' budget": compare(a, b),
                         "difference of means": float(np.mean(a) - np.mean(b)),
                         "source": "ours: the tuned cell (the defaults) and the untuned full cell, both stored"})
    if not rows:
        return rows, "no (domain, method) whose pick is its defaults has both budgets stored yet"
    higher = sum(r["difference of means"] > 0 for r in rows)
    verdicts = {word: sum(r["full against searches' budget"] == word for r in rows) for word in ("beats", "ties", "loses")}
    gap = float(np.mean([r["difference of means"] for r in rows]))
    return rows, (f"with the same settings and seeds, the full budget gives the higher mean test d̄ in {higher} of "
                  f"{len(rows)} (domain, method) pairs (mean difference {gap:+.3f}; every seed above every seed of the "
                  f"other in {verdicts['beats']}, below in {verdicts['loses']}, overlapping in {verdicts['ties']})")


def _curve(domain: str, method: str) -> dict[str, Any] | None:
    """The stored learning curve of ``method``'s pick (ACF's for an adapter variant), or None."""
    from actlib.experiments import learning_curves

    return learning_curves.stored_curve(domain, "acf" if method in VARIANTS else method)


def _plateau_scores(domain: str) -> dict[str, list[dict[str, float]]]:
    """The stored scores of ``domain``'s plateau cells (:func:`actlib.experiments.nash.plateau_table_cell`):
    the Nash cell's (ACF and its adapter variants) and each baseline's."""
    from actlib.experiments.nash import plateau_table_cell

    nash = plateau_table_cell(domain)
    found = _from_nash(None if nash is None else lookup(nash, "full").values)
    for method in BASELINES:
        cell = plateau_table_cell(domain, method)
        rows = None if cell is None else _from_baseline(lookup(cell, "full").values)
        if rows is not None:
            found[method] = rows
    return found


def curve_budget_scores(domain: str, tuned: dict[str, list[dict[str, float]]] | None = None
                        ) -> dict[str, list[dict[str, float]]]:
    """Like :func:`seed_scores` (tuned), each method at the budget its pick's learning curve justifies:
    the plateau cell (:func:`_plateau_scores`) where the curve plateaus past the searches' budget,
    the tuned cell itself where it plateaus within it. An adapter variant follows ACF's curve (its
    pretraining's budget; the adapter's budget is its search's). A method whose curve or plateau
    cell is not stored is left out. ``tuned``: :func:`seed_scores` of ``domain``, when the caller has them."""
    from actlib.experiments.learning_curves import plateau_step

    tuned, longer, found = tuned or seed_scores(domain), _plateau_scores(domain), {}
    for method in METHODS:
        curve = _curve(domain, method)
        if curve is None:
            continue
        rows = tuned.get(method) if plateau_step(curve) <= TUNED_STEPS else longer.get(method)
        if rows is not None:
            found[method] = rows
    return found


def curve_rows(domains: Sequence[str] = tuple(TOY_DBN_DOMAINS),
               methods: Sequence[str] = ("acf", *BASELINES)) -> tuple[list[dict[str, Any]], str]:
    """Per (domain, method) with a stored curve: the pick's validation d̄ at the searches' budget and
    at its best checkpoint, the plateau step, and the test d̄ of five seeds at the searches' budget
    and at the plateau (:func:`curve_budget_scores`). A sentence counts the curves still rising past
    the searches' budget and what the longer runs did to the test d̄ (paired by seed)."""
    from actlib.experiments.learning_curves import plateau_step

    rows, changes = [], []
    for domain in domains:
        tuned = seed_scores(domain)
        longer = curve_budget_scores(domain, tuned)
        for method in methods:
            curve = _curve(domain, method)
            if curve is None:
                continue
            diags = [v["diag"] for v in curve["validation"]]
            step = plateau_step(curve)
            row = {"domain": domain.removeprefix("dbn_"), "method": method, "plateau (steps)": step,
                   f"validation d̄ at {TUNED_STEPS:,}": diags[curve["steps"].index(TUNED_STEPS)]
                   if TUNED_STEPS in curve["steps"] else None,
                   "best validation d̄": max(diags), f"test d̄ at {TUNED_STEPS:,}": _fmt(tuned.get(method)),
                   "test d̄ at the plateau": (_fmt(longer.get(method)) or "not stored yet") if step > TUNED_STEPS
                   else "(the same cell)",
                   "source": "ours: curve (seed 0, validation) and tuned cells (5 seeds, test)"}
            rows.append(row)
            if step > TUNED_STEPS and method in tuned and method in longer:
                before = {r["seed"]: r["diag"] for r in tuned[method]}
                paired = [r["diag"] - before[r["seed"]] for r in longer[method] if r["seed"] in before]
                if paired:
                    changes.append(float(np.mean(paired)))
    if not rows:
        return rows, "no learning curve of a toy domain is stored yet"
    rising = sum(r["plateau (steps)"] > TUNED_STEPS for r in rows)
    sentence = (f"{rising} of {len(rows)} curves are still rising past the searches' {TUNED_STEPS:,} steps "
                f"(their plateau lies later)")
    waiting = sum(r["plateau (steps)"] > TUNED_STEPS for r in rows) - len(changes)
    if changes:
        sentence += (f"; trained to the plateau, the test d̄ changes by {np.mean(changes):+.3f} on average over "
                     f"{len(changes)} (domain, method) pairs (seed by seed; higher in "
                     f"{sum(c > 0 for c in changes)})")
    if waiting:
        sentence += f"; {waiting} plateau cell(s) not stored yet"
    return rows, sentence


def reranked_scores(domain: str) -> dict[str, list[dict[str, float]]] | None:
    """Like :func:`seed_scores` (tuned) for ACF and its adapter variants, with ACF's pick re-ranked on
    three training seeds (:mod:`actlib.experiments.rerank`): the re-ranked Nash cell where the pick
    changed, the tuned Nash cell where it did not; None while either is missing."""
    from actlib.experiments import rerank
    from actlib.experiments.nash import reranked_table_cell

    changed = rerank.pick_changed("acf", domain, mode=TUNED_MODE, generator=TABLE_4_1_GENERATOR)
    if changed is None:
        return None
    if not changed:
        tuned = {m: rows for m, rows in seed_scores(domain).items() if m in ("acf", *VARIANTS)}
        return tuned or None
    cell = reranked_table_cell(domain)
    found = _from_nash(None if cell is None else lookup(cell, "full").values)
    return found or None


def rerank_rows(domains: Sequence[str] = tuple(TOY_DBN_DOMAINS)) -> tuple[list[dict[str, Any]], str]:
    """Per toy domain: ACF's one-seed pick and its three-seed pick (with their validation means over
    the three seeds), and the five-seed test d̄ of ACF and Nash-ACF A+T under each. A sentence counts
    the changed picks and, where all five domains are stored, compares the IQMs."""
    from actlib.experiments import rerank

    rows, changed, stored = [], 0, {}
    for domain in domains:
        values = rerank.reranked_pick("acf", domain, mode=TUNED_MODE, generator=TABLE_4_1_GENERATOR)
        if values is None:
            continue
        means = {c["label"]: c["mean"] for c in values["candidates"]}
        first = rerank.candidates("acf", domain, mode=TUNED_MODE, generator=TABLE_4_1_GENERATOR)[0]["label"]
        tuned, reranked = seed_scores(domain), reranked_scores(domain)
        changed += values["pick"] != first
        if reranked is not None:
            stored[domain] = reranked
        rows.append({"domain": domain.removeprefix("dbn_"), "one-seed pick": first,
                     "its 3-seed validation d̄": means[first], "3-seed pick": values["pick"],
                     "3-seed pick's validation d̄": means[values["pick"]],
                     "ACF test d̄, one-seed pick": _fmt(tuned.get("acf")),
                     "ACF test d̄, 3-seed pick": _fmt((reranked or {}).get("acf")) or "not stored yet",
                     "A+T test d̄, one-seed pick": _fmt(tuned.get("nash_at")),
                     "A+T test d̄, 3-seed pick": _fmt((reranked or {}).get("nash_at")) or "not stored yet",
                     "source": "ours: ch4_<domain>_acf_reference_quick_rerank and the Nash cells"})
    if not rows:
        return rows, "no re-ranking of ACF's searches is stored yet"
    sentence = f"re-ranking on three seeds changes ACF's pick on {changed} of {len(rows)} domains"
    if len(stored) == len(TOY_DBN_DOMAINS):
        tuned_all = {d: seed_scores(d) for d in TOY_DBN_DOMAINS}
        for method, label in (("acf", "ACF"), ("nash_at", "Nash-ACF A+T")):
            before, after = aggregate(method, scores=tuned_all), aggregate(method, scores=stored)
            if before and after:
                sentence += (f"; {label}'s IQM of the test d̄ goes from {before['diag'][0]:.3f} to {after['diag'][0]:.3f} "
                             f"(thesis {TABLE_4_1[method]['diag'][0]:.3f})")
    else:
        sentence += f"; the Nash cells of {len(TOY_DBN_DOMAINS) - len(stored)} domain(s) are not stored yet"
    return rows, sentence


#: A factor is *held* when one latent explains at least this R² of it, and *split* when no latent
#: does but the latents together do (their R² sum): a mixing an adapter can undo. Otherwise *lost*.
HELD_R2 = 0.8


def factor_status(r2_aligned: np.ndarray) -> str:
    """``"held"``, ``"split"`` or ``"lost"``: the worst status over the factors (columns) of one
    seed's aligned R² matrix ``[K_z, K_s]`` (:data:`HELD_R2`)."""
    r2 = np.clip(np.asarray(r2_aligned, dtype=float), 0.0, 1.0)
    if r2.ndim != 2:
        raise ValueError(f"r2_aligned must be a [K_z, K_s] matrix; got shape {r2.shape}")
    best, total = r2.max(axis=0), r2.sum(axis=0)
    if (total < HELD_R2).any():
        return "lost"
    return "split" if (best < HELD_R2).any() else "held"


def failure_modes(*, tuned: bool = True, domains: Sequence[str] = tuple(TOY_DBN_DOMAINS)) -> tuple[list[dict[str, Any]], str]:
    """How ACF's seeds fall short, and what the A+T adapter does to each kind: every seed of the
    stored Nash cells classified by :func:`factor_status` of ACF's aligned R² matrix, with the
    paired change of the corrected d̄ from ACF to A+T. Rows per status and a sentence."""
    from actlib.experiments.nash import table_cell

    changes: dict[str, list[float]] = {"held": [], "split": [], "lost": []}
    for domain in domains:
        cell = tuned_table_cell(domain) if tuned else table_cell(domain, mode="full")
        values = None if cell is None else lookup(cell, "full").values
        if values is None or "nash_at" not in values["variants"]:
            continue
        after = {row["seed"]: row["corrected"]["diag"] for row in values["variants"]["nash_at"]["per_seed"]}
        for row in values["acf"]["per_seed"]:
            changes[factor_status(row["r2_aligned"])].append(after[row["seed"]] - row["corrected"]["diag"])
    n = sum(len(v) for v in changes.values())
    kind = "tuned" if tuned else "untuned full"
    if not n:
        return [], f"no {kind} Nash cell is stored yet"
    rows = [{"ACF seeds": status, "count": len(v), "mean change of d̄ under A+T": float(np.mean(v)) if v else None,
             "seeds improved": sum(x > 0 for x in v),
             "source": f"ours: the {kind} Nash cells, every seed of five domains"} for status, v in changes.items()]
    parts = [f"{len(v)} {status}" + (f" (A+T {np.mean(v):+.3f} on average, higher on {sum(x > 0 for x in v)})" if v else "")
             for status, v in changes.items()]
    return rows, f"of the {n} {kind} ACF seeds, " + ", ".join(parts)
