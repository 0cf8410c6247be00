"""actlib.viz.rerun and tools/book/rerun_viewer.py: recordings, verification, iframe, fallback, asset copier."""

from __future__ import annotations

import importlib.util
import re
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from actlib.envs.cube import CubeData, factor_blocks, observe, phase_names
from actlib.viz import rerun as rv

ROOT = Path(__file__).resolve().parents[1]


def episode_data(n=40) -> CubeData:
    """Two episodes; in episode 0 the arm picks cube0 up at step 10 and lets go at step 25."""
    t = np.arange(n)
    state = np.zeros((n, 9), np.float32)
    state[:, 0], state[:, 1], state[:, 2] = 0.4, -0.2 + 0.01 * t, 0.1
    state[:, 3:6], state[:, 6:9] = [0.4, -0.1, 0.02], [0.5, 0.2, 0.02]
    held = (t >= 10) & (t < 25)
    state[held, 3:6] = state[held, 0:3]
    phase = np.where(held, 1, 0).astype(np.int32)
    next_state = np.roll(state, -1, axis=0)
    next_state[-1] = state[-1]
    return CubeData(env_name="cube-double", state=state, next_state=next_state, obs=observe("cube-double", state),
                    next_obs=observe("cube-double", next_state), action=np.zeros((n, 5), np.float32), phase=phase,
                    contact=held.astype(np.float32), oracle_phase=np.zeros(n, np.int32),
                    episode=(t >= 30).astype(np.int32), phase_names=phase_names(2), factor_blocks=factor_blocks(2))


def test_log_cube_episode_writes_a_verified_recording(tmp_path):
    data = episode_data()
    z = np.random.default_rng(0).normal(size=(len(data), 6))
    path = rv.log_cube_episode(tmp_path / "sub" / "ep0.rrd", data, 0, z, latent_blocks={"a": [0, 1, 2], "b": [3]})
    assert path.is_file() and path.stat().st_size > 1000
    assert path.read_bytes()[:4] == b"RRF2"  # the .rrd file header
    assert "verified" in rv.verify_rrd(path)
    assert [p.name for p in path.parent.iterdir()] == ["ep0.rrd"]  # no temporary file left behind
    # latents of the episode only, and a truncated episode, are accepted too
    rv.log_cube_episode(tmp_path / "ep0b.rrd", data, 0, z[:30], max_steps=12)
    assert "verified" in rv.verify_rrd(tmp_path / "ep0b.rrd")


def test_log_cube_episode_rejects_bad_input(tmp_path):
    data = episode_data()
    with pytest.raises(ValueError, match=".rrd"):
        rv.log_cube_episode(tmp_path / "x.txt", data, 0)
    with pytest.raises(ValueError, match="episode 5"):
        rv.log_cube_episode(tmp_path / "x.rrd", data, 5)
    with pytest.raises(TypeError):
        rv.log_cube_episode(tmp_path / "x.rrd", {"state": 1}, 0)
    with pytest.raises(ValueError, match="latents"):
        rv.log_cube_episode(tmp_path / "x.rrd", data, 0, np.zeros((7, 3)))
    with pytest.raises(ValueError, match="latent block"):
        rv.log_cube_episode(tmp_path / "x.rrd", data, 0, np.zeros((40, 3)), latent_blocks={"a": [3]})
    with pytest.raises(ValueError, match="max_steps"):
        rv.log_cube_episode(tmp_path / "x.rrd", data, 0, max_steps=0)
    assert not list(tmp_path.iterdir())


def test_log_cube_episode_is_atomic(tmp_path, monkeypatch):
    data = episode_data()
    target = tmp_path / "ep.rrd"
    target.write_bytes(b"old")

    def boom(*args, **kwargs):
        raise RuntimeError("interrupted")

    monkeypatch.setattr(rv, "_log_episode", boom)
    with pytest.raises(RuntimeError):
        rv.log_cube_episode(target, data, 0)
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["ep.rrd"]


def test_verify_rrd_rejects_garbage(tmp_path):
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not a recording")
    with pytest.raises(ValueError, match="rejected"):
        rv.verify_rrd(bad)
    with pytest.raises(FileNotFoundError):
        rv.verify_rrd(tmp_path / "missing.rrd")


