"""Tests of actlib.ddqn: SMDP targets, masking, and convergence to value iteration on a tiny SMDP."""

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from actlib.ddqn import (
    DDQNConfig,
    GymBatch,
    ReplayBuffer,
    ddqn,
    ddqn_targets,
    evaluate,
    masked_argmax,
    train_ddqn,
)
from actlib.tabular import value_iteration

GAMMA = 0.9
# A 4-state SMDP: state 3 is a terminal goal. Option 0 "walk" moves +1 in 1 step (reward -0.1);
# option 1 "jump" moves +2 in 3 steps (reward -0.2), only available in states 0 and 1;
# option 2 "back" moves -1 in 2 steps. R is the discounted reward r^γ of the option.
S, N_OPT = 4, 3
DURATION = np.array([[1, 3, 2]] * S, float)
REWARD = np.array([[-0.1, -0.2, -0.1]] * S)
MASK = np.array([[1, 1, 0], [1, 1, 1], [1, 0, 1], [1, 1, 1]], bool)
GOAL_BONUS = 1.0


def _next(s, o):
    return min(3, s + 1) if o == 0 else min(3, s + 2) if o == 1 else max(0, s - 1)


class TinySMDP(gym.Env):
    observation_space = gym.spaces.Box(0, 1, (S,), np.float32)
    action_space = gym.spaces.Discrete(N_OPT)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = int(self.np_random.integers(0, 3))
        return np.eye(S, dtype=np.float32)[self.s], {"action_mask": MASK[self.s]}

    def step(self, o):
        if not MASK[self.s, o]:
            raise AssertionError(f"masked option {o} chosen in state {self.s}")
        s2 = _next(self.s, o)
        reward = REWARD[self.s, o] + (GOAL_BONUS * GAMMA ** DURATION[self.s, o] if s2 == 3 else 0.0)
        info = {"duration": DURATION[self.s, o], "action_mask": MASK[s2]}
        self.s = s2
        return np.eye(S, dtype=np.float32)[s2], reward, s2 == 3, False, info


def smdp_q_star():
    """Q* by value iteration: γ^κ folded into P with a zero-reward sink (index S)."""
    P = np.zeros((S + 1, N_OPT, S + 1))
    R = np.zeros((S + 1, N_OPT))
    for s in range(S):
        for o in range(N_OPT):
            if s == 3:
                P[s, o, S] = 1.0  # terminal goal -> sink
                continue
            s2 = _next(s, o)
            scale = GAMMA ** (DURATION[s, o] - 1)
            P[s, o, s2], P[s, o, S] = scale, 1 - scale
            R[s, o] = REWARD[s, o] + (GOAL_BONUS * GAMMA ** DURATION[s, o] if s2 == 3 else 0.0)
            if not MASK[s, o]:
                R[s, o] = -100.0  # never optimal: the masked agent cannot take it
    P[S, :, S] = 1.0
    return value_iteration(P, R, GAMMA).Q[:3]


def test_targets_use_gamma_to_the_duration_and_masked_argmax():
    q_on = jnp.array([[1.0, 5.0, 2.0]])
    q_tg = jnp.array([[10.0, 20.0, 30.0]])
    mask = jnp.array([[True, False, True]])  # option 1 (best online) is masked -> option 2
    y = ddqn_targets(q_on, q_tg, jnp.array([0.5]), jnp.array([3.0]), jnp.array([False]), mask, 0.9)
    np.testing.assert_allclose(np.asarray(y), [0.5 + 0.9 ** 3 * 30.0], rtol=1e-6)
    y_term = ddqn_targets(q_on, q_tg, jnp.array([0.5]), jnp.array([3.0]), jnp.array([True]), mask, 0.9)
    np.testing.assert_allclose(np.asarray(y_term), [0.5])
    assert int(masked_argmax(q_on, mask)[0]) == 2


def test_act_never_chooses_a_masked_option():
    agent = ddqn(DDQNConfig(hidden=(16,)), 3, 5)
    state = agent.init(jax.random.key(0))
    mask = jnp.array([False, True, False, True, False])
    obs = jnp.arange(600.0).reshape(200, 3) / 100
    chosen = {int(o) for eps in (0.0, 1.0)
              for o in agent.act(state.params, obs, jnp.tile(mask, (200, 1)), jax.random.key(1), eps)}
    assert chosen == {1, 3}  # greedy and uniform-random choices both respect the mask


def test_replay_buffer_overwrites_oldest():
    buf = ReplayBuffer(2, 1, 2)
    for k in range(3):
        buf.add([[k]], [0], [float(k)], [1.0], [[k]], [False], [[True, True]])
    assert buf.size == 2 and sorted(buf.data["reward"].tolist()) == [1.0, 2.0]
    with pytest.raises(ValueError):
        ReplayBuffer(0, 1, 2)


def test_ddqn_learns_the_value_iteration_q_of_a_tiny_smdp():
    config = DDQNConfig(gamma=GAMMA, hidden=(32,), learning_rate=3e-3, batch_size=32, learning_starts=50, train_every=1,
                        target_period=50, epsilon_start=1.0, epsilon_end=1.0)  # uniform exploration (off-policy)
    agent = ddqn(config, S, N_OPT)
    result = train_ddqn(GymBatch([TinySMDP() for _ in range(4)]), agent, decisions=2_500, seed=0)
    q = np.asarray(agent.q_values(result.state.params, jnp.eye(S)[:3]))
    q_star = smdp_q_star()
    np.testing.assert_allclose(q[MASK[:3]], q_star[MASK[:3]], atol=0.05)
    assert result.env_steps > 2_500  # durations are counted, not decisions
    assert evaluate(GymBatch([TinySMDP() for _ in range(3)]), agent, result.state.params, seed=1,
                    max_decisions=3).all()


def test_config_validation():
    with pytest.raises(ValueError):
        DDQNConfig(gamma=1.0)
    with pytest.raises(ValueError):
        DDQNConfig(epsilon_start=0.1, epsilon_end=0.5)
