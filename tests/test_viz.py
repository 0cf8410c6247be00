"""Tests of actlib.viz: matrix heatmap and the thesis-vs-ours results table."""

from __future__ import annotations

import re

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from actlib.viz import ResultsTable, plot_matrix, results_table  # noqa: E402


def test_plot_matrix_labels_and_annotations():
    R = np.array([[0.99, 0.01, 0.2], [0.0, 0.95, np.nan]])
    ax = plot_matrix(R, row_labels=["z0", "z1"], col_labels=["x", "y", "key"], title="R²")
    assert [t.get_text() for t in ax.get_xticklabels()] == ["x", "y", "key"]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["z0", "z1"]
    texts = [t.get_text() for t in ax.texts]
    assert len(texts) == R.size
    assert texts[:2] == ["0.99", "0.01"] and texts[-1] == "nan"
    assert ax.get_title() == "R²"
    plt.close(ax.figure)


def test_plot_matrix_unbounded_vmax_and_existing_axes():
    mi = np.array([[2.5, 0.1], [0.3, 4.0]])
    fig, ax = plt.subplots()
    out = plot_matrix(
        mi,
        row_labels=["px", "py"],
        col_labels=["z0", "z1"],
        ax=ax,
        vmax=None,
        fmt=".1f",
        colorbar=False,
    )
    assert out is ax
    assert ax.images[0].get_clim() == (0.0, 4.0)
    assert [t.get_text() for t in ax.texts] == ["2.5", "0.1", "0.3", "4.0"]
    plt.close(fig)


def test_plot_matrix_rejects_wrong_labels():
    with pytest.raises(ValueError, match=r"need 2 row labels and 2 column labels.*got 1 and 2"):
        plot_matrix(np.eye(2), row_labels=["a"], col_labels=["x", "y"])
    with pytest.raises(ValueError, match=r"2-D matrix"):
        plot_matrix(np.ones(3), row_labels=["a"], col_labels=["x"])


def test_results_table_has_each_source_in_markdown_and_html():
    rows = [
        {"method": "ACF", "domain": "Grid2D", "diag": (0.996, 0.0), "source": "thesis"},
        {
            "method": "ACF",
            "domain": "Grid2D",
            "diag": (0.9931, 0.0042),
            "source": "cached full run",
        },
        {
            "method": "ACF",
            "domain": "Grid2D",
            "diag": 0.9712,
            "off_max": float("nan"),
            "source": "live quick run",
        },
    ]
    table = results_table(rows, caption="Table 3.2 <Grid2D>")
    assert isinstance(table, ResultsTable)
    assert table.columns == ("method", "domain", "diag", "off_max", "source")
    for src in ("thesis", "cached full run", "live quick run"):
        assert src in table.markdown and src in table.html
    assert "0.996 ± 0.000" in table.markdown and "0.993 ± 0.004" in table.markdown
    assert "| 0.971 | — | live quick run |" in table.markdown
    assert table.markdown.splitlines()[2].startswith("| method | domain | diag")
    assert "&lt;Grid2D&gt;" in table.html and table._repr_html_() == table.html
    assert str(table) == table.markdown
    assert table.html.count("<tr>") == 4  # header + 3 rows


def test_results_table_html_aligns_numbers_names_methods_and_scrolls():
    rows = [{"method": "nash_at", "diag": (0.9, 0.05), "seed": 3, "note": "acf", "source": "acf"},
            {"method": "NotAKey", "diag": 0.5, "seed": True, "note": "x", "source": "thesis"}]
    table = results_table(rows)
    assert table.html.startswith('<div class="actlib-results-wrap"><table class="actlib-results">')
    assert table.html.endswith("</table></div>")
    first, second = table.cells
    assert first[:2] == ("Nash-ACF (A+T)", "0.900 ± 0.050") and first[3] == "ACF"
    assert first[-1] == "acf", "the source column is never renamed"
    assert second[0] == "NotAKey"
    assert '<td class="num">0.900 ± 0.050</td>' in table.html and '<td class="num">3</td>' in table.html
    assert "<td>True</td>" in table.html, "a flag is not a number"
    assert "<td>Nash-ACF (A+T)</td>" in table.html