def test_rerun_cli_env_turns_analytics_off():
    env = rv.rerun_cli_env({"PATH": "/bin", "FORCE_RERUN_ANALYTICS": "1"})
    assert env == {"PATH": "/bin", "CI": "1"}


def test_iframe_html():
    snippet = rv.iframe_html("cube double.rrd", height=300, title="a <replay>")
    iframe, script = snippet.split("\n", 1)
    assert iframe.startswith('<iframe class="rerun-viewer" id="rerun-') and 'height="300"' in iframe
    assert "a &lt;replay&gt;" in iframe and "src=" not in iframe  # src is set by the script
    ident = re.search(r'id="([^"]+)"', iframe).group(1)
    assert f'document.getElementById("{ident}")' in script
    assert 'new URL("../_static/rerun/index.html", document.baseURI)' in script
    assert 'new URL("cube double.rrd", viewer)' in script and "encodeURIComponent(rrd.href)" in script
    assert rv.iframe_html("cube double.rrd", height=300, title="a <replay>") == snippet  # deterministic
    assert rv.iframe_html("a.rrd") != rv.iframe_html("b.rrd")
    for bad in (dict(rrd_url=""), dict(rrd_url='x"onload="y'), dict(rrd_url="a.rrd", height=10),
                dict(rrd_url="a.rrd", element_id="bad id")):
        with pytest.raises(ValueError):
            rv.iframe_html(**bad)


def test_episode_animation_html():
    import matplotlib

    matplotlib.use("Agg")
    out = rv.episode_animation_html(episode_data(), 0, frames=3, dpi=30)
    assert out.count("data:image/png;base64") == 3
    with pytest.raises(ValueError):
        rv.episode_animation_html(episode_data(), 0, frames=1)


@pytest.fixture(scope="module")
def viewer_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("viewer")
    written = rv.export_web_viewer(folder)
    assert sorted(p.name for p in written) == sorted(rv.WEB_VIEWER_FILES)
    return folder


def test_export_web_viewer(viewer_dir):
    assert (viewer_dir / "re_viewer_bg.wasm").read_bytes()[:4] == b"\0asm"
    assert (viewer_dir / "re_viewer_bg.wasm").stat().st_size > 10_000_000
    index = (viewer_dir / "index.html").read_text()
    assert "re_viewer.js" in index and "re_viewer_bg.wasm" in index
    assert not re.search(r'<script[^>]+src="https?://', index)  # nothing loaded from the web
    assert not re.search(r"<link[^>]+href=[\"']https?://", index) and "favicon.ico" in index
    assert index.count(rv.FETCH_GUARD_MARKER) == 1  # the release check and analytics stay on the machine


def test_strip_external_links():
    page = ('<head><link rel="icon" href="favicon.ico" />\n<link rel="preconnect" href="https://fonts.x" />'
            '<link\n  href="//cdn.y/css"\n  rel="stylesheet"\n/><LINK HREF="HTTP://z"></head>')
    assert rv.strip_external_links(page) == '<head><link rel="icon" href="favicon.ico" />\n</head>'


def test_insert_fetch_guard_goes_first_in_head_once():
    page = '<!doctype html><html><HEAD lang="en"><script src="re_viewer.js"></script></HEAD></html>'
    guarded = rv.insert_fetch_guard(page)
    head_end = guarded.index(">", guarded.index("<HEAD")) + 1
    assert guarded[head_end:].lstrip().startswith(f'<script id="{rv.FETCH_GUARD_MARKER}">')
    assert guarded.index(rv.FETCH_GUARD_MARKER) < guarded.index("re_viewer.js")  # before the viewer loads
    assert "window.location.origin" in guarded and "status: 403" in guarded
    assert guarded.replace(rv._FETCH_GUARD, "").replace("\n", "") == page.replace("\n", "")  # nothing else touched
    assert rv.insert_fetch_guard(guarded) == guarded  # idempotent
    with pytest.raises(ValueError, match="no <head>"):
        rv.insert_fetch_guard("<html><body></body></html>")


