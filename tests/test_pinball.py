"""Tests of actlib.envs.pinball: K&B physics (closed forms and a scalar reference), geometry, options, collector."""

import functools
import urllib.error
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from actlib.envs import pinball as pb
from actlib.envs.options import OptionTransitions
from actlib.envs.pinball import geometry as pinball_geometry
from actlib.envs.pinball import options as pinball_options


@functools.cache
def _layout(name: str) -> pb.PinballLayout:
    """Layouts load inside the tests that use them, so a missing file fails those tests only."""
    return pb.load_layout(name)


# -- a scalar transcription of the published step (rlpy / abs-mdp PinballModel.take_action) ------
def _angle(v1, v2):
    d = np.arctan2(v1[0], v1[1]) - np.arctan2(v2[0], v2[1])
    return d + 2 * np.pi if d < 0 else d


def _kb_effect(p0, p1, v):
    """K&B's collision_effect for one edge, with its angle arithmetic."""
    ov = p1 - p0
    if ov[0] < 0:
        ov = p0 - p1
    theta = _angle(v, ov) - np.pi
    if theta < 0:
        theta += 2 * np.pi
    theta += _angle([-1, 0], ov)
    if theta > 2 * np.pi:
        theta -= 2 * np.pi
    speed = np.linalg.norm(v)
    return np.array([speed * np.cos(theta), speed * np.sin(theta)])


def _kb_step(layout, state, action):
    pos, vel, r = np.array(state[:2], float), np.clip(np.array(state[2:], float) + np.clip(action, -1, 1) / 5, -2, 2), layout.ball_radius
    for i in range(20):
        pos = pos + vel * r / 20
        hits = []
        for poly in layout.polygons:
            edges = []
            for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
                d = b - a
                t = min(max((pos - a) @ d / (d @ d), 0.0), 1.0)
                closest = a + t * d
                if (pos - closest) @ (pos - closest) <= r * r:
                    ang = _angle(closest - pos, vel)
                    if ang > np.pi:
                        ang = 2 * np.pi - ang
                    if not ang > np.pi / 1.99:
                        edges.append((a, b))
            if edges:
                hits.append(-vel if len(edges) > 1 else _kb_effect(edges[0][0], edges[0][1], vel))
        if len(hits) == 1:
            vel = hits[0]
            if i == 19:
                pos = pos + vel * r / 20
        elif len(hits) > 1:
            vel = -vel
    vel = vel * 0.995
    pos = np.where(pos > 1, 0.95, np.where(pos < 0, 0.05, pos))
    return np.concatenate([pos, vel])


def test_kb_angle_formula_is_mirror_reflection():
    rng = np.random.default_rng(0)
    for _ in range(200):
        p0, p1, v = rng.normal(size=(3, 2))
        e = (p1 - p0) / np.linalg.norm(p1 - p0)
        np.testing.assert_allclose(_kb_effect(p0, p1, v), 2 * (v @ e) * e - v, atol=1e-12)


def test_physics_matches_scalar_reference_with_many_collisions():
    rng = np.random.default_rng(1)
    env = pb.Pinball(_layout("pinball_hard_single"))
    states = env.sample_free_states(rng, 40, require_option=False)
    states[:, 2:] = rng.uniform(-2, 2, (40, 2))
    actions = rng.uniform(-1.5, 1.5, (40, 2))
    bounced = np.zeros(40, bool)
    for _ in range(4):  # fast balls among many obstacles: several bounce
        ours, _ = pb.physics_step(_layout("pinball_hard_single"), states, actions)
        ref = np.stack([_kb_step(_layout("pinball_hard_single"), s, a) for s, a in zip(states, actions, strict=True)])
        np.testing.assert_allclose(ours, ref, atol=1e-10)
        free_flight = 0.995 * np.clip(states[:, 2:] + np.clip(actions, -1, 1) / 5, -2, 2)
        bounced |= ~np.isclose(ours[:, 2:], free_flight).all(axis=1)
        states = ours
    assert bounced.sum() >= 5


def test_free_flight_is_drag_closed_form():
    r = _layout("rlpy_pinball_empty").ball_radius
    s = np.array([[0.5, 0.5, 0.3, -0.2]])
    out, _ = pb.physics_step(_layout("rlpy_pinball_empty"), s, np.array([[0.5, 1.0]]))
    v1 = np.array([0.3 + 0.1, -0.2 + 0.2])
    np.testing.assert_allclose(out[0], [0.5 + v1[0] * r, 0.5 + v1[1] * r, *(0.995 * v1)], atol=1e-14)
    state = s.copy()
    for _ in range(10):
        state, _ = pb.physics_step(_layout("rlpy_pinball_empty"), state, np.zeros((1, 2)))
    geometric = (1 - 0.995**10) / (1 - 0.995)
    np.testing.assert_allclose(state[0], [0.5 + 0.3 * r * geometric, 0.5 - 0.2 * r * geometric,
                                          0.3 * 0.995**10, -0.2 * 0.995**10], atol=1e-12)


