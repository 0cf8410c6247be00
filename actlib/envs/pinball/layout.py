"""Pinball layouts: the obstacle polygons, the ball radius and the target, parsed from the K&B /
rlpy ``.cfg`` files (vendored assets).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

__all__ = ["PinballLayout", "parse_layout", "load_layout", "LAYOUTS", "FACTOR_NAMES"]

FACTOR_NAMES = ("x", "y", "vx", "vy")
LAYOUTS = ("pinball_simple_single", "pinball_hard_single", "pinball_no_obstacles", "rlpy_pinball_box",
           "rlpy_pinball_empty", "rlpy_pinball_medium", "rlpy_pinball_simple_single")


@dataclasses.dataclass(frozen=True, eq=False)
class PinballLayout:
    """A parsed Pinball configuration (one ``.cfg`` file).

    Attributes:
        name: layout name (asset name or file stem).
        ball_radius: ``r``.
        target: ``(x, y, radius)`` of the file's target (off the board in the abs-mdp layouts).
        starts: ``float64 [S, 2]`` start positions listed in the file.
        polygons: the obstacles, each ``float64 [V, 2]`` (the first four are the walls).
        edge_a, edge_b: ``float64 [E, 2]`` end points of every polygon edge (closed polygons).
        edge_obstacle: ``int64 [E]`` index of the polygon each edge belongs to.
    """

    name: str
    ball_radius: float
    target: tuple[float, float, float]
    starts: np.ndarray
    polygons: tuple[np.ndarray, ...]
    edge_a: np.ndarray = dataclasses.field(init=False, repr=False)
    edge_b: np.ndarray = dataclasses.field(init=False, repr=False)
    edge_obstacle: np.ndarray = dataclasses.field(init=False, repr=False)

    def __post_init__(self):
        a = np.concatenate(self.polygons)
        b = np.concatenate([np.roll(p, -1, axis=0) for p in self.polygons])
        owner = np.concatenate([np.full(len(p), i) for i, p in enumerate(self.polygons)])
        object.__setattr__(self, "edge_a", a)
        object.__setattr__(self, "edge_b", b)
        object.__setattr__(self, "edge_obstacle", owner.astype(np.int64))

    @property
    def n_obstacles(self) -> int:
        return len(self.polygons)

    @property
    def edge_starts(self) -> np.ndarray:
        """Index of each polygon's first edge (for ``np.add.reduceat`` over edges)."""
        return np.concatenate([[0], np.cumsum([len(p) for p in self.polygons])[:-1]])


def parse_layout(text: str, name: str = "layout") -> PinballLayout:
    """Parse the Pinball ``.cfg`` format: ``ball R``, ``target X Y R``, ``start X Y ...``, ``polygon x1 y1 ...``.

    Raises:
        ValueError: on an unknown keyword, a malformed number, a wrong count of values, a polygon with
            fewer than 3 vertices, or a missing ``ball`` / ``polygon``.
    """
    radius, target, starts, polygons = None, (2.0, 2.0, 0.04), [], []
    for lineno, line in enumerate(text.splitlines(), 1):
        tokens = line.split()
        if not tokens:
            continue
        key, rest = tokens[0], tokens[1:]
        try:
            values = [float(t) for t in rest]
        except ValueError:
            raise ValueError(f"Pinball layout {name!r}, line {lineno}: expected numbers after {key!r}, "
                             f"got {line.strip()!r}") from None
        if not all(np.isfinite(values)):
            raise ValueError(f"Pinball layout {name!r}, line {lineno}: non-finite number in {line.strip()!r}")
        if key == "ball":
            if len(values) != 1 or values[0] <= 0:
                raise ValueError(f"Pinball layout {name!r}, line {lineno}: 'ball' needs one positive radius")
            radius = values[0]
        elif key == "target":
            if len(values) != 3 or not values[2] > 0:
                raise ValueError(f"Pinball layout {name!r}, line {lineno}: 'target' needs X Y RADIUS with RADIUS > 0")
            target = (values[0], values[1], values[2])
        elif key == "start":
            if not values or len(values) % 2:
                raise ValueError(f"Pinball layout {name!r}, line {lineno}: 'start' needs pairs X Y")
            starts.extend(np.reshape(values, (-1, 2)))
        elif key == "polygon":
            if len(values) < 6 or len(values) % 2:
                raise ValueError(f"Pinball layout {name!r}, line {lineno}: 'polygon' needs at least 3 "
                                 f"vertex pairs x y; got {len(values)} numbers")
            vertices = np.reshape(values, (-1, 2))
            if np.any(np.all(vertices == np.roll(vertices, -1, axis=0), axis=1)):
                raise ValueError(f"Pinball layout {name!r}, line {lineno}: 'polygon' repeats a vertex (a zero-length "
                                 f"edge has no direction to bounce off)")
            polygons.append(vertices)
        else:
            raise ValueError(f"Pinball layout {name!r}, line {lineno}: unknown keyword {key!r} "
                             "(expected ball, target, start or polygon)")
    if radius is None or not polygons:
        raise ValueError(f"Pinball layout {name!r} is incomplete: it needs a 'ball' line and at least one "
                         f"'polygon' (got ball={radius}, {len(polygons)} polygons); is the file corrupt?")
    starts_arr = np.asarray(starts, np.float64).reshape(-1, 2)
    return PinballLayout(name, float(radius), target, starts_arr, tuple(np.asarray(p, np.float64) for p in polygons))


def load_layout(layout: str | os.PathLike | PinballLayout) -> PinballLayout:
    """A layout by asset name (one of :data:`LAYOUTS`, resolved with :func:`actlib.assets.resolve`),
    by path to a ``.cfg`` file, or passed through.

    Raises:
        KeyError: unknown name that is not a file either.
        FileNotFoundError: the asset or the file is missing (the message says how to get it).
        ValueError: the file is corrupt (see :func:`parse_layout`); AssetChecksumError (a ValueError)
            when an asset does not match its registered sha256.
    """
    if isinstance(layout, PinballLayout):
        return layout
    if not isinstance(layout, str | os.PathLike):
        raise TypeError(f"layout must be an asset name, a .cfg path or a PinballLayout; got {type(layout).__name__}")
    from actlib import assets

    if isinstance(layout, str) and layout in assets.REGISTRY:
        path = assets.resolve(layout)
        name = layout
    else:
        path = Path(layout)
        name = path.stem
        if not path.is_file():
            raise KeyError(f"unknown Pinball layout {str(layout)!r}: not a file and not one of {LAYOUTS}")
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"Pinball layout file {path} is not UTF-8 text; is it corrupt?") from None
    return parse_layout(text, name)
