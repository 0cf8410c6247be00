"""Numerical edge cases in one place: each test asserts the documented behaviour at an edge.

Already covered elsewhere, so not repeated here:

* the Hoyer measure of the zero vector is 0 with a finite gradient, and tiny vectors fall into the
  ``eps`` regime (``tests/test_theory.py::test_hoyer_smooth_away_from_zero_and_eps_at_zero``);
* the Nash log-sum of Eq. 4.31 with one player exactly at its disagreement point is finite with
  gradient ``-1 / log_eps`` (``tests/test_nash_acf.py::test_objective_golden_values_and_guard_at_the_disagreement_point``);
* ``r2_matrix`` refuses an exactly constant factor column
  (``tests/test_metrics.py::test_bad_inputs_raise_informative_value_error``), and ``corrected_r2``
  zeroes a fully predictable column with a RuntimeWarning (``tests/test_metrics.py``);
* ``fit`` refuses a loss that became NaN/Inf (``tests/test_train.py``).
"""

from __future__ import annotations

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import logsumexp

from actlib import metrics
from actlib.methods.acf import acf_losses
from actlib.methods.camp import CAMPConfig, camp, camp_batches, info_nce
from actlib.methods.nash_acf import bargaining_objective, player_utilities
from actlib.methods.nms_acf import nms_losses
from actlib.methods.phase_nash import phase_objective, phase_utilities
from actlib.theory.hoyer import hoyer_l0, hoyer_measure
from actlib.train import TrainingDivergedError, fit


def _finite(tree) -> bool:
    return all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree_util.tree_leaves(tree))


# --------------------------------------------------------------------------------------------
# Hoyer surrogate (actlib.theory.hoyer, §4.5.3)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 5, 16])
@pytest.mark.parametrize("magnitude", [1e-3, 1.0, 1e4])
def test_hoyer_of_one_hot_vectors_is_exactly_one_with_finite_gradient(n, magnitude):
    """Docstring: "1 for a one-hot vector", scale invariant while ``||v||² >> eps``. One-hot is
    the minimum (a kink along the zero entries); the gradient there is a finite subgradient."""
    for i in range(n):
        for sign in (1.0, -1.0):
            v = jnp.zeros(n).at[i].set(sign * magnitude)
            assert float(hoyer_measure(v)) == pytest.approx(1.0, rel=1e-5)
            assert float(hoyer_l0(v)) == pytest.approx(n - 1.0, abs=1e-5 * n)
            assert _finite(jax.grad(lambda x: hoyer_measure(x))(v))


def test_zero_rows_and_blocks_are_perfectly_sparse_players_with_finite_gradients():
    """``M(0) = 0``: a factor whose cross-Hessian row (or action response) is all zero gets utility
    0, i.e. the largest gain ``d − ℓ``; the block reduction keeps the gradient finite at zero
    blocks (the norm's square root is guarded)."""
    k, c = 3, 2
    hessian = jnp.asarray(np.random.default_rng(0).normal(size=(8, k, k)), jnp.float32).at[:, 1, :].set(0.0)
    delta = jnp.zeros((8, k, c)).at[:, 0, 0].set(1.0)
    u = player_utilities(hessian, delta)
    assert float(u["row"][1]) == 0.0 and float(u["action"][1]) == 0.0 and float(u["action"][0]) == 1.0
    gains = bargaining_objective(u, disagreement=(float(c), float(k)), objective="weighted_sum", players="action")
    assert float(gains) == pytest.approx((c - 1.0) + c + c)

    def total(h, g):
        return sum(v.sum() for v in phase_utilities(h, g, block=2).values())

    zeros_h, zeros_g = jnp.zeros((4, 2, 6, 6)), jnp.zeros((4, 2, 6, 3))
    grads = jax.grad(total, argnums=(0, 1))(zeros_h, zeros_g)
    assert _finite(grads)
    u = phase_utilities(zeros_h, zeros_g, block=2)  # norms of 1e-10 per zero block: the eps regime, M ~ 0
    assert all(float(v.max()) < 1e-6 for v in u.values())


