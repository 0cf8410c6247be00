"""OGBench cube manipulation with phase labels and multi-step segments (thesis Chapter 6, §6.4, §6.7.1).

Domains: ``"cube-double"`` (2 cubes) and ``"cube-triple"`` (3 cubes), the OGBench environments
``cube-double-v0`` / ``cube-triple-v0`` (Park et al., 2024) built locally with
``gymnasium.make(..., mode="data_collection")`` (no dataset download). The arm is a UR5e with a
Robotiq gripper; ``env.step`` runs 25 MuJoCo steps of 2 ms (20 Hz control).

Data collection (what OGBench's ``data_gen_scripts/generate_manipspace.py --dataset_type=noisy
--p_random_action=0.1`` does for its ``cube-*-noisy`` datasets; that script is not in the wheel, so
:func:`collect_cube` re-implements its loop): the closed-loop :class:`CubeMarkovOracle` shipped
in ``ogbench.manipspace.oracles.markov`` (``min_norm=0.4``) picks a target cube and carries it to
a target pose; when the oracle is done, ``env.unwrapped.set_new_target(p_stack=p)`` draws the next
task. Per episode the stacking probability is ``p ~ U(0, 0.25)`` (double) or ``U(0.05, 0.35)``
(triple) and the noise level is ``xi ~ U(0, action_noise)``; each step, with probability
``p_random_action`` the action is uniform on ``[-1, 1]^5``, otherwise it is the oracle's action
plus Gaussian noise of std ``(xi, xi, xi, 3 xi, 10 xi)``; then it is clipped to ``[-1, 1]``.
Episodes last ``episode_steps`` steps (OGBench: 1001). The oracle draws from numpy's *global*
generator; :func:`collect_cube` seeds it (and the environment) from ``seed`` and restores the
global state afterwards, so a collection is a deterministic function of its arguments.

Actions: ``float32 [5]`` in ``[-1, 1]``: effector displacement ``(dx, dy, dz)`` (times 5 cm), yaw
change (times 0.3 rad) and gripper command (+1 closes, -1 opens).

Ground-truth state (``state``, float32 ``[3 + 3 n_cubes]``, metres, world frame): the effector
(pinch site) position ``info["proprio/effector_pos"]`` then each cube's position
``info["privileged/block_<i>_pos"]``. ``factor_blocks`` names the column blocks:
``{"effector": (0, 1, 2), "cube0": (3, 4, 5), "cube1": (6, 7, 8), ...}`` (§6.4: ``S_ee x S_cube_1
x ...``). Orientations, joint angles and the gripper opening are not part of ``state``.

Observations (``obs``, float32 ``[4 (3 + 3 n_cubes)]``: 36 for double, 48 for triple): the state,
first standardised by OGBench's own fixed affine map ``(p - (0.425, 0, 0)) * 10`` (the one its
state observations use), then mixed by the injective random MLP
``actlib.data.random_mlp_mixing(mixing_seed, 3 + 3 n_cubes, 4 (3 + 3 n_cubes), depth=3)`` (§6.7:
"observations nonlinearly mixed by a random MLP"). One fixed mixing per domain
(:data:`MIXING_SEEDS`), independent of the collection seed; :func:`mixing` returns it and its
``invert`` recovers the standardised state.

Phase rule (:func:`phase_labels`; §6.4, Eqs. 6.7-6.8). The phase of transition ``t`` is a function
of the state at ``t`` (phases are state-determined): it is ``1 + i`` ("grasp_cube<i>") when the
gripper pad is in contact (``info["proprio/gripper_contact"] > 0.5``, the threshold the oracle uses
for "gripper closed") **and** cube ``i`` is the nearest cube to the pinch site with
``||cube_i - effector|| <= grasp_radius`` (default 0.04 m, one cube side: the pinch site is inside
or at the face of a held cube); otherwise it is 0 ("free"). Contact without a cube in the gripper
(fingers closed on each other, pads touching a cube that is not held) is free motion. The contact
signal drops out for a step or two while a cube stays in the hand (a random or noisy gripper
command loosens the grip for one control step): :func:`fill_phase_gaps` relabels a free run of at
most ``max_gap`` steps (default 2) between two grasps of the *same* cube in one episode as that
grasp. :func:`phase_labels` without ``episode`` gives the raw per-step rule. The oracle's
own internal phase (its ``print_phase`` labels 1-9: move above, descend, grasp, lift, carry,
lower, release, rise, go home) is recorded as ``oracle_phase`` for reference.

Segments (:func:`segments`; §6.1-6.2): ``(x_t, a_{t:t+kappa}, x_{t+kappa}, phi)`` for every ``t``
whose ``kappa`` transitions lie in one episode.

Usage::

    from actlib.envs.cube import collect_cube, segments, segments_by_kappa
    data = collect_cube("cube-double", 3_000, seed=0)   # CubeData, obs float32 [3000, 36]
    seg = segments(data, 10)                           # Segments, actions [M, 10, 5]
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from actlib import checks
from actlib.data import MLPMixing, Transitions, cached_dataset, random_mlp_mixing

__all__ = [
    "CUBE_ENVS",
    "MIXING_SEEDS",
    "GRASP_RADIUS",
    "CONTACT_THRESHOLD",
    "ORACLE_PHASES",
    "CubeData",
    "Segments",
    "collect_cube",
    "collect_cube_uncached",
    "phase_labels",
    "fill_phase_gaps",
    "phase_names",
    "factor_blocks",
    "mixing",
    "segments",
    "segments_by_kappa",
    "concat_segments",
    "DisplacementSNR",
    "displacement_snr",
    "plot_one_step_trap",
    "ORACLE_POSITION_NOISE",
]

#: Our domain names -> (OGBench env id, number of cubes, per-episode p_stack range).
CUBE_ENVS: dict[str, tuple[str, int, tuple[float, float]]] = {
    "cube-double": ("cube-double-v0", 2, (0.0, 0.25)),
    "cube-triple": ("cube-triple-v0", 3, (0.05, 0.35)),
}
#: Fixed seed of each domain's observation mixing.
MIXING_SEEDS: dict[str, int] = {"cube-double": 601, "cube-triple": 602}
MIXING_DEPTH = 3
OBS_PER_STATE = 4  # d_obs = 4 * d_state
#: OGBench's fixed standardisation of positions in its state observations: (p - centre) * 10.
XYZ_CENTRE = np.array([0.425, 0.0, 0.0], np.float32)
XYZ_SCALE = 10.0
GRASP_RADIUS = 0.04
MAX_GAP = 2
CONTACT_THRESHOLD = 0.5
#: The oracle's internal phases (CubeMarkovOracle.select_action), numbered as it prints them.
ORACLE_PHASES: tuple[str, ...] = ("none", "move above the block", "move to the block", "grasp", "move in the air",
                                  "move above the target", "move to the target", "release", "move in the air (after)",
                                  "move to the final position")
_FORMAT = 1


def _domain(env_name: str) -> tuple[str, int, tuple[float, float]]:
    try:
        return CUBE_ENVS[env_name]
    except (KeyError, TypeError):
        raise KeyError(f"unknown cube domain {env_name!r}; known: {', '.join(CUBE_ENVS)}") from None


def phase_names(n_cubes: int) -> tuple[str, ...]:
    """``("free", "grasp_cube0", ..., "grasp_cube<n-1>")``: phase ``p`` is named ``phase_names[p]``."""
    n_cubes = checks.positive_int("n_cubes", n_cubes)
    return ("free",) + tuple(f"grasp_cube{i}" for i in range(n_cubes))


def factor_blocks(n_cubes: int) -> dict[str, tuple[int, ...]]:
    """Column blocks of ``state``: ``{"effector": (0, 1, 2), "cube0": (3, 4, 5), ...}``."""
    n_cubes = checks.positive_int("n_cubes", n_cubes)
    blocks = {"effector": (0, 1, 2)}
    blocks.update({f"cube{i}": tuple(range(3 + 3 * i, 6 + 3 * i)) for i in range(n_cubes)})
    return blocks


def mixing(env_name: str) -> MLPMixing:
    """The domain's observation function on standardised states (see the module docstring)."""
    _, n_cubes, _ = _domain(env_name)
    d_state = 3 + 3 * n_cubes
    return random_mlp_mixing(MIXING_SEEDS[env_name], d_state, OBS_PER_STATE * d_state, depth=MIXING_DEPTH)


