"""Tests of actlib.theory: the numerical companions of Chapter 4 and Appendix A."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from actlib import theory as T
from actlib.theory.rotation import _hoyer_np

SPECIAL = np.array([-np.pi / 2, 0.0, np.pi / 2, np.pi])


# ----------------------------------------------------------------------------- Hoyer (§4.5.3)
def test_hoyer_bounded_on_random_vectors():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 7, 20):
        v = rng.standard_normal((500, n)) * rng.lognormal(0, 2, (500, 1))
        v[rng.random((500, n)) < 0.3] = 0.0  # many exact zeros too
        m = np.asarray(T.hoyer_measure(v))
        assert np.all(m >= 0) and np.all(m <= n * (1 + 1e-5))
        np.testing.assert_allclose(np.asarray(T.hoyer_l0(v)), n - m, rtol=1e-5, atol=1e-5)


def test_hoyer_equality_cases_and_exact_counting():
    rng = np.random.default_rng(1)
    n = 6
    for s in range(1, n + 1):
        for _ in range(20):
            v = np.zeros(n)
            idx = rng.choice(n, s, replace=False)
            v[idx] = rng.choice([-1.0, 1.0], s) * rng.uniform(0.1, 10)  # equal magnitudes
            assert float(T.hoyer_measure(v)) == pytest.approx(s, rel=1e-5)
    # M = 1 only for one non-zero; M = n only for all non-zero with equal magnitude
    for _ in range(50):
        v = rng.standard_normal(n)
        assert 1 + 1e-3 < float(T.hoyer_measure(v)) < n - 1e-3
        w = rng.standard_normal(n)
        w[0] = 0.0
        w[1] = 1.0
        assert float(T.hoyer_measure(w)) < n - 1e-3  # a zero entry: strictly below n
        assert float(T.hoyer_measure(w)) > 1 + 1e-6  # two or more non-zeros: strictly above 1


def test_hoyer_scale_invariant_and_float64_twin_agrees():
    rng = np.random.default_rng(2)
    v = rng.standard_normal((100, 5))
    alpha = rng.choice([-1, 1], (100, 1)) * rng.lognormal(0, 2, (100, 1))
    np.testing.assert_allclose(T.hoyer_measure(alpha * v), T.hoyer_measure(v), rtol=1e-5)
    np.testing.assert_allclose(_hoyer_np(v), np.asarray(T.hoyer_measure(v)), rtol=1e-5)


def test_hoyer_smooth_away_from_zero_and_eps_at_zero():
    g = jax.grad(lambda v: T.hoyer_measure(v))
    rng = np.random.default_rng(3)
    for _ in range(10):
        v = jnp.asarray(rng.standard_normal(4))
        assert np.all(np.isfinite(np.asarray(g(v))))
    # the zero vector: M = 0 (eps in the denominator) with a finite gradient
    zero = jnp.zeros(4)
    assert float(T.hoyer_measure(zero)) == 0.0
    assert np.all(np.isfinite(np.asarray(g(zero))))
    # tiny vectors (||v||^2 ~ eps) are pulled towards 0: the eps regime, not scale invariance
    assert float(T.hoyer_measure(jnp.full(4, 1e-7))) < 0.5


# ----------------------------------------------------------------------------- rotation toy
def test_rotation_basics():
    R = T.rotation(np.array([0.3, -1.2]))
    assert R.shape == (2, 2, 2)
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(2), R.shape), atol=1e-12
    )
    th = 0.7
    np.testing.assert_allclose(
        T.rotated_score_difference(2.0, th), [2 * np.cos(th), 2 * np.sin(th)], atol=1e-12
    )
    Ht = T.rotated_cross_hessian(T.DEFAULT_H, th)
    np.testing.assert_allclose(Ht, T.rotation(th) @ T.DEFAULT_H @ T.rotation(th).T)
    grid = T.rotation_grid(8)
    assert set(SPECIAL).issubset(set(grid.tolist())) and grid[-1] == np.pi and grid[0] > -np.pi


def test_rotation_never_diagonalises_nonsymmetric_H():
    """The chapter's 'for the right angle R H R^T is diagonal' fails: H~21 - H~12 = H21 always."""
    th = T.rotation_grid(720)
    Ht = T.rotated_cross_hessian(T.DEFAULT_H, th)
    np.testing.assert_allclose(Ht[:, 1, 0] - Ht[:, 0, 1], T.DEFAULT_H[1, 0], atol=1e-12)
    assert np.min(np.abs(Ht[:, 0, 1]) + np.abs(Ht[:, 1, 0])) >= T.DEFAULT_H[1, 0] - 1e-12


