import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from actlib import assets

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def isolated(monkeypatch, tmp_path):
    """No assets root and an empty cache: nothing resolves unless a test places it."""
    monkeypatch.delenv("ACTLIB_ASSETS", raising=False)
    monkeypatch.setenv("ACTLIB_CACHE", str(tmp_path / "cache"))
    return tmp_path


def _place(root: Path, asset: assets.Asset, payload: bytes) -> Path:
    path = root / asset.subdir / asset.filename
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(payload)
    return path


def _fake_asset(payload: bytes, **changes) -> assets.Asset:
    from actlib._io import sha256_bytes

    fields = dict(name="fake", filename="fake.bin", subdir="x", sha256=sha256_bytes(payload),
                  size=len(payload), source="test", url=None)
    fields.update(changes)
    return assets.Asset(**fields)


def test_unknown_name_lists_known_assets():
    with pytest.raises(KeyError, match="antmaze_td3_actor"):
        assets.resolve("no-such-asset")


def _hide_vendored(monkeypatch, tmp_path):
    monkeypatch.setattr(assets, "VENDORED", tmp_path / "no-vendored-copies")


def test_resolves_from_assets_root_and_verifies(isolated, monkeypatch):
    payload = b"hello asset"
    asset = _fake_asset(payload)
    monkeypatch.setitem(assets.REGISTRY, "fake", asset)
    monkeypatch.setenv("ACTLIB_ASSETS", str(isolated / "root"))
    path = _place(isolated / "root", asset, payload)
    assert assets.resolve("fake") == path
    assert assets.available("fake")


@pytest.mark.parametrize("corrupt", [lambda b: b[:-1], lambda b: b[:-1] + bytes([b[-1] ^ 1])])
def test_truncated_or_flipped_file_is_rejected(isolated, monkeypatch, corrupt):
    payload = b"0123456789" * 10
    asset = _fake_asset(payload)
    monkeypatch.setitem(assets.REGISTRY, "fake", asset)
    monkeypatch.setenv("ACTLIB_ASSETS", str(isolated / "root"))
    _place(isolated / "root", asset, corrupt(payload))
    with pytest.raises(assets.AssetChecksumError, match="fake"):
        assets.resolve("fake")
    assert not assets.available("fake")


def test_missing_asset_without_url_says_how_to_get_it(isolated, monkeypatch):
    _hide_vendored(monkeypatch, isolated)
    with pytest.raises(FileNotFoundError, match="git checkout -- data/assets.*sha256 6a39158"):
        assets.resolve("antmaze_td3_actor")
    assert "antmaze_td3_actor" in assets.missing()
    assert assets.main() == 1


def test_download_failure_is_reported_and_nothing_written(isolated, monkeypatch):
    asset = _fake_asset(b"abc", url="http://127.0.0.1:9/unreachable")
    monkeypatch.setitem(assets.REGISTRY, "fake", asset)
    with pytest.raises(FileNotFoundError, match="download"):
        assets.resolve("fake", timeout=2)
    assert not (assets.cache_dir() / "x" / "fake.bin").exists()


def test_download_with_wrong_checksum_is_refused(isolated, monkeypatch):
    import io
    import urllib.request

    asset = _fake_asset(b"expected", url="http://example.invalid/file")
    monkeypatch.setitem(assets.REGISTRY, "fake", asset)
    monkeypatch.setattr(urllib.request, "urlopen", lambda *a, **k: io.BytesIO(b"tampered"))
    with pytest.raises(assets.AssetChecksumError, match="nothing was saved"):
        assets.resolve("fake")
    assert not (assets.cache_dir() / "x" / "fake.bin").exists()


def test_every_registered_asset_is_vendored_and_verified(isolated):
    """With no override and an empty cache, every asset resolves from the repository's data/assets/."""
    for name, asset in assets.REGISTRY.items():
        path = assets.resolve(name, download=False)
        assert path == assets.VENDORED / asset.subdir / asset.filename
    assert assets.missing() == {}
    assert assets.main() == 0


def test_repository_copy_wins_over_an_override_and_a_corrupt_copy_is_refused(isolated, monkeypatch):
    name = "pinball_simple_single"
    asset = assets.REGISTRY[name]
    override = isolated / "elsewhere"
    _place(override, asset, (assets.VENDORED / asset.subdir / asset.filename).read_bytes())
    monkeypatch.setenv("ACTLIB_ASSETS", str(override))
    assert assets.resolve(name).parent == assets.VENDORED / asset.subdir
    vendored = isolated / "vendored"
    _place(vendored, asset, b"not the layout")
    monkeypatch.setattr(assets, "VENDORED", vendored)
    with pytest.raises(assets.AssetChecksumError, match=name):
        assets.resolve(name)


def test_vendored_licences_are_present():
    licences = assets.VENDORED / "LICENSES"
    assert "MIT License" in (licences / "abs-mdp-MIT.txt").read_text()
    assert "Redistribution and use" in (licences / "rlpy-BSD-3-Clause.txt").read_text()


_OFFLINE_CHECK = textwrap.dedent("""
    import socket, sys
    def refuse(*args, **kwargs):
        raise OSError("network access attempted")
    socket.socket.connect = refuse
    socket.create_connection = refuse
    socket.getaddrinfo = refuse
    import actlib, actlib.assets as assets
    assert actlib.__file__.startswith(sys.argv[1]), actlib.__file__
    problems = assets.missing()
    print(problems)
    sys.exit(1 if problems else 0)
""")


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="needs git and a checkout")
def test_a_fresh_clone_resolves_every_asset_offline(tmp_path):
    """A `git clone` of this repository (committed files only), no override, an empty cache, sockets
    refused: every registered asset resolves from the clone itself."""
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(ROOT), str(clone)], check=True,
                   capture_output=True, timeout=120)
    env = {key: value for key, value in os.environ.items() if key not in ("ACTLIB_ASSETS", "ACTLIB_DATA")}
    env.update(ACTLIB_CACHE=str(tmp_path / "empty-cache"), PYTHONPATH=str(clone), PYTHONNOUSERSITE="1")
    done = subprocess.run([sys.executable, "-c", _OFFLINE_CHECK, str(clone)], cwd=clone, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