def observe(env_name: str, state: np.ndarray) -> np.ndarray:
    """``obs = mixing((state - centre) * 10)``: ``state`` float ``[N, 3 + 3 n]`` -> float32 ``[N, 12 + 12 n]``."""
    _, n_cubes, _ = _domain(env_name)
    state = checks.finite("state", state, dtype=np.float32)
    if state.ndim != 2 or state.shape[1] != 3 + 3 * n_cubes:
        raise ValueError(f"state of {env_name} must be [N, {3 + 3 * n_cubes}] (effector and cube positions); "
                         f"got shape {state.shape}")
    standardised = (state.reshape(len(state), -1, 3) - XYZ_CENTRE) * XYZ_SCALE
    return np.asarray(mixing(env_name)(standardised.reshape(len(state), -1)), np.float32)


def phase_labels(effector, cubes, contact, *, grasp_radius: float = GRASP_RADIUS,
                 contact_threshold: float = CONTACT_THRESHOLD, episode=None, max_gap: int = MAX_GAP) -> np.ndarray:
    """The phase rule of the module docstring, vectorised.

    Args:
        effector: float ``[N, 3]`` pinch-site positions.
        cubes: float ``[N, n_cubes, 3]`` cube positions.
        contact: float ``[N]`` ``gripper_contact`` in ``[0, 1]``.
        grasp_radius: largest effector-cube distance (m) at which a cube counts as held.
        contact_threshold: contact level above which the gripper counts as closed on something.
        episode: optional int ``[N]`` episode index; when given, short contact drop-outs are
            filled by :func:`fill_phase_gaps` with ``max_gap``.
        max_gap: longest free run (steps) that is filled.

    Returns:
        int32 ``[N]``: 0 for free motion, ``1 + i`` while cube ``i`` is grasped.
    """
    effector, cubes, contact = (checks.finite(k, x) for k, x in (("effector", effector), ("cubes", cubes), ("contact", contact)))
    if effector.ndim != 2 or effector.shape[1] != 3:
        raise ValueError(f"effector must be [N, 3]; got shape {effector.shape}")
    if cubes.ndim != 3 or cubes.shape[0] != effector.shape[0] or cubes.shape[2] != 3 or cubes.shape[1] < 1:
        raise ValueError(f"cubes must be [N, n_cubes, 3] with N = {effector.shape[0]} (the length of effector); "
                         f"got shape {cubes.shape}")
    if contact.shape != (effector.shape[0],):
        raise ValueError(f"contact must be [N] with N = {effector.shape[0]} (the length of effector); "
                         f"got shape {contact.shape}")
    if not grasp_radius > 0:
        raise ValueError(f"grasp_radius must be > 0; got {grasp_radius}")
    if not np.isfinite(contact_threshold):
        raise ValueError(f"contact_threshold must be finite; got {contact_threshold}")
    distance = np.linalg.norm(cubes - effector[:, None, :], axis=-1)  # [N, n_cubes]
    nearest = np.argmin(distance, axis=1)
    held = (contact > contact_threshold) & (distance[np.arange(len(nearest)), nearest] <= grasp_radius)
    phase = np.where(held, nearest + 1, 0).astype(np.int32)
    return phase if episode is None else fill_phase_gaps(phase, episode, max_gap)


