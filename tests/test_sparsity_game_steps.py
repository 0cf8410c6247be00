"""Tests of the proof-step helpers of actlib.theory.sparsity_game used by Appendix A."""

from itertools import permutations

import numpy as np
import pytest

from actlib.theory import sparsity_game as sg


def _all_binary(K, d):
    for code in range(2 ** (K * d)):
        yield ((code >> np.arange(K * d)) & 1).reshape(K, d).astype(bool)


# ----------------------------------------------------------------------------- two_sided_support
def _two_sided_loop(A, G, B):
    K = G.shape[0]
    out = np.zeros((K, K), dtype=bool)
    for j in range(K):
        for m in range(K):
            out[j, m] = any(A[j, i] and G[i, k] and B[m, k] for i in range(K) for k in range(K))
    return out


def test_two_sided_support_matches_a_loop_and_batches():
    rng = np.random.default_rng(0)
    for K in (1, 2, 3, 4):
        G = rng.random((K, K)) < 0.5
        A = rng.random((6, K, K)) < 0.4
        B = rng.random((6, K, K)) < 0.4
        out = sg.two_sided_support(A, B, G)
        assert out.shape == (6, K, K) and out.dtype == bool
        for n in range(6):
            assert np.array_equal(out[n], _two_sided_loop(A[n], G, B[n]))
        # real values: only the support counts; broadcasting one C_now against a batch
        single = sg.two_sided_support(A * 2.5, np.eye(K) * -1.0, G)
        assert np.array_equal(single, (A.astype(int) @ G.astype(int)) > 0)


def test_two_sided_support_identity_is_the_graph():
    G = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 1]])
    assert np.array_equal(sg.two_sided_support(np.eye(3), np.eye(3), G), G.astype(bool))


def test_eq_4_17_exhaustive_small_K():
    """Directed identification <=> C_next G_z-preserving and C_now (G_z)^T-preserving."""
    for K in (1, 2, 3):
        S = sg.enumerate_patterns(K)
        for G in _all_binary(K, K):
            row = np.asarray(sg.is_G_preserving(S, G)).reshape(-1)
            col = np.asarray(sg.is_G_preserving(S, G.T)).reshape(-1)
            both = sg.two_sided_support(S[:, None], S[None, :], G)  # [n, n, K, K]
            ident = np.all(both == G[None, None], axis=(-2, -1))
            assert np.array_equal(ident, row[:, None] & col[None, :]), G


def test_two_sided_support_rejects_bad_input():
    with pytest.raises(ValueError):
        sg.two_sided_support(np.eye(2), np.eye(2), np.ones((2, 3)))
    with pytest.raises(ValueError):
        sg.two_sided_support(np.eye(3), np.eye(2), np.eye(2))
    with pytest.raises(ValueError):
        sg.two_sided_support(np.eye(2), np.eye(2), np.full((2, 2), 0.5))


# ----------------------------------------------------------------------------- learned_graph_game
def _game_loop(G, S):
    """Plain loops: feasibility of every (pattern, graph) pair and the Pareto pairs."""
    K, d = G.shape
    graphs = list(_all_binary(K, d))
    feas = np.zeros((len(S), len(graphs)), dtype=bool)
    for n, C in enumerate(S):
        unions = [
            set().union(*(set(np.flatnonzero(G[i])) for i in range(K) if C[j, i])) for j in range(K)
        ]
        for m, H in enumerate(graphs):
            feas[n, m] = all(unions[j] <= set(np.flatnonzero(H[j])) for j in range(K))
    loss = np.array([H.sum(axis=1) for H in graphs])
    reach = [m for m in range(len(graphs)) if feas[:, m].any()]
    good = set()
    for m in reach:
        dominated = any(np.all(loss[q] <= loss[m]) and np.any(loss[q] < loss[m]) for q in reach)
        if not dominated:
            good.add(m)
    pareto = feas & np.isin(np.arange(len(graphs)), list(good))[None, :]
    return feas, loss, pareto


@pytest.mark.parametrize("K,d", [(1, 1), (1, 2), (2, 1), (2, 2), (2, 3)])
def test_learned_graph_game_matches_loops(K, d):
    for G in _all_binary(K, d):
        for perms in (False, True):
            game = sg.learned_graph_game(G, permutations=perms)
            feas, loss, pareto = _game_loop(G, game.patterns)
            assert np.array_equal(game.feasible, feas)
            assert np.array_equal(game.losses, loss)
            assert np.array_equal(game.pareto, pareto), (G, perms)


def test_learned_graph_game_pareto_graph_is_G_aligned():
    """Prop. A.1.16 / Cor. A.1.17 in the binary model: Pareto pairs = (preserving C, G)."""
    rng = np.random.default_rng(1)
    for K, d in [(2, 2), (2, 3), (3, 3), (3, 4)]:
        for _ in range(8):
            G = rng.random((K, d)) < 0.5
            game = sg.learned_graph_game(G)
            pres = np.asarray(sg.is_G_preserving(game.patterns, G)).reshape(-1)
            is_G = np.all(game.graphs == G[None], axis=(-2, -1))
            assert np.array_equal(game.pareto, pres[:, None] & is_G[None, :]), G


def test_learned_graph_game_with_permutations_gives_row_permutations_of_G():
    rng = np.random.default_rng(2)
    for _ in range(6):
        G = rng.random((3, 3)) < 0.5
        game = sg.learned_graph_game(G, permutations=True)
        perms = {tuple(map(tuple, G[list(p)].astype(int))) for p in permutations(range(3))}
        _, m = np.nonzero(game.pareto)
        assert m.size > 0
        assert {tuple(map(tuple, game.graphs[k].astype(int))) for k in m} <= perms


def test_learned_graph_game_rejects_large_games():
    with pytest.raises(ValueError):
        sg.learned_graph_game(np.ones((4, 4)))
    with pytest.raises(ValueError):
        sg.learned_graph_game(np.full((2, 2), 2))