@pytest.mark.parametrize("temporal", ["hoyer", "l0", "l1"])
def test_rotation_pareto_set_is_exactly_the_four_angles(temporal):
    rng = np.random.default_rng(4)
    Hs = [T.DEFAULT_H] + [
        np.array(
            [
                [rng.uniform(0.2, 2), 0],
                [rng.uniform(0.2, 3) * rng.choice([-1, 1]), rng.uniform(0.2, 2)],
            ]
        )
        for _ in range(5)
    ]
    for H in Hs:
        for action in ("hoyer", "l0"):
            angles = T.rotation_pareto_angles(720, H, temporal=temporal, action=action)
            np.testing.assert_array_equal(angles, SPECIAL)  # exact grid values, nothing else


def test_rotation_squared_loss_pareto_set_is_not_the_four_angles():
    """With Eq. 4.6 (squared) the symmetric-part eigenbasis beats theta = 0 on temporal sparsity."""
    angles = T.rotation_pareto_angles(720, temporal="squared")
    assert set(SPECIAL).issubset(set(angles.tolist())) and len(angles) > 4
    th = T.rotation_grid(720)
    obj = T.rotation_sparsity(th, temporal="squared")
    at0 = T.rotation_sparsity(0.0, temporal="squared").temporal
    assert obj.temporal.min() == pytest.approx(at0 / 2, rel=1e-4)  # 2 S~12^2 + H21^2 / 2
    # the Nash row+column players (Eqs. 4.29-4.30, diagonal included) fail for some H as well
    assert len(T.rotation_pareto_angles(720, [[0.5, 0.0], [2.0, 2.0]], temporal="nash")) > 4
    np.testing.assert_array_equal(T.rotation_pareto_angles(720, temporal="nash"), SPECIAL)


def test_rotation_action_objective_closed_form():
    th = T.rotation_grid(360)
    np.testing.assert_allclose(
        T.rotation_sparsity(th).action, 1 + np.abs(np.sin(2 * th)), atol=1e-9
    )


def test_pareto_mask_small_cases():
    F = np.array([[1, 2], [2, 1], [2, 2], [1, 2], [0, 5], [3, 0], [3, 3]])
    np.testing.assert_array_equal(T.pareto_mask(F), [1, 1, 0, 1, 1, 1, 0])
    assert T.pareto_mask(np.array([[1.0, 1.0], [1.0 + 1e-12, 1.0]]), atol=1e-9).all()
    assert not T.pareto_mask(np.array([[1.0, 1.0], [1.0 + 1e-12, 1.0]]))[1]
    # plain-loop equivalence on random data
    rng = np.random.default_rng(5)
    G = rng.integers(0, 4, (60, 3)).astype(float)
    slow = [not any(np.all(q <= p) and np.any(q < p) for q in G) for p in G]
    np.testing.assert_array_equal(T.pareto_mask(G), slow)


# ----------------------------------------------------------------------------- pitfalls (§4.2)
def test_svd_pitfall_zero_offdiag_for_all_penalties():
    rng = np.random.default_rng(6)
    for K in (2, 3, 5):
        for _ in range(5):
            H = rng.standard_normal((K, K))
            A, B = T.svd_pitfall(H)
            np.testing.assert_allclose(A @ A.T, np.eye(K), atol=1e-12)
            np.testing.assert_allclose(B @ B.T, np.eye(K), atol=1e-12)
            M = A @ H @ B.T
            assert T.L_temp(A, B, H) < 1e-20
            for pen in T.PENALTIES:
                assert T.offdiag_penalty(M, pen) < 1e-10, pen
                assert T.offdiag_penalty(H, pen) > 0.1, pen  # the identity basis is not sparse
            assert T.L_temp(np.eye(K), np.eye(K), H) == pytest.approx(
                T.offdiag_penalty(H, "squared")
            )


def test_offdiag_penalty_golden():
    M = np.array([[5.0, 1.0, -1.0], [0.0, 2.0, 0.0], [3.0, 0.0, 1.0]])
    assert T.offdiag_penalty(M, "squared") == pytest.approx(11.0)
    assert T.offdiag_penalty(M, "l1") == pytest.approx(5.0)
    assert T.offdiag_penalty(M, "l0") == 3.0
    assert T.offdiag_penalty(M, "hoyer") == pytest.approx(
        2.0 + 0.0 + 1.0
    )  # rows: (1,-1),(0,0),(3,0)


