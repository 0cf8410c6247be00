"""Latent traversals (thesis Figs. 3.3-3.4): what changes in the observation as one latent moves.

Encoder-only methods have no decoder, so a traversal is read off the data: bin the values of one
latent over a dataset and show, per bin, the mean observation (Fig. 3.3) or one random
observation (Fig. 3.4) whose latent falls in that bin.
"""

from __future__ import annotations

import numpy as np

from actlib import checks


def traversal_frames(z: np.ndarray, obs: np.ndarray, latent: int, *, n_bins: int = 6,
                     mode: str = "mean", seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Observations along latent ``latent``.

    Args:
        z: latents ``[N, K]``.
        obs: observations ``[N, H, W, C]`` (uint8 or float).
        latent: the latent index to traverse.
        n_bins: number of quantile bins of ``z[:, latent]`` (equal counts per bin).
        mode: ``"mean"`` (average observation of the bin, Fig. 3.3) or ``"sample"`` (one random
            observation of the bin, Fig. 3.4).
        seed: seed of the sampled observations.

    Returns:
        ``(images [n_bins, H, W, C] float in [0, 1], centres [n_bins])``, the bins' median latent.
    """
    z, obs = np.asarray(z), np.asarray(obs)
    if z.ndim != 2 or obs.ndim != 4 or len(z) != len(obs):
        raise ValueError(f"expected z [N, K] and obs [N, H, W, C] with the same N; got {z.shape} and {obs.shape}")
    checks.index("latent", latent, z.shape[1])
    checks.one_of("mode", mode, ("mean", "sample"))
    checks.integer("n_bins", n_bins, minimum=1, maximum=len(z), note="N, the number of samples")
    values = z[:, latent]
    order = np.argsort(values, kind="stable")
    bins = np.array_split(order, n_bins)
    rng = np.random.default_rng(seed)
    scale = 255.0 if obs.dtype == np.uint8 else 1.0
    images, centres = [], []
    for members in bins:
        chosen = obs[members] if mode == "mean" else obs[rng.choice(members)][None]
        images.append(chosen.astype(np.float64).mean(axis=0) / scale)
        centres.append(float(np.median(values[members])))
    return np.clip(np.stack(images), 0.0, 1.0), np.array(centres)


def plot_traversals(z: np.ndarray, obs: np.ndarray, *, latents=None, n_bins: int = 6, mode: str = "mean",
                    row_labels=None, seed: int = 0, scale: float = 1.0):
    """A grid of traversals: one row per latent, one column per bin (Figs. 3.3-3.4)."""
    import matplotlib.pyplot as plt

    latents = list(range(np.asarray(z).shape[1])) if latents is None else list(latents)
    fig, axes = plt.subplots(len(latents), n_bins, figsize=(scale * 1.1 * n_bins, scale * 1.15 * len(latents)),
                             squeeze=False)
    for row, latent in enumerate(latents):
        images, centres = traversal_frames(z, obs, latent, n_bins=n_bins, mode=mode, seed=seed)
        for col, (image, centre) in enumerate(zip(images, centres, strict=True)):
            ax = axes[row, col]
            ax.imshow(image.squeeze(-1) if image.shape[-1] == 1 else image, cmap="gray", vmin=0, vmax=1)
            ax.set_xticks([]), ax.set_yticks([])
            ax.set_title(f"{centre:+.2f}", fontsize=7)
        label = row_labels[row] if row_labels is not None else f"$z^{{{latent + 1}}}$"
        axes[row, 0].set_ylabel(label, fontsize=8)
    fig.tight_layout()
    return fig


def nearest_observations(z: np.ndarray, obs: np.ndarray, latent: int, value: float, *,
                         count: int = 4, mode: str = "sample", seed: int = 0) -> np.ndarray:
    """Observations whose latent ``latent`` is closest to ``value`` (one point of a traversal).

    Args:
        z, obs: as :func:`traversal_frames`.
        value: the latent value to look at.
        count: how many observations: the ``count`` nearest, shown one by one (``mode="sample"``,
            in random order) or averaged into one image (``mode="mean"``).

    Returns:
        ``[count, H, W, C]`` (sample) or ``[1, H, W, C]`` (mean), float in [0, 1].
    """
    z, obs = np.asarray(z), np.asarray(obs)
    if z.ndim != 2 or obs.ndim != 4 or len(z) != len(obs):
        raise ValueError(f"expected z [N, K] and obs [N, H, W, C] with the same N; got {z.shape} and {obs.shape}")
    checks.index("latent", latent, z.shape[1])
    checks.real("value", value)
    checks.one_of("mode", mode, ("mean", "sample"))
    checks.integer("count", count, minimum=1, maximum=len(z), note="N, the number of samples")
    nearest = np.argsort(np.abs(z[:, latent] - value), kind="stable")[:count]
    scale = 255.0 if obs.dtype == np.uint8 else 1.0
    chosen = obs[np.random.default_rng(seed).permutation(nearest)].astype(np.float64) / scale
    return np.clip(chosen.mean(axis=0, keepdims=True) if mode == "mean" else chosen, 0.0, 1.0)


def _row_png(images: np.ndarray, titles, *, scale: float) -> bytes:
    import matplotlib.pyplot as plt

    from actlib.viz.widgets import figure_png

    fig, axes = plt.subplots(1, len(images), figsize=(scale * 1.1 * len(images), scale * 1.25), squeeze=False)
    for ax, image, title in zip(axes[0], images, titles, strict=True):
        ax.imshow(image.squeeze(-1) if image.shape[-1] == 1 else image, cmap="gray", vmin=0, vmax=1)
        ax.set_xticks([]), ax.set_yticks([])
        ax.set_title(title, fontsize=7)
    fig.tight_layout()
    png = figure_png(fig)
    plt.close(fig)
    return png


def traversal_slider(z: np.ndarray, obs: np.ndarray, *, latents, labels, mode: str = "sample",
                     count: int = 4, scale: float = 1.0):
    """A live traversal: pick a latent, move a slider over its value, see the nearest observations.

    The callback is Python, so the slider responds in a running kernel only; on a static page the
    widget shows its first state (pair it with :func:`plot_traversals` as the static figure).

    Args:
        latents: latent indices offered in the drop-down; labels: their names (same length).
        mode, count: as :func:`nearest_observations`.

    Returns:
        An ``ipywidgets.VBox`` (drop-down, slider, image); display it as a cell's last expression.
    """
    import ipywidgets as widgets

    z = np.asarray(z)
    latents, labels = list(latents), [str(label) for label in labels]
    if not latents or len(latents) != len(labels):
        raise ValueError(f"need one label per latent and at least one latent; got {len(latents)} "
                         f"latents and {len(labels)} labels")
    # No ``description``s: the static widget manager typesets them through MathJax 2's API, which
    # throws on the book's MathJax 3 pages; the drop-down names the latent, the image title its value.
    choose = widgets.Dropdown(options=list(zip(labels, latents, strict=True)), value=latents[0])
    slider = widgets.FloatSlider(continuous_update=False, readout_format=".2f")
    image = widgets.Image(format="png")

    def redraw(*_):
        images = nearest_observations(z, obs, choose.value, slider.value, count=count, mode=mode)
        title = f"z = {slider.value:+.2f}"
        image.value = _row_png(images, [title] * len(images), scale=scale)

    def rescale(*_):
        low, high = np.quantile(z[:, choose.value], [0.02, 0.98])
        slider.unobserve(redraw, "value")
        slider.min, slider.max = -1e9, 1e9  # widen first so min <= max holds at every assignment
        slider.min, slider.max = float(low), float(high)
        slider.step = float(high - low) / 50 or 0.01
        slider.value = float(np.median(z[:, choose.value]))
        slider.observe(redraw, "value")
        redraw()

    choose.observe(rescale, "value")
    rescale()
    return widgets.VBox([choose, slider, image])