def test_results_table_columns_and_errors():
    table = results_table([{"a": 1, "b": "x|y", "source": "thesis"}], columns=["b"])
    assert table.columns == ("b", "source")
    assert "x\\|y" in table.markdown  # pipes escaped for Markdown
    with pytest.raises(ValueError, match=r"row 0 has no 'source' entry"):
        results_table([{"a": 1}])
    with pytest.raises(ValueError, match=r"at least one row"):
        results_table([])


def test_frame_tabs_hold_one_frame_per_tab():
    import ipywidgets as widgets
    import matplotlib.pyplot as plt

    from actlib.viz import figure_png, frame_tabs

    frames = []
    for k in range(3):
        fig, ax = plt.subplots(figsize=(1, 1))
        ax.plot([0, k])
        frames.append(figure_png(fig))
    tabs = frame_tabs(frames, ["a", "b", "c"], selected=1)
    assert isinstance(tabs, widgets.Tab) and tabs.selected_index == 1
    assert [img.value for img in tabs.children] == frames and tabs.titles == ("a", "b", "c")
    with pytest.raises(ValueError, match="one label per frame"):
        frame_tabs(frames, ["a", "b"])
    with pytest.raises(ValueError, match="PNG"):
        frame_tabs([b"not a png"], ["a"])
    with pytest.raises(ValueError, match="selected"):
        frame_tabs(frames, ["a", "b", "c"], selected=3)


def test_traversal_bins_follow_the_latent():
    from actlib.viz import traversal_frames

    rng = np.random.default_rng(0)
    x = rng.permutation(np.repeat(np.arange(4), 100))  # 100 samples per column
    obs = np.zeros((400, 1, 4, 1), np.uint8)
    obs[np.arange(400), 0, x, 0] = 255          # a bright pixel at column x
    z = np.c_[x + 0.01 * rng.standard_normal(400), rng.standard_normal(400)]
    images, centres = traversal_frames(z, obs, 0, n_bins=4)
    assert np.all(np.diff(centres) > 0)
    np.testing.assert_allclose(images[:, 0, :, 0], np.eye(4), atol=1e-12)  # bin k shows column k
    one, _ = traversal_frames(z, obs, 0, n_bins=4, mode="sample")
    np.testing.assert_array_equal(one[:, 0, :, 0], np.eye(4))
    with pytest.raises(ValueError, match="latent"):
        traversal_frames(z, obs, 2)
    with pytest.raises(ValueError, match="same N"):
        traversal_frames(z[:10], obs, 0)


def test_offline_jshtml_drops_the_cdn_and_keeps_every_button():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    from actlib.viz import offline_jshtml

    fig, ax = plt.subplots()
    (line,) = ax.plot([0, 1], [0, 1])
    html = animation.FuncAnimation(fig, lambda i: (line.set_ydata([0, i]),), frames=2).to_jshtml()
    plt.close(fig)
    assert "maxcdn" in html and 'class="fa fa-play"' in html  # what matplotlib produces
    out = offline_jshtml(html)
    assert "http://" not in out.split("<script")[0] and "maxcdn" not in out and "<i class=" not in out
    assert out.count("<button") == html.count("<button") and "\u25b6" in out
    import pytest

    with pytest.raises(ValueError, match="unknown animation player icon"):
        offline_jshtml('<i class="fa fa-rocket"></i>')


def test_nearest_observations_pick_the_closest_latent_values():
    from actlib.viz import nearest_observations

    z = np.stack([np.arange(10.0), -np.arange(10.0)], axis=1)
    obs = np.repeat(np.arange(10, dtype=np.float64)[:, None, None, None] / 10, 2, axis=1).repeat(2, axis=2)
    picked = nearest_observations(z, obs, 0, 6.2, count=3)
    assert sorted(np.round(picked[:, 0, 0, 0] * 10).astype(int).tolist()) == [5, 6, 7]
    mean = nearest_observations(z, obs, 1, -2.0, count=3, mode="mean")      # rows 1, 2, 3
    assert mean.shape == (1, 2, 2, 1) and mean[0, 0, 0, 0] == pytest.approx(0.2)
    for bad in (dict(latent=2, value=0.0), dict(latent=0, value=np.nan), dict(latent=0, value=0.0, count=0),
                dict(latent=0, value=0.0, mode="median")):
        with pytest.raises(ValueError):
            nearest_observations(z, obs, **bad)