def fill_phase_gaps(phase, episode, max_gap: int = MAX_GAP) -> np.ndarray:
    """Relabel free runs of ``<= max_gap`` steps between two grasps of the same cube (one episode).

    Args:
        phase: int ``[N]`` raw phase labels (0 free, ``1 + i`` grasping cube ``i``).
        episode: int ``[N]`` non-decreasing episode index.
        max_gap: longest gap filled (0 leaves ``phase`` unchanged).

    Returns:
        int32 ``[N]`` a copy of ``phase`` with those gaps filled.
    """
    phase, episode = checks.as_index("phase", phase), checks.as_index("episode", episode)
    if phase.ndim != 1 or episode.shape != phase.shape:
        raise ValueError(f"phase and episode must both be [N]; got shapes {phase.shape} and {episode.shape}")
    if np.any(np.diff(episode) < 0):
        raise ValueError("episode must be non-decreasing (transitions are stored in episode order)")
    checks.integer("max_gap", max_gap, minimum=0)
    out = phase.astype(np.int32).copy()
    if out.size == 0 or max_gap == 0:
        return out
    change = np.flatnonzero((np.diff(out) != 0) | (np.diff(episode) != 0)) + 1
    starts, ends = np.r_[0, change], np.r_[change, out.size]  # runs [starts[r], ends[r])
    for r in range(1, len(starts) - 1):
        a, b = starts[r], ends[r]
        if (out[a] == 0 and b - a <= max_gap and out[a - 1] > 0 and out[a - 1] == phase[b]
                and episode[a - 1] == episode[a] == episode[b]):
            out[a:b] = out[a - 1]
    return out


# ---------------------------------------------------------------------------------------------
# Containers


def _check_blocks(blocks: Mapping[str, Sequence[int]], width: int) -> MappingProxyType:
    if not isinstance(blocks, Mapping) or not blocks:
        raise TypeError(f"factor_blocks must be a non-empty mapping name -> column indices; got {blocks!r}")
    out, seen = {}, set()
    for name, columns in blocks.items():
        cols = tuple(int(c) for c in columns)
        if not cols or any(not 0 <= c < width for c in cols):
            raise ValueError(f"factor block {name!r} must list columns in [0, {width}); got {cols}")
        if seen & set(cols):
            raise ValueError(f"factor block {name!r} overlaps another block (columns {sorted(seen & set(cols))})")
        seen |= set(cols)
        out[str(name)] = cols
    return MappingProxyType(out)


