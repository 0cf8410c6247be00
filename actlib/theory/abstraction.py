"""Grounded abstract models of Chapter 5 (§5.1–5.2) and Appendix B, on finite option MDPs.

Objects (all NumPy; ``S`` ground states, ``O`` options, ``Z`` abstract labels):

* :class:`OptionMDP` — the ground MDP of Def. 5.2.1 at the option level: ``T [S, O, S]`` the
  end-state distribution ``T(s'|s, o)`` of each option, ``R [S, O]`` its accumulated discounted
  reward, ``duration [S, O]`` its expected execution time ``kappa(s, o)``, ``p0 [S]``, ``gamma``
  and the initiation sets ``initiation bool [S, O]``. :func:`options_to_mdp` builds one from a
  primitive MDP with :func:`actlib.planning.option_models`; :func:`random_option_mdp` and
  :func:`random_preserving_mdp` draw seeded random ones.
* :class:`Abstraction` — a map ``phi: S -> [Z]`` with a *grounding weight* ``weights [Z, S]`` per
  label (a distribution supported on ``phi^{-1}(z)``, the probabilistic grounding of §5.1 restricted
  to aggregation). It defines the label-level model ``T(s'|z, o) = sum_s w_z(s) T(s'|s, o)``, the
  quantity the construction of §5.2.2 calls ``T(s'|z, o)``; when ``phi`` is dynamics preserving it
  does not depend on ``w`` (every reachable ``s`` in the block has the same row).
* :class:`AbstractMDP` — the construction after Thm. 5.2.6: abstract states are transition tuples
  ``s_bar = (z_hat, o_hat, z)`` plus initial tuples ``(bot, bot, z)``, with groundings
  ``G(s'|z, o, z') = T(s'|z, o) 1[phi(s') = z'] / T_bar(z'|z, o)`` (initial:
  ``p0(s) 1[phi(s) = z] / p0(z)``), ``T_bar(s_bar'|s_bar, o) = T_bar(z'|z, o)`` for compatible
  tuples, ``R_bar = E_G[R]`` and an abstract discount (see :func:`abstract_mdp`).

What is computed:

* Def. 5.2.5 (dynamics preservation) — :func:`dynamics_gaps`: the largest total-variation
  distance between ``T(.|s, o)`` of two reachable states with the same label (Eq. 5.1) and the
  number of (label, option) pairs whose initiation differs inside the block (Eq. 5.2).
* Def. 5.2.4 — :func:`future_state_gaps`: ``B_t(s_t, ..., s_0 | o_0..o_{t-1})`` is the *joint*
  law of the ground trajectory, ``p0(s_0) prod_i T(s_i|s_{i-1}, o_{i-1})``; ``B_bar_t`` is the joint
  law obtained by simulating the abstract model and grounding every abstract state,
  ``sum_{s_bar} p_bar0(s_bar_0) G_{s_bar_0}(s_0) prod_i T_bar(s_bar_i|s_bar_{i-1}, o) G_{s_bar_i}(s_i)``.
  Both are enumerated over every option sequence up to a horizon and compared in total variation
  (joint and marginal of ``s_t``). Thm. 5.2.6 / B.0.1: the joint gap is zero at every ``t`` iff
  Eq. 5.1 holds on the reachable states.
* Cor. 5.2.7 — :func:`value_gap`: for a policy on abstract states, the abstract value
  ``v_bar(s_bar)`` against ``E_{s ~ G_s_bar}[v(s, s_bar)]``, where ``v(s, s_bar)`` is the exact
  ground value of following the abstract policy (the ground process carries the abstract tuple,
  which is a deterministic function of the history). Thm. B.0.4 — :func:`value_loss_bound`.
* :func:`check_value_preservation` — the one-call entry point returning all of the above.

Our reading where the thesis leaves a choice, each exposed as an argument:

* discounting: the ground value is ``v(s) = sum_o pi(o) [R(s, o) + gamma^kappa(s,o) sum_s' T v(s')]``
  (the expected-length model of Def. 5.2.1, ``elm`` of :func:`~actlib.planning.option_models`).
  The abstract discount ``discount="expected"`` is ``E_G[gamma^kappa]`` (Cor. 5.2.7 then holds
  exactly); ``discount="duration"`` is ``gamma^{E_G[kappa]}`` with the thesis's
  ``tau_bar = E_G[tau]``, exact only when ``kappa`` is constant on each grounding's support.
* Eq. 5.1 is checked for every option at every reachable state (as printed, not only inside the
  initiation set); Eq. 5.2 is reported separately since ``B_t`` does not involve it.
* tuples ``(z, o, z')`` with ``T_bar(z'|z, o) = 0`` (never produced by the abstract model) get the
  fallback grounding ``w_{z'}``; initial tuples with ``p0(z) = 0`` likewise.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from actlib import checks
from actlib.tabular import option_models

__all__ = [
    "Abstraction",
    "AbstractMDP",
    "OptionMDP",
    "abstract_mdp",
    "check_value_preservation",
    "dynamics_gaps",
    "future_state_gaps",
    "ground_values",
    "make_abstraction",
    "make_option_mdp",
    "options_to_mdp",
    "random_option_mdp",
    "random_preserving_mdp",
    "reachable_states",
    "value_gap",
    "value_loss_bound",
]

_ATOL = 1e-9
_MAX_JOINT = 4_000_000  # entries of the largest joint table future_state_gaps may build
DISCOUNTS = ("expected", "duration")


# ----------------------------------------------------------------------------- objects
class OptionMDP(NamedTuple):
    """Ground MDP over options (Def. 5.2.1).

    Attributes:
        T: ``float [S, O, S]``, ``T[s, o, s'] = T(s'|s, o)``, the option's end-state distribution.
        R: ``float [S, O]``, accumulated discounted reward ``R(s, o)``.
        duration: ``float [S, O]``, expected execution time ``kappa(s, o)`` (>= 0).
        p0: ``float [S]``, initial state distribution.
        gamma: discount in ``[0, 1)``.
        initiation: ``bool [S, O]``, ``I_o(s)``.
    """

    T: np.ndarray
    R: np.ndarray
    duration: np.ndarray
    p0: np.ndarray
    gamma: float
    initiation: np.ndarray


class Abstraction(NamedTuple):
    """A state aggregation ``phi`` with one grounding weight per label.

    Attributes:
        phi: ``int [S]`` labels in ``[0, Z)``, every label used.
        weights: ``float [Z, S]``, row ``z`` a distribution supported on ``phi^{-1}(z)``.
    """

    phi: np.ndarray
    weights: np.ndarray


class AbstractMDP(NamedTuple):
    """The abstract MDP of Def. 5.2.2 built as after Thm. 5.2.6 (tuple states).

    ``N = Z + Z * O * Z`` abstract states: index ``z`` is the initial tuple ``(-1, -1, z)``, index
    ``Z + (z * O + o) * Z + z'`` the tuple ``(z, o, z')``.

    Attributes:
        tuples: ``int [N, 3]`` the tuple of each abstract state (``-1`` for bot).
        G: ``float [N, S]`` groundings ``G_s_bar``.
        T: ``float [N, O, N]`` abstract transitions.
        R: ``float [N, O]`` ``E_G[R]``.
        gamma: ``float [N, O]`` abstract discount factor per (state, option).
        duration: ``float [N, O]`` ``E_G[kappa]``.
        p0: ``float [N]`` initial abstract distribution (mass on initial tuples only).
        T_label: ``float [Z, O, S]`` label-level model ``T(s'|z, o)``.
        T_bar_label: ``float [Z, O, Z]`` ``T_bar(z'|z, o)``.
    """

    tuples: np.ndarray
    G: np.ndarray
    T: np.ndarray
    R: np.ndarray
    gamma: np.ndarray
    duration: np.ndarray
    p0: np.ndarray
    T_label: np.ndarray
    T_bar_label: np.ndarray


# ----------------------------------------------------------------------------- validation
def _stochastic(x, shape_desc: str, name: str, atol: float = 1e-8) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"{name} must be a numeric array {shape_desc}, got {type(x).__name__}"
        ) from exc
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    if np.any(a < -atol):
        raise ValueError(f"{name} must be non-negative; smallest entry {a.min():.3g}")
    sums = a.sum(axis=-1)
    if a.size and np.max(np.abs(sums - 1.0)) > 1e-6:
        raise ValueError(
            f"every {name} row over the last axis must sum to 1; worst sums to "
            f"{sums.flat[np.argmax(np.abs(sums - 1.0))]:.6g}"
        )
    return np.clip(a, 0.0, None)


def make_option_mdp(T, R, duration, p0, gamma: float, initiation=None) -> OptionMDP:
    """Validate and pack an :class:`OptionMDP`.

    Args:
        T: ``[S, O, S]`` end-state distributions (rows sum to 1).
        R: ``[S, O]`` rewards.
        duration: ``[S, O]`` expected durations, non-negative.
        p0: ``[S]`` initial distribution.
        gamma: discount in ``[0, 1)``.
        initiation: ``bool [S, O]`` (default: every option everywhere).

    Returns:
        :class:`OptionMDP` with float64 / bool arrays.
    """
    T = _stochastic(T, "[S, O, S]", "T")
    if T.ndim != 3 or T.shape[0] != T.shape[2] or T.shape[0] == 0 or T.shape[1] == 0:
        raise ValueError(f"T must have shape [S, O, S] with S, O >= 1; got {T.shape}")
    S, n_opt, _ = T.shape
    R = np.asarray(R, dtype=np.float64)
    duration = np.asarray(duration, dtype=np.float64)
    for name, a in (("R", R), ("duration", duration)):
        if a.shape != (S, n_opt) or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be a finite [S, O] = {(S, n_opt)} array; got {a.shape}")
    if np.any(duration < 0):
        raise ValueError("duration must be non-negative")
    p0 = _stochastic(p0, "[S]", "p0")
    if p0.shape != (S,):
        raise ValueError(f"p0 must have shape [S] = ({S},); got {p0.shape}")
    if not (np.isscalar(gamma) and 0.0 <= float(gamma) < 1.0):
        raise ValueError(f"gamma must be a scalar in [0, 1); got {gamma!r}")
    if initiation is None:
        initiation = np.ones((S, n_opt), dtype=bool)
    initiation = np.asarray(initiation)
    if initiation.shape != (S, n_opt) or not np.all((initiation == 0) | (initiation == 1)):
        raise ValueError(f"initiation must be a binary [S, O] = {(S, n_opt)} array")
    return OptionMDP(T, R, duration, p0, float(gamma), initiation.astype(bool))


def _check_mdp(mdp) -> OptionMDP:
    if not isinstance(mdp, OptionMDP):
        raise TypeError(f"expected an OptionMDP (see make_option_mdp), got {type(mdp).__name__}")
    return mdp


def make_abstraction(phi, mdp: OptionMDP | None = None, weights=None) -> Abstraction:
    """Validate ``phi`` and attach grounding weights.

    Args:
        phi: ``int [S]`` labels; the labels used must be exactly ``0..Z-1``.
        mdp: if given, ``phi`` must have ``S`` entries and the default weights are uniform over
            the block's *reachable* states (:func:`reachable_states`; the whole block if none is).
        weights: ``[Z, S]`` explicit grounding weights, each row a distribution on its block.

    Returns:
        :class:`Abstraction`.
    """
    phi_arr = np.asarray(phi)
    if phi_arr.ndim != 1 or phi_arr.size == 0 or not np.issubdtype(phi_arr.dtype, np.integer):
        raise TypeError(
            f"phi must be a non-empty int [S] array; got {phi_arr.dtype} {phi_arr.shape}"
        )
    Z = int(phi_arr.max()) + 1
    if phi_arr.min() < 0 or len(np.unique(phi_arr)) != Z:
        raise ValueError(f"phi must use exactly the labels 0..{Z - 1}; got {np.unique(phi_arr)}")
    S = phi_arr.size
    if mdp is not None and _check_mdp(mdp).T.shape[0] != S:
        raise ValueError(f"phi has {S} entries but the MDP has {mdp.T.shape[0]} states")
    block = np.arange(Z)[:, None] == phi_arr[None, :]  # [Z, S]
    if weights is None:
        mask = block.copy()
        if mdp is not None:
            reach = reachable_states(mdp)
            has = (block & reach[None]).any(axis=1)
            mask[has] = block[has] & reach[None, :]
        weights = mask / mask.sum(axis=1, keepdims=True)
    else:
        weights = _stochastic(weights, "[Z, S]", "weights")
        if weights.shape != (Z, S):
            raise ValueError(f"weights must have shape [Z, S] = {(Z, S)}; got {weights.shape}")
        if np.any(weights[~block] > 0):
            raise ValueError("weights row z must be supported on phi^{-1}(z)")
    return Abstraction(phi_arr.astype(np.int64), np.asarray(weights, dtype=np.float64))


def _check_abstraction(mdp: OptionMDP, abstraction) -> Abstraction:
    if not isinstance(abstraction, Abstraction):
        raise TypeError(
            f"expected an Abstraction (see make_abstraction), got {type(abstraction).__name__}"
        )
    if abstraction.phi.shape != (mdp.T.shape[0],):
        raise ValueError(
            f"abstraction has {abstraction.phi.size} states but the MDP has {mdp.T.shape[0]}"
        )
    return abstraction


# ----------------------------------------------------------------------------- builders
def options_to_mdp(P, R, gamma: float, options, p0=None, initiation=None) -> OptionMDP:
    """Option-level MDP from a primitive MDP via :func:`actlib.planning.option_models`.

    Args:
        P: ``[S, A, S]`` primitive transitions; R: ``[S, A]`` primitive rewards.
        gamma: discount in ``[0, 1)``.
        options: sequence of ``(policy, termination)`` pairs (policy ``int [S]`` or
            ``float [S, A]``, termination ``float [S]``).
        p0: ``[S]`` (default uniform); initiation: ``bool [S, O]`` (default all True).

    Returns:
        :class:`OptionMDP` with ``T`` the end-state distributions, ``R`` the option rewards
        (Eq. 2.13) and ``duration`` the expected durations.
    """
    options = list(options)
    if not options:
        raise ValueError("need at least one option (policy, termination)")
    models = [option_models(P, R, gamma, pol, beta) for pol, beta in options]
    S = models[0].reward.shape[0]
    T = np.stack([m.end_distribution for m in models], axis=1)
    Ro = np.stack([m.reward for m in models], axis=1)
    dur = np.stack([m.duration for m in models], axis=1)
    p0 = np.full(S, 1.0 / S) if p0 is None else p0
    return make_option_mdp(T, Ro, dur, p0, gamma, initiation)


def _rng(seed) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def random_option_mdp(
    n_states: int, n_actions: int = 3, n_options: int = 2, seed=0, *, gamma: float = 0.9
) -> OptionMDP:
    """A seeded random option MDP: Dirichlet primitive MDP, random deterministic options.

    Termination probabilities are drawn in ``[0.3, 1]``, so every option terminates. Generic
    draws give every state its own end-state row, so any non-injective ``phi`` breaks Eq. 5.1.
    """
    rng = _rng(seed)
    S, A = int(n_states), int(n_actions)
    if S < 1 or A < 1 or n_options < 1:
        raise ValueError(f"need n_states, n_actions, n_options >= 1; got {S}, {A}, {n_options}")
    P = rng.dirichlet(np.full(S, 0.5), size=(S, A))
    R = rng.normal(size=(S, A))
    options = [(rng.integers(A, size=S), rng.uniform(0.3, 1.0, size=S)) for _ in range(n_options)]
    return options_to_mdp(P, R, gamma, options, p0=rng.dirichlet(np.ones(S)))


def random_preserving_mdp(
    phi, n_actions: int = 3, n_options: int = 2, seed=0, *, gamma: float = 0.9, eps: float = 0.0
) -> OptionMDP:
    """A seeded random option MDP for which ``phi`` is dynamics preserving when ``eps = 0``.

    Construction (primitive level, then :func:`options_to_mdp`): each block ``z`` and action ``a``
    has one *exit* distribution ``q_{z,a}``. About half the states get a *delay loop*: action
    ``a`` keeps them in place with probability ``d_s`` before exiting by ``q_{z,a}``, and they have
    termination 0 (so the loop is invisible in ``T``). The other states have ``d_s = 0`` and
    termination in ``[0.3, 1]``. Option policies are constant on blocks, rewards are per state.
    Hence ``T(.|s, o)`` is the same for every state of a block (Eq. 5.1) while rewards and
    durations differ inside blocks. With ``eps > 0`` each state exits by
    ``(1 - eps) q_{z,a} + eps r_{s,a}`` with its own random ``r_{s,a}``: Eq. 5.1 breaks by an
    amount that grows with ``eps``.

    Args:
        phi: ``int [S]`` labels ``0..Z-1``.
        n_actions, n_options: sizes; seed: int or Generator; gamma: discount.
        eps: per-state perturbation in ``[0, 1]``.

    Returns:
        :class:`OptionMDP` (``p0`` Dirichlet with full support, so every state is reachable).
    """
    phi = make_abstraction(phi).phi
    if not 0.0 <= eps <= 1.0:
        raise ValueError(f"eps must be in [0, 1]; got {eps}")
    rng = _rng(seed)
    S, Z, A = phi.size, int(phi.max()) + 1, int(n_actions)
    q = rng.dirichlet(np.full(S, 0.5), size=(Z, A))[phi]  # [S, A, S]
    if eps > 0:
        q = (1 - eps) * q + eps * rng.dirichlet(np.full(S, 0.5), size=(S, A))
    delay = np.where(rng.random(S) < 0.5, rng.uniform(0.2, 0.7, size=S), 0.0)
    delay[rng.integers(S)] = 0.0  # at least one state where options can stop
    P = (1 - delay)[:, None, None] * q
    P[np.arange(S), :, np.arange(S)] += delay[:, None]
    R = rng.normal(size=(S, A))
    beta = np.where(delay > 0, 0.0, 1.0)
    options = []
    for _ in range(n_options):
        b = beta * rng.uniform(0.3, 1.0, size=S)
        options.append((rng.integers(A, size=Z)[phi], b))
    return options_to_mdp(P, R, gamma, options, p0=rng.dirichlet(np.ones(S)))


def reachable_states(mdp: OptionMDP) -> np.ndarray:
    """States reachable with positive probability from ``supp(p0)`` under some option sequence.

    Returns:
        ``bool [S]``.
    """
    mdp = _check_mdp(mdp)
    step = mdp.T.max(axis=1) > 0  # [S, S]
    reach = mdp.p0 > 0
    while True:
        new = reach | step[reach].any(axis=0)
        if np.array_equal(new, reach):
            return reach
        reach = new


# ----------------------------------------------------------------------------- Def. 5.2.5
def _tv(p, q, axis=-1):
    return 0.5 * np.abs(p - q).sum(axis=axis)


def dynamics_gaps(mdp: OptionMDP, abstraction: Abstraction) -> dict:
    """How far ``phi`` is from dynamics preserving (Def. 5.2.5), on reachable states.

    Returns:
        dict with ``transition_gap`` (max over options and pairs of reachable states with the same
        label of ``TV(T(.|s, o), T(.|s', o))``; 0 iff Eq. 5.1 holds), ``worst`` (``(s, s', o)`` of
        that max, or None), ``initiation_mismatch`` (number of (label, option) pairs whose
        initiation differs among reachable states of the block; 0 iff Eq. 5.2 holds),
        ``transition_preserving``, ``initiation_preserving`` and ``is_preserving`` (both).
    """
    mdp = _check_mdp(mdp)
    ab = _check_abstraction(mdp, abstraction)
    reach = reachable_states(mdp)
    same = (ab.phi[:, None] == ab.phi[None, :]) & reach[:, None] & reach[None, :]
    tv = _tv(mdp.T[:, None], mdp.T[None, :])  # [S, S, O]
    tv = np.where(same[..., None], tv, 0.0)
    gap = float(tv.max())
    worst = (
        tuple(int(i) for i in np.unravel_index(np.argmax(tv), tv.shape)) if gap > _ATOL else None
    )
    Z, n_opt = ab.weights.shape[0], mdp.T.shape[1]
    mismatch = 0
    for z in range(Z):
        members = (ab.phi == z) & reach
        if members.any():
            init = mdp.initiation[members]
            mismatch += int(np.sum(init.any(axis=0) & ~init.all(axis=0)))
    return {
        "transition_gap": gap,
        "worst": worst,
        "initiation_mismatch": mismatch,
        "transition_preserving": gap <= _ATOL,
        "initiation_preserving": mismatch == 0,
        "is_preserving": gap <= _ATOL and mismatch == 0,
        "n_labels": Z,
        "n_options": n_opt,
    }


# ----------------------------------------------------------------------------- the construction
def abstract_mdp(
    mdp: OptionMDP, abstraction: Abstraction, *, discount: str = "expected"
) -> AbstractMDP:
    """Build the tuple-state abstract MDP of §5.2.2 (Def. 5.2.2 instantiated).

    Args:
        mdp: ground :class:`OptionMDP`.
        abstraction: :class:`Abstraction` (its weights define ``T(s'|z, o)``).
        discount: ``"expected"`` for ``gamma_bar = E_G[gamma^kappa]`` (exact), or ``"duration"``
            for ``gamma^{tau_bar}`` with ``tau_bar = E_G[kappa]`` (the thesis's ``tau_bar``).

    Returns:
        :class:`AbstractMDP`.
    """
    mdp = _check_mdp(mdp)
    ab = _check_abstraction(mdp, abstraction)
    checks.one_of("discount", discount, DISCOUNTS)
    S, n_opt, _ = mdp.T.shape
    Z = ab.weights.shape[0]
    phi, w = ab.phi, ab.weights
    onehot = np.eye(Z)[phi]  # [S, Z]
    T_label = np.einsum("zs,sot->zot", w, mdp.T)  # [Z, O, S]
    T_bar_label = T_label @ onehot  # [Z, O, Z]
    N = Z + Z * n_opt * Z
    tuples = np.full((N, 3), -1, dtype=np.int64)
    tuples[:Z, 2] = np.arange(Z)
    zz, oo, zn = (
        a.ravel() for a in np.meshgrid(np.arange(Z), np.arange(n_opt), np.arange(Z), indexing="ij")
    )
    tuples[Z:] = np.stack([zz, oo, zn], axis=1)
    G = np.zeros((N, S))
    p0_label = mdp.p0 @ onehot
    for z in range(Z):
        G[z] = mdp.p0 * (phi == z) / p0_label[z] if p0_label[z] > 0 else w[z]
    mass = T_label[zz, oo] * (phi[None, :] == zn[:, None])  # [Z*O*Z, S]
    denom = T_bar_label[zz, oo, zn]
    ok = denom > 0
    G[Z:][ok] = mass[ok] / denom[ok, None]
    G[Z:][~ok] = w[zn[~ok]]
    last = tuples[:, 2]
    T = np.zeros((N, n_opt, N))
    for o in range(n_opt):
        nxt = Z + (last[:, None] * n_opt + o) * Z + np.arange(Z)[None, :]  # [N, Z]
        T[np.arange(N)[:, None], o, nxt] = T_bar_label[last, o]
    R_bar = G @ mdp.R
    dur_bar = G @ mdp.duration
    if discount == "expected":
        gamma_bar = G @ (mdp.gamma**mdp.duration)
    else:
        gamma_bar = mdp.gamma**dur_bar
    p0_bar = np.zeros(N)
    p0_bar[:Z] = p0_label
    return AbstractMDP(tuples, G, T, R_bar, gamma_bar, dur_bar, p0_bar, T_label, T_bar_label)


# ----------------------------------------------------------------------------- Def. 5.2.4
def future_state_gaps(mdp: OptionMDP, abstraction: Abstraction, horizon: int = 2) -> dict:
    """Enumerate ``B_t`` and ``B_bar_t`` (Def. 5.2.4) for every option sequence, ``t <= horizon``.

    ``B_t`` is the joint of ``(s_0, ..., s_t)``; ``B_bar_t`` marginalises the abstract states of
    the simulated abstract chain with every abstract state grounded (both are tables with
    ``S^(t+1)`` entries). Gaps are total-variation distances, maximised over option sequences.

    Args:
        mdp, abstraction: the grounded abstract model's ingredients.
        horizon: largest ``t`` (>= 1); the tables must fit in a few million entries.

    Returns:
        dict with ``joint_gap`` and ``marginal_gap`` (lists indexed by ``t = 0..horizon``: max TV
        of the joint, and of the law of ``s_t`` alone), ``max_joint_gap``, ``n_sequences``
        (option sequences enumerated over all ``t``) and ``worst_sequence`` (of the largest joint
        gap).
    """
    mdp = _check_mdp(mdp)
    ab = _check_abstraction(mdp, abstraction)
    checks.positive_int("horizon", horizon)
    M = abstract_mdp(mdp, ab)
    S, n_opt, _ = mdp.T.shape
    N = M.G.shape[0]
    if S ** (horizon + 1) * N > _MAX_JOINT:
        raise ValueError(
            f"horizon {horizon} needs S^(t+1) * N = {S ** (horizon + 1) * N:,} entries "
            f"(> {_MAX_JOINT:,}); lower the horizon"
        )
    joint_gap = [0.0] * (horizon + 1)
    marg_gap = [0.0] * (horizon + 1)
    # t = 0: B_0 = p0 and B_bar_0 = sum_z p_bar0 G
    ground0 = mdp.p0[None, :]  # [prefix = 1, S]
    abst0 = (M.p0[:, None] * M.G).T  # [S, N]: joint of (s_0, s_bar_0)
    joint_gap[0] = marg_gap[0] = float(_tv(mdp.p0, abst0.sum(axis=1)))
    worst, n_seq = ((), joint_gap[0]), 0

    def recurse(B, Pbar, t, seq):
        nonlocal worst, n_seq
        for o in range(n_opt):
            Bn = (B[:, :, None] * mdp.T[None, :, o, :]).reshape(-1, S)  # [S^t * S, S]
            Pn = np.einsum("rn,nm,ms->rsm", Pbar, M.T[:, o, :], M.G).reshape(-1, N)
            n_seq += 1
            jg = float(_tv(Bn.ravel(), Pn.sum(axis=1)))
            mg = float(_tv(Bn.sum(axis=0), Pn.reshape(-1, S, N).sum(axis=(0, 2))))
            joint_gap[t] = max(joint_gap[t], jg)
            marg_gap[t] = max(marg_gap[t], mg)
            if jg > worst[1]:
                worst = ((*seq, o), jg)
            if t < horizon:
                recurse(Bn, Pn, t + 1, (*seq, o))

    recurse(ground0, abst0, 1, ())
    return {
        "joint_gap": joint_gap,
        "marginal_gap": marg_gap,
        "max_joint_gap": max(joint_gap),
        "n_sequences": n_seq,
        "worst_sequence": worst[0],
    }


# ----------------------------------------------------------------------------- Cor. 5.2.7
def _abstract_policy(policy, N: int, n_opt: int) -> np.ndarray:
    if policy is None:
        return np.full((N, n_opt), 1.0 / n_opt)
    pi = np.asarray(policy)
    if pi.shape == (N,) and np.issubdtype(pi.dtype, np.integer):
        if pi.min() < 0 or pi.max() >= n_opt:
            raise ValueError(f"a deterministic abstract policy must hold options in [0, {n_opt})")
        return np.eye(n_opt)[pi]
    pi = _stochastic(pi, "[N, O]", "policy")
    if pi.shape != (N, n_opt):
        raise ValueError(
            f"policy must be int [N] or float [N, O] with N = {N}, O = {n_opt}; got {pi.shape}"
        )
    return pi


def ground_values(mdp: OptionMDP, abstraction: Abstraction, policy=None) -> np.ndarray:
    """Exact ground value of an abstract policy: ``v[s, n]`` for ground state ``s`` and tuple ``n``.

    The ground process carries the abstract tuple: from ``(s, n)`` with ``n = (., ., z)`` and
    ``phi(s) = z``, option ``o ~ pi(.|n)`` leads to ``s' ~ T(.|s, o)`` and tuple ``(z, o, phi(s'))``,
    with discount ``gamma^kappa(s, o)``. Only *consistent* pairs (``phi(s)`` equal to the tuple's
    last label) occur, and they are closed under this step; ``v = r + M v`` is solved on them.

    Args:
        mdp, abstraction: as in :func:`abstract_mdp`.
        policy: abstract policy ``int [N]`` or ``float [N, O]`` (default uniform over options).

    Returns:
        ``float [S, N]``, NaN on inconsistent pairs (where every grounding is zero).
    """
    mdp = _check_mdp(mdp)
    ab = _check_abstraction(mdp, abstraction)
    S, n_opt, _ = mdp.T.shape
    Z = ab.weights.shape[0]
    N = Z + Z * n_opt * Z
    pi = _abstract_policy(policy, N, n_opt)
    last = np.concatenate([np.arange(Z), np.tile(np.arange(Z), Z * n_opt)])
    s_idx, n_idx = np.nonzero(ab.phi[:, None] == last[None, :])  # consistent pairs
    pos = np.full((S, N), -1)
    pos[s_idx, n_idx] = np.arange(len(s_idx))
    disc = mdp.gamma**mdp.duration  # [S, O]
    M = np.zeros((len(s_idx), len(s_idx)))
    rows = np.arange(len(s_idx))[:, None]
    for o in range(n_opt):
        nxt = Z + (last[n_idx, None] * n_opt + o) * Z + ab.phi[None, :]  # [pairs, S']
        cols = pos[np.arange(S)[None, :], nxt]
        np.add.at(M, (rows, cols), (pi[n_idx, o] * disc[s_idx, o])[:, None] * mdp.T[s_idx, o, :])
    r = (mdp.R[s_idx] * pi[n_idx]).sum(axis=1)
    v = np.full((S, N), np.nan)
    v[s_idx, n_idx] = np.linalg.solve(np.eye(len(s_idx)) - M, r)
    return v


def _abstract_values(M: AbstractMDP, pi: np.ndarray):
    N, n_opt = M.R.shape
    P_pi = np.einsum("no,no,nom->nm", pi, M.gamma, M.T)
    v = np.linalg.solve(np.eye(N) - P_pi, (pi * M.R).sum(axis=1))
    Q = M.R + M.gamma * (M.T @ v)
    return v, Q


def value_gap(
    mdp: OptionMDP, abstraction: Abstraction, policy=None, *, discount: str = "expected"
) -> dict:
    """Cor. 5.2.7: compare ``v_bar(s_bar)`` with ``E_{s ~ G_s_bar}[v(s, s_bar)]`` for every tuple.

    Returns:
        dict with ``value_gap`` (max abs difference over abstract states), ``reachable_value_gap``
        (over abstract states the abstract model reaches from ``p_bar0``), ``v_bar`` ``[N]`` and
        ``v_grounded`` ``[N]``.
    """
    M = abstract_mdp(mdp, abstraction, discount=discount)
    N, n_opt = M.R.shape
    pi = _abstract_policy(policy, N, n_opt)
    v_bar, _ = _abstract_values(M, pi)
    v = ground_values(mdp, abstraction, pi)
    v_g = np.einsum("ns,sn->n", M.G, np.nan_to_num(v))  # G_n vanishes where v is NaN
    reach = M.p0 > 0
    step = M.T.max(axis=1) > 0
    while True:
        new = reach | step[reach].any(axis=0)
        if np.array_equal(new, reach):
            break
        reach = new
    diff = np.abs(v_bar - v_g)
    return {
        "value_gap": float(diff.max()),
        "reachable_value_gap": float(diff[reach].max()),
        "v_bar": v_bar,
        "v_grounded": v_g,
    }


def value_loss_bound(mdp: OptionMDP, abstraction: Abstraction, policy=None) -> dict:
    """Thm. B.0.4: ``|Q(s, o) - Q_bar(s_bar, o)| <= (sqrt(eps_R) + gamma VMax sqrt(eps_T)) / (1 - gamma)``.

    ``eps_T`` is the largest ``||T(.|s, o) - T~(.|s_bar, o)||_1^2`` and ``eps_R`` the largest
    ``|R(s, o) - R_bar(s_bar, o)|^2`` over abstract states reachable from ``p_bar0``, options and
    ``s`` with ``G_s_bar(s) > 0``, where ``T~(s'|s_bar, o) = sum_s_bar' G_s_bar'(s') T_bar(s_bar'|s_bar, o)``
    (here ``T(s'|z, o)``); ``VMax = max |v|`` over the (consistent) ground pairs; ``Q(s, o)`` is the ground
    value of taking ``o`` in ``s`` while carrying tuple ``s_bar`` and following the policy after.
    Uses ``discount="expected"``.

    Returns:
        dict with ``lhs`` (the largest gap), ``rhs`` (the bound), ``eps_T``, ``eps_R``, ``vmax``
        and ``holds``.
    """
    M = abstract_mdp(mdp, abstraction)
    S, n_opt, _ = mdp.T.shape
    N = M.R.shape[0]
    Z = M.T_label.shape[0]
    pi = _abstract_policy(policy, N, n_opt)
    _, Q_bar = _abstract_values(M, pi)
    v = ground_values(mdp, abstraction, pi)
    last = M.tuples[:, 2]
    disc = mdp.gamma**mdp.duration
    Q = np.zeros((S, N, n_opt))
    for o in range(n_opt):
        nxt = Z + (last[:, None] * n_opt + o) * Z + abstraction.phi[None, :]  # [N, S']
        v_next = v[np.arange(S)[None, :], nxt]  # [N, S']
        Q[:, :, o] = mdp.R[:, None, o] + disc[:, None, o] * np.einsum(
            "st,nt->sn", mdp.T[:, o], v_next
        )
    T_tilde = np.einsum("nom,ms->nos", M.T, M.G)  # [N, O, S]
    reach = M.p0 > 0
    step = M.T.max(axis=1) > 0
    while not np.array_equal(reach | step[reach].any(axis=0), reach):
        reach = reach | step[reach].any(axis=0)
    supp = (M.G.T > 0) & reach[None, :]  # [S, N]
    eps_T = np.abs(mdp.T[:, None] - T_tilde[None]).sum(-1) ** 2  # [S, N, O]
    eps_R = (mdp.R[:, None, :] - M.R[None]) ** 2
    gap = np.abs(Q - Q_bar[None])
    sel = supp[..., None].repeat(n_opt, -1)
    eT, eR = float(eps_T[sel].max()), float(eps_R[sel].max())
    vmax = float(np.nanmax(np.abs(v)))
    g = mdp.gamma
    rhs = (np.sqrt(eR) + g * vmax * np.sqrt(eT)) / (1 - g)
    lhs = float(gap[sel].max())
    return {
        "lhs": lhs,
        "rhs": float(rhs),
        "eps_T": eT,
        "eps_R": eR,
        "vmax": vmax,
        "holds": bool(lhs <= rhs + 1e-9),
    }


# ----------------------------------------------------------------------------- entry point
def check_value_preservation(
    mdp: OptionMDP,
    abstraction,
    *,
    horizon: int = 2,
    policy=None,
    discount: str = "expected",
) -> dict:
    """Everything Thm. 5.2.6 / Cor. 5.2.7 / Thm. B.0.1 say about one grounded abstract model.

    Args:
        mdp: :class:`OptionMDP`.
        abstraction: :class:`Abstraction`, or an ``int [S]`` label array (default weights).
        horizon: largest ``t`` of the ``B_t`` enumeration.
        policy: abstract policy for the value check (default uniform over options).
        discount: abstract discount, see :func:`abstract_mdp`.

    Returns:
        dict with the keys of :func:`dynamics_gaps`, ``joint_gap`` / ``marginal_gap`` /
        ``max_joint_gap`` from :func:`future_state_gaps`, ``value_gap`` and
        ``reachable_value_gap`` from :func:`value_gap`, and the verdicts ``B_equal``
        (``max_joint_gap`` <= 1e-9), ``theorem_5_2_6`` (``B_equal == transition_preserving``, both
        directions of Thm. B.0.1) and ``corollary_5_2_7`` (preserving => value gap <= 1e-8;
        True when not preserving, as the corollary then claims nothing).
    """
    mdp = _check_mdp(mdp)
    if not isinstance(abstraction, Abstraction):
        abstraction = make_abstraction(abstraction, mdp)
    out = dynamics_gaps(mdp, abstraction)
    fs = future_state_gaps(mdp, abstraction, horizon)
    vg = value_gap(mdp, abstraction, policy, discount=discount)
    out.update({k: fs[k] for k in ("joint_gap", "marginal_gap", "max_joint_gap", "n_sequences")})
    out["value_gap"] = vg["value_gap"]
    out["reachable_value_gap"] = vg["reachable_value_gap"]
    out["B_equal"] = fs["max_joint_gap"] <= _ATOL
    out["theorem_5_2_6"] = out["B_equal"] == out["transition_preserving"]
    out["corollary_5_2_7"] = (not out["transition_preserving"]) or vg["value_gap"] <= 1e-8
    return out
