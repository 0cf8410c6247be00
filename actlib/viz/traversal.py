"""Latent traversals (thesis Figs. 3.3-3.4): what changes in the observation as one latent moves.

Encoder-only methods have no decoder, so a traversal is read off the data: bin the values of one
latent over a dataset and show, per bin, the mean observation (Fig. 3.3) or one random
observation (Fig. 3.4) whose latent falls in that bin.
"""

from __future__ import annotations

import numpy as np

from actlib import checks
from actlib.viz.style import MIN_FONT_PT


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
                    row_labels=None, seed: int = 0, scale: float = 1.0, stretch: bool = False):
    """A grid of traversals: one row per latent, one column per bin (Figs. 3.3-3.4).

    ``stretch`` maps each image's darkest pixel to black and its brightest to white: a mean
    image over a bin that spreads along the other factors is otherwise a faint smear.
    """
    import matplotlib.pyplot as plt

    latents = list(range(np.asarray(z).shape[1])) if latents is None else list(latents)
    fig, axes = plt.subplots(len(latents), n_bins, figsize=(scale * 1.1 * n_bins, scale * 1.15 * len(latents)),
                             squeeze=False)
    for row, latent in enumerate(latents):
        images, centres = traversal_frames(z, obs, latent, n_bins=n_bins, mode=mode, seed=seed)
        for col, (image, centre) in enumerate(zip(images, centres, strict=True)):
            if stretch and np.ptp(image) > 0:
                image = (image - image.min()) / np.ptp(image)
            ax = axes[row, col]
            ax.imshow(image.squeeze(-1) if image.shape[-1] == 1 else image, cmap="gray", vmin=0, vmax=1)
            ax.set_xticks([]), ax.set_yticks([])
            ax.set_title(f"{centre:+.2f}", fontsize=MIN_FONT_PT)
        label = row_labels[row] if row_labels is not None else f"$z^{{{latent + 1}}}$"
        axes[row, 0].set_ylabel(label, fontsize=MIN_FONT_PT)
    fig.tight_layout()
    return fig


def nearest_observations(z: np.ndarray, obs: np.ndarray, latent: int, value: float, *,
                         count: int = 4, mode: str = "sample", seed: int = 0) -> np.ndarray:
    """Distinct observations whose latent ``latent`` is closest to ``value`` (one traversal point).

    A dataset of a discrete domain holds each state many times (Taxi's 5,000 evaluation frames
    are a few hundred distinct images), and copies of one frame have the same latent, so the
    ``count`` nearest samples would often be one image repeated: each distinct observation is
    considered once (with the latent of its first occurrence).

    Args:
        z, obs: as :func:`traversal_frames`.
        value: the latent value to look at.
        count: how many distinct observations: the ``count`` nearest, shown one by one
            (``mode="sample"``, in random order) or averaged into one image (``mode="mean"``).

    Returns:
        ``[count, H, W, C]`` (sample) or ``[1, H, W, C]`` (mean), float in [0, 1].
    """
    z, obs = np.asarray(z), np.asarray(obs)
    if z.ndim != 2 or obs.ndim != 4 or len(z) != len(obs):
        raise ValueError(f"expected z [N, K] and obs [N, H, W, C] with the same N; got {z.shape} and {obs.shape}")
    checks.index("latent", latent, z.shape[1])
    checks.real("value", value)
    checks.one_of("mode", mode, ("mean", "sample"))
    distinct = _distinct(obs)
    checks.integer("count", count, minimum=1, maximum=len(distinct), note="the number of distinct observations")
    nearest = distinct[np.argsort(np.abs(z[distinct, latent] - value), kind="stable")[:count]]
    scale = 255.0 if obs.dtype == np.uint8 else 1.0
    chosen = obs[np.random.default_rng(seed).permutation(nearest)].astype(np.float64) / scale
    return np.clip(chosen.mean(axis=0, keepdims=True) if mode == "mean" else chosen, 0.0, 1.0)


def _distinct(obs: np.ndarray) -> np.ndarray:
    """Indices of the first occurrence of each distinct (byte-identical) observation, in data order.

    One dictionary pass over the rows' bytes: ``np.unique(..., axis=0)`` sorted 5,000 Taxi frames
    of 6,912 values in about 0.5 s, once per traversal frame (30 s for a slider's 54 frames)."""
    flat = np.ascontiguousarray(obs.reshape(len(obs), -1))
    first: dict[bytes, int] = {}
    for i, row in enumerate(flat):
        first.setdefault(row.tobytes(), i)
    return np.fromiter(first.values(), dtype=np.intp, count=len(first))


def _row_png(images: np.ndarray, *, gap: int = 2) -> bytes:
    """Images ``[n, H, W, C]`` in [0, 1] side by side on white, ``gap`` pixels apart, as PNG bytes."""
    import io

    from PIL import Image

    n, h, w, c = images.shape
    row = np.ones((h, n * w + (n - 1) * gap, c))
    for k, image in enumerate(images):
        row[:, k * (w + gap):k * (w + gap) + w] = image
    pixels = np.round(255 * row).astype(np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(pixels.squeeze(-1) if c == 1 else pixels).save(buffer, format="png")
    return buffer.getvalue()


def traversal_slider(z: np.ndarray, obs: np.ndarray, *, latents, labels, count: int = 4, steps: int = 9,
                     width: int = 480, seed: int = 0):
    """A traversal that works without a kernel: pick a latent, move a slider over its values.

    For each latent the frames are precomputed at ``steps`` quantiles of its values (2% to 98%;
    repeated quantiles, as where a saturated latent takes few values, give one step), each frame
    the ``count`` distinct observations whose latent is closest (:func:`nearest_observations`).

    Args:
        latents: latent indices offered in the drop-down; labels: their names (same length).
        count: observations per frame; steps: slider positions per latent.
        width: display width of a frame in CSS pixels (the pixels are scaled without smoothing).
        seed: seed of the order in which a frame's observations are shown.

    Returns:
        A :class:`actlib.viz.widgets.FrameSlider`; display it as a cell's last expression.
    """
    from actlib.viz.widgets import frame_slider

    z, obs = np.asarray(z), np.asarray(obs)
    if z.ndim != 2 or obs.ndim != 4 or len(z) != len(obs):
        raise ValueError(f"expected z [N, K] and obs [N, H, W, C] with the same N; got {z.shape} and {obs.shape}")
    latents, labels = list(latents), [str(label) for label in labels]
    if not latents or len(latents) != len(labels):
        raise ValueError(f"need one label per latent and at least one latent; got {len(latents)} "
                         f"latents and {len(labels)} labels")
    checks.integer("steps", steps, minimum=1)
    keep = _distinct(obs)  # once here, not once per frame (the slow part on 5,000 frames)
    z_kept, obs_kept = z[keep], obs[keep]
    frames = {}
    for latent, label in zip(latents, labels, strict=True):
        checks.index("latent", latent, z.shape[1])
        values = np.unique(np.quantile(z[:, latent], np.linspace(0.02, 0.98, steps)))
        frames[label] = [(f"z = {value:+.2f}: the {count} closest distinct frames",
                          _row_png(nearest_observations(z_kept, obs_kept, latent, float(value), count=count,
                                                        seed=seed)))
                         for value in values]
    return frame_slider(frames, width=width, pixelated=True)