def _need(name: str, value, dtype_kind: str, ndim: int, n: int | None) -> np.ndarray:
    if not isinstance(value, np.ndarray):
        raise TypeError(f"{name} must be a numpy array; got {type(value).__name__}")
    if value.dtype.kind not in dtype_kind:
        raise ValueError(f"{name} must have dtype kind {dtype_kind!r}; got {value.dtype}")
    if value.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimensions; got shape {value.shape}")
    if n is not None and value.shape[0] != n:
        raise ValueError(f"{name} must have leading dimension N = {n}; got shape {value.shape}")
    if value.dtype.kind == "f" and not np.all(np.isfinite(value)):
        raise ValueError(f"{name} contains NaN or Inf")
    return value


@dataclasses.dataclass(frozen=True)
class CubeData:
    """``N`` consecutive one-step transitions of a cube domain, in episode order.

    Attributes:
        env_name: ``"cube-double"`` or ``"cube-triple"``.
        state, next_state: float32 ``[N, 3 + 3 n_cubes]`` ground truth at ``t`` and ``t + 1``
            (effector xyz, then each cube's xyz; metres).
        obs, next_obs: float32 ``[N, 4 (3 + 3 n_cubes)]`` MLP-mixed observations of those states.
        action: float32 ``[N, 5]`` the executed (noisy, clipped) action ``a_t``.
        phase: int32 ``[N]`` phase of transition ``t`` (the phase rule; index into ``phase_names``).
        contact: float32 ``[N]`` ``gripper_contact`` at ``t``.
        oracle_phase: int32 ``[N]`` the oracle's internal phase 1-9 (:data:`ORACLE_PHASES`; 0 for
            random actions).
        episode: int32 ``[N]`` episode index (non-decreasing; a change marks an episode boundary).
        phase_names: ``("free", "grasp_cube0", ...)``.
        factor_blocks: read-only mapping block name -> tuple of ``state`` columns.
        info: read-only metadata (config, steps per second of the collection).
    """

    env_name: str
    state: np.ndarray
    next_state: np.ndarray
    obs: np.ndarray
    next_obs: np.ndarray
    action: np.ndarray
    phase: np.ndarray
    contact: np.ndarray
    oracle_phase: np.ndarray
    episode: np.ndarray
    phase_names: tuple[str, ...]
    factor_blocks: Mapping[str, tuple[int, ...]]
    info: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        _, n_cubes, _ = _domain(self.env_name)
        d_state = 3 + 3 * n_cubes
        state = _need("state", self.state, "f", 2, None)
        n = state.shape[0]
        if n == 0:
            raise ValueError("CubeData is empty (N = 0)")
        if state.shape[1] != d_state:
            raise ValueError(f"state of {self.env_name} must be [N, {d_state}]; got shape {state.shape}")
        for name in ("next_state", "obs", "next_obs", "action"):
            _need(name, getattr(self, name), "f", 2, n)
        if self.next_state.shape != state.shape:
            raise ValueError(f"next_state must have the shape of state {state.shape}; got {self.next_state.shape}")
        if self.obs.shape != self.next_obs.shape:
            raise ValueError(f"obs and next_obs differ in shape: {self.obs.shape} vs {self.next_obs.shape}")
        _need("contact", self.contact, "f", 1, n)
        for name in ("phase", "oracle_phase", "episode"):
            _need(name, getattr(self, name), "iu", 1, n)
        if not isinstance(self.phase_names, tuple) or len(self.phase_names) != 1 + n_cubes:
            raise ValueError(f"phase_names must be a tuple of {1 + n_cubes} names; got {self.phase_names!r}")
        if self.phase.min() < 0 or self.phase.max() >= len(self.phase_names):
            raise ValueError(f"phase values must lie in [0, {len(self.phase_names)}); got "
                             f"[{self.phase.min()}, {self.phase.max()}]")
        if np.any(np.diff(self.episode) < 0):
            raise ValueError("episode must be non-decreasing (transitions are stored in episode order)")
        object.__setattr__(self, "factor_blocks", _check_blocks(self.factor_blocks, d_state))
        object.__setattr__(self, "info", MappingProxyType(dict(self.info)))

    def __len__(self) -> int:
        return int(self.state.shape[0])

    @property
    def n_cubes(self) -> int:
        return len(self.phase_names) - 1

    def phase_frequencies(self) -> dict[str, float]:
        """Share of transitions in each phase, by name."""
        counts = np.bincount(self.phase, minlength=len(self.phase_names))
        return {name: float(c) / len(self) for name, c in zip(self.phase_names, counts, strict=True)}

    def to_transitions(self) -> Transitions:
        """The one-step data as :class:`actlib.data.Transitions` (with ``phase`` and ``kappa = 1``)."""
        return Transitions(obs=self.obs, action=self.action, next_obs=self.next_obs, state=self.state,
                           next_state=self.next_state, phase=self.phase,
                           kappa=np.ones(len(self), np.int32))

    def arrays(self) -> dict[str, np.ndarray]:
        """The array fields (what the dataset cache stores)."""
        return {f: getattr(self, f) for f in _ARRAY_FIELDS}


