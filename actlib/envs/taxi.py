"""Visual Taxi (Dietterich 2000) as rendered in thesis §3.3 and Fig. 3.3.

The classic 5 x 5 map with its walls and four depots R (top left), G (top right), Y (bottom left)
and B (bottom right, column 3)::

    +---------+
    |R: | : :G|
    | : | : : |
    | : : : : |
    | | : | : |
    |Y| : |B: |
    +---------+

Factors (``info["state"]``, float32 [6]), coordinates with x = column (0 = left) and y = row
(0 = top):

0. ``taxi_x``, 1. ``taxi_y``: the taxi's cell;
2. ``passenger_x``, 3. ``passenger_y``: the passenger's cell, equal to the taxi's while riding,
   otherwise one of the four depots;
4. ``riding``: 1 while the passenger is in the taxi, else 0;
5. ``goal``: index of the passenger's destination depot (0 R, 1 G, 2 Y, 3 B); fixed in an episode.

The passenger moves only with the taxi, so the factors are not independently controllable (the
thesis' §3.3 "Factors are not independent"): ACF's best possible R² matrix is not the identity here.

Actions: 0 ``noop`` (a0: nothing changes), 1 ``up`` (y - 1), 2 ``down`` (y + 1), 3 ``left``
(x - 1), 4 ``right`` (x + 1), 5 ``interact``. Moves into a wall or the map's edge do nothing.
``interact`` merges Taxi's pickup and dropoff: it picks the passenger up when the taxi is on the
passenger's cell and the passenger is not riding; it drops a riding passenger when the taxi is on
any depot (the passenger stays there); otherwise it does nothing.

Reward: 1.0 for dropping the passenger at its goal depot (a delivery, ``info["delivered"]``), else
0.0. Episodes do not terminate unless ``terminate_on_delivery=True``; they are truncated after
``max_steps``.

Exploring starts: a reset draws the taxi uniformly over the 25 cells, the goal uniformly over the 4
depots, and the passenger riding with probability ``p_riding`` (default 0.5), otherwise waiting at a
uniformly drawn depot (possibly its goal), so riding and non-riding states are both well covered.

Opt-in, the protocol of visgrid's ``TaxiEnv`` (Allen et al.; ``docs/reference/taxi_grid_reference.md``
§1): ``starts="visgrid"`` places the passenger uniformly on any of the 25 cells; with probability
:data:`VISGRID_P_TAXI_ON_PASSENGER` the taxi is put on the passenger's cell and then, with probability
:data:`VISGRID_P_RIDING_GIVEN_ON`, the passenger rides (so P(riding) = 1/4 before rejection); otherwise
the taxi is uniform; starts where the passenger already waits on its goal depot are re-drawn.
``dropoff="anywhere"`` lets ``interact`` drop a riding passenger on any cell (visgrid's
``depot_dropoff_only=False``), a delivery still being a drop on the goal depot. Either option makes
the passenger's cell one of 25, and the image table grows to all 25 x 26 x 4 (taxi cell, passenger
cell or riding, goal) states.

Observation: ``uint8 [H, W, 3]``, ``H = W = 5 * cell_px + 2 * border_px`` (default 48 x 48 x 3).
Following Fig. 3.3: the taxi is a hollow dark square; the passenger is a disk in the colour of its
*goal* depot (R red, G green, Y yellow, B blue); while the passenger rides, the frame's border is
striped in that colour (grey otherwise). Depot cells are tinted with their colour; walls are dark
lines. Sprites are drawn anti-aliased (4x supersampling). Optional pixel noise ``noise_std``
(default 0). All 500 (taxi, passenger, goal) images are rendered once and looked up.
``render()`` returns the same picture drawn with ``render_cell_px`` (default 32) pixels per cell.
"""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np

from actlib import checks
from actlib.envs._base import BatchEnv, State, add_pixel_noise, check_frame, merge

SIZE = 5
DEPOTS = np.array([[0, 0], [4, 0], [0, 4], [3, 4]], dtype=np.int64)  # (x, y) of R, G, Y, B
DEPOT_NAMES = ("R", "G", "Y", "B")
DEPOT_COLOURS = np.array([[220, 40, 40], [30, 160, 60], [235, 185, 0], [40, 90, 220]],
                         np.float32) / 255.0
# Walls on the east side of cell (x, y): moving right from it (or left into it) is blocked.
EAST_WALLS = ((1, 0), (1, 1), (0, 3), (2, 3), (0, 4), (2, 4))
MOVES = np.array([[0, 0], [0, -1], [0, 1], [-1, 0], [1, 0], [0, 0]], dtype=np.int64)
INTERACT = 5
#: visgrid's exploring starts: P(taxi starts on the passenger's cell), P(riding | taxi on it).
VISGRID_P_TAXI_ON_PASSENGER = 0.5
VISGRID_P_RIDING_GIVEN_ON = 0.5
STARTS = ("depots", "visgrid")
DROPOFFS = ("depot", "anywhere")

