"""Tests of actlib.theory.abstraction: grounded abstract models of Chapter 5 and Appendix B."""

from __future__ import annotations

from itertools import product

import numpy as np
import pytest

from actlib.theory import abstraction as ab


def three_state_mdp(gamma=0.5):
    """Hand-built: s0 -> s2, s1 -> s0, s2 -> s2 under the single option; p0 = (1/2, 1/2, 0)."""
    T = np.zeros((3, 1, 3))
    T[0, 0, 2] = T[1, 0, 0] = T[2, 0, 2] = 1.0
    R = np.array([[1.0], [0.0], [0.0]])
    return ab.make_option_mdp(T, R, np.ones((3, 1)), [0.5, 0.5, 0.0], gamma)


# ----------------------------------------------------------------------------- golden cases
def test_identity_abstraction_preserves_everything():
    for seed in range(4):
        mdp = ab.random_option_mdp(5, 3, 2, seed)
        r = ab.check_value_preservation(mdp, np.arange(5), horizon=2)
        assert r["is_preserving"] and r["B_equal"] and r["theorem_5_2_6"]
        assert r["max_joint_gap"] < 1e-12 and r["value_gap"] < 1e-10


def test_merging_two_states_with_different_dynamics_has_the_hand_computed_gaps():
    mdp = three_state_mdp()
    phi = np.array([0, 0, 1])
    d = ab.dynamics_gaps(mdp, ab.make_abstraction(phi, mdp))
    assert d["transition_gap"] == pytest.approx(1.0) and not d["transition_preserving"]
    fs = ab.future_state_gaps(mdp, ab.make_abstraction(phi, mdp), horizon=2)
    # B_1: true {(0,2): 1/2, (1,0): 1/2}; grounded p0(s0) (1/2, 0, 1/2)(s1): TV 1/2
    assert fs["joint_gap"][1] == pytest.approx(0.5)
    assert fs["joint_gap"][2] == pytest.approx(5 / 8)
    assert fs["marginal_gap"][1] == pytest.approx(0.0, abs=1e-12)  # law of s_1 agrees
    assert fs["marginal_gap"][2] == pytest.approx(0.25)  # (0, 0, 1) vs (1/4, 0, 3/4)
    vg = ab.value_gap(mdp, ab.make_abstraction(phi, mdp))
    # v = (1, 1/2, 0); tuple (0, o, 0) is grounded on s0 but its abstract value is 4/3
    assert vg["value_gap"] == pytest.approx(1 / 3)
    r = ab.check_value_preservation(mdp, phi)
    assert r["theorem_5_2_6"] and not r["B_equal"]


def test_preserving_construction_and_its_perturbation_both_directions():
    phi = np.array([0, 0, 1, 1, 1, 2])
    for seed in range(3):
        r0 = ab.check_value_preservation(ab.random_preserving_mdp(phi, seed=seed), phi)
        assert r0["is_preserving"] and r0["B_equal"] and r0["value_gap"] < 1e-10
        r1 = ab.check_value_preservation(ab.random_preserving_mdp(phi, seed=seed, eps=0.2), phi)
        assert not r1["transition_preserving"] and r1["max_joint_gap"] > 1e-4
        assert r0["theorem_5_2_6"] and r1["theorem_5_2_6"]


def test_gaps_grow_from_zero_with_the_perturbation():
    phi = np.array([0, 0, 0, 1, 1])
    gaps = [
        ab.check_value_preservation(ab.random_preserving_mdp(phi, seed=7, eps=e), phi)[
            "max_joint_gap"
        ]
        for e in (0.0, 0.05, 0.3)
    ]
    assert gaps[0] < 1e-12 < gaps[1] < gaps[2]


def test_discount_reading_matters_only_when_durations_vary():
    phi = np.array([0, 0, 1, 1, 1, 2])
    mdp = ab.random_preserving_mdp(phi, seed=3)
    A = ab.make_abstraction(phi, mdp)
    assert ab.value_gap(mdp, A, discount="expected")["value_gap"] < 1e-10
    spread = max(np.ptp(mdp.duration[phi == z], axis=0).max() for z in range(3))
    assert spread > 0.1  # the construction gives durations that differ inside blocks
    assert ab.value_gap(mdp, A, discount="duration")["value_gap"] > 1e-8


def test_initiation_condition_is_invisible_to_B_t():
    phi = np.array([0, 0, 1, 1])
    mdp = ab.random_preserving_mdp(phi, seed=5)
    init = np.ones((4, mdp.T.shape[1]), dtype=bool)
    init[0, 0] = False  # Eq. 5.2 fails in block 0 for option 0
    mdp = mdp._replace(initiation=init)
    r = ab.check_value_preservation(mdp, phi)
    assert r["initiation_mismatch"] == 1 and not r["is_preserving"]
    assert r["transition_preserving"] and r["B_equal"]


def test_value_loss_bound_holds_on_random_instances():
    phi = np.array([0, 0, 1, 1, 2])
    for seed in range(4):
        mdp = ab.random_preserving_mdp(phi, seed=seed, eps=0.3)
        b = ab.value_loss_bound(mdp, ab.make_abstraction(phi, mdp))
        assert b["holds"] and b["eps_T"] > 0


