"""The experiment protocol (actlib.experiments.protocol): every chapter's runs through one base,
one results lookup, one index of the thesis's tables, and stored results that stay current."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest

from actlib import reproduce, results
from actlib.experiments import factorization, protocol
from actlib.experiments.protocol import Run

ROOT = Path(__file__).resolve().parents[1]
MODES = ("quick", "full")


def _all_runs(mode):
    return [(chapter, run) for chapter in protocol.chapters()
            for run in protocol.chapter_plan(chapter).runs(mode, None, None)]


@pytest.mark.parametrize("mode", MODES)
def test_every_chapter_lists_runs_with_distinct_names_of_its_chapter(mode):
    runs = _all_runs(mode)
    names = [run.result_name(mode) for _, run in runs]
    assert len(names) == len(set(names))
    for chapter, run in runs:
        assert isinstance(run, Run) and dataclasses.is_dataclass(run)
        assert run.name.startswith(f"{chapter}_"), run.name
        assert run.result_name(mode) == (run.name if mode == "full" else f"{run.name}_quick")
        assert re.fullmatch("[0-9a-f]{16}", run.config_hash) and run.seeds
        json.dumps(run.as_config())  # what the store records
        with pytest.raises(dataclasses.FrozenInstanceError):
            run.seeds = (9,)


def test_every_run_type_implements_execute():
    types = {type(run) for mode in MODES for _, run in _all_runs(mode)}
    assert len(types) >= 6  # factorization, Nash, CAMP, Antmaze, Taxi phase, cube
    for kind in types:
        assert kind.execute is not Run.execute, kind.__name__


def test_unknown_chapter_is_a_key_error_naming_the_known_ones():
    with pytest.raises(KeyError, match="ch9.*ch3"):
        protocol.chapter_plan("ch9")


def test_plan_selectors_match_what_the_runs_accept():
    for chapter in protocol.chapters():
        plan = protocol.chapter_plan(chapter)
        assert plan.chapter == chapter
        for domain in plan.domains:  # each domain name selects something, alone or in full mode
            assert any(plan.runs(mode, (domain,), None) for mode in MODES), (chapter, domain)


def _headings(path: Path) -> set[str]:
    return {line.lstrip("#").strip() for line in path.read_text().splitlines() if re.match(r"#{1,4} ", line)}


@pytest.mark.parametrize("table", list(protocol.TABLES))
def test_each_table_names_its_runs_and_the_section_that_shows_it(table):
    entry = protocol.TABLES[table]
    runs = protocol.table_runs(table, "full")
    assert runs, table
    assert all(run.name.startswith(f"{entry.chapter}_") for run in runs)
    chapter_file, _, sections = entry.shown_by.partition(", section")
    path = ROOT / chapter_file.strip()
    assert path.is_file(), entry.shown_by
    for section in re.findall(r"'([^']+)'", sections):
        assert section in _headings(path), f"{table}: no section {section!r} in {path.name}"


def test_table_3_2_is_every_method_on_every_domain_untuned_and_tuned():
    """The untuned cells, and the tuned runs at the search's budget or at the pick's curve plateau."""
    names = {run.name for run in protocol.table_runs("3.2", "full")}
    plain = {f"ch3_{d}_{m}" for d in factorization.DOMAINS for m in factorization.METHODS}
    tuned = {name.removesuffix("_plateau") for name in names - plain}
    assert plain <= names and all(name.endswith("_tuned") and name[:-6] in plain for name in tuned)
    assert all(name.removesuffix("_plateau") in names for name in names if name.endswith("_plateau"))
    with pytest.raises(KeyError, match="unknown table.*3.2"):
        protocol.table_runs("9.9", "full")


def test_stored_results_are_current_for_their_runs():
    """Every stored full-mode result that belongs to a run of the plan was made with the run's
    current config hash: a change of config must come with a rerun or a tested migration, never
    leave the book reading a stale record."""
    stored = {path.stem for path in (ROOT / "data" / "results").glob("*.json")}
    checked = 0
    for _, run in _all_runs("full"):
        if run.name in stored:
            record = json.loads((ROOT / "data" / "results" / f"{run.name}.json").read_text())
            assert record["config"]["config_hash"] == run.config_hash, run.name
            checked += 1
    assert checked >= 30


def test_lookup_tells_stored_stale_missing_and_untrusted_apart(monkeypatch, tmp_path):
    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path))
    run = factorization.make_cell("grid2d", "acf", mode="quick", steps=20)
    assert results.lookup(run, "quick") == results.Lookup("ch3_grid2d_acf_quick", "missing")
    results.save_result("ch3_grid2d_acf_quick", {"x": 1.0}, config={"config_hash": run.config_hash},
                        seeds=[0], wall_time_s=1.0, command="test", origin={})
    found = results.lookup(run, "quick")
    assert found.status == "stored" and found.values == {"x": 1.0}
    other = dataclasses.replace(run, steps=21)
    found = results.lookup(other, "quick")
    assert found.status == "stale" and found.record is not None and found.values is None
    path = tmp_path / "results" / "ch3_grid2d_acf_quick.json"
    path.write_text(path.read_text().replace("1.0", "2.0"))  # fails its checksum
    found = results.lookup(run, "quick")
    assert found.status == "stale" and found.record is None and "sha256" in found.problem


def test_reproduce_dispatches_through_the_protocol_only():
    source = (ROOT / "actlib" / "reproduce.py").read_text()
    for name in ("FactorizationCell", "NashCell", "CAMPCell", "AntmazeCell", "TaxiPhaseCell", "CubeCell"):
        assert name not in source, name
    assert not re.search(r"getattr\(cell", source)
    assert reproduce.CHAPTERS == protocol.chapters()


def test_method_config_overrides_merge_into_the_defaults():
    cell = factorization.make_cell("grid2d", "acf", mode="quick", method_config={"lambda_align": 0.0})
    assert dict(cell.method_config) == {"n_negatives": 32, "lambda_align": 0.0}
    replaced = factorization.make_cell("grid2d", "acf", mode="quick", method_config={"n_negatives": 8})
    assert dict(replaced.method_config) == {"n_negatives": 8}
    ablation = factorization.make_cell("doorkey", "acf", mode="quick", ablation="no_forward",
                                       method_config=(("lambda_inv", 2.0),))
    assert dict(ablation.method_config) == {"n_negatives": 32, "lambda_fwd": 0.0, "lambda_inv": 2.0}
