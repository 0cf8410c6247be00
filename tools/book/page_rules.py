#!/usr/bin/env python3
"""Judge a page as a reader at 1280 px would, from the facts page_facts.js measured in Chromium.

Usage: python tools/book/page_rules.py DOM.html   (the page as ``chromium --dump-dom`` saved it)

Fails (exit 1, one line per problem) on
  - an element (table, display equation, code block, image) wider than the text column that
    is not inside a box that scrolls sideways: part of it is out of the reader's reach;
  - an exercise solution's code visible without a click;
  - an empty image: one that did not load, or whose pixels are all one colour;
  - a page without facts (page_facts.js did not run: the check itself is broken).
Exit 0 when the page passes, 2 on bad usage.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

_FACTS = re.compile(r'<script type="application/json" id="actbook-page-facts">(.*?)</script>', re.DOTALL)


def page_facts(dom: str) -> dict | None:
    """The facts page_facts.js wrote into a dumped page, or None when it wrote none."""
    match = _FACTS.search(dom)
    return json.loads(match.group(1)) if match else None


def violations(facts: dict | None) -> list[str]:
    """What a reader trips on, one sentence per problem (empty: the page passes)."""
    if facts is None:
        return ["no page facts: page_facts.js did not run (a JavaScript error, or the page never finished loading)"]
    found = [f"{w['kind']} wider than its {facts['column_px']} px column by {w['overflow_px']} px, not inside a "
             f"scrolling box: {w['text']!r}" for w in facts["wide"] if not w["scrolls"]]
    found += [f"solution visible without a click: {text!r}" for text in facts["solutions"]]
    for image in facts["images"]:
        if image["width"] == 0 or image["height"] == 0:
            found.append(f"image did not load: {image['text']!r}")
        elif image["colours"] == 1:
            found.append(f"empty image (every pixel one colour): {image['text']!r}")
    return found


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    problems = violations(page_facts(Path(argv[1]).read_text(errors="replace")))
    for problem in problems:
        print(problem)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