def test_reflection_off_axis_aligned_wall_closed_form():
    r = _layout("rlpy_pinball_empty").ball_radius  # the left wall's inner edge is x = 0.01
    x0, vx, vy = 0.01 + r + 0.0035, -1.0, 0.3  # no floating-point tie at the contact
    k = next(k for k in range(1, 21) if x0 + k * vx * r / 20 - r <= 0.01)  # sub-step of the bounce
    out, _ = pb.physics_step(_layout("rlpy_pinball_empty"), np.array([[x0, 0.5, vx, vy]]), np.zeros((1, 2)))
    x_expected = x0 + k * vx * r / 20 - (20 - k) * vx * r / 20
    np.testing.assert_allclose(out[0], [x_expected, 0.5 + vy * r, -vx * 0.995, vy * 0.995], atol=1e-14)


def test_corner_negates_velocity():
    box = pb.parse_layout("ball 0.02\npolygon 0.4 0.4 0.6 0.4 0.6 0.6 0.4 0.6\n", "box")
    # The ball approaches the corner (0.4, 0.4) diagonally: both edges are hit in the same sub-step.
    d = 0.02 / np.sqrt(2) + 0.0005
    out, _ = pb.physics_step(box, np.array([[0.4 - d, 0.4 - d, 0.5, 0.5]]), np.zeros((1, 2)))
    assert out[0, 2] < 0 and out[0, 3] < 0
    np.testing.assert_allclose(out[0, 2:], [-0.5 * 0.995, -0.5 * 0.995], atol=1e-14)


def test_speed_is_clipped_at_two():
    out, _ = pb.physics_step(_layout("rlpy_pinball_empty"), np.array([[0.5, 0.5, 1.95, -1.95]]), np.array([[1.0, -1.0]]))
    np.testing.assert_allclose(out[0, 2:], [2 * 0.995, -2 * 0.995])
    out, _ = pb.physics_step(_layout("rlpy_pinball_empty"), np.array([[0.5, 0.5, 0.0, 0.0]]), np.array([[7.0, -7.0]]))  # action clipped to ±1
    np.testing.assert_allclose(out[0, 2:], [0.2 * 0.995, -0.2 * 0.995])


def test_goal_reward_and_termination():
    env = pb.make_pinball("rlpy_pinball_empty", goal=(0.5 + 0.02, 0.5, 0.01))
    env.reset(seed=0, options={"state": (0.5, 0.5, 2.0, 0.0)})
    _, reward, terminated, truncated, info = env.step(np.zeros(2))
    assert reward == env.goal_reward and terminated and not truncated
    env = pb.make_pinball("rlpy_pinball_empty", thrust_cost=5.0, step_cost=1.0)
    env.reset(seed=0, options={"state": (0.5, 0.5, 0.0, 0.0)})
    _, reward, terminated, _, _ = env.step(np.array([0.6, 0.8]))
    assert reward == pytest.approx(-5.0 - 1.0) and not terminated


def test_segment_distance_matches_brute_force():
    rng = np.random.default_rng(2)
    p0 = rng.uniform(0, 1, (60, 2))
    p1 = p0 + rng.uniform(-0.1, 0.1, (60, 2))
    exact = pb.segment_polygon_distance(p0, p1, _layout("pinball_hard_single"))
    t = np.linspace(0, 1, 801)
    for i in range(60):
        pts = p0[i] + t[:, None] * (p1[i] - p0[i])
        _, d2 = pinball_geometry._point_edge_closest(pts, _layout("pinball_hard_single"))
        brute = np.where(pb.point_in_obstacle(pts, _layout("pinball_hard_single")), 0.0, np.sqrt(d2.min(axis=1))).min()
        spacing = np.linalg.norm(p1[i] - p0[i]) / 800
        assert exact[i] <= brute + 1e-12
        assert brute - exact[i] <= spacing + 1e-12
    assert (exact == 0).any() and (exact > 0.02).any()


