"""tools/book/page_rules.py and page_facts.js: what the browser check fails a page for."""

import base64
import io
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

TOOLS = Path(__file__).resolve().parents[1] / "tools" / "book"
sys.path.insert(0, str(TOOLS))  # a folder of scripts

from check_server import with_facts_script  # noqa: E402
from page_rules import page_facts, violations  # noqa: E402


def _facts(**changes):
    facts = {"column_px": 688, "wide": [], "solutions": [], "images": [
        {"text": "a figure", "width": 640, "height": 480, "colours": 2}]}
    return {**facts, **changes}


def test_a_clean_page_passes_and_a_page_without_facts_fails():
    assert violations(_facts()) == []
    assert "page_facts.js did not run" in violations(None)[0]
    dom = '<body><p>x</p><script type="application/json" id="actbook-page-facts">{"a": 1}</script></body>'
    assert page_facts(dom) == {"a": 1} and page_facts("<body></body>") is None


def test_an_element_wider_than_the_column_fails_unless_it_scrolls():
    table = {"kind": "table", "overflow_px": 212, "scrolls": False, "text": "Table 4.2"}
    (problem,) = violations(_facts(wide=[table]))
    assert "table wider than its 688 px column by 212 px" in problem and "Table 4.2" in problem
    assert violations(_facts(wide=[{**table, "scrolls": True}])) == []


def test_visible_solutions_and_empty_images_fail():
    assert violations(_facts(solutions=["# Solution to exercise 1"])) == [
        "solution visible without a click: '# Solution to exercise 1'"]
    blank = {"text": "blank", "width": 100, "height": 100, "colours": 1}
    broken = {"text": "broken.png", "width": 0, "height": 0, "colours": 0}
    assert violations(_facts(images=[blank, broken])) == [
        "empty image (every pixel one colour): 'blank'", "image did not load: 'broken.png'"]


def test_the_server_adds_the_script_before_the_body_ends():
    assert with_facts_script(b"<html><body><p>x</p></body></html>") == (
        b'<html><body><p>x</p><script src="/__actbook_check__/page_facts.js"></script></body></html>')


def _png(pixels: np.ndarray) -> str:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(pixels.astype(np.uint8)).save(buffer, format="png")
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode()


_WIDE_TABLE = '<table><tr><td style="white-space:nowrap">' + "wide cell " * 60 + "</td></tr></table>"
_PAGE = """<!doctype html><html><head><style>article.bd-article {{ width: 688px; }}</style></head>
<body><article class="bd-article">{body}</article></body></html>"""


@pytest.mark.skipif(not shutil.which("chromium"), reason="needs chromium (apt-get install -y chromium)")
def test_pages_measured_in_chromium(tmp_path):
    stripes = np.zeros((8, 8, 3))
    stripes[::2] = 255
    pages = {
        "clean": (f'<div style="overflow-x:auto">{_WIDE_TABLE}</div><img src="{_png(stripes)}">'
                  '<details><summary>Show the solution</summary><pre># Solution to exercise 1</pre></details>'),
        "bad": (f'{_WIDE_TABLE}<pre># Solution to exercise 2</pre><img alt="blank" src="{_png(np.full((8, 8, 3), 255))}">'),
    }
    for name, body in pages.items():
        (tmp_path / f"{name}.html").write_text(_PAGE.format(body=body))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen([sys.executable, str(TOOLS / "check_server.py"), str(tmp_path), str(port)],
                              stderr=subprocess.DEVNULL)
    try:
        for _ in range(50):
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/clean.html")
                break
            except OSError:
                time.sleep(0.1)
        found = {}
        for name in pages:
            dom = subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--window-size=1280,1000",
                                  f"--user-data-dir={tmp_path / ('profile-' + name)}", "--virtual-time-budget=5000",
                                  "--dump-dom", f"http://127.0.0.1:{port}/{name}.html"],
                                 capture_output=True, text=True, timeout=120).stdout
            found[name] = violations(page_facts(dom))
    finally:
        server.terminate()
        server.wait()
    assert found["clean"] == []
    assert len(found["bad"]) == 3, found["bad"]
    assert found["bad"][0].startswith("table wider than its 688 px column")
    assert found["bad"][1] == "solution visible without a click: '# Solution to exercise 2'"
    assert found["bad"][2] == "empty image (every pixel one colour): 'blank'"
