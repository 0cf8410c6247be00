import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from actlib import results


@pytest.fixture(autouse=True)
def data_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("ACTLIB_DATA", str(tmp_path))
    return tmp_path


def _save(name="ch0_demo", **values):
    return results.save_result(name, values or {"diag": 0.99, "rows": [1, 2]}, config={"steps": 10},
                               seeds=[0, 1], wall_time_s=1.5, command="python -m actlib.reproduce ch0")


def test_roundtrip_with_provenance(data_folder):
    path = _save()
    record = results.load_result("ch0_demo")
    assert record["values"] == {"diag": 0.99, "rows": [1, 2]}
    assert record["seeds"] == [0, 1] and record["config"] == {"steps": 10}
    assert set(record["provenance"]) >= {"git_commit", "created_utc", "machine", "versions"}
    manifest = json.loads((data_folder / "manifest.json").read_text())
    assert "results/ch0_demo.json" in manifest["files"]
    assert results.verify_manifest() == []
    assert not list(path.parent.glob("*.tmp"))


@pytest.mark.parametrize("damage", ["truncate", "edit", "drop_entry"])
def test_tampered_results_are_refused(data_folder, damage):
    path = _save()
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[:-10])
    elif damage == "edit":
        path.write_text(path.read_text().replace("0.99", "0.999"))
    else:
        (data_folder / "manifest.json").write_text(json.dumps({"format": 1, "files": {}}))
    with pytest.raises(results.ResultIntegrityError, match="ch0_demo"):
        results.load_result("ch0_demo")
    assert results.verify_manifest()


def test_missing_result_names_the_regeneration_command():
    with pytest.raises(FileNotFoundError, match="actlib.reproduce"):
        results.load_result("ch9_nothing")


def test_bad_names_and_values_are_refused(data_folder):
    with pytest.raises(ValueError, match="result name"):
        results.result_path("../escape")
    with pytest.raises(ValueError, match="NaN"):
        _save("ch0_nan", diag=float("nan"))
    assert not (data_folder / "results" / "ch0_nan.json").exists()


def test_verify_manifest_reports_stray_and_missing_files(data_folder):
    path = _save()
    (data_folder / "results" / "stray.json").write_text("{}")
    path.unlink()
    problems = results.verify_manifest()
    assert any("stray.json" in p for p in problems) and any("missing" in p for p in problems)


def test_search_journals_are_checked_line_by_line_not_listed(data_folder):
    _save()
    journals = data_folder / "tuning"
    journals.mkdir()
    journal = journals / "ch3_grid2d_acf_quick.jsonl"
    journal.write_text('{"op_code": 0}\n{"op_code": 4}\n{"op_code": 5, "trial')  # a killed append
    assert results.verify_manifest() == []
    journal.write_text('{"op_code": 0}\nnot json\n{"op_code": 4}\n')
    assert any("ch3_grid2d_acf_quick.jsonl" in p and "line 2" in p for p in results.verify_manifest())
    journal.write_text('{"op_code": 0}\n[1, 2]\n')
    assert any("line 2 is not a JSON object" in p for p in results.verify_manifest())
    journal.write_text("{}\n")
    (journals / "notes.txt").write_text("a stray file in tuning/ is still reported")
    assert any("notes.txt" in p and "not in the manifest" in p for p in results.verify_manifest())
    kept = journals / "superseded"  # journals no table reads any more are kept, and still checked
    kept.mkdir()
    (kept / "ch4_dbn_diagonal_nash_at_reference_quick.jsonl").write_text('{"op_code": 0}\n')
    (journals / "notes.txt").unlink()
    assert results.verify_manifest() == []
    (kept / "ch4_dbn_diagonal_nash_at_reference_quick.jsonl").write_text("not json\n")
    assert any("superseded" in p and "line 1" in p for p in results.verify_manifest())
    outside = data_folder / "results" / "stray.jsonl"  # a .jsonl outside tuning/ is no journal
    outside.parent.mkdir(exist_ok=True)
    outside.write_text('{"op_code": 0}\n')
    assert any("stray.jsonl" in p and "not in the manifest" in p for p in results.verify_manifest())


