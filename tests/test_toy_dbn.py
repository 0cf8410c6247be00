"""Tests of actlib.envs.toy_dbn: graphs, closed-form derivatives, dynamics, observations, API."""


import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from actlib.data import Transitions
from actlib.envs import ALL_ENV_NAMES, DBN_ENV_NAMES, ENV_NAMES, GYM_IDS, collect, make
from actlib.envs.toy_dbn import (
    DBN_DOMAINS,
    DOMAIN_NAMES,
    get_domain,
    mean_next_state,
    true_cross_hessian,
    true_score_difference,
)

I4 = np.eye(4, dtype=int)
GOLDEN_G_Z = {
    "diagonal": I4,
    "lower_triangular": [[1, 0, 0, 0], [1, 1, 0, 0], [0, 1, 1, 0], [0, 0, 1, 1]],
    "coupled_actions": [[1, 0, 0, 0], [1, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]],
    "dense_dag": [[1, 0, 0, 0], [1, 1, 0, 0], [1, 1, 1, 0], [1, 1, 1, 1]],
    "two_cycle": [[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]],
}
GOLDEN_G_A = {
    "diagonal": I4, "lower_triangular": I4, "dense_dag": I4, "two_cycle": I4,
    "coupled_actions": [[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
}
# The seeded edge weights w_ij (i, j, value): pinned so that cached results stay valid.
GOLDEN_W = {
    "diagonal": [],
    "lower_triangular": [(1, 0, 0.820), (2, 1, 0.710), (3, 2, 0.710)],
    "coupled_actions": [(1, 0, 0.979), (3, 2, -1.205)],
    "dense_dag": [(1, 0, 1.208), (2, 0, -0.946), (2, 1, -0.810), (3, 0, 0.906), (3, 1, -1.169),
                  (3, 2, 0.935)],
    "two_cycle": [(0, 1, 0.708), (1, 0, -1.198), (3, 2, -1.128)],
}


def _random_states(n=64, seed=0):
    return np.random.default_rng(seed).uniform(-3, 3, (n, 4))


def test_names_and_registry():
    assert DOMAIN_NAMES == tuple(GOLDEN_G_Z)
    assert DBN_ENV_NAMES == tuple(f"dbn_{name}" for name in DOMAIN_NAMES)
    assert ENV_NAMES == ("lamp", "grid2d", "taxi", "fourrooms", "doorkey")  # image envs unchanged
    assert ALL_ENV_NAMES == ENV_NAMES + DBN_ENV_NAMES
    assert GYM_IDS["dbn_dense_dag"] == "actlib/DBNDenseDAG-v0"
    for name in DBN_ENV_NAMES:
        assert gym.make(GYM_IDS[name]).unwrapped.__class__ is make(name).__class__


@pytest.mark.parametrize("name", DOMAIN_NAMES)
def test_graphs_and_parameters_are_the_documented_ones(name):
    d = DBN_DOMAINS[name]
    np.testing.assert_array_equal(d.G_z, GOLDEN_G_Z[name])
    np.testing.assert_array_equal(d.G_a, GOLDEN_G_A[name])
    assert (d.rho, d.c, d.b, d.sigma) == (0.9, 0.6, 0.5, 0.1)
    assert d.seed == 401 + DOMAIN_NAMES.index(name)
    off_diagonal = d.G_z * (1 - I4)
    assert np.all(d.w[off_diagonal == 0] == 0) and np.all(d.beta[d.G_a == 0] == 0)
    for weights, support in ((d.w, off_diagonal), (d.beta, d.G_a)):
        magnitudes = np.abs(weights[support == 1])
        assert np.all((magnitudes >= 0.7) & (magnitudes <= 1.3))
    got = [(int(i), int(j), round(float(d.w[i, j]), 3)) for i, j in zip(*np.nonzero(d.w), strict=True)]
    assert got == GOLDEN_W[name]
    if name == "coupled_actions":
        assert d.beta[0, 0] > 0 and d.beta[1, 0] > 0  # unit 0 moves s0 and s1 the same way
    assert d.factor_names == ("s0", "s1", "s2", "s3")
    units = d.G_a.shape[1]
    assert d.n_actions == 1 + 2 * units
    assert d.action_names == ("noop",) + sum(((f"+u{u}", f"-u{u}") for u in range(units)), ())
    effects = d.action_effects
    np.testing.assert_array_equal(effects[0], 0)
    np.testing.assert_array_equal(effects[1::2], np.eye(units))
    np.testing.assert_array_equal(effects[2::2], -np.eye(units))


def test_env_api_observations_and_render():
    env = make("dbn_coupled_actions", render_mode="rgb_array")
    assert env.action_space.n == 7 and env.action_names[0] == "noop" and env.n_factors == 4
    assert env.observation_space.dtype == np.float32 and env.observation_space.shape == (16,)
    obs, info = env.reset(seed=0)
    assert np.all(np.abs(info["state"]) <= 2.0)  # exploring start in [-2, 2]^4
    for t in range(50):
        assert obs.dtype == np.float32 and obs in env.observation_space
        assert info["state"].dtype == np.float32 and info["state"].shape == (4,)
        np.testing.assert_allclose(env.domain.mixing(info["state"][None])[0], obs, rtol=1e-6)
        obs, reward, terminated, truncated, info = env.step(t % 7)
        assert reward == 0.0 and not terminated and truncated == (t == 49)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3


def test_collect_is_seeded_and_well_formed():
    n = 530
    a = collect("dbn_two_cycle", n, seed=7)
    b = collect("dbn_two_cycle", n, seed=7)
    c = collect("dbn_two_cycle", n, seed=8)
    assert isinstance(a, Transitions) and len(a) == n
    for field, value in a.fields.items():
        np.testing.assert_array_equal(value, b.fields[field], err_msg=field)
    assert not np.array_equal(a.obs, c.obs) and not np.array_equal(a.action, c.action)
    assert a.obs.dtype == np.float32 and a.obs.shape == (n, 16) and a.next_obs.shape == (n, 16)
    assert a.state.dtype == np.float32 and a.state.shape == (n, 4) and a.action.dtype == np.int32
    assert set(np.unique(a.action)) == set(range(9)) and not a.done.any()
    t = np.arange(n - 1)
    same_episode = (t + 1) % 50 != 0  # episodes of 50 steps
    np.testing.assert_array_equal(a.next_obs[:-1][same_episode], a.obs[1:][same_episode])
    np.testing.assert_array_equal(a.next_state[:-1][same_episode], a.state[1:][same_episode])
    starts = a.state[::50]
    assert np.all(np.abs(starts) <= 2.0)


@pytest.mark.parametrize("name", DOMAIN_NAMES)
def test_cross_hessian_matches_autodiff_and_has_support_g_z(name):
    d = DBN_DOMAINS[name]
    s = _random_states(32, seed=1)
    s_next = s + np.random.default_rng(2).normal(0, 0.3, s.shape)
    H = true_cross_hessian(name, s)
    assert H.shape == (32, 4, 4)
    for action in (0, d.n_actions - 1):
        def log_density(z, action=action):
            mean = mean_next_state(name, z[None, 4:], action)[0]
            return -jnp.sum((z[:4] - mean) ** 2) / (2 * d.sigma**2)

        z = jnp.asarray(np.concatenate([s_next, s], axis=1), jnp.float32)
        full = jax.vmap(jax.hessian(log_density))(z)
        np.testing.assert_allclose(np.asarray(full[:, :4, 4:]), H, rtol=1e-4, atol=1e-3)
        np.testing.assert_array_equal(true_cross_hessian(name, s, np.full(32, action)), H)
    # Support: exactly 0 off G_z, non-zero on G_z at these generic points.
    assert np.all(H[:, d.G_z == 0] == 0)
    assert np.all(np.abs(H[:, d.G_z == 1]) > 1e-6)
    # A float64 central finite difference of d/ds'_i log T = (m_i(s) - s'_i) / sigma^2 in s_j.
    eps = 1e-5
    for j in range(4):
        step = np.zeros(4)
        step[j] = eps
        fd = (mean_next_state(name, s + step, 3) - mean_next_state(name, s - step, 3)) / (2 * eps)
        np.testing.assert_allclose(fd / d.sigma**2, H[:, :, j], rtol=1e-6, atol=1e-4)


@pytest.mark.parametrize("name", DOMAIN_NAMES)
def test_score_difference_matches_means_and_has_support_g_a(name):
    d = DBN_DOMAINS[name]
    s = _random_states(16, seed=3)
    delta = true_score_difference(name, s)
    assert delta.shape == (16, d.n_actions - 1, 4)
    for a in range(1, d.n_actions):
        expected = (mean_next_state(name, s, a) - mean_next_state(name, s, 0)) / d.sigma**2
        np.testing.assert_allclose(delta[:, a - 1], expected, rtol=1e-12, atol=1e-9)
        unit = (a - 1) // 2
        support = np.abs(delta[:, a - 1]) > 1e-9
        np.testing.assert_array_equal(support, np.broadcast_to(d.G_a[:, unit] == 1, support.shape))
    # The score of log T in s' at an arbitrary s' gives the same difference.
    s_next = s + 0.2

    def score(a):
        return jax.vmap(jax.grad(lambda x, y: -jnp.sum((x - mean_next_state(name, y[None], a)[0]) ** 2)
                                 / (2 * d.sigma**2)))(jnp.asarray(s_next), jnp.asarray(s))

    np.testing.assert_allclose(np.asarray(score(2) - score(0)), delta[:, 1], rtol=1e-4, atol=1e-3)


@pytest.mark.parametrize("name", ["dbn_coupled_actions", "dbn_dense_dag"])
def test_next_state_is_mean_plus_gaussian_noise_and_observations_invert(name):
    data = collect(name, 20_000, seed=0)
    env = make(name)
    residual = data.next_state.astype(np.float64) - mean_next_state(env.domain, data.state, data.action)
    np.testing.assert_allclose(residual.std(axis=0), 0.1, rtol=0.03)
    np.testing.assert_allclose(residual.mean(axis=0), 0.0, atol=0.003)
    corr = np.corrcoef(residual.T)
    assert np.max(np.abs(corr - np.eye(4))) < 0.03
    recovered = env.domain.mixing.invert(data.obs)
    np.testing.assert_allclose(recovered, data.state, atol=1e-4)
    np.testing.assert_allclose(env.domain.mixing.invert(data.next_obs), data.next_state, atol=1e-4)


def test_parameter_overrides():
    env = make("dbn_dense_dag", c=0.2, sigma=0.05)
    assert env.domain.c == 0.2 and env.domain.sigma == 0.05 and env.domain.rho == 0.9
    np.testing.assert_array_equal(env.domain.w, DBN_DOMAINS["dense_dag"].w)
    assert DBN_DOMAINS["dense_dag"].c == 0.6  # the registry is untouched
    data = collect("dbn_dense_dag", 2_000, seed=0, sigma=0.05)
    residual = data.next_state - mean_next_state(get_domain("dense_dag").replace(sigma=0.05),
                                                 data.state, data.action)
    assert 0.045 < residual.std() < 0.055


def test_bad_inputs_raise_informative_errors():
    with pytest.raises(KeyError, match="known domains: diagonal"):
        get_domain("triangular")
    with pytest.raises(KeyError, match="unknown toy DBN domain"):
        mean_next_state("nope", np.zeros((2, 4)), 0)
    with pytest.raises(KeyError, match="dbn_two_cycle"):
        make("dbn_three_cycle")
    for bad in (np.zeros(4), np.zeros((2, 3)), np.zeros((2, 4, 1))):
        with pytest.raises(ValueError, match=r"shape \[N, 4\]"):
            mean_next_state("diagonal", bad, 0)
        with pytest.raises(ValueError, match=r"shape \[N, 4\]"):
            true_cross_hessian("diagonal", bad)
        with pytest.raises(ValueError, match=r"shape \[N, 4\]"):
            true_score_difference("diagonal", bad)
    with pytest.raises(ValueError, match=r"\[0, 7\)"):
        mean_next_state("coupled_actions", np.zeros((2, 4)), [0, 7])
    with pytest.raises(ValueError, match=r"\[0, 9\)"):
        true_cross_hessian("diagonal", np.zeros((2, 4)), [-1, 0])
    with pytest.raises(ValueError, match="integer"):
        mean_next_state("diagonal", np.zeros((2, 4)), [0.5, 1.0])
    with pytest.raises(ValueError, match="shape"):
        mean_next_state("diagonal", np.zeros((2, 4)), [0, 1, 2])
    env = make("dbn_diagonal")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"out of range.*9 actions"):
        env.step(9)
    with pytest.raises(ValueError, match="sigma"):
        make("dbn_diagonal", sigma=0.0)
    with pytest.raises(ValueError, match="rho"):
        make("dbn_diagonal", rho=-1.0)
    with pytest.raises(ValueError, match=r"\[0, 9\)"):
        collect("dbn_diagonal", 10, seed=0, policy=lambda rng, s: np.full(len(s), 12))