def test_capsule_free_matches_sampled_capsule_points():
    rng = np.random.default_rng(3)
    r = _layout("pinball_hard_single").ball_radius
    p0 = pb.Pinball(_layout("pinball_hard_single")).sample_free_states(rng, 80, require_option=False)[:, :2]
    p1 = p0 + pb.OPTION_DIRECTIONS[rng.integers(0, 4, 80)] / 15
    free = pb.capsule_free(p0, p1, _layout("pinball_hard_single"))
    dist = pb.segment_polygon_distance(p0, p1, _layout("pinball_hard_single"))
    t = np.linspace(0, 1, 61)
    ang = np.linspace(0, 2 * np.pi, 49)[:-1]
    rad = np.linspace(0, r, 5)
    offsets = np.concatenate([[[0.0, 0.0]], (rad[1:, None, None] * np.stack([np.cos(ang), np.sin(ang)], -1)[None]).reshape(-1, 2)])
    checked = 0
    for i in np.flatnonzero(np.abs(dist - r) > 0.25 * r):
        pts = (p0[i] + t[:, None] * (p1[i] - p0[i]))[:, None, :] + offsets[None]
        sampled_hit = pb.point_in_obstacle(pts.reshape(-1, 2), _layout("pinball_hard_single")).any()
        assert free[i] == (not sampled_hit), (p0[i], p1[i], dist[i])
        checked += 1
    assert checked > 50 and 0.2 < free.mean() < 0.95


def test_initiation_near_a_wall():
    cfg = pb.PinballOptionConfig()
    s = np.array([[0.05, 0.5, 0.0, 0.0], [0.5, 0.97, 0.0, 0.0]])
    init = pb.initiation(_layout("rlpy_pinball_empty"), s, cfg)
    np.testing.assert_array_equal(init, [[True, False, True, True], [True, True, False, True]])  # +x -x +y -y


def test_option_reaches_target_and_time_limit():
    cfg = pb.PinballOptionConfig()
    s = np.tile([0.5, 0.5, 0.0, 0.0], (4, 1))
    out = pb.run_options(_layout("rlpy_pinball_empty"), s, np.arange(4), cfg, gamma=0.9)
    targets = pb.option_targets(s, np.arange(4), cfg)
    assert out["success"].all() and (out["duration"] < cfg.max_steps).all()
    assert np.all(np.hypot(*(out["next_state"][:, :2] - targets).T) <= cfg.tol)
    assert np.all(out["reward"] < 0)
    slow = pb.PinballOptionConfig(velocity_tolerance=0.05, max_steps=300)
    out = pb.run_options(_layout("rlpy_pinball_empty"), s, np.arange(4), slow)
    assert out["success"].all() and np.all(np.hypot(*out["next_state"][:, 2:].T) <= 0.05)
    short = pb.PinballOptionConfig(max_steps=3)
    out = pb.run_options(_layout("rlpy_pinball_empty"), s, np.arange(4), short)
    assert not out["success"].any() and (out["duration"] == 3).all()
    with pytest.raises(ValueError, match="options must lie"):
        pb.run_options(_layout("rlpy_pinball_empty"), s, np.array([0, 1, 2, 4]), cfg)


def test_execute_option_in_env_and_reward_is_discounted_sum():
    env = pb.make_pinball("rlpy_pinball_empty", gamma=0.9, noise_std=0.0)
    env.reset(seed=0, options={"state": (0.5, 0.5, 0.0, 0.0)})
    obs, r_gamma, terminated, truncated, info = env.execute_option(2)
    assert info["success"] and info["initiable"] and info["duration"] >= 1
    assert info["state"][1] == pytest.approx(0.5 + 1 / 15, abs=1 / 60)
    # The same option step by step through env.step with the library's PID gives the same return.
    env2 = pb.make_pinball("rlpy_pinball_empty", gamma=0.9, noise_std=0.0)
    env2.reset(seed=0, options={"state": (0.5, 0.5, 0.0, 0.0)})
    cfg = env2.option_config
    pid = pinball_options._pid_init(pb.option_targets(env2.state[None].astype(float), np.array([2]), cfg))
    total, k = 0.0, 0
    while True:
        a, pid = pinball_options._pid_act(pid, env2._state[None], cfg)
        _, r, *_ = env2.step(a[0])
        total += 0.9**k * r
        k += 1
        if pinball_options._option_done(env2._state[None], pid.target, cfg)[0]:
            break
    assert k == info["duration"] and total == pytest.approx(r_gamma)
    assert obs.shape == (32, 32) and obs.dtype == np.float32


def test_check_env_and_render():
    spec = gym.envs.registration.EnvSpec("PinballTest-v0", entry_point="actlib.envs.pinball:Pinball")
    env = gym.make(spec, render_mode="rgb_array").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space and info["state"].dtype == np.float32 and info["state"].shape == (4,)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (256, 256, 3)


def test_observation_shows_the_ball_where_it_is():
    s = np.array([[0.26, 0.74, 0.0, 0.0]])
    img = pb.render_observations(None, _layout("rlpy_pinball_empty"), s, size=32, noise_std=0.0)[0]
    row, col = np.unravel_index(np.argmax(img), img.shape)
    assert (row, col) == (int(0.74 * 32), int(0.26 * 32)) and img.max() == 1.0


