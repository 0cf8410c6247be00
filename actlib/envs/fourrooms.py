"""FourRooms (Sutton et al. 1999) on Minigrid, with the agent-relative moves of thesis §3.3.

Layouts come from ``minigrid``'s ``MiniGrid-FourRooms-v0`` generator (19 x 19 cells including the
outer wall; the four gaps between the rooms, the green goal cell and the agent's start are drawn
anew at every reset). The moves are ours, as §3.3 describes: the agent "can rotate, move forward,
backward, left or right", so which coordinate an action changes depends on where the agent faces
("The factor affected by an action depends on the current state"). A move is taken when the target
cell is walkable in Minigrid's sense (``grid.get(x, y)`` is None or ``can_overlap()``), otherwise
the agent stays.

Factors (``info["state"]``, float32 [3]): ``agent_x`` (column), ``agent_y`` (row, 0 = top) and
``agent_dir`` (Minigrid's code: 0 facing right/+x, 1 down/+y, 2 left/-x, 3 up/-y).

Actions: 0 ``noop`` (a0: nothing changes), 1 ``rotate`` (turn left: dir := dir - 1 mod 4, as
Minigrid's "left"), 2 ``forward`` (one cell along the heading), 3 ``backward`` (one cell against it),
4 ``left`` and 5 ``right`` (one cell sideways, to the agent's left / right, without turning).

``layout="fixed"`` keeps one layout for every episode (the gaps and goal Minigrid's generator
draws with ``layout_seed``) and draws only the agent's pose anew: uniform over the floor cells
that are not the goal, with a uniform heading. The default ``"random"`` is Minigrid's (and NAVIX's)
layout per episode. With a random layout, a frame's background tells its episode apart from
every other, a feature that contrastive negatives drawn from other episodes reward without any
factor in it; the fixed layout removes that shortcut (Chapter 3's diagnosis ladder).

Reward 1.0 and ``terminated=True`` when the agent steps onto the goal (``terminate_at_goal``,
default True, Minigrid's rule without its time discount); otherwise 0. Truncation after
``max_steps`` (default 100). The goal and the gap positions are uncontrollable per-episode
properties, shown in the image but not factors.

Observation: the full-view Minigrid frame, ``uint8 [19 * tile_size, 19 * tile_size, 3]`` (default
``tile_size=3``: 57 x 57 x 3), pixel-identical to ``get_frame(highlight=False, tile_size=...)``
(Minigrid supersamples each tile 3x, so small tiles are anti-aliased). At 3 px the agent's
triangle still reads as an arrow (at 4 px it blurs into a blob), and a frame is 9.7 KB. No noise.
``render()`` returns the same frame at ``render_tile_size`` (default 32) pixels per cell.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from minigrid.envs import FourRoomsEnv

import actlib.envs._minigrid as mg
from actlib import checks
from actlib.envs._base import BatchEnv, State, check_frame

GRID = 19
LAYOUTS = ("random", "fixed")
# Moving actions -> direction of the move, as an offset added to the heading (mod 4).
_ROTATE = 1
_REL_DIR = {2: 0, 3: 2, 4: 3, 5: 1}  # forward, backward, left (heading - 1), right (heading + 1)


class FourRooms(BatchEnv):
    """Minigrid FourRooms with agent-relative moves; see the module docstring.

    Args:
        tile_size: pixels per cell in observations (default 3).
        layout: ``"random"`` (a new layout per episode, default) or ``"fixed"`` (one layout,
            drawn with ``layout_seed``; only the agent's pose is drawn per episode).
        layout_seed: seed of the fixed layout (ignored with ``layout="random"``).
        terminate_at_goal: end the episode with reward 1 on reaching the goal (default True).
        max_steps: truncation horizon (default 100).
        render_mode: ``None`` or ``"rgb_array"``; ``render_tile_size``: cell size of ``render()``.

    Raises:
        ValueError: an argument out of its range or of the wrong kind (``terminate_at_goal`` must
            be ``True`` or ``False``, not a truthy string), or frames too large for memory.
    """

    factor_names = ("agent_x", "agent_y", "agent_dir")
    action_names = ("noop", "rotate", "forward", "backward", "left", "right")

    def __init__(self, *, tile_size: int = 3, terminate_at_goal: bool = True, max_steps: int = 100,
                 render_mode: str | None = None, render_tile_size: int = 32, layout: str = "random",
                 layout_seed: int = 0):
        super().__init__(max_steps=max_steps, render_mode=render_mode)
        self.tile_size = checks.positive_int("tile_size", tile_size)
        self.render_tile_size = checks.positive_int("render_tile_size", render_tile_size)
        self.terminate_at_goal = checks.flag("terminate_at_goal", terminate_at_goal)
        side = GRID * self.tile_size
        check_frame("tile_size", self.tile_size, side)
        check_frame("render_tile_size", self.render_tile_size, GRID * self.render_tile_size)
        self.observation_space = gym.spaces.Box(0, 255, (side, side, 3), np.uint8)
        self._mg = FourRoomsEnv(max_steps=10**9)  # layout generator (and reference in tests)
        self.layout = checks.one_of("layout", layout, LAYOUTS)
        self.layout_seed = checks.seed("layout_seed", layout_seed)
        self._fixed = None
        if self.layout == "fixed":
            self._mg.reset(seed=self.layout_seed)
            cells = mg.cells_from_grid(self._mg.grid)
            self._fixed = (cells, np.argwhere(cells == mg.FLOOR))

    def _layouts(self, rng: np.random.Generator, n: int):
        if self._fixed is not None:
            cells, floor = self._fixed
            return (np.repeat(cells[None], n, axis=0), floor[rng.integers(len(floor), size=n)],
                    rng.integers(4, size=n))
        cells = np.empty((n, GRID, GRID), np.int8)
        pos = np.empty((n, 2), np.int64)
        direction = np.empty(n, np.int64)
        for e in range(n):
            self._mg.reset(seed=int(rng.integers(2**31 - 1)))
            cells[e] = mg.cells_from_grid(self._mg.grid)
            pos[e] = self._mg.agent_pos
            direction[e] = self._mg.agent_dir
        return cells, pos, direction

    def batch_reset(self, rng, n):
        cells, pos, direction = self._layouts(rng, n)
        return {"cells": cells, "pos": pos, "dir": direction,
                "background": mg.compose(cells, self.tile_size)}

    def batch_step(self, rng, st, actions):
        n = len(actions)
        pos, direction, cells = st["pos"], st["dir"], st["cells"]
        new_dir = np.where(actions == _ROTATE, (direction - 1) % 4, direction)
        rel = np.full(n, -1, np.int64)
        for action, offset in _REL_DIR.items():
            rel[actions == action] = offset
        moving = rel >= 0
        target = pos + mg.DIR_VEC[(direction + np.maximum(rel, 0)) % 4] * moving[:, None]
        free = cells[np.arange(n), target[:, 0], target[:, 1]] != mg.WALL
        new_pos = np.where((moving & free)[:, None], target, pos)
        on_goal = cells[np.arange(n), new_pos[:, 0], new_pos[:, 1]] == mg.GOAL
        arrived = moving & free & on_goal
        terminated = arrived if self.terminate_at_goal else np.zeros(n, bool)
        new = dict(st, pos=new_pos, dir=new_dir)
        return new, arrived.astype(np.float32), terminated

    def batch_factors(self, st: State) -> np.ndarray:
        return np.concatenate([st["pos"], st["dir"][:, None]], axis=1).astype(np.float32)

    def _frames(self, st: State, tile_size: int, background: np.ndarray) -> np.ndarray:
        n = len(st["pos"])
        frames = background.copy()
        under = (st["cells"][np.arange(n), st["pos"][:, 0], st["pos"][:, 1]] == mg.GOAL).astype(int)
        mg.paste(frames, np.arange(n), st["pos"], mg.agent_tiles(tile_size)[under, st["dir"]],
                 tile_size)
        return frames

    def batch_observe(self, rng, st):
        return self._frames(st, self.tile_size, st["background"])

    def picture(self, st):
        first = {k: v[:1] for k, v in st.items()}
        return self._frames(first, self.render_tile_size,
                            mg.compose(first["cells"], self.render_tile_size))[0]
