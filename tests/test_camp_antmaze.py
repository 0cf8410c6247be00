"""Antmaze planning (Fig. 5.3b): the ground option batch, the goals, the model-masked ground agent and
the per-seed cell (:mod:`actlib.experiments.camp_antmaze`)."""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="MuJoCo is needed for the Antmaze environment")
pytest.importorskip("ogbench", reason="OGBench is needed for the Antmaze environment")

from actlib.envs import antmaze as am  # noqa: E402
from actlib.experiments import camp as ch5  # noqa: E402
from actlib.experiments.camp_antmaze import AntmazePlanningCell, make_planning_cells, run_planning  # noqa: E402


@pytest.fixture(scope="module")
def ant():
    return am.Antmaze()


def test_goals_sit_at_distinct_free_cell_centres(ant):
    goals = am.maze_goals(9, 1.0, ant=ant)
    assert goals.shape == (9, 3) and np.all(goals[:, 2] == 1.0)
    assert len({tuple(g) for g in goals[:, :2].round(6)}) == 9
    unit = float(ant.env._maze_unit)
    assert np.all(ant.wall_distance(goals[:, :2]) >= unit / 2 - 1e-9)  # a free cell's centre is half a cell from walls
    np.testing.assert_array_equal(goals, am.maze_goals(9, 1.0, ant=ant))  # deterministic in its seed
    assert not np.array_equal(goals, am.maze_goals(9, 1.0, seed=1, ant=ant))
    n_free = int((np.asarray(ant.env.maze_map) == 0).sum())
    assert len(am.maze_goals(n_free, 1.0, ant=ant)) == n_free
    with pytest.raises(ValueError, match="free cells"):
        am.maze_goals(n_free + 1, 1.0, ant=ant)
    with pytest.raises(ValueError, match="radius"):
        am.maze_goals(2, unit, ant=ant)


def test_in_goal_reads_the_maze_position():
    states = np.zeros((3, 29))
    states[:, :2] = [[0.0, 0.0], [0.9, 0.0], [1.1, 0.0]]
    np.testing.assert_array_equal(am.in_goal(states, (0.0, 0.0, 1.0)), [True, True, False])
    with pytest.raises(ValueError, match="goal"):
        am.in_goal(states, (0.0, 0.0, 0.0))


def _batch(ant, goal, **kwargs):
    return am.AntmazeOptionBatch(goal, **{"n_envs": 2, "max_options": 5, "reward_scale": 1e-3,
                                          "goal_reward": 1_000.0, "ant": ant, **kwargs})


def test_option_batch_resets_deterministically_and_pays_the_goal(ant):
    far = (100.0, 100.0, 0.5)
    batch = _batch(ant, far)
    obs, mask = batch.reset(3)
    again, _ = _batch(ant, far).reset(3)
    assert obs.shape == (2, 29) and obs.dtype == np.float32 and mask.shape == (2, 8) and mask.all()
    np.testing.assert_array_equal(obs, again)
    first = batch.step(np.array([0, 0]))
    assert not first.terminated.any() and not first.truncated.any()
    # a goal disk where the first episode's option ended: the same option (MuJoCo is deterministic) enters it
    end = first.next_obs[0]
    goal = (float(end[0]), float(end[1]), 0.5)
    batch = _batch(ant, goal)
    np.testing.assert_array_equal(batch.reset(3)[0], obs)
    out = batch.step(np.array([0, 0]))
    k, gamma = int(out.duration[0]), ant.config.gamma
    assert out.terminated[0] and not out.truncated[0] and k <= first.duration[0]
    expected = -sum(gamma ** i for i in range(k)) + gamma ** (k - 1) * 1_000.0
    assert out.reward[0] == pytest.approx(1e-3 * expected, rel=1e-5)
    assert am.in_goal(out.next_obs[:1], goal)[0] and not am.in_goal(out.obs[:1], goal)[0]  # restarted outside it
    assert not np.array_equal(out.obs[0], out.next_obs[0])
    if not out.terminated[1]:
        np.testing.assert_array_equal(out.obs[1], out.next_obs[1])  # the other episode goes on


