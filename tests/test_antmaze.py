"""Tests of actlib.envs.antmaze: TD3 actor forward pass, asset errors, one option run, probing, collector."""

import urllib.error

import numpy as np
import pytest

from actlib import assets
from actlib.envs import antmaze as am
from actlib.envs.options import OptionTransitions

pytest.importorskip("mujoco", reason="MuJoCo is needed for the Antmaze environment")
pytest.importorskip("ogbench", reason="OGBench is needed for the Antmaze environment")

@pytest.fixture(scope="module")
def ant():
    assets.resolve("antmaze_td3_actor", download=False)  # vendored: a missing copy fails, never skips
    try:
        return am.Antmaze()
    except Exception as error:  # pragma: no cover - depends on the machine's MuJoCo build
        pytest.skip(f"OGBench antmaze-medium-v0 could not be built here: {error!r}")


def test_actor_forward_matches_plain_loops():
    actor = am.load_td3_actor()
    rng = np.random.default_rng(0)
    obs, goal = rng.normal(size=(2, 29)), rng.normal(size=(2, 2)) * 5
    ours = am.actor_forward(actor, obs, goal)
    for i in range(2):
        x = [float(v) for v in np.concatenate([obs[i], goal[i]]).astype(np.float32)]
        h1 = [max(0.0, sum(float(actor.w1[j, k]) * x[k] for k in range(31)) + float(actor.b1[j])) for j in range(256)]
        h2 = [max(0.0, sum(float(actor.w2[j, k]) * h1[k] for k in range(256)) + float(actor.b2[j])) for j in range(256)]
        a = [np.tanh(sum(float(actor.w3[j, k]) * h2[k] for k in range(256)) + float(actor.b3[j])) for j in range(8)]
        np.testing.assert_allclose(ours[i], a, atol=1e-6)
    np.testing.assert_array_equal(am.actor_forward(actor, obs[0], goal[0]), ours[0])  # batch-size independent
    assert ours.shape == (2, 8) and ours.dtype == np.float32 and np.all(np.abs(ours) <= 1)
    with pytest.raises(ValueError, match="obs \\(29\\)"):
        am.actor_forward(actor, obs[:, :28], goal)


def test_missing_actor_says_how_to_get_it(tmp_path, monkeypatch):
    monkeypatch.setattr(assets, "VENDORED", tmp_path / "no-vendored-copies")
    monkeypatch.setenv("ACTLIB_ASSETS", str(tmp_path))
    monkeypatch.setenv("ACTLIB_CACHE", str(tmp_path / "cache"))

    def offline(*args, **kwargs):  # pragma: no cover - the actor has no URL; guard anyway
        raise urllib.error.URLError("offline")

    monkeypatch.setattr("urllib.request.urlopen", offline)
    with pytest.raises(FileNotFoundError, match="git checkout -- data/assets.*td3_actor_antmaze_medium.npz"):
        am.load_td3_actor()
    bad = tmp_path / "bad.npz"
    np.savez(bad, l1_weight=np.zeros((3, 3), np.float32))
    with pytest.raises(ValueError, match="l1_weight"):
        am.load_td3_actor(bad)


def test_upside_down_and_maze_xy():
    assert not am.upside_down(np.array([0, 0, 0.7, 1.0, 0, 0, 0]))
    assert am.upside_down(np.array([0, 0, 0.7, 0.0, 1.0, 0, 0]))  # 180 degrees about x
    assert not am.upside_down(np.array([0, 0, 0.7, 0.0, 0, 0, 1.0]))  # yaw only
    np.testing.assert_array_equal(am.maze_xy(np.arange(58.0).reshape(2, 29)), [[0, 1], [29, 30]])
    with pytest.raises(ValueError, match="29-d"):
        am.maze_xy(np.zeros((2, 4)))
    assert len(am.FACTOR_NAMES) == 29 and am.FACTOR_NAMES[:2] == ("x", "y")


def test_wall_distance(ant):
    np.testing.assert_allclose(ant.wall_distance(np.array([[0.0, 0.0], [0.0, -4.0], [0.0, -2.5]])), [2.0, 0.0, 0.0])


def test_one_option_run_and_probe_restores_state(ant):
    rng = np.random.default_rng(0)
    obs0 = ant.reset(rng, xy=np.array([0.0, 0.0]))  # centre of the start cell
    start = ant.snapshot()
    out = ant.run_option(0)  # "+x"
    assert out.success and not out.flipped and 1 <= out.duration < ant.config.max_steps
    assert np.hypot(*(out.next_obs[:2] - (obs0[:2] + [1.0, 0.0]))) <= 0.5
    gamma = ant.config.gamma
    assert out.reward == pytest.approx(-(1 - gamma**out.duration) / (1 - gamma))
    ant.restore(start)
    np.testing.assert_array_equal(ant.observe(), obs0)
    outcomes, ends = ant.probe()
    np.testing.assert_array_equal(ant.observe(), obs0)  # probing leaves the start state
    np.testing.assert_array_equal(outcomes[0].next_obs, out.next_obs)  # deterministic re-run
    ant.restore(ends[0])
    np.testing.assert_array_equal(ant.observe(), out.next_obs)
    assert outcomes[3].success is False or np.hypot(*(outcomes[3].next_obs[:2] - obs0[:2] - [0, -1])) <= 0.5
    with pytest.raises(ValueError, match="option must be"):
        ant.run_option(8)


def test_collector_tiny_is_deterministic(ant):
    a = am.collect_antmaze_options(3, seed=0, episode_length=2, actor=ant.actor)
    b = am.collect_antmaze_options(3, seed=0, episode_length=2, actor=ant.actor)
    assert isinstance(a, OptionTransitions) and len(a) == 3 and a.state.shape == (3, 29)
    for key, value in a.to_arrays().items():
        np.testing.assert_array_equal(value, b.to_arrays()[key])
    assert a.initiation[np.arange(3), a.option].all() and a.success.all()
    same = a.episode[1:] == a.episode[:-1]
    np.testing.assert_array_equal(a.next_initiation[:-1][same], a.initiation[1:][same])
    np.testing.assert_array_equal(a.next_state[:-1][same], a.state[1:][same])
    np.testing.assert_array_equal(a.obs, a.state)
    assert a.option_names == am.OPTION_NAMES and a.factor_names == am.FACTOR_NAMES


def test_option_env_check_env_and_goal_reward(ant):
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    spec = gym.envs.registration.EnvSpec("AntmazeOptionsTest-v0", entry_point="actlib.envs.antmaze:AntmazeOptionEnv")
    env = gym.make(spec, actor=ant.actor).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    unexpected = [str(w.message) for w in caught if "infinity" not in str(w.message)]  # OGBench's unbounded Box
    assert unexpected == []
    env.goal_reward = 10.0
    obs, info = env.reset(seed=0, options={"xy": (0.0, 0.0), "goal": (1.0, 0.0, 0.5)})
    assert info["xy"].tolist() == [0.0, 0.0] and obs.shape == (29,) and info["action_mask"].all()
    obs, reward, terminated, truncated, info = env.step(0)
    k, gamma = info["duration"], env.ant.config.gamma
    assert info["reached_goal"] and terminated and not truncated
    assert reward == pytest.approx(-(1 - gamma**k) / (1 - gamma) + gamma ** (k - 1) * 10.0)
