"""The option-level data types of the environments (thesis Chapter 5, §5.3–§5.4, Algorithm 3).

Datasets of *option* transitions for abstract-model learning:

An option transition is the semi-MDP tuple of §5.3.1: starting in ground state ``s_t`` with
observation ``x_t``, option ``o_t`` runs for ``κ_t ≥ 1`` low-level steps and ends in ``s_{t+κ}``
(observation ``x_{t+κ}``), collecting the discounted return ``r^γ_t = Σ_{i<κ} γ^i r_{t+i}`` of the
ground environment's per-step reward. Each row also records the initiation sets ``I(s_t)`` and
``I(s_{t+κ})`` of every option (what the CAMP initiation classifier is trained on) and whether the
option reached its target before its time limit.

:class:`OptionTransitions` is the one container the Pinball (:mod:`actlib.envs.pinball`) and
Antmaze (:mod:`actlib.envs.antmaze`) collectors return; :meth:`OptionTransitions.to_arrays` and
:meth:`OptionTransitions.from_arrays` round-trip it through :func:`actlib.data.cached_dataset`
(a plain ``.npz``, no pickles: names are stored as unicode arrays).

:class:`BatchStep` is what a *batch option environment* (``B`` option-level episodes side by side,
e.g. :class:`actlib.envs.pinball.PinballOptionBatch`) returns from ``step``: arrays ``[B, ...]``
that :func:`actlib.ddqn.train_ddqn` consumes (``actlib.ddqn`` re-exports it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from actlib import checks

__all__ = ["BatchStep", "OptionTransitions"]

_ARRAY_FIELDS = ("obs", "next_obs", "state", "next_state", "option", "reward", "duration",
                 "initiation", "next_initiation", "success", "episode")
_DTYPES = {"obs": np.float32, "next_obs": np.float32, "state": np.float32, "next_state": np.float32,
           "option": np.int32, "reward": np.float32, "duration": np.int32, "initiation": np.bool_,
           "next_initiation": np.bool_, "success": np.bool_, "episode": np.int32}
_META_FIELDS = ("gamma", "factor_names", "option_names")


@dataclasses.dataclass(frozen=True)
class OptionTransitions:
    """``N`` option transitions ``(x_t, o_t, r^γ_t, κ_t, x_{t+κ})`` with ground truth (§5.3.1).

    Attributes:
        obs, next_obs: ``float32 [N, *obs_shape]`` observations before / after the option
            (Pinball: noisy grayscale pixels ``[N, H, W]`` in [0, 1]; Antmaze: ``[N, 29]``).
        state, next_state: ``float32 [N, d_s]`` ground-truth states named by ``factor_names``.
        option: ``int32 [N]`` option index ``o_t`` in ``[0, n_options)``.
        reward: ``float32 [N]`` discounted option return ``r^γ_t = Σ_{i<κ_t} γ^i r_{t+i}``.
        duration: ``int32 [N]`` option duration ``κ_t ≥ 1`` in low-level steps.
        initiation, next_initiation: ``bool [N, n_options]`` initiation sets ``I(s_t)``,
            ``I(s_{t+κ})``.
        success: ``bool [N]`` whether the option reached its target before its time limit.
        episode: ``int32 [N]`` episode index of each row.
        gamma: the discount used for ``reward`` (and by the planner for ``γ^κ``).
        factor_names: names of the ``d_s`` state coordinates.
        option_names: names of the ``n_options`` options.

    Raises:
        ValueError: on a wrong dtype or rank, unequal leading dimensions, ``N = 0``, NaN/Inf,
            ``duration < 1``, an option index outside ``[0, n_options)``, mismatched name
            lengths or ``gamma`` outside ``(0, 1]``.
        TypeError: when a field is not a numpy array or a name is not a string.
    """

    obs: np.ndarray
    next_obs: np.ndarray
    state: np.ndarray
    next_state: np.ndarray
    option: np.ndarray
    reward: np.ndarray
    duration: np.ndarray
    initiation: np.ndarray
    next_initiation: np.ndarray
    success: np.ndarray
    episode: np.ndarray
    gamma: float
    factor_names: tuple[str, ...]
    option_names: tuple[str, ...]

    def __post_init__(self):
        for name in _ARRAY_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, np.ndarray):
                raise TypeError(f"OptionTransitions.{name} must be a numpy array; got {type(value).__name__}")
            if value.dtype != _DTYPES[name]:
                raise ValueError(f"OptionTransitions.{name} must have dtype {np.dtype(_DTYPES[name])}; "
                                 f"got {value.dtype}")
            if value.ndim == 0:
                raise ValueError(f"OptionTransitions.{name} needs a leading sample axis; got a scalar")
        for name in ("factor_names", "option_names"):
            names = getattr(self, name)
            if not isinstance(names, tuple) or not all(isinstance(s, str) for s in names) or not names:
                raise TypeError(f"OptionTransitions.{name} must be a non-empty tuple of str; got {names!r}")
        gamma = self.gamma
        gamma = checks.real("OptionTransitions.gamma", gamma, low=0.0, high=1.0, low_open=True)
        object.__setattr__(self, "gamma", gamma)
        lengths = {name: getattr(self, name).shape[0] for name in _ARRAY_FIELDS}
        if len(set(lengths.values())) != 1:
            raise ValueError(f"OptionTransitions fields must share the leading dimension N; got {lengths}")
        n = lengths["obs"]
        if n == 0:
            raise ValueError("OptionTransitions is empty (N = 0): expected at least one transition")
        if self.obs.shape != self.next_obs.shape:
            raise ValueError(f"obs and next_obs must have the same shape; got {self.obs.shape} and "
                             f"{self.next_obs.shape}")
        d_s, k = len(self.factor_names), len(self.option_names)
        for name in ("state", "next_state"):
            if getattr(self, name).shape != (n, d_s):
                raise ValueError(f"{name} must be [N, d_s] = {(n, d_s)} (d_s = len(factor_names)); "
                                 f"got {getattr(self, name).shape}")
        for name in ("option", "reward", "duration", "success", "episode"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} must be [N] = {(n,)}; got {getattr(self, name).shape}")
        for name in ("initiation", "next_initiation"):
            if getattr(self, name).shape != (n, k):
                raise ValueError(f"{name} must be [N, n_options] = {(n, k)}; got {getattr(self, name).shape}")
        for name in ("obs", "next_obs", "state", "next_state", "reward"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"OptionTransitions.{name} contains NaN or Inf values")
        if self.duration.min() < 1:
            raise ValueError(f"duration (kappa) must be >= 1; got minimum {int(self.duration.min())}")
        if self.option.min() < 0 or self.option.max() >= k:
            raise ValueError(f"option indices must lie in [0, n_options = {k}); got values in "
                             f"[{int(self.option.min())}, {int(self.option.max())}]")
        if self.episode.min() < 0:
            raise ValueError(f"episode indices must be >= 0; got minimum {int(self.episode.min())}")

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    @property
    def n_options(self) -> int:
        return len(self.option_names)

    @property
    def obs_shape(self) -> tuple[int, ...]:
        return tuple(self.obs.shape[1:])

    def take(self, indices: Any) -> OptionTransitions:
        """The rows at ``indices`` (integer array, slice or boolean mask ``[N]``)."""
        if isinstance(indices, np.ndarray) and indices.dtype == np.bool_ and indices.shape != (len(self),):
            raise ValueError(f"a boolean mask must have shape ({len(self)},); got {indices.shape}")
        if np.ndim(indices) == 0 and not isinstance(indices, slice):
            raise ValueError(f"take() needs an index array, slice or mask; got the scalar {indices!r}")
        return dataclasses.replace(self, **{name: getattr(self, name)[indices] for name in _ARRAY_FIELDS})

    def to_arrays(self) -> dict[str, np.ndarray]:
        """All fields as numpy arrays (names as unicode arrays, ``gamma`` 0-d) for ``.npz``."""
        arrays = {name: getattr(self, name) for name in _ARRAY_FIELDS}
        arrays["gamma"] = np.asarray(self.gamma, dtype=np.float64)
        arrays["factor_names"] = np.asarray(self.factor_names, dtype=str)
        arrays["option_names"] = np.asarray(self.option_names, dtype=str)
        return arrays

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> OptionTransitions:
        """Inverse of :meth:`to_arrays` (e.g. on what :func:`actlib.data.cached_dataset` returns)."""
        expected = set(_ARRAY_FIELDS + _META_FIELDS)
        missing, unknown = sorted(expected - set(arrays)), sorted(set(arrays) - expected)
        if missing or unknown:
            raise KeyError(f"OptionTransitions arrays: missing {missing}, unknown {unknown}; "
                           f"expected exactly {sorted(expected)}")
        return cls(**{name: np.asarray(arrays[name]) for name in _ARRAY_FIELDS},
                   gamma=float(np.asarray(arrays["gamma"])),
                   factor_names=tuple(str(s) for s in np.asarray(arrays["factor_names"]).ravel()),
                   option_names=tuple(str(s) for s in np.asarray(arrays["option_names"]).ravel()))


class BatchStep(NamedTuple):
    """What a batch option environment's ``step`` returns (``B`` parallel episodes).

    ``next_obs``/``next_mask`` are the states the options ended in (what the replay buffer stores);
    ``obs``/``mask`` are where the next decision is taken: the same, except for episodes that just
    ended, which were reset.
    """

    next_obs: np.ndarray
    reward: np.ndarray
    duration: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    next_mask: np.ndarray
    obs: np.ndarray
    mask: np.ndarray
