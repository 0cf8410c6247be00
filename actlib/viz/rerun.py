"""Rerun replays of cube-manipulation episodes with their phases (thesis Chapter 6, §6.4).

Three ways to look at one episode of :class:`actlib.envs.cube.CubeData`:

* :func:`log_cube_episode` writes a Rerun recording (``.rrd``, offline, atomically) with the
  effector and cubes as 3-D boxes, their trajectories, the phase as a text label and as one
  coloured 0/1 series per phase, the contact events, and (optionally) learned latent blocks as
  scalar plots, all on the timelines ``step`` (control step in the episode) and ``time``
  (seconds, 20 Hz). Open it with ``rerun file.rrd`` (desktop viewer) or in a browser.
* In a live kernel, :func:`show_in_notebook` shows the viewer inline without the network: with
  the ``rerun-notebook`` widget (when installed) it selects the assets bundled in its wheel
  (``RERUN_NOTEBOOK_ASSET=serve-local``; the widget's default fetches the viewer from the
  network); otherwise it serves the web viewer that ships inside ``rerun-sdk`` from a local HTTP
  server (127.0.0.1) and returns an iframe.
* In the static book, :func:`iframe_html` embeds the bundled web viewer
  (``index.html?url=<rrd>``; ``tools/book/rerun_viewer.py`` copies it into the build), and
  :func:`episode_animation_html` is the fallback for readers without WebAssembly: a matplotlib 3-D
  animation (``to_jshtml``).

Analytics: the Python SDK writes ``.rrd`` files without any telemetry; the ``rerun`` executable
announces anonymous usage analytics on its first run. :func:`rerun_cli_env` is the environment
under which this module (and the book's tools) run that executable: ``CI=1``, which its analytics
crate treats as "disabled on CI" (checked with ``RUST_LOG=debug rerun rrd verify``: "Analytics
disabled on CI", and no analytics files are written). To opt out for your own use of the viewer,
run ``rerun analytics disable``.
"""

from __future__ import annotations

import contextlib
import functools
import html
import http.server
import json
import os
import re
import shutil
import subprocess
import tempfile
import threading
import urllib.parse
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from actlib import checks
from actlib._io import atomic_write_bytes, cache_root

__all__ = [
    "PHASE_COLOURS",
    "CUBE_COLOURS",
    "rerun_cli_env",
    "rerun_executable",
    "log_cube_episode",
    "verify_rrd",
    "iframe_html",
    "show_in_notebook",
    "episode_animation_html",
    "export_web_viewer",
    "WEB_VIEWER_FILES",
    "BOOK_RECORDINGS_ENV",
    "book_recording_dir",
    "strip_external_links",
    "insert_fetch_guard",
    "FETCH_GUARD_MARKER",
]

#: RGB per phase index (0 free motion, then one per cube).
PHASE_COLOURS = np.array([[150, 150, 150], [230, 70, 80], [60, 120, 230], [80, 180, 80], [230, 170, 40]], np.uint8)
#: RGB of each cube (matches the phase that grasps it).
CUBE_COLOURS = PHASE_COLOURS[1:]
EFFECTOR_COLOUR = np.array([30, 30, 30], np.uint8)
CUBE_HALF_SIZE = 0.02  # OGBench cubes are 4 cm
CONTROL_DT = 0.05  # seconds per env.step (20 Hz)
#: What the web viewer needs, as served by the rerun-sdk's bundled viewer server.
WEB_VIEWER_FILES = ("index.html", "re_viewer.js", "re_viewer_bg.wasm", "sw.js", "favicon.ico", "apple-touch-icon.png")


#: Environment variable naming the folder where chapters write the recordings the book embeds.
BOOK_RECORDINGS_ENV = "ACTBOOK_RERUN_DIR"


