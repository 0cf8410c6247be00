"""Tests for actlib.tabular: dynamic programming, tabular learners, options, bisimulation."""

from __future__ import annotations

import numpy as np
import pytest

from actlib import tabular as pl

GAMMA = 0.9
LAYOUT = ("...G", ".#.X", "S...")


@pytest.fixture(scope="module")
def grid():
    return pl.make_gridworld(LAYOUT, slip=0.2)


def two_state_mdp():
    """State 0: action 0 stays (reward 1), action 1 moves to state 1 (reward 0).
    State 1 is absorbing with reward 2 for both actions."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[0, 1, 1] = P[1, :, 1] = 1.0
    R = np.array([[1.0, 0.0], [2.0, 2.0]])
    return P, R


def random_mdp(seed=0, S=6, A=3):
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S), size=(S, A))
    R = rng.normal(size=(S, A))
    return P, R


# ------------------------------------------------------------------ dynamic programming


def test_two_state_golden_values():
    P, R = two_state_mdp()
    V, Q, history = pl.value_iteration(P, R, GAMMA, tol=1e-12)
    # v*(1) = 2 / (1 - g); from state 0, moving (0 + g * 20 = 18) beats staying (1 / (1 - g) = 10).
    np.testing.assert_allclose(V, [18.0, 20.0], atol=1e-9)
    np.testing.assert_allclose(Q[0], [1 + GAMMA * 18.0, 18.0], atol=1e-9)
    assert history[-1] < 1e-12 and np.all(np.diff(history) <= 1e-12)
    np.testing.assert_array_equal(pl.greedy_policy(Q), [1, 0])


def test_value_iteration_matches_exact_evaluation_of_its_greedy_policy(grid):
    V, Q, _ = pl.value_iteration(grid.P, grid.R, GAMMA, tol=1e-10)
    v_pi = pl.policy_evaluation(grid.P, grid.R, GAMMA, pl.greedy_policy(Q))
    np.testing.assert_allclose(V, v_pi, atol=1e-8)


def test_bellman_optimality_residual_is_zero():
    P, R = random_mdp()
    V, _, _ = pl.value_iteration(P, R, GAMMA, tol=1e-12)
    residual = np.max(np.abs(pl.q_from_v(P, R, GAMMA, V).max(axis=1) - V))
    assert residual < 1e-10


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_policy_iteration_equals_value_iteration(seed):
    P, R = random_mdp(seed)
    V, Q, _ = pl.value_iteration(P, R, GAMMA, tol=1e-12)
    result = pl.policy_iteration(P, R, GAMMA)
    np.testing.assert_allclose(result.V, V, atol=1e-9)
    np.testing.assert_array_equal(result.policy, pl.greedy_policy(Q))
    assert result.changes[-1] == 0


def test_policy_evaluation_accepts_stochastic_policies():
    P, R = random_mdp()
    pi = np.full((6, 3), 1 / 3)
    v = pl.policy_evaluation(P, R, GAMMA, pi)
    # the Bellman equation (Eq. 2.6) holds for the uniform policy
    np.testing.assert_allclose(v, (pi * pl.q_from_v(P, R, GAMMA, v)).sum(1), atol=1e-10)


def test_gridworld_structure(grid):
    S = (grid.shape[0] * grid.shape[1]) - sum(r.count("#") for r in LAYOUT)
    assert grid.P.shape == (S, 4, S) and grid.R.shape == (S, 4)
    np.testing.assert_allclose(grid.P.sum(-1), 1.0)
    assert grid.terminal.sum() == 2
    np.testing.assert_array_equal(grid.R[grid.terminal], 0.0)
    assert tuple(grid.coords[grid.start]) == (2, 0)
    board = grid.to_grid(np.arange(S, dtype=float))
    assert np.isnan(board[1, 1]) and board[2, 0] == grid.start
    # no slip: moving right from the cell left of the goal reaches it for sure and pays 1
    det = pl.make_gridworld(LAYOUT, slip=0.0)
    left_of_goal = int(np.flatnonzero((det.coords == (0, 2)).all(1))[0])
    assert det.R[left_of_goal, 1] == 1.0


# ------------------------------------------------------------------ learners


def test_td0_evaluates_policy(grid):
    _, Q, _ = pl.value_iteration(grid.P, grid.R, GAMMA)
    pi = pl.greedy_policy(Q)
    v_pi = pl.policy_evaluation(grid.P, grid.R, GAMMA, pi)
    res = pl.td0(
        grid.P,
        grid.R,
        GAMMA,
        pi,
        episodes=3000,
        rng=np.random.default_rng(0),
        alpha=0.5,
        alpha_power=0.6,
        terminal=grid.terminal,
    )
    assert res.history.shape == (3000, len(v_pi))
    assert np.max(np.abs(res.V - v_pi)) < 0.05


def test_q_learning_converges_on_tiny_mdp():
    P, R = two_state_mdp()
    P[0, 1] = [0.3, 0.7]  # make the move stochastic
    Q_star = pl.value_iteration(P, R, 0.5, tol=1e-12).Q
    res = pl.q_learning(
        P,
        R,
        0.5,
        episodes=2000,
        max_steps=10,
        rng=np.random.default_rng(0),
        alpha=0.5,
        alpha_power=0.7,
        epsilon=0.5,
    )
    assert np.max(np.abs(res.Q - Q_star)) < 0.05
    # in state 0 staying (Q* = 2.0) beats the risky move (Q* = 1.7); state 1 is a tie
    assert pl.greedy_policy(res.Q)[0] == pl.greedy_policy(Q_star)[0] == 0


def test_learners_are_deterministic_under_a_seed(grid):
    kw = dict(episodes=50, terminal=grid.terminal)
    a = pl.q_learning(grid.P, grid.R, GAMMA, rng=np.random.default_rng(3), **kw)
    b = pl.q_learning(grid.P, grid.R, GAMMA, rng=np.random.default_rng(3), **kw)
    np.testing.assert_array_equal(a.history, b.history)


# ------------------------------------------------------------------ options


def corridor(n=5, slip=0.3):
    """Chain 0..n-1; action 0 = right (slips back to stay with prob `slip`), action 1 = left.
    Reward 1 per step taken towards the right end."""
    P = np.zeros((n, 2, n))
    for s in range(n):
        P[s, 0, min(s + 1, n - 1)] += 1 - slip
        P[s, 0, s] += slip
        P[s, 1, max(s - 1, 0)] += 1.0
    R = np.stack([np.full(n, 1.0), np.zeros(n)], axis=1)
    return P, R


def test_option_models_against_monte_carlo():
    P, R = corridor()
    n = P.shape[0]
    beta = np.zeros(n)
    beta[-1] = 1.0  # "run right until the end"
    policy = np.zeros(n, dtype=int)
    m = pl.option_models(P, R, GAMMA, policy, beta)
    rng = np.random.default_rng(0)
    s0, trials = 1, 4000
    disc, ret, steps = 0.0, 0.0, 0.0
    for _ in range(trials):
        s, k, g = s0, 0, 0.0
        while True:
            g += GAMMA**k * R[s, 0]
            s = rng.choice(n, p=P[s, 0])
            k += 1
            if rng.random() < beta[s]:
                break
        disc += GAMMA**k / trials
        ret += g / trials
        steps += k / trials
    assert m.mtm[s0, -1] == pytest.approx(disc, abs=0.01)
    assert m.reward[s0] == pytest.approx(ret, abs=0.05)
    assert m.duration[s0] == pytest.approx(steps, abs=0.1)
    np.testing.assert_allclose(m.end_distribution.sum(1), 1.0)
    # Jensen: the expected-length model never puts more mass than the multi-time model
    assert np.all(m.elm.sum(1) <= m.mtm.sum(1) + 1e-12)


def test_option_models_agree_for_deterministic_durations():
    P, R = corridor(slip=0.0)
    beta = np.zeros(5)
    beta[-1] = 1.0
    m = pl.option_models(P, R, GAMMA, np.zeros(5, dtype=int), beta)
    np.testing.assert_allclose(m.elm, m.mtm, atol=1e-12)
    np.testing.assert_allclose(m.duration[:4], [4, 3, 2, 1])


def test_option_that_never_terminates_is_rejected():
    P, R = corridor()
    with pytest.raises(ValueError, match="terminate"):
        pl.option_models(P, R, GAMMA, np.zeros(5, dtype=int), np.zeros(5))


# ------------------------------------------------------------------ bisimulation


def distractor_corridor(L=3):
    """Corridor x in 0..L-1 times a bit c that is resampled uniformly at every step and affects
    nothing; reaching x = L pays 1 and enters an absorbing goal (state 2L)."""
    S = 2 * L + 1
    P, R = np.zeros((S, 2, S)), np.zeros((S, 2))
    for x in range(L):
        for c in range(2):
            for a, dx in ((0, -1), (1, 1)):
                nx = max(x + dx, 0)
                if nx == L:
                    P[2 * x + c, a, S - 1], R[2 * x + c, a] = 1.0, 1.0
                else:
                    P[2 * x + c, a, [2 * nx, 2 * nx + 1]] = 0.5
    P[S - 1, :, S - 1] = 1.0
    return P, R


def test_bisimulation_merges_exactly_the_distractor_states():
    P, R = distractor_corridor()
    np.testing.assert_array_equal(pl.bisimulation_partition(P, R), [0, 0, 1, 1, 2, 2, 3])


def test_bisimulation_recovers_a_planted_partition():
    # ground states copy the rewards and block-level dynamics of a random 3-state MDP and split
    # their mass inside each target block at random: exactly `blocks` must come back
    rng = np.random.default_rng(0)
    blocks = np.array([0, 1, 1, 2, 0, 2, 2])
    P_bar, R_bar = random_mdp(1, S=3, A=2)
    P = np.zeros((7, 2, 7))
    for s in range(7):
        for a in range(2):
            for b in range(3):
                members = np.flatnonzero(blocks == b)
                P[s, a, members] = P_bar[blocks[s], a, b] * rng.dirichlet(np.ones(len(members)))
    labels = pl.bisimulation_partition(P, R_bar[blocks])
    np.testing.assert_array_equal(labels, [0, 1, 1, 2, 0, 2, 2])


def test_bisimulation_separates_states_that_differ_only_through_their_future():
    # 0 -> 2 and 1 -> 3 with zero reward; 2 and 3 are absorbing, 3 pays 1: 0 and 1 must split
    P = np.zeros((4, 1, 4))
    P[0, 0, 2] = P[1, 0, 3] = P[2, 0, 2] = P[3, 0, 3] = 1.0
    R = np.array([[0.0], [0.0], [0.0], [1.0]])
    np.testing.assert_array_equal(pl.bisimulation_partition(P, R), [0, 1, 0, 2])


def test_bisimulation_metric_is_zero_exactly_on_bisimilar_pairs():
    P, R = distractor_corridor()
    labels = pl.bisimulation_partition(P, R)
    D = pl.bisimulation_metric(P, R, c=0.5, tol=1e-9)
    same = labels[:, None] == labels[None, :]
    assert np.all(D[same] < 1e-9) and np.all(D[~same] > 1e-3)
    np.testing.assert_allclose(D, D.T)
    # a reward perturbation eps on one state moves it by (1 - c) * eps from its former twin
    R2 = R.copy()
    R2[1] += 0.01
    assert pl.bisimulation_metric(P, R2, c=0.5)[0, 1] == pytest.approx(0.005, abs=1e-6)


def test_wasserstein1_golden():
    D = np.abs(np.subtract.outer(np.arange(3.0), np.arange(3.0)))
    assert pl.wasserstein1([1, 0, 0], [0, 0, 1], D) == pytest.approx(2.0)
    assert pl.wasserstein1([0.5, 0.5, 0], [0, 0.5, 0.5], D) == pytest.approx(1.0)
    assert pl.wasserstein1([0.2, 0.3, 0.5], [0.2, 0.3, 0.5], D) == pytest.approx(0.0, abs=1e-12)


# ------------------------------------------------------------------ input validation


@pytest.mark.parametrize(
    "P, R, gamma, match",
    [
        (np.ones((2, 2)), np.zeros((2, 2)), 0.9, r"shape \[S, A, S\]"),
        (np.full((2, 1, 2), 0.5), np.zeros((2, 2)), 0.9, "R must have shape"),
        (np.full((2, 1, 2), 0.6), np.zeros((2, 1)), 0.9, "sum to 1"),
        (np.full((2, 1, 2), 0.5), np.zeros((2, 1)), 1.0, r"gamma must be a scalar in \[0, 1\)"),
        (np.full((2, 1, 2), 0.5), np.zeros((2, 1)), -0.1, "gamma"),
    ],
)
def test_bad_mdps_raise(P, R, gamma, match):
    with pytest.raises(ValueError, match=match):
        pl.value_iteration(P, R, gamma)


def test_bad_policies_and_arguments_raise():
    P, R = two_state_mdp()
    with pytest.raises(ValueError, match="actions in"):
        pl.policy_evaluation(P, R, GAMMA, np.array([0, 2]))
    with pytest.raises(ValueError, match="policy must be"):
        pl.policy_evaluation(P, R, GAMMA, np.zeros(3, dtype=int))
    with pytest.raises(ValueError, match="rows summing to 1"):
        pl.policy_evaluation(P, R, GAMMA, np.full((2, 2), 0.7))
    with pytest.raises(ValueError, match="epsilon"):
        pl.q_learning(P, R, GAMMA, episodes=1, rng=np.random.default_rng(0), epsilon=2.0)
    with pytest.raises(ValueError, match="terminal must be"):
        pl.td0(
            P,
            R,
            GAMMA,
            np.zeros(2, dtype=int),
            episodes=1,
            rng=np.random.default_rng(0),
            terminal=[True],
        )
    with pytest.raises(ValueError, match="exactly one start"):
        pl.make_gridworld(["..G", "..X"])
    with pytest.raises(ValueError, match="unknown layout"):
        pl.make_gridworld(["S.?"])
    with pytest.raises(ValueError, match="c must be"):
        pl.bisimulation_metric(P, R, c=1.0)
