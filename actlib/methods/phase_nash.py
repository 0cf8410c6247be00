"""Phase-conditioned Nash-ACF (thesis §6.5, Eqs. 6.11-6.12) and the two objectives it replaces.

Nash-ACF (:mod:`actlib.methods.nash_acf`) bargains over a bijective adapter ``z = f_phi(z~)`` of a
frozen representation with one action player and two temporal players (row, column) per factor.
With phases, every phase ``φ`` brings its own players: their utilities are the same Hoyer
measures (Eqs. 4.28-4.30), but the expectation is taken over the transitions *of that phase*,

    ℓ_action^{i,φ} = E[M(Δ_{i,·}) | φ],  ℓ_row^{i,φ} = E[M(H_{i,·}) | φ],  ℓ_col^{i,φ} = E[M(H_{·,i}) | φ].

Objectives (``objective=``):

* ``"phase_nash"`` — Eq. 6.12: ``Σ_φ Σ_i [log(d_a − ℓ_action^{i,φ}) + log(d_f − ℓ_row^{i,φ})
  + log(d_f − ℓ_col^{i,φ})]``. Every phase's players enter the product on their own, so a
  player of a rare phase pushed to its disagreement point sends the objective to ``−∞``
  whatever the frequency of that phase. (Eq. 6.12 prints ``log(K − ℓ_xh)`` for one temporal
  player per factor; we keep Chapter 4's row and column players with ``d_f = K``, as
  :func:`actlib.methods.nash_acf.bargaining_objective` does.)
* ``"union_nash"`` — Nash-ACF applied blindly to the pooled data (§6.3, §6.6): one player per
  factor and kind whose utility is the expectation over *all* transitions,
  ``Σ_φ p_φ ℓ^{i,φ}`` with ``p_φ`` the phase frequencies, i.e. Eq. 4.31 with phases ignored.
  A single sparsity pattern must then serve every phase: a rare phase only shifts each
  utility by ``p_φ`` times its own.
* ``"weighted_sum"`` — the additive scalarisation ``Σ_φ p_φ Σ_i (d − ℓ^{i,φ})``, which can trade
  a rare phase's sparsity for a small gain in a frequent one.

Minibatches are **stratified** (:func:`stratify`): row ``r`` of the training arrays holds one
transition of every phase, so a minibatch of ``B`` rows estimates every phase's expectation from
``B`` of its own transitions, and the pooled objectives use the known frequencies ``p_φ``
(an unbiased, lower-variance form of sampling the pooled data).

Block factors (``block > 1``, e.g. 3-D cube positions): the pulled-back ``D x D`` cross-Hessian
and ``D x C`` action signal (``D = K · block``) are reduced to ``K x K`` and ``K x C`` by the
Euclidean norm of each block (:func:`block_norms`) before the Hoyer measures, so the players
count *factor* blocks, as the per-factor players of §6.5 do.

Signals: discrete actions use :func:`actlib.methods.nash_acf.sparsity_signals` (score
differences, ``C = |A| − 1`` columns); continuous actions use
:func:`actlib.methods.nms_acf.score_signals` (the action-Jacobian of the score, Eq. 6.3,
``C = d_a``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from actlib import checks
from actlib.methods._batch import batch_field
from actlib.methods._config import check_config_numbers
from actlib.methods.nash_acf import PLAYERS, bargaining_objective, player_utilities, pull_back
from actlib.nn import CouplingAdapter

__all__ = ["PHASE_OBJECTIVES", "PhaseNashConfig", "PhaseNash", "phase_nash", "stratify", "block_norms",
           "phase_utilities", "phase_objective"]

#: How the per-phase players are combined (module docstring).
PHASE_OBJECTIVES: tuple[str, ...] = ("phase_nash", "union_nash", "weighted_sum")


@dataclasses.dataclass(frozen=True)
class PhaseNashConfig:
    """Settings of the phase-conditioned adapter phase.

    Attributes:
        n_factors: K factor blocks; block: dims per block (the adapter acts on ``K · block`` dims).
        n_action_columns: C, columns of the action signal (``|A| − 1`` discrete, ``d_a`` continuous);
            ``d_a = C`` is the action players' disagreement point, ``d_f = K`` the temporal ones'.
        n_phases: |Φ|.
        phase_weights: ``p_φ`` used by ``"union_nash"`` and ``"weighted_sum"`` (the data's phase
            frequencies; they sum to 1).
        objective: one of :data:`PHASE_OBJECTIVES`; players: one of
            :data:`actlib.methods.nash_acf.PLAYERS`.
        adapter_layers, adapter_hidden: the :class:`actlib.nn.CouplingAdapter` (0: linear LU).
        log_eps, hoyer_eps: as in :class:`actlib.methods.nash_acf.NashACFConfig`.
    """

    n_factors: int
    n_action_columns: int
    n_phases: int
    phase_weights: tuple[float, ...]
    objective: str = "phase_nash"
    players: str = "action+temporal"
    block: int = 1
    adapter_layers: int = 0
    adapter_hidden: int = 64
    log_eps: float = 1e-3
    hoyer_eps: float = 1e-12

    def __post_init__(self):
        check_config_numbers(self, sizes=('adapter_hidden',))
        checks.positive_int("n_factors", self.n_factors, minimum=2)
        checks.positive_int("block", self.block)
        checks.positive_int("n_action_columns", self.n_action_columns)
        checks.positive_int("n_phases", self.n_phases)
        weights = np.asarray(self.phase_weights, float)
        if weights.shape != (self.n_phases,) or (weights < 0).any() or not np.isclose(weights.sum(), 1.0):
            raise ValueError(f"phase_weights must be {self.n_phases} non-negative numbers summing to 1; "
                             f"got {self.phase_weights}")
        checks.one_of("objective", self.objective, PHASE_OBJECTIVES)
        checks.integer("adapter_layers", self.adapter_layers, minimum=0, note="0: the linear LU adapter")
        checks.one_of("players", self.players, PLAYERS)
        checks.positive("log_eps", self.log_eps)
        checks.positive("hoyer_eps", self.hoyer_eps)

    @property
    def latent_dim(self) -> int:
        return self.n_factors * self.block

    @property
    def disagreement(self) -> tuple[float, float]:
        """``(d_a, d_f) = (C, K)``."""
        return float(self.n_action_columns), float(self.n_factors)


def stratify(signals, phase, *, n_phases: int, rows: int, seed: int = 0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Stratified training arrays: ``rows`` draws (with replacement) of each phase's transitions.

    Args:
        signals: a :class:`actlib.methods.nash_acf.SparsitySignals` (or dict) with N rows.
        phase: int ``[N]`` phase labels in ``[0, n_phases)``; every phase must occur.
        rows: rows of the result; seed: numpy seed of the draws.

    Returns:
        ``(arrays, frequencies)``: each field of ``signals`` as ``[rows, |Φ|, ...]``, and the
        phases' frequencies ``p_φ`` in the data ``[|Φ|]``.

    Raises:
        ValueError: a non-positive ``n_phases`` or ``rows``, a ``phase`` that is not an integer
            ``[N]`` array in ``[0, n_phases)``, or signals that are not finite ``[N, ...]`` arrays.
    """
    n_phases, rows = checks.positive_int("n_phases", n_phases), checks.positive_int("rows", rows)
    phase = checks.as_index("phase", phase, high=n_phases)
    fields = {k: checks.finite(k, v, dtype=np.float32)
              for k, v in (signals._asdict() if hasattr(signals, "_asdict") else dict(signals)).items()}
    n = len(phase) if phase.ndim == 1 else -1
    if not fields or any(v.ndim == 0 or v.shape[0] != n for v in fields.values()):
        raise ValueError(f"phase must be int [N] matching the signals' N; got phase {phase.shape}, signals "
                         f"{ {k: v.shape for k, v in fields.items()} }")
    counts = np.bincount(phase, minlength=n_phases)
    if len(counts) != n_phases or (counts == 0).any():
        raise ValueError(f"every phase in [0, {n_phases}) needs at least one transition; counts {counts.tolist()}")
    rng = np.random.default_rng(seed)
    index = np.stack([rng.choice(np.flatnonzero(phase == p), rows) for p in range(n_phases)], axis=1)  # [rows, P]
    return {k: v[index] for k, v in fields.items()}, counts / n