def book_recording_dir() -> Path:
    """Where a chapter writes the ``.rrd`` files the book embeds: ``$ACTBOOK_RERUN_DIR``, or
    ``build/rerun/`` in the repository. ``tools/book/rerun_viewer.py`` copies them, with the web
    viewer, into ``_build/html/_static/rerun/`` after the book is built."""
    configured = os.environ.get(BOOK_RECORDINGS_ENV, "").strip()
    if configured:
        return Path(configured)
    return Path(__file__).resolve().parents[2] / "build" / "rerun"


def rerun_cli_env(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for running the ``rerun`` executable with its analytics off (``CI=1``)."""
    env = dict(os.environ if base is None else base)
    env["CI"] = "1"
    env.pop("FORCE_RERUN_ANALYTICS", None)
    return env


def rerun_executable() -> str:
    """Path of the ``rerun`` executable shipped with rerun-sdk (FileNotFoundError if absent)."""
    try:
        import rerun_cli

        candidate = Path(rerun_cli.__file__).parent / "rerun"
        if candidate.is_file():
            return str(candidate)
    except ImportError:
        pass
    found = shutil.which("rerun")
    if found is None:
        raise FileNotFoundError("the `rerun` executable was not found (install rerun-sdk)")
    return found


# ---------------------------------------------------------------------------------------------
# Recording


def _episode_rows(data, episode: int) -> np.ndarray:
    from actlib.envs.cube import CubeData

    if not isinstance(data, CubeData):
        raise TypeError(f"expected an actlib.envs.cube.CubeData; got {type(data).__name__}")
    checks.integer("episode", episode, wrong_type=TypeError)
    rows = np.flatnonzero(data.episode == int(episode))
    if rows.size == 0:
        raise ValueError(f"episode {episode} is not in the data (episodes {int(data.episode.min())}.."
                         f"{int(data.episode.max())})")
    return rows


def _check_latents(latents, latent_blocks, n_rows: int, n_data: int) -> dict[str, np.ndarray]:
    if latents is None:
        if latent_blocks is not None:
            raise ValueError("latent_blocks given without latents")
        return {}
    z = np.asarray(latents, np.float64)
    if z.ndim != 2 or z.shape[0] not in (n_rows, n_data):
        raise ValueError(f"latents must be [N, d_z] for the whole data (N = {n_data}) or the episode "
                         f"({n_rows} steps); got shape {z.shape}")
    if not np.all(np.isfinite(z)):
        raise ValueError("latents contain NaN or Inf")
    if latent_blocks is None:
        latent_blocks = {f"z{j}": (j,) for j in range(z.shape[1])}
    out = {}
    for name, cols in dict(latent_blocks).items():
        cols = tuple(int(c) for c in cols)
        if not cols or any(not 0 <= c < z.shape[1] for c in cols):
            raise ValueError(f"latent block {name!r} must list columns in [0, {z.shape[1]}); got {cols}")
        out[str(name)] = cols
    return {"z": z, "blocks": out}


def _log_episode(rec, data, rows: np.ndarray, latents: Mapping) -> None:
    import rerun as rr

    n_cubes = data.n_cubes
    names = data.phase_names
    effector = data.state[rows, :3]
    cubes = data.state[rows, 3:].reshape(len(rows), n_cubes, 3)
    phase = data.phase[rows]
    contact = data.contact[rows]
    cube_colours = CUBE_COLOURS[np.arange(n_cubes) % len(CUBE_COLOURS)]

    # Static parts: the workspace floor, the trajectories, series styles.
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/table", rr.Boxes3D(mins=[[0.2, -0.4, -0.005]], sizes=[[0.45, 0.8, 0.005]],
                                      colors=[[210, 200, 180]]), static=True)
    rec.log("world/trajectory/effector", rr.LineStrips3D([effector], colors=[EFFECTOR_COLOUR], radii=0.001),
            static=True)
    for i in range(n_cubes):
        rec.log(f"world/trajectory/cube{i}", rr.LineStrips3D([cubes[:, i]], colors=[cube_colours[i]], radii=0.0015),
                static=True)
    for p, name in enumerate(names):
        rec.log(f"phase/series/{name}", rr.SeriesLines(colors=[PHASE_COLOURS[p % len(PHASE_COLOURS)]], names=[name],
                                                        widths=[3.0]), static=True)
    rec.log("contact/gripper_contact", rr.SeriesLines(colors=[[0, 0, 0]], names=["gripper_contact"]), static=True)
    for name in latents.get("blocks", {}):
        rec.log(f"latents/{name}", rr.SeriesLines(names=[f"{name}[{c}]" for c in latents["blocks"][name]]),
                static=True)

    z = latents.get("z")
    if z is not None and z.shape[0] == len(data) and len(rows) != len(data):
        z = z[rows]
    previous = None
    for k in range(len(rows)):
        rec.set_time("step", sequence=k)
        rec.set_time("time", duration=k * CONTROL_DT)
        p = int(phase[k])
        colour = PHASE_COLOURS[p % len(PHASE_COLOURS)]
        rec.log("world/effector", rr.Points3D([effector[k]], colors=[colour], radii=0.012,
                                              labels=[names[p]], show_labels=True))
        held = np.zeros(n_cubes, bool)
        if p > 0:
            held[p - 1] = True
        rec.log("world/cubes", rr.Boxes3D(centers=cubes[k], half_sizes=np.full((n_cubes, 3), CUBE_HALF_SIZE),
                                          colors=cube_colours, labels=[f"cube{i}" + (" (held)" if held[i] else "")
                                                                       for i in range(n_cubes)],
                                          fill_mode="solid"))
        rec.log("phase/label", rr.TextDocument(f"step {k}: phase {p} = {names[p]}"))
        for q, name in enumerate(names):
            rec.log(f"phase/series/{name}", rr.Scalars([1.0 if q == p else 0.0]))
        rec.log("contact/gripper_contact", rr.Scalars([float(contact[k])]))
        if previous is not None and p != previous:
            if previous == 0:
                text, level = f"contact: grasp of {names[p][6:]} begins ({names[previous]} -> {names[p]})", "INFO"
            elif p == 0:
                text, level = f"release: {names[previous][6:]} let go ({names[previous]} -> {names[p]})", "WARN"
            else:
                text, level = f"switch: {names[previous]} -> {names[p]}", "WARN"
            rec.log("events", rr.TextLog(text, level=level, color=colour))
        previous = p
        if z is not None:
            for name, cols in latents["blocks"].items():
                rec.log(f"latents/{name}", rr.Scalars(z[k, list(cols)]))


def _blueprint(latent_names: Sequence[str]):
    """The layout: 3-D scene and phase label left; phase, contact, latents and events right."""
    import rerun.blueprint as rrb

    right = [rrb.TimeSeriesView(origin="phase/series", name="phase (one 0/1 series per phase)"),
             rrb.TimeSeriesView(origin="contact", name="gripper contact")]
    right += [rrb.TimeSeriesView(origin=f"latents/{name}", name=f"latent block {name}") for name in latent_names]
    right.append(rrb.TextLogView(origin="events", name="contact events"))
    layout = rrb.Horizontal(
        rrb.Vertical(rrb.Spatial3DView(origin="world", name="effector and cubes"),
                     rrb.TextDocumentView(origin="phase/label", name="phase"), row_shares=[6, 1]),
        rrb.Vertical(*right), column_shares=[3, 2])
    return rrb.Blueprint(layout, rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(state="collapsed"))


def log_cube_episode(path: str | os.PathLike, data, episode: int, latents=None, *,
                     latent_blocks: Mapping[str, Sequence[int]] | None = None, max_steps: int | None = None,
                     application_id: str = "actlib-cube") -> Path:
    """Write one episode of ``data`` to a Rerun recording at ``path`` (atomically).

    Entities (timelines ``step`` and ``time``): ``world/effector`` (a point coloured and labelled
    by the phase), ``world/cubes`` (boxes, 4 cm, labelled "(held)" while grasped),
    ``world/trajectory/*`` (the whole episode's paths, static), ``world/table``, ``phase/label``
    (text, per step), ``phase/series/<name>`` (one 0/1 series per phase, in the phase's colour:
    a coloured phase timeline), ``contact/gripper_contact`` (the contact signal), ``events``
    (a text log entry at each grasp start, release or switch), and ``latents/<block>`` (one
    multi-series plot per learned block, when ``latents`` is given).

    Args:
        path: destination ``.rrd`` file (its folder is created).
        data: :class:`actlib.envs.cube.CubeData`.
        episode: which episode (a value of ``data.episode``).
        latents: optional float ``[N, d_z]`` (for all of ``data``, or only the episode's rows).
        latent_blocks: block name -> latent columns (default: one block per column).
        max_steps: log only the first ``max_steps`` steps of the episode.
        application_id: the recording's application id.

    Returns:
        The path written.
    """
    import rerun as rr

    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"a Rerun recording path must end in .rrd; got {str(path)!r}")
    rows = _episode_rows(data, episode)
    if max_steps is not None:
        checks.positive_int("max_steps", max_steps)
        rows = rows[:max_steps]
    lat = _check_latents(latents, latent_blocks, len(_episode_rows(data, episode)), len(data))
    if lat and lat["z"].shape[0] != len(data):
        lat["z"] = lat["z"][: len(rows)]
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        rec = rr.RecordingStream(application_id, recording_id=f"{data.env_name}-episode{int(episode)}",
                                 send_properties=False)
        rec.save(tmp, default_blueprint=_blueprint(list(lat.get("blocks", {}))))
        _log_episode(rec, data, rows, lat)
        rec.flush()
        rec.disconnect()
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def verify_rrd(path: str | os.PathLike, *, timeout: float = 120.0) -> str:
    """Check a recording with ``rerun rrd verify`` (analytics off); returns its output.

    Raises:
        FileNotFoundError: no such file, or no ``rerun`` executable.
        ValueError: the recording failed verification.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    done = subprocess.run([rerun_executable(), "rrd", "verify", str(path)], capture_output=True, text=True,
                          timeout=timeout, env=rerun_cli_env())
    output = (done.stdout + done.stderr).strip()
    if done.returncode != 0:
        raise ValueError(f"rerun rrd verify rejected {path}: {output}")
    return output


# ---------------------------------------------------------------------------------------------
# Viewing


def iframe_html(rrd_url: str, *, viewer_url: str = "../_static/rerun/index.html", height: int = 520,
                title: str = "Rerun replay", element_id: str | None = None) -> str:
    """An ``<iframe>`` (plus a 3-line script) showing ``rrd_url`` in the web viewer at ``viewer_url``.

    rerun 0.41's web viewer only loads an *absolute* ``http(s)`` ``?url=`` (a bare or ``./``
    relative name fails: checked in headless Chromium), and a static page does not know its own
    address when it is built. So the snippet's script resolves ``viewer_url`` against the page and
    ``rrd_url`` against the viewer, then sets ``src = <viewer>?url=<encoded absolute rrd>``. With
    the default layout (``_static/rerun/`` holding the viewer assets and the ``.rrd`` files, the
    chapter page in ``chapters/``) pass the file name: ``iframe_html("cube_double_ep0.rrd")``.
    The page must be served over HTTP (``python -m http.server``); ``file://`` was not tested.

    Args:
        rrd_url: the recording, relative to the viewer's folder (or absolute).
        viewer_url: the viewer's ``index.html``, relative to the page (or absolute).
        height: iframe height in pixels (>= 100).
        title: the iframe's accessible title.
        element_id: the iframe's id (default: derived from the two URLs).
    """
    for name, value in (("rrd_url", rrd_url), ("viewer_url", viewer_url)):
        if not isinstance(value, str) or not value or any(c in value for c in "<>\"\n"):
            raise ValueError(f"{name} must be a non-empty URL string without <, >, quotes or newlines; got {value!r}")
    checks.integer("height", height, minimum=100, note="pixels")
    if element_id is None:
        import hashlib

        element_id = "rerun-" + hashlib.sha256(f"{viewer_url}|{rrd_url}".encode()).hexdigest()[:10]
    if not element_id.replace("-", "").replace("_", "").isalnum():
        raise ValueError(f"element_id must be alphanumeric with - or _; got {element_id!r}")
    return (f'<iframe class="rerun-viewer" id="{element_id}" title="{html.escape(title)}" width="100%" '
            f'height="{height}" style="border: 1px solid #ccc;" allow="fullscreen"></iframe>\n'
            f'<script>(function () {{\n'
            f'  var viewer = new URL({json.dumps(viewer_url)}, document.baseURI);\n'
            f'  var rrd = new URL({json.dumps(rrd_url)}, viewer);\n'
            f'  document.getElementById({json.dumps(element_id)}).src = '
            f'viewer.href + "?url=" + encodeURIComponent(rrd.href);\n'
            f'}})();</script>')


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # noqa: A002 - the base class's signature
        pass

    def end_headers(self):
        self.send_header("Cache-Control", "no-store")
        super().end_headers()

    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map, ".wasm": "application/wasm",
                      ".js": "text/javascript"}


@functools.lru_cache(maxsize=8)
def _serve_folder(folder: str) -> int:
    """Serve ``folder`` on 127.0.0.1 from a daemon thread (once per folder); returns the port."""
    handler = functools.partial(_QuietHandler, directory=folder)
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return int(server.server_address[1])


def show_in_notebook(data, episode: int, latents=None, *, latent_blocks=None, max_steps: int | None = None,
                     viewer_dir: str | os.PathLike | None = None, width: int = 900, height: int = 560):
    """Show an episode in the Rerun viewer inside a live notebook, offline.

    With ``rerun-notebook`` installed: ``RERUN_NOTEBOOK_ASSET`` is set to ``serve-local`` unless it
    already names local assets (``serve-local`` / ``inline`` / a path), the episode is logged into
    a fresh recording and a ``rerun.notebook.Viewer`` widget is returned. Without it: the web
    viewer bundled in rerun-sdk is exported to ``viewer_dir`` (default a per-user cache folder,
    done once), the episode's ``.rrd`` is written next to it, the folder is served on 127.0.0.1
    and an ``IPython.display.IFrame`` is returned (the browser must run on the kernel's machine).

    The widget's saved state holds no recording, so neither form shows anything in a static page:
    the book uses :func:`iframe_html` and :func:`episode_animation_html` there. (rerun-notebook is
    not in requirements.txt; the widget branch was written against rerun 0.41's
    ``rerun.notebook.Viewer`` signature but not run here. The local-server branch is tested.)
    """
    rows = _episode_rows(data, episode)
    try:
        import rerun_notebook  # noqa: F401
    except ImportError:
        rerun_notebook = None
    if rerun_notebook is not None:
        asset = os.environ.get("RERUN_NOTEBOOK_ASSET", "")
        if asset == "" or asset.startswith(("http://", "https://")):
            os.environ["RERUN_NOTEBOOK_ASSET"] = "serve-local"
        import rerun as rr

        if max_steps is not None:
            rows = rows[:max_steps]
        rec = rr.RecordingStream("actlib-cube", recording_id=f"{data.env_name}-episode{int(episode)}-live",
                                 send_properties=False)
        lat = _check_latents(latents, latent_blocks, len(_episode_rows(data, episode)), len(data))
        if lat and lat["z"].shape[0] != len(data):
            lat["z"] = lat["z"][: len(rows)]
        viewer = rr.notebook.Viewer(recording=rec, width=width, height=height,
                                    blueprint=_blueprint(list(lat.get("blocks", {}))))
        _log_episode(rec, data, rows, lat)
        rec.flush()
        return viewer
    from IPython.display import IFrame

    folder = Path(viewer_dir) if viewer_dir is not None else cache_root() / "rerun_web_viewer"
    index = folder / "index.html"
    if not ((folder / "re_viewer_bg.wasm").is_file() and index.is_file()
            and FETCH_GUARD_MARKER in index.read_text(encoding="utf-8", errors="replace")):
        export_web_viewer(folder)  # missing, or exported before the fetch guard existed
    name = f"{data.env_name}_episode{int(episode)}.rrd"
    log_cube_episode(folder / name, data, episode, latents, latent_blocks=latent_blocks, max_steps=max_steps)
    port = _serve_folder(str(folder.resolve()))
    rrd = urllib.parse.quote(f"http://127.0.0.1:{port}/{name}", safe="")
    return IFrame(f"http://127.0.0.1:{port}/index.html?url={rrd}", width=width, height=height)


_LINK = re.compile(r"<link\b[^>]*>", re.IGNORECASE)
_EXTERNAL_HREF = re.compile(r"""href\s*=\s*["']\s*(?:https?:)?//""", re.IGNORECASE)


#: Marks the script :func:`insert_fetch_guard` puts into the viewer's ``index.html``.
FETCH_GUARD_MARKER = "actlib-offline-fetch-guard"
_FETCH_GUARD = f"""<script id="{FETCH_GUARD_MARKER}">
  // Inserted by actlib: this copy of the Rerun viewer fetches only from the server it came from.
  // Its version check (api.github.com) and usage analytics (tel.rerun.io) get a local 403 reply
  // and never reach the network.
  (function () {{
    var pageFetch = window.fetch.bind(window);
    window.fetch = function (resource, options) {{
      var url = new URL(resource instanceof Request ? resource.url : String(resource), window.location.href);
      if (url.origin === window.location.origin) return pageFetch(resource, options);
      return Promise.resolve(new Response("", {{status: 403, statusText: "off-site request refused (offline viewer)"}}));
    }};
  }})();
</script>
"""
_HEAD = re.compile(r"<head\b[^>]*>", re.IGNORECASE)


def insert_fetch_guard(page: str) -> str:
    """Put a script first in ``page``'s ``<head>`` that keeps every ``fetch`` on the page's own origin.

    rerun 0.41's web viewer calls home from the reader's browser: a release check to
    ``api.github.com`` and usage analytics to ``tel.rerun.io``, with no setting to turn either off
    on the web (``?notebook=1`` does not; checked with Chromium's DevTools). The viewer makes all
    its requests with ``window.fetch``, so the script wraps it: same-origin requests (the viewer's
    own files and the book's ``.rrd`` recordings) go through; any other is answered locally with an
    empty 403 response, which the viewer takes as "no update" and "analytics not sent". A
    recording on another host (``?url=https://elsewhere/...``) is therefore refused too. Applying
    it twice changes nothing.

    Raises:
        ValueError: ``page`` has no ``<head>`` element.
    """
    if FETCH_GUARD_MARKER in page:
        return page
    head = _HEAD.search(page)
    if head is None:
        raise ValueError("the viewer's index.html has no <head> element to put the offline fetch guard in")
    return page[:head.end()] + "\n" + _FETCH_GUARD + page[head.end():]


def strip_external_links(page: str) -> str:
    """Drop the ``<link>`` elements of ``page`` whose ``href`` is off-site.

    rerun 0.41's ``index.html`` preconnects to and loads the Inter font from Google Fonts (three
    ``<link>`` tags); that is the only off-site load in the HTML itself (its analytics script is
    added only on ``app.rerun.io``; the wasm's own requests are :func:`insert_fetch_guard`'s job). Without them the loading screen uses a system font; the viewer itself
    renders with the fonts compiled into the wasm. Everything else is kept byte for byte.
    """
    return _LINK.sub(lambda m: "" if _EXTERNAL_HREF.search(m.group(0)) else m.group(0), page)


def export_web_viewer(folder: str | os.PathLike, *, timeout: float = 120.0) -> list[Path]:
    """Copy the web viewer bundled in rerun-sdk into ``folder`` (atomically, file by file).

    The assets are embedded in the ``rerun_bindings`` extension, which serves them with
    ``rerun.serve_web_viewer`` (what ``rerun --serve-web`` also does). This function starts that
    server on a free 127.0.0.1 port in a child process, downloads :data:`WEB_VIEWER_FILES` from it
    and stops it. ``index.html`` loses its off-site font links (:func:`strip_external_links`) and
    gains a fetch guard (:func:`insert_fetch_guard`), so the copy neither loads nor sends anything
    off its own origin. About 43 MB
    (``re_viewer_bg.wasm``): never commit them.

    Returns:
        The files written.
    """
    import socket
    import sys
    import time
    import urllib.request

    folder = Path(folder)
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    code = ("import time, rerun as rr\n"
            f"rr.serve_web_viewer(web_port={port}, open_browser=False)\n"
            "time.sleep(1e6)\n")
    child = subprocess.Popen([sys.executable, "-c", code], env=rerun_cli_env(), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    written = []
    try:
        base = f"http://127.0.0.1:{port}/"
        deadline = time.monotonic() + timeout
        while True:
            try:
                with urllib.request.urlopen(base + "index.html", timeout=5) as response:
                    response.read()
                break
            except OSError:
                if child.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("the rerun-sdk web viewer server did not start") from None
                time.sleep(0.2)
        for name in WEB_VIEWER_FILES:
            with urllib.request.urlopen(base + name, timeout=timeout) as response:
                payload = response.read()
            if name == "index.html":
                payload = insert_fetch_guard(strip_external_links(payload.decode("utf-8"))).encode("utf-8")
            written.append(atomic_write_bytes(folder / name, payload))
    finally:
        child.terminate()
        with contextlib.suppress(subprocess.TimeoutExpired):
            child.wait(timeout=10)
        if child.poll() is None:
            child.kill()
    return written


def episode_animation_html(data, episode: int, *, frames: int = 40, max_steps: int | None = None,
                           fps: int = 8, dpi: int = 60) -> str:
    """A static, WebAssembly-free replay: a matplotlib 3-D animation as HTML (``to_jshtml``).

    ``frames`` evenly spaced steps of the episode (or of its first ``max_steps``) show the
    effector (coloured by phase), the cubes and the trails so far; the title names the phase.
    Each frame is embedded as a PNG, so keep ``frames`` and ``dpi`` small (40 frames at dpi 60 is
    about 1 MB).
    """
    import matplotlib.pyplot as plt
    from matplotlib import animation

    from actlib.viz.widgets import offline_jshtml

    rows = _episode_rows(data, episode)
    if max_steps is not None:
        rows = rows[:max_steps]
    frames = checks.positive_int("frames", frames, minimum=2)
    steps = np.unique(np.linspace(0, len(rows) - 1, min(frames, len(rows))).round().astype(int))
    effector = data.state[rows, :3]
    cubes = data.state[rows, 3:].reshape(len(rows), data.n_cubes, 3)
    phase = data.phase[rows]
    colours = PHASE_COLOURS / 255.0
    fig = plt.figure(figsize=(5, 4))
    ax = fig.add_subplot(projection="3d")

    def draw(j):
        k = steps[j]
        ax.cla()
        ax.set_xlim(0.2, 0.65)
        ax.set_ylim(-0.4, 0.4)
        ax.set_zlim(0.0, 0.4)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        ax.plot(*effector[: k + 1].T, color="black", lw=0.8)
        for i in range(data.n_cubes):
            ax.plot(*cubes[: k + 1, i].T, color=colours[1 + i % (len(colours) - 1)], lw=1.2)
            ax.scatter(*cubes[k, i], marker="s", s=120, color=colours[1 + i % (len(colours) - 1)])
        ax.scatter(*effector[k], s=60, color=colours[phase[k] % len(colours)], edgecolor="black")
        ax.set_title(f"step {k}: {data.phase_names[phase[k]]}")

    anim = animation.FuncAnimation(fig, draw, frames=len(steps), interval=1000 // max(int(fps), 1))
    try:
        with plt.rc_context({"savefig.dpi": dpi}):
            out = offline_jshtml(anim.to_jshtml(fps=fps, default_mode="once"))
    finally:
        plt.close(fig)
    return out