def test_temporal_descent_reaches_zero_loss_in_a_mixing_basis():
    res = T.temporal_descent(T.DEFAULT_DBN_H, steps=300, lr=0.5)
    assert res.loss.shape == res.mixing.shape == (301,)
    assert res.loss[0] == pytest.approx(T.L_temp(np.eye(3), np.eye(3), T.DEFAULT_DBN_H), rel=1e-5)
    assert res.loss[-1] < 1e-4 * res.loss[0]
    assert res.mixing[0] == pytest.approx(0.0, abs=1e-6) and res.mixing[-1] > 0.15
    assert T.L_temp(res.A, res.B, T.DEFAULT_DBN_H) < 1e-4 * res.loss[0]
    np.testing.assert_allclose(res.A @ res.A.T, np.eye(3), atol=1e-5)
    assert T.mixing_index(res.A) > 0.1 and T.mixing_index(res.B) > 0.1


def test_eigenbasis_drift_aligns_with_eigenvectors_not_identity():
    res = T.eigenbasis_drift(T.DEFAULT_M, steps=400, lr=0.5)
    assert res.alignment_identity[0] == pytest.approx(1.0) and res.alignment_eigen[0] < 0.9
    assert res.alignment_eigen[-1] > 0.99
    assert res.alignment_identity[-1] < 0.9
    assert res.loss[-1] < 1e-4 * res.loss[0]
    cos = np.abs(res.W @ res.eigenvectors)
    assert np.all(cos.max(axis=1) > 0.99)
    # from data: the least-squares cross-Hessian of a simulated DBN drifts the same way
    sampled = T.eigenbasis_drift(T.DEFAULT_M, steps=400, lr=0.5, n_samples=5000, seed=0)
    assert sampled.alignment_eigen[-1] > 0.99 and sampled.alignment_identity[-1] < 0.9


def test_action_pitfall():
    rng = np.random.default_rng(7)
    for K in (2, 3, 6):
        for target in (0, K - 1):
            d = rng.standard_normal(K)
            W = T.action_pitfall(d, target=target)
            np.testing.assert_allclose(W @ W.T, np.eye(K), atol=1e-12)
            z = W @ d
            assert abs(z[target]) == pytest.approx(np.linalg.norm(d))
            assert np.count_nonzero(np.abs(z) > 1e-12) == 1
    W = T.action_pitfall([0.0, 2.0, 0.0], target=0)  # a sparse Delta too
    np.testing.assert_allclose(W @ [0.0, 2.0, 0.0], [2.0, 0.0, 0.0], atol=1e-12)


# ----------------------------------------------------------------------------- sparsity game
G3 = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 1]])  # chain s1 -> s2 -> s3, self loops


def test_row_floors_golden():
    C = np.array([[1, 1, 0], [0, 1, 0], [1, 0, 1]])
    np.testing.assert_array_equal(T.row_floors(C, G3), [2, 2, 3])
    np.testing.assert_array_equal(T.row_floors(np.eye(3), G3), [1, 2, 2])
    np.testing.assert_array_equal(T.row_floors(np.ones((3, 3)), G3), [3, 3, 3])
    C2 = np.array([[1, 0, 0], [-0.3, 2, 0], [0, 0, 1]])  # G1 subset G2: harmless
    np.testing.assert_array_equal(T.row_floors(C2, G3), [1, 2, 2])


