"""tools/reliability_probes.py's classifier: each kind of probe gets the outcome its rules say, on
synthetic probes, and the cheap "modes" class of the real catalogue is all clear today."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import reliability_probes as rp  # noqa: E402  (tools/ is a folder of scripts)
from reliability_probes import Probe  # noqa: E402

from actlib import results  # noqa: E402


def _raise(error: BaseException):
    def call():
        raise error
    return call


def _outcome(probe: Probe) -> str:
    return rp.run_probe(probe).outcome


@pytest.mark.parametrize(("error", "outcome"), [
    (ValueError("size must be a positive integer; got True"), rp.CLEAR),
    (TypeError("Grid2D.size must be an integer (not a bool); got True"), rp.CLEAR),
    (KeyError("unknown size 'x'"), rp.CLEAR),
    (results.ResultIntegrityError("results/size.json does not match"), rp.CLEAR),
    (ValueError("bad input; got True"), rp.UNCLEAR),            # the argument is not named
    (ValueError("sizes_total must be positive"), rp.UNCLEAR),   # not as a whole word
    (ValueError("Size must be positive"), rp.UNCLEAR),          # case counts
    (ZeroDivisionError("size is zero"), rp.UNCLEAR),            # named, but not a refusal type
    (MemoryError("size too large"), rp.UNCLEAR),
])
def test_a_raising_refuse_probe_is_clear_only_with_a_refusal_naming_its_argument(error, outcome):
    assert _outcome(Probe("f(size=True)", "size", _raise(error))) == outcome


def test_a_refuse_probe_that_returns_is_silent():
    result = rp.run_probe(Probe("f(size=True)", "size", lambda: 42))
    assert result.outcome == rp.SILENT and "42" in result.detail


def test_the_plural_of_the_argument_names_it():
    assert rp.names("discrete actions must be non-negative", "action")
    assert rp.names("size=100000 asks for about 1.9 TiB", "size")
    assert not rp.names("cell_px=3", "px")


def test_accept_probes_are_ok_when_they_return_and_refused_valid_when_they_raise():
    assert _outcome(Probe("f(size=np.int64(6))", "size", lambda: 6, "accept")) == rp.OK
    refused = rp.run_probe(Probe("f(size=np.int64(6))", "size", _raise(ValueError("size must be an int")), "accept"))
    assert refused.outcome == rp.REFUSED and refused.detail.startswith("ValueError: size must")


def test_an_accept_probe_with_a_wrong_answer_is_silent():
    probe = Probe("f(x)", "x", lambda: 0.0, "accept", check=lambda value: None if value == 1.0 else "got 0")
    result = rp.run_probe(probe)
    assert result.outcome == rp.SILENT and "got 0" in result.detail
    assert _outcome(Probe("f(x)", "x", lambda: 1.0, "accept", check=lambda value: None if value == 1.0 else "no")) == rp.OK


@pytest.mark.parametrize(("returned", "outcome"), [
    (["results/cell.json: sha256 differs"], rp.CLEAR),
    (["results/other.json: sha256 differs"], rp.UNCLEAR),
    ([], rp.SILENT),
])
def test_a_reporting_probe_is_judged_by_the_problems_it_returns(returned, outcome):
    assert _outcome(Probe("verify()", "cell", lambda: returned, reports=True)) == outcome


def _stored() -> Path:
    return results.data_dir() / "results" / "cell.json"


def _prepare_store() -> None:
    _stored().parent.mkdir(parents=True)
    _stored().write_text("{}")


def test_a_store_probe_that_changes_or_removes_a_file_is_lost_whatever_it_raised():
    def modify():
        _stored().write_text('{"edited": true}')
        raise ValueError("cell is damaged")

    for call in (modify, lambda: _stored().unlink()):
        result = rp.run_probe(Probe("load(cell)", "cell", call, "store", prepare=_prepare_store))
        assert result.outcome == rp.LOST and "results/cell.json" in result.detail


def test_a_store_probe_that_keeps_every_file_is_classified_as_a_refusal():
    kept = Probe("load(cell)", "cell", _raise(ValueError("results/cell.json is damaged")), "store",
                 prepare=_prepare_store)
    assert _outcome(kept) == rp.CLEAR
    assert _outcome(Probe("load(cell)", "cell", lambda: None, "store", prepare=_prepare_store)) == rp.SILENT


def test_a_manifest_that_gains_an_entry_is_not_lost_but_one_that_loses_an_entry_is():
    entry = {"sha256": "0" * 64, "size": 2}

    def prepare():
        _prepare_store()
        (results.data_dir() / rp.MANIFEST).write_text(json.dumps({"format": 1, "files": {"results/cell.json": entry}}))

    def write(files):
        return lambda: (results.data_dir() / rp.MANIFEST).write_text(json.dumps({"format": 1, "files": files}))

    grown = write({"results/cell.json": entry, "results/new.json": entry})
    assert _outcome(Probe("save(new)", "new", grown, "store", prepare=prepare)) == rp.SILENT
    assert _outcome(Probe("save(new)", "new", write({"results/new.json": entry}), "store", prepare=prepare)) == rp.LOST


def test_probes_run_in_their_own_temporary_data_and_cache_folders():
    seen = []
    rp.run_probe(Probe("where", "x", lambda: seen.append((os.environ["ACTLIB_DATA"], os.environ["ACTLIB_CACHE"]))))
    data, cache = seen[0]
    assert not Path(data).exists() and not Path(cache).exists()  # removed afterwards
    assert Path(data).resolve() != (Path(__file__).resolve().parents[1] / "data")


def test_keyboard_interrupt_is_not_an_outcome():
    with pytest.raises(KeyboardInterrupt):
        rp.run_probe(Probe("f()", "x", _raise(KeyboardInterrupt())))


def test_the_total_line_counts_every_outcome():
    found = [rp.Result(Probe("a", "a", lambda: None), rp.CLEAR), rp.Result(Probe("b", "b", lambda: None), rp.SILENT)]
    assert rp.counts(found) == "tried 2: clear 1, unclear 0, silent 1, lost 0, refused-valid 0, ok 0"


def test_the_real_mode_probes_are_clear_or_ok_today():
    probes = rp.catalogue(["modes"])
    assert len(probes) >= 6
    for probe in probes:
        assert _outcome(probe) == (rp.OK if probe.kind == "accept" else rp.CLEAR), probe.name