def block_norms(hessian, delta, block: int):
    """Reduce ``[..., D, D]`` and ``[..., D, C]`` to factor blocks by Euclidean norms.

    Returns ``([..., K, K], [..., K, C])`` with ``K = D / block``; ``block = 1`` returns the inputs.
    """
    block = checks.positive_int("block", block)
    if block == 1:
        return hessian, delta
    h_shape, g_shape = jnp.shape(hessian), jnp.shape(delta)
    if len(h_shape) < 2 or h_shape[-1] != h_shape[-2] or g_shape[:-1] != h_shape[:-1]:
        raise ValueError(f"hessian must be [..., D, D] and delta [..., D, C] with the same leading axes; got "
                         f"shapes {h_shape} and {g_shape}")
    d = hessian.shape[-1]
    if d % block:
        raise ValueError(f"latent size {d} is not a multiple of block {block}")
    k = d // block
    h = hessian.reshape(*hessian.shape[:-2], k, block, k, block)
    g = delta.reshape(*delta.shape[:-2], k, block, delta.shape[-1])
    return jnp.sqrt(jnp.square(h).sum((-3, -1)) + 1e-20), jnp.sqrt(jnp.square(g).sum(-2) + 1e-20)


def phase_utilities(hessian, delta, *, block: int = 1, eps: float = 1e-12) -> dict[str, jax.Array]:
    """Per-phase players' Hoyer measures from stratified pulled-back signals.

    Args:
        hessian: ``[B, |Φ|, D, D]``; delta: ``[B, |Φ|, D, C]`` (:func:`actlib.methods.nash_acf.pull_back`).

    Returns:
        ``{"action", "row", "col"}``, each ``[|Φ|, K]``: ``ℓ^{i,φ}``.
    """
    if jnp.ndim(hessian) != 4 or jnp.ndim(delta) != 4:
        raise ValueError(f"hessian and delta must be stratified [B, |Φ|, D, D] and [B, |Φ|, D, C]; got shapes "
                         f"{jnp.shape(hessian)} and {jnp.shape(delta)}")
    h, g = block_norms(hessian, delta, block)
    return jax.vmap(lambda a, b: player_utilities(a, b, eps=eps), in_axes=(1, 1))(h, g)