# ----------------------------------------------------------------------------- references
def test_future_state_gap_matches_a_plain_loop():
    rng = np.random.default_rng(11)
    S, Z = 4, 2
    T = rng.dirichlet(np.ones(S), size=(S, 1))
    mdp = ab.make_option_mdp(
        T, rng.normal(size=(S, 1)), np.ones((S, 1)), rng.dirichlet(np.ones(S)), 0.9
    )
    phi = np.array([0, 1, 0, 1])
    A = ab.make_abstraction(phi, mdp)
    M = ab.abstract_mdp(mdp, A)
    fs = ab.future_state_gaps(mdp, A, horizon=2)
    N = M.G.shape[0]
    for t in (1, 2):
        tv = 0.0
        for states in product(range(S), repeat=t + 1):
            b = mdp.p0[states[0]] * np.prod(
                [mdp.T[states[i - 1], 0, states[i]] for i in range(1, t + 1)]
            )
            bb = 0.0
            for bars in product(range(N), repeat=t + 1):
                p = M.p0[bars[0]] * M.G[bars[0], states[0]]
                for i in range(1, t + 1):
                    p *= M.T[bars[i - 1], 0, bars[i]] * M.G[bars[i], states[i]]
                bb += p
            tv += 0.5 * abs(b - bb)
        assert fs["joint_gap"][t] == pytest.approx(tv, abs=1e-12)
    assert M.T_label.shape == (Z, 1, S)


def test_ground_values_match_planning_policy_evaluation_for_label_policies():
    from actlib.tabular import policy_evaluation

    mdp = ab.random_option_mdp(5, 3, 2, seed=4)
    mdp = mdp._replace(duration=np.ones_like(mdp.duration))  # then gamma^kappa = gamma
    phi = np.array([0, 1, 0, 1, 1])
    A = ab.make_abstraction(phi, mdp)
    label_policy = np.array([1, 0])
    last = ab.abstract_mdp(mdp, A).tuples[:, 2]
    v = ab.ground_values(mdp, A, label_policy[last])  # the policy sees only the label
    v_ref = policy_evaluation(mdp.T, mdp.R, mdp.gamma, label_policy[phi])  # options as actions
    consistent = phi[:, None] == last[None, :]  # pairs (s, tuple) with s in the tuple's block
    np.testing.assert_allclose(
        v[consistent], np.broadcast_to(v_ref[:, None], v.shape)[consistent], atol=1e-10
    )


def test_relabelling_states_and_labels_leaves_every_gap_unchanged():
    phi = np.array([0, 0, 1, 1, 2, 2])
    mdp = ab.random_preserving_mdp(phi, seed=2, eps=0.15)
    base = ab.check_value_preservation(mdp, phi)
    perm = np.random.default_rng(0).permutation(6)  # new state k is old state perm[k]
    mdp2 = ab.make_option_mdp(
        mdp.T[perm][:, :, perm], mdp.R[perm], mdp.duration[perm], mdp.p0[perm], mdp.gamma
    )
    relabel = np.array([2, 0, 1])
    r = ab.check_value_preservation(mdp2, relabel[phi[perm]])
    for key in ("transition_gap", "max_joint_gap"):
        assert r[key] == pytest.approx(base[key], abs=1e-12)
    np.testing.assert_allclose(r["joint_gap"], base["joint_gap"], atol=1e-12)
    assert r["value_gap"] == pytest.approx(base["value_gap"], abs=1e-10)


def test_groundings_are_distributions_on_their_blocks():
    phi = np.array([0, 1, 1, 0, 2])
    mdp = ab.random_option_mdp(5, seed=9)
    M = ab.abstract_mdp(mdp, ab.make_abstraction(phi, mdp))
    np.testing.assert_allclose(M.G.sum(1), 1.0)
    assert np.all((M.G > 0) <= (phi[None, :] == M.tuples[:, 2:3]))
    np.testing.assert_allclose(M.T.sum(-1), 1.0)
    np.testing.assert_allclose(M.p0.sum(), 1.0)


def test_deterministic_under_a_seed():
    a = ab.random_preserving_mdp([0, 0, 1], seed=3, eps=0.1)
    b = ab.random_preserving_mdp([0, 0, 1], seed=3, eps=0.1)
    for x, y in zip(a[:4], b[:4], strict=True):
        np.testing.assert_array_equal(x, y)


# ----------------------------------------------------------------------------- bad input
def test_bad_inputs_raise():
    mdp = three_state_mdp()
    with pytest.raises(ValueError, match="sum to 1"):
        ab.make_option_mdp(np.ones((3, 1, 3)), np.zeros((3, 1)), np.ones((3, 1)), [1, 0, 0], 0.9)
    with pytest.raises(ValueError, match="gamma"):
        ab.make_option_mdp(mdp.T, mdp.R, mdp.duration, mdp.p0, 1.0)
    with pytest.raises(ValueError, match=r"\[S, O\]"):
        ab.make_option_mdp(mdp.T, mdp.R[:2], mdp.duration, mdp.p0, 0.9)
    with pytest.raises(ValueError, match="labels"):
        ab.make_abstraction([0, 2, 2])
    with pytest.raises(TypeError):
        ab.make_abstraction([0.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="entries"):
        ab.make_abstraction([0, 1], mdp)
    with pytest.raises(ValueError, match="supported"):
        ab.make_abstraction([0, 0, 1], weights=[[0.5, 0.0, 0.5], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="discount"):
        ab.abstract_mdp(mdp, ab.make_abstraction([0, 0, 1], mdp), discount="gamma")
    with pytest.raises(ValueError, match="horizon"):
        ab.future_state_gaps(mdp, ab.make_abstraction([0, 0, 1], mdp), horizon=0)
    with pytest.raises(ValueError, match="lower the horizon"):
        ab.future_state_gaps(mdp, ab.make_abstraction([0, 0, 1], mdp), horizon=14)
    with pytest.raises(TypeError, match="OptionMDP"):
        ab.dynamics_gaps((mdp.T, mdp.R), ab.make_abstraction([0, 0, 1]))
    with pytest.raises(ValueError, match="eps"):
        ab.random_preserving_mdp([0, 0, 1], eps=2.0)