def test_committed_data_matches_its_manifest(monkeypatch):
    monkeypatch.delenv("ACTLIB_DATA")
    assert results.verify_manifest() == []


# --------------------------------------------------------------------------------------------
# checkpoints: parameter pytrees as plain .npz, verified by the manifest
# --------------------------------------------------------------------------------------------

def _params():
    import numpy as np

    return {"encoder": {"kernel": np.arange(6, dtype=np.float32).reshape(2, 3),
                        "bias": np.array([0.5, -1.0, 2.0], np.float32)},
            "input_mean": np.linspace(0.0, 1.0, 4, dtype=np.float32)}


def _save_checkpoint(name="ch0_net"):
    return results.save_checkpoint(name, _params(), config={"steps": 10, "n_actions": 3},
                                   command="python -m actlib.reproduce ch0 --methods checkpoint")


def test_checkpoint_roundtrip_restores_structure_values_and_meta(data_folder):
    import numpy as np

    path = _save_checkpoint()
    like = {k: (v if not isinstance(v, dict) else {kk: np.zeros_like(vv) for kk, vv in v.items()})
            for k, v in _params().items()}
    like["input_mean"] = np.zeros(4, np.float32)
    params, meta = results.load_checkpoint("ch0_net", like)
    expected = _params()
    assert np.array_equal(params["encoder"]["kernel"], expected["encoder"]["kernel"])
    assert np.array_equal(params["encoder"]["bias"], expected["encoder"]["bias"])
    assert np.array_equal(params["input_mean"], expected["input_mean"])
    assert meta["config"] == {"steps": 10, "n_actions": 3} and "git_commit" in meta["provenance"]
    # the template may be a function of the stored meta (shapes that depend on the config)
    again, _ = results.load_checkpoint("ch0_net", lambda m: like if m["config"]["n_actions"] == 3 else None)
    assert np.array_equal(again["input_mean"], expected["input_mean"])
    # or only shapes and dtypes (jax.eval_shape of an init), with the same checks
    import jax

    shapes = jax.tree_util.tree_map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype), like)
    from_shapes, _ = results.load_checkpoint("ch0_net", shapes)
    assert np.array_equal(from_shapes["encoder"]["kernel"], expected["encoder"]["kernel"])
    shapes["input_mean"] = jax.ShapeDtypeStruct((4,), np.float64)
    with pytest.raises(ValueError, match=r"\['input_mean'\] is float32\[4\].*expects float64\[4\]"):
        results.load_checkpoint("ch0_net", shapes)
    assert path.relative_to(data_folder).as_posix() in json.loads((data_folder / "manifest.json").read_text())["files"]
    assert results.verify_manifest() == []


