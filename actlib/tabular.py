"""Tabular planning and learning on small, fully enumerated MDPs (thesis §2.2–2.4).

Named ``tabular``, not ``planning``: it also learns and abstracts, and §3.4 is experiments.planning.

Every function here is a pure function of numpy arrays (the learners take a seeded
``numpy.random.Generator``), so results are exactly reproducible. Shapes use ``S`` for the
number of states and ``A`` for the number of actions:

* ``P``: ``float [S, A, S]`` with ``P[s, a, s'] = T(s' | s, a)``; every ``P[s, a]`` sums to 1.
* ``R``: ``float [S, A]``, the expected immediate reward ``R(s, a)``.
* a deterministic policy is ``int [S]``; a stochastic one is ``float [S, A]`` (rows sum to 1).

Contents:

* dynamic programming: :func:`value_iteration` (Eq. 2.9), :func:`policy_evaluation`
  (Eq. 2.6 solved exactly), :func:`policy_iteration` (Eq. 2.5 + 2.6), :func:`greedy_policy`,
  :func:`q_from_v` (Eq. 2.4);
* model-free learners: :func:`td0` (Eq. 2.10) and :func:`q_learning` (Eq. 2.11);
* a text-layout gridworld builder: :func:`make_gridworld`;
* options: :func:`option_models` (multi-time model, Eq. 2.13–2.14, and the expected-length
  model of Abel et al. 2019);
* state abstraction: :func:`bisimulation_partition` (the two conditions of §2.4.2, by partition
  refinement), :func:`bisimulation_metric` (Eq. 2.15) and :func:`wasserstein1`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import linprog

from actlib import checks

__all__ = [
    "ACTION_NAMES",
    "GridWorld",
    "OptionModel",
    "PolicyIterationResult",
    "QLearningResult",
    "TDResult",
    "ValueIterationResult",
    "bisimulation_metric",
    "bisimulation_partition",
    "greedy_policy",
    "make_gridworld",
    "option_models",
    "policy_evaluation",
    "policy_iteration",
    "q_from_v",
    "q_learning",
    "td0",
    "value_iteration",
    "wasserstein1",
]

# --------------------------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------------------------


def _check_mdp(P, R, gamma: float | None = None, *, atol: float = 1e-8):
    """Validate ``(P, R[, gamma])`` and return them as float64 arrays."""
    P = np.asarray(P, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    if P.ndim != 3 or P.shape[0] != P.shape[2]:
        raise ValueError(f"P must have shape [S, A, S]; got shape {P.shape}")
    S, A, _ = P.shape
    if R.shape != (S, A):
        raise ValueError(f"R must have shape [S, A] = {(S, A)} to match P {P.shape}; got {R.shape}")
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(R))):
        raise ValueError("P and R must be finite")
    if np.any(P < -atol):
        raise ValueError(f"P must be non-negative; its smallest entry is {P.min():.3g}")
    sums = P.sum(axis=-1)
    worst = np.unravel_index(np.argmax(np.abs(sums - 1.0)), sums.shape)
    if abs(sums[worst] - 1.0) > atol:
        raise ValueError(
            "every row P[s, a, :] must sum to 1; "
            f"P[{worst[0]}, {worst[1]}, :] sums to {sums[worst]:.6g}"
        )
    if gamma is not None:
        _check_gamma(gamma)
    return P, R


def _check_gamma(gamma: float) -> None:
    if not (np.isscalar(gamma) and 0.0 <= float(gamma) < 1.0):
        raise ValueError(f"gamma must be a scalar in [0, 1); got {gamma!r}")


def _policy_matrix(policy, S: int, A: int) -> np.ndarray:
    """Return ``policy`` as a stochastic matrix ``[S, A]``; accepts ``int [S]`` or ``[S, A]``."""
    policy = np.asarray(policy)
    if policy.shape == (S,) and np.issubdtype(policy.dtype, np.integer):
        if policy.min() < 0 or policy.max() >= A:
            raise ValueError(
                f"a deterministic policy must hold actions in [0, {A}); "
                f"got values in [{policy.min()}, {policy.max()}]"
            )
        return np.eye(A)[policy]
    if policy.shape == (S, A):
        pi = policy.astype(np.float64)
        if np.any(pi < 0) or not np.allclose(pi.sum(-1), 1.0, atol=1e-8):
            raise ValueError("a stochastic policy [S, A] must have non-negative rows summing to 1")
        return pi
    raise ValueError(
        f"policy must be int [S] = ({S},) or float [S, A] = {(S, A)}; "
        f"got shape {policy.shape} and dtype {policy.dtype}"
    )


def _check_terminal(terminal, S: int) -> np.ndarray:
    if terminal is None:
        return np.zeros(S, dtype=bool)
    terminal = np.asarray(terminal, dtype=bool)
    if terminal.shape != (S,):
        raise ValueError(f"terminal must be bool [S] = ({S},); got shape {terminal.shape}")
    return terminal


def _check_p0(p0, terminal: np.ndarray) -> np.ndarray:
    S = terminal.shape[0]
    if p0 is None:
        if terminal.all():
            raise ValueError("every state is terminal: pass p0 or mark fewer states terminal")
        p0 = (~terminal).astype(np.float64)
        return p0 / p0.sum()
    p0 = np.asarray(p0, dtype=np.float64)
    if p0.shape != (S,) or np.any(p0 < 0) or not np.isclose(p0.sum(), 1.0):
        raise ValueError(f"p0 must be a distribution over the {S} states; got shape {p0.shape}")
    return p0


# --------------------------------------------------------------------------------------------
# Dynamic programming
# --------------------------------------------------------------------------------------------


class ValueIterationResult(NamedTuple):
    """Output of :func:`value_iteration` (unpacks as ``V, Q, history``)."""

    V: np.ndarray
    """``float [S]``: the final estimate of ``v*``."""
    Q: np.ndarray
    """``float [S, A]``: ``R + gamma * P @ V`` for the final ``V``."""
    history: np.ndarray
    """``float [n_iter]``: ``||V_{n+1} - V_n||_inf`` at every sweep."""


class PolicyIterationResult(NamedTuple):
    """Output of :func:`policy_iteration`."""

    V: np.ndarray
    """``float [S]``: value of the final policy (exact linear solve)."""
    Q: np.ndarray
    """``float [S, A]``: its action values."""
    policy: np.ndarray
    """``int [S]``: the final (optimal) deterministic policy."""
    changes: np.ndarray
    """``int [n_iter]``: how many states changed action at each improvement step."""


def q_from_v(P, R, gamma: float, V) -> np.ndarray:
    """One-step look-ahead, Eq. 2.4: ``Q[s, a] = R[s, a] + gamma * sum_s' P[s, a, s'] V[s']``.

    Args:
        P: ``[S, A, S]`` transition probabilities.
        R: ``[S, A]`` rewards.
        gamma: discount in ``[0, 1)``.
        V: ``[S]`` state values.

    Returns:
        ``float [S, A]``.
    """
    P, R = _check_mdp(P, R, gamma)
    V = np.asarray(V, dtype=np.float64)
    if V.shape != (P.shape[0],):
        raise ValueError(f"V must have shape [S] = ({P.shape[0]},); got {V.shape}")
    return R + gamma * P @ V


def greedy_policy(Q) -> np.ndarray:
    """Policy improvement, Eq. 2.5: ``argmax_a Q[s, a]`` (ties go to the lowest action index).

    Args:
        Q: ``float [S, A]``.

    Returns:
        ``int [S]``.
    """
    Q = np.asarray(Q)
    if Q.ndim != 2:
        raise ValueError(f"Q must have shape [S, A]; got {Q.shape}")
    return np.argmax(Q, axis=1)


def value_iteration(
    P, R, gamma: float, *, tol: float = 1e-8, max_iter: int = 10_000
) -> ValueIterationResult:
    """Value iteration on the Bellman optimality operator (Eq. 2.9), starting from ``V_0 = 0``.

    Iterates ``V_{n+1}(s) = max_a [R(s, a) + gamma * sum_s' P(s'|s, a) V_n(s')]`` until
    ``||V_{n+1} - V_n||_inf < tol``; the operator is a ``gamma``-contraction, so the result is
    within ``gamma * tol / (1 - gamma)`` of ``v*`` in the sup norm.

    Args:
        P: ``[S, A, S]`` transition probabilities.
        R: ``[S, A]`` rewards.
        gamma: discount in ``[0, 1)``.
        tol: stopping threshold on the sup-norm change.
        max_iter: maximum number of sweeps; a warning is raised if it is reached.

    Returns:
        :class:`ValueIterationResult` ``(V [S], Q [S, A], history [n_iter])``.
    """
    P, R = _check_mdp(P, R, gamma)
    if tol <= 0 or max_iter < 1:
        raise ValueError(f"need tol > 0 and max_iter >= 1; got tol={tol}, max_iter={max_iter}")
    V = np.zeros(P.shape[0])
    history = []
    for _ in range(max_iter):
        V_new = (R + gamma * P @ V).max(axis=1)
        history.append(np.max(np.abs(V_new - V)))
        V = V_new
        if history[-1] < tol:
            break
    else:
        warnings.warn(
            f"value_iteration stopped after max_iter={max_iter} sweeps with change "
            f"{history[-1]:.3g} >= tol={tol}",
            RuntimeWarning,
            stacklevel=2,
        )
    return ValueIterationResult(V, R + gamma * P @ V, np.asarray(history))


def policy_evaluation(P, R, gamma: float, policy) -> np.ndarray:
    """Exact policy evaluation: solve the Bellman equation (Eq. 2.6) as a linear system.

    ``v = r_pi + gamma * P_pi v``  with ``P_pi[s, s'] = sum_a pi(a|s) P[s, a, s']`` and
    ``r_pi[s] = sum_a pi(a|s) R[s, a]``, i.e. ``v = (I - gamma P_pi)^{-1} r_pi``.

    Args:
        P: ``[S, A, S]`` transition probabilities.
        R: ``[S, A]`` rewards.
        gamma: discount in ``[0, 1)``.
        policy: ``int [S]`` (deterministic) or ``float [S, A]`` (stochastic).

    Returns:
        ``float [S]``: ``v^pi``.
    """
    P, R = _check_mdp(P, R, gamma)
    S, A, _ = P.shape
    pi = _policy_matrix(policy, S, A)
    P_pi = np.einsum("sa,sat->st", pi, P)
    r_pi = np.sum(pi * R, axis=1)
    return np.linalg.solve(np.eye(S) - gamma * P_pi, r_pi)


def policy_iteration(
    P, R, gamma: float, *, policy0=None, max_iter: int = 1_000, atol: float = 1e-10
) -> PolicyIterationResult:
    """Policy iteration: alternate exact evaluation (Eq. 2.6) and greedy improvement (Eq. 2.5).

    An action is only replaced when another is better by more than ``atol``, so ties cannot make
    the loop cycle; it stops when no state changes action (at most ``A**S`` iterations, in practice
    a handful).

    Args:
        P: ``[S, A, S]`` transition probabilities.
        R: ``[S, A]`` rewards.
        gamma: discount in ``[0, 1)``.
        policy0: ``int [S]`` initial policy (default: action 0 everywhere).
        max_iter: maximum number of improvement steps.
        atol: improvement margin used to break ties.

    Returns:
        :class:`PolicyIterationResult`.
    """
    P, R = _check_mdp(P, R, gamma)
    S, A, _ = P.shape
    policy = np.zeros(S, dtype=np.int64) if policy0 is None else np.array(policy0, dtype=np.int64)
    _policy_matrix(policy, S, A)  # validates shape and range
    changes = []
    for _ in range(max_iter):
        V = policy_evaluation(P, R, gamma, policy)
        Q = R + gamma * P @ V
        best = greedy_policy(Q)
        improve = Q[np.arange(S), best] > Q[np.arange(S), policy] + atol
        changes.append(int(improve.sum()))
        if not improve.any():
            return PolicyIterationResult(V, Q, policy, np.asarray(changes))
        policy = np.where(improve, best, policy)
    raise RuntimeError(f"policy_iteration did not stabilise within max_iter={max_iter} steps")


# --------------------------------------------------------------------------------------------
# Gridworld
# --------------------------------------------------------------------------------------------

#: Action order of :func:`make_gridworld`.
ACTION_NAMES: tuple[str, ...] = ("up", "right", "down", "left")
_MOVES = np.array([[-1, 0], [0, 1], [1, 0], [0, -1]])


@dataclass(frozen=True)
class GridWorld:
    """A tabular gridworld built by :func:`make_gridworld`.

    Attributes:
        P: ``float [S, A, S]`` transitions (``A = 4``, order :data:`ACTION_NAMES`).
        R: ``float [S, A]`` expected reward of taking ``a`` in ``s``.
        coords: ``int [S, 2]`` the (row, column) of each state.
        terminal: ``bool [S]`` absorbing, zero-reward states (goal and pit cells).
        start: index of the ``S`` cell.
        shape: ``(height, width)`` of the layout.
        layout: the layout rows the world was built from.
    """

    P: np.ndarray
    R: np.ndarray
    coords: np.ndarray
    terminal: np.ndarray
    start: int
    shape: tuple[int, int]
    layout: tuple[str, ...]

    def to_grid(self, values) -> np.ndarray:
        """Scatter per-state ``values [S]`` onto the ``[height, width]`` grid (NaN on walls)."""
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (len(self.coords),):
            raise ValueError(
                f"values must have shape [S] = ({len(self.coords)},); got {values.shape}"
            )
        grid = np.full(self.shape, np.nan)
        grid[self.coords[:, 0], self.coords[:, 1]] = values
        return grid


def make_gridworld(
    layout,
    *,
    slip: float = 0.2,
    rewards: dict[str, float] | None = None,
    step_reward: float = 0.0,
) -> GridWorld:
    """Build a slippery gridworld from a text layout.

    Cells: ``.`` free, ``S`` start (free), ``#`` wall (not a state), and any key of ``rewards``
    (default ``{"G": 1.0, "X": -1.0}``) marks a terminal cell whose reward is paid on entering it.
    An action moves one cell in its direction with probability ``1 - slip`` and to each of the two
    perpendicular directions with probability ``slip / 2``; moves into walls or off the grid leave
    the agent where it is. Terminal cells are absorbing with zero reward.

    Args:
        layout: sequence of equal-length strings (or one string with newlines).
        slip: probability of slipping sideways, in ``[0, 1]``.
        rewards: reward for entering each terminal cell type.
        step_reward: reward added to every action taken from a non-terminal cell.

    Returns:
        :class:`GridWorld`.
    """
    rows = tuple(layout.split()) if isinstance(layout, str) else tuple(layout)
    rewards = {"G": 1.0, "X": -1.0} if rewards is None else dict(rewards)
    if not rows or len({len(r) for r in rows}) != 1:
        raise ValueError(
            f"layout must be non-empty rows of equal length; got lengths {[len(r) for r in rows]}"
        )
    allowed = set(".S#") | set(rewards)
    bad = {c for r in rows for c in r} - allowed
    if bad:
        raise ValueError(
            f"unknown layout characters {sorted(bad)}; expected some of {sorted(allowed)}"
        )
    if sum(r.count("S") for r in rows) != 1:
        raise ValueError("layout must contain exactly one start cell 'S'")
    if not 0.0 <= slip <= 1.0:
        raise ValueError(f"slip must be in [0, 1]; got {slip}")
    H, W = len(rows), len(rows[0])
    coords = np.array([(i, j) for i in range(H) for j in range(W) if rows[i][j] != "#"])
    index = {(int(i), int(j)): k for k, (i, j) in enumerate(coords)}
    S, A = len(coords), len(ACTION_NAMES)
    cell = [rows[i][j] for i, j in coords]
    terminal = np.array([c in rewards for c in cell])
    enter = np.array([rewards.get(c, 0.0) for c in cell])

    def move(s: int, a: int) -> int:
        i, j = coords[s] + _MOVES[a]
        return index.get((int(i), int(j)), s)

    P = np.zeros((S, A, S))
    for s in range(S):
        if terminal[s]:
            P[s, :, s] = 1.0
            continue
        for a in range(A):
            P[s, a, move(s, a)] += 1.0 - slip
            for side in ((a + 1) % A, (a + 3) % A):
                P[s, a, move(s, side)] += slip / 2
    R = np.where(terminal[:, None], 0.0, P @ enter + step_reward)
    start = next(k for k, c in enumerate(cell) if c == "S")
    return GridWorld(P, R, coords, terminal, start, (H, W), rows)


# --------------------------------------------------------------------------------------------
# Model-free learners
# --------------------------------------------------------------------------------------------


class TDResult(NamedTuple):
    """Output of :func:`td0`."""

    V: np.ndarray
    """``float [S]``: final estimate of ``v^pi``."""
    history: np.ndarray
    """``float [episodes, S]``: the estimate after each episode."""


class QLearningResult(NamedTuple):
    """Output of :func:`q_learning`."""

    Q: np.ndarray
    """``float [S, A]``: final estimate of ``q*``."""
    history: np.ndarray
    """``float [episodes, S, A]``: the estimate after each episode."""


def _check_learning_args(episodes: int, max_steps: int, alpha: float, alpha_power: float) -> None:
    checks.positive_int("episodes", episodes)
    checks.positive_int("max_steps", max_steps)
    checks.real("alpha", alpha, low=0.0, high=1.0, low_open=True)
    checks.non_negative("alpha_power", alpha_power)


def _step_size(alpha: float, alpha_power: float, visits: int) -> float:
    """``alpha * (visits + 1) ** -alpha_power``: constant when ``alpha_power == 0``; for
    ``alpha_power`` in ``(0.5, 1]`` it satisfies the Robbins–Monro conditions per (s, a)."""
    return alpha * (visits + 1.0) ** -alpha_power


def td0(
    P,
    R,
    gamma: float,
    policy,
    *,
    episodes: int,
    rng: np.random.Generator,
    alpha: float = 0.1,
    alpha_power: float = 0.0,
    terminal=None,
    p0=None,
    max_steps: int = 200,
) -> TDResult:
    """Tabular TD(0) policy evaluation, Eq. 2.10, from simulated experience.

    Each episode starts from ``s ~ p0``, follows ``a ~ policy(s)``, ``s' ~ P[s, a]``,
    ``r = R[s, a]`` and applies ``V(s) += alpha_n (r + gamma V(s') - V(s))``, with
    ``V(s') := 0`` when ``s'`` is terminal (which also ends the episode). Episodes are truncated
    after ``max_steps`` steps.

    Args:
        P, R, gamma: the MDP (shapes ``[S, A, S]``, ``[S, A]``).
        policy: ``int [S]`` or ``float [S, A]``.
        episodes: number of episodes.
        rng: source of randomness (``np.random.default_rng(seed)``).
        alpha: step size; with ``alpha_power > 0`` it decays as ``alpha * (n(s) + 1)^-alpha_power``
            where ``n(s)`` counts earlier updates of ``s``.
        alpha_power: decay exponent of the step size (0 = constant).
        terminal: ``bool [S]`` terminal states (default: none).
        p0: ``[S]`` start distribution (default: uniform over non-terminal states).
        max_steps: truncation length of an episode.

    Returns:
        :class:`TDResult` ``(V [S], history [episodes, S])``.
    """
    P, R = _check_mdp(P, R, gamma)
    S, A, _ = P.shape
    pi_cum = np.cumsum(_policy_matrix(policy, S, A), axis=1)
    terminal = _check_terminal(terminal, S)
    p0_cum = np.cumsum(_check_p0(p0, terminal))
    _check_learning_args(episodes, max_steps, alpha, alpha_power)
    P_cum = np.cumsum(P, axis=2)
    V = np.zeros(S)
    visits = np.zeros(S, dtype=np.int64)
    history = np.empty((episodes, S))
    for e in range(episodes):
        s = min(int(np.searchsorted(p0_cum, rng.random(), side="right")), S - 1)
        for _ in range(max_steps):
            a = min(int(np.searchsorted(pi_cum[s], rng.random(), side="right")), A - 1)
            s2 = min(int(np.searchsorted(P_cum[s, a], rng.random(), side="right")), S - 1)
            target = R[s, a] + (0.0 if terminal[s2] else gamma * V[s2])
            V[s] += _step_size(alpha, alpha_power, visits[s]) * (target - V[s])
            visits[s] += 1
            if terminal[s2]:
                break
            s = s2
        history[e] = V
    return TDResult(V, history)


def q_learning(
    P,
    R,
    gamma: float,
    *,
    episodes: int,
    rng: np.random.Generator,
    alpha: float = 0.1,
    alpha_power: float = 0.0,
    epsilon: float = 0.1,
    terminal=None,
    p0=None,
    max_steps: int = 200,
) -> QLearningResult:
    """Tabular Q-learning (Watkins and Dayan, 1992), Eq. 2.11, with an epsilon-greedy behaviour.

    ``Q(s, a) += alpha_n (r + gamma max_a' Q(s', a') - Q(s, a))`` with the bootstrap set to 0 at
    terminal ``s'``. The behaviour policy takes a uniformly random action with probability
    ``epsilon`` and ``argmax_a Q(s, a)`` (ties broken at random) otherwise.

    Args:
        P, R, gamma: the MDP (shapes ``[S, A, S]``, ``[S, A]``).
        episodes: number of episodes.
        rng: source of randomness (``np.random.default_rng(seed)``).
        alpha: step size; decays as ``alpha * (n(s, a) + 1)^-alpha_power``.
        alpha_power: decay exponent (0 = constant step size).
        epsilon: exploration probability in ``[0, 1]``.
        terminal: ``bool [S]`` terminal states (default: none).
        p0: ``[S]`` start distribution (default: uniform over non-terminal states, i.e.
            exploring starts).
        max_steps: truncation length of an episode.

    Returns:
        :class:`QLearningResult` ``(Q [S, A], history [episodes, S, A])``.
    """
    P, R = _check_mdp(P, R, gamma)
    S, A, _ = P.shape
    terminal = _check_terminal(terminal, S)
    p0_cum = np.cumsum(_check_p0(p0, terminal))
    _check_learning_args(episodes, max_steps, alpha, alpha_power)
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1]; got {epsilon}")
    P_cum = np.cumsum(P, axis=2)
    Q = np.zeros((S, A))
    visits = np.zeros((S, A), dtype=np.int64)
    history = np.empty((episodes, S, A))
    for e in range(episodes):
        s = min(int(np.searchsorted(p0_cum, rng.random(), side="right")), S - 1)
        for _ in range(max_steps):
            if rng.random() < epsilon:
                a = int(rng.integers(A))
            else:
                best = np.flatnonzero(Q[s] == Q[s].max())
                a = int(best[rng.integers(len(best))]) if len(best) > 1 else int(best[0])
            s2 = min(int(np.searchsorted(P_cum[s, a], rng.random(), side="right")), S - 1)
            target = R[s, a] + (0.0 if terminal[s2] else gamma * Q[s2].max())
            Q[s, a] += _step_size(alpha, alpha_power, visits[s, a]) * (target - Q[s, a])
            visits[s, a] += 1
            if terminal[s2]:
                break
            s = s2
        history[e] = Q
    return QLearningResult(Q, history)


# --------------------------------------------------------------------------------------------
# Options
# --------------------------------------------------------------------------------------------


class OptionModel(NamedTuple):
    """Models of one option ``(I, pi, beta)`` for every start state (see :func:`option_models`).

    Rows for states outside the initiation set ``I`` are computed too; the option may simply not
    be invoked there.
    """

    reward: np.ndarray
    """``float [S]``: ``R_o(s)``, expected discounted reward until termination (Eq. 2.13)."""
    mtm: np.ndarray
    """``float [S, S]``: multi-time model ``P_o(s'|s) = sum_k gamma^k p(s', k | s)`` (Eq. 2.14)."""
    end_distribution: np.ndarray
    """``float [S, S]``: undiscounted probability ``p(s'|s)`` of terminating in ``s'``."""
    duration: np.ndarray
    """``float [S]``: expected number of steps ``E[k | s]`` until termination."""
    elm: np.ndarray
    """``float [S, S]``: expected-length model ``gamma^{E[k|s]} p(s'|s)`` (Abel et al., 2019)."""


def option_models(P, R, gamma: float, policy, termination) -> OptionModel:
    """Closed-form multi-time (Eq. 2.13–2.14) and expected-length models of an option.

    The option runs its ``policy`` for at least one step; after each step, in the state ``s'``
    reached, it stops with probability ``termination[s']``. With ``P_pi`` the policy's state
    transition matrix, ``r_pi`` its reward and ``C = P_pi diag(1 - beta)`` the "continue" matrix:

    * ``R_o = (I - gamma C)^{-1} r_pi``,
    * multi-time model ``P_o = (I - gamma C)^{-1} gamma P_pi diag(beta)``,
    * end-state distribution ``p = (I - C)^{-1} P_pi diag(beta)``,
    * expected duration ``k = (I - C)^{-1} 1``,
    * expected-length model ``P_elm[s] = gamma^{k[s]} p[s]``.

    The two transition models agree exactly when the duration from ``s`` is deterministic; in
    general ``sum_s' P_o(s'|s) = E[gamma^k] >= gamma^{E[k]} = sum_s' P_elm(s'|s)`` (Jensen).

    Args:
        P, R, gamma: the MDP (shapes ``[S, A, S]``, ``[S, A]``).
        policy: option policy, ``int [S]`` or ``float [S, A]``.
        termination: ``float [S]`` termination probabilities ``beta`` in ``[0, 1]``.

    Returns:
        :class:`OptionModel`.

    Raises:
        ValueError: for bad shapes, or if the option does not terminate with probability 1 from
            every state (then ``I - C`` is singular and the undiscounted quantities are infinite).
    """
    P, R = _check_mdp(P, R, gamma)
    S, A, _ = P.shape
    pi = _policy_matrix(policy, S, A)
    beta = np.asarray(termination, dtype=np.float64)
    if beta.shape != (S,) or np.any(beta < 0) or np.any(beta > 1):
        raise ValueError(
            f"termination must be float [S] = ({S},) with values in [0, 1]; got {beta.shape}"
        )
    P_pi = np.einsum("sa,sat->st", pi, P)
    r_pi = np.sum(pi * R, axis=1)
    C = P_pi * (1.0 - beta)[None, :]
    stop = P_pi * beta[None, :]
    eye = np.eye(S)
    if np.max(np.abs(np.linalg.eigvals(C))) > 1.0 - 1e-10:
        raise ValueError(
            "the option does not terminate with probability 1 from every state "
            "(spectral radius of P_pi diag(1 - beta) is 1); raise beta on its recurrent states"
        )
    reward = np.linalg.solve(eye - gamma * C, r_pi)
    mtm = np.linalg.solve(eye - gamma * C, gamma * stop)
    end = np.linalg.solve(eye - C, stop)
    duration = np.linalg.solve(eye - C, np.ones(S))
    elm = gamma ** duration[:, None] * end
    return OptionModel(reward, mtm, end, duration, elm)


# --------------------------------------------------------------------------------------------
# Bisimulation
# --------------------------------------------------------------------------------------------


def _split(labels: np.ndarray, features: np.ndarray, atol: float) -> np.ndarray:
    """Split each block of ``labels`` into groups whose ``features`` rows agree within ``atol``
    (max-norm, greedily against the first member of each group). New ids follow first appearance."""
    new = np.empty(len(labels), dtype=np.int64)
    reps: list[tuple[int, np.ndarray]] = []  # (old block, representative feature row)
    for s in range(len(labels)):
        for k, (block, row) in enumerate(reps):
            if block == labels[s] and np.max(np.abs(features[s] - row), initial=0.0) <= atol:
                new[s] = k
                break
        else:
            new[s] = len(reps)
            reps.append((labels[s], features[s]))
    return new


def bisimulation_partition(P, R, *, atol: float = 1e-9) -> np.ndarray:
    """The coarsest bisimulation of an MDP (§2.4.2), by partition refinement.

    Starts from the partition "same reward for every action" (condition 1), then repeatedly splits
    every block whose states send different probability mass into some block under some action
    (condition 2), until nothing changes. The fixed point satisfies both conditions and is the
    coarsest partition that does (Givan et al., 2003).

    Args:
        P: ``[S, A, S]`` transition probabilities.
        R: ``[S, A]`` rewards.
        atol: tolerance when comparing rewards and block probabilities.

    Returns:
        ``int [S]``: block label of each state, numbered in order of first appearance.
    """
    P, R = _check_mdp(P, R)
    S, A, _ = P.shape
    labels = _split(np.zeros(S, dtype=np.int64), R, atol)
    while True:
        n_blocks = labels.max() + 1
        to_block = P @ np.eye(n_blocks)[labels]  # [S, A, n_blocks]: mass sent into each block
        refined = _split(labels, to_block.reshape(S, A * n_blocks), atol)
        if refined.max() + 1 == n_blocks:
            return labels
        labels = refined


def wasserstein1(p, q, D) -> float:
    """1-Wasserstein distance between two distributions on a finite set, by linear programming.

    ``W1(p, q; D) = min_{coupling M >= 0, M 1 = p, M^T 1 = q} sum_ij M_ij D_ij``, solved on the
    supports of ``p`` and ``q`` only (closed form when either is a point mass).

    Args:
        p, q: ``float [S]`` probability vectors.
        D: ``float [S, S]`` ground distance (any non-negative cost matrix).

    Returns:
        The optimal transport cost.
    """
    p, q, D = (np.asarray(x, dtype=np.float64) for x in (p, q, D))
    if p.shape != q.shape or p.ndim != 1 or D.shape != (p.size, p.size):
        raise ValueError(
            f"need p, q of shape [S] and D of shape [S, S]; got {p.shape}, {q.shape}, {D.shape}"
        )
    i, j = np.flatnonzero(p > 0), np.flatnonzero(q > 0)
    cost = D[np.ix_(i, j)]
    if len(i) == 1 or len(j) == 1:
        return float(np.sum(np.outer(p[i], q[j]) * cost))
    m, n = len(i), len(j)
    A_eq = np.vstack([np.kron(np.eye(m), np.ones(n)), np.kron(np.ones(m), np.eye(n))])
    b_eq = np.concatenate([p[i], q[j]])
    b_eq[:m] /= b_eq[:m].sum()
    b_eq[m:] /= b_eq[m:].sum()
    res = linprog(cost.ravel(), A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    if not res.success:
        raise RuntimeError(f"optimal transport LP failed: {res.message}")
    return float(res.fun)


def bisimulation_metric(
    P, R, *, c: float = 0.5, tol: float = 1e-6, max_iter: int = 200
) -> np.ndarray:
    """Bisimulation metric (Ferns et al., 2004), Eq. 2.15, by fixed-point iteration from ``d = 0``.

    ``d(s, t) = max_a (1 - c) |R(s, a) - R(t, a)| + c W1(P(.|s, a), P(.|t, a); d)``. The map is a
    ``c``-contraction, so iteration stops when the sup-norm change is below ``tol``. States at
    distance 0 are exactly the bisimilar ones.

    Args:
        P: ``[S, A, S]`` transition probabilities.
        R: ``[S, A]`` rewards.
        c: weight of the transition term, in ``[0, 1)``.
        tol: stopping threshold on ``||d_{n+1} - d_n||_inf``.
        max_iter: maximum number of iterations (a warning is raised if reached).

    Returns:
        ``float [S, S]`` symmetric distance matrix with zero diagonal.
    """
    P, R = _check_mdp(P, R)
    if not 0.0 <= c < 1.0:
        raise ValueError(f"c must be in [0, 1); got {c}")
    S, A, _ = P.shape
    d = np.zeros((S, S))
    for _ in range(max_iter):
        new = np.zeros((S, S))
        for s in range(S):
            for t in range(s + 1, S):
                new[s, t] = new[t, s] = max(
                    (1 - c) * abs(R[s, a] - R[t, a]) + c * wasserstein1(P[s, a], P[t, a], d)
                    for a in range(A)
                )
        change = np.max(np.abs(new - d))
        d = new
        if change < tol:
            return d
    warnings.warn(
        f"bisimulation_metric stopped after max_iter={max_iter} with change {change:.3g} >= tol={tol}",
        RuntimeWarning,
        stacklevel=2,
    )
    return d