def load_tool():
    spec = importlib.util.spec_from_file_location("rerun_viewer_tool", ROOT / "tools" / "book" / "rerun_viewer.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_rerun_viewer_tool_copies_assets_and_recordings(viewer_dir, tmp_path, capsys, monkeypatch):
    tool = load_tool()
    out = tmp_path / "_build" / "html" / "_static" / "rerun"
    out.mkdir(parents=True)
    for name in rv.WEB_VIEWER_FILES:  # a previous export of the same version is reused
        (out / name).symlink_to(viewer_dir / name)
    import rerun

    (out / tool.STAMP).write_text(rerun.__version__ + "\n")
    recordings = tmp_path / "build" / "rerun"
    rv.log_cube_episode(recordings / "ep0.rrd", episode_data(), 0)
    monkeypatch.setenv(rv.BOOK_RECORDINGS_ENV, str(recordings))
    assert tool.main([str(out), "--verify"]) == 0
    printed = capsys.readouterr().out
    assert "already in" in printed and "verified ep0.rrd" in printed
    assert (out / "ep0.rrd").read_bytes() == (recordings / "ep0.rrd").read_bytes()
    # no recordings: usage error, unless allowed
    empty = tmp_path / "empty"
    empty.mkdir()
    assert tool.main([str(out), "--recordings", str(empty)]) == 2
    assert tool.main([str(out), "--recordings", str(tmp_path / "nope")]) == 2


def test_browser_check_records_off_host_requests_and_console_errors():
    tool = load_tool()
    devtools = tool._DevTools(type("FakeSocket", (), {"gettimeout": lambda self: 5.0})())
    events = [
        {"method": "Network.requestWillBeSent", "params": {"request": {"url": "http://127.0.0.1:8000/a.rrd"}}},
        {"method": "Network.requestWillBeSent", "params": {"request": {"url": "https://tel.rerun.io/api/pog"}}},
        {"method": "Network.requestWillBeSent", "params": {"request": {"url": "data:image/png;base64,AA"}}},
        {"method": "Runtime.consoleAPICalled", "params": {"type": "warning", "args": [{"value": "slow"}]}},
        {"method": "Runtime.consoleAPICalled", "params": {"type": "error", "args": [{"value": "Failed to fetch"}]}},
        {"method": "Runtime.exceptionThrown", "params": {"exceptionDetails": {"text": "Uncaught",
                                                                              "exception": {"description": "boom"}}}},
    ]
    for event in events:
        devtools._handle(event)
    assert devtools.off_host_requests == ["https://tel.rerun.io/api/pog"]
    assert devtools.console_errors == ["Failed to fetch", "boom"]


def test_rerun_viewer_tool_exports_when_missing(tmp_path, monkeypatch):
    tool = load_tool()
    calls = []

    def fake_export(folder):
        calls.append(folder)
        paths = []
        for name in rv.WEB_VIEWER_FILES:
            (folder / name).write_bytes(rv.insert_fetch_guard("<head></head>").encode() if name == "index.html" else b"x")
            paths.append(folder / name)
        return paths

    monkeypatch.setattr(tool, "export_web_viewer", fake_export)
    message = tool.install_viewer(tmp_path)
    assert calls == [tmp_path] and "6 files" in message
    assert "already" in tool.install_viewer(tmp_path) and len(calls) == 1
    # a viewer exported before the fetch guard existed is exported again
    (tmp_path / "index.html").write_text("<head></head>")
    assert "already" not in tool.install_viewer(tmp_path) and len(calls) == 2


def test_show_in_notebook_serves_locally(viewer_dir, monkeypatch):
    pytest.importorskip("IPython")
    try:
        import rerun_notebook  # noqa: F401
        pytest.skip("rerun-notebook is installed: the widget path is used instead")
    except ImportError:
        pass
    frame = rv.show_in_notebook(episode_data(), 0, viewer_dir=viewer_dir, max_steps=10)
    assert frame.src.startswith("http://127.0.0.1:") and "index.html?url=http%3A%2F%2F127.0.0.1" in frame.src
    with urllib.request.urlopen(frame.src, timeout=10) as response:
        assert b"re_viewer.js" in response.read()
    rrd_url = urllib.request.unquote(frame.src.split("?url=", 1)[1])
    with urllib.request.urlopen(rrd_url, timeout=10) as response:
        assert response.read()[:4] == b"RRF2"
