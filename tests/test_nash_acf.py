"""Nash-ACF (Algorithm 2): signals against closed forms, the pull-back algebra, the objective's
guards, and the adapter recovering a rotated linear-Gaussian DBN from its exact energies."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from actlib.methods.acf import ACFConfig, acf
from actlib.methods.nash_acf import (
    NashACFConfig,
    bargaining_objective,
    nash_acf,
    player_utilities,
    pull_back,
    sparsity_signals,
)
from actlib.nn import CouplingAdapter
from actlib.train import fit

K, A, SIGMA = 3, 7, 0.1
DYNAMICS = jnp.array([[0.9, 0.0, 0.0], [0.5, 0.9, 0.0], [0.0, -0.6, 0.9]])      # G_z: lower bidiagonal
PUSH = jnp.zeros((K, A)).at[jnp.arange(K), 1 + 2 * jnp.arange(K)].set(0.5).at[
    jnp.arange(K), 2 + 2 * jnp.arange(K)].set(-0.5)                                  # G_a = I, ± per factor
ROTATION = jnp.asarray(Rotation.from_rotvec([0.3, -0.25, 0.2]).as_matrix(), jnp.float32)


def gaussian_energy(params, z_next, actions, z):
    """Exact per-coordinate log-density of z' = Q (C s + B u(a)) + noise, s = Q^T z (any basis)."""
    del params
    mean = ((z @ ROTATION) @ DYNAMICS.T + PUSH.T[actions]) @ ROTATION.T
    return -jnp.square(z_next - mean) / (2 * SIGMA**2)


def rotated_data(n=2048, seed=0):
    rng = np.random.default_rng(seed)
    s = rng.uniform(-2, 2, (n, K))
    a = rng.integers(0, A, n)
    s_next = s @ np.asarray(DYNAMICS).T + np.asarray(PUSH).T[a] + SIGMA * rng.standard_normal((n, K))
    q = np.asarray(ROTATION)
    return s @ q.T, a, s_next @ q.T


def test_signals_match_the_closed_form_of_a_gaussian_dbn():
    z, a, z_next = rotated_data(64)
    signals = sparsity_signals(gaussian_energy, None, z, a, z_next, n_actions=A, chunk_size=25)
    q = np.asarray(ROTATION)
    expected_h = q @ np.asarray(DYNAMICS) @ q.T / SIGMA**2                 # ∂²E/∂z'∂z, same for every row
    np.testing.assert_allclose(signals.cross_hessian, np.broadcast_to(expected_h, (64, K, K)), rtol=1e-4, atol=1e-3)
    expected_delta = (q @ np.asarray(PUSH)[:, 1:]).T / SIGMA**2            # [A-1, K]
    np.testing.assert_allclose(signals.score_difference, np.broadcast_to(expected_delta, (64, A - 1, K)),
                               rtol=1e-4, atol=1e-3)


