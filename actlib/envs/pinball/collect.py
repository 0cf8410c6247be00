"""Option-level data for CAMP (§5.4): :func:`collect_pinball_options` runs random initiable options
in many balls at once.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from actlib import checks
from actlib.envs.options import OptionTransitions
from actlib.envs.pinball.env import Pinball
from actlib.envs.pinball.layout import FACTOR_NAMES, PinballLayout
from actlib.envs.pinball.options import (
    OPTION_NAMES,
    PinballOptionConfig,
    _option_done,
    _pid_act,
    _pid_init,
    initiation,
    option_targets,
    step_reward,
)
from actlib.envs.pinball.physics import physics_step
from actlib.envs.pinball.render import render_observations

__all__ = ["collect_pinball_options"]

def collect_pinball_options(n_options_executed: int, *, seed: int, layout: str | PinballLayout = "pinball_simple_single",
                            episode_length: int = 32, n_envs: int = 256, obs_size: int = 32, noise_std: float = 0.05,
                            gamma: float = 0.99, options: PinballOptionConfig | None = None, max_speed: float = 2.0,
                            thrust_cost: float = 5.0, step_cost: float = 0.0, cache: bool = False,
                            cache_root: str | os.PathLike | None = None) -> OptionTransitions:
    """Collect ``n_options_executed`` option transitions with a random executable option at each decision.

    ``n_envs`` episodes run side by side, each for ``episode_length`` decisions from an exploring
    start (uniform free position, zero velocity). At each decision the option is drawn uniformly among
    those whose initiation set contains the current state; an episode with no executable option ends
    early. Options of different slots start and stop asynchronously (one vectorised physics call per
    low-level step). No goal is set, so the reward is the option cost ``r^γ``.

    Args:
        n_options_executed: number of rows ``N``.
        seed: every random draw (starts, option choices, pixel noise) comes from it.
        cache: store/load the arrays with :func:`actlib.data.cached_dataset` (key: all arguments).

    Returns:
        :class:`OptionTransitions`, episode-major (rows sorted by episode, then time); within an
        episode ``next_obs[t] == obs[t + 1]`` (same noisy image).
    """
    n = checks.positive_int("n_options_executed", n_options_executed)
    checks.integer("seed", seed)
    if options is not None and not isinstance(options, PinballOptionConfig):
        raise TypeError(f"options must be a PinballOptionConfig; got {type(options).__name__}")
    config = options if options is not None else PinballOptionConfig()
    kwargs = dict(layout=layout, episode_length=episode_length, n_envs=n_envs, obs_size=obs_size, noise_std=noise_std,
                  gamma=gamma, options=config, max_speed=max_speed, thrust_cost=thrust_cost, step_cost=step_cost)
    if cache:
        from actlib.data import cached_dataset

        if not isinstance(layout, str):
            raise ValueError("cache=True needs the layout given by name")
        key = {"n": n, "seed": int(seed), **{k: v for k, v in kwargs.items() if k != "options"},
               "options": dataclasses.asdict(config)}
        arrays = cached_dataset("pinball_options", key, lambda: _collect(n, int(seed), **kwargs).to_arrays(),
                                root=cache_root)
        return OptionTransitions.from_arrays(arrays)
    return _collect(n, int(seed), **kwargs)


def _collect(n: int, seed: int, *, layout, episode_length: int, n_envs: int, obs_size: int, noise_std: float,
             gamma: float, options: PinballOptionConfig, max_speed: float, thrust_cost: float,
             step_cost: float) -> OptionTransitions:
    env = Pinball(layout, obs_size=obs_size, noise_std=noise_std, options=options, max_speed=max_speed,
                  thrust_cost=thrust_cost, step_cost=step_cost, gamma=gamma)
    lay, cfg = env.layout, options
    length = checks.positive_int("episode_length", episode_length)
    m = min(checks.positive_int("n_envs", n_envs), -(-n // length))
    # per row: obs and next_obs (float32 [obs_size, obs_size]) and the rest (under 128 bytes), held
    # three times (the rows, their concatenation, the episode-major copy)
    checks.allocation(f"n_options_executed={n} with obs_size={obs_size}", 3 * n * (8 * obs_size**2 + 128),
                      what="the collected rows, about 3 * (8 * obs_size**2 + 128) bytes each")
    rng = np.random.default_rng(seed)

    def render(s):
        return render_observations(rng, lay, s, size=obs_size, noise_std=noise_std, ball_min_px=env.ball_min_px)

    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "next_obs", "state", "next_state", "option", "reward",
                                                          "duration", "initiation", "next_initiation", "success",
                                                          "episode", "t")}
    state = env.sample_free_states(rng, m)
    obs = render(state)
    init = initiation(lay, state, cfg)
    episode = np.arange(m)
    t_in_episode = np.zeros(m, np.int64)
    next_episode = m
    option = np.empty(m, np.int64)
    targets = np.empty((m, 2))
    pid = _pid_init(np.zeros((m, 2)))
    start_state, start_obs, start_init = state.copy(), obs.copy(), init.copy()
    reward, discount, duration = np.zeros(m), np.ones(m), np.zeros(m, np.int64)
    n_rows = 0

    def choose(idx):
        """Start a new option in slots ``idx`` (their current state is the decision state)."""
        probs = init[idx] / init[idx].sum(axis=1, keepdims=True)
        u = rng.uniform(size=(len(idx), 1))
        option[idx] = np.minimum((u > np.cumsum(probs, axis=1)).sum(axis=1), len(OPTION_NAMES) - 1)
        targets[idx] = option_targets(state[idx], option[idx], cfg)
        for f, v in zip(pid._fields, _pid_init(targets[idx]), strict=True):
            getattr(pid, f)[idx] = v
        start_state[idx], start_obs[idx], start_init[idx] = state[idx], obs[idx], init[idx]
        reward[idx], discount[idx], duration[idx] = 0.0, 1.0, 0

    def restart(idx):
        nonlocal next_episode
        fresh = env.sample_free_states(rng, len(idx))
        state[idx] = fresh
        obs[idx] = render(fresh)
        init[idx] = initiation(lay, fresh, cfg)
        episode[idx] = next_episode + np.arange(len(idx))
        next_episode += len(idx)
        t_in_episode[idx] = 0

    choose(np.arange(m))
    while n_rows < n:
        action, pid_new = _pid_act(pid, state, cfg)
        pid = pid_new
        nxt, _ = physics_step(lay, state, action, max_speed=max_speed)
        reward += discount * step_reward(action, thrust_cost=thrust_cost, step_cost=step_cost)
        discount *= gamma
        duration += 1
        state = nxt
        success = _option_done(state, targets, cfg)
        ended = np.flatnonzero(success | (duration >= cfg.max_steps))
        if not ended.size:
            continue
        obs[ended] = render(state[ended])
        init[ended] = initiation(lay, state[ended], cfg)
        for key, value in (("obs", start_obs[ended]), ("next_obs", obs[ended]), ("state", start_state[ended]),
                           ("next_state", state[ended]), ("option", option[ended]), ("reward", reward[ended]),
                           ("duration", duration[ended]), ("initiation", start_init[ended]),
                           ("next_initiation", init[ended]), ("success", success[ended]),
                           ("episode", episode[ended]), ("t", t_in_episode[ended])):
            rows[key].append(value.copy())
        n_rows += len(ended)
        t_in_episode[ended] += 1
        finished = ended[(t_in_episode[ended] >= length) | ~init[ended].any(axis=1)]
        if finished.size:
            restart(finished)
            stuck = finished[~init[finished].any(axis=1)]
            assert not stuck.size  # sample_free_states guarantees an executable option
        choose(ended)
    cols = {k: np.concatenate(v) for k, v in rows.items()}
    order = np.lexsort((cols["t"], cols["episode"]))[:n]
    _, episode_index = np.unique(cols["episode"][order], return_inverse=True)
    return OptionTransitions(
        obs=cols["obs"][order], next_obs=cols["next_obs"][order],
        state=cols["state"][order].astype(np.float32), next_state=cols["next_state"][order].astype(np.float32),
        option=cols["option"][order].astype(np.int32), reward=cols["reward"][order].astype(np.float32),
        duration=cols["duration"][order].astype(np.int32), initiation=cols["initiation"][order],
        next_initiation=cols["next_initiation"][order], success=cols["success"][order],
        episode=episode_index.astype(np.int32), gamma=float(gamma), factor_names=FACTOR_NAMES,
        option_names=OPTION_NAMES)
