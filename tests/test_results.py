import json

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
