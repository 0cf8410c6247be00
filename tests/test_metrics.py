"""Tests of actlib.metrics: golden values, properties, equivalence with plain loops, bad inputs."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import stats

from actlib import metrics as M

N = 2000
FAST = {"steps": 400}  # MLP settings for tests that do not need the default's fit quality


def _uniform(n=N, k=3, seed=0):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, k))


def _rotation(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, s], [-s, c]])


def _grid(n=N, side=6, seed=0):
    """n samples of a side x side discrete grid, states drawn uniformly."""
    g = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)
    return g[np.random.default_rng(seed).integers(0, len(g), n)].astype(float)


# ---------------------------------------------------------------------------- r2_matrix


def test_identity_gives_perfect_scores():
    s = _uniform()
    R = M.r2_matrix(s, s)
    assert R.shape == (3, 3) and R.dtype == np.float64
    sc = M.factorization_scores(R)
    assert sc["diag"] > 0.99
    assert sc["off_mean"] < 0.01 and sc["off_max"] < 0.02 and sc["off_ch3"] < 0.02


def test_45_degree_rotation_of_continuous_factors_is_entangled():
    s = _uniform(k=2)
    exact45 = np.array([[1.0, 1.0], [-1.0, 1.0]]) / math.sqrt(2.0)
    R = M.r2_matrix(s @ exact45, s)
    sc = M.factorization_scores(R)
    # each latent explains about half of each factor's variance (uniform factors: ~0.5)
    assert 0.3 < R.min() and R.max() < 0.7
    assert sc["diag"] < 0.7 and sc["off_max"] > 0.3 and sc["off_ch3"] > 0.3


def test_permuted_warped_copy_is_recovered_by_alignment():
    s = _uniform()
    # latent 0 <- factor 2, latent 1 <- factor 0, latent 2 <- factor 1, monotone warps
    z = np.column_stack([s[:, 2] ** 3, np.exp(s[:, 0]), np.tanh(2.0 * s[:, 1])])
    R = M.r2_matrix(z, s)
    aligned, perm = M.hungarian_align(R)
    np.testing.assert_array_equal(perm, [1, 2, 0])
    np.testing.assert_array_equal(aligned, R[[1, 2, 0]])
    sc = M.factorization_scores(R)
    assert sc["diag"] > 0.97 and sc["off_max"] < 0.02


def test_linear_regressor_matches_sklearn_on_each_pair():
    from sklearn.linear_model import LinearRegression
    from sklearn.metrics import r2_score

    rng = np.random.default_rng(1)
    s = _uniform(k=3, seed=1)
    z = s @ rng.normal(size=(3, 4)) + 0.3 * rng.normal(size=(N, 4))
    R = M.r2_matrix(z, s, regressor="linear", clip=False, seed=3)
    tr, te = M._split(N, 0.25, 3)
    want = np.empty((4, 3))
    for i in range(4):
        for j in range(3):
            fit = LinearRegression().fit(z[tr, i : i + 1], s[tr, j])
            want[i, j] = r2_score(s[te, j], fit.predict(z[te, i : i + 1]))
    np.testing.assert_allclose(R, want, atol=1e-10)


def test_block_r2_matches_sklearn_summed_over_block_columns():
    from sklearn.linear_model import LinearRegression

    rng = np.random.default_rng(2)
    s = _uniform(k=4, seed=2)
    z = s @ rng.normal(size=(4, 4)) + 0.2 * rng.normal(size=(N, 4))
    blocks = [[0, 1], [2, 3]]
    R = M.r2_matrix(z, s, z_blocks=blocks, s_blocks=2, regressor="linear", clip=False)
    tr, te = M._split(N, 0.25, 0)
    mu, sd = s[tr].mean(0), s[tr].std(0)
    ys = (s - mu) / sd
    want = np.empty((2, 2))
    for i, bi in enumerate(blocks):
        for j, bj in enumerate(blocks):
            fit = LinearRegression().fit(z[tr][:, bi], ys[tr][:, bj])
            sse = ((fit.predict(z[te][:, bi]) - ys[te][:, bj]) ** 2).sum()
            sst = ((ys[te][:, bj] - ys[te][:, bj].mean(0)) ** 2).sum()
            want[i, j] = 1.0 - sse / sst
    np.testing.assert_allclose(R, want, atol=1e-10)
    # a rank-3 array [N, K, d_block] means the same blocks
    R3 = M.r2_matrix(z.reshape(N, 2, 2), s.reshape(N, 2, 2), regressor="linear", clip=False)
    np.testing.assert_allclose(R3, R, atol=1e-12)


def test_block_mlp_identifies_rotated_blocks():
    """A latent block that is an invertible (rotated) copy of a factor block scores 1 (§6.7.2)."""
    s = _uniform(k=4)
    rot = np.zeros((4, 4))
    rot[:2, 2:] = _rotation(0.7)  # latent block 1 <- factor block 0
    rot[2:, :2] = _rotation(-0.4)  # latent block 0 <- factor block 1
    R = M.r2_matrix(s @ rot, s, z_blocks=2, s_blocks=2)
    assert R.shape == (2, 2)
    assert R[0, 1] > 0.97 and R[1, 0] > 0.97 and R[0, 0] < 0.02 and R[1, 1] < 0.02


def test_mlp_joint_fit_equals_plain_loop_over_pairs():
    """All pairs trained in one program give the same R² as one pair at a time."""
    rng = np.random.default_rng(3)
    s = _uniform(n=600, k=3, seed=3)
    z = np.tanh(2.0 * s) + 0.1 * rng.normal(size=s.shape)
    kw = dict(
        regressor="mlp",
        test_fraction=0.25,
        seed=0,
        clip=False,
        hidden=32,
        steps=200,
        batch_size=256,
        learning_rate=1e-2,
        activation="tanh",
        knn_neighbors=10,
    )
    R = M.r2_matrix(z, s, **kw)
    opts = M.RegressorSettings(**kw)
    loop = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            pair = ([np.array([i])], [np.array([j])], np.array([3 * i + j]))
            loop[i, j] = M._pair_r2(z, s, *pair, opts)[0]
    np.testing.assert_allclose(R, loop, atol=1e-5)


def test_regressor_settings_defaults_are_the_r2_functions_defaults():
    import dataclasses
    import inspect

    want = {f.name: f.default for f in dataclasses.fields(M.RegressorSettings)}
    for fn in (M.r2_matrix, M.baseline_r2):
        params = inspect.signature(fn).parameters
        got = {name: params[name].default for name in want}
        assert got == want, fn.__name__
    assert M._Opts is M.RegressorSettings


def test_r2_matrix_is_deterministic_given_seed():
    rng = np.random.default_rng(4)
    s = _uniform(k=2, seed=4)
    z = s + 0.3 * rng.normal(size=s.shape)
    a = M.r2_matrix(z, s, seed=7)
    b = M.r2_matrix(z, s, seed=7)
    c = M.r2_matrix(z, s, seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_clip_and_dead_latent():
    s = _uniform(k=2)
    z = np.column_stack([s[:, 0], np.zeros(N), np.random.default_rng(5).normal(size=N)])
    R = M.r2_matrix(z, s, regressor="linear", clip=False)
    assert (R[2] < 0).any()  # pure noise latent: slightly worse than the mean on the test split
    Rc = M.r2_matrix(z, s, regressor="linear")
    assert Rc.min() >= 0.0
    np.testing.assert_allclose(Rc[1], 0.0, atol=1e-12)  # a constant latent explains nothing


def test_knn_regressor_runs_and_agrees_on_a_clean_case():
    s = _uniform(k=2)
    R = M.r2_matrix(s[:, ::-1], s, regressor="knn")
    assert R[0, 1] > 0.99 and R[1, 0] > 0.99 and R[0, 0] < 0.05


def test_rotated_grid_leakage():
    """docs/ARCHITECTURE.md "Metrics notes": on a slightly rotated *discrete* grid a flexible regressor
    separates every state along one latent and "predicts" the other factor.

    Observed with N=2000 on a 6x6 grid rotated by 0.05 rad (the latent mixes 5% of the other
    axis), seeds 0-2: k-NN (k=10) reports off-diagonal R² of 1.00, the default MLP (32 tanh
    units, 1000 Adam steps) 0.001-0.008 and the linear regressor 0.00-0.01 (the linear leak,
    sin² ≈ 0.0025, plus noise).  ``axis_leak`` reports the mixing exactly (next test).
    """
    s = _grid()
    z = s @ _rotation(0.05)
    mlp = M.factorization_scores(M.r2_matrix(z, s))
    knn = M.factorization_scores(M.r2_matrix(z, s, regressor="knn"))
    assert mlp["diag"] > 0.99 and mlp["off_max"] < 0.05
    assert knn["off_max"] > 0.8  # k-NN reads the other factor off the grid structure
    # 45 degrees on the grid: one latent sees only x - y, every regressor reports entanglement
    exact45 = np.array([[1.0, 1.0], [-1.0, 1.0]]) / math.sqrt(2.0)
    sc = M.factorization_scores(M.r2_matrix(s @ exact45, s))
    assert sc["diag"] < 0.7 and sc["off_max"] > 0.3


def test_axis_leak_golden_on_rotated_grid():
    rng = np.random.default_rng(6)
    s0 = _grid(n=500, seed=6)
    step = np.eye(2)[rng.integers(0, 2, 500)] * rng.choice([-1.0, 1.0], (500, 1))
    s1 = s0 + step
    rot = _rotation(0.05)
    L = M.axis_leak(s0 @ rot, s1 @ rot, s0, s1)
    c, si = math.cos(0.05), math.sin(0.05)
    want = np.array([[c, si], [si, c]]) / (c + si)
    np.testing.assert_allclose(L, want, atol=1e-12)
    # a factor that never moves alone gives a NaN column and a warning
    with pytest.warns(RuntimeWarning, match="never change alone"):
        L2 = M.axis_leak(s0, s0 + np.array([1.0, 0.0]), s0, s0 + np.array([1.0, 0.0]))
    assert np.isnan(L2[:, 1]).all() and np.allclose(L2[:, 0], [1.0, 0.0])


# ---------------------------------------------------------------------------- alignment, scores


def test_hungarian_align_rectangular():
    R = np.array([[0.1, 0.9], [0.2, 0.1], [0.8, 0.3]])  # 3 latents, 2 factors
    aligned, perm = M.hungarian_align(R)
    np.testing.assert_array_equal(perm, [2, 0, 1])  # matched rows first, unmatched appended
    np.testing.assert_array_equal(aligned, R[perm])
    aligned_t, perm_t = M.hungarian_align(R.T)  # 2 latents, 3 factors: one factor has no latent
    # best: latent 1 -> factor 0 (0.9), latent 0 -> factor 2 (0.8); factor 1 gets a zero row
    np.testing.assert_array_equal(perm_t, [1, -1, 0])
    np.testing.assert_array_equal(aligned_t, [[0.9, 0.1, 0.3], [0, 0, 0], [0.1, 0.2, 0.8]])
    sc = M.factorization_scores(R.T)
    assert sc["diag"] == pytest.approx((0.9 + 0.0 + 0.8) / 3)


def _scores_loop(R):
    """Plain-Python reference of factorization_scores(R, align=False) for K_z >= K_s."""
    kz, ks = len(R), len(R[0])
    diag = sum(R[i][i] for i in range(ks)) / ks
    off_ch3 = 0.0
    for i in range(ks):
        total = sum(R[i][j] for j in range(ks))
        off_ch3 += (1.0 - R[i][i] / total) if total > 0 else 0.0
    offs = [R[i][j] for i in range(kz) for j in range(ks) if i != j or i >= ks]
    return {
        "diag": diag,
        "off_ch3": off_ch3 / ks,
        "off_mean": sum(offs) / len(offs),
        "off_max": max(offs),
    }


@pytest.mark.parametrize("shape", [(4, 4), (5, 3)])
def test_factorization_scores_match_plain_loop(shape):
    R = np.random.default_rng(7).uniform(size=shape)
    R[1] = 0.0  # an all-zero row exercises the guard
    got = M.factorization_scores(R, align=False)
    assert got == pytest.approx(_scores_loop(R.tolist()))
    aligned, _ = M.hungarian_align(R)
    assert M.factorization_scores(R) == pytest.approx(_scores_loop(aligned.tolist()))


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, (4, 3), elements=st.floats(0, 1)), st.permutations(range(4)))
def test_scores_are_invariant_to_latent_order(R, order):
    a = M.factorization_scores(R)
    b = M.factorization_scores(R[list(order)])
    assert a["diag"] == pytest.approx(b["diag"])
    assert 0.0 <= M.modularity(R) <= 1.0 + 1e-12
    assert 0.0 <= M.compactness(R) <= 1.0 + 1e-12


def test_off_ch3_lower_bound_is_reached_and_errors_are_clear():
    tight = np.array([[1.0, 1.0], [0.0, 1.0]])  # the bound's equality case: m = 1, R_ii = 1
    scores = M.factorization_scores(tight, align=False)
    assert scores["off_ch3"] == pytest.approx(0.25) == M.off_ch3_lower_bound(scores["off_max"], 2)
    np.testing.assert_allclose(M.off_ch3_lower_bound([0.0, 0.348], 6), [0.0, 0.029])
    for bad_k in (1, 2.0, True):
        with pytest.raises(ValueError, match="k must be an integer"):
            M.off_ch3_lower_bound(0.5, bad_k)
    for bad_m in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match=r"off_max must lie in \[0, 1\]"):
            M.off_ch3_lower_bound(bad_m, 3)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(arrays(np.float64, st.sampled_from([(2, 2), (3, 3), (6, 6), (7, 7)]), elements=st.floats(0, 1)))
def test_off_ch3_never_falls_below_its_lower_bound(R):
    scores = M.factorization_scores(R)
    assert scores["off_ch3"] >= M.off_ch3_lower_bound(scores["off_max"], R.shape[0]) - 1e-12


def test_corrected_r2_golden():
    R = np.array([[0.9, 0.3], [0.2, 0.8]])
    b = np.array([0.2, 0.5])
    got = M.corrected_r2(R, baseline=b)
    np.testing.assert_allclose(got, [[0.7 / 0.8, 0.0], [0.0, 0.3 / 0.5]])
    with pytest.warns(RuntimeWarning, match=r"fully predictable"):
        got = M.corrected_r2(R, baseline=[0.2, 1.0])
    np.testing.assert_allclose(got[:, 1], 0.0)
    np.testing.assert_allclose(got[:, 0], [0.875, 0.0])


def test_baseline_r2_detects_dependent_factors():
    rng = np.random.default_rng(8)
    a = rng.uniform(-1, 1, (N, 2))
    s = np.column_stack([a, a.sum(1) + 0.1 * rng.normal(size=N)])  # s2 ~ s0 + s1
    b = M.baseline_r2(s, regressor="linear")
    assert b.shape == (3,) and b.min() > 0.4 and b[2] > 0.9
    b_indep = M.baseline_r2(_uniform(), **FAST)
    assert b_indep.max() < 0.02
    assert M.baseline_r2(_uniform(k=1), regressor="linear").tolist() == [0.0]
    # s= computes the baselines with the given regressor
    R = np.full((3, 3), 0.5)
    np.testing.assert_allclose(
        M.corrected_r2(R, s, regressor="linear"), M.corrected_r2(R, baseline=b)
    )


# ---------------------------------------------------------------------------- modularity, compactness


def test_modularity_compactness_golden():
    eye = np.eye(4)
    assert M.modularity(eye) == pytest.approx(1.0)
    assert M.compactness(eye) == pytest.approx(1.0)
    uniform = np.full((3, 3), 0.4)
    assert M.modularity(uniform) == pytest.approx(0.0)
    assert M.compactness(uniform) == pytest.approx(0.0)
    # one code capturing two factors equally: theta = 1, delta = (0 + 1 + 0) / (1 * 2) = 1/2
    two = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    assert M.modularity(two) == pytest.approx((0.5 + 1.0) / 2)
    # one factor shared equally by two of three codes: C_0 = 1 - log(2)/log(3), C_1 = 1
    split = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    c0 = 1.0 - math.log(2) / math.log(3)
    assert M.compactness(split) == pytest.approx(2 / 3 * c0 + 1 / 3 * 1.0)
    # scale invariance, and dead latents: a zero row scores 0 in the modularity mean
    assert M.modularity(3.0 * two) == pytest.approx(M.modularity(two))
    assert M.modularity(np.vstack([eye, np.zeros(4)])) == pytest.approx(4 / 5)
    assert M.compactness(np.zeros((2, 2))) == 0.0


# ---------------------------------------------------------------------------- mutual information


def test_mi_matrix_gaussian_golden():
    rng = np.random.default_rng(9)
    rho = 0.8
    x = rng.normal(size=(3000, 2))
    s = x[:, :1]
    z = np.column_stack([rho * x[:, 0] + math.sqrt(1 - rho**2) * x[:, 1], rng.normal(size=3000)])
    mi = M.mi_matrix(s, z)
    assert mi.shape == (1, 2)
    assert mi[0, 0] == pytest.approx(-0.5 * math.log(1 - rho**2), abs=0.05)  # 0.511 nats
    assert mi[0, 1] < 0.03
    np.testing.assert_array_equal(mi, M.mi_matrix(s, z))  # deterministic


# ---------------------------------------------------------------------------- statistics


def test_iqm_iqr_mean_ci95_nmse_by_hand():
    x = np.array([8.0, 1, 7, 2, 6, 3, 5, 4])
    iqm, iqr = M.iqm_iqr(x)
    assert iqm == pytest.approx(np.mean([3, 4, 5, 6]))
    assert iqr == pytest.approx(np.percentile(x, 75) - np.percentile(x, 25))
    assert iqm == pytest.approx(stats.trim_mean(x, 0.25))
    y = np.array([0.52, 0.48, 0.61, 0.45, 0.49])
    mean, half = M.mean_ci95(y)
    lo, hi = stats.t.interval(0.95, len(y) - 1, loc=y.mean(), scale=stats.sem(y))
    assert mean == pytest.approx(y.mean()) and half == pytest.approx((hi - lo) / 2)
    m1, h1 = M.mean_ci95([0.3])
    assert m1 == 0.3 and math.isnan(h1)
    t = np.random.default_rng(10).normal(size=(50, 2)) * [1.0, 10.0]
    assert M.nmse(np.broadcast_to(t.mean(0), t.shape), t) == pytest.approx(1.0)
    assert M.nmse(t, t) == 0.0
    per = M.nmse(t + [0.5, 0.0], t, per_column=True)
    np.testing.assert_allclose(per, [0.25 / t[:, 0].var(), 0.0])


# ---------------------------------------------------------------------------- bad inputs

_S = _uniform(n=40, k=2)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: M.r2_matrix(np.where(_S > 0.9, np.nan, _S), _S), r"z must be finite.*NaN/Inf"),
        (lambda: M.r2_matrix(_S, np.where(_S > 0.9, np.inf, _S)), r"s must be finite"),
        (lambda: M.r2_matrix(_S[:, 0], _S), r"z must have shape \[N, K\].*rank 1"),
        (lambda: M.r2_matrix(_S, _S[:30]), r"same number of samples.*z has N=40, s has N=30"),
        (lambda: M.r2_matrix(_S[:5], _S[:5]), r"at least N=8 samples.*got N=5"),
        (lambda: M.r2_matrix(np.zeros((40, 0)), _S), r"at least one column \(K >= 1\)"),
        (lambda: M.r2_matrix(_S, _S, regressor="gbm"), r"unknown regressor 'gbm'.*'mlp'"),
        (lambda: M.r2_matrix(_S, _S, activation="gelu"), r"unknown activation"),
        (lambda: M.r2_matrix(_S, _S, steps=0), r"steps must be a positive integer"),
        (lambda: M.r2_matrix(_S, _S, test_fraction=1.5), r"test_fraction must lie in \(0, 1\)"),
        (lambda: M.r2_matrix(_S, np.ones((40, 2))), r"columns \[0, 1\] are constant"),
        (lambda: M.r2_matrix(_S, _S, z_blocks=[[0, 2]]), r"outside \[0, 2\)"),
        (lambda: M.r2_matrix(_S, _S, z_blocks=3), r"block size dividing"),
        (lambda: M.r2_matrix(_S, _S, s_blocks=[[]]), r"s_blocks\[0\] is empty"),
        (lambda: M.r2_matrix(_S.reshape(40, 1, 2), _S, z_blocks=1), r"must be None when"),
        (lambda: M.hungarian_align(np.ones(3)), r"2-D matrix.*got shape \(3,\)"),
        (lambda: M.hungarian_align(np.zeros((0, 2))), r"non-empty"),
        (lambda: M.factorization_scores([[0.5, -0.1]]), r"non-negative.*-0.1"),
        (lambda: M.modularity([[0.5, -0.1]]), r"importance must be non-negative"),
        (lambda: M.compactness([[np.nan]]), r"importance must be finite"),
        (lambda: M.corrected_r2(np.eye(2)), r"exactly one of s .* or baseline="),
        (lambda: M.corrected_r2(np.eye(2), baseline=[0.1]), r"one value per column of R \(2\)"),
        (lambda: M.corrected_r2(np.eye(2), baseline=[0.1, 1.2]), r"must lie in \[0, 1\]"),
        (lambda: M.baseline_r2(_S[:4]), r"at least N=8"),
        (lambda: M.mi_matrix(_S, _S[:10]), r"same number of samples"),
        (lambda: M.mi_matrix(_S[:3], _S[:3]), r"more samples than n_neighbors=3"),
        (lambda: M.axis_leak(_S, _S[:, :1], _S, _S), r"equal shapes"),
        (lambda: M.iqm_iqr([]), r"at least 1 value"),
        (lambda: M.mean_ci95([[1.0, 2.0]]), r"1-D array"),
        (lambda: M.nmse(_S, _S[:, :1]), r"same shape"),
        (lambda: M.nmse(_S, np.ones_like(_S)), r"target must vary|columns \[0, 1\] are constant"),
        (lambda: M.r2_matrix("abc", _S), r"numeric array"),
        (lambda: M.r2_matrix(_S.astype(complex), _S), r"real-valued.*complex"),
        (lambda: M.modularity(np.eye(2, dtype=complex)), r"real-valued.*complex"),
        (lambda: M.r2_matrix(_S.astype(object), _S), r"^z must be a numeric array; got dtype object"),
        (lambda: M.compactness(np.eye(2).astype(object)), r"^importance must be a numeric array; got dtype object"),
        (lambda: M.corrected_r2(np.eye(2), baseline=[0.1, 0.2], eps=-1.0), r"^eps must be a finite number >= 0"),
        (lambda: M.corrected_r2(np.eye(2), baseline=[0.1, 0.2], eps=np.nan), r"^eps must be a finite number >= 0"),
        (lambda: M.factorization_scores(np.eye(2), align="no"), r"^align must be True or False; got 'no'"),
        (lambda: M.axis_leak(_S, _S + 1, _S, _S + 1, atol=-1.0), r"^atol must be a finite number >= 0"),
        (lambda: M.axis_leak(_S, _S + 1, _S, _S + 1, atol=np.nan), r"^atol must be a finite number >= 0"),
        (lambda: M.nmse(_S, _S + 0.1, per_column="yes"), r"^per_column must be True or False; got 'yes'"),
        (lambda: M.mi_matrix(_S, _S, seed=-1), r"^seed must be an integer in \[0, 4294967295\]; got -1"),
        (lambda: M.mi_matrix(_S, _S, seed=2**32), r"^seed must be an integer in \[0, 4294967295\]"),
    ],
)
def test_bad_inputs_raise_informative_value_error(call, match):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # fail on warnings: validation must come first
        with pytest.raises(ValueError, match=match):
            call()


def test_seed_spread_uses_an_interval_only_from_three_seeds():
    from actlib.metrics import mean_ci95, seed_spread

    five = np.array([0.2, 0.4, 0.3, 0.5, 0.1])
    assert seed_spread(five) == (*mean_ci95(five), "95% CI, n = 5")
    mean, spread, label = seed_spread([0.1, 0.7])
    assert (mean, label) == (pytest.approx(0.4), "std, n = 2")
    assert spread == pytest.approx(np.std([0.1, 0.7], ddof=1))
    assert mean_ci95([0.1, 0.7])[1] > 1.0 > spread, "the 2-seed t-interval runs past [0, 1]; the std does not"
    one = seed_spread([0.3])
    assert one[0] == 0.3 and np.isnan(one[1]) and one[2] == "one seed"
    with pytest.raises(ValueError, match="x"):
        seed_spread([])


def test_mi_matrix_refuses_a_seed_that_is_not_an_integer_naming_seed():
    """scikit-learn's "The 'random_state' parameter of mutual_info_regression ..." named no argument of ours."""
    for bad in (1.5, True, "0"):
        with pytest.raises(TypeError, match=r"^seed must be an integer in \[0, 4294967295\]; got "):
            M.mi_matrix(_S, _S, seed=bad)
    assert np.array_equal(M.mi_matrix(_S, _S, seed=np.int64(1)), M.mi_matrix(_S, _S, seed=1))