_ARRAY_FIELDS = ("state", "next_state", "obs", "next_obs", "action", "phase", "contact", "oracle_phase", "episode")


@dataclasses.dataclass(frozen=True)
class Segments:
    """``M`` multi-step segments ``(x_t, a_{t:t+kappa}, x_{t+kappa}, phi)`` (§6.2, Eq. 6.4).

    Segments of different ``kappa`` can be stacked (:func:`concat_segments`): ``actions`` is then
    padded with zeros to the largest ``kappa`` and ``action_mask`` marks the real steps.

    Attributes:
        obs: float32 ``[M, d_obs]`` observation at ``t``; ``next_obs``: at ``t + kappa``.
        actions: float32 ``[M, kappa_max, d_a]``; row ``m`` holds ``a_t, ..., a_{t+kappa_m-1}``.
        action_mask: bool ``[M, kappa_max]``, True on the first ``kappa_m`` steps.
        kappa: int32 ``[M]`` segment lengths (>= 1).
        phase: int32 ``[M]`` the phase at ``t`` (the phase that conditions the energy, Eq. 6.4).
        phase_end: int32 ``[M]`` the phase of the last transition ``t + kappa - 1``.
        phase_constant: bool ``[M]`` True when all ``kappa`` transitions share one phase.
        state, next_state: float32 ``[M, d_state]`` ground truth at ``t`` and ``t + kappa``.
        start: int64 ``[M]`` index ``t`` of the first transition in the source :class:`CubeData`.
        episode: int32 ``[M]``.
    """

    obs: np.ndarray
    actions: np.ndarray
    action_mask: np.ndarray
    next_obs: np.ndarray
    kappa: np.ndarray
    phase: np.ndarray
    phase_end: np.ndarray
    phase_constant: np.ndarray
    state: np.ndarray
    next_state: np.ndarray
    start: np.ndarray
    episode: np.ndarray

    def __post_init__(self):
        obs = _need("obs", self.obs, "f", 2, None)
        m = obs.shape[0]
        _need("next_obs", self.next_obs, "f", 2, m)
        if self.next_obs.shape != obs.shape:
            raise ValueError(f"obs and next_obs differ in shape: {obs.shape} vs {self.next_obs.shape}")
        _need("actions", self.actions, "f", 3, m)
        _need("action_mask", self.action_mask, "b", 2, m)
        if self.action_mask.shape != self.actions.shape[:2]:
            raise ValueError(f"action_mask must be {self.actions.shape[:2]}; got {self.action_mask.shape}")
        for name in ("kappa", "phase", "phase_end", "start", "episode"):
            _need(name, getattr(self, name), "iu", 1, m)
        _need("phase_constant", self.phase_constant, "b", 1, m)
        for name in ("state", "next_state"):
            _need(name, getattr(self, name), "f", 2, m)
        if m and (self.kappa.min() < 1 or self.kappa.max() > self.actions.shape[1]):
            raise ValueError(f"kappa must lie in [1, {self.actions.shape[1]}]; got [{self.kappa.min()}, "
                             f"{self.kappa.max()}]")
        if m and not np.array_equal(self.action_mask.sum(1), self.kappa):
            raise ValueError("action_mask must be True on exactly the first kappa steps of each row")

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    def take(self, index) -> Segments:
        """The segments at ``index`` (integer array, slice or boolean mask)."""
        return Segments(**{f.name: getattr(self, f.name)[index] for f in dataclasses.fields(self)})


def segments(data: CubeData, kappa: int) -> Segments:
    """All segments of ``kappa`` steps that stay inside one episode (§6.1: multi-time transitions).

    Segment ``t`` pairs ``obs[t]`` with ``next_obs[t + kappa - 1]`` (the observation at
    ``t + kappa``) and the actions ``action[t : t + kappa]``; it is kept iff
    ``episode[t] == episode[t + kappa - 1]``. ``phase`` is the phase at ``t``, ``phase_end`` the
    phase of transition ``t + kappa - 1``, ``phase_constant`` whether all agree.

    Args:
        data: a :class:`CubeData`.
        kappa: segment length, ``1 <= kappa <= len(data)``.

    Returns:
        :class:`Segments` with ``M`` rows (``M = N - kappa + 1`` minus those crossing episodes).
    """
    if not isinstance(data, CubeData):
        raise TypeError(f"segments expects a CubeData; got {type(data).__name__}")
    kappa = checks.integer("kappa", kappa, minimum=1, maximum=len(data))
    n = len(data)
    t = np.arange(n - kappa + 1)
    t = t[data.episode[t] == data.episode[t + kappa - 1]]
    if t.size == 0:
        raise ValueError(f"no segment of {kappa} steps fits inside one episode")
    window = t[:, None] + np.arange(kappa)[None, :]  # [M, kappa]
    phases = data.phase[window]
    end = t + kappa - 1
    return Segments(obs=data.obs[t], actions=data.action[window], action_mask=np.ones((t.size, kappa), bool),
                    next_obs=data.next_obs[end], kappa=np.full(t.size, kappa, np.int32), phase=data.phase[t],
                    phase_end=data.phase[end], phase_constant=np.all(phases == phases[:, :1], axis=1),
                    state=data.state[t], next_state=data.next_state[end], start=t.astype(np.int64),
                    episode=data.episode[t])