@pytest.mark.parametrize("damage", ["truncate", "flip_byte", "drop_entry"])
def test_tampered_checkpoints_are_refused(data_folder, damage):
    path = _save_checkpoint()
    raw = bytearray(path.read_bytes())
    if damage == "truncate":
        path.write_bytes(bytes(raw[:-50]))
    elif damage == "flip_byte":
        raw[len(raw) // 2] ^= 0xFF
        path.write_bytes(bytes(raw))
    else:
        (data_folder / "manifest.json").write_text(json.dumps({"format": 1, "files": {}}))
    with pytest.raises(results.ResultIntegrityError, match="ch0_net"):
        results.load_checkpoint("ch0_net", _params())


def test_checkpoint_of_another_model_is_refused_by_name(data_folder):
    import numpy as np

    _save_checkpoint()
    wrong_shape = _params()
    wrong_shape["encoder"]["kernel"] = np.zeros((3, 3), np.float32)
    with pytest.raises(ValueError, match=r"\['encoder'\]\['kernel'\].*float32\[2, 3\].*float32\[3, 3\]"):
        results.load_checkpoint("ch0_net", wrong_shape)
    with pytest.raises(ValueError, match="holds parameters"):
        results.load_checkpoint("ch0_net", {"other": np.zeros(2, np.float32)})


def test_bad_checkpoints_are_refused_before_writing(data_folder):
    import numpy as np

    with pytest.raises(ValueError, match="finite"):
        results.save_checkpoint("ch0_nan", {"w": np.array([1.0, np.nan])}, config={}, command="x")
    with pytest.raises(ValueError, match="no array leaves"):
        results.save_checkpoint("ch0_empty", {}, config={}, command="x")
    with pytest.raises(ValueError, match="checkpoint name"):
        results.checkpoint_path("../escape")
    with pytest.raises(FileNotFoundError, match="actlib.reproduce"):
        results.load_checkpoint("ch0_absent", _params())
    assert not (data_folder / "checkpoints").exists() or not list((data_folder / "checkpoints").iterdir())


# --------------------------------------------------------------------------------------------
# the store cannot lose a record (issue 22)
# --------------------------------------------------------------------------------------------

_ORIGIN = {"git_commit": "test", "created_utc": "2026-01-01T00:00:00+00:00", "machine": {}, "versions": {}}


def _save_values(name, values):
    return results.save_result(name, values, config={"steps": 10}, seeds=[0], wall_time_s=2.0,
                               command="python -m actlib.reproduce ch0", origin=_ORIGIN)


def _register_raw(data_folder, relative: str, data: bytes):
    """Put ``data`` at ``relative`` and list it in the manifest by hand (a registered malformed file)."""
    import hashlib

    path = data_folder / relative
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    manifest_path = data_folder / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {"format": 1, "files": {}}
    manifest["files"][relative] = {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}
    manifest_path.write_text(json.dumps(manifest))
    return path


# Run in a child process: save_result with os.fsync/os.replace/tempfile.mkstemp wrapped so that the
# child SIGKILLs itself just before the k-th of those calls (every step boundary of a write). The
# package is stubbed so the child imports actlib.results without jax (0.3 s, not 5 s).
_KILLED_SAVE = textwrap.dedent("""
    import os, signal, sys, tempfile, types
    package = types.ModuleType("actlib")
    package.__path__ = [sys.argv[1]]
    sys.modules["actlib"] = package
    from actlib import results

    kill_at, calls = int(sys.argv[2]), [0]

    def killing(function):
        def wrapped(*args, **kwargs):
            calls[0] += 1
            if calls[0] == kill_at:
                os.kill(os.getpid(), signal.SIGKILL)
            return function(*args, **kwargs)
        return wrapped

    os.fsync, os.replace, tempfile.mkstemp = map(killing, (os.fsync, os.replace, tempfile.mkstemp))
    results.save_result("ch0_demo", {"diag": 0.5}, config={"steps": 10}, seeds=[0], wall_time_s=2.0,
                        command="python -m actlib.reproduce ch0", origin={"git_commit": "new"})
    print("COMPLETED", calls[0])
""")


@pytest.mark.parametrize("earlier", [True, False], ids=["rewrite", "first_write"])
def test_a_save_killed_at_any_step_leaves_the_old_or_the_new_record(data_folder, monkeypatch, earlier):
    """SIGKILL before every fsync, rename and temporary file of save_result: the record read back
    is always the old one or the new one, and cleaning up leaves a manifest with no problem."""
    package = str(Path(results.__file__).parent)
    read_back = {}  # kill point -> (folder, the diag read back after the kill; None: no record)
    for kill_at in range(1, 40):
        folder = data_folder / f"kill{kill_at}"
        monkeypatch.setenv("ACTLIB_DATA", str(folder))
        if earlier:
            _save_values("ch0_demo", {"diag": 0.25})
        child = subprocess.run([sys.executable, "-c", _KILLED_SAVE, package, str(kill_at)],
                               env={**os.environ, "ACTLIB_DATA": str(folder)}, capture_output=True,
                               text=True, timeout=60)
        assert child.returncode in (0, -signal.SIGKILL), child.stderr
        try:
            diag = results.load_result("ch0_demo")["values"]["diag"]
        except FileNotFoundError:
            assert not earlier, f"killed before call {kill_at}: the old record is lost"
            diag = None
        assert diag in ((0.25, 0.5) if earlier else (None, 0.5)), kill_at
        read_back[kill_at] = folder, diag
        if child.returncode == 0:
            break
    else:
        pytest.fail("save_result never completed")
    assert diag == 0.5 and kill_at > 4  # the last run completed; every step before it was killed
    assert {d for _, d in read_back.values()} == ({0.25, 0.5} if earlier else {None, 0.5})
    for kill_at, (folder, diag) in read_back.items():  # what a kill left is cleared, not counted forever
        monkeypatch.setenv("ACTLIB_DATA", str(folder))
        results.clean_stale_temporaries(older_than_s=0)
        assert results.verify_manifest() == [], kill_at
        again = results.load_result("ch0_demo")["values"]["diag"] if diag is not None else None
        assert again == diag and not list(folder.rglob("*.tmp")), kill_at


def test_a_failed_manifest_write_keeps_the_old_record_and_leaves_nothing(data_folder, monkeypatch):
    """A data/ that cannot be written (here: the manifest write fails) must not strand a new,
    unregistered result where the old one was."""
    _save_values("ch0_demo", {"diag": 0.25})
    before = sorted(p.name for p in (data_folder / "results").iterdir())

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(data_folder / "manifest.json"))

    monkeypatch.setattr(results, "_write_manifest", refuse)
    with pytest.raises(PermissionError):
        _save_values("ch0_demo", {"diag": 0.5})
    monkeypatch.undo()
    monkeypatch.setenv("ACTLIB_DATA", str(data_folder))
    assert results.load_result("ch0_demo")["values"]["diag"] == 0.25
    assert sorted(p.name for p in (data_folder / "results").iterdir()) == before  # no temporary left
    assert results.verify_manifest() == []


