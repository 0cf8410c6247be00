"""Pinball (Konidaris & Barto 2009) with continuous actions, pixel observations and PID options (thesis §5.4).

Physics, exactly as published (K&B 2009; the rlpy port and rafarodsa/abs-mdp), vectorised over a
batch of ``n`` balls. State ``s = (x, y, vx, vy)``, positions in the unit square. One step with
action ``a = (Δvx, Δvy)``:

1. ``a`` is clipped to ``[-1, 1]^2`` (abs-mdp's ``MAX_ACC``) and added as an impulse
   ``v ← clip(v + a / 5, -v_max, v_max)`` with ``v_max = 2`` (rlpy's clip);
2. 20 sub-steps, each moving the ball by ``v · r / 20`` (``r`` the ball radius) and then testing
   every polygon edge: an edge is *hit* when its closest point lies within ``r`` of the ball centre
   and the ball moves towards it (angle between ``v`` and the centre-to-edge vector at most
   ``π / 1.99``). One obstacle hit on one edge reflects ``v`` about that edge's line
   (``v ← 2 (v·ê) ê − v``; K&B's angle formula reduces to this, see the tests); one obstacle hit on
   two or more edges (a corner) or two or more obstacles negate ``v``. After a single-obstacle
   bounce on the last sub-step the ball moves once more. If the ball enters the goal disk the step
   ends at once (no drag);
3. drag ``v ← 0.995 v``, and a ball that left the unit square is put back at 0.05 / 0.95.

The thesis (§5.4) states velocities in ``[-1, 1]^2``; the published code clips at ±2, which we keep
(``max_speed``). Actions are continuous ``Δ(vx, vy) ∈ [-1, 1]^2`` as in §5.4's variant.

Reward (abs-mdp's continuous variant): ``-thrust_cost · ‖a‖`` per step (default 5, ``a`` clipped)
minus ``step_cost`` (default 0; the discrete K&B domain used 1), and ``goal_reward`` (default
10 000) instead on the step the ball enters the goal disk. The abs-mdp layouts put their target
off the board on purpose: goals are set by the planner, through ``goal=(x, y, radius)`` or
``reset(options={"goal": ...})``; ``terminate_at_goal`` ends the episode there.

Observation: a ``float32 [obs_size, obs_size]`` grayscale top view in [0, 1] (free space 0,
obstacles 0.5, the ball 1.0 drawn anti-aliased with a radius of at least ``ball_min_px`` pixels),
plus Gaussian pixel noise ``noise_std``, clipped to [0, 1]. Rows are ``y`` (row 0 is ``y = 0``, as
in the pygame view) and columns ``x``. ``render()`` gives a noise-free RGB ``uint8`` picture of
``render_size`` pixels with the goal disk.

Options (§5.3–§5.4; :class:`PinballOptionConfig`): four PID position controllers moving the ball by
``step`` along ``+x, -x, +y, -y`` (abs-mdp's ``create_position_options``: step 1/15, gains
``kp_pos = 100, ki_pos = 1, kp_vel = 5, ki_vel = 0.01``, output clipped to ±0.99). An option
started at ``s0`` targets ``p* = s0[:2] + step · d`` and terminates when ``‖p − p*‖ ≤ tolerance``
(default ``step / 4``, the width abs-mdp used for its Gaussian termination probability; here the
test is deterministic) and, if ``velocity_tolerance`` is set, ``‖v‖ ≤ velocity_tolerance``; it is
cut off after ``max_steps`` steps (a failure). Its initiation set is geometric: the option can start
at ``s`` iff the capsule swept by the ball from ``p`` to ``p*`` (the segment with radius ``r``) meets
no obstacle (:func:`capsule_free`, exact segment–polygon distance, walls included).

Usage::

    from actlib.envs.pinball import make_pinball, collect_pinball_options
    env = make_pinball(layout="pinball_simple_single", render_mode="rgb_array")
    obs, info = env.reset(seed=0)                       # info["state"] = (x, y, vx, vy)
    obs, r_gamma, terminated, truncated, info = env.execute_option(0)   # run option "+x"
    data = collect_pinball_options(4000, seed=0)        # OptionTransitions

The package, one job per module: :mod:`~actlib.envs.pinball.layout` (the ``.cfg`` layouts),
:mod:`~actlib.envs.pinball.geometry`, :mod:`~actlib.envs.pinball.physics`,
:mod:`~actlib.envs.pinball.render`, :mod:`~actlib.envs.pinball.options`,
:mod:`~actlib.envs.pinball.env` (the Gymnasium environments) and
:mod:`~actlib.envs.pinball.collect` (option data); every public name is importable from here.
"""

from __future__ import annotations

from actlib.envs.pinball.collect import collect_pinball_options
from actlib.envs.pinball.env import Pinball, PinballOptionBatch, PinballOptionEnv, make_pinball
from actlib.envs.pinball.geometry import (
    capsule_free,
    free_positions,
    point_in_obstacle,
    segment_polygon_distance,
)
from actlib.envs.pinball.layout import (
    FACTOR_NAMES,
    LAYOUTS,
    PinballLayout,
    load_layout,
    parse_layout,
)
from actlib.envs.pinball.options import (
    OPTION_DIRECTIONS,
    OPTION_NAMES,
    PinballOptionConfig,
    initiation,
    option_targets,
    run_options,
    step_reward,
)
from actlib.envs.pinball.physics import physics_step
from actlib.envs.pinball.render import render_observations, render_picture

__all__ = [
    "PinballLayout", "parse_layout", "load_layout", "LAYOUTS", "physics_step", "step_reward",
    "capsule_free", "segment_polygon_distance", "point_in_obstacle", "free_positions",
    "render_observations", "render_picture", "PinballOptionConfig", "initiation",
    "option_targets", "run_options", "Pinball", "PinballOptionEnv", "PinballOptionBatch",
    "make_pinball", "collect_pinball_options", "FACTOR_NAMES", "OPTION_NAMES",
    "OPTION_DIRECTIONS",
]
