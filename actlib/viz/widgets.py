"""Interactive figures that keep working in the static HTML book.

:func:`offline_jshtml` makes a matplotlib ``Animation.to_jshtml()`` page fragment self-contained.

:func:`frame_tabs` shows precomputed frames as the tabs of an ``ipywidgets.Tab``. Switching tabs
happens in the browser, so the saved widget state of the rendered page responds with no kernel
(the book serves the widget manager locally, see ``tools/book``), and a live kernel behaves the
same. Slider-driven variants (``jslink`` from a slider to the selected frame) were tried and did
not update in the static widget manager (html-manager 1.0.15).

:func:`frame_slider` is the slider that does: plain HTML (a range input, an optional drop-down,
and every frame embedded as a base64 PNG) with a few lines of JavaScript that show the frame the
slider points at. It needs neither a kernel nor the widget manager, so it responds the same in the
rendered book and in JupyterLab.
"""

from __future__ import annotations

import base64
import html
import io
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# The player's Font Awesome 4 icons, as plain Unicode symbols.
_PLAYER_SYMBOLS = {
    "fa fa-minus": "\u2212", "fa fa-plus": "+", "fa fa-fast-backward": "\u23ee",
    "fa fa-step-backward": "\u25c0\u2759", "fa fa-play fa-flip-horizontal": "\u25c0",
    "fa fa-pause": "\u23f8", "fa fa-play": "\u25b6", "fa fa-step-forward": "\u2759\u25b6",
    "fa fa-fast-forward": "\u23ed",
}
_CDN_LINK = re.compile(r"<link\b[^>]*\bhref=[\"']https?://[^>]*>", re.IGNORECASE)
_ICON = re.compile(r'<i class="([^"]*)"></i>')


def offline_jshtml(html: str) -> str:
    """``Animation.to_jshtml()`` output that loads nothing from the network.

    matplotlib's player links Font Awesome 4 from a CDN for its button icons; the link is
    removed and each icon replaced by a Unicode symbol (the buttons keep their ``title``).

    Raises:
        ValueError: an icon this function does not know (a newer matplotlib template).
    """
    html = _CDN_LINK.sub("", html)

    def symbol(match: re.Match) -> str:
        try:
            return _PLAYER_SYMBOLS[match.group(1)]
        except KeyError:
            raise ValueError(f"unknown animation player icon {match.group(1)!r}; known: "
                             f"{sorted(_PLAYER_SYMBOLS)}") from None

    return _ICON.sub(symbol, html)