def test_pull_back_is_the_change_of_variables_of_eqs_4_24_and_4_27():
    rng = np.random.default_rng(1)
    jac, jac_next = rng.normal(size=(5, K, K)) + 3 * np.eye(K), rng.normal(size=(5, K, K)) + 3 * np.eye(K)
    h_tilde, d_tilde = rng.normal(size=(5, K, K)), rng.normal(size=(5, A - 1, K))
    hessian, delta = pull_back(jac, jac_next, h_tilde, d_tilde)
    for n in range(5):
        inv_t = np.linalg.inv(jac_next[n]).T
        np.testing.assert_allclose(hessian[n], inv_t @ h_tilde[n] @ np.linalg.inv(jac[n]), rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(delta[n], inv_t @ d_tilde[n].T, rtol=1e-4, atol=1e-5)


def test_linear_adapter_pull_back_matches_the_signals_in_the_ground_truth_basis():
    # With the adapter set to Q^T, the pulled-back signals are those of the unrotated DBN.
    z, a, z_next = rotated_data(32)
    signals = sparsity_signals(gaussian_energy, None, z, a, z_next, n_actions=A)
    q_t = np.asarray(ROTATION).T
    hessian, delta = pull_back(np.broadcast_to(q_t, (32, K, K)), np.broadcast_to(q_t, (32, K, K)),
                               signals.cross_hessian, signals.score_difference)
    np.testing.assert_allclose(hessian[0], np.asarray(DYNAMICS) / SIGMA**2, atol=2e-3)
    np.testing.assert_allclose(delta[0], np.asarray(PUSH)[:, 1:] / SIGMA**2, atol=2e-3)


def test_utilities_are_row_and_column_hoyer_measures():
    hessian = jnp.array([[[1.0, 0.0], [1.0, 1.0]]])          # rows: 1 and 2 non-zeros; columns: 2 and 1
    delta = jnp.array([[[2.0, 0.0, 0.0], [1.0, -1.0, 1.0]]])
    u = player_utilities(hessian, delta)
    np.testing.assert_allclose(u["row"], [1.0, 2.0], rtol=1e-6)
    np.testing.assert_allclose(u["col"], [2.0, 1.0], rtol=1e-6)
    np.testing.assert_allclose(u["action"], [1.0, 3.0], rtol=1e-6)


def test_objective_golden_values_and_guard_at_the_disagreement_point():
    u = {"action": jnp.array([1.0, 2.0]), "row": jnp.array([1.0, 1.5]), "col": jnp.array([2.0, 1.0])}
    nash = bargaining_objective(u, disagreement=(4.0, 2.0), log_eps=1e-3)
    expected = sum(np.log(g + 1e-3) for g in (3.0, 2.0, 1.0, 0.5, 0.0, 1.0))
    np.testing.assert_allclose(nash, expected, rtol=1e-6)
    assert np.isfinite(nash)                                   # one player sits at its disagreement point
    grad = jax.grad(lambda c: bargaining_objective({**u, "col": c}, disagreement=(4.0, 2.0)))(u["col"])
    assert np.all(np.isfinite(grad)) and grad[0] == pytest.approx(-1 / 1e-3, rel=1e-4)
    action_only = bargaining_objective(u, disagreement=(4.0, 2.0), players="action")
    np.testing.assert_allclose(action_only, np.log(3.001) + np.log(2.001), rtol=1e-6)
    weighted = bargaining_objective(u, disagreement=(4.0, 2.0), objective="weighted_sum", players="temporal")
    np.testing.assert_allclose(weighted, 1.0 + 0.5 + 0.0 + 1.0, rtol=1e-6)


def _aligned_mixing(method, phi):
    """|W Q| with rows scaled to max 1: the identity when the adapter undoes the rotation."""
    w = method.adapter.apply(phi, method=CouplingAdapter.linear)
    m = np.abs(np.asarray(w @ ROTATION))
    return m / m.max(axis=1, keepdims=True)


def _train(players, objective="nash", steps=1500):
    z, a, z_next = rotated_data()
    signals = sparsity_signals(gaussian_energy, None, z, a, z_next, n_actions=A)
    method = nash_acf(NashACFConfig(K, A, players=players, objective=objective, adapter_layers=0))
    result = fit(method.loss, method.init, signals._asdict(), steps=steps, batch_size=256,
                 learning_rate=3e-3, progress=False)
    return method, result


def test_action_and_temporal_bargaining_undoes_a_rotation_of_the_dbn():
    method, result = _train("action+temporal")
    mixing = _aligned_mixing(method, result.params)
    off = mixing[~np.eye(K, dtype=bool)]
    assert off.max() < 0.05, np.round(mixing, 3)
    assert result.losses[-100:].mean() < result.losses[:10].mean()


def test_temporal_players_alone_settle_on_a_mixing_basis():
    # §4.2.2: temporal sparsity alone is not anchored; from the same start it ends mixed.
    method, result = _train("temporal")
    mixing = _aligned_mixing(method, result.params)
    assert mixing[~np.eye(K, dtype=bool)].max() > 0.2, np.round(mixing, 3)


def test_adapter_is_identity_at_init_and_invertible_after_perturbation():
    adapter = CouplingAdapter(4, n_layers=3, hidden=16)
    phi = adapter.init(jax.random.key(0), jnp.zeros((1, 4)))
    z = jax.random.normal(jax.random.key(1), (10, 4))
    np.testing.assert_allclose(adapter.apply(phi, z), z, atol=1e-6)
    noisy = jax.tree_util.tree_map(lambda x: x + 0.3 * jax.random.normal(jax.random.key(2), x.shape), phi)
    mapped = adapter.apply(noisy, z)
    assert np.abs(mapped - z).max() > 0.1
    np.testing.assert_allclose(adapter.apply(noisy, mapped, method=CouplingAdapter.inverse), z, atol=1e-4)


def test_acf_energy_accessor_agrees_with_the_training_terms():
    method = acf(ACFConfig(n_factors=2, n_actions=3), (6,))
    params = method.init(jax.random.key(0))
    z = jax.random.normal(jax.random.key(1), (4, 2))
    z_next = jax.random.normal(jax.random.key(2), (4, 2))
    actions = jnp.array([0, 1, 2, 1])
    from actlib.methods.acf import ACFModel, candidate_index

    _, action_energy, _ = method.model.apply(params, z, actions, z_next, candidate_index(None, 4, None),
                                             method=ACFModel.terms)
    per_factor = method.energy(params, z_next, actions, z)
    np.testing.assert_allclose(per_factor.sum(-1), action_energy[jnp.arange(4), actions], rtol=1e-5)


@pytest.mark.parametrize("bad", [dict(players="both"), dict(objective="max"), dict(n_factors=1),
                                 dict(noop_action=9), dict(log_eps=0.0)])
def test_config_rejects_bad_settings(bad):
    with pytest.raises(ValueError):
        NashACFConfig(**{"n_factors": 3, "n_actions": 5, **bad})


def test_signals_reject_mismatched_shapes():
    with pytest.raises(ValueError, match="z and z_next"):
        sparsity_signals(gaussian_energy, None, np.zeros((4, 3)), np.zeros(4, int), np.zeros((5, 3)), n_actions=A)
    with pytest.raises(ValueError, match="actions"):
        sparsity_signals(gaussian_energy, None, np.zeros((4, 3)), np.zeros(4), np.zeros((4, 3)), n_actions=A)


def test_factor_disagreement_option():
    default = NashACFConfig(n_factors=4, n_actions=9)
    assert default.disagreement == (8.0, 4.0)
    assert NashACFConfig(n_factors=4, n_actions=9, factor_disagreement="K-1").disagreement == (8.0, 3.0)
    with pytest.raises(ValueError, match="factor_disagreement"):
        NashACFConfig(n_factors=4, n_actions=9, factor_disagreement="K-2")
    dense = {"action": jnp.full(4, 8.0), "row": jnp.full(4, 4.0), "col": jnp.full(4, 4.0)}
    # a full row is outside the K-1 bargaining set: clipped at 0, the objective stays finite
    value = bargaining_objective(dense, disagreement=(8.0, 3.0), clip=True, log_eps=1e-3)
    assert np.isclose(float(value), 12 * np.log(1e-3))
    assert not np.isfinite(float(bargaining_objective(dense, disagreement=(8.0, 3.0), log_eps=1e-3)))


def test_nash_cell_factor_disagreement_keeps_default_hashes():
    from actlib.experiments.nash import make_nash_cell

    default = make_nash_cell("dbn_diagonal", mode="quick")
    assert "factor_disagreement" not in default.as_config()
    option = make_nash_cell("dbn_diagonal", mode="quick", factor_disagreement="K-1")
    assert option.as_config()["factor_disagreement"] == "K-1" and option.config_hash != default.config_hash
    with pytest.raises(ValueError, match="factor_disagreement"):
        make_nash_cell("dbn_diagonal", mode="quick", factor_disagreement="K+1")


@pytest.mark.parametrize("layers", [0, 2])
def test_bijective_adapter_jacobians_and_inverse(layers):
    # the coupling adapter (layers > 0) is the bijective nonlinear map of Algorithm 2 line 9; 0 is the linear ablation
    method = nash_acf(NashACFConfig(n_factors=4, n_actions=9, adapter_layers=layers, adapter_hidden=8))
    phi = method.init(jax.random.key(0))
    phi = jax.tree_util.tree_map(lambda x: x + 0.2 * jax.random.normal(jax.random.key(3), x.shape), phi)
    z = jax.random.normal(jax.random.key(1), (6, 4))
    jac = method.jacobian(phi, z)
    assert jac.shape == (6, 4, 4)
    assert np.all(np.abs(np.linalg.det(np.asarray(jac))) > 0)
    mapped = method.adapt(phi, z)
    np.testing.assert_allclose(method.adapter.apply(phi, mapped, method=CouplingAdapter.inverse), z, atol=1e-4)
    if layers:  # nonlinear: the Jacobian changes with z
        assert np.abs(np.asarray(jac[0] - jac[1])).max() > 1e-4
    signals = {"z": z, "z_next": z + 0.1, "cross_hessian": jnp.ones((6, 4, 4)), "score_difference": jnp.ones((6, 8, 4))}
    for kind in ("K", "K-1"):
        config = NashACFConfig(n_factors=4, n_actions=9, adapter_layers=layers, adapter_hidden=8,
                               factor_disagreement=kind)
        loss, _ = nash_acf(config).loss(phi, signals, None)
        assert np.isfinite(float(loss))


def test_an_adapter_started_at_any_invertible_matrix_applies_it_up_to_a_signed_relabelling():
    from actlib.nn import starting_at

    adapter = CouplingAdapter(4, n_layers=2, hidden=8)
    params = adapter.init(jax.random.PRNGKey(0), jnp.zeros((1, 4)))
    z = np.random.default_rng(1).normal(size=(6, 4)).astype(np.float32)
    # a matrix with a zero leading minor and a negative determinant: no LU without pivoting or flips
    matrix = np.array([[0.0, 1.0, 0.0, 0.0], [2.0, 0.0, 0.5, 0.0], [0.0, 0.0, 0.0, -1.5], [0.3, 0.0, 1.0, 0.2]])
    mapped = np.asarray(adapter.apply(starting_at(params, matrix), z))
    expected = z @ matrix.T
    # every output coordinate is one of the matrix's rows, each used once, up to its sign
    match = np.abs(np.abs(mapped[:, :, None]) - np.abs(expected[:, None, :])).max(axis=0) < 1e-5
    assert (match.sum(axis=0) == 1).all() and (match.sum(axis=1) == 1).all()
    with pytest.raises(ValueError, match="singular"):
        starting_at(params, np.ones((4, 4)))
    with pytest.raises(ValueError, match="matrix must be"):
        starting_at(params, np.eye(3))


def test_the_standardised_objective_does_not_see_a_per_coordinate_rescaling_of_the_adapter():
    # with standardise_outputs the players read D⁻¹ f: rescaling f's coordinates changes D alike,
    # so every utility is unchanged; Algorithm 2's objective does change
    from actlib.methods.nash_acf import NashACFConfig, SparsitySignals, nash_acf
    from actlib.nn import starting_at

    rng = np.random.default_rng(3)
    n, k, a = 32, 3, 4
    batch = SparsitySignals(z=jnp.asarray(rng.normal(size=(n, k)), jnp.float32),
                            z_next=jnp.asarray(rng.normal(size=(n, k)), jnp.float32),
                            cross_hessian=jnp.asarray(rng.normal(size=(n, k, k)), jnp.float32),
                            score_difference=jnp.asarray(rng.normal(size=(n, a - 1, k)), jnp.float32))
    matrix = rng.normal(size=(k, k)) + 2 * np.eye(k)
    scales = np.array([1.0, 20.0, 0.05])
    for standardise, same in ((True, True), (False, False)):
        method = nash_acf(NashACFConfig(k, a, adapter_layers=1, adapter_hidden=8, standardise_outputs=standardise))
        params = method.init(jax.random.PRNGKey(0))
        base = method.utilities(starting_at(params, matrix), batch)
        # starting_at may relabel and flip rows; scale the rows of the matrix it was given instead
        scaled = method.utilities(starting_at(params, scales[:, None] * matrix), batch)
        close = all(np.allclose(np.sort(base[p]), np.sort(scaled[p]), rtol=1e-3, atol=1e-4) for p in base)
        assert close == same, standardise