def concat_segments(parts: Sequence[Segments]) -> Segments:
    """Stack segments of possibly different ``kappa``, zero-padding ``actions`` to the longest."""
    parts = list(parts)
    if not parts or not all(isinstance(p, Segments) for p in parts):
        raise TypeError("concat_segments expects a non-empty sequence of Segments")
    width = max(p.actions.shape[1] for p in parts)

    def pad(array, fill):
        extra = width - array.shape[1]
        return np.pad(array, [(0, 0), (0, extra)] + [(0, 0)] * (array.ndim - 2), constant_values=fill)

    fields = {f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(Segments)
              if f.name not in ("actions", "action_mask")}
    fields["actions"] = np.concatenate([pad(p.actions, 0.0) for p in parts])
    fields["action_mask"] = np.concatenate([pad(p.action_mask, False) for p in parts])
    return Segments(**fields)


def segments_by_kappa(data: CubeData, kappas: Iterable[int]) -> dict[int, Segments]:
    """``{kappa: segments(data, kappa)}`` for each distinct ``kappa`` (in the order given)."""
    kappas = list(dict.fromkeys(int(k) for k in kappas))
    if not kappas:
        raise ValueError("kappas must name at least one segment length")
    return {k: segments(data, k) for k in kappas}


# ---------------------------------------------------------------------------------------------
# Collection


@contextlib.contextmanager
def _global_numpy_seed(seed: int):
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


def _make_oracle(env):
    from ogbench.manipspace.oracles.markov.cube_markov import CubeMarkovOracle

    class _Recording(CubeMarkovOracle):
        """The shipped oracle, unchanged, remembering which branch it took (its print_phase label)."""

        last_phase = 0

        def print_phase(self, phase):
            self.last_phase = int(str(phase).split(":")[0])
            super().print_phase(phase)

    return _Recording(env=env, min_norm=0.4)


def _read(info: Mapping[str, Any], n_cubes: int) -> tuple[np.ndarray, float]:
    state = [info["proprio/effector_pos"]] + [info[f"privileged/block_{i}_pos"] for i in range(n_cubes)]
    return np.concatenate(state).astype(np.float32), float(info["proprio/gripper_contact"][0])


def collect_cube_uncached(env_name: str, n_steps: int, *, seed: int, action_noise: float = 0.1,
                          p_random_action: float = 0.1, episode_steps: int = 1001,
                          grasp_radius: float = GRASP_RADIUS, max_gap: int = MAX_GAP) -> CubeData:
    """Run the noisy oracle for ``n_steps`` steps (see the module docstring); no cache."""
    env_id, n_cubes, stack_range = _domain(env_name)
    import gymnasium as gym

    with warnings.catch_warnings():
        # Headless machines: glfw (imported by ogbench's viewer utilities) warns that there is no
        # DISPLAY, and gymnasium that the float64 action bounds are cast to float32. Neither matters here.
        warnings.filterwarnings("ignore", message=".*DISPLAY environment variable is missing")
        warnings.filterwarnings("ignore", message=".*precision lowered by casting to float32")
        import ogbench  # noqa: F401  (registers the environments)

        env = gym.make(env_id, terminate_at_goal=False, mode="data_collection", max_episode_steps=episode_steps,
                       disable_env_checker=True)
    oracle = _make_oracle(env)
    d_state = 3 + 3 * n_cubes
    state = np.empty((n_steps, d_state), np.float32)
    next_state = np.empty_like(state)
    action = np.empty((n_steps, 5), np.float32)
    contact = np.empty(n_steps, np.float32)
    oracle_phase = np.zeros(n_steps, np.int32)
    episode = np.empty(n_steps, np.int32)
    start = time.perf_counter()
    with _global_numpy_seed(seed):
        t, ep = 0, 0
        ob, info = env.reset(seed=seed)
        while t < n_steps:
            p_stack = np.random.uniform(*stack_range)
            xi = np.random.uniform(0.0, action_noise)
            oracle.reset(ob, info)
            done = False
            while not done and t < n_steps:
                if np.random.rand() < p_random_action:
                    a = np.random.uniform(-1.0, 1.0, 5)
                    oracle_phase[t] = 0
                else:
                    a = np.asarray(oracle.select_action(ob, info), float)
                    a = a + np.random.normal(0.0, [xi, xi, xi, 3 * xi, 10 * xi], a.shape)
                    oracle_phase[t] = oracle.last_phase
                a = np.clip(a, -1.0, 1.0)
                state[t], contact[t] = _read(info, n_cubes)
                ob, _, terminated, truncated, info = env.step(a)
                next_state[t] = _read(info, n_cubes)[0]
                action[t], episode[t] = a, ep
                done = terminated or truncated
                if oracle.done:
                    _, new_info = env.unwrapped.set_new_target(p_stack=p_stack)
                    oracle.reset(ob, new_info)
                t += 1
            if t < n_steps:
                ep += 1
                ob, info = env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    phase = phase_labels(state[:, :3], state[:, 3:].reshape(n_steps, n_cubes, 3), contact,
                         grasp_radius=grasp_radius, episode=episode, max_gap=max_gap)
    config = dict(env_name=env_name, n_steps=n_steps, seed=seed, action_noise=action_noise,
                  p_random_action=p_random_action, episode_steps=episode_steps, grasp_radius=grasp_radius,
                  max_gap=max_gap)
    return CubeData(env_name=env_name, state=state, next_state=next_state, obs=observe(env_name, state),
                    next_obs=observe(env_name, next_state), action=action, phase=phase, contact=contact,
                    oracle_phase=oracle_phase, episode=episode, phase_names=phase_names(n_cubes),
                    factor_blocks=factor_blocks(n_cubes),
                    info={"config": config, "seconds": elapsed, "steps_per_second": n_steps / elapsed})