def test_preserving_classification_golden():
    C = np.array([[1, 1, 0], [1, 1, 0], [1, 0, 1]])
    cls = T.preserving_entries(C, G3)
    np.testing.assert_array_equal(cls.preserving, [[0, 0, 0], [1, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(cls.non_preserving, [[0, 1, 0], [0, 0, 0], [1, 0, 0]])
    assert not T.is_G_preserving(C, G3)
    assert T.is_G_preserving([[1, 0, 0], [1, 1, 0], [0, 0, 1]], G3)
    fixed = T.row_local_fix(C, G3)  # first row with a non-preserving entry: row 0
    np.testing.assert_array_equal(fixed, [[1, 0, 0], [1, 1, 0], [1, 0, 1]])
    np.testing.assert_array_equal(T.row_floors(fixed, G3), [1, 2, 3])  # row 0 drops, others fixed
    np.testing.assert_array_equal(T.row_floors(C, G3), [2, 2, 3])
    fixed2 = T.row_local_fix(C, G3, j=2)
    np.testing.assert_array_equal(T.row_floors(fixed2, G3), [2, 2, 2])


def test_enumeration_counts():
    for K in (1, 2, 3, 4):
        P = T.enumerate_patterns(K)
        assert P.shape == (2 ** (K * (K - 1)), K, K)
        assert P[:, np.arange(K), np.arange(K)].all()
        assert len(np.unique(P.reshape(len(P), -1), axis=0)) == len(P)
        np.testing.assert_array_equal(P[0], np.eye(K, dtype=bool))
    # structurally invertible patterns = 0/1 matrices with a non-zero permanent (OEIS A088672)
    assert [len(T.enumerate_invertible_patterns(K)) for K in (1, 2, 3, 4)] == [1, 7, 247, 37823]
    # plain-loop check for K = 3: generic random values on the support are invertible
    rng = np.random.default_rng(10)
    slow = sum(
        abs(np.linalg.det(np.array(P) * rng.uniform(1, 2, (3, 3)))) > 1e-9
        for P in _all_binary(3, 3)
    )
    assert slow == 247


def _all_binary(K, d):
    for code in range(2 ** (K * d)):
        yield ((code >> np.arange(K * d)) & 1).reshape(K, d)


def test_theorem_exhaustive_small_K():
    n = 0
    for K, d in [(1, 1), (1, 2), (2, 2), (2, 3), (3, 3)]:
        for G in _all_binary(K, d):
            r = T.check_theorem(G)
            assert r["holds"], (G, r)
            assert r["pareto_floor_vectors"] == [tuple(G.sum(1))]
            n += 1
    assert n == 2 + 4 + 16 + 64 + 512


def test_theorem_exhaustive_with_permutations():
    for K in (1, 2, 3):
        for G in _all_binary(K, K):
            r = T.check_theorem(G, permutations=True)
            assert r["holds"], (G, r)


def test_theorem_random_K4_including_identical_rows():
    rng = np.random.default_rng(8)
    nontrivial = 0
    for i in range(30):
        G = rng.integers(0, 2, (4, int(rng.integers(4, 7))))
        if i % 3 == 0:
            G[1] = G[0]  # identical rows: preserving off-diagonals in both directions
        if i % 5 == 0:
            G[3] = 0  # an empty row is a subset of every row
        r = T.check_theorem(G)
        assert r["holds"] and r["n_pareto"] == r["n_preserving"], (G, r)
        nontrivial += r["n_nontrivial_pareto"] > 0
        if i < 3:
            assert T.check_theorem(G, permutations=True)["holds"]
    assert nontrivial >= 10  # the equality is exercised beyond the identity pattern


def test_identical_rows_give_non_identity_pareto_points():
    G = np.array([[1, 1, 0], [1, 1, 0], [0, 0, 1]])
    res = T.pareto_patterns(G)
    assert len(res.patterns) == 4  # C_12, C_21 free, rest zero
    assert np.all(res.floors == [2, 2, 1])


def test_composite_game():
    # lower-triangular DBN with an action on both factors (the "coupled actions" ambiguity):
    # the row game keeps C_21 (G_1 subset G_2), the column players remove it
    G_z, G_a = np.array([[1, 0], [1, 1]]), np.array([[1], [1]])
    r = T.composite_game(G_a, G_z)
    assert r["holds"] and r["strictly_stronger"]
    assert r["n_pareto"] == 1 and r["n_pareto_row_game"] == 2
    np.testing.assert_array_equal(r["row_game_only_patterns"][0], [[1, 0], [1, 1]])
    # an action on s1 only (Eq. 4.3) already pins the basis in the row game
    r2 = T.composite_game(np.array([[1], [0]]), G_z)
    assert r2["holds"] and r2["n_pareto"] == r2["n_pareto_row_game"] == 1
    rng = np.random.default_rng(9)
    for K in (2, 3, 3, 3, 4, 4):
        G_z = rng.integers(0, 2, (K, K))
        G_z[np.arange(K), np.arange(K)] = 1
        G_a = rng.integers(0, 2, (K, int(rng.integers(0, 3))))
        assert T.composite_game(G_a, G_z)["holds"]


# ----------------------------------------------------------------------------- bargaining
def test_nbs_on_a_linear_front():
    t = np.linspace(0, 1, 1001)
    pts = np.stack([t, 1 - t], 1)
    np.testing.assert_allclose(T.nash_bargaining_solution(pts, [0, 0]).point, [0.5, 0.5])
    np.testing.assert_allclose(T.nash_bargaining_solution(pts, [0.2, 0]).point, [0.6, 0.4])
    front = T.nash_bargaining_solution(lambda s: np.stack([s, 1 - s], 1), [0, 0], n_grid=101)
    np.testing.assert_allclose(front.point, [0.5, 0.5])
    # affine invariance (an NBS axiom): rescale and shift player 1, same choice
    scaled = pts * [3.0, 1.0] + [2.0, 0.0]
    assert (
        T.nash_bargaining_solution(scaled, [2.0, 0.0]).index
        == T.nash_bargaining_solution(pts, [0, 0]).index
    )


def test_weighted_sums_pick_corners_nbs_does_not():
    pts, d = T.demo_front()
    nbs = T.nash_bargaining_solution(pts, d)
    np.testing.assert_allclose(nbs.point, [0.25, 0.25])
    assert np.all(nbs.point > d)
    for w1 in np.linspace(0, 1, 21):
        ws = T.weighted_sum_solution(pts, [w1, 1 - w1])
        assert np.any(ws.point == d), (w1, ws.point)  # one player left at its disagreement value
    # the log objective (Eq. 4.31) agrees with the product's argmax
    vals = np.asarray(T.log_nash_objective(jnp.asarray(pts), jnp.asarray(d)))
    assert int(np.argmax(vals)) == nbs.index


def test_log_nash_objective_guard():
    d = jnp.zeros(2)
    f = lambda s: T.log_nash_objective(s, d, eps=1e-6)  # noqa: E731
    assert float(f(jnp.array([0.5, 0.25]))) == pytest.approx(np.log(0.125), rel=1e-5)
    for s in ([1.0, 0.0], [1.0, -0.5], [0.0, 0.0]):
        v, g = f(jnp.array(s)), jax.grad(f)(jnp.array(s))
        assert np.isfinite(float(v)) and np.all(np.isfinite(np.asarray(g)))
        assert float(g[1]) > 0  # the gradient pushes the worst-off player up
    assert float(f(jnp.array([1.0, 0.0]))) == pytest.approx(np.log(1e-6) - 1.5, rel=1e-5)
    assert float(f(jnp.array([1.0, -0.5]))) < float(f(jnp.array([1.0, 0.0])))  # monotone past d


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "call",
    [
        lambda: T.rotated_cross_hessian(np.eye(3), 0.1),
        lambda: T.rotated_cross_hessian([[1.0, np.nan], [0, 1]], 0.1),
        lambda: T.rotation_sparsity(0.1, temporal="frobenius"),
        lambda: T.rotation_grid(10),
        lambda: T.pareto_mask(np.ones(3)),
        lambda: T.pareto_mask([[np.nan, 1.0]]),
        lambda: T.svd_pitfall(np.ones((2, 3))),
        lambda: T.offdiag_penalty(np.eye(2), "l2"),
        lambda: T.L_temp(np.eye(2), np.eye(3), np.eye(2)),
        lambda: T.temporal_descent(np.zeros((2, 2))),
        lambda: T.temporal_descent(np.eye(2), steps=0),
        lambda: T.eigenbasis_drift(np.eye(2), sigma=0.0),
        lambda: T.action_pitfall(np.zeros(3)),
        lambda: T.action_pitfall([1.0, 2.0], target=2),
        lambda: T.enumerate_patterns(6),
        lambda: T.enumerate_invertible_patterns(5),
        lambda: T.row_floors(np.array([[0, 1], [1, 1]]), np.eye(2)),  # zero diagonal
        lambda: T.row_floors(np.eye(3), np.eye(2)),
        lambda: T.is_G_preserving(np.eye(2), [[0.5, 1], [0, 1]]),
        lambda: T.check_theorem(np.ones((6, 2))),
        lambda: T.check_theorem(np.ones((5, 2)), permutations=True),
        lambda: T.composite_game(np.ones((2, 1)), np.ones((2, 3))),
        lambda: T.nash_bargaining_solution(np.array([[0.0, 1.0], [1.0, 0.0]]), [0, 0]),
        lambda: T.nash_bargaining_solution(np.ones((3, 2)), [0, 0, 0]),
        lambda: T.weighted_sum_solution(np.ones((3, 2)), [-1, 2]),
        lambda: T.log_nash_objective(jnp.ones(2), jnp.zeros(2), eps=0.0),
    ],
)
def test_bad_input_raises_value_error(call):
    with pytest.raises(ValueError):
        call()