# --------------------------------------------------------------------------------------------
# Nash log-sum near and at the disagreement point (log_eps)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [2, 3, 5, 8, 32, 100])
def test_log_guard_holds_when_float32_rounding_puts_a_player_past_its_disagreement_point(n):
    """A full row of equal magnitudes has ``M = n = d`` exactly in exact arithmetic; float32
    rounding can put ``ℓ`` a hair *above* ``d``. The guard ``log(d − ℓ + log_eps)`` must absorb
    that: measured excess below 2e-4 up to n = 1000, far under the default ``log_eps = 1e-3``."""
    rng = np.random.default_rng(n)
    for magnitude in (0.1, 1 / 3, 0.7, 3.3, 12345.678):
        signs = jnp.asarray(rng.choice([-1.0, 1.0], (16, n)), jnp.float32)
        full = jnp.full((16, n), magnitude, jnp.float32) * signs
        ell = hoyer_measure(full).mean()
        assert float(ell) - n < 1e-3 * 0.5
        u = {"action": jnp.stack([ell, jnp.float32(1.0)]), "row": jnp.ones(2), "col": jnp.ones(2)}

        def objective(action, u=u):
            return bargaining_objective({**u, "action": action}, disagreement=(float(n), 2.0))

        value, grad = jax.value_and_grad(objective)(u["action"])
        assert math.isfinite(float(value))
        assert _finite(grad) and abs(float(grad[0])) <= 2.0 / 1e-3  # about -1 / log_eps, never unbounded


def test_phase_nash_product_is_finite_at_a_rare_players_disagreement_point():
    """Eq. 6.12: the rare phase's row player at ``ℓ = d_f`` sends its log to ``log(log_eps)``;
    value and gradient stay finite, the gradient of that player is ``-1 / log_eps``."""
    rng = np.random.default_rng(1)
    u = {k: jnp.asarray(rng.uniform(0.5, 1.5, (2, 3)), jnp.float32) for k in ("action", "row", "col")}
    u["row"] = u["row"].at[1, 0].set(3.0)  # d_f = K = 3
    for objective in ("phase_nash", "union_nash"):
        def value_of(row, objective=objective):
            return phase_objective({**u, "row": row}, weights=(0.95, 0.05), disagreement=(2.0, 3.0),
                                   objective=objective)

        value, grad = jax.value_and_grad(value_of)(u["row"])
        assert math.isfinite(float(value)) and _finite(grad)
        if objective == "phase_nash":
            assert float(value) < math.log(1e-3) + 10  # the product is dragged towards log(log_eps)
            assert float(grad[1, 0]) == pytest.approx(-1 / 1e-3, rel=1e-3)


# --------------------------------------------------------------------------------------------
# InfoNCE / softmax cross-entropy with huge energies
# --------------------------------------------------------------------------------------------


def _reference_infonce(scores: np.ndarray) -> float:
    """``1/N Σ_i log softmax_j s_ij |_{j=i}`` in float64."""
    s = scores.astype(np.float64)
    return float(np.mean(np.diag(s) - logsumexp(s, axis=1)))


@pytest.mark.parametrize("scale", [1e30, 1e37])
def test_contrastive_losses_stay_finite_and_exact_at_huge_energies(scale):
    """All InfoNCE terms go through ``log_softmax`` (max-shifted), so energies of 1e30-1e37 (still
    representable in float32) give finite, correct losses and bounded gradients: the gradient of
    an InfoNCE term with respect to its scores is ``softmax − one_hot``, inside [-1, 1]."""
    rng = np.random.default_rng(0)
    n, m, a = 6, 4, 3
    scores = (rng.normal(size=(n, n)) * scale).astype(np.float32)
    value, grad = jax.value_and_grad(info_nce)(jnp.asarray(scores))
    assert float(value) == pytest.approx(_reference_infonce(scores), rel=1e-5)
    assert _finite(grad) and float(jnp.abs(grad).max()) <= 1.0 / n + 1e-6

    pair, action_e, policy = ((rng.normal(size=s) * scale).astype(np.float32) for s in ((n, m), (n, a), (n, a)))
    actions = rng.integers(0, a, n)
    parts = acf_losses(jnp.asarray(pair), jnp.asarray(action_e), jnp.asarray(policy), jnp.asarray(actions))
    fwd_ref = float(np.mean(logsumexp(pair.astype(np.float64), axis=1) - pair[:, 0]))
    assert float(parts["fwd"]) == pytest.approx(fwd_ref, rel=1e-5)
    assert all(math.isfinite(float(v)) for v in parts.values())
    grads = jax.grad(lambda *x: sum(acf_losses(*x, jnp.asarray(actions)).values()), argnums=(0, 1, 2))(
        jnp.asarray(pair), jnp.asarray(action_e), jnp.asarray(policy))
    assert _finite(grads)

    zeros = jnp.zeros((n, 2))
    def nms_total(fwd, inv):
        return sum(nms_losses(fwd, inv, zeros, jnp.zeros((n, 2, 2)), z=zeros, z_next=zeros,
                              actions=jnp.zeros((n, 2, 2)), mask=jnp.ones((n, 2))).values())

    value, grads = jax.value_and_grad(nms_total, argnums=(0, 1))(jnp.asarray(pair), jnp.asarray(pair[:, ::-1]))
    assert math.isfinite(float(value)) and _finite(grads)


