"""python -m actlib.reproduce checks its whole plan, its mode, its arguments and the results store
before the first cell runs (issue 22): a bad name or a damaged manifest must never surface hours
into a run, nor rerun and overwrite stored cells. No test here trains anything: every run type's
``execute`` is replaced by a recorder that returns placeholder values at once."""

import dataclasses
import hashlib
import json
import os
import re
import shutil
import time
from pathlib import Path

import pytest

from actlib import reproduce, results

REPO_DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture
def ran(monkeypatch, tmp_path):
    """An empty store and training cache in ``tmp_path``; the names of the cells that ran."""
    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path / "data"))
    monkeypatch.setenv("ACTLIB_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("ACTBOOK_MODE", raising=False)
    names = []

    def record(cell, *, progress=True, resume=False):
        names.append(cell.name)
        return {"timing_s": {"total": 1.0}, "summary": {"diag": [0.5, 0.1]}}

    for chapter in reproduce.CHAPTERS:  # every run type of every chapter
        for run in (*reproduce._cells(chapter, "quick", None, None), *reproduce._cells(chapter, "full", None, None)):
            monkeypatch.setattr(type(run), "execute", record)
    return names


def _usage_error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exit_:
        reproduce.main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "usage:" in err and "Traceback" not in err
    return err


@pytest.mark.parametrize("argv, message", [
    (["ch3", "--domains", "mars"], "unknown domain.*'mars'.*known domains: ch3: grid2d, fourrooms, taxi, doorkey"),
    (["ch4", "--domains", "grid2d"], "unknown domain.*'grid2d'.*ch4: dbn_diagonal.*taxi, doorkey"),
    (["ch4", "--methods", "acf"], "unknown method.*'acf'.*ch4: nash, gcl, markov, dms, vae"),
    (["ch5", "--domains", "taxi"], "unknown domain.*'taxi'.*ch5: pinball, antmaze"),
    (["all", "--domains", "grid2d", "mars"], "unknown domain.*'mars' for all.*ch3: grid2d.*ch6: taxi"),
    (["all", "--methods", "magic"], "unknown method.*'magic'.*ch5: camp, controls, planning; ch6: nms"),
])
@pytest.mark.parametrize("dry_run", [True, False], ids=["dry_run", "run"])
def test_unknown_names_are_usage_errors_listing_the_known_ones(ran, capsys, argv, message, dry_run):
    err = _usage_error([*argv, "--mode", "full", *(["--dry-run"] if dry_run else [])], capsys)
    assert re.search(message, err), err
    assert ran == []


@pytest.mark.parametrize("argv", [["ch4", "--domains", "taxi", "--methods", "gcl"],
                                  ["ch3", "--methods", "checkpoint", "--mode", "quick"]])
def test_a_plan_that_selects_no_cell_is_an_error_not_a_silent_success(ran, capsys, argv):
    err = _usage_error(argv, capsys)
    assert "selects no cell" in err and ran == []
    if "taxi" in argv:  # it says what the domains alone would select
        assert "ch4 --domains taxi selects ch4_taxi_nash" in err


def test_repeated_names_select_each_cell_once(ran):
    rows = reproduce.plan("ch3", mode="full", domains=["taxi", "taxi"], methods=["gcl", "gcl"])
    assert [row["name"] for row in rows] == ["ch3_taxi_gcl"]
    assert reproduce.run("ch3", mode="full", domains=["taxi", "taxi"], methods=["gcl"],
                         progress=False) == ["ch3_taxi_gcl"]
    assert ran == ["ch3_taxi_gcl"]  # trained once


def test_all_with_one_chapters_domain_runs_that_chapters_cells_and_invents_none(ran):
    names = [row["name"] for row in reproduce.plan("all", mode="full", domains=["grid2d"])]
    assert names == [f"ch3_grid2d_{m}" for m in ("acf", "gcl", "markov", "dms", "vae")]
    assert reproduce.run("all", mode="full", domains=["grid2d"], progress=False) == names
    assert ran == names  # no ch4_grid2d_nash, no KeyError from Chapter 5 after Chapter 3's cells
    under_all = [row["name"] for row in reproduce.plan("all", mode="full", domains=["taxi"], methods=["nms"])]
    assert under_all == ["ch6_taxi_nms"]  # ACTLIB_DATA is empty: no finished search, no tuned Taxi cell


def test_a_chapter_module_giving_one_cell_twice_is_refused_before_any_cell(ran, monkeypatch):
    from actlib.experiments import factorization

    cell = factorization.make_cell("grid2d", "acf", mode="quick")
    monkeypatch.setattr(reproduce, "_cells", lambda chapter, *args: [cell, cell] if chapter == "ch6" else [])
    with pytest.raises(reproduce.PlanError, match="ch3_grid2d_acf_quick.*more than once"):
        reproduce.run("all", mode="quick", progress=False)
    assert ran == []


@pytest.mark.parametrize("workers", ["0", "-2", "x", "1.5"])
def test_bad_workers_are_usage_errors(ran, capsys, workers):
    err = _usage_error(["ch3", "--mode", "quick", "--workers", workers], capsys)
    assert "argument --workers: must be a positive integer" in err and ran == []


@pytest.mark.parametrize("api_value", ["taxi", []], ids=["a_string", "empty"])
def test_bad_filters_through_the_api_are_plan_errors(ran, api_value):
    with pytest.raises(reproduce.PlanError, match="domains"):
        reproduce.plan("ch3", mode="quick", domains=api_value)


def test_the_mode_comes_from_the_flag_then_actbook_mode_then_full(ran, monkeypatch, capsys):
    monkeypatch.setenv("ACTBOOK_MODE", "bogus")
    err = _usage_error(["ch6", "--dry-run"], capsys)
    assert "$ACTBOOK_MODE='bogus' is not a valid mode" in err
    _usage_error(["ch6", "--mode", "full", "--dry-run"], capsys)  # wrong even beside --mode
    monkeypatch.setenv("ACTBOOK_MODE", "quick")
    assert reproduce.main(["ch6", "--dry-run"]) == 0
    captured = capsys.readouterr()
    assert "ch6_taxi_nms_quick" in captured.out and "from $ACTBOOK_MODE" in captured.err
    assert reproduce.main(["ch6", "--mode", "full", "--dry-run"]) == 0
    assert "ch6_cube_triple_nms " in capsys.readouterr().out
    monkeypatch.delenv("ACTBOOK_MODE")
    assert reproduce.main(["ch6", "--dry-run"]) == 0
    assert "ch6_cube_triple_nms " in capsys.readouterr().out  # full when neither says


def _snapshot(folder: Path) -> dict[str, str]:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != ".manifest.lock"}