def phase_objective(utilities, *, weights, disagreement, players: str = "action+temporal",
                    objective: str = "phase_nash", log_eps: float = 1e-3):
    """The scalar the adapter maximises (module docstring), from :func:`phase_utilities`.

    ``weights`` holds one non-negative ``p_φ`` per phase (per row of the utilities), ``disagreement``
    is ``(d_a, d_f)`` and ``log_eps > 0`` the guard inside each log.
    """
    if objective not in PHASE_OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; expected one of {PHASE_OBJECTIVES}")
    missing = [k for k in ("action", "row", "col") if k not in utilities]
    if missing:
        raise KeyError(f"utilities is missing the players {missing} (see phase_utilities)")
    n_phases = {jnp.shape(v)[0] if jnp.ndim(v) == 2 else None for v in utilities.values()}
    w = checks.vector("weights", weights)
    if n_phases != {w.size} or (w < 0).any():
        raise ValueError(f"weights must hold one non-negative p_φ per phase; got {w.tolist()} for utilities of "
                         f"shapes { {k: jnp.shape(v) for k, v in utilities.items()} } ([|Φ|, K] each)")
    disagreement = tuple(float(d) for d in checks.vector("disagreement", disagreement))
    if len(disagreement) != 2:
        raise ValueError(f"disagreement must be the pair (d_a, d_f); got {disagreement}")
    checks.positive("log_eps", log_eps)
    weights = jnp.asarray(w, jnp.float32)
    per_phase = [{k: v[p] for k, v in utilities.items()} for p in range(weights.shape[0])]

    def value(u, kind):
        return bargaining_objective(u, disagreement=disagreement, players=players, objective=kind, log_eps=log_eps)

    if objective == "phase_nash":
        return sum(value(u, "nash") for u in per_phase)
    if objective == "union_nash":
        pooled = {k: jnp.tensordot(weights, v, axes=1) for k, v in utilities.items()}
        return value(pooled, "nash")
    return sum(w * value(u, "weighted_sum") for w, u in zip(weights, per_phase, strict=True))