def test_stale_temporaries_are_cleaned_but_fresh_ones_are_left_to_their_writer(data_folder):
    path = _save_values("ch0_demo", {"diag": 0.25})
    stale, fresh = path.parent / ".ch0_demo.json.abc.tmp", path.parent / ".ch0_other.json.def.tmp"
    stale.write_text('{"half": ')
    fresh.write_text('{"half": ')
    os.utime(stale, (time.time() - 3600, time.time() - 3600))
    assert any("temporary file" in p for p in results.verify_manifest())
    notes = results.clean_stale_temporaries()
    assert not stale.exists() and fresh.exists()  # a write outside the lock may still own it
    assert notes == ["removed results/.ch0_demo.json.abc.tmp, the temporary file of an interrupted write"]
    results.clean_stale_temporaries(older_than_s=0)
    assert results.verify_manifest() == []


_DAMAGED_MANIFESTS = {
    "deleted": None,
    "truncated": b'{"files": {"results/ch0_demo.json": {"sha',
    "empty": b"",
    "not_utf8": b'{"files": {}, "format": 1, "x": "\xff\xfe"}',
    "list": b"[]",
    "files_list": b'{"files": [], "format": 1}',
    "no_size": b'{"files": {"results/ch0_demo.json": {"sha256": "' + b"0" * 64 + b'"}}, "format": 1}',
    "size_as_text": b'{"files": {"results/ch0_demo.json": {"sha256": "' + b"0" * 64 + b'", "size": "9"}}, "format": 1}',
    "no_format": b'{"files": {}}',
    "escaping_key": b'{"files": {"../x.json": {"sha256": "' + b"0" * 64 + b'", "size": 1}}, "format": 1}',
}


@pytest.mark.parametrize("damage", sorted(_DAMAGED_MANIFESTS))
def test_a_damaged_manifest_is_an_error_naming_the_file_and_the_remedy(data_folder, damage):
    path = _save_values("ch0_demo", {"diag": 0.25})
    manifest = data_folder / "manifest.json"
    if _DAMAGED_MANIFESTS[damage] is None:
        manifest.unlink()
    else:
        manifest.write_bytes(_DAMAGED_MANIFESTS[damage])
    stored = path.read_bytes()
    for attempt in (lambda: results.load_result("ch0_demo"), results.verify_manifest,
                    lambda: _save_values("ch0_demo", {"diag": 0.5}), results.check_store,
                    results.clean_stale_temporaries):
        with pytest.raises(results.ManifestError, match=r"manifest\.json.*git checkout data/manifest\.json"):
            attempt()
    assert path.read_bytes() == stored  # nothing was written, not even a temporary file
    assert sorted(p.name for p in path.parent.iterdir()) == ["ch0_demo.json"]
    assert not manifest.exists() or manifest.read_bytes() == _DAMAGED_MANIFESTS[damage]