@pytest.mark.parametrize("damage", ["deleted", "truncated", "list", "no_size", "not_utf8"])
@pytest.mark.parametrize("dry_run", [True, False], ids=["dry_run", "run"])
def test_a_damaged_manifest_stops_reproduce_before_any_work_and_changes_no_file(
        ran, monkeypatch, tmp_path, capsys, damage, dry_run):
    """On a copy of the repository's data/: every damage exits non-zero with the remedy, runs no
    cell and changes no file (before the fix, a deleted manifest reran every stored cell)."""
    data = tmp_path / "copy"
    shutil.copytree(REPO_DATA, data, ignore=shutil.ignore_patterns(".manifest.lock", ".*.tmp"))
    monkeypatch.setenv("ACTLIB_DATA", str(data))
    manifest = data / "manifest.json"
    text = manifest.read_bytes()
    if damage == "deleted":
        manifest.unlink()
    elif damage == "truncated":
        manifest.write_bytes(text[: len(text) // 2])
    elif damage == "list":
        manifest.write_text(json.dumps(list(json.loads(text)["files"])))
    elif damage == "no_size":
        files = json.loads(text)["files"]
        files[next(iter(files))].pop("size")
        manifest.write_text(json.dumps({"format": 1, "files": files}))
    else:
        manifest.write_bytes(text.replace(b'"files"', b'"f\xffles"', 1))
    before = _snapshot(data)
    code = reproduce.main(["ch4", "--mode", "full", *(["--dry-run"] if dry_run else [])])
    err = capsys.readouterr().err
    assert code == 1 and ran == []
    assert "git checkout data/manifest.json" in err and "manifest.json" in err and "Traceback" not in err
    assert _snapshot(data) == before


def test_a_run_first_clears_what_killed_writes_left(ran, monkeypatch, capsys):
    from actlib.experiments import factorization

    results.save_result("ch3_grid2d_acf_quick", {"diag": 1.0}, config={}, seeds=[0], wall_time_s=1.0,
                        command="x", origin={})
    folder = results.data_dir() / "results"
    stale = folder / ".ch3_grid2d_acf_quick.json.x1y2.tmp"
    stale.write_text("{")
    os.utime(stale, (time.time() - 3600, time.time() - 3600))
    cell = factorization.make_cell("grid2d", "acf", mode="quick")
    from actlib.experiments import chapter3

    monkeypatch.setattr(chapter3, "PLAN", dataclasses.replace(chapter3.PLAN, runs=lambda *args: [cell]))
    assert reproduce.run("ch3", mode="quick", progress=False) == ["ch3_grid2d_acf_quick"]
    assert "removed results/.ch3_grid2d_acf_quick.json.x1y2.tmp" in capsys.readouterr().out
    assert not stale.exists() and results.verify_manifest() == []


def test_only_runs_the_named_cells_and_refuses_names_outside_the_plan(ran, capsys):
    assert reproduce.run("ch4", mode="quick", only=["ch4_dbn_diagonal_gcl_reference_quick", "ch4_taxi_nash_quick"],
                         progress=False) == ["ch4_taxi_nash_quick", "ch4_dbn_diagonal_gcl_reference_quick"]
    assert sorted(ran) == ["ch4_dbn_diagonal_gcl_reference", "ch4_taxi_nash"]
    rows = reproduce.plan("ch4", mode="quick", only=["ch4_taxi_nash_quick"])
    assert [(row["name"], row["status"]) for row in rows] == [("ch4_taxi_nash_quick", "stored")]
    err = _usage_error(["ch4", "--mode", "quick", "--only", "ch4_taxi_nash"], capsys)  # the full-mode name
    assert "--only ch4_taxi_nash: not in the plan of ch4 in quick mode" in err
    err = _usage_error(["ch4", "--mode", "quick", "--domains", "taxi", "--only", "ch4_doorkey_nash_quick"], capsys)
    assert "not in the plan of ch4 --domains taxi" in err and "ch4_taxi_nash_quick" in err
    assert len(ran) == 2
