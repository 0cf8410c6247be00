"""The registry of environments: names -> classes, what each says about itself, and :func:`make`.

:func:`register` adds one (``book/how_to_use.md``, "Adding an environment"). The book's own
environments are also registered with Gymnasium (:data:`GYM_IDS`). Nothing here collects data:
:mod:`actlib.envs.collect` builds on this module, never the other way round.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import gymnasium as gym

from actlib.envs._base import BatchEnv
from actlib.envs.doorkey import DoorKey
from actlib.envs.fourrooms import FourRooms
from actlib.envs.grid2d import Grid2D
from actlib.envs.lamp import Lamp
from actlib.envs.taxi import Taxi
from actlib.envs.toy_dbn import ENV_CLASSES as _DBN_CLASSES

__all__ = ["ENV_NAMES", "DBN_ENV_NAMES", "ALL_ENV_NAMES", "GYM_IDS", "EnvSpec", "describe", "register", "make"]

_REGISTRY: dict[str, type[BatchEnv]] = {
    "lamp": Lamp,
    "grid2d": Grid2D,
    "taxi": Taxi,
    "fourrooms": FourRooms,
    "doorkey": DoorKey,
}
ENV_NAMES: tuple[str, ...] = tuple(_REGISTRY)  # the image environments (Chapter 3)
DBN_ENV_NAMES: tuple[str, ...] = tuple(_DBN_CLASSES)  # the toy DBN domains (Chapter 4)
_REGISTRY.update(_DBN_CLASSES)
ALL_ENV_NAMES: tuple[str, ...] = tuple(_REGISTRY)
GYM_IDS: dict[str, str] = {name: f"actlib/{cls.__name__}-v0" for name, cls in _REGISTRY.items()}


class EnvSpec(NamedTuple):
    """What an environment says about itself (:func:`describe`): its factors and its actions."""

    name: str
    factor_names: tuple[str, ...]
    action_names: tuple[str, ...]

    @property
    def n_factors(self) -> int:
        """K, the number of ground-truth factors (also the latent size of Chapter 3's runs)."""
        return len(self.factor_names)

    @property
    def n_actions(self) -> int:
        """|A|, with action 0 the no-op."""
        return len(self.action_names)


def _registered(name: str) -> type[BatchEnv]:
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise KeyError(f"unknown environment {name!r}; known environments: {', '.join(_REGISTRY)}") from None


def describe(name: str) -> EnvSpec:
    """The factors and actions of the environment ``name``, read from its class (nothing is built).

    Raises:
        KeyError: for an unknown name (the message lists the known ones).
    """
    cls = _registered(name)
    return EnvSpec(name, tuple(cls.factor_names), tuple(cls.action_names))


def register(name: str, cls: type[BatchEnv]) -> None:
    """Add the environment class ``cls`` under ``name``: :func:`make`, :func:`collect`,
    :func:`describe` and Chapter 3's runs (``make_cell(name, method)``) then accept it.
    (:data:`ALL_ENV_NAMES` stays the book's own environments; Gymnasium's registry is not touched.)

    Raises:
        ValueError: ``name`` is taken, or ``cls`` names no factors or actions.
        TypeError: ``cls`` is not a :class:`BatchEnv` subclass.
    """
    if not isinstance(cls, type) or not issubclass(cls, BatchEnv):
        raise TypeError(f"cls must be a subclass of actlib.envs.BatchEnv; got {cls!r}")
    if not isinstance(name, str) or not name or name in _REGISTRY:
        raise ValueError(f"name must be a new environment name; {name!r} is empty or taken")
    if not cls.factor_names or not cls.action_names:
        raise ValueError(f"{cls.__name__} must set the class attributes factor_names and action_names")
    _REGISTRY[name] = cls


def make(name: str, **kwargs: Any) -> BatchEnv:
    """Build the environment ``name`` (one of :data:`ALL_ENV_NAMES`) with constructor ``kwargs``.

    Raises:
        KeyError: for an unknown name (the message lists the known ones).
    """
    return _registered(name)(**kwargs)


for _name, _cls in _REGISTRY.items():
    if GYM_IDS[_name] not in gym.registry:
        gym.register(GYM_IDS[_name], entry_point=f"{_cls.__module__}:{_cls.__name__}")