def test_a_new_store_needs_no_manifest_but_a_missing_one_beside_results_is_refused(data_folder):
    assert results.check_store(writable=True) == []  # an empty folder is a new store
    _save_values("ch0_demo", {"diag": 0.25})
    assert json.loads((data_folder / "manifest.json").read_text())["files"]
    (data_folder / "manifest.json").unlink()
    with pytest.raises(results.ManifestError, match="is missing.*results/ch0_demo.json"):
        results.check_store()


def test_check_store_refuses_a_folder_it_cannot_write(data_folder):
    (data_folder / "manifest.json").write_text('{"files": {}, "format": 1}')
    (data_folder / "results").write_text("a file where the results folder should be")
    with pytest.raises(PermissionError, match="results cannot be written"):
        results.check_store(writable=True)


@pytest.mark.parametrize("record, problem", [
    ([1, 2], "holds a JSON list"),
    ({"format": 1, "name": "ch0_demo", "values": {}, "config": {}, "seeds": [0], "command": "x",
      "provenance": {}}, "no 'wall_time_s'"),
    ({"format": 1, "name": "ch0_demo", "values": [], "config": {}, "seeds": [0], "wall_time_s": 1.0,
      "command": "x", "provenance": {}}, "'values' is list"),
    ({"format": 1, "name": "ch0_other", "values": {}, "config": {}, "seeds": [0], "wall_time_s": 1.0,
      "command": "x", "provenance": {}}, "record of 'ch0_other'"),
    ({"format": 1, "name": "ch0_demo", "values": {}, "config": {}, "seeds": [0.5], "wall_time_s": 1.0,
      "command": "x", "provenance": {}}, "seeds"),
    ({"format": 1, "name": "ch0_demo", "values": {}, "config": {}, "seeds": [0], "wall_time_s": True,
      "command": "x", "provenance": {}}, "'wall_time_s' is bool"),
])
def test_a_registered_but_malformed_record_is_refused_naming_the_file(data_folder, record, problem):
    _register_raw(data_folder, "results/ch0_demo.json", json.dumps(record).encode())
    with pytest.raises(results.ResultIntegrityError, match=rf"ch0_demo\.json is registered but .*{problem}"):
        results.load_result("ch0_demo")


def test_a_registered_record_that_is_not_utf8_json_is_refused(data_folder):
    _register_raw(data_folder, "results/ch0_demo.json", b'{"values": "\xff"}')
    with pytest.raises(results.ResultIntegrityError, match=r"ch0_demo\.json is registered but is not UTF-8"):
        results.load_result("ch0_demo")


