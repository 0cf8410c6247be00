"""Environments with ground-truth factors (Gymnasium API) and seeded vectorised data collectors.

Environments (thesis Chapter 3; each module's docstring lists its factors, actions, observation
layout and noise):

* ``"lamp"``: the two-switch desk lamp of the chapter's opening (:class:`Lamp`, K = 2);
* ``"grid2d"``: the noisy visual gridworld of §3.3 after Allen et al. 2021 (:class:`Grid2D`, K = 2);
* ``"taxi"``: visual Taxi as in Fig. 3.3 (:class:`Taxi`, K = 6);
* ``"fourrooms"``: Minigrid FourRooms with agent-relative moves (:class:`FourRooms`, K = 3);
* ``"doorkey"``: Minigrid DoorKey (:class:`DoorKey`, K = 7).

Toy DBN domains (thesis Chapter 4, §4.6.2; :mod:`actlib.envs.toy_dbn`, K = 4 continuous factors,
observations ``float32 [16]`` from a random MLP mixing of the state, episodes of 50 steps):

* ``"dbn_diagonal"``, ``"dbn_lower_triangular"``, ``"dbn_coupled_actions"``, ``"dbn_dense_dag"``,
  ``"dbn_two_cycle"`` (:class:`DBNDiagonal`, :class:`DBNLowerTriangular`,
  :class:`DBNCoupledActions`, :class:`DBNDenseDAG`, :class:`DBNTwoCycle`).

Option domains (thesis Chapter 5, CAMP): :mod:`actlib.envs.pinball` (Konidaris & Barto Pinball,
continuous velocity impulses, 32×32 noisy pixels, 4 PID position options with capsule initiation
sets; :class:`Pinball`, :class:`PinballOptionEnv`) and :mod:`actlib.envs.antmaze` (OGBench
antmaze-medium driven by 8 TD3 compass options; :class:`AntmazeOptionEnv`). Their collectors
(:func:`collect_pinball_options`, :func:`collect_antmaze_options`) return
:class:`OptionTransitions` (s, o, r^γ, s', κ, I).

Cube manipulation domains (thesis Chapter 6, §6.7; :mod:`actlib.envs.cube`): OGBench's
``"cube-double"`` and ``"cube-triple"`` built locally, driven by OGBench's own noisy oracle, with a
per-step phase label (free motion, grasping cube i), effector and cube blocks as ground truth and
MLP-mixed observations: :func:`collect_cube` returns :class:`CubeData`, :func:`segments` the
multi-step segments, :func:`displacement_snr` the one-step trap. They are collected, not stepped
through :func:`make`.

:data:`ENV_NAMES` lists the image environments, :data:`DBN_ENV_NAMES` the toy DBN domains and
:data:`ALL_ENV_NAMES` both; :func:`make` and :func:`collect` accept every name, and
:func:`describe` says what an environment's factors and actions are without building it.
:func:`register` adds one (``book/how_to_use.md``, "Adding an environment", has a worked example).

Shared conventions: ``Discrete`` actions with ``a0 = 0`` the no-op; observations ``uint8``
channels-last ``[H, W, C]`` (the toy DBN domains: ``float32 [16]``); ``info["state"]`` is the
``float32 [K]`` factor vector named by the class attribute ``factor_names`` (``action_names`` names the actions); ``render()`` with
``render_mode="rgb_array"`` returns a large noise-free RGB picture.

Usage::

    from actlib.envs import make, collect
    env = make("taxi", render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    data = collect("grid2d", 50_000, seed=0)      # actlib.data.Transitions

The environments are also registered with Gymnasium as ``actlib/Lamp-v0``, ``actlib/Grid2D-v0``,
``actlib/Taxi-v0``, ``actlib/FourRooms-v0``, ``actlib/DoorKey-v0``, ``actlib/DBNDiagonal-v0``,
``actlib/DBNLowerTriangular-v0``, ``actlib/DBNCoupledActions-v0``, ``actlib/DBNDenseDAG-v0`` and
``actlib/DBNTwoCycle-v0`` (:data:`GYM_IDS` maps names to ids).
"""

from __future__ import annotations

from actlib.envs._base import BatchEnv
from actlib.envs.antmaze import AntmazeOptionEnv, collect_antmaze_options
from actlib.envs.collect import collect, collect_domain
from actlib.envs.cube import (
    CUBE_ENVS,
    CubeData,
    Segments,
    collect_cube,
    concat_segments,
    displacement_snr,
    phase_labels,
    segments,
    segments_by_kappa,
)
from actlib.envs.doorkey import DoorKey
from actlib.envs.fourrooms import FourRooms
from actlib.envs.grid2d import Grid2D
from actlib.envs.lamp import Lamp
from actlib.envs.options import OptionTransitions
from actlib.envs.pinball import Pinball, PinballOptionEnv, collect_pinball_options, make_pinball
from actlib.envs.registry import (
    ALL_ENV_NAMES,
    DBN_ENV_NAMES,
    ENV_NAMES,
    GYM_IDS,
    EnvSpec,
    describe,
    make,
    register,
)
from actlib.envs.taxi import Taxi
from actlib.envs.toy_dbn import (
    DBNCoupledActions,
    DBNDenseDAG,
    DBNDiagonal,
    DBNLowerTriangular,
    DBNTwoCycle,
)

__all__ = ["ENV_NAMES", "DBN_ENV_NAMES", "ALL_ENV_NAMES", "GYM_IDS", "EnvSpec", "describe", "register", "make",
           "collect", "collect_domain", "BatchEnv",
           "Lamp", "Grid2D", "Taxi", "FourRooms", "DoorKey", "DBNDiagonal", "DBNLowerTriangular",
           "DBNCoupledActions", "DBNDenseDAG", "DBNTwoCycle", "CUBE_ENVS", "CubeData", "Segments",
           "collect_cube", "concat_segments", "displacement_snr", "phase_labels", "segments",
           "segments_by_kappa", "OptionTransitions", "Pinball", "PinballOptionEnv", "make_pinball",
           "collect_pinball_options", "AntmazeOptionEnv", "collect_antmaze_options"]