def test_nearest_observations_show_each_distinct_frame_once():
    """A discrete domain repeats its frames; the closest four must still be four different images."""
    from actlib.viz import nearest_observations

    states = np.arange(6.0)
    z = np.repeat(states, 5)[:, None]                             # each state seen 5 times
    obs = np.repeat(states / 10, 5)[:, None, None, None] * np.ones((1, 2, 2, 1))
    picked = nearest_observations(z, obs, 0, 2.1, count=4)
    assert sorted(np.round(picked[:, 0, 0, 0] * 10).astype(int).tolist()) == [1, 2, 3, 4]
    with pytest.raises(ValueError, match="distinct observations"):
        nearest_observations(z, obs, 0, 0.0, count=7)


def _slider_images(page: str) -> list[tuple[str, str, str]]:
    """(data-group, data-step, src) of every frame of a frame_slider page fragment."""
    return re.findall(r'<img data-group="(\d+)" data-step="(\d+)" [^>]*src="(data:image/png;base64,[^"]+)"', page)


def test_frame_slider_embeds_every_frame_for_its_script():
    import base64

    import matplotlib.pyplot as plt

    from actlib.viz import figure_png, frame_slider

    pngs = []
    for k in range(4):
        fig, ax = plt.subplots(figsize=(1, 1))
        ax.plot([0, k])
        pngs.append(figure_png(fig))
    slider = frame_slider({"up": [("a", pngs[0]), ("b", pngs[1]), ("c", pngs[2])], "flat": [("d", pngs[3])]},
                          selected=1)
    page = slider._repr_html_()
    images = _slider_images(page)
    assert [(g, s) for g, s, _ in images] == [("0", "0"), ("0", "1"), ("0", "2"), ("1", "0")]
    assert [base64.b64decode(src.split(",", 1)[1]) for *_, src in images] == pngs  # 4 distinct frames
    assert re.search(r'<input type="range" min="0" max="2" step="1" value="1"', page)
    assert "<select" in page and ">flat</option>" in page and "<output>b</output>" in page
    shown = re.findall(r'<img [^>]*style="[^"]*"', page)
    assert sum("display:none" not in tag for tag in shown) == 1   # without a script: the selected frame
    script = page.split("<script>", 1)[1]
    assert "img[data-step]" in script and "data-group" in script and "dataset.step" in script
    assert repr(slider) == "<FrameSlider: 4 frames>"  # a notebook's text/plain does not hold the frames twice
    assert "<select" not in frame_slider({"only": [("a", pngs[0])]}).html
    with pytest.raises(ValueError, match="PNG"):
        frame_slider({"x": [("a", b"not a png")]})
    with pytest.raises(ValueError, match="one frame per group"):
        frame_slider({"x": []})
    with pytest.raises(ValueError, match="selected"):
        frame_slider({"x": [("a", pngs[0])]}, selected=1)


def test_traversal_slider_precomputes_distinct_frames_per_latent():
    from actlib.viz import traversal_slider

    rng = np.random.default_rng(0)
    z = np.c_[rng.normal(size=200), np.sign(rng.normal(size=200))]   # latent 1 takes two values only
    obs = (rng.uniform(size=(200, 4, 4, 3)) * 255).astype(np.uint8)
    page = traversal_slider(z, obs, latents=[0, 1], labels=["smooth", "saturated"], count=2, steps=5).html
    images = _slider_images(page)
    assert [s for g, s, _ in images if g == "0"] == ["0", "1", "2", "3", "4"]
    assert [s for g, s, _ in images if g == "1"] == ["0", "1"]       # repeated quantiles collapse
    assert len({src for *_, src in images}) == len(images)
    assert ">smooth</option>" in page and "z = +1.00" in page
    with pytest.raises(ValueError, match="one label per latent"):
        traversal_slider(z, obs, latents=[0, 1], labels=["a"])
