#!/usr/bin/env python3
"""Fail if a built page shows an exercise solution's code or printed answer without a click.

Usage: python tools/book/check_solutions.py [_build/html]

A solution code cell (its source starts with ``# Solution``) must be tagged ``hide-cell``, which
MyST-NB renders as a closed ``<details>`` element holding both the source and the outputs. This
scans every ``*.html`` page under the build folder and reports each solution comment found in a
code block outside any ``<details>``, or inside one that is rendered open. Exit status 0 when
clean, 1 otherwise, 2 on bad usage.
"""

from __future__ import annotations

import re
import sys
from html.parser import HTMLParser
from pathlib import Path

SOLUTION = re.compile(r"^\s*#\s*Solution", re.IGNORECASE)


class SolutionScanner(HTMLParser):
    """Collects the solution comments of code blocks that a reader sees without clicking."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.closed_details = 0   # <details> elements enclosing the current position, not open
        self.open_details = 0     # ... rendered open (<details open>)
        self.stack: list[str] = []
        self.in_pre = 0
        self.visible: list[str] = []
        self._line = ""

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "details":
            is_open = any(name == "open" for name, _ in attrs)
            self.stack.append("open" if is_open else "closed")
            self.open_details += is_open
            self.closed_details += not is_open
        elif tag == "pre":
            self.in_pre += 1
            self._line = ""

    def handle_endtag(self, tag: str) -> None:
        if tag == "details" and self.stack:
            kind = self.stack.pop()
            self.open_details -= kind == "open"
            self.closed_details -= kind == "closed"
        elif tag == "pre" and self.in_pre:
            self.in_pre -= 1

    def handle_data(self, data: str) -> None:
        if not self.in_pre:
            return
        self._line += data
        lines = self._line.split("\n")
        for line in lines[:-1]:
            self._check(line)
        self._line = lines[-1]
        self._check(self._line, partial=True)

    def _check(self, line: str, partial: bool = False) -> None:
        if SOLUTION.match(line) and self.closed_details == 0:
            text = line.strip()[:70]
            if not partial or text not in self.visible:
                self.visible.append(text)


def visible_solutions(html: str) -> list[str]:
    """The solution comments of ``html`` that show without a click (empty: all hidden)."""
    scanner = SolutionScanner()
    scanner.feed(html)
    return list(dict.fromkeys(scanner.visible))


def main(argv: list[str]) -> int:
    if len(argv) > 2:
        print(__doc__, file=sys.stderr)
        return 2
    build = Path(argv[1] if len(argv) == 2 else "_build/html")
    if not build.is_dir():
        print(f"check_solutions: no build folder {build}", file=sys.stderr)
        return 2
    problems = [f"{page.relative_to(build)}: {text!r}" for page in sorted(build.rglob("*.html"))
                for text in visible_solutions(page.read_text(errors="replace"))]
    for problem in problems:
        print(f"check_solutions: visible without a click: {problem}")
    print(f"check_solutions: {len(problems)} visible solution(s) in {build}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
