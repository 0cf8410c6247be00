"""actlib.viz.style: the book's figures are drawn at a stated size and dpi, with legible text."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from actlib.viz import BOOK_STYLE, plot_matrix, plot_traversals, smallest_font_px  # noqa: E402
from actlib.viz.style import COLUMN_PX, DPI, MIN_FONT_PX, PAGE_WIDTH_IN  # noqa: E402


@pytest.fixture
def book_style():
    with matplotlib.rc_context(BOOK_STYLE):
        yield
    plt.close("all")


def test_the_style_states_size_and_dpi_and_a_default_figure_reads_at_9_pt(book_style):
    assert BOOK_STYLE["figure.dpi"] == BOOK_STYLE["savefig.dpi"] == DPI
    assert BOOK_STYLE["figure.figsize"][0] <= PAGE_WIDTH_IN and PAGE_WIDTH_IN * DPI == pytest.approx(COLUMN_PX)
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1], label="a curve")
    ax.set(title="title", xlabel="x", ylabel="y")
    ax.legend()
    fig.suptitle("suptitle")
    assert smallest_font_px(fig) >= MIN_FONT_PX


def test_the_measure_accounts_for_the_page_shrinking_a_wide_figure(book_style):
    fig, ax = plt.subplots(figsize=(2 * PAGE_WIDTH_IN, 3))
    ax.set_title("title")
    assert smallest_font_px(fig) == pytest.approx(MIN_FONT_PX / 2, rel=0.05)  # 9-pt ticks, shown at half size
    fig, ax = plt.subplots(figsize=(3, 3))
    ax.text(0.5, 0.5, "tiny", fontsize=5)
    assert smallest_font_px(fig) < MIN_FONT_PX


def test_library_figures_read_at_9_pt(book_style):
    rng = np.random.default_rng(0)
    mi = rng.uniform(size=(29, 6))  # Antmaze: 29 features against 6 latents
    ax = plot_matrix(mi, row_labels=[f"feature {k}" for k in range(29)], col_labels=[f"z{k}" for k in range(6)],
                     vmax=None, title="MI")
    assert smallest_font_px(ax.figure) >= MIN_FONT_PX
    z = rng.normal(size=(60, 2))
    obs = rng.uniform(size=(60, 4, 4, 1))
    fig = plot_traversals(z, obs, n_bins=6, row_labels=["x", "y"])
    assert smallest_font_px(fig) >= MIN_FONT_PX