def test_camp_critic_overflowing_float32_is_refused_by_fit():
    """Past float32's range (a transition mean of 1e20, whose square is 1e40) the temporal
    critic overflows and the loss is NaN; :func:`actlib.train.fit` documents that it
    then raises :class:`TrainingDivergedError` and keeps the last finite parameters."""
    rng = np.random.default_rng(0)
    n, d = 16, 3
    data = {"obs": rng.normal(size=(n, d)).astype(np.float32), "next_obs": rng.normal(size=(n, d)).astype(np.float32),
            "option": rng.integers(0, 2, n).astype(np.int32), "reward": np.zeros(n, np.float32),
            "duration": np.ones(n, np.float32), "initiation": np.ones((n, 2), bool),
            "episode": np.repeat(np.arange(4), 4).astype(np.int32)}
    model = camp(CAMPConfig(latent_dim=2, n_options=2, encoder="mlp", encoder_hidden=(4,), model_hidden=(4,)), (d,))

    def init(key):
        params = model.init(key)
        head = params["params"]["transition_head"]
        last = sorted(head)[-1]
        # the first d_z outputs are Δ of T̂'s mean (the others its log std): far beyond float32 once squared
        head[last]["bias"] = head[last]["bias"].at[:2].add(1e20)
        return params

    with pytest.raises(TrainingDivergedError, match=r"loss became (nan|-?inf) at step 0") as info:
        fit(model.loss, init, camp_batches(data), steps=1, batch_size=8, progress=False)
    assert _finite(info.value.last_finite_params)


# --------------------------------------------------------------------------------------------
# R² and MI with (near-)constant targets
# --------------------------------------------------------------------------------------------

_N = 200
_RNG = np.random.default_rng(7)
_Z = _RNG.normal(size=(_N, 2))
_S_UNIT = np.stack([_Z[:, 0] + 0.1 * _RNG.normal(size=_N), _RNG.normal(size=_N)], axis=1)


_UNIT_SCORES: dict[str, tuple[np.ndarray, np.ndarray]] = {}


def _unit_scores(regressor: str):
    if regressor not in _UNIT_SCORES:
        kwargs = dict(regressor=regressor, steps=300)
        _UNIT_SCORES[regressor] = metrics.r2_matrix(_Z, _S_UNIT, **kwargs), metrics.baseline_r2(_S_UNIT, **kwargs)
    return _UNIT_SCORES[regressor]


@pytest.mark.parametrize("regressor", ["linear", "mlp"])
@pytest.mark.parametrize("centre", [0.0, 5.0, 1e6])
def test_near_constant_targets_score_like_their_rescaled_version(regressor, centre):
    """Variance 1e-12 (std 1e-6) around any centre: the columns are standardised with the train
    split's mean and std in float64 before any regressor sees them, so R², the baselines and the
    corrected R² equal those of the unit-scale targets."""
    tiny = np.stack([centre + 1e-6 * _S_UNIT[:, 0], _S_UNIT[:, 1]], axis=1)
    assert np.var(tiny[:, 0]) == pytest.approx(1e-12 * np.var(_S_UNIT[:, 0]), rel=1e-3)
    kwargs = dict(regressor=regressor, steps=300)
    r_unit, b_unit = _unit_scores(regressor)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r_tiny, b_tiny = metrics.r2_matrix(_Z, tiny, **kwargs), metrics.baseline_r2(tiny, **kwargs)
        c_tiny = metrics.corrected_r2(r_tiny, baseline=b_tiny)
    # float64 resolves 2e-10 at 1e6, i.e. 2e-4 of the 1e-6 spread: that centre agrees less exactly
    atol = 1e-6 if centre < 1e3 else 1e-4
    np.testing.assert_allclose(r_tiny, r_unit, atol=atol)
    np.testing.assert_allclose(b_tiny, b_unit, atol=atol)
    np.testing.assert_allclose(c_tiny, metrics.corrected_r2(r_unit, baseline=b_unit), atol=atol)
    assert r_tiny[0, 0] > 0.9