_FLOOR = np.array([0.97, 0.97, 0.97], np.float32)
_GRID_LINE = np.array([0.82, 0.82, 0.82], np.float32)
_WALL = np.array([0.2, 0.2, 0.2], np.float32)
_BORDER = np.array([0.72, 0.72, 0.72], np.float32)
_TAXI = np.array([0.1, 0.1, 0.1], np.float32)
_SS = 4  # supersampling factor for anti-aliased sprites


def _blocked() -> np.ndarray:
    """``blocked[x, y, a]``: whether move action ``a`` from cell (x, y) is blocked."""
    blocked = np.zeros((SIZE, SIZE, len(MOVES)), bool)
    blocked[:, 0, 1] = True
    blocked[:, SIZE - 1, 2] = True
    blocked[0, :, 3] = True
    blocked[SIZE - 1, :, 4] = True
    for x, y in EAST_WALLS:
        blocked[x, y, 4] = True
        blocked[x + 1, y, 3] = True
    return blocked


BLOCKED = _blocked()
_DEPOT_AT = np.full((SIZE, SIZE), -1, np.int64)
_DEPOT_AT[DEPOTS[:, 0], DEPOTS[:, 1]] = np.arange(4)


def _coverage(inside, px: int) -> np.ndarray:
    """Anti-aliased coverage ``[px, px]`` of a shape given as ``inside(u, v)`` on [0, 1]^2."""
    n = px * _SS
    u = (np.arange(n) + 0.5) / n
    mask = inside(u[None, :], u[:, None]).astype(np.float32)
    return mask.reshape(px, _SS, px, _SS).mean(axis=(1, 3))


def _hollow_square(u, v):
    outer = (u > 0.1) & (u < 0.9) & (v > 0.1) & (v < 0.9)
    inner = (u > 0.24) & (u < 0.76) & (v > 0.24) & (v < 0.76)
    return outer & ~inner


def _disk(u, v):
    return (u - 0.5) ** 2 + (v - 0.5) ** 2 < 0.23**2


