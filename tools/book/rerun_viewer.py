#!/usr/bin/env python3
"""Put the Rerun web viewer and the chapters' recordings into the built book (never committed).

Usage (after ``jupyter-book build``)::

    python tools/book/rerun_viewer.py _build/html/_static/rerun            # viewer + build/rerun/*.rrd
    python tools/book/rerun_viewer.py OUT --recordings DIR_OR_FILE ... [--verify] [--check [--screenshot PNG]]

1. Exports the web viewer bundled in the installed rerun-sdk (``index.html``, ``re_viewer.js``,
   ``re_viewer_bg.wasm`` ~43 MB, ``sw.js``, icons) into ``OUT`` with
   :func:`actlib.viz.rerun.export_web_viewer` (the extension module serves them with
   ``rerun.serve_web_viewer``, as ``rerun --serve-web`` does; they are downloaded from that local
   server; ``index.html`` loses its Google Fonts links). A ``.rerun-version`` stamp skips the
   export when the same version is already there.
2. Copies the ``.rrd`` recordings (default: every ``*.rrd`` in
   :func:`actlib.viz.rerun.book_recording_dir`, i.e. ``$ACTBOOK_RERUN_DIR`` or ``build/rerun/``)
   next to the viewer, where :func:`actlib.viz.rerun.iframe_html` points.
3. ``--verify``: ``rerun rrd verify`` on each recording (analytics off).
4. ``--check``: serves ``OUT`` on 127.0.0.1, opens ``index.html?url=<first recording>`` in headless
   Chromium with every other host unreachable, and fails unless the viewer fetched the whole
   recording, asked no other host for anything (its release check and analytics are stopped by
   the fetch guard :func:`actlib.viz.rerun.insert_fetch_guard` puts in ``index.html``) and logged
   no console error; ``--screenshot PNG`` saves what it shows. Skips (exit 0) without Chromium.

Exit status: 0 ok, 1 a failed verification or check, 2 bad usage (no recordings found, ...);
``--allow-none`` makes "no recordings" a no-op with status 0.
"""

from __future__ import annotations

import argparse
import base64
import functools
import http.server
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from actlib.viz.rerun import (  # noqa: E402
    FETCH_GUARD_MARKER,
    WEB_VIEWER_FILES,
    book_recording_dir,
    export_web_viewer,
    verify_rrd,
)

STAMP = ".rerun-version"


def viewer_present(out: Path, version: str) -> bool:
    """True when ``out`` holds this rerun version's viewer, exported with the offline fetch guard."""
    stamp, index = out / STAMP, out / "index.html"
    return (stamp.is_file() and stamp.read_text().strip() == version
            and all((out / f).is_file() for f in WEB_VIEWER_FILES)
            and FETCH_GUARD_MARKER in index.read_text(encoding="utf-8", errors="replace"))


def install_viewer(out: Path) -> str:
    """Export the viewer into ``out`` unless this rerun version is already there; returns a message."""
    import rerun

    version = rerun.__version__
    if viewer_present(out, version):
        return f"web viewer {version} already in {out}"
    files = export_web_viewer(out)
    (out / STAMP).write_text(version + "\n")
    size = sum(f.stat().st_size for f in files) / 1e6
    return f"web viewer {version}: {len(files)} files, {size:.1f} MB -> {out}"


def find_recordings(sources: list[str] | None) -> list[Path]:
    paths = [Path(s) for s in sources] if sources else [book_recording_dir()]
    found: list[Path] = []
    for path in paths:
        if path.is_dir():
            found.extend(sorted(path.glob("*.rrd")))
        elif path.is_file() and path.suffix == ".rrd":
            found.append(path)
        else:
            raise FileNotFoundError(f"{path} is neither a folder nor an .rrd file")
    return found