def collect_cube(env_name: str, n_steps: int, *, seed: int, action_noise: float = 0.1,
                 p_random_action: float = 0.1, episode_steps: int = 1001, grasp_radius: float = GRASP_RADIUS,
                 max_gap: int = MAX_GAP, cache: bool = True, cache_root=None) -> CubeData:
    """Collect ``n_steps`` transitions of ``env_name`` with the noisy OGBench oracle (cached).

    Args:
        env_name: ``"cube-double"`` or ``"cube-triple"`` (:data:`CUBE_ENVS`).
        n_steps: number of transitions (>= 1).
        seed: seeds the environment, the oracle and the noise.
        action_noise: the maximum per-episode noise level (OGBench ``--noise``, default 0.1).
        p_random_action: probability of a uniform random action (OGBench noisy datasets: 0.1).
        episode_steps: episode length (OGBench: 1001).
        grasp_radius: phase rule radius in metres (:func:`phase_labels`).
        max_gap: contact drop-outs of at most this many steps are filled (:func:`fill_phase_gaps`).
        cache: store/reuse the arrays with :func:`actlib.data.cached_dataset` (name ``"cube"``).
        cache_root: cache folder (default ``$ACTLIB_CACHE/datasets``).

    Returns:
        :class:`CubeData`. ``info["steps_per_second"]`` is that of the collection that built the
        arrays (a cache hit reports the stored rate).
    """
    _domain(env_name)
    checks.positive_int("n_steps", n_steps)
    checks.positive_int("episode_steps", episode_steps)
    checks.integer("seed", seed, wrong_type=TypeError)
    checks.non_negative("action_noise", action_noise)
    checks.probability("p_random_action", p_random_action)
    checks.positive("grasp_radius", grasp_radius)  # the phase rule runs after the simulation
    checks.integer("max_gap", max_gap, minimum=0)
    kwargs = dict(seed=int(seed), action_noise=float(action_noise), p_random_action=float(p_random_action),
                  episode_steps=int(episode_steps), grasp_radius=float(grasp_radius), max_gap=int(max_gap))
    if not cache:
        return collect_cube_uncached(env_name, int(n_steps), **kwargs)
    config = dict(format=_FORMAT, env_name=env_name, n_steps=int(n_steps), mixing_seed=MIXING_SEEDS[env_name],
                  **kwargs)
    built: dict[str, CubeData] = {}

    def build() -> dict[str, np.ndarray]:
        built["data"] = collect_cube_uncached(env_name, int(n_steps), **kwargs)
        arrays = built["data"].arrays()
        arrays["seconds"] = np.asarray(built["data"].info["seconds"], np.float64)
        return arrays

    arrays = cached_dataset("cube", config, build, root=cache_root)
    if "data" in built:
        return built["data"]
    _, n_cubes, _ = _domain(env_name)
    seconds = float(arrays.pop("seconds"))
    return CubeData(env_name=env_name, **{f: arrays[f] for f in _ARRAY_FIELDS}, phase_names=phase_names(n_cubes),
                    factor_blocks=factor_blocks(n_cubes),
                    info={"config": dict(config), "seconds": seconds, "steps_per_second": int(n_steps) / seconds,
                          "cached": True})


# ---------------------------------------------------------------------------------------------
# The one-step trap (Chapter 6 opening, §6.1 "Delayed effects and multi-time models")

#: Mean per-axis std (m) of the oracle's position noise for one step: the action noise std is
#: ``xi ~ U(0, 0.1)`` per axis (mean 0.05) and a unit action moves the effector by 5 cm.
ORACLE_POSITION_NOISE = 0.05 * 0.05


