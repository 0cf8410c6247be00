"""Plots, tables and interactive figures for the book.

Only this subpackage imports matplotlib, ipywidgets and rerun, and only when a figure is drawn
or a recording written (:mod:`actlib.viz.rerun`: Chapter 6's cube replays as ``.rrd`` files).
"""

from actlib.viz.plots import ResultsTable, format_value, plot_matrix, results_table
from actlib.viz.rerun import (
    episode_animation_html,
    iframe_html,
    log_cube_episode,
    show_in_notebook,
    verify_rrd,
)
from actlib.viz.style import BOOK_STYLE, smallest_font_px, use_book_style
from actlib.viz.traversal import (
    nearest_observations,
    plot_traversals,
    traversal_frames,
    traversal_slider,
)
from actlib.viz.widgets import FrameSlider, figure_png, frame_slider, frame_tabs, offline_jshtml

__all__ = ["BOOK_STYLE", "smallest_font_px", "use_book_style", "FrameSlider", "ResultsTable", "figure_png", "format_value", "frame_slider", "frame_tabs", "plot_matrix", "plot_traversals", "results_table",
           "traversal_frames", "nearest_observations", "traversal_slider", "episode_animation_html", "iframe_html", "log_cube_episode",
           "show_in_notebook", "verify_rrd", "offline_jshtml"]