@pytest.mark.parametrize("call", ["baseline_r2", "corrected_r2"])
def test_exactly_constant_targets_are_refused_by_the_baselines_too(call):
    """``r2_matrix``'s refusal is tested in test_metrics.py; the baselines of Eq. 4.32 (and
    ``corrected_r2``, which computes them from ``s``) follow the same rule."""
    s = _S_UNIT.copy()
    s[:, 1] = 3.0
    run = {"baseline_r2": lambda: metrics.baseline_r2(s, regressor="linear"),
           "corrected_r2": lambda: metrics.corrected_r2(np.eye(2), s, regressor="linear")}[call]
    with pytest.raises(ValueError, match=r"columns \[1\] are constant"):
        run()


@pytest.mark.parametrize("regressor", ["linear", "mlp", "knn"])
def test_a_target_constant_on_one_split_only_scores_zero_not_nan(regressor):
    """Docstring of r2_matrix: a column constant on the train split is only centred; a target
    constant on the *test* split has no variance to explain there (SST = 0) and scores 0."""
    train, test = metrics._split(_N, 0.25, 0)
    for split in (train, test):
        s = np.stack([np.zeros(_N), _S_UNIT[:, 1]], axis=1)
        s[split[0], 0] = 1.0  # one value differs, on this split only: the other split is constant
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            r = metrics.r2_matrix(_Z, s, regressor=regressor, steps=100, clip=False)
        assert np.all(np.isfinite(r))
        if split is train:
            np.testing.assert_array_equal(r[:, 0], 0.0)


def test_mi_of_a_constant_column_is_zero():
    """Docstring of mi_matrix: a constant ground feature or latent carries no information."""
    rng = np.random.default_rng(3)
    s, z = rng.normal(size=(300, 3)), rng.normal(size=(300, 2))
    s[:, 1], z[:, 0] = -2.0, 7.0
    z[:, 1] = s[:, 0] + 0.05 * rng.normal(size=300)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mi = metrics.mi_matrix(s, z)
    assert np.all(np.isfinite(mi)) and np.all(mi >= 0)
    np.testing.assert_allclose(mi[1], 0.0, atol=1e-3)      # constant feature
    np.testing.assert_allclose(mi[:, 0], 0.0, atol=1e-3)   # constant latent
    assert mi[0, 1] > 1.0                                  # the informative pair is still found


@pytest.mark.parametrize("regressor", ["linear", "mlp"])
@pytest.mark.parametrize("scale", [1e200, 1e-170])
@pytest.mark.parametrize("which", ["z", "s"])
def test_r2_does_not_depend_on_the_scale_of_either_argument(regressor, scale, which):
    """Squares of 1e200 overflow and of 1e-170 underflow: such columns are rescaled before they
    are standardised, so R² is the unit-scale one (it used to be all zeros)."""
    r_unit, _ = _unit_scores(regressor)
    z, s = (_Z * scale, _S_UNIT) if which == "z" else (_Z, _S_UNIT * scale)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r_scaled = metrics.r2_matrix(z, s, regressor=regressor, steps=300)
    np.testing.assert_allclose(r_scaled, r_unit, atol=1e-6)
    assert r_scaled[0, 0] > 0.9


def test_scores_of_huge_importance_matrices_do_not_overflow():
    """Entries near the float64 maximum: compactness is scale-invariant and the scores scale
    with the matrix (they used to overflow to inf or nan)."""
    unit = np.array([[0.9, 0.2, 0.1], [0.1, 0.8, 0.3], [0.2, 0.1, 0.7]])
    huge = unit * 1.5e308
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert metrics.compactness(huge) == pytest.approx(metrics.compactness(unit), rel=1e-12)
        assert metrics.modularity(huge) == pytest.approx(metrics.modularity(unit), rel=1e-12)
        scores, reference = metrics.factorization_scores(huge), metrics.factorization_scores(unit)
    for key in ("diag", "off_mean", "off_max"):
        assert scores[key] == pytest.approx(reference[key] * 1.5e308, rel=1e-12)
    assert scores["off_ch3"] == pytest.approx(reference["off_ch3"], rel=1e-12)