class DisplacementSNR(NamedTuple):
    """Result of :func:`displacement_snr`; block ``b``, segment length ``kappas[k]``.

    Attributes:
        kappas: int ``[n_k]``.
        blocks: block names (rows).
        snr: float ``[n_blocks, n_k]`` the signal-to-noise ratio defined in :func:`displacement_snr`.
        mean_displacement: float ``[n_blocks, n_k]`` ``E ||s^b_{t+kappa} - s^b_t||`` in metres.
        moved_fraction: float ``[n_blocks, n_k]`` share of segments whose block displacement exceeds
            the noise floor ``noise_std * c_d``.
        noise_std: the per-axis noise std used (m).
    """

    kappas: np.ndarray
    blocks: tuple[str, ...]
    snr: np.ndarray
    mean_displacement: np.ndarray
    moved_fraction: np.ndarray
    noise_std: float


def _chi_mean(d: int) -> float:
    """``E ||e||`` for ``e ~ N(0, I_d)``: ``sqrt(2) Gamma((d + 1) / 2) / Gamma(d / 2)``."""
    return math.sqrt(2.0) * math.exp(math.lgamma((d + 1) / 2) - math.lgamma(d / 2))


def displacement_snr(data: CubeData, kappas: Iterable[int] = (1, 2, 5, 10, 20, 50, 100), *,
                     noise_std: float = ORACLE_POSITION_NOISE) -> DisplacementSNR:
    """Per-block displacement signal-to-noise as the segment length grows (the one-step trap).

    For block ``b`` (``d_b`` columns of ``state``) and length ``kappa``, over all segments of
    :func:`segments`,

        SNR_b(kappa) = E_t ||s^b_{t+kappa} - s^b_t|| / (sigma * c_{d_b}),
        c_d = E ||e - e'|| / sigma = sqrt(2) * E ||N(0, I_d)|| = 2 Gamma((d+1)/2) / Gamma(d/2),

    i.e. the mean displacement of the block over ``kappa`` steps divided by the mean norm of the
    difference of two independent measurement errors ``N(0, sigma^2 I_{d_b})`` (what a block that did
    not move would show if each state were read with that noise). ``SNR < 1``: the block's motion is
    below the noise floor on average. The default ``sigma`` is :data:`ORACLE_POSITION_NOISE` (2.5
    mm, the oracle's mean per-step position noise), so the floor is the jitter the collection's
    own action noise puts on the effector in one step. The ratio of two blocks' SNR does not
    depend on ``sigma``.

    Args:
        data: a :class:`CubeData`.
        kappas: segment lengths (each ``>= 1``).
        noise_std: ``sigma`` in metres (> 0).

    Returns:
        :class:`DisplacementSNR` with rows in ``data.factor_blocks`` order.
    """
    if not isinstance(data, CubeData):
        raise TypeError(f"displacement_snr expects a CubeData; got {type(data).__name__}")
    if not float(noise_std) > 0:
        raise ValueError(f"noise_std must be > 0; got {noise_std}")
    parts = segments_by_kappa(data, kappas)
    names = tuple(data.factor_blocks)
    shape = (len(names), len(parts))
    snr, mean, moved = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    for k, seg in enumerate(parts.values()):
        delta = seg.next_state - seg.state
        for b, name in enumerate(names):
            cols = list(data.factor_blocks[name])
            norm = np.linalg.norm(delta[:, cols].astype(np.float64), axis=1)
            floor = float(noise_std) * math.sqrt(2.0) * _chi_mean(len(cols))
            mean[b, k] = norm.mean()
            snr[b, k] = mean[b, k] / floor
            moved[b, k] = float(np.mean(norm > floor))
    return DisplacementSNR(np.asarray(list(parts), np.int64), names, snr, mean, moved, float(noise_std))


def plot_one_step_trap(result: DisplacementSNR, ax=None):
    """Plot ``SNR_b(kappa)`` per block on log-log axes with the ``SNR = 1`` line; returns the axes."""
    if not isinstance(result, DisplacementSNR):
        raise TypeError(f"expected a DisplacementSNR; got {type(result).__name__}")
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 3.6))
    for b, name in enumerate(result.blocks):
        style = dict(lw=2.5, color="black") if name == "effector" else dict(lw=1.8)
        ax.plot(result.kappas, result.snr[b], marker="o", label=name, **style)
    ax.axhline(1.0, color="grey", ls="--", lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"segment length $\kappa$ (steps)")
    ax.set_ylabel(r"displacement SNR  $E\|s_{t+\kappa}-s_t\| / (\sigma c_d)$")
    ax.set_title(f"one-step trap (noise floor sigma = {result.noise_std * 1000:.1f} mm)")
    ax.legend(frameon=False)
    return ax