def test_layout_errors(tmp_path, monkeypatch):
    bad = tmp_path / "bad.cfg"
    bad.write_text("ball 0.02\npolygon 0 0 1 0\n")
    with pytest.raises(ValueError, match="at least 3"):
        pb.load_layout(bad)
    bad.write_text("ball 0.02\nwall 0 0 1 0 1 1\n")
    with pytest.raises(ValueError, match="unknown keyword"):
        pb.load_layout(bad)
    bad.write_text("ball 0.02\n")
    with pytest.raises(ValueError, match="incomplete"):
        pb.load_layout(bad)
    with pytest.raises(KeyError, match="unknown Pinball layout"):
        pb.load_layout("no_such_layout")
    monkeypatch.setattr("actlib.assets.VENDORED", tmp_path / "no-vendored-copies")
    monkeypatch.setenv("ACTLIB_ASSETS", str(tmp_path))
    monkeypatch.setenv("ACTLIB_CACHE", str(tmp_path / "cache"))

    def offline(*args, **kwargs):
        raise urllib.error.URLError("offline")

    monkeypatch.setattr("urllib.request.urlopen", offline)
    with pytest.raises(FileNotFoundError, match="pinball_simple_single"):
        pb.load_layout("pinball_simple_single")
    (tmp_path / "pinball").mkdir()
    (tmp_path / "pinball" / "pinball_simple_single.cfg").write_text("ball 0.02\n")
    with pytest.raises(ValueError, match="expected 610"):
        pb.load_layout("pinball_simple_single")


def test_collector_is_deterministic_and_consistent(tmp_path):
    a = pb.collect_pinball_options(200, seed=0, n_envs=16, episode_length=8)
    b = pb.collect_pinball_options(200, seed=0, n_envs=16, episode_length=8)
    c = pb.collect_pinball_options(200, seed=1, n_envs=16, episode_length=8)
    assert isinstance(a, OptionTransitions) and len(a) == 200
    for key, value in a.to_arrays().items():
        np.testing.assert_array_equal(value, b.to_arrays()[key])
    assert not np.array_equal(a.state, c.state)
    assert a.obs.shape == (200, 32, 32) and a.state.shape == (200, 4) and a.initiation.shape == (200, 4)
    assert a.initiation[np.arange(200), a.option].all()  # only executable options are chosen
    same = a.episode[1:] == a.episode[:-1]
    np.testing.assert_array_equal(a.next_obs[:-1][same], a.obs[1:][same])
    np.testing.assert_array_equal(a.next_state[:-1][same], a.state[1:][same])
    np.testing.assert_array_equal(a.next_initiation[:-1][same], a.initiation[1:][same])
    assert np.all(np.diff(a.episode) >= 0) and a.success.mean() > 0.9
    assert np.all(a.reward < 0) and np.all(a.duration >= 1)
    cached = pb.collect_pinball_options(200, seed=0, n_envs=16, episode_length=8, cache=True, cache_root=tmp_path)
    again = pb.collect_pinball_options(200, seed=0, n_envs=16, episode_length=8, cache=True, cache_root=tmp_path)
    np.testing.assert_array_equal(cached.obs, a.obs)
    np.testing.assert_array_equal(again.option, a.option)
    assert again.option_names == pb.OPTION_NAMES and again.factor_names == pb.FACTOR_NAMES


def test_option_env_and_batch_protocol():
    spec = gym.envs.registration.EnvSpec("PinballOptionTest-v0", entry_point="actlib.envs.pinball:PinballOptionEnv")
    env = gym.make(spec).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert [str(w.message) for w in caught] == []
    _, info = env.reset(seed=0)
    assert info["action_mask"].dtype == bool and info["action_mask"].shape == (4,)
    # A goal just above the start: option "+y" enters it, the episode terminates with the goal reward.
    batch = pb.PinballOptionBatch((0.5, 0.5 + 1 / 15, 0.03), layout="rlpy_pinball_empty", n_envs=3,
                                  observation="state", max_options=2, goal_reward=100.0)
    obs, mask = batch.reset(seed=0)
    assert obs.shape == (3, 4) and mask.shape == (3, 4)
    batch._state[:] = [0.5, 0.5, 0.0, 0.0]
    step = batch.step(np.array([2, 0, 1]))
    assert step.terminated.tolist() == [True, False, False] and not step.truncated.any()
    assert step.reward[0] > 0 > step.reward[1] and step.duration[0] >= 1
    np.testing.assert_array_equal(step.next_obs[1:], batch._state[1:].astype(np.float32))
    assert not np.array_equal(step.obs[0], step.next_obs[0])  # episode 0 was reset
    step = batch.step(np.array([0, 0, 1]))
    assert step.truncated[1:].all()  # max_options = 2
    pixels = pb.PinballOptionBatch((0.5, 0.9, 0.05), n_envs=2)
    a, _ = pixels.reset(seed=3)
    b, _ = pixels.reset(seed=3)
    assert a.shape == (2, 32 * 32) and np.array_equal(a, b)