def test_symbolic_links_never_serve_another_files_numbers(data_folder, tmp_path_factory):
    target = _save_values("ch0_real", {"diag": 0.25})
    link = data_folder / "results" / "ch0_alias.json"
    link.symlink_to(target.name)
    manifest = json.loads((data_folder / "manifest.json").read_text())  # even when registered
    manifest["files"]["results/ch0_alias.json"] = manifest["files"]["results/ch0_real.json"]
    (data_folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(results.ResultIntegrityError, match="ch0_alias.json is a symbolic link"):
        results.load_result("ch0_alias")
    assert any("ch0_alias.json" in p and "symbolic link" in p for p in results.verify_manifest())
    outside = tmp_path_factory.mktemp("outside") / "ch0_far.json"
    outside.write_text(target.read_text())
    (data_folder / "results" / "ch0_far.json").symlink_to(outside)
    with pytest.raises(results.ResultIntegrityError, match="ch0_far.json is a symbolic link"):
        results.load_result("ch0_far")
    assert any("ch0_far.json" in p and "symbolic link" in p for p in results.verify_manifest())
    assert results.load_result("ch0_real")["values"]["diag"] == 0.25
    (data_folder / "results" / "ch0_folder.json").mkdir()
    with pytest.raises(results.ResultIntegrityError, match="ch0_folder.json is not a regular file"):
        results.load_result("ch0_folder")


def test_a_symlinked_results_folder_is_refused_for_reading_and_writing(data_folder, tmp_path_factory):
    elsewhere = tmp_path_factory.mktemp("elsewhere")
    (data_folder / "manifest.json").write_text('{"files": {}, "format": 1}')
    (data_folder / "results").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(results.ResultIntegrityError, match="symbolic link"):
        _save_values("ch0_demo", {"diag": 0.25})
    assert not list(elsewhere.iterdir())
    assert any("results: is a symbolic link" in p for p in results.verify_manifest())


_GOOD_RECORD = dict(config={"steps": 10}, seeds=[0, 1], wall_time_s=1.5, command="python -m actlib.reproduce ch0")


@pytest.mark.parametrize("change, error, message", [
    ({"values": {"x": object()}}, TypeError, r"^result 'ch0_new': values must be JSON-serialisable"),
    ({"values": {"x": float("nan")}}, ValueError, r"^result 'ch0_new': values must be JSON-serialisable without NaN"),
    ({"values": [1, 2]}, TypeError, r"^values must be a mapping"),
    ({"config": "abc"}, TypeError, r"^config must be a mapping"),
    ({"config": {"f": object()}}, TypeError, r"^result 'ch0_new': config must be JSON-serialisable"),
    ({"seeds": [1.5]}, TypeError, r"^seeds\[0\] must be an integer; got 1\.5"),
    ({"seeds": [0, True]}, TypeError, r"^seeds\[1\] must be an integer; got True"),
    ({"seeds": ["a"]}, TypeError, r"^seeds\[0\] must be an integer"),
    ({"seeds": "01"}, TypeError, r"^seeds must be a sequence of integers"),
    ({"wall_time_s": -1.0}, ValueError, r"^wall_time_s must be a finite number >= 0; got -1\.0"),
    ({"wall_time_s": "1"}, ValueError, r"^wall_time_s must be a finite number >= 0"),
    ({"wall_time_s": float("nan")}, ValueError, r"^wall_time_s must be a finite number >= 0"),
    ({"command": 5}, TypeError, r"^command must be a string; got int 5"),
])
def test_save_result_refuses_bad_arguments_naming_them_and_writes_nothing(data_folder, change, error, message):
    """``seeds=[1.5]`` was stored as [1], ``wall_time_s=-1`` and ``command=5`` as given; others failed
    with messages naming no argument ("dictionary update sequence element #0 ...")."""
    kwargs = {"values": {"x": 1.0}, **_GOOD_RECORD, **change}
    values = kwargs.pop("values")
    with pytest.raises(error, match=message):
        results.save_result("ch0_new", values, **kwargs)
    assert not (data_folder / "results").exists() or not list((data_folder / "results").iterdir())
    assert not (data_folder / "manifest.json").exists()


def test_save_result_takes_numpy_seeds_and_times_as_the_numbers_they_hold(data_folder):
    import numpy as np

    results.save_result("ch0_new", {"x": 1.0}, **{**_GOOD_RECORD, "seeds": (np.int64(3),),
                                                  "wall_time_s": np.float32(2.5)})
    record = results.load_result("ch0_new")
    assert record["seeds"] == [3] and record["wall_time_s"] == 2.5


def test_checkpoint_refusals_name_params_and_like(data_folder):
    import numpy as np

    results.save_checkpoint("ch0_net", {"w": np.zeros(3, np.float32)}, config={}, command="c")
    with pytest.raises(ValueError, match=r"^checkpoint 'ch0_net': params\['w'\] must be a finite numeric array"):
        results.save_checkpoint("ch0_net", {"w": np.full(3, np.nan)}, config={}, command="c")
    with pytest.raises(ValueError, match=r"\['w'\] is float32\[3\], but like \(the model given\) expects float32\[4\]"):
        results.load_checkpoint("ch0_net", {"w": np.zeros(4, np.float32)})
    with pytest.raises(ValueError, match=r"but like \(the model given\) has \[\"\['v'\]\"\]"):
        results.load_checkpoint("ch0_net", {"v": np.zeros(3, np.float32)})