class PhaseNash(NamedTuple):
    """The phase-conditioned adapter phase as pure functions.

    Attributes:
        config: the :class:`PhaseNashConfig`; adapter: the flax :class:`CouplingAdapter`.
        init: ``init(key) -> phi`` (identity map); adapt: ``adapt(phi, z~) -> z``.
        jacobian: ``jacobian(phi, z~ [..., D]) -> [..., D, D]``.
        utilities: ``utilities(phi, batch) -> {kind: [|Φ|, K]}`` for a stratified batch.
        loss: ``loss(phi, batch, key) -> (−objective, aux)`` for :func:`actlib.train.fit`.
    """

    config: PhaseNashConfig
    adapter: CouplingAdapter
    init: Any
    adapt: Any
    jacobian: Any
    utilities: Any
    loss: Any


def phase_nash(config: PhaseNashConfig) -> PhaseNash:
    """Build the phase-conditioned adapter phase for ``config``."""
    d = config.latent_dim
    adapter = CouplingAdapter(d, n_layers=config.adapter_layers, hidden=config.adapter_hidden)
    p, c = config.n_phases, config.n_action_columns

    def check_batch(batch):
        """Fields and shapes of a stratified batch (static: this also runs under jit)."""
        fields = ("z", "z_next", "cross_hessian", "score_difference")
        missing = [k for k in fields if k not in batch] if isinstance(batch, dict) else []
        if missing:
            raise KeyError(f"phase-Nash batch is missing fields {missing}; expected {fields} (see stratify)")
        shapes = {k: tuple(jnp.shape(batch_field(batch, k))) for k in fields}
        b = shapes["z"][0] if shapes["z"] else 0
        want = {"z": (b, p, d), "z_next": (b, p, d), "cross_hessian": (b, p, d, d), "score_difference": (b, p, c, d)}
        for name, shape in want.items():
            if shapes[name] != shape:
                raise ValueError(f"phase-Nash batch field {name} must have the stratified shape {shape} "
                                 f"([rows, |Φ| = {p}, ...], D = {d}, C = {c}); got {shapes[name]}")

    def init(key):
        return adapter.init(key, jnp.zeros((1, d), jnp.float32))

    def adapt(phi, z):
        return adapter.apply(phi, z)

    def jacobian(phi, z):
        flat = z.reshape(-1, d)
        return jax.vmap(jax.jacfwd(lambda row: adapter.apply(phi, row)))(flat).reshape(*z.shape, d)

    def utilities(phi, batch):
        check_batch(batch)
        hessian, delta = pull_back(jacobian(phi, batch_field(batch, "z")), jacobian(phi, batch_field(batch, "z_next")),
                                   batch_field(batch, "cross_hessian"), batch_field(batch, "score_difference"))
        return phase_utilities(hessian, delta, block=config.block, eps=config.hoyer_eps)

    def loss(phi, batch, key):
        del key
        values = utilities(phi, batch)
        value = phase_objective(values, weights=config.phase_weights, disagreement=config.disagreement,
                                players=config.players, objective=config.objective, log_eps=config.log_eps)
        return -value, {f"ell_{k}": v.mean() for k, v in values.items()}

    return PhaseNash(config, adapter, init, adapt, jacobian, utilities, loss)
