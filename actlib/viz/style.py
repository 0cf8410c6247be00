"""The book's figure style: figures drawn at the size they are read.

The book's text column is :data:`COLUMN_PX` CSS pixels wide (sphinx-book-theme in a 1280 px
window), and a PNG wider than the column is scaled down to fit it. A label of ``f`` points in a
figure ``W`` inches wide saved at ``D`` dpi therefore reads as
``f * D / 72 * min(1, COLUMN_PX / (W * D))`` CSS pixels. :data:`BOOK_STYLE` saves at :data:`DPI`
with no font below :data:`MIN_FONT_PT`, so a figure up to :data:`PAGE_WIDTH_IN` inches wide is
shown at its own size and its smallest label reads as at least 9 pt (12 CSS px).
:func:`smallest_font_px` measures a drawn figure against that rule.
"""

from __future__ import annotations

COLUMN_PX = 688          # the book's text column at a 1280 px window
DPI = 100                # figures are drawn and saved at this resolution
PAGE_WIDTH_IN = COLUMN_PX / DPI   # widest figure shown unscaled (6.88 in)
MIN_FONT_PT = 9.0        # smallest font on the page, in CSS points
MIN_FONT_PX = MIN_FONT_PT * 96 / 72   # ... in CSS pixels (12)

BOOK_STYLE: dict[str, object] = {
    "figure.dpi": DPI,
    "savefig.dpi": DPI,
    "figure.figsize": (6.4, 3.6),
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "xtick.labelsize": MIN_FONT_PT,
    "ytick.labelsize": MIN_FONT_PT,
    "legend.fontsize": MIN_FONT_PT,
    "legend.framealpha": 0.9,
    "figure.titlesize": 11,
}


def use_book_style() -> None:
    """Apply :data:`BOOK_STYLE` to matplotlib (call once per chapter, after importing pyplot)."""
    import matplotlib

    matplotlib.rcParams.update(BOOK_STYLE)


def smallest_font_px(fig, *, column_px: int = COLUMN_PX) -> float:
    """The smallest visible text of ``fig`` in CSS pixels once the page fits it to the column.

    Every non-empty visible text (titles, labels, tick labels, legend entries, annotations)
    counts; the figure's width is its size at ``fig.dpi`` (what the inline backend saves).
    """
    from matplotlib.text import Text

    fig.canvas.draw()  # lays out tick labels and legends
    width_px = fig.get_figwidth() * fig.dpi
    shrink = min(1.0, column_px / width_px)
    sizes = [t.get_fontsize() * fig.dpi / 72 * shrink for t in fig.findobj(Text)
             if t.get_visible() and t.get_text().strip()]
    if not sizes:
        raise ValueError("the figure has no visible text")
    return min(sizes)
