"""Plots and result tables for the book.

matplotlib is imported lazily inside :func:`plot_matrix`, so importing this module (and
:mod:`actlib.metrics`) never pulls in a plotting backend.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from actlib.viz.style import MIN_FONT_PT

__all__ = ["plot_matrix", "results_table", "ResultsTable", "format_value"]


def plot_matrix(
    M,
    *,
    row_labels: Sequence[str],
    col_labels: Sequence[str],
    title: str = "",
    ax=None,
    vmin: float | None = 0.0,
    vmax: float | None = 1.0,
    fmt: str = ".2f",
    cmap: str = "viridis",
    xlabel: str | None = None,
    ylabel: str | None = None,
    colorbar: bool = True,
):
    """Heatmap of a matrix with labelled axes and each cell's value written in it.

    Used for R² matrices (``[K_z, K_s]``, values in [0, 1], Figure 3.2) and mutual-information
    matrices (``[K_s, K_z]`` in nats, Figure 5.2: pass ``vmax=None`` since MI is unbounded).

    Args:
        M: 2-D array ``[R, C]``; NaN cells are drawn blank and annotated "nan".
        row_labels, col_labels: one label per row / column.
        title: axes title.
        ax: a matplotlib ``Axes`` to draw into (a new figure is made when None).
        vmin, vmax: colour limits; ``None`` takes the finite min / max of ``M``.
        fmt: format spec of the cell annotations.
        cmap: matplotlib colormap name.
        xlabel, ylabel: axis labels.
        colorbar: add a colour bar.

    Returns:
        the matplotlib ``Axes``.
    """
    m = np.asarray(M, dtype=np.float64)
    if m.ndim != 2 or 0 in m.shape:
        raise ValueError(f"M must be a non-empty 2-D matrix; got shape {m.shape}")
    if len(row_labels) != m.shape[0] or len(col_labels) != m.shape[1]:
        raise ValueError(
            f"need {m.shape[0]} row labels and {m.shape[1]} column labels for a matrix of shape "
            f"{m.shape}; got {len(row_labels)} and {len(col_labels)}"
        )
    import matplotlib.pyplot as plt

    if ax is None:
        size = (1.0 + 0.6 * m.shape[1], 0.8 + 0.5 * m.shape[0])
        _, ax = plt.subplots(figsize=(max(3.0, size[0]), max(2.5, size[1])))
    finite = m[np.isfinite(m)]
    lo = vmin if vmin is not None else (float(finite.min()) if finite.size else 0.0)
    hi = vmax if vmax is not None else (float(finite.max()) if finite.size else 1.0)
    if hi <= lo:
        hi = lo + 1.0
    im = ax.imshow(np.ma.masked_invalid(m), cmap=cmap, vmin=lo, vmax=hi, aspect="auto")
    ax.set_xticks(range(m.shape[1]), labels=[str(c) for c in col_labels])
    ax.set_yticks(range(m.shape[0]), labels=[str(r) for r in row_labels])
    cm = im.get_cmap()
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            v = m[i, j]
            if np.isfinite(v):
                r, g, b, _ = cm((np.clip(v, lo, hi) - lo) / (hi - lo))
                color = "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"
                text = format(v, fmt)
            else:
                color, text = "black", "nan"
            ax.text(j, i, text, ha="center", va="center", color=color, fontsize=MIN_FONT_PT)
    if title:
        ax.set_title(title)
    if xlabel:
        ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    return ax


def format_value(v, float_fmt: str = ".3f") -> str:
    """Format one table cell.

    ``(mean, half_width)`` -> ``"0.996 ± 0.012"`` (half-width NaN -> just the mean), a float ->
    ``float_fmt``, ``None``/NaN -> ``"—"``, anything else -> ``str``.
    """
    if v is None:
        return "—"
    if isinstance(v, tuple) and len(v) == 2 and all(isinstance(x, int | float) for x in v):
        mean, half = v
        if mean is None or (isinstance(mean, float) and math.isnan(mean)):
            return "—"
        if isinstance(half, float) and math.isnan(half):
            return format(mean, float_fmt)
        return f"{format(mean, float_fmt)} ± {format(half, float_fmt)}"
    if isinstance(v, float | np.floating):
        return "—" if math.isnan(v) else format(float(v), float_fmt)
    return str(v)


#: The thesis's names for the method and variant keys that label table rows (Tables 3.2, 4.1-4.3, 6.1).
DISPLAY_NAMES: dict[str, str] = {
    "acf": "ACF", "gcl": "GCL", "markov": "Markov", "dms": "DMS", "vae": "VAE", "nms": "NMS-ACF",
    "nash": "Nash-ACF", "nash_at": "Nash-ACF (A+T)", "nash_a": "Nash-ACF (A)", "nash_t": "Nash-ACF (T)",
    "ws_at": "weighted sum (A+T)", "ws_a": "weighted sum (A)", "ws_t": "weighted sum (T)",
}


def _display_name(value: object) -> object:
    """A method key (e.g. ``"nash_at"``) as the thesis names it; any other value unchanged."""
    return DISPLAY_NAMES.get(value, value) if isinstance(value, str) else value


def _is_number(value: object) -> bool:
    """Whether a cell holds a number or a ``(mean, half_width)`` pair (right-aligned in HTML)."""
    if isinstance(value, tuple):
        return len(value) == 2 and all(isinstance(x, int | float | np.number) for x in value)
    return isinstance(value, int | float | np.number) and not isinstance(value, bool)


@dataclass(frozen=True)
class ResultsTable:
    """A formatted table: ``markdown`` and ``html`` strings.

    Displaying the object in Jupyter renders the HTML (``_repr_html_``); ``str()`` gives the
    Markdown, for a static page or a terminal.
    """

    columns: tuple[str, ...]
    cells: tuple[tuple[str, ...], ...]
    markdown: str
    html: str

    def __str__(self) -> str:
        return self.markdown

    def _repr_html_(self) -> str:
        return self.html

    def _repr_markdown_(self) -> str:
        return self.markdown


def results_table(
    rows: Sequence[Mapping[str, object]],
    columns: Sequence[str] | None = None,
    *,
    float_fmt: str = ".3f",
    caption: str | None = None,
) -> ResultsTable:
    """Table that puts the thesis's numbers beside ours, each row labelled with its source.

    Every row must have a ``"source"`` entry saying where its numbers come from, e.g.
    ``"thesis"``, ``"cached full run"`` or ``"live quick run"``. Method keys print as the thesis
    names them (:data:`DISPLAY_NAMES`: ``"nash_at"`` -> "Nash-ACF (A+T)"). In HTML, numbers are
    right-aligned (``<td class="num">``) and the table scrolls inside its own box
    (``div.actlib-results-wrap``, styled by the book's ``actbook.css``), so a wide table never
    loses a column off the page.  Values are formatted with
    :func:`format_value` (``(mean, half_width)`` tuples become ``mean ± half``).

    Args:
        rows: one mapping per table row.
        columns: column order; default: keys in order of first appearance with ``"source"``
            last.  Missing entries print as "—".
        float_fmt: format spec for floats.
        caption: optional caption (bold line above the Markdown, ``<caption>`` in HTML).

    Returns:
        a :class:`ResultsTable` (``.markdown``, ``.html``; displays as HTML in Jupyter).
    """
    rows = list(rows)
    if not rows:
        raise ValueError("results_table needs at least one row; got none")
    for k, r in enumerate(rows):
        if not isinstance(r, Mapping):
            raise ValueError(f"row {k} must be a mapping (dict); got {type(r).__name__}")
        if "source" not in r:
            raise ValueError(
                f"row {k} has no 'source' entry (e.g. 'thesis', 'cached full run', 'live quick "
                f"run'); keys: {sorted(map(str, r))}"
            )
    if columns is None:
        seen: dict[str, None] = {}
        for r in rows:
            for key in r:
                if key != "source":
                    seen.setdefault(str(key), None)
        columns = [*seen, "source"]
    else:
        columns = [str(c) for c in columns]
        if "source" not in columns:
            columns.append("source")
    cells = tuple(tuple(format_value(_display_name(r.get(c)) if c != "source" else r.get(c), float_fmt)
                        for c in columns) for r in rows)

    def md_escape(text: str) -> str:
        return text.replace("|", "\\|")

    md = []
    if caption:
        md += [f"**{caption}**", ""]
    md.append("| " + " | ".join(md_escape(c) for c in columns) + " |")
    md.append("|" + "|".join(" --- " for _ in columns) + "|")
    md += ["| " + " | ".join(md_escape(x) for x in row) + " |" for row in cells]

    numeric = [[_is_number(r.get(c)) for c in columns] for r in rows]
    h = ['<div class="actlib-results-wrap"><table class="actlib-results">']
    if caption:
        h.append(f"<caption>{html.escape(caption)}</caption>")
    h.append(
        "<thead><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in columns) + "</tr></thead>"
    )
    h.append("<tbody>")
    h += ["<tr>" + "".join(f'<td class="num">{html.escape(x)}</td>' if is_num else f"<td>{html.escape(x)}</td>"
                           for x, is_num in zip(row, flags, strict=True)) + "</tr>"
          for row, flags in zip(cells, numeric, strict=True)]
    h.append("</tbody></table></div>")
    return ResultsTable(tuple(columns), cells, "\n".join(md), "\n".join(h))
