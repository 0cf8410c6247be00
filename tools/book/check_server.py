#!/usr/bin/env python3
"""Serve a built book on 127.0.0.1 for check_browser.sh, with page_facts.js added to every page.

Usage: python tools/book/check_server.py BUILD_DIR PORT

Like ``python -m http.server --directory BUILD_DIR --bind 127.0.0.1 PORT`` (and logging the same
way, so check_browser.sh still finds 404s in its log), except that each ``.html`` response gets
``<script src="/__actbook_check__/page_facts.js">`` before ``</body>``. The build itself is not
changed: a reader's copy of the book never loads the script.
"""

from __future__ import annotations

import functools
import http.server
import sys
from pathlib import Path

SCRIPT_URL = "/__actbook_check__/page_facts.js"
SCRIPT = Path(__file__).with_name("page_facts.js")
TAG = f'<script src="{SCRIPT_URL}"></script>'.encode()


def with_facts_script(page: bytes) -> bytes:
    """``page`` with the facts script before its last ``</body>`` (appended when there is none)."""
    at = page.rfind(b"</body>")
    return page[:at] + TAG + page[at:] if at >= 0 else page + TAG


class Handler(http.server.SimpleHTTPRequestHandler):
    def _send(self, body: bytes, content_type: str) -> None:
        self.send_response(200)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def do_GET(self) -> None:  # noqa: N802 (http.server's naming)
        path = self.path.split("?", 1)[0].split("#", 1)[0]
        if path == SCRIPT_URL:
            return self._send(SCRIPT.read_bytes(), "text/javascript")
        local = Path(self.translate_path(path))
        if local.is_dir():
            local = local / "index.html"
        if local.suffix == ".html" and local.is_file():
            return self._send(with_facts_script(local.read_bytes()), "text/html; charset=utf-8")
        return super().do_GET()


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    handler = functools.partial(Handler, directory=argv[1])
    with http.server.ThreadingHTTPServer(("127.0.0.1", int(argv[2])), handler) as server:
        server.serve_forever()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
