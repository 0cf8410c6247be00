"""Tests of the reference generator of the toy DBN domains (actlib.envs.toy_dbn, opt-in) and of the
generator option of the Nash-ACF cells (actlib.experiments.nash)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from actlib.envs.collect import collect_domain
from actlib.envs.toy_dbn import (
    DBN_DOMAINS,
    GENERATORS,
    REF_OBS_NOISE,
    REFERENCE_DOMAINS,
    ReferenceToyDBN,
    get_reference_domain,
)
from actlib.metrics import baseline_r2

I4 = np.eye(4, dtype=int)
TRIL = np.tril(np.ones((4, 4), int))
GOLDEN_G_Z = {  # the graph shapes stated in REFERENCE_DOMAINS's docstring
    "diagonal": I4,
    "lower_triangular": TRIL,
    "coupled_actions": [[1, 0, 0, 0], [1, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]],
    "dense_dag": TRIL.T,
    "two_cycle": [[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 1, 1], [0, 0, 1, 1]],
}
# The reference's largest measured b_j (docs/reference/toy_dbn_reference.md, section 3).
REFERENCE_MAX_BASELINE = 0.07


@pytest.mark.parametrize("name", tuple(GOLDEN_G_Z))
def test_graph_shapes_are_the_stated_ones(name):
    d = REFERENCE_DOMAINS[name]
    np.testing.assert_array_equal(d.G_z, GOLDEN_G_Z[name])
    np.testing.assert_array_equal(d.G_a, DBN_DOMAINS[name].G_a)  # the thesis's action graphs are kept
    np.testing.assert_array_equal(d.beta, DBN_DOMAINS[name].beta)
    assert d.sigma == 0.01 and d.step == 0.5 and d.obs_noise == REF_OBS_NOISE
    assert d.n_actions == DBN_DOMAINS[name].n_actions and d.action_names[0] == "noop"
    assert not d.G_z.flags.writeable


def test_mechanism_and_closed_form_derivatives():
    d = REFERENCE_DOMAINS["lower_triangular"]
    s = np.random.default_rng(0).standard_normal((16, 4))
    a = np.arange(16) % d.n_actions
    m = d.mean_next_state(s, a)
    i = 3  # target s3 has every factor as a parent: frequency 6/pi, phase 3
    expected = s[:, i] + 0.5 * np.sin(s * 6 / np.pi + 3).sum(1) + d.b * (d.action_effects[a] @ d.beta.T)[:, i]
    np.testing.assert_allclose(m[:, i], expected, rtol=1e-12)
    jac = [jax.jacfwd(lambda row, act=int(act): d.mean_next_state(row[None], act)[0])(jnp.asarray(row))
           for row, act in zip(s, a, strict=True)]
    np.testing.assert_allclose(d.true_cross_hessian(s) * d.sigma**2, np.asarray(jac), rtol=1e-5, atol=1e-6)
    delta = (m - d.mean_next_state(s, 0)) / d.sigma**2
    closed = d.true_score_difference(s)                      # [N, |A| - 1, K]
    assert closed.shape == (16, d.n_actions - 1, 4)
    for row in range(16):
        np.testing.assert_allclose(delta[row], closed[row, a[row] - 1] if a[row] else 0.0, atol=1e-6)


@pytest.mark.parametrize("name", tuple(GOLDEN_G_Z))
def test_baselines_are_small_on_the_reference_generator(name):
    data = collect_domain(name, 2_000, seed=0, generator="reference")
    b_ref = baseline_r2(data.state, seed=0, steps=300)
    assert b_ref.max() <= REFERENCE_MAX_BASELINE, b_ref


def test_reference_baselines_are_below_the_current_generators_on_a_chained_domain():
    b = {g: baseline_r2(collect_domain("dense_dag", 2_000, seed=0, generator=g).state, seed=0, steps=300)
         for g in GENERATORS}
    assert b["reference"].max() < b["current"].max()


def test_mixing_is_non_lossy():
    d = REFERENCE_DOMAINS["two_cycle"]
    s = np.random.default_rng(1).standard_normal((256, 4))
    np.testing.assert_allclose(d.invert(d.observe_clean(s)), s, atol=1e-5)  # float32 weights
    # with the observation noise, a linear read-out of the inverted observations still recovers s
    data = collect_domain("two_cycle", 2_000, seed=3, generator="reference")
    recovered = d.invert(data.obs)
    r2 = 1 - ((recovered - data.state) ** 2).mean(0) / data.state.var(0)
    assert r2.min() > 0.99, r2


def test_observations_are_standardised_with_noise():
    d = REFERENCE_DOMAINS["diagonal"]
    mean, std = d.standardisation
    assert mean.shape == std.shape == (16,) and (std > 0).all()
    data = collect_domain("diagonal", 4_000, seed=0, generator="reference")
    pooled = np.concatenate([data.obs, data.next_obs])
    np.testing.assert_allclose(pooled.mean(0), 0.0, atol=0.1)
    np.testing.assert_allclose(pooled.std(0), 1.0, atol=0.1)
    noise = data.obs - d.observe_clean(data.state)
    np.testing.assert_allclose(noise.std(), REF_OBS_NOISE, rtol=0.05)


def test_single_transitions_from_iid_starts_and_determinism():
    a = collect_domain("dbn_coupled_actions", 500, seed=7, generator="reference")
    b = collect_domain("coupled_actions", 500, seed=7, generator="reference")
    for field in ("obs", "next_obs", "state", "action"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    c = collect_domain("coupled_actions", 500, seed=8, generator="reference")
    assert not np.array_equal(a.state, c.state)
    assert abs(a.state.mean()) < 0.2 and abs(a.state.std() - 1) < 0.1  # N(0, I) starts
    assert a.obs.dtype == np.float32 and a.obs.shape == (500, 16)
    # the current generator is collect() of the environment, unchanged
    from actlib.envs import collect
    np.testing.assert_array_equal(collect_domain("diagonal", 200, seed=0).obs,
                                  collect("dbn_diagonal", 200, seed=0).obs)


def test_environment_api():
    env = ReferenceToyDBN("dense_dag", sigma=0.02)
    assert env.domain.sigma == 0.02 and env.max_steps == 1 and env.n_actions == 9
    obs, info = env.reset(seed=0)
    assert obs.shape == (16,) and info["state"].shape == (4,)
    _, _, terminated, truncated, _ = env.step(1)
    assert truncated and not terminated


@pytest.mark.parametrize("call, match", [
    (lambda: collect_domain("diagonal", 10, seed=0, generator="thesis"), "generator"),
    (lambda: get_reference_domain("chain"), "domain"),
    (lambda: ReferenceToyDBN("diagonal", max_steps=0), "max_steps"),
    (lambda: ReferenceToyDBN("diagonal", sigma=0.0), "sigma"),
    (lambda: ReferenceToyDBN("diagonal", obs_noise=-1.0), "obs_noise"),
    (lambda: REFERENCE_DOMAINS["diagonal"].replace(rho=0.9), "rho"),
    (lambda: REFERENCE_DOMAINS["diagonal"].mean_next_state(np.zeros((2, 3)), 0), "shape"),
    (lambda: REFERENCE_DOMAINS["diagonal"].mean_next_state(np.zeros((2, 4)), 9), "actions"),
])
def test_bad_arguments_are_refused(call, match):
    with pytest.raises((ValueError, KeyError, TypeError), match=match):
        call()


def test_nash_cell_generator_option_keeps_current_hashes():
    from actlib.experiments.nash import make_nash_cell

    current = make_nash_cell("dbn_diagonal", mode="quick")
    assert "generator" not in current.as_config() and current.name == "ch4_dbn_diagonal_nash"
    assert make_nash_cell("dbn_diagonal", mode="quick", generator="current").config_hash == current.config_hash
    reference = make_nash_cell("dbn_diagonal", mode="quick", generator="reference")
    assert reference.as_config()["generator"] == "reference" and reference.config_hash != current.config_hash
    assert reference.name == "ch4_dbn_diagonal_nash_reference"
    with pytest.raises(ValueError, match="generator"):
        make_nash_cell("dbn_diagonal", mode="quick", generator="other")
    with pytest.raises(ValueError, match="toy DBN domains only"):
        make_nash_cell("taxi", mode="quick", generator="reference")


def test_domain_overrides_enter_the_config_only_when_given():
    from actlib.experiments.nash import make_nash_cell
    from actlib.experiments.toy_dbn_diagnosis import diagnosis_cell, result_name

    plain = diagnosis_cell("diagonal", "current")
    assert "domain_overrides" not in plain.as_config()
    assert plain.config_hash == make_nash_cell("dbn_diagonal", mode="quick", variants=("nash_at", "ws_at"),
                                               seeds=(0,)).config_hash
    ablation = diagnosis_cell("diagonal", "current", overrides=[("sigma", 0.01)])
    assert ablation.as_config()["domain_overrides"] == [["sigma", 0.01]] and ablation.config_hash != plain.config_hash
    assert result_name("diagonal", "current", ablation.domain_overrides) == "ch4_diagnosis_diagonal_current_sigma0.01"
    assert result_name("dbn_diagonal", "reference") == "ch4_diagnosis_diagonal_reference"
    data = collect_domain("diagonal", 100, seed=0, sigma=0.01)
    from actlib.envs import collect
    np.testing.assert_array_equal(data.obs, collect("dbn_diagonal", 100, seed=0, sigma=0.01).obs)


def test_adapter_ablations_change_only_the_adapter_and_are_named_by_it():
    from actlib.experiments import toy_dbn_diagnosis as diagnosis

    plain = diagnosis.diagnosis_cell("diagonal", "reference")
    coupling = diagnosis.diagnosis_cell("diagonal", "reference", adapter=[("adapter_layers", 2)])
    df = diagnosis.diagnosis_cell("diagonal", "reference", adapter=[("factor_disagreement", "K-1")])
    assert coupling.adapter_layers == 2 and df.factor_disagreement == "K-1"
    assert coupling.pretrain == plain.pretrain == df.pretrain  # the same ACF pretraining
    assert len({plain.config_hash, coupling.config_hash, df.config_hash}) == 3
    assert diagnosis._adapter(plain) == []
    names = [diagnosis.result_name(c.domain, c.generator, c.domain_overrides, diagnosis._adapter(c))
             for c in (plain, coupling, df)]
    assert names == ["ch4_diagnosis_diagonal_reference", "ch4_diagnosis_diagonal_reference_layers2",
                     "ch4_diagnosis_diagonal_reference_dfK-1"]
    with pytest.raises(ValueError, match="adapter"):
        diagnosis.diagnosis_cell("diagonal", "reference", adapter=[("adapter_hidden", 8)])