def figure_png(fig, *, dpi: int = 100) -> bytes:
    """PNG bytes of a matplotlib figure (the figure is closed afterwards)."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buffer.getvalue()


def frame_tabs(frames: Sequence[bytes], labels: Sequence[str], *, selected: int = 0):
    """Precomputed PNG frames as tabs, one tab per frame, labelled ``labels``.

    Args:
        frames: PNG bytes, one per tab (e.g. from :func:`figure_png`).
        labels: the tab titles (e.g. ``"15°"``).
        selected: the tab shown first.

    Returns:
        An ``ipywidgets.Tab``; display it as the last expression of a cell.
    """
    import ipywidgets as widgets

    if len(frames) == 0 or len(frames) != len(labels):
        raise ValueError(f"need one label per frame and at least one frame; got {len(frames)} frames "
                         f"and {len(labels)} labels")
    if not 0 <= selected < len(frames):
        raise ValueError(f"selected must index a frame in [0, {len(frames)}); got {selected}")
    _check_pngs(frames)
    images = [widgets.Image(value=bytes(f), format="png") for f in frames]
    return widgets.Tab(images, titles=[str(label) for label in labels], selected_index=selected)


def _check_pngs(frames) -> None:
    if any(not isinstance(f, bytes | bytearray) or bytes(f[:8]) != _PNG_MAGIC for f in frames):
        raise ValueError("every frame must be PNG bytes (see actlib.viz.figure_png)")


@dataclass(frozen=True, repr=False)
class FrameSlider:
    """The page fragment of :func:`frame_slider`; a cell displaying it renders ``html``."""

    html: str

    def _repr_html_(self) -> str:
        return self.html

    def __repr__(self) -> str:  # the text/plain beside the HTML: short, not the embedded frames again
        return f"<FrameSlider: {self.html.count('<img ')} frames>"


# Shows the frame of the chosen group and step; the script sits right after its widget.
_SLIDER_SCRIPT = """<script>(function () {
  const root = document.currentScript.previousElementSibling;
  const slider = root.querySelector("input[type=range]");
  const group = root.querySelector("select");
  const caption = root.querySelector("output");
  function show() {
    const g = group ? group.value : "0";
    const frames = root.querySelectorAll('img[data-group="' + g + '"]');
    slider.max = frames.length - 1;
    slider.disabled = frames.length < 2;
    root.querySelectorAll("img[data-step]").forEach(function (img) {
      const on = img.dataset.group === g && img.dataset.step === slider.value;
      img.style.display = on ? "" : "none";
      if (on) { caption.textContent = img.alt; }
    });
  }
  slider.addEventListener("input", show);
  if (group) {
    group.addEventListener("change", function () {  // a new group starts at its middle frame
      const n = root.querySelectorAll('img[data-group="' + group.value + '"]').length;
      slider.max = n - 1;
      slider.value = Math.floor((n - 1) / 2);
      show();
    });
  }
  show();
})();</script>"""


def frame_slider(frames: Mapping[str, Sequence[tuple[str, bytes]]], *, selected: int | None = None,
                 width: int | None = None, pixelated: bool = False) -> FrameSlider:
    """Precomputed frames behind a slider that works without a kernel.

    Args:
        frames: ``{group name: [(caption, PNG bytes), ...]}``: the slider steps through one
            group's frames in order, showing each frame's caption; with more than one group a
            drop-down picks the group (e.g. one group per latent).
        selected: the step shown first in the first group (default: its middle frame).
        width: display width of the frames in CSS pixels (default: their own width, at most the
            column's).
        pixelated: scale the frames without smoothing (small pixel observations).

    Returns:
        A :class:`FrameSlider`; display it as the last expression of a cell.
    """
    groups = list(frames)
    counts = {str(g): len(frames[g]) for g in groups}
    if not groups or 0 in counts.values():
        raise ValueError(f"need at least one group and one frame per group; got {counts}")
    for g in groups:
        _check_pngs([png for _, png in frames[g]])
    first = len(frames[groups[0]]) // 2 if selected is None else selected
    if not 0 <= first < len(frames[groups[0]]):
        raise ValueError(f"selected must index a frame of {groups[0]!r} in [0, {len(frames[groups[0]])}); "
                         f"got {selected}")
    style = "max-width:100%;height:auto;"
    style += f"width:{int(width)}px;" if width else ""
    style += "image-rendering:pixelated;" if pixelated else ""
    images = []
    for k, g in enumerate(groups):
        for step, (caption, png) in enumerate(frames[g]):
            shown = k == 0 and step == first
            data = base64.b64encode(bytes(png)).decode("ascii")
            images.append(f'<img data-group="{k}" data-step="{step}" alt="{html.escape(str(caption))}" '
                          f'style="{style}{"" if shown else "display:none;"}" src="data:image/png;base64,{data}">')
    chooser = ""
    if len(groups) > 1:
        options = "".join(f'<option value="{k}">{html.escape(str(g))}</option>' for k, g in enumerate(groups))
        chooser = f'<select aria-label="which frames">{options}</select> '
    caption = html.escape(str(frames[groups[0]][first][0]))
    controls = (f'<div style="display:flex;flex-wrap:wrap;gap:0.6em;align-items:center;margin-bottom:0.4em">'
                f'{chooser}<input type="range" min="0" max="{len(frames[groups[0]]) - 1}" step="1" '
                f'value="{first}" aria-label="frame"><output>{caption}</output></div>')
    body = f'<div class="actlib-frames">{controls}<div>{"".join(images)}</div></div>'
    return FrameSlider(body + _SLIDER_SCRIPT)
