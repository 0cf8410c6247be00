"""Nash-ACF — cooperative sparsity bargaining over a latent adapter (thesis Chapter 4, Algorithm 2).

Phase 1 is ACF (:mod:`actlib.methods.acf`): an encoder ``g: X -> Z~`` and per-factor energies
``E~^k(z~'^k, a, z~)``. Phase 2 freezes both and learns a bijective adapter ``f_phi: Z~ -> Z``
(:class:`actlib.nn.CouplingAdapter`) whose representation ``z = f_phi(g(x))`` makes two kinds of
sparsity hold at once (§4.1):

* **action sparsity**: the score differences ``Δ~_a = ∇_{z~'} E~(z~', a, z~) − ∇_{z~'} E~(z~', a0, z~)``
  (Eqs. 4.25-4.26), pulled back as ``Δ_a = J'^{-T} Δ~_a`` (Eq. 4.27), should touch few factors;
* **temporal sparsity**: the cross-Hessian ``H~_ij = ∂²E~ / ∂z~'_i ∂z~_j`` (Eq. 4.23), pulled back as
  ``H = J'^{-T} H~ J^{-1}`` (Eq. 4.24), should have few non-zeros per row and per column,

with ``J = J_f(z~)`` and ``J' = J_f(z~')`` the adapter's Jacobians at the two ends of a transition.
Each factor ``i`` has three players with Hoyer utilities (Eqs. 4.28-4.30; ``M`` is
:func:`actlib.theory.hoyer_measure`)

    ℓ_action^i = E[M(Δ_{i,·})],   ℓ_row^i = E[M(H_{i,·})],   ℓ_col^i = E[M(H_{·,i})],

and the adapter maximises the Nash log-sum of Eq. 4.31,

    L_nash = Σ_i log(d_a − ℓ_action^i) + Σ_i log(d_f − ℓ_row^i) + Σ_i log(d_f − ℓ_col^i),

with disagreement points at the maximally dense values, ``d_a = |A| − 1`` (a factor that every
action moves alike) and ``d_f = K`` (a full row/column). ``factor_disagreement="K-1"`` sets
``d_f = K − 1``, the value Algorithm 2 and §4.4 state; a row or column denser than that is outside
the bargaining set, and its gain is clipped at 0 (the player's term is then ``log(log_eps)``, with
no gradient, until the other players' moves bring it back inside). ``M`` never exceeds its vector length, so
every term is defined; ``log_eps`` is added inside each log so the objective stays finite (and
its gradient bounded by ``1 / log_eps``) at the disagreement point itself.

Variants (Tables 4.1-4.2): ``players`` = ``"action+temporal"`` (A+T), ``"action"`` (A: the action
players only) or ``"temporal"`` (T: row and column players); ``objective`` = ``"nash"`` or
``"weighted_sum"``, which instead maximises ``w Σ_i (d_a − ℓ_action^i) + Σ_i (d_f − ℓ_row^i) + Σ_i (d_f − ℓ_col^i)``
over the same players (i.e. minimises a weighted sum of the Hoyer measures), the additive
scalarisation the bargaining replaces; ``action_weight`` is ``w`` (default 1: unit weights). The
thesis tunes every method per domain (Table 4.2), so the weighted-sum baseline's search tunes ``w``
(:mod:`actlib.experiments.nash_tuning`). The Nash product has no weights.

Implementation note: because ``g`` and ``E~`` are frozen, ``H~`` and ``Δ~`` at the training
transitions do not depend on ``phi``. :func:`sparsity_signals` computes them once (one
forward-over-reverse Hessian per transition, ``jax.jacfwd`` of ``jax.grad``), and the adapter's
steps then only differentiate the ``K x K`` Jacobians of ``f_phi``. This is Algorithm 2 exactly
(lines 15-16 give the same arrays at every step); it only moves their computation out of the
loop.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from actlib import checks
from actlib.methods._batch import batch_field
from actlib.methods._config import check_config_numbers
from actlib.nn import CouplingAdapter
from actlib.theory.hoyer import hoyer_measure

__all__ = ["PLAYERS", "OBJECTIVES", "FACTOR_DISAGREEMENTS", "NashACFConfig", "NashACF", "SparsitySignals", "nash_acf",
           "sparsity_signals", "pull_back", "player_utilities", "bargaining_objective"]

#: Player sets of the ablations of Tables 4.1-4.2.
PLAYERS: tuple[str, ...] = ("action+temporal", "action", "temporal")
#: How the players' utilities are combined: Nash log-sum (Eq. 4.31) or an unweighted sum.
OBJECTIVES: tuple[str, ...] = ("nash", "weighted_sum")
#: The factor players' disagreement point ``d_f``: ``"K"`` (a full row) or ``"K-1"`` (Algorithm 2, §4.4).
FACTOR_DISAGREEMENTS: tuple[str, ...] = ("K", "K-1")


@dataclasses.dataclass(frozen=True)
class NashACFConfig:
    """Settings of Nash-ACF's adapter phase (Algorithm 2, lines 8-27).

    Attributes:
        n_factors: K, the latent size of the frozen ACF representation.
        n_actions: |A|, discrete actions; ``noop_action`` is a0.
        players: one of :data:`PLAYERS`.
        objective: one of :data:`OBJECTIVES`.
        adapter_layers, adapter_hidden: coupling layers and conditioner width of the adapter
            (0: the invertible linear adapter alone, the measured best on the toy DBN domains).
        log_eps: added inside each log of Eq. 4.31 (guard at the disagreement point).
        factor_disagreement: ``"K"`` (default, ``d_f = K``) or ``"K-1"`` (``d_f = K − 1``, §4.4).
        action_weight: ``w``, the action players' weight in the weighted sum (``objective="weighted_sum"``
            only; the temporal players weigh 1). Must stay 1 with the Nash objective, which has no weights.
        hoyer_eps: added to ``||v||²`` in the Hoyer measure (``M(0) = 0``).
        standardise_outputs: False (Algorithm 2 as written) or True: the players read the signals
            in the adapter's outputs divided by their standard deviation over the batch, ``D⁻¹ f``
            with ``D = diag(std(f(z~)))``, so Eq. 4.31 no longer changes when the adapter rescales
            a coordinate (the Hoyer measure is invariant to a common scale only; ``H`` becomes
            ``D H D`` and ``Δ`` becomes ``D Δ``). An ablation, not the thesis's objective.
    """

    n_factors: int
    n_actions: int
    noop_action: int = 0
    players: str = "action+temporal"
    objective: str = "nash"
    adapter_layers: int = 0
    adapter_hidden: int = 64
    log_eps: float = 1e-3
    hoyer_eps: float = 1e-12
    factor_disagreement: str = "K"
    action_weight: float = 1.0
    standardise_outputs: bool = False

    def __post_init__(self):
        check_config_numbers(self, sizes=('adapter_hidden',))
        checks.positive_int("n_factors", self.n_factors, minimum=2)
        if checks.positive_int("n_actions", self.n_actions) < 2:
            raise ValueError(f"Nash-ACF needs a no-op and at least one other action; got n_actions={self.n_actions}")
        checks.index("noop_action", self.noop_action, self.n_actions)
        checks.one_of("players", self.players, PLAYERS)
        checks.one_of("objective", self.objective, OBJECTIVES)
        checks.positive_int("adapter_layers", self.adapter_layers, minimum=0)
        checks.positive_int("adapter_hidden", self.adapter_hidden)
        checks.one_of("factor_disagreement", self.factor_disagreement, FACTOR_DISAGREEMENTS)
        checks.positive("log_eps", self.log_eps)
        checks.positive("hoyer_eps", self.hoyer_eps)
        checks.positive("action_weight", self.action_weight)
        if self.objective == "nash" and self.action_weight != 1.0:
            raise ValueError(f"action_weight weighs the weighted-sum objective only; the Nash product has no "
                             f"weights, so it must be 1 with objective='nash' (got {self.action_weight})")

    @property
    def disagreement(self) -> tuple[float, float]:
        """``(d_a, d_f) = (|A| − 1, K)``, or ``(|A| − 1, K − 1)`` with ``factor_disagreement="K-1"``."""
        d_factor = self.n_factors - (self.factor_disagreement == "K-1")
        return float(self.n_actions - 1), float(d_factor)


class SparsitySignals(NamedTuple):
    """Frozen-energy sparsity signals at N transitions (Eqs. 4.23, 4.25-4.26).

    Attributes:
        z, z_next: ``[N, K]`` ACF latents ``z~`` and ``z~'``.
        cross_hessian: ``[N, K, K]``, ``H~[n, i, j] = ∂²E~(z~', a^n, z~) / ∂z~'_i ∂z~_j``.
        score_difference: ``[N, |A| − 1, K]``, ``Δ~_a`` for every action but a0 (in index order).
    """

    z: Any
    z_next: Any
    cross_hessian: Any
    score_difference: Any


def sparsity_signals(energy, params, z, actions, z_next, *, n_actions: int, noop_action: int = 0,
                     chunk_size: int = 2048) -> SparsitySignals:
    """Cross-Hessians and score differences of the frozen energies at ``(z~, a, z~')``.

    Args:
        energy: ``energy(params, z_next, actions, z) -> [N, K]`` per-factor energies (the
            ``energy`` field of :func:`actlib.methods.acf.acf`).
        params: the frozen ACF parameters.
        z, z_next: ``[N, K]`` latents; actions: ``int [N]``.
        n_actions, noop_action: |A| and a0.
        chunk_size: transitions per compiled call (bounds memory).

    Returns:
        :class:`SparsitySignals` (numpy-compatible jax arrays).
    """
    z, z_next = jnp.asarray(z, jnp.float32), jnp.asarray(z_next, jnp.float32)
    actions = jnp.asarray(actions)
    if z.ndim != 2 or z.shape != z_next.shape:
        raise ValueError(f"z and z_next must both be [N, K]; got {z.shape} and {z_next.shape}")
    if actions.shape != (z.shape[0],) or not jnp.issubdtype(actions.dtype, jnp.integer):
        raise ValueError(f"actions must be int [N] with N = {z.shape[0]}; got {actions.dtype} {actions.shape}")
    if not 0 <= noop_action < n_actions:
        raise ValueError(f"noop_action must be in [0, {n_actions}); got {noop_action}")
    others = jnp.array([a for a in range(n_actions) if a != noop_action])

    def total_energy(z_next_row, action, z_row):
        return energy(params, z_next_row[None], action[None], z_row[None]).sum()

    score = jax.grad(total_energy, argnums=0)            # ∇_{z~'} E~, [K]

    def one(z_row, action, z_next_row):
        hessian = jax.jacfwd(score, argnums=2)(z_next_row, action, z_row)            # [K, K]
        scores = jax.vmap(lambda b: score(z_next_row, b, z_row))(others)              # [A-1, K]
        return hessian, scores - score(z_next_row, jnp.asarray(noop_action), z_row)

    batched = jax.jit(jax.vmap(one))
    parts = [batched(z[i:i + chunk_size], actions[i:i + chunk_size], z_next[i:i + chunk_size])
             for i in range(0, z.shape[0], chunk_size)]
    hessians = jnp.concatenate([p[0] for p in parts])
    differences = jnp.concatenate([p[1] for p in parts])
    return SparsitySignals(z, z_next, hessians, differences)


def pull_back(jac, jac_next, cross_hessian, score_difference):
    """Move the signals to the adapter's coordinates (Eqs. 4.24 and 4.27).

    Args:
        jac, jac_next: ``[..., K, K]`` adapter Jacobians ``J = J_f(z~)``, ``J' = J_f(z~')``.
        cross_hessian: ``[..., K, K]`` ``H~``; score_difference: ``[..., A−1, K]`` ``Δ~``.

    Returns:
        ``(H, Δ)``: ``H = J'^{-T} H~ J^{-1}`` ``[..., K, K]`` and ``Δ = J'^{-T} [Δ~_a]_a``
        ``[..., K, A−1]`` (row i: factor i's responses across actions).
    """
    left = jnp.linalg.solve(jnp.swapaxes(jac_next, -1, -2), cross_hessian)            # J'^{-T} H~
    hessian = jnp.swapaxes(jnp.linalg.solve(jnp.swapaxes(jac, -1, -2), jnp.swapaxes(left, -1, -2)), -1, -2)
    delta = jnp.linalg.solve(jnp.swapaxes(jac_next, -1, -2), jnp.swapaxes(score_difference, -1, -2))
    return hessian, delta


def player_utilities(hessian, delta, *, eps: float = 1e-12) -> dict[str, jax.Array]:
    """The players' expected Hoyer measures (Eqs. 4.28-4.30), each ``[K]``.

    Args:
        hessian: ``[N, K, K]`` pulled-back cross-Hessians; delta: ``[N, K, A−1]`` score differences.

    Returns:
        ``{"action": E[M(Δ_{i,·})], "row": E[M(H_{i,·})], "col": E[M(H_{·,i})]}``.
    """
    return {
        "action": hoyer_measure(delta, axis=-1, eps=eps).mean(0),
        "row": hoyer_measure(hessian, axis=-1, eps=eps).mean(0),
        "col": hoyer_measure(hessian, axis=-2, eps=eps).mean(0),
    }


def bargaining_objective(utilities, *, disagreement: tuple[float, float], players: str = "action+temporal",
                         objective: str = "nash", log_eps: float = 1e-3, clip: bool = False,
                         action_weight: float = 1.0):
    """The scalar the adapter maximises: Eq. 4.31 (``"nash"``) or the weighted sum of the gains.

    Args:
        utilities: :func:`player_utilities` output.
        disagreement: ``(d_a, d_f)``.
        players: one of :data:`PLAYERS`; objective: one of :data:`OBJECTIVES`.
        log_eps: guard inside each log.
        clip: clip every gain ``d − ℓ`` at 0 first (needed when ``d_f < K``: a denser row's gain is negative).
        action_weight: the action players' weight in the weighted sum (ignored by ``"nash"``).
    """
    if players not in PLAYERS:
        raise ValueError(f"unknown players {players!r}; expected one of {PLAYERS}")
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; expected one of {OBJECTIVES}")
    d_action, d_factor = disagreement
    gains, weights = [], []
    if players in ("action+temporal", "action"):
        gains.append(d_action - utilities["action"])
        weights.append(jnp.full_like(gains[-1], action_weight))
    if players in ("action+temporal", "temporal"):
        gains += [d_factor - utilities["row"], d_factor - utilities["col"]]
        weights += [jnp.ones_like(gains[-1])] * 2
    gains = jnp.concatenate(gains)
    if clip:
        gains = jnp.maximum(gains, 0.0)
    if objective == "nash":
        return jnp.log(gains + log_eps).sum()
    return (jnp.concatenate(weights) * gains).sum()


class NashACF(NamedTuple):
    """Nash-ACF's adapter phase as pure functions.

    Attributes:
        config: the :class:`NashACFConfig`.
        adapter: the flax :class:`actlib.nn.CouplingAdapter`.
        init: ``init(key) -> phi`` (the identity map).
        adapt: ``adapt(phi, z~) -> z``: ``[N, K] -> [N, K]``.
        jacobian: ``jacobian(phi, z~) -> [N, K, K]``, per-row ``J_f(z~)``.
        utilities: ``utilities(phi, signals) -> dict`` of the players' ``[K]`` Hoyer measures.
        loss: ``loss(phi, batch, key) -> (−objective, aux)`` for :func:`actlib.train.fit`, with
            ``batch`` a :class:`SparsitySignals` minibatch (or a dict with its field names).
    """

    config: NashACFConfig
    adapter: CouplingAdapter
    init: Any
    adapt: Any
    jacobian: Any
    utilities: Any
    loss: Any


def nash_acf(config: NashACFConfig) -> NashACF:
    """Build the adapter phase of Nash-ACF (Algorithm 2, lines 8-27) for ``config``."""
    adapter = CouplingAdapter(config.n_factors, n_layers=config.adapter_layers, hidden=config.adapter_hidden)

    def init(key):
        return adapter.init(key, jnp.zeros((1, config.n_factors), jnp.float32))

    def adapt(phi, z):
        return adapter.apply(phi, z)

    def jacobian(phi, z):
        return jax.vmap(jax.jacfwd(lambda row: adapter.apply(phi, row)))(z)

    def utilities(phi, batch):
        z, z_next = batch_field(batch, "z"), batch_field(batch, "z_next")
        hessian, delta = pull_back(jacobian(phi, z), jacobian(phi, z_next),
                                   batch_field(batch, "cross_hessian"), batch_field(batch, "score_difference"))
        if config.standardise_outputs:
            spread = jnp.std(adapt(phi, jnp.concatenate([z, z_next])), axis=0)            # diag(D) [K]
            hessian = spread[:, None] * hessian * spread[None, :]
            delta = spread[:, None] * delta
        return player_utilities(hessian, delta, eps=config.hoyer_eps)

    def loss(phi, batch, key):
        del key  # the adapter phase is deterministic given the minibatch
        values = utilities(phi, batch)
        value = bargaining_objective(values, disagreement=config.disagreement, players=config.players,
                                     objective=config.objective, log_eps=config.log_eps,
                                     clip=config.factor_disagreement != "K", action_weight=config.action_weight)
        aux = {f"ell_{name}": v.mean() for name, v in values.items()}
        return -value, aux

    return NashACF(config, adapter, init, adapt, jacobian, utilities, loss)