def test_option_batch_truncates_at_its_option_limit(ant):
    batch = _batch(ant, (100.0, 100.0, 0.5), max_options=1)
    batch.reset(0)
    out = batch.step(np.array([1, 2]))
    assert out.truncated.all() and not out.terminated.any()
    assert np.all(out.reward < 0) and np.all(out.duration >= 1)
    with pytest.raises(ValueError, match="options"):
        batch.step(np.array([0]))


def test_model_masked_batch_takes_the_initiation_models_masks(ant):
    import jax

    from actlib.abstract_mdp import initiation_mask
    from actlib.methods.camp import CAMPConfig, camp

    model = camp(CAMPConfig(latent_dim=3, n_options=8, encoder="mlp"), (29,))
    params = model.init(jax.random.key(0))
    encode = jax.jit(model.encode)
    inner = _batch(ant, (100.0, 100.0, 0.5), observe=lambda s, _rng: np.asarray(encode(params, s)), obs_dim=3)
    batch = ch5.ModelMaskedBatch(inner, model, params)
    z, mask = batch.reset(0)
    np.testing.assert_array_equal(mask, np.asarray(initiation_mask(model)(params, z)))
    out = batch.step(np.zeros(2, np.int64))
    np.testing.assert_array_equal(out.next_mask, np.asarray(initiation_mask(model)(params, out.next_obs)))
    assert mask.any(1).all() and out.mask.any(1).all()


def test_planning_cells_one_per_seed_in_full_mode_only():
    cells = make_planning_cells()
    assert [c.name for c in cells] == [f"ch5_antmaze_planning_seed{s}" for s in range(5)]
    assert len({c.config_hash for c in cells}) == 5 and all(c.seeds == (c.seed,) for c in cells)
    full = ch5.runs("full", domains=["antmaze"], methods=["planning"])
    assert [c.name for c in full] == [c.name for c in cells]
    assert not ch5.runs("quick", domains=["antmaze"], methods=["planning"])
    assert [c.name for c in ch5.runs("full", domains=["antmaze"], methods=["camp"])] == ["ch5_antmaze_camp"]
    for bad, match in (({"seed": -1}, "seed"), ({"rounds": 0}, "rounds"), ({"goal_reward": 10.0}, "goal_reward")):
        with pytest.raises(ValueError, match=match):
            AntmazePlanningCell(**bad)


def test_a_tiny_planning_cell_runs_and_repeats_itself():
    cell = dataclasses.replace(AntmazePlanningCell(), n_data=40, camp_steps=20, batch_size=16, n_goals=1, rounds=2,
                               imagination_decisions=32, rollout_decisions=4, ddqn_decisions=8, n_envs=2,
                               n_eval=2, max_options=3)
    first, second = run_planning(cell, progress=False), run_planning(cell, progress=False)
    assert first["curves"] == second["curves"] and first["goals"] == second["goals"]
    (curves,) = first["curves"]
    assert len(curves["camp"]) == len(curves["ddqn"]) == len(curves["camp_rounds"]) == cell.rounds
    camp_steps, ddqn_steps = np.array(curves["camp"])[:, 0], np.array(curves["ddqn"])[:, 0]
    assert camp_steps[0] > first["pretrain_steps"] > 0  # the pretraining offset, then the labelling rollouts
    assert np.all(np.diff(camp_steps) > 0) and np.all(np.diff(ddqn_steps) > 0) and ddqn_steps[0] > 0
    assert first["summary"]["camp_success"][0] == np.mean([c["camp"][-1][1] for c in first["curves"]])


def test_option_batch_never_starts_an_episode_inside_its_goal(ant):
    probe = _batch(ant, (100.0, 100.0, 0.5), n_envs=8)
    starts, _ = probe.reset(5)
    goal = (float(starts[3, 0]), float(starts[3, 1]), 1.0)  # a disk around one of those starts
    obs, _ = _batch(ant, goal, n_envs=8).reset(5)
    assert not am.in_goal(obs, goal).any()
