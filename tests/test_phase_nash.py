"""Phase-conditioned Nash-ACF (actlib.methods.phase_nash): objectives vs plain formulas, block
reduction, stratified batches, the identity adapter, and the rare-phase toy's ground truth."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from actlib.experiments.nms import phase_toy_signals
from actlib.methods.nash_acf import pull_back
from actlib.methods.phase_nash import (
    PhaseNashConfig,
    block_norms,
    phase_nash,
    phase_objective,
    phase_utilities,
    stratify,
)
from actlib.results import load_result
from actlib.theory.hoyer import hoyer_measure


def _utilities(seed=0):
    rng = np.random.default_rng(seed)
    return {k: jnp.asarray(rng.uniform(0.5, 1.8, size=(2, 3))) for k in ("action", "row", "col")}


def test_objectives_match_plain_formulas():
    u, w, d = _utilities(), (0.9, 0.1), (2.0, 3.0)
    np_u = {k: np.asarray(v) for k, v in u.items()}
    phase = sum(np.log(d[0] - np_u["action"][p] + 1e-3).sum() + np.log(d[1] - np_u["row"][p] + 1e-3).sum()
                + np.log(d[1] - np_u["col"][p] + 1e-3).sum() for p in range(2))
    pooled = {k: w[0] * v[0] + w[1] * v[1] for k, v in np_u.items()}
    union = (np.log(d[0] - pooled["action"] + 1e-3).sum() + np.log(d[1] - pooled["row"] + 1e-3).sum()
             + np.log(d[1] - pooled["col"] + 1e-3).sum())
    weighted = sum(w[p] * ((d[0] - np_u["action"][p]).sum() + (d[1] - np_u["row"][p]).sum()
                           + (d[1] - np_u["col"][p]).sum()) for p in range(2))
    for objective, ref in (("phase_nash", phase), ("union_nash", union), ("weighted_sum", weighted)):
        value = phase_objective(u, weights=w, disagreement=d, objective=objective)
        np.testing.assert_allclose(value, ref, rtol=1e-5)


def test_product_punishes_a_rare_player_at_disagreement():
    """A rare-phase player driven to its disagreement point costs the Nash product far more than
    the pooled objectives (§6.5: the product protects rare phases)."""
    u = _utilities()
    worse = {k: v for k, v in u.items()}
    worse["row"] = u["row"].at[1, 0].set(3.0)        # rare phase, factor 0: a full row
    w, d = (0.95, 0.05), (2.0, 3.0)
    drop = {o: float(phase_objective(u, weights=w, disagreement=d, objective=o)
                     - phase_objective(worse, weights=w, disagreement=d, objective=o))
            for o in ("phase_nash", "union_nash", "weighted_sum")}
    assert drop["phase_nash"] > 5.0 > 1.0 > drop["union_nash"] > 0 and drop["weighted_sum"] < 0.2


def test_block_norms_and_phase_utilities():
    rng = np.random.default_rng(1)
    h, g = rng.normal(size=(5, 2, 6, 6)), rng.normal(size=(5, 2, 6, 4))
    hb, gb = block_norms(jnp.asarray(h), jnp.asarray(g), 2)
    for i in range(3):
        for j in range(3):
            np.testing.assert_allclose(hb[..., i, j], np.linalg.norm(h[..., 2 * i:2 * i + 2, 2 * j:2 * j + 2], axis=(-2, -1)),
                                       rtol=1e-5)
        np.testing.assert_allclose(gb[..., i, :], np.linalg.norm(g[..., 2 * i:2 * i + 2, :], axis=-2), rtol=1e-5)
    u = phase_utilities(jnp.asarray(h), jnp.asarray(g), block=2)
    np.testing.assert_allclose(u["row"][1], np.asarray(hoyer_measure(hb[:, 1], axis=-1)).mean(0), rtol=1e-5)
    np.testing.assert_allclose(u["col"][0], np.asarray(hoyer_measure(hb[:, 0], axis=-2)).mean(0), rtol=1e-5)
    with pytest.raises(ValueError):
        block_norms(jnp.zeros((1, 5, 5)), jnp.zeros((1, 5, 2)), 2)


def test_stratify_draws_each_phase():
    fields = {"z": np.arange(10.0)[:, None], "cross_hessian": np.arange(10.0)[:, None, None]}
    phase = np.array([0] * 8 + [1] * 2)
    arrays, freq = stratify(fields, phase, n_phases=2, rows=50, seed=0)
    assert arrays["z"].shape == (50, 2, 1)
    assert set(arrays["z"][:, 1, 0].tolist()) <= {8.0, 9.0} and set(arrays["z"][:, 0, 0].tolist()) <= set(range(8))
    np.testing.assert_allclose(freq, [0.8, 0.2])
    with pytest.raises(ValueError):
        stratify(fields, np.zeros(10, int), n_phases=2, rows=5)


def test_identity_adapter_and_gradients():
    signals, phase, _ = phase_toy_signals(256, 0.2, seed=0)
    arrays, freq = stratify(signals, phase, n_phases=2, rows=64, seed=0)
    method = phase_nash(PhaseNashConfig(3, 1, 2, tuple(float(f) for f in freq), players="temporal"))
    phi = method.init(jax.random.key(0))
    z = jnp.asarray(signals.z[:4])
    np.testing.assert_allclose(method.adapt(phi, z), z, rtol=1e-6)
    u = method.utilities(phi, arrays)
    ref = phase_utilities(jnp.asarray(arrays["cross_hessian"]), jnp.asarray(arrays["score_difference"]))
    np.testing.assert_allclose(u["row"], ref["row"], rtol=1e-5)
    grads = jax.grad(lambda p: method.loss(p, arrays, None)[0])(phi)
    assert all(bool(jnp.all(jnp.isfinite(g))) for g in jax.tree_util.tree_leaves(grads))


def test_toy_ground_truth_adapter_recovers_the_phase_graphs():
    """At W = M^{-1} the pulled-back cross-Hessians are A_φ (+ the noise): the coupling edge
    arm -> cube1 appears in the rare phase only."""
    signals, phase, mixing = phase_toy_signals(400, 0.25, noise=0.0, seed=2)
    jac = np.broadcast_to(np.linalg.inv(mixing), signals.cross_hessian.shape)
    h, _ = pull_back(jnp.asarray(jac), jnp.asarray(jac), jnp.asarray(signals.cross_hessian),
                     jnp.asarray(signals.score_difference))
    h = np.asarray(h)
    np.testing.assert_allclose(h[phase == 0], np.broadcast_to(np.eye(3), h[phase == 0].shape), atol=1e-4)
    np.testing.assert_allclose(h[phase == 1][:, 1, 0], 0.8, atol=1e-4)


def test_config_checks():
    with pytest.raises(ValueError):
        PhaseNashConfig(3, 2, 2, (0.5, 0.6))
    with pytest.raises(ValueError):
        PhaseNashConfig(3, 2, 2, (0.5, 0.5), objective="sum")
    with pytest.raises(ValueError):
        PhaseNashConfig(1, 2, 1, (1.0,))


def test_chapter6_cells_protocol():
    """The reproduce protocol of actlib.experiments.nms: names, hashes, modes, bad input."""
    from actlib.experiments.nms import CubeCell, TaxiPhaseCell, runs

    quick, full = runs("quick"), runs("full", methods=["nms"])
    assert [c.name for c in quick] == ["ch6_taxi_nms", "ch6_cube_double_nms"]  # no curves in quick mode
    assert [c.name for c in full] == ["ch6_taxi_nms", "ch6_taxi_nms_tuned", "ch6_cube_double_nms", "ch6_cube_triple_nms"]
    tuned = full[1]
    assert tuned.pretrain.tuned == "ch3_taxi_acf_quick" and tuned.seeds == (0, 1, 2, 3, 4)
    assert tuned.pretrain.config_hash == load_result("ch3_taxi_acf_tuned")["config"]["config_hash"]  # Chapter 3's cell
    curves = [c.name for c in runs("full", methods=["curve"])]
    assert curves == [f"ch6_curve_cube_{n}_k{k}" for n in ("double", "triple") for k in ("1", "1_5", "1_5_10")]
    objectives = [c.name for c in runs("full", methods=["objectives"])]
    assert objectives == ["ch6_cube_double_nms_objectives", "ch6_cube_triple_nms_objectives"]
    assert [c.name for c in runs("full")] == [c.name for c in full] + curves + objectives
    assert runs("quick", methods=["objectives"]) == []  # full mode only
    assert isinstance(quick[0], TaxiPhaseCell) and isinstance(quick[1], CubeCell)
    assert quick[1].config_hash != full[1].config_hash
    assert quick[1].config_hash == runs("quick", domains=["cube-double"])[0].config_hash
    assert all(len(c.seeds) >= 1 and c.steps > 0 and "timing" not in c.as_config() for c in full)
    with pytest.raises(KeyError):
        runs("quick", domains=["pinball"])
    with pytest.raises(KeyError):
        runs("quick", methods=["gcl"])
    with pytest.raises(KeyError):
        CubeCell("cube-single", (0,), 10, 10, (1,), 1)


def test_cube_curve_cells_check_their_input_and_name_their_kappas():
    from actlib.experiments.nms_curves import CubeCurveCell

    cell = CubeCurveCell("cube-double", (1, 5))
    assert cell.name == "ch6_curve_cube_double_k1_5" and cell.seeds == (0,) and cell.steps == 4_000
    assert cell.as_config()["scored_on"].startswith("validation")
    assert cell.config_hash != CubeCurveCell("cube-double", (1, 5, 10)).config_hash
    with pytest.raises(KeyError, match="cube-single"):
        CubeCurveCell("cube-single", (1,))
    for bad in ({"kappas": ()}, {"kappas": (5, 1)}, {"checkpoints": (0, 10)}, {"adapter_checkpoints": (10, 10)}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            CubeCurveCell("cube-double", **{"kappas": (1,), **bad})


def test_plateau_is_the_first_checkpoint_near_the_best():
    from actlib.experiments.nms_curves import plateau

    assert plateau([250, 500, 1000, 2000], [0.10, 0.30, 0.39, 0.40]) == 1000  # 0.39 >= 0.40 - 0.02
    assert plateau([250, 500], [0.5, 0.1]) == 250
    assert plateau([], []) is None
    with pytest.raises(ValueError, match="length"):
        plateau([1, 2], [0.1])
