"""Every actlib cache lives under one root: ``$ACTLIB_CACHE``, or ``~/.cache/actlib`` when unset."""

from pathlib import Path

import pytest

from actlib import assets, data, training_state
from actlib._io import cache_root


def _cache_folders() -> dict[str, Path]:
    return {
        "assets": assets.cache_dir(),
        "datasets": data.dataset_cache_path("probe", {"n": 1}).parent,
        "training": training_state.training_state_dir(),
    }


def test_every_cache_follows_actlib_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("ACTLIB_CACHE", str(tmp_path / "root"))
    assert cache_root() == tmp_path / "root"
    assert _cache_folders() == {name: tmp_path / "root" / name for name in _cache_folders()}


@pytest.mark.parametrize("unset", ["delete", "empty"])
def test_unset_or_empty_variable_falls_back_to_the_home_cache(monkeypatch, tmp_path, unset):
    if unset == "delete":
        monkeypatch.delenv("ACTLIB_CACHE", raising=False)
    else:
        monkeypatch.setenv("ACTLIB_CACHE", "")
    monkeypatch.setenv("HOME", str(tmp_path))
    expected = tmp_path / ".cache" / "actlib"
    assert cache_root() == expected
    assert _cache_folders() == {name: expected / name for name in _cache_folders()}


def test_the_variable_is_read_on_every_call(monkeypatch, tmp_path):
    monkeypatch.setenv("ACTLIB_CACHE", str(tmp_path / "first"))
    first = training_state.training_state_dir()
    monkeypatch.setenv("ACTLIB_CACHE", str(tmp_path / "second"))
    assert first != training_state.training_state_dir() == tmp_path / "second" / "training"