@functools.lru_cache(maxsize=8)
def _layers(cell_px: int, border_px: int):
    """Static background and sprite alphas for a given resolution."""
    side = SIZE * cell_px + 2 * border_px
    img = np.tile(_BORDER, (side, side, 1))
    grid = np.tile(_FLOOR, (SIZE * cell_px, SIZE * cell_px, 1))
    line = max(1, cell_px // 16)
    for k in range(1, SIZE):
        grid[k * cell_px:k * cell_px + line, :] = _GRID_LINE
        grid[:, k * cell_px:k * cell_px + line] = _GRID_LINE
    for (x, y), colour in zip(DEPOTS, DEPOT_COLOURS, strict=True):
        grid[y * cell_px:(y + 1) * cell_px, x * cell_px:(x + 1) * cell_px] = 0.55 * _FLOOR + 0.45 * colour
    wall = max(1, cell_px // 8)
    for x, y in EAST_WALLS:  # a thick line centred on the east edge of (x, y)
        c = (x + 1) * cell_px
        grid[y * cell_px:(y + 1) * cell_px, c - wall:c + wall] = _WALL
    img[border_px:border_px + SIZE * cell_px, border_px:border_px + SIZE * cell_px] = grid
    # Outer wall: a dark frame around the grid.
    edge = max(1, cell_px // 8)
    inner = slice(border_px - edge, border_px + SIZE * cell_px + edge)
    frame = np.zeros((side, side), bool)
    frame[inner, inner] = True
    frame[border_px:border_px + SIZE * cell_px, border_px:border_px + SIZE * cell_px] = False
    img[frame] = _WALL
    # Diagonal stripes on the border ring (outside the outer wall).
    i, j = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    ring = np.ones((side, side), bool)
    ring[inner, inner] = False
    period = max(4, 2 * border_px)
    stripes = (ring & (((i + j) % period) < period // 2)).astype(np.float32)
    return img, _coverage(_hollow_square, cell_px), _coverage(_disk, cell_px), stripes


def render_states(taxi: np.ndarray, passenger: np.ndarray, riding: np.ndarray, goal: np.ndarray,
                  *, cell_px: int, border_px: int) -> np.ndarray:
    """Noise-free float32 images ``[n, H, W, 3]`` in [0, 1] of a batch of Taxi states.

    Args:
        taxi, passenger: int ``[n, 2]`` (x, y) cells.
        riding: bool/int ``[n]``.
        goal: int ``[n]`` goal depot index.
    """
    background, square, disk, stripes = _layers(cell_px, border_px)
    n = len(taxi)
    img = np.repeat(background[None], n, axis=0)
    colour = DEPOT_COLOURS[goal][:, None, None, :]
    rows = np.arange(cell_px)

    def paste(pos, alpha, col):
        r = (border_px + pos[:, 1, None] * cell_px + rows)[:, :, None]
        c = (border_px + pos[:, 0, None] * cell_px + rows)[:, None, :]
        idx = np.arange(n)[:, None, None]
        a = alpha[None, :, :, None]
        img[idx, r, c] = img[idx, r, c] * (1 - a) + col * a

    paste(passenger, disk, colour)
    paste(taxi, square, _TAXI[None, None, None, :])
    a = stripes[None, :, :, None] * np.asarray(riding, np.float32)[:, None, None, None]
    img = img * (1 - a) + colour * a
    return img


class Taxi(BatchEnv):
    """Visual Taxi with K = 6 factors; see the module docstring.

    Args:
        p_riding: probability that a reset starts with the passenger in the taxi (default 0.5;
            ``starts="depots"`` only).
        starts: ``"depots"`` (default: passenger at a depot or riding) or ``"visgrid"`` (passenger
            on any cell, visgrid's exploring starts; see the module docstring).
        dropoff: ``"depot"`` (default: drop only on a depot) or ``"anywhere"``.
        cell_px: pixels per grid cell in observations (default 8).
        border_px: width of the (striped while riding) frame border (default 4).
        noise_std: pixel noise std on the [0, 1] scale (default 0: clean images).
        terminate_on_delivery: end the episode when the passenger is delivered (default False).
        max_steps: truncation horizon (default 100).
        render_mode: ``None`` or ``"rgb_array"``; ``render_cell_px``: cell size of ``render()``.

    Raises:
        ValueError: an argument out of its range or of the wrong kind (``terminate_on_delivery``
            must be ``True`` or ``False``, not a truthy string), or frames too large for memory.
    """

    factor_names = ("taxi_x", "taxi_y", "passenger_x", "passenger_y", "riding", "goal")
    action_names = ("noop", "up", "down", "left", "right", "interact")

    def __init__(self, *, p_riding: float = 0.5, cell_px: int = 8, border_px: int = 4,
                 noise_std: float = 0.0, terminate_on_delivery: bool = False, max_steps: int = 100,
                 render_mode: str | None = None, render_cell_px: int = 32, starts: str = "depots",
                 dropoff: str = "depot"):
        super().__init__(max_steps=max_steps, render_mode=render_mode)
        self.p_riding = checks.probability("p_riding", p_riding)
        if starts not in STARTS:
            raise ValueError(f"starts must be one of {STARTS}; got {starts!r}")
        if dropoff not in DROPOFFS:
            raise ValueError(f"dropoff must be one of {DROPOFFS}; got {dropoff!r}")
        self.starts, self.dropoff = starts, dropoff
        # The passenger can wait off the depots: index images by its cell, not by a depot.
        self._anywhere = starts == "visgrid" or dropoff == "anywhere"
        self.cell_px = checks.positive_int("cell_px", cell_px)
        self.border_px = checks.positive_int("border_px", border_px)
        self.noise_std = checks.non_negative("noise_std", noise_std)
        self.terminate_on_delivery = checks.flag("terminate_on_delivery", terminate_on_delivery)
        self.render_cell_px = checks.positive_int("render_cell_px", render_cell_px)
        side = SIZE * self.cell_px + 2 * self.border_px
        check_frame("render_cell_px", self.render_cell_px, (SIZE + 1) * self.render_cell_px)
        # every state's image [states, side, side, 3], as float32 and uint8 with the renderer's copies
        checks.allocation(f"cell_px={self.cell_px} with border_px={self.border_px}",
                          14 * 25 * self._n_where * 4 * side**2 * 3,
                          what="Taxi's table of state images, about 14 bytes per pixel channel of each state")
        self.observation_space = gym.spaces.Box(0, 255, (side, side, 3), np.uint8)
        self._table = self._render_table()
        self._table_uint8 = add_pixel_noise(None, self._table, 0.0)

    @property
    def _n_where(self) -> int:
        """Passenger placements of the image table: 4 depots (or 25 cells) plus riding."""
        return (SIZE * SIZE if self._anywhere else 4) + 1

    def _render_table(self) -> np.ndarray:
        """Clean images of all 25 x W x 4 states: taxi cell, passenger placement, goal; the W
        placements are the 4 depots (25 cells with the opt-in protocols), then riding."""
        taxi_cell, where, goal = np.meshgrid(np.arange(SIZE * SIZE), np.arange(self._n_where), np.arange(4),
                                             indexing="ij")
        taxi_cell, where, goal = taxi_cell.ravel(), where.ravel(), goal.ravel()
        taxi = np.stack([taxi_cell % SIZE, taxi_cell // SIZE], axis=1)
        riding = where == self._n_where - 1
        if self._anywhere:
            waiting = np.stack([where % SIZE, np.minimum(where // SIZE, SIZE - 1)], axis=1)
        else:
            waiting = DEPOTS[np.minimum(where, 3)]
        passenger = np.where(riding[:, None], taxi, waiting)
        return render_states(taxi, passenger, riding, goal, cell_px=self.cell_px,
                             border_px=self.border_px).astype(np.float32)

    def _index(self, st: State) -> np.ndarray:
        taxi_cell = st["taxi"][:, 1] * SIZE + st["taxi"][:, 0]
        if self._anywhere:
            placement = st["passenger"][:, 1] * SIZE + st["passenger"][:, 0]
        else:
            placement = _DEPOT_AT[st["passenger"][:, 0], st["passenger"][:, 1]]
        where = np.where(st["riding"], self._n_where - 1, placement)
        return (taxi_cell * self._n_where + where) * 4 + st["goal"]

    def _visgrid_reset(self, rng, n):
        """visgrid's exploring starts (module docstring), goal starts re-drawn."""
        passenger = rng.integers(0, SIZE, (n, 2))
        on = rng.random(n) < VISGRID_P_TAXI_ON_PASSENGER
        riding = on & (rng.random(n) < VISGRID_P_RIDING_GIVEN_ON)
        taxi = np.where(on[:, None], passenger, rng.integers(0, SIZE, (n, 2)))
        goal = rng.integers(0, 4, n)
        solved = ~riding & np.all(passenger == DEPOTS[goal], axis=1)
        if solved.any():
            fresh = self._visgrid_reset(rng, int(solved.sum()))
            return merge(dict(taxi=taxi, passenger=passenger, riding=riding, goal=goal,
                              delivered=np.zeros(n, bool)), fresh, solved)
        return {"taxi": taxi, "passenger": passenger, "riding": riding, "goal": goal,
                "delivered": np.zeros(n, bool)}

    def batch_reset(self, rng, n):
        if self.starts == "visgrid":
            return self._visgrid_reset(rng, n)
        taxi = rng.integers(0, SIZE, (n, 2))
        goal = rng.integers(0, 4, n)
        riding = rng.random(n) < self.p_riding
        depot = rng.integers(0, 4, n)
        passenger = np.where(riding[:, None], taxi, DEPOTS[depot])
        return {"taxi": taxi, "passenger": passenger, "riding": riding, "goal": goal,
                "delivered": np.zeros(n, bool)}

    def batch_step(self, rng, st, actions):
        taxi, passenger, riding, goal = st["taxi"], st["passenger"], st["riding"], st["goal"]
        blocked = BLOCKED[taxi[:, 0], taxi[:, 1], actions]
        new_taxi = np.where(blocked[:, None], taxi, taxi + MOVES[actions])
        interact = actions == INTERACT
        at_passenger = np.all(taxi == passenger, axis=1)
        at_depot = _DEPOT_AT[taxi[:, 0], taxi[:, 1]]
        pick = interact & ~riding & at_passenger
        drop = interact & riding & ((at_depot >= 0) | (self.dropoff == "anywhere"))
        new_riding = (riding | pick) & ~drop
        new_passenger = np.where(new_riding[:, None], new_taxi, passenger)
        new_passenger = np.where(drop[:, None], taxi, new_passenger)
        delivered = drop & (at_depot == goal)
        reward = delivered.astype(np.float32)
        terminated = delivered if self.terminate_on_delivery else np.zeros_like(delivered)
        return ({"taxi": new_taxi, "passenger": new_passenger, "riding": new_riding, "goal": goal,
                 "delivered": delivered}, reward, terminated)

    def batch_factors(self, st):
        return np.concatenate([st["taxi"], st["passenger"], st["riding"][:, None], st["goal"][:, None]],
                              axis=1).astype(np.float32)

    def batch_info(self, st):
        return {"delivered": st["delivered"]}

    def batch_observe(self, rng, st):
        if self.noise_std == 0:
            return self._table_uint8[self._index(st)]
        return add_pixel_noise(rng, self._table[self._index(st)], self.noise_std)

    def picture(self, st):
        img = render_states(st["taxi"][:1], st["passenger"][:1], st["riding"][:1], st["goal"][:1],
                            cell_px=self.render_cell_px, border_px=self.render_cell_px // 2)[0]
        return np.rint(img * 255).astype(np.uint8)
