"""Tests of actlib.envs: Gymnasium API, factor semantics, Minigrid equivalence, collectors, errors."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from actlib.data import Transitions
from actlib.envs import ALL_ENV_NAMES, ENV_NAMES, GYM_IDS, collect, make
from actlib.envs import _minigrid as mg
from actlib.envs.doorkey import NATIVE_ACTIONS
from actlib.envs.grid2d import MOVES as GRID_MOVES
from actlib.envs.taxi import DEPOTS

K = {"lamp": 2, "grid2d": 2, "taxi": 6, "fourrooms": 3, "doorkey": 7}
N_ACTIONS = {"lamp": 3, "grid2d": 5, "taxi": 6, "fourrooms": 6, "doorkey": 6}


def test_registry_lists_every_env():
    assert set(ENV_NAMES) == set(K)
    for name in ENV_NAMES:
        assert gym.make(GYM_IDS[name]).unwrapped.__class__ is make(name).__class__


@pytest.mark.parametrize("name", ALL_ENV_NAMES)
def test_check_env_passes_without_warnings(name):
    env = gym.make(GYM_IDS[name], render_mode="rgb_array").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("name", ENV_NAMES)
def test_api_factors_observations_and_render(name):
    env = make(name, render_mode="rgb_array")
    assert len(env.factor_names) == K[name] == env.n_factors
    assert len(env.action_names) == N_ACTIONS[name] == env.action_space.n
    assert env.action_names[0] == "noop"
    space = env.observation_space
    assert space.dtype == np.uint8 and len(space.shape) == 3  # channels-last [H, W, C]
    obs, info = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(40):
        assert obs in space and obs.dtype == np.uint8
        assert info["state"].dtype == np.float32 and info["state"].shape == (K[name],)
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(env.action_space.n)))
        assert isinstance(reward, float) and isinstance(terminated, bool)
        if terminated or truncated:
            obs, info = env.reset()
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] > space.shape[0]  # a larger picture for figures
    np.testing.assert_array_equal(env.state, info["state"])


@pytest.mark.parametrize("name", ["grid2d", "taxi", "fourrooms", "doorkey"])
def test_noop_changes_nothing(name):
    env = make(name)
    rng = np.random.default_rng(1)
    st = env.batch_reset(rng, 64)
    for _ in range(10):  # visit varied states with random actions, then test a0 from each
        st, _, _ = env.batch_step(rng, st, rng.integers(0, env.n_actions, 64))
        after, reward, terminated = env.batch_step(rng, st, np.zeros(64, np.int64))
        np.testing.assert_array_equal(env.batch_factors(after), env.batch_factors(st))
        if name != "grid2d":  # noise-free renderings: the image does not change either
            np.testing.assert_array_equal(env.batch_observe(rng, after), env.batch_observe(rng, st))
        assert not terminated.any() and not reward.any()


def test_lamp_spontaneous_flips_happen_at_the_configured_rate():
    data = collect("lamp", 40_000, seed=3, policy=[1.0, 0.0, 0.0], p_flip=0.05)
    changed = data.next_state != data.state
    np.testing.assert_allclose(changed.mean(axis=0), [0.05, 0.05], atol=0.006)
    still = collect("lamp", 2_000, seed=3, policy=[1.0, 0.0, 0.0], p_flip=0.0)
    assert np.array_equal(still.state, still.next_state)


def test_lamp_switches_each_move_one_factor():
    data = collect("lamp", 20_000, seed=4, p_flip=0.0)
    power_changed = data.next_state[:, 0] != data.state[:, 0]
    colour_changed = data.next_state[:, 1] != data.state[:, 1]
    np.testing.assert_array_equal(power_changed, data.action == 1)
    np.testing.assert_array_equal(colour_changed, data.action == 2)
    cycle = data.action == 2
    np.testing.assert_array_equal(data.next_state[cycle, 1], (data.state[cycle, 1] + 1) % 3)
    # The distractors change the image even under a0: the observations are not a function of s.
    noop = data.action == 0
    assert np.mean(np.any(data.obs[noop] != data.next_obs[noop], axis=(1, 2, 3))) > 0.9


def test_lamp_natural_dynamics_act_under_other_actions():
    data = collect("lamp", 40_000, seed=5, policy=[0.0, 1.0, 0.0], p_flip=0.05)
    assert np.all(data.next_state[:, 0] != data.state[:, 0])  # power always toggled
    assert abs(np.mean(data.next_state[:, 1] != data.state[:, 1]) - 0.05) < 0.006


def test_grid2d_each_move_changes_exactly_its_factor():
    env = make("grid2d")
    xs, ys = np.meshgrid(np.arange(6), np.arange(6))
    pos = np.stack([xs.ravel(), ys.ravel()], axis=1)
    for action in range(5):
        after, _, _ = env.batch_step(None, {"pos": pos}, np.full(len(pos), action))
        expected = np.clip(pos + GRID_MOVES[action], 0, 5)
        np.testing.assert_array_equal(after["pos"], expected)
        moved = np.all(pos + GRID_MOVES[action] == expected, axis=1)  # not against a wall
        delta = after["pos"] - pos
        axis = {1: 1, 2: 1, 3: 0, 4: 0}.get(action)
        if axis is not None:
            assert np.all(delta[:, 1 - axis] == 0)
            assert np.all(np.abs(delta[moved, axis]) == 1)
            assert np.all(delta[~moved] == 0)  # against the wall: no change


def test_grid2d_observation_is_a_noisy_blurred_patch():
    env = make("grid2d", noise_std=0.0)
    obs = env.batch_observe(np.random.default_rng(0), {"pos": np.array([[2, 4]])})[0, :, :, 0]
    assert obs.shape == (18, 18)
    row, col = np.unravel_index(np.argmax(obs), obs.shape)
    assert 4 * 3 <= row < 5 * 3 and 2 * 3 <= col < 3 * 3
    noisy = make("grid2d", noise_std=0.05)
    a = noisy.batch_observe(np.random.default_rng(0), {"pos": np.array([[2, 4]] * 2)})
    assert not np.array_equal(a[0], a[1])  # fresh noise per observation
    assert abs(float(np.std(a[0].astype(float) - obs[..., None])) / 255 - 0.04) < 0.03


def _taxi_state(taxi, passenger, riding, goal):
    return {"taxi": np.array([taxi]), "passenger": np.array([passenger]),
            "riding": np.array([riding]), "goal": np.array([goal]), "delivered": np.array([False])}


def test_taxi_walls_pickup_ride_and_drop():
    env = make("taxi")
    step = lambda st, a: env.batch_step(None, st, np.array([a]))  # noqa: E731
    # Walls of the classic map: east of (1, 0) and (0, 3); the map's edge.
    assert step(_taxi_state((1, 0), (0, 0), False, 1), 4)[0]["taxi"].tolist() == [[1, 0]]
    assert step(_taxi_state((1, 3), (0, 0), False, 1), 3)[0]["taxi"].tolist() == [[1, 3]]
    assert step(_taxi_state((0, 2), (0, 0), False, 1), 3)[0]["taxi"].tolist() == [[0, 2]]
    assert step(_taxi_state((2, 2), (0, 0), False, 1), 4)[0]["taxi"].tolist() == [[3, 2]]
    # Interact away from the passenger: nothing happens.
    st = _taxi_state((1, 1), (0, 0), False, 1)
    assert env.batch_factors(step(st, 5)[0]).tolist() == env.batch_factors(st).tolist()
    # Pick up at R, ride down, then right: the passenger moves with the taxi.
    st, reward, _ = step(_taxi_state((0, 0), (0, 0), False, 3), 5)
    assert st["riding"][0] and reward[0] == 0
    for action, cell in ((2, (0, 1)), (2, (0, 2)), (4, (1, 2))):
        st, _, _ = step(st, action)
        assert st["taxi"][0].tolist() == list(cell) == st["passenger"][0].tolist()
    # Interact off a depot while riding: nothing happens.
    st2, _, _ = step(st, 5)
    assert st2["riding"][0]
    # Drive to Y (0, 4) (not the goal B): the drop leaves the passenger there, no reward.
    for action in (3, 2, 2):
        st, _, _ = step(st, action)
    st, reward, terminated = step(st, 5)
    assert not st["riding"][0] and st["passenger"][0].tolist() == [0, 4] and reward[0] == 0
    assert not terminated[0]
    st, _, _ = step(st, 4)  # the taxi leaves; the passenger stays at the depot
    assert st["passenger"][0].tolist() == [0, 4] and st["taxi"][0].tolist() == [0, 4]
    # Delivery at the goal depot B = (3, 4): reward 1; terminates only when asked to.
    st = _taxi_state((3, 4), (3, 4), True, 3)
    for terminate in (False, True):
        env_t = make("taxi", terminate_on_delivery=terminate)
        after, reward, terminated = env_t.batch_step(None, st, np.array([5]))
        assert reward[0] == 1.0 and after["delivered"][0] and terminated[0] == terminate


def test_taxi_factors_images_and_exploring_starts():
    env = make("taxi", p_riding=0.5)
    st = env.batch_reset(np.random.default_rng(0), 4_000)
    s = env.batch_factors(st)
    assert abs(s[:, 4].mean() - 0.5) < 0.03
    riding = s[:, 4] == 1
    np.testing.assert_array_equal(s[riding, 2:4], s[riding, 0:2])
    waiting = s[~riding, 2:4]
    assert np.all((waiting[:, None, :] == DEPOTS[None]).all(-1).any(-1))
    assert set(np.unique(s[:, 5])) == {0, 1, 2, 3}
    # Distinct states give distinct images (the rendering is injective on the 500 states).
    flat = env._table_uint8.reshape(len(env._table_uint8), -1)
    assert len(np.unique(flat, axis=0)) == 500
    # Striped border only while riding, in the goal's colour.
    obs = env.batch_observe(None, st)
    corner = obs[:, :3, :3].reshape(len(obs), -1, 3)  # inside the border ring
    assert np.all(corner[~riding].std(axis=1) == 0)
    assert np.all(corner[riding].std(axis=1).sum(axis=1) > 0)


def test_fourrooms_moves_are_relative_to_heading():
    env = make("fourrooms")
    st = env.batch_reset(np.random.default_rng(0), 1)
    cells = np.full_like(st["cells"], mg.FLOOR)  # an open room (walls only on the border)
    cells[:, 0, :] = cells[:, -1, :] = cells[:, :, 0] = cells[:, :, -1] = mg.WALL
    vec = mg.DIR_VEC
    for heading in range(4):
        base = dict(st, cells=cells, pos=np.array([[9, 9]]), dir=np.array([heading]))
        expected = {2: vec[heading], 3: -vec[heading], 4: vec[(heading - 1) % 4],
                    5: vec[(heading + 1) % 4]}
        for action, delta in expected.items():
            after, _, _ = env.batch_step(None, base, np.array([action]))
            assert after["pos"][0].tolist() == (np.array([9, 9]) + delta).tolist()
            assert after["dir"][0] == heading
        after, _, _ = env.batch_step(None, base, np.array([1]))
        assert after["dir"][0] == (heading - 1) % 4 and after["pos"][0].tolist() == [9, 9]
    # Facing up (dir 3) next to the top wall: forward is blocked, backward is not.
    base = dict(st, cells=cells, pos=np.array([[9, 1]]), dir=np.array([3]))
    assert env.batch_step(None, base, np.array([2]))[0]["pos"][0].tolist() == [9, 1]
    assert env.batch_step(None, base, np.array([3]))[0]["pos"][0].tolist() == [9, 2]
    # Facing right: "left" goes up (-y), "right" goes down (+y).
    base = dict(st, cells=cells, pos=np.array([[9, 9]]), dir=np.array([0]))
    assert env.batch_step(None, base, np.array([4]))[0]["pos"][0].tolist() == [9, 8]
    assert env.batch_step(None, base, np.array([5]))[0]["pos"][0].tolist() == [9, 10]


def test_fourrooms_frames_match_minigrid_and_walls_block():
    env = make("fourrooms", render_mode="rgb_array")
    obs, info = env.reset(seed=2)
    rng = np.random.default_rng(2)
    for _ in range(60):
        walkable = env._st["cells"][0] != mg.WALL
        obs, _, terminated, _, info = env.step(int(rng.integers(6)))
        x, y, d = info["state"].astype(int)
        assert walkable[x, y]
        env._mg.agent_pos, env._mg.agent_dir = (x, y), d
        np.testing.assert_array_equal(obs, env._mg.get_frame(highlight=False, tile_size=3))
        if terminated:
            break
    np.testing.assert_array_equal(env.render(), env._mg.get_frame(highlight=False, tile_size=32))


def test_fourrooms_fixed_layout_keeps_the_gaps_and_goal_and_draws_the_pose():
    fixed = make("fourrooms", layout="fixed", layout_seed=5)
    st = fixed.batch_reset(np.random.default_rng(0), 2_000)
    assert np.all(st["cells"] == st["cells"][:1])  # one layout for every episode
    fixed._mg.reset(seed=5)
    np.testing.assert_array_equal(st["cells"][0], mg.cells_from_grid(fixed._mg.grid))
    on = st["cells"][np.arange(2_000), st["pos"][:, 0], st["pos"][:, 1]]
    assert np.all(on == mg.FLOOR)  # never on a wall or on the goal
    assert len(np.unique(st["pos"], axis=0)) > 250 and set(np.unique(st["dir"])) == {0, 1, 2, 3}
    obs = fixed.batch_observe(None, st)
    assert np.all(obs[0] == obs[1]) == bool(np.all(st["pos"][0] == st["pos"][1]) and st["dir"][0] == st["dir"][1])
    random = make("fourrooms").batch_reset(np.random.default_rng(0), 50)
    assert not np.all(random["cells"] == random["cells"][:1])
    other = make("fourrooms", layout="fixed", layout_seed=6).batch_reset(np.random.default_rng(0), 1)
    assert not np.array_equal(other["cells"][0], st["cells"][0])
    with pytest.raises(ValueError, match="layout"):
        make("fourrooms", layout="fixd")
    with pytest.raises(ValueError, match="layout_seed"):
        make("fourrooms", layout="fixed", layout_seed=-1)


def test_doorkey_replays_minigrid_exactly():
    env = make("doorkey", exploring_starts=False)
    rng = np.random.default_rng(0)
    stats = np.zeros(2)
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        ref = env._mg
        assert np.array_equal(obs, ref.get_frame(highlight=False, tile_size=6))
        assert info["state"][3] == 0 and info["state"][4] == mg.DOOR_LOCKED
        for _ in range(150):
            a = int(rng.choice(6, p=[0.05, 0.15, 0.15, 0.35, 0.15, 0.15]))
            obs, _, terminated, _, info = env.step(a)
            _, _, ref_terminated, _, _ = ref.step(NATIVE_ACTIONS[a])
            want = env._read_minigrid()
            s = info["state"]
            assert s[:2].tolist() == want["pos"].tolist() and s[2] == want["dir"]
            assert s[3] == want["has_key"] and s[4] == want["door_state"]
            assert s[5:].tolist() == want["door"].tolist()
            assert terminated == ref_terminated
            np.testing.assert_array_equal(obs, ref.get_frame(highlight=False, tile_size=6))
            if terminated:
                break
        stats += [s[3], s[4] == mg.DOOR_OPEN]
    assert stats[0] >= 3 and stats[1] >= 1  # the replay did exercise pickup and toggle


def test_doorkey_exploring_starts_cover_the_stages():
    env = make("doorkey")
    s = env.batch_factors(env.batch_reset(np.random.default_rng(0), 300))
    assert 0.5 < s[:, 3].mean() < 0.7  # key held in stages (b)-(d): 60%
    counts = np.bincount(s[:, 4].astype(int), minlength=3) / len(s)
    np.testing.assert_allclose(counts, [0.6, 0.2, 0.2], atol=0.08)
    assert len(np.unique(s[:, 6])) >= 4 and len(np.unique(s[:, 5])) >= 3  # door position varies
    right_of_door = s[:, 0] > s[:, 5]
    assert np.all(s[right_of_door, 4] != mg.DOOR_LOCKED)


@pytest.mark.parametrize("name", ENV_NAMES)
def test_collect_is_seeded_and_well_formed(name):
    n = 530
    a = collect(name, n, seed=7, episode_length=50)
    b = collect(name, n, seed=7, episode_length=50)
    c = collect(name, n, seed=8, episode_length=50)
    assert isinstance(a, Transitions) and len(a) == n
    for field, value in a.fields.items():
        np.testing.assert_array_equal(value, b.fields[field], err_msg=field)
    assert not np.array_equal(a.obs, c.obs) and not np.array_equal(a.action, c.action)
    env = make(name)
    assert a.obs.shape == (n, *env.observation_space.shape) and a.obs.dtype == np.uint8
    assert a.action.dtype == np.int32 and a.state.dtype == np.float32 and a.done.dtype == bool
    assert a.state.shape == (n, K[name]) and a.reward.shape == (n,)
    assert np.all(a.obs <= 255) and env.observation_space.contains(a.next_obs[-1])
    # Within an episode (and not across a termination) next_obs[t] is obs[t + 1].
    t = np.arange(n - 1)
    same_episode = ((t + 1) % 50 != 0) & ~a.done[:-1]
    np.testing.assert_array_equal(a.next_obs[:-1][same_episode], a.obs[1:][same_episode])
    np.testing.assert_array_equal(a.next_state[:-1][same_episode], a.state[1:][same_episode])
    assert np.all(a.action >= 0) and np.all(a.action < env.action_space.n)


def test_collect_grid2d_transitions_follow_the_dynamics():
    data = collect("grid2d", 5_000, seed=0)
    expected = np.clip(data.state + GRID_MOVES[data.action], 0, 5)
    np.testing.assert_array_equal(data.next_state, expected)
    assert np.bincount(data.action, minlength=5).min() > 800  # uniform over all 5 actions


def test_collect_taxi_images_match_states():
    env = make("taxi")
    data = collect(env, 2_000, seed=1)
    s = data.state.astype(np.int64)
    st = {"taxi": s[:, 0:2], "passenger": s[:, 2:4], "riding": s[:, 4].astype(bool),
          "goal": s[:, 5], "delivered": np.zeros(len(s), bool)}
    np.testing.assert_array_equal(env.batch_observe(None, st), data.obs)


def test_collect_restarts_terminated_episodes():
    data = collect("taxi", 4_000, seed=0, p_riding=1.0, terminate_on_delivery=True)
    t = np.arange(len(data) - 1)
    ends = np.flatnonzero(data.done[:-1] & ((t + 1) % 100 != 0))
    assert len(ends) >= 5
    assert np.all(data.reward[ends] == 1.0)
    final = data.next_state[ends]
    assert np.all(final[:, 4] == 0) and np.all(final[:, :2] == DEPOTS[final[:, 5].astype(int)])
    # The following transition starts from a fresh (exploring) reset, not from the terminal state.
    restarted = np.any(data.state[ends + 1] != data.next_state[ends], axis=1)
    assert restarted.mean() > 0.8
    assert np.all(data.done == (data.reward == 1.0))


def test_collect_policies():
    probs = collect("grid2d", 3_000, seed=0, policy=[0.5, 0.5, 0, 0, 0])
    assert set(np.unique(probs.action)) == {0, 1}
    fixed = collect("taxi", 300, seed=0, policy=lambda rng, s: np.full(len(s), 5))
    assert np.all(fixed.action == 5)
    with pytest.raises(ValueError, match="probabilities"):
        collect("grid2d", 10, seed=0, policy=[0.5, 0.5])
    with pytest.raises(ValueError, match="unknown policy"):
        collect("grid2d", 10, seed=0, policy="greedy")
    with pytest.raises(ValueError, match=r"\[0, 5\)"):
        collect("grid2d", 10, seed=0, policy=lambda rng, s: np.full(len(s), 9))


def test_bad_inputs_raise_informative_errors():
    with pytest.raises(KeyError, match="grid2d") as error:
        make("grid3d")
    assert all(name in str(error.value) for name in ENV_NAMES)
    with pytest.raises(KeyError, match="known environments"):
        collect("atari", 10, seed=0)
    for n in (0, -5, 2.5):
        with pytest.raises(ValueError, match="n_transitions"):
            collect("grid2d", n, seed=0)
    with pytest.raises(ValueError, match="seed"):
        collect("grid2d", 10, seed=None)
    env = make("taxi")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for bad in (6, -1, 100):
        with pytest.raises(ValueError, match=r"out of range.*6 actions"):
            env.step(bad)
    for bad in (1.5, "up", True, None):
        with pytest.raises(ValueError, match="integer"):
            env.step(bad)
    env.step(np.int64(5))  # numpy integers are fine
    with pytest.raises(ValueError, match="p_flip"):
        make("lamp", p_flip=1.5)
    with pytest.raises(ValueError, match="n_colours"):
        make("lamp", n_colours=7)
    with pytest.raises(ValueError, match="stage_probs"):
        make("doorkey", stage_probs=(0.5, 0.5))
    with pytest.raises(ValueError, match="render_mode"):
        make("grid2d", render_mode="human")
    with pytest.raises(TypeError):
        make("grid2d", colour=3)


# --------------------------------------------------------------------------------------------
# Self-describing environments and registering a new one (book/how_to_use.md)
# --------------------------------------------------------------------------------------------

def _how_to_use_example() -> str:
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "book" / "how_to_use.md").read_text()
    section = text.split("## Adding an environment", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_describe_reads_factors_and_actions_from_the_class():
    from actlib import envs
    from actlib.experiments.factorization import DOMAINS, TOY_DBN_DOMAINS

    spec = envs.describe("taxi")
    assert spec.factor_names == envs.Taxi.factor_names and spec.n_actions == len(envs.Taxi.action_names)
    assert DOMAINS == {"grid2d": 2, "fourrooms": 3, "taxi": 6, "doorkey": 7}
    assert TOY_DBN_DOMAINS == {name: 4 for name in envs.DBN_ENV_NAMES}
    for name in envs.ALL_ENV_NAMES:  # what describe says is what a built environment has
        env = envs.make(name)
        assert (env.n_factors, env.n_actions) == (envs.describe(name).n_factors, envs.describe(name).n_actions)
    with pytest.raises(KeyError, match="unknown environment 'mars'.*grid2d"):
        envs.describe("mars")


def test_the_how_to_use_example_registers_an_environment_every_run_accepts(capsys, monkeypatch):
    from actlib import envs
    from actlib.envs import registry

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))  # leave the registry as it was
    exec(compile(_how_to_use_example(), "how_to_use.md", "exec"), {"__name__": "how_to_use"})
    name, diag = capsys.readouterr().out.split(" ", 1)
    assert name == "ch3_two_switches_acf" and 0.0 <= float(diag.strip("[]\n").split(",")[0]) <= 1.0
    data = envs.collect("two_switches", 64, seed=0)
    assert data.state.shape == (64, 2) and data.obs.shape == (64, 4, 8, 1)


def test_register_refuses_bad_input_naming_it(monkeypatch):
    from actlib import envs
    from actlib.envs import registry

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    with pytest.raises(ValueError, match="taken"):
        envs.register("taxi", envs.Taxi)
    with pytest.raises(TypeError, match="BatchEnv"):
        envs.register("thing", dict)

    class Silent(envs.BatchEnv):
        pass

    with pytest.raises(ValueError, match="factor_names and action_names"):
        envs.register("silent", Silent)


@pytest.mark.parametrize("cls_name, flag", [("Taxi", "terminate_on_delivery"), ("FourRooms", "terminate_at_goal"),
                                            ("DoorKey", "exploring_starts"), ("DoorKey", "reclosable_door"),
                                            ("DoorKey", "terminate_at_goal")])
def test_flags_must_be_bools_not_truthy_strings(cls_name, flag):
    """``Taxi(terminate_on_delivery='no')`` terminated on delivery: ``bool('no')`` is True."""
    import actlib.envs as E

    cls = getattr(E, cls_name)
    for bad in ("no", "false", 1, None):
        with pytest.raises(ValueError, match=rf"^{flag} must be True or False; got "):
            cls(**{flag: bad})
    assert getattr(cls(**{flag: np.bool_(False)}), flag) is False


def test_lamp_refuses_a_float_number_of_colours():
    from actlib.envs import Lamp

    with pytest.raises(ValueError, match=r"^n_colours must be one of \[2, 3, 4\]; got 3.0"):
        Lamp(n_colours=3.0)
    assert Lamp(n_colours=np.int64(4)).n_colours == 4


@pytest.mark.parametrize("name", ENV_NAMES)
def test_reset_refuses_bad_seeds_naming_seed(name):
    """Gymnasium's own "Seed must be a python integer" named no argument of ours."""
    env = make(name)
    for bad in (1.5, "0", True):
        with pytest.raises(TypeError, match=r"^seed must be an integer >= 0; got "):
            env.reset(seed=bad)
    with pytest.raises(ValueError, match=r"^seed must be an integer >= 0; got -1$"):
        env.reset(seed=-1)
    first, _ = env.reset(seed=np.int64(3))
    again, _ = env.reset(seed=3)
    assert np.array_equal(first, again)


def test_collect_names_the_policy_whose_actions_are_wrong():
    for policy in (lambda rng, s: np.full(len(s), 7), lambda rng, s: np.zeros(len(s))):
        with pytest.raises(ValueError, match=r"^the actions returned by policy\(rng, states\) must "):
            collect("grid2d", 10, seed=0, policy=policy)
