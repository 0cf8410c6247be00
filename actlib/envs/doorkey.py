"""DoorKey on Minigrid (thesis §3.3, Figs. 3.2 and 3.4, Table 3.3), with K = 7 ground-truth factors.

Layouts come from ``minigrid``'s DoorKey generator (default ``size=8``, i.e.
``MiniGrid-DoorKey-8x8-v0``; 5, 6 and 16 also work): a vertical wall at a random column splits the
room, a locked yellow door sits at a random row of that wall, a yellow key lies somewhere left of
it, the goal is the bottom-right cell, and the agent starts left of the wall. The door's position
is drawn at every reset and fixed for the episode, as the thesis notes ("Identifying
non-controllable variables"): the agent must see it but cannot move it.

Factors (``info["state"]``, float32 [7]):

0. ``agent_x``, 1. ``agent_y`` (row, 0 = top), 2. ``agent_dir`` (0 right, 1 down, 2 left, 3 up);
3. ``has_key`` (1 once the key was picked up: it leaves the grid; there is no drop action);
4. ``door_state``: 0 locked, 1 closed (unlocked), 2 open;
5. ``door_x``, 6. ``door_y``: the door's cell (per episode, uncontrollable).

The key's cell (drawn per episode, shown until picked up) and the split wall's column (equal to
``door_x``) are per-episode properties of the image, not factors.

Actions (Minigrid's native actions behind a no-op; ``NATIVE_ACTIONS`` gives the mapping):
0 ``noop`` (a0; Minigrid's ``done``, which changes nothing here), 1 ``left`` (turn left),
2 ``right`` (turn right), 3 ``forward``, 4 ``pickup``, 5 ``toggle``. Minigrid's ``drop`` is not
offered. The rules are Minigrid's: forward enters an empty, goal or open-door cell; pickup takes the
key in front; toggle on the door unlocks and opens it when the agent holds the key, and otherwise
opens a closed door or closes an open one. Tests replay random action sequences in Minigrid itself
and compare states and frames.

Opt-in ``reclosable_door=False`` makes opening irreversible, as in NAVIX (toggle never closes an open
door; ``docs/reference/minigrid_reference.md`` §1.1), so ``door_state`` only goes locked -> open
under Minigrid's own starts.

Reward 1.0 and ``terminated=True`` on stepping onto the goal (``terminate_at_goal``, default True;
Minigrid's rule without its time discount), else 0; truncation after ``max_steps`` (default 100).

Exploring starts (``exploring_starts=True``, default): a random policy rarely gets the key and
opens the door, so resets are spread over the task's stages with probabilities ``stage_probs``
(default 0.4, 0.2, 0.2, 0.2): (a) Minigrid's start (no key, door locked); (b) key held, door locked;
(c) key held, door closed; (d) key held, door open. In (a) and (b) the agent is where Minigrid put
it (left of the wall); in (c) and (d) it is placed uniformly on any free cell of either room (or the
open doorway), facing a uniform direction. With ``exploring_starts=False`` resets are exactly
Minigrid's.

Observation: the full-view Minigrid frame, ``uint8 [size * tile_size, size * tile_size, 3]``
(default 8 x 8 cells at ``tile_size=6``: 48 x 48 x 3, where key, door states and the agent's heading
are all legible), pixel-identical to
``get_frame(highlight=False)``. Minigrid does not draw carried objects, so ``has_key`` is visible as
the key's absence from the grid. No pixel noise. ``render()`` returns the frame at
``render_tile_size`` (default 32).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from minigrid.core.world_object import Door, Key
from minigrid.envs import DoorKeyEnv

import actlib.envs._minigrid as mg
from actlib import checks
from actlib.envs._base import BatchEnv, State, check_frame

# Our action index -> Minigrid's native action (done=6, left=0, right=1, forward=2, pickup=3, toggle=5).
NATIVE_ACTIONS = (6, 0, 1, 2, 3, 5)
NOOP, LEFT, RIGHT, FORWARD, PICKUP, TOGGLE = range(6)
_UNDER = ("floor", "goal", "open_door")


class DoorKey(BatchEnv):
    """Minigrid DoorKey with 7 factors and exploring starts; see the module docstring.

    Args:
        size: grid side including walls (5, 6, 8 or 16; default 8).
        tile_size: pixels per cell in observations (default 6).
        exploring_starts: spread resets over the key/door stages (default True).
        stage_probs: probabilities of stages (a)-(d) for exploring starts.
        terminate_at_goal: end the episode with reward 1 on reaching the goal (default True).
        reclosable_door: toggling an open door closes it (Minigrid, default True); False: NAVIX's
            irreversible opening.
        max_steps: truncation horizon (default 100).
        render_mode: ``None`` or ``"rgb_array"``; ``render_tile_size``: cell size of ``render()``.

    Raises:
        ValueError: an argument out of its range or of the wrong kind (the flags
            ``exploring_starts``, ``terminate_at_goal`` and ``reclosable_door`` must be ``True`` or
            ``False``, not truthy strings), or frames too large for memory.
    """

    factor_names = ("agent_x", "agent_y", "agent_dir", "has_key", "door_state", "door_x", "door_y")
    action_names = ("noop", "left", "right", "forward", "pickup", "toggle")

    def __init__(self, *, size: int = 8, tile_size: int = 6, exploring_starts: bool = True,
                 stage_probs: tuple[float, ...] = (0.4, 0.2, 0.2, 0.2),
                 terminate_at_goal: bool = True, max_steps: int = 100,
                 render_mode: str | None = None, render_tile_size: int = 32, reclosable_door: bool = True):
        super().__init__(max_steps=max_steps, render_mode=render_mode)
        self.size = checks.positive_int("size", size)
        if self.size < 5:
            raise ValueError(f"DoorKey needs size >= 5; got {size}")
        self.tile_size = checks.positive_int("tile_size", tile_size)
        self.render_tile_size = checks.positive_int("render_tile_size", render_tile_size)
        self.exploring_starts = checks.flag("exploring_starts", exploring_starts)
        probs = np.array([checks.probability("stage_probs", p) for p in stage_probs], np.float64)
        if probs.shape != (4,) or not np.isclose(probs.sum(), 1.0):
            raise ValueError(f"stage_probs must be 4 probabilities summing to 1; got {stage_probs}")
        self.stage_probs = probs
        self.terminate_at_goal = checks.flag("terminate_at_goal", terminate_at_goal)
        self.reclosable_door = checks.flag("reclosable_door", reclosable_door)
        side = self.size * self.tile_size
        check_frame(f"size={self.size} with tile_size", self.tile_size, side)
        check_frame(f"size={self.size} with render_tile_size", self.render_tile_size, self.size * self.render_tile_size)
        self.observation_space = gym.spaces.Box(0, 255, (side, side, 3), np.uint8)
        self._mg = DoorKeyEnv(size=self.size, max_steps=10**9)  # layout generator and test reference

    def _read_minigrid(self) -> dict[str, np.ndarray]:
        """The current state of the internal Minigrid env as one row of our batch state."""
        grid = self._mg.grid
        door = key = None
        for i in range(grid.width):
            for j in range(grid.height):
                obj = grid.get(i, j)
                if isinstance(obj, Door):
                    door = (i, j, mg.DOOR_OPEN if obj.is_open else
                            mg.DOOR_LOCKED if obj.is_locked else mg.DOOR_CLOSED)
                elif isinstance(obj, Key):
                    key = (i, j)
        has_key = isinstance(self._mg.carrying, Key)
        return {"cells": mg.cells_from_grid(grid), "pos": np.array(self._mg.agent_pos),
                "dir": np.array(self._mg.agent_dir), "has_key": np.array(has_key),
                "door_state": np.array(door[2]), "door": np.array(door[:2]),
                "key": np.array(key if key is not None else (0, 0))}

    def _explore(self, rng: np.random.Generator, row: dict[str, np.ndarray]) -> None:
        stage = int(rng.choice(4, p=self.stage_probs))
        if stage == 0:
            return
        row["has_key"] = np.array(True)
        row["door_state"] = np.array((mg.DOOR_LOCKED, mg.DOOR_CLOSED, mg.DOOR_OPEN)[stage - 1])
        if stage >= 2:
            free = row["cells"] == mg.FLOOR
            dx, dy = row["door"]
            free[dx, dy] = stage == 3
            cells = np.argwhere(free)
            row["pos"] = cells[rng.integers(len(cells))]
            row["dir"] = np.array(rng.integers(4))

    def batch_reset(self, rng, n):
        rows = []
        for _ in range(n):
            self._mg.reset(seed=int(rng.integers(2**31 - 1)))
            row = self._read_minigrid()
            if self.exploring_starts:
                self._explore(rng, row)
            rows.append(row)
        st = {k: np.stack([np.asarray(r[k]) for r in rows]).astype(np.int8 if k == "cells" else np.int64)
              for k in rows[0]}
        st["has_key"] = st["has_key"].astype(bool)
        st["background"] = mg.compose(st["cells"], self.tile_size)
        return st

    def batch_step(self, rng, st, actions):
        n = len(actions)
        idx = np.arange(n)
        pos, direction, has_key, door_state = st["pos"], st["dir"], st["has_key"], st["door_state"]
        front = pos + mg.DIR_VEC[direction]
        key_in_front = ~has_key & np.all(front == st["key"], axis=1)
        door_in_front = np.all(front == st["door"], axis=1)
        code = st["cells"][idx, front[:, 0], front[:, 1]]
        free = (code != mg.WALL) & ~key_in_front & ~(door_in_front & (door_state != mg.DOOR_OPEN))
        move = (actions == FORWARD) & free
        new_pos = np.where(move[:, None], front, pos)
        new_dir = np.where(actions == LEFT, (direction - 1) % 4,
                           np.where(actions == RIGHT, (direction + 1) % 4, direction))
        new_key = has_key | ((actions == PICKUP) & key_in_front)
        toggle = (actions == TOGGLE) & door_in_front
        opened = toggle & ((door_state == mg.DOOR_CLOSED) | ((door_state == mg.DOOR_LOCKED) & has_key))
        closed = toggle & (door_state == mg.DOOR_OPEN) & self.reclosable_door
        new_door = np.where(opened, mg.DOOR_OPEN, np.where(closed, mg.DOOR_CLOSED, door_state))
        arrived = move & (code == mg.GOAL)
        terminated = arrived if self.terminate_at_goal else np.zeros(n, bool)
        new = dict(st, pos=new_pos, dir=new_dir, has_key=new_key, door_state=new_door)
        return new, arrived.astype(np.float32), terminated

    def batch_factors(self, st: State) -> np.ndarray:
        return np.concatenate([st["pos"], st["dir"][:, None], st["has_key"][:, None],
                               st["door_state"][:, None], st["door"]], axis=1).astype(np.float32)

    def _frames(self, st: State, tile_size: int, background: np.ndarray) -> np.ndarray:
        n = len(st["pos"])
        idx = np.arange(n)
        frames = background.copy()
        mg.paste(frames, idx, st["door"], mg.door_tiles(tile_size)[st["door_state"]], tile_size)
        keyed = np.flatnonzero(~st["has_key"])
        mg.paste(frames, keyed, st["key"][keyed],
                 np.broadcast_to(mg.key_tile(tile_size), (len(keyed), tile_size, tile_size, 3)),
                 tile_size)
        pos = st["pos"]
        under = np.where(st["cells"][idx, pos[:, 0], pos[:, 1]] == mg.GOAL, 1, 0)
        under = np.where(np.all(pos == st["door"], axis=1), 2, under)
        mg.paste(frames, idx, pos, mg.agent_tiles(tile_size, _UNDER)[under, st["dir"]], tile_size)
        return frames

    def batch_observe(self, rng, st):
        return self._frames(st, self.tile_size, st["background"])

    def picture(self, st):
        first = {k: v[:1] for k, v in st.items()}
        return self._frames(first, self.render_tile_size,
                            mg.compose(first["cells"], self.render_tile_size))[0]