def copy_recordings(recordings: list[Path], out: Path) -> list[Path]:
    copied = []
    for rrd in recordings:
        target = out / rrd.name
        if rrd.resolve() != target.resolve():
            tmp = target.with_name(f".{target.name}.tmp")
            shutil.copyfile(rrd, tmp)
            tmp.replace(target)
        copied.append(target)
    return copied


class _Recorder(http.server.SimpleHTTPRequestHandler):
    """Serves the folder and remembers every path it served completely."""

    served: list[str] = []
    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map, ".wasm": "application/wasm"}

    def log_message(self, format, *args):  # noqa: A002
        pass

    def do_GET(self):  # noqa: N802
        super().do_GET()
        self.served.append(urllib.parse.urlsplit(self.path).path)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        if shutil.which(name):
            return shutil.which(name)
    return None


class _DevTools:
    """A Chrome DevTools Protocol session on one tab that keeps the events the check cares about.

    ``off_host_requests``: every URL the page asked for that is not on 127.0.0.1 (the network is
    blocked, so these would fail; the viewer's fetch guard should stop them before they are made).
    ``console_errors``: the text of each ``console.error`` and uncaught exception.
    """

    def __init__(self, ws):
        self.ws = ws
        self.timeout = ws.gettimeout()
        self.ids = iter(range(1, 1 << 30))
        self.off_host_requests: list[str] = []
        self.console_errors: list[str] = []

    def _handle(self, message: dict) -> None:
        method, params = message.get("method"), message.get("params", {})
        if method == "Network.requestWillBeSent":
            url = params["request"]["url"]
            host = urllib.parse.urlsplit(url).hostname
            if urllib.parse.urlsplit(url).scheme in ("http", "https", "ws", "wss") and host != "127.0.0.1":
                self.off_host_requests.append(url)
        elif method == "Runtime.consoleAPICalled" and params.get("type") == "error":
            self.console_errors.append(" ".join(str(a.get("value", a.get("description", ""))) for a in params["args"])[:300])
        elif method == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            self.console_errors.append(str(details.get("exception", {}).get("description", details.get("text")))[:300])

    def call(self, method: str, **params) -> dict:
        """Send one command and return its reply, handling the events that arrive meanwhile."""
        ident = next(self.ids)
        self.ws.send(json.dumps({"id": ident, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv())
            if message.get("id") == ident:
                return message
            self._handle(message)

    def drain(self, seconds: float) -> None:
        """Handle events for ``seconds``."""
        import websocket

        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.ws.settimeout(min(left, 1.0))
            try:
                self._handle(json.loads(self.ws.recv()))
            except websocket.WebSocketTimeoutException:
                pass
        self.ws.settimeout(self.timeout)


def browser_check(out: Path, rrd: Path, *, wait_s: float = 20.0, timeout_s: float = 180.0,
                  screenshot: Path | None = None) -> tuple[bool, str]:
    """Open the viewer on ``rrd`` in headless Chromium (network blocked but 127.0.0.1).

    Fails unless the viewer fetched its files and the whole recording, asked no other host for
    anything, and logged no console error.
    """
    chrome = _chromium()
    if chrome is None:
        return True, "SKIPPED: no chromium found (apt-get install -y chromium)"
    try:
        import websocket  # websocket-client, in requirements.txt
    except ImportError:
        return True, "SKIPPED: websocket-client is not installed"
    _Recorder.served = []
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Recorder, directory=str(out)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    port = server.server_address[1]
    rrd_url = f"http://127.0.0.1:{port}/{urllib.parse.quote(rrd.name)}"
    page = f"http://127.0.0.1:{port}/index.html?url={urllib.parse.quote(rrd_url, safe='')}"
    debug_port = _free_port()
    profile = tempfile.mkdtemp(prefix="rerun-check-")
    browser = subprocess.Popen(
        [chrome, "--headless", "--no-sandbox", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", f"--user-data-dir={profile}",
         "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1", "--window-size=1280,800",
         f"--remote-debugging-port={debug_port}", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + timeout_s
        tabs = None
        while tabs is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{debug_port}/json", timeout=2) as response:
                    tabs = json.load(response)
            except OSError:
                if time.monotonic() > deadline or browser.poll() is not None:
                    return False, "chromium did not start its DevTools endpoint"
                time.sleep(0.2)
        target = next(t for t in tabs if t.get("type") == "page")
        ws = websocket.create_connection(target["webSocketDebuggerUrl"], timeout=timeout_s, suppress_origin=True)
        devtools = _DevTools(ws)
        for domain in ("Page", "Network", "Runtime"):
            devtools.call(f"{domain}.enable")
        devtools.call("Page.navigate", url=page)
        wanted = "/" + rrd.name
        while wanted not in _Recorder.served:
            if time.monotonic() > deadline:
                return False, f"the viewer never fetched {rrd.name} (served: {sorted(set(_Recorder.served))})"
            devtools.drain(0.5)
        devtools.drain(wait_s)  # let the viewer decode, draw, and make its start-up requests
        if screenshot is not None:
            shot = devtools.call("Page.captureScreenshot", format="png")
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            screenshot.write_bytes(base64.b64decode(shot["result"]["data"]))
        ws.close()
        missing = [p for p in ("/index.html", "/re_viewer.js", "/re_viewer_bg.wasm") if p not in _Recorder.served]
        if missing:
            return False, f"the viewer did not load {missing}"
        off_host = sorted(set(devtools.off_host_requests))
        if off_host:
            return False, f"the viewer tried to reach other hosts: {off_host}"
        if devtools.console_errors:
            return False, f"the viewer logged errors: {devtools.console_errors[:3]}"
        return True, (f"viewer loaded {rrd.name} from 127.0.0.1 with the network blocked, "
                      "no request to another host, no console error") + (
            f"; screenshot {screenshot}" if screenshot else "")
    finally:
        browser.terminate()
        try:
            browser.wait(timeout=10)
        except subprocess.TimeoutExpired:
            browser.kill()
        server.shutdown()
        shutil.rmtree(profile, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="output folder, e.g. _build/html/_static/rerun")
    parser.add_argument("--recordings", nargs="*", default=None,
                        help="folders or .rrd files (default: $ACTBOOK_RERUN_DIR or build/rerun)")
    parser.add_argument("--verify", action="store_true", help="run `rerun rrd verify` on each recording")
    parser.add_argument("--check", action="store_true", help="open the first recording in headless Chromium")
    parser.add_argument("--screenshot", type=Path, default=None, help="with --check: save a PNG")
    parser.add_argument("--allow-none", action="store_true", help="exit 0 when there is no recording")
    args = parser.parse_args(argv)
    try:
        recordings = find_recordings(args.recordings)
    except FileNotFoundError as error:
        if args.allow_none and args.recordings is None:
            recordings = []
        else:
            print(f"rerun_viewer: {error}", file=sys.stderr)
            return 2
    if not recordings:
        if args.allow_none:
            print("rerun_viewer: no .rrd recordings found; nothing to do")
            return 0
        print("rerun_viewer: no .rrd recordings found (run the chapter first, or pass --recordings)",
              file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"rerun_viewer: {install_viewer(args.out)}")
    copied = copy_recordings(recordings, args.out)
    print(f"rerun_viewer: {len(copied)} recording(s) -> {args.out}: {', '.join(p.name for p in copied)}")
    status = 0
    if args.verify:
        for rrd in copied:
            try:
                verify_rrd(rrd)
                print(f"rerun_viewer: verified {rrd.name}")
            except ValueError as error:
                print(f"rerun_viewer: FAIL {error}")
                status = 1
    if args.check and copied:
        ok, message = browser_check(args.out, copied[0], screenshot=args.screenshot)
        print(f"rerun_viewer: {'ok' if ok else 'FAIL'} browser check: {message}")
        status = status or (0 if ok else 1)
    return status


if __name__ == "__main__":
    sys.exit(main())
