"""The toy DBN domains of thesis Chapter 4 (§4.1, §4.6.2, Table 4.2), after Lachapelle et al. (2022, 2024).

Five domains over ``K = 4`` continuous ground-truth factors ``s = (s0, s1, s2, s3)``, each given by
a temporal graph ``G_z`` (``{0,1}^{K x K}``) and an action graph ``G_a`` (``{0,1}^{K x d_a}``).
``G_z[i, j] = 1`` means that ``s^j_t`` is a parent of ``s^i_{t+1}``; ``G_a[i, l] = 1`` means that
action unit ``l`` moves ``s^i``. Every factor is its own parent (``G_z[i, i] = 1``).

Fig. 4.1 of the thesis draws the graphs, but that figure was not available to us: the graphs
below are *our reading of the domain names* (Table 4.2), not copies of the thesis's figure.

=====================  ==================================================  =====================
domain (env name)      temporal graph ``G_z``                              action graph ``G_a``
=====================  ==================================================  =====================
``diagonal``           ``I`` (no cross-factor edges)                       ``I`` (4 units)
``lower_triangular``   ``I`` + chain ``s0 -> s1 -> s2 -> s3``              ``I`` (4 units)
                       (``G_z[i, i-1] = 1``)
``coupled_actions``    ``I`` + ``s0 -> s1`` + ``s2 -> s3``                 3 units: unit 0 moves
                                                                           ``s0`` and ``s1``
                                                                           together, unit 1
                                                                           ``s2``, unit 2 ``s3``
``dense_dag``          full lower triangle (every earlier factor is a      ``I`` (4 units)
                       parent of every later one)
``two_cycle``          ``I`` + ``s0 -> s1`` + ``s1 -> s0`` (a 2-cycle       ``I`` (4 units)
                       across time steps) + ``s2 -> s3``
=====================  ==================================================  =====================

In ``coupled_actions`` the actions alone cannot tell ``s0`` from ``s1``: unit 0 always moves both,
so any invertible mixing of the pair ``(s0, s1)`` keeps every action's effect inside that pair (a
rotation aligned with unit 0's gains even makes it sparser). The asymmetric temporal edge
``s0 -> s1`` is what can break the tie (§4.6.2, §4.6.4).

Generative process (exactly what :func:`mean_next_state` and the environments compute)
-------------------------------------------------------------------------------------
Actions are discrete: ``a0 = 0`` is the no-op and each action unit ``l = 0 .. d_a-1`` has two
actions, ``1 + 2l`` (``"+u<l>"``) and ``2 + 2l`` (``"-u<l>"``), so ``|A| = 1 + 2 d_a`` (9, or 7 for
``coupled_actions``). Action ``a`` has the effect vector ``u(a) in {-1, 0, +1}^{d_a}``
(:attr:`DBNDomain.action_effects`): ``u(a0) = 0`` and ``u(+l) = e_l = -u(-l)``. The mean next state is

    m_i(s, a) = rho s_i + c sum_{j != i, G_z[i,j] = 1} w_ij sin(s_j) + b sum_l G_a[i,l] beta_il u_l(a),

and the next state is ``s' = m(s, a) + sigma eps`` with ``eps ~ N(0, I_K)``. Parameters (the
fields of :class:`DBNDomain`): ``rho = 0.9``, ``c = 0.6``, ``b = 0.5``, ``sigma = 0.1``; the edge
weights ``w_ij`` (on the off-diagonal support of ``G_z``) and action gains ``beta_il`` (on the
support of ``G_a``) are fixed per domain: ``rng = numpy.random.default_rng(seed)`` draws a full
``K x K`` array of signs (``rng.choice([-1, 1])``) then of magnitudes (``rng.uniform(0.7, 1.3)``)
for ``w`` and then the same for ``beta`` (``K x d_a``), and entries off the graphs are set to 0.
In ``coupled_actions`` both gains of unit 0 are made positive, so ``s0`` and ``s1`` move together.
Seeds: ``diagonal`` 401, ``lower_triangular`` 402, ``coupled_actions`` 403, ``dense_dag`` 404,
``two_cycle`` 405.

Hence ``log T(s' | s, a) = -|s' - m(s, a)|^2 / (2 sigma^2) + const``, and in closed form

* the cross-Hessian ``d^2 log T / ds'_i ds_j = (dm_i/ds_j) / sigma^2`` with
  ``dm_i/ds_j = rho [i = j] + c w_ij cos(s_j)``, whose support is exactly ``G_z``
  (:func:`true_cross_hessian`; it does not depend on ``a``);
* the score difference ``Delta_a = grad_{s'} log T(s'|s,a) - grad_{s'} log T(s'|s,a0)
  = (m(s,a) - m(s,a0)) / sigma^2 = b (beta u(a)) / sigma^2``, whose support for ``+-u_l`` is
  column ``l`` of ``G_a`` (:func:`true_score_difference`; it depends on neither ``s`` nor ``s'``).

Range of the state: episodes start from exploring starts ``s_0 ~ Uniform[-2, 2]^K`` and last
``max_steps = 50`` steps (truncation; no termination, reward 0). With ``rho = 0.9`` the process is
stable and stationary (the ``sin`` coupling is bounded), but only a factor *without* other
parents stays in about that range: in ``collect(name, 20_000, seed=0)`` (uniform policy, 50-step
episodes from exploring starts) such factors have a std of 0.6-0.9 and 99% of ``|s|`` below
1.7-2.6. A factor with parents is driven by the slowly varying ``c w sin(s_j)``, which the
persistence amplifies (low-frequency gain ``c |w| / (1 - rho)`` = 4-8): there the std is 1.5-3.6
and the 99% quantile of ``|s|`` is 3.8-6.3 (9.0 for ``s3`` of ``dense_dag``; largest value seen
14). Nothing clips the state. A smaller coupling keeps every factor nearer [-2, 2] (e.g.
``make("dbn_dense_dag", c=0.2)``: 99% quantiles 1.7-3.7 over the three chained domains), at the
price of a weaker temporal signal.

Observations: ``x = g(s)``, float32 [16], with the injective random MLP
``actlib.data.random_mlp_mixing(seed, 4, 16, depth=3)`` (leaky-ReLU layers with orthonormal
columns), one fixed mixing per domain drawn from the same per-domain seed as above. There is no
observation noise, so :meth:`actlib.data.MLPMixing.invert` recovers ``s`` from ``x``
(:attr:`DBNDomain.mixing`). The observation space is ``Box(-f, f, (16,), float32)`` with ``f`` the
largest finite float32 (the state has no hard bound, so neither has ``x``).
``render()`` draws the four factors as bars (a picture for figures, not an observation).

The reference generator (opt-in, :data:`GENERATORS`): :data:`REFERENCE_DOMAINS` rebuilds the five
domains from the ingredients of Lachapelle et al.'s public generator
(``docs/reference/toy_dbn_reference.md``): i.i.d. ``N(0, I)`` starts with one transition each, noise
0.01, persistence 1 plus ``0.5 sum_j G_z[i,j] sin(s_j (i+3)/pi + i)``, the reference's graph shapes,
a four-layer orthonormal mixing with per-feature standardisation and ``N(0, 0.01^2)`` observation
noise; discrete actions with a no-op are kept. :class:`ReferenceToyDBN` is its environment and
:func:`actlib.envs.collect.collect_domain` collects either generator (``generator="current"`` is
:func:`collect` of ``dbn_<name>``, unchanged).

Usage::

    from actlib.envs import collect, make
    from actlib.envs.toy_dbn import DBN_DOMAINS, true_cross_hessian
    data = collect("dbn_coupled_actions", 20_000, seed=0)   # obs float32 [N, 16]
    H = true_cross_hessian("coupled_actions", data.state)   # [N, 4, 4], support G_z
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, ClassVar

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from actlib import checks
from actlib.data import MLPMixing, random_mlp_mixing
from actlib.envs._base import BatchEnv, State

__all__ = [
    "DBNDomain",
    "DBN_DOMAINS",
    "DOMAIN_NAMES",
    "get_domain",
    "mean_next_state",
    "true_cross_hessian",
    "true_score_difference",
    "ToyDBN",
    "DBNDiagonal",
    "DBNLowerTriangular",
    "DBNCoupledActions",
    "DBNDenseDAG",
    "DBNTwoCycle",
    "ENV_CLASSES",
    "GENERATORS",
    "ReferenceDBNDomain",
    "REFERENCE_DOMAINS",
    "get_reference_domain",
    "ReferenceToyDBN",
    "check_generator",
]

K = 4
OBS_DIM = 16
MIXING_DEPTH = 3
START_RANGE = 2.0


@dataclasses.dataclass(frozen=True, eq=False)
class DBNDomain:
    """One toy DBN domain: graphs, parameters and observation mixing (see the module docstring).

    Attributes:
        name: the domain's name (a key of :data:`DBN_DOMAINS`).
        G_z: ``int8 [K, K]`` temporal graph; ``G_z[i, j] = 1`` iff ``s^j_t`` is a parent of ``s^i_{t+1}``.
        G_a: ``int8 [K, d_a]`` action graph; ``G_a[i, l] = 1`` iff action unit ``l`` moves ``s^i``.
        w: ``float64 [K, K]`` edge weights ``w_ij`` (0 on the diagonal and off ``G_z``).
        beta: ``float64 [K, d_a]`` action gains ``beta_il`` (0 off ``G_a``).
        rho, c, b, sigma: persistence, coupling strength, action scale and noise std.
        seed: the per-domain seed of ``w``, ``beta`` and the mixing.
    """

    name: str
    G_z: np.ndarray
    G_a: np.ndarray
    w: np.ndarray
    beta: np.ndarray
    rho: float = 0.9
    c: float = 0.6
    b: float = 0.5
    sigma: float = 0.1
    seed: int = 0

    @property
    def n_factors(self) -> int:
        return int(self.G_z.shape[0])

    @property
    def n_units(self) -> int:
        """``d_a``, the number of action units."""
        return int(self.G_a.shape[1])

    @property
    def n_actions(self) -> int:
        """``|A| = 1 + 2 d_a`` (the no-op plus ``+-`` per unit)."""
        return 1 + 2 * self.n_units

    @property
    def factor_names(self) -> tuple[str, ...]:
        return tuple(f"s{i}" for i in range(self.n_factors))

    @property
    def action_names(self) -> tuple[str, ...]:
        return ("noop",) + tuple(f"{sign}u{unit}" for unit in range(self.n_units) for sign in "+-")

    @property
    def action_effects(self) -> np.ndarray:
        """``float64 [|A|, d_a]``: row ``a`` is ``u(a)`` (0 for a0, ``+-e_l`` for ``+-u_l``)."""
        effects = np.zeros((self.n_actions, self.n_units))
        for unit in range(self.n_units):
            effects[1 + 2 * unit, unit], effects[2 + 2 * unit, unit] = 1.0, -1.0
        return effects

    @functools.cached_property
    def mixing(self) -> MLPMixing:
        """The observation function ``g = random_mlp_mixing(seed, K, 16, depth=3)``."""
        return random_mlp_mixing(self.seed, self.n_factors, OBS_DIM, depth=MIXING_DEPTH)

    def replace(self, **changes: Any) -> DBNDomain:
        """A copy with some parameters changed (e.g. ``c=0.3``); graphs and weights are kept."""
        for key in ("rho", "c", "b", "sigma"):
            if key in changes:
                changes[key] = checks.non_negative(key, changes[key])
        if changes.get("sigma", self.sigma) <= 0:
            raise ValueError("sigma must be > 0 (the transition density needs noise)")
        return dataclasses.replace(self, **changes)


def _build(name: str, G_z, G_a, seed: int, *, same_sign_unit: int | None = None) -> DBNDomain:
    G_z = np.asarray(G_z, np.int8)
    G_a = np.asarray(G_a, np.int8)
    rng = np.random.default_rng(seed)
    w = rng.choice([-1.0, 1.0], G_z.shape) * rng.uniform(0.7, 1.3, G_z.shape)
    beta = rng.choice([-1.0, 1.0], G_a.shape) * rng.uniform(0.7, 1.3, G_a.shape)
    if same_sign_unit is not None:
        beta[:, same_sign_unit] = np.abs(beta[:, same_sign_unit])
    w = w * (G_z * (1 - np.eye(len(G_z), dtype=np.int8)))
    beta = beta * G_a
    for array in (G_z, G_a, w, beta):
        array.setflags(write=False)
    return DBNDomain(name, G_z, G_a, w, beta, seed=seed)


def _graphs() -> dict[str, DBNDomain]:
    eye = np.eye(K, dtype=np.int8)
    coupled_z = eye.copy()
    coupled_z[1, 0] = coupled_z[3, 2] = 1
    coupled_a = np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    cycle_z = eye.copy()
    cycle_z[1, 0] = cycle_z[0, 1] = cycle_z[3, 2] = 1
    return {
        "diagonal": _build("diagonal", eye, eye, 401),
        "lower_triangular": _build("lower_triangular", eye + np.eye(K, k=-1, dtype=np.int8), eye, 402),
        "coupled_actions": _build("coupled_actions", coupled_z, coupled_a, 403, same_sign_unit=0),
        "dense_dag": _build("dense_dag", np.tril(np.ones((K, K), np.int8)), eye, 404),
        "two_cycle": _build("two_cycle", cycle_z, eye, 405),
    }


DBN_DOMAINS: dict[str, DBNDomain] = _graphs()
DOMAIN_NAMES: tuple[str, ...] = tuple(DBN_DOMAINS)


def get_domain(domain: str | DBNDomain) -> DBNDomain:
    """The :class:`DBNDomain` named ``domain`` (or ``domain`` itself); KeyError if unknown."""
    if isinstance(domain, DBNDomain):
        return domain
    try:
        return DBN_DOMAINS[domain]
    except (KeyError, TypeError):
        raise KeyError(f"unknown toy DBN domain {domain!r}; known domains: "
                       f"{', '.join(DOMAIN_NAMES)}") from None


def _states(d: DBNDomain, s, *, allow_jax: bool = False):
    if allow_jax and isinstance(s, jax.Array):
        xp = jnp
    else:
        s, xp = np.asarray(s), np
    if s.ndim != 2 or s.shape[1] != d.n_factors:
        raise ValueError(f"states must have shape [N, {d.n_factors}]; got {tuple(s.shape)}")
    if np.dtype(s.dtype).kind not in "fiu":
        raise ValueError(f"states must be a real array; got dtype {s.dtype}")
    return s, xp


def _actions(d: DBNDomain, a, n: int) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim == 0:
        a = np.full(n, a)
    if a.shape != (n,):
        raise ValueError(f"actions must be an integer scalar or array [{n}]; got shape {a.shape}")
    return checks.actions(a, d.n_actions)


def mean_next_state(domain: str | DBNDomain, s, a):
    """The mean next state ``m(s, a)`` of the module docstring's equation.

    Args:
        domain: a name in :data:`DOMAIN_NAMES` or a :class:`DBNDomain`.
        s: ``[N, K]`` states (numpy, or a jax array: then the result is a jax array and the
            function can be differentiated with respect to ``s``).
        a: ``int [N]`` actions in ``[0, |A|)`` (or one integer for all rows).

    Returns:
        ``[N, K]`` mean of ``s_{t+1}`` (float64 for numpy input).
    """
    d = get_domain(domain)
    s, xp = _states(d, s, allow_jax=True)
    u = d.action_effects[_actions(d, a, s.shape[0])]
    return d.rho * s + d.c * (xp.sin(s) @ d.w.T) + d.b * (u @ d.beta.T)


def true_cross_hessian(domain: str | DBNDomain, s, a=None) -> np.ndarray:
    """``H[n, i, j] = d^2 log T(s' | s, a) / ds'_i ds_j`` at ``s = s[n]``, in closed form.

    Equal to ``(rho [i = j] + c w_ij cos(s_j)) / sigma^2``: its support is ``G_z``, and it depends
    on neither ``s'`` nor ``a`` (``a`` is only validated when given).

    Returns:
        ``float64 [N, K, K]``.
    """
    d = get_domain(domain)
    s, _ = _states(d, s)
    if a is not None:
        _actions(d, a, s.shape[0])
    jac = d.rho * np.eye(d.n_factors) + d.c * d.w[None] * np.cos(s.astype(np.float64))[:, None, :]
    return jac / d.sigma**2


def true_score_difference(domain: str | DBNDomain, s) -> np.ndarray:
    """``Delta[n, a-1] = grad_{s'} log T(s'|s,a) - grad_{s'} log T(s'|s,a0)`` for ``a = 1..|A|-1``.

    Equal to ``(m(s, a) - m(s, a0)) / sigma^2 = b (beta u(a)) / sigma^2``: for ``a = +-u_l`` its
    support is column ``l`` of ``G_a`` (the same for every ``s`` and ``s'``).

    Returns:
        ``float64 [N, |A| - 1, K]``.
    """
    d = get_domain(domain)
    s, _ = _states(d, s)
    delta = d.b * (d.action_effects[1:] @ d.beta.T) / d.sigma**2
    return np.broadcast_to(delta, (s.shape[0], *delta.shape)).copy()


# -- Gymnasium environments ---------------------------------------------------------------------

_BAR_COLOURS = np.array([[0.90, 0.35, 0.30], [0.30, 0.65, 0.90], [0.40, 0.80, 0.40],
                         [0.95, 0.75, 0.25]], np.float32)


class ToyDBN(BatchEnv):
    """A toy DBN domain as a Gymnasium environment; subclasses fix :attr:`domain_name`.

    Args:
        max_steps: episode length before truncation, default 50.
        render_mode: ``None`` or ``"rgb_array"``.
        rho, c, b, sigma: override the domain's parameters (default: the documented ones).
    """

    domain_name: ClassVar[str] = ""

    def __init_subclass__(cls, **kwargs: Any):
        super().__init_subclass__(**kwargs)
        if cls.domain_name:
            domain = get_domain(cls.domain_name)
            cls.factor_names, cls.action_names = domain.factor_names, domain.action_names

    def __init__(self, *, max_steps: int = 50, render_mode: str | None = None,
                 rho: float | None = None, c: float | None = None, b: float | None = None,
                 sigma: float | None = None):
        self.domain = get_domain(self.domain_name)
        changes = {k: v for k, v in (("rho", rho), ("c", c), ("b", b), ("sigma", sigma)) if v is not None}
        if changes:
            self.domain = self.domain.replace(**changes)
        super().__init__(max_steps=max_steps, render_mode=render_mode)
        # Any finite float32 (the mixed state has no hard bound); finite limits, because
        # Gymnasium's checker warns about infinite ones, and they also reject inf and NaN.
        big = np.finfo(np.float32).max
        self.observation_space = gym.spaces.Box(-big, big, (OBS_DIM,), np.float32)

    def batch_reset(self, rng, n):
        n = checks.positive_int("n", n)
        return {"s": rng.uniform(-START_RANGE, START_RANGE, (n, self.n_factors))}

    def batch_step(self, rng, st, actions):
        m = mean_next_state(self.domain, st["s"], actions)
        s = m + self.domain.sigma * rng.standard_normal(m.shape)
        n = len(s)
        return {"s": s}, np.zeros(n, np.float32), np.zeros(n, bool)

    def batch_factors(self, st: State) -> np.ndarray:
        return st["s"].astype(np.float32)

    def batch_observe(self, rng, st):
        return self.domain.mixing(self.batch_factors(st)).astype(np.float32)

    def picture(self, st):
        height, bar, scale = 96, 16, 12.0  # pixels; 12 px per unit of s, clipped at |s| = 4
        s = np.clip(st["s"][0], -4.0, 4.0)
        image = np.full((height, bar * 2 * self.n_factors, 3), 0.12, np.float32)
        image[height // 2, :] = 0.5
        for i, value in enumerate(s):
            top, bottom = sorted((height // 2, int(round(height // 2 - value * scale))))
            left = bar * (2 * i) + bar // 2
            image[top:bottom + 1, left:left + bar] = _BAR_COLOURS[i % len(_BAR_COLOURS)]
        return np.rint(image * 255).astype(np.uint8)


class DBNDiagonal(ToyDBN):
    """Toy DBN ``diagonal``: ``G_z = I``, ``G_a = I`` (|A| = 9); see :mod:`actlib.envs.toy_dbn`."""

    domain_name = "diagonal"


class DBNLowerTriangular(ToyDBN):
    """Toy DBN ``lower_triangular``: chain ``s0 -> s1 -> s2 -> s3``, ``G_a = I`` (|A| = 9)."""

    domain_name = "lower_triangular"


class DBNCoupledActions(ToyDBN):
    """Toy DBN ``coupled_actions``: unit 0 moves ``s0`` and ``s1`` together; ``s0 -> s1``, ``s2 -> s3`` (|A| = 7)."""

    domain_name = "coupled_actions"


class DBNDenseDAG(ToyDBN):
    """Toy DBN ``dense_dag``: ``G_z`` the full lower triangle, ``G_a = I`` (|A| = 9)."""

    domain_name = "dense_dag"


class DBNTwoCycle(ToyDBN):
    """Toy DBN ``two_cycle``: ``s0 <-> s1`` across time steps and ``s2 -> s3``, ``G_a = I`` (|A| = 9)."""

    domain_name = "two_cycle"


ENV_CLASSES: dict[str, type[ToyDBN]] = {
    f"dbn_{cls.domain_name}": cls
    for cls in (DBNDiagonal, DBNLowerTriangular, DBNCoupledActions, DBNDenseDAG, DBNTwoCycle)
}



# -- The reference generator (opt-in) -------------------------------------------------------------
#
# The five domains rebuilt from the ingredients of Lachapelle et al.'s public generator
# (docs/reference/toy_dbn_reference.md, sections 1.3-1.5). Nothing above changes: the environments
# ``dbn_<name>`` and every stored result keep the current generator.

#: The two generators of the toy domains: ``"current"`` (the environments above) and
#: ``"reference"`` (:data:`REFERENCE_DOMAINS`, :class:`ReferenceToyDBN`).
GENERATORS: tuple[str, ...] = ("current", "reference")

REF_SIGMA = 0.01            # transition noise std (variance 1e-4), reference section 1.3
REF_STEP = 0.5              # residual step size of the temporal mechanism, section 1.3
REF_OBS_NOISE = 0.01        # observation noise std after standardisation, section 1.5
REF_MIXING_DEPTH = 4        # matrices of the mixing MLP, section 1.5
REF_EPISODE_LENGTH = 1      # one transition per i.i.d. start, section 1.3
REF_CALIBRATION = 65_536    # transitions whose pooled observations fix the standardisation


@dataclasses.dataclass(frozen=True, eq=False)
class ReferenceDBNDomain:
    """One toy domain of the reference generator (see :data:`REFERENCE_DOMAINS` for the process).

    Attributes:
        name: a key of :data:`REFERENCE_DOMAINS`.
        G_z: ``int8 [K, K]`` temporal graph (unit diagonal: every factor is in its own sin sum).
        G_a: ``int8 [K, d_a]`` action graph.
        beta: ``float64 [K, d_a]`` action gains (0 off ``G_a``), drawn as in :class:`DBNDomain`.
        seed: the per-domain seed of ``beta``, the mixing and its standardisation.
        step, b, sigma, obs_noise: residual step, action scale, transition and observation noise std.
    """

    name: str
    G_z: np.ndarray
    G_a: np.ndarray
    beta: np.ndarray
    seed: int
    step: float = REF_STEP
    b: float = 0.5
    sigma: float = REF_SIGMA
    obs_noise: float = REF_OBS_NOISE

    # The action layout (no-op, then +-u_l per unit) is the current generator's.
    n_factors = DBNDomain.n_factors
    n_units = DBNDomain.n_units
    n_actions = DBNDomain.n_actions
    factor_names = DBNDomain.factor_names
    action_names = DBNDomain.action_names
    action_effects = DBNDomain.action_effects

    @property
    def frequency(self) -> np.ndarray:
        """``float64 [K]``: ``(i + 3) / pi``, the sin frequency of target factor ``i``."""
        return (np.arange(self.n_factors) + 3.0) / np.pi

    @property
    def phase(self) -> np.ndarray:
        """``float64 [K]``: the phase ``i`` of target factor ``i``."""
        return np.arange(self.n_factors, dtype=np.float64)

    def _argument(self, s):
        """``[N, K_i, K_j]``: ``s_j (i + 3) / pi + i``."""
        return s[:, None, :] * self.frequency[None, :, None] + self.phase[None, :, None]

    def mean_next_state(self, s, a):
        """``m_i(s, a) = s_i + step sum_j G_z[i,j] sin(s_j (i+3)/pi + i) + b sum_l beta_il u_l(a)``.

        Args:
            s: ``[N, K]`` states (numpy, or a jax array: then the result is one too, differentiable).
            a: ``int [N]`` actions in ``[0, |A|)`` (or one integer for all rows).

        Returns:
            ``[N, K]``.
        """
        s, xp = _states(self, s, allow_jax=True)
        u = self.action_effects[_actions(self, a, s.shape[0])]
        drift = (xp.sin(self._argument(s)) * self.G_z[None]).sum(-1)
        return s + self.step * drift + self.b * (u @ self.beta.T)

    def true_cross_hessian(self, s) -> np.ndarray:
        """``float64 [N, K, K]``: ``d^2 log T / ds'_i ds_j = (dm_i/ds_j) / sigma^2`` with
        ``dm_i/ds_j = [i = j] + step G_z[i,j] (i+3)/pi cos(s_j (i+3)/pi + i)`` (support ``G_z``)."""
        s, _ = _states(self, s)
        slope = self.G_z[None] * self.frequency[None, :, None] * np.cos(self._argument(s.astype(np.float64)))
        return (np.eye(self.n_factors)[None] + self.step * slope) / self.sigma**2

    def true_score_difference(self, s) -> np.ndarray:
        """``float64 [N, |A| - 1, K]``: ``b (beta u(a)) / sigma^2`` for ``a = 1..|A|-1``, as in
        :func:`true_score_difference` (the action mechanism is the current generator's)."""
        s, _ = _states(self, s)
        delta = self.b * (self.action_effects[1:] @ self.beta.T) / self.sigma**2
        return np.broadcast_to(delta, (s.shape[0], *delta.shape)).copy()

    @functools.cached_property
    def mixing(self) -> MLPMixing:
        """``random_mlp_mixing(seed, K, 16, depth=4)``: four orthonormal layers, three leaky ReLUs."""
        return random_mlp_mixing(self.seed, self.n_factors, OBS_DIM, depth=REF_MIXING_DEPTH)

    @functools.cached_property
    def standardisation(self) -> tuple[np.ndarray, np.ndarray]:
        """``(mean, std)``, ``float64 [16]`` each: per-feature statistics of the noise-free mixed
        observations, pooled over ``s`` and ``s'`` of :data:`REF_CALIBRATION` transitions
        (i.i.d. ``N(0, I)`` starts, uniform actions, one step) drawn with the domain's seed.

        The reference standardises with its dataset's own statistics; fixed statistics keep the
        observation function the same for every dataset drawn from the domain.
        """
        rng = np.random.default_rng(self.seed)
        s = rng.standard_normal((REF_CALIBRATION, self.n_factors))
        a = rng.integers(0, self.n_actions, REF_CALIBRATION)
        s_next = self.mean_next_state(s, a) + self.sigma * rng.standard_normal(s.shape)
        x = self.mixing(np.concatenate([s, s_next]))
        return x.mean(0), x.std(0)

    def observe_clean(self, s) -> np.ndarray:
        """``float64 [N, 16]``: the standardised mixing ``(g(s) - mean) / std`` (no noise), a bijection
        onto its image (:meth:`invert`)."""
        s, _ = _states(self, s)
        mean, std = self.standardisation
        return (self.mixing(s.astype(np.float64)) - mean) / std

    def invert(self, x) -> np.ndarray:
        """``float64 [N, K]``: ``s`` from noise-free observations ``x = observe_clean(s)``."""
        mean, std = self.standardisation
        return self.mixing.invert(np.asarray(x, np.float64) * std + mean)

    def replace(self, **changes: Any) -> ReferenceDBNDomain:
        """A copy with some of ``step``, ``b``, ``sigma``, ``obs_noise`` changed; graphs and gains kept."""
        unknown = sorted(set(changes) - {"step", "b", "sigma", "obs_noise"})
        if unknown:
            raise TypeError(f"ReferenceDBNDomain.replace got unknown parameters {unknown}; "
                            "expected step, b, sigma or obs_noise")
        changes = {key: checks.non_negative(key, value) for key, value in changes.items()}
        if changes.get("sigma", self.sigma) <= 0:
            raise ValueError("sigma must be > 0 (the transition density needs noise)")
        return dataclasses.replace(self, **changes)


def _reference_graphs() -> dict[str, ReferenceDBNDomain]:
    eye = np.eye(K, dtype=np.int8)
    tril = np.tril(np.ones((K, K), np.int8))
    pairs = np.kron(np.eye(K // 2, dtype=np.int8), np.ones((2, 2), np.int8))
    coupled_z = eye.copy()
    coupled_z[1, 0] = coupled_z[3, 2] = 1
    coupled_a = np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    graphs = {  # name: (G_z, G_a, same-sign unit); seeds and gains as in the current generator
        "diagonal": (eye, eye, None),
        "lower_triangular": (tril, eye, None),
        "coupled_actions": (coupled_z, coupled_a, 0),
        "dense_dag": (tril.T.copy(), eye, None),
        "two_cycle": (pairs, eye, None),
    }
    domains = {}
    for name, (G_z, G_a, same_sign) in graphs.items():
        current = _build(name, G_z, G_a, DBN_DOMAINS[name].seed, same_sign_unit=same_sign)
        G = np.array(G_z, np.int8)
        G.setflags(write=False)
        domains[name] = ReferenceDBNDomain(name, G, current.G_a, current.beta, current.seed)
    return domains


#: The five domains of the reference generator, by the names of :data:`DBN_DOMAINS`.
#:
#: Process (Lachapelle et al.'s temporal family, docs/reference/toy_dbn_reference.md §1.3-1.5):
#: ``s ~ N(0, I_K)`` i.i.d. for every transition (episodes of :data:`REF_EPISODE_LENGTH` = 1 step),
#: ``s' = s + 0.5 sum_j G_z[i,j] sin(s_j (i+3)/pi + i) + b beta u(a) + 0.01 eps``
#: (persistence 1, unit weights, the target index sets frequency and phase), and
#: ``x = (g(s) - mean) / std + 0.01 eps_x`` with ``g`` a four-layer orthonormal leaky-ReLU MLP
#: ``4 -> 16`` and per-feature standardisation (:attr:`ReferenceDBNDomain.standardisation`).
#: What is kept from the thesis and the current generator, because the reference has no such
#: setting: discrete actions with a no-op and ``+-`` per unit, each unit shifting the factors of its
#: ``G_a`` column by ``b beta_il`` (``b = 0.5``, the same gains and seeds 401-405), ``K = 4`` and 16
#: observed features. Graphs:
#:
#: * ``diagonal``: ``G_z = I`` (each factor only in its own sin term), ``G_a = I``;
#: * ``lower_triangular``: ``G_z = tril(ones)``, the reference's default temporal graph;
#: * ``dense_dag``: the densest DAG on four factors is ``tril(ones)`` up to an order of the factors,
#:   so it coincides with ``lower_triangular``; our choice is the reversed order ``triu(ones)``
#:   (every later factor is a parent of every earlier one). The two domains are the same shape,
#:   relabelled, with their own gains and mixing;
#: * ``two_cycle``: the reference's ``graph_temporal_3_easy`` at K = 4: both pairs
#:   ``(s0, s1)`` and ``(s2, s3)`` are mutual 2-cycles;
#: * ``coupled_actions``: action unit 0 moves ``s0`` and ``s1`` together (the pair pattern of
#:   ``graph_action_3_easy``), units 1 and 2 move ``s2`` and ``s3``; ``G_z`` = ``I`` +
#:   ``s0 -> s1`` + ``s2 -> s3`` as in the current generator (the reference never combines actions
#:   and time, and the thesis breaks the tie with a temporal edge).
REFERENCE_DOMAINS: dict[str, ReferenceDBNDomain] = _reference_graphs()


def get_reference_domain(domain: str | ReferenceDBNDomain) -> ReferenceDBNDomain:
    """The :class:`ReferenceDBNDomain` named ``domain`` (or ``dbn_<domain>``); KeyError naming the
    argument if unknown."""
    if isinstance(domain, ReferenceDBNDomain):
        return domain
    key = domain.removeprefix("dbn_") if isinstance(domain, str) else domain
    try:
        return REFERENCE_DOMAINS[key]
    except (KeyError, TypeError):
        raise KeyError(f"domain: unknown toy DBN domain {domain!r}; known domains: "
                       f"{', '.join(REFERENCE_DOMAINS)}") from None


class ReferenceToyDBN(ToyDBN):
    """A domain of the reference generator as a Gymnasium environment (:data:`REFERENCE_DOMAINS`).

    Args:
        domain: a name of :data:`REFERENCE_DOMAINS` (``"diagonal"`` or ``"dbn_diagonal"``) or a
            :class:`ReferenceDBNDomain`.
        max_steps: episode length, default :data:`REF_EPISODE_LENGTH` = 1 (the reference's single
            transitions). Longer episodes are allowed but with persistence 1 the state drifts away
            from ``N(0, I)`` and the factors become dependent.
        render_mode: ``None`` or ``"rgb_array"``.
        step, b, sigma, obs_noise: override the domain's parameters.
    """

    def __init__(self, domain: str | ReferenceDBNDomain, *, max_steps: int = REF_EPISODE_LENGTH,
                 render_mode: str | None = None, step: float | None = None, b: float | None = None,
                 sigma: float | None = None, obs_noise: float | None = None):
        self.domain = get_reference_domain(domain)
        changes = {k: v for k, v in (("step", step), ("b", b), ("sigma", sigma), ("obs_noise", obs_noise))
                   if v is not None}
        if changes:
            self.domain = self.domain.replace(**changes)
        self.factor_names, self.action_names = self.domain.factor_names, self.domain.action_names
        BatchEnv.__init__(self, max_steps=checks.positive_int("max_steps", max_steps), render_mode=render_mode)
        big = np.finfo(np.float32).max
        self.observation_space = gym.spaces.Box(-big, big, (OBS_DIM,), np.float32)

    def batch_reset(self, rng, n):
        return {"s": rng.standard_normal((checks.positive_int("n", n), self.n_factors))}

    def batch_step(self, rng, st, actions):
        m = self.domain.mean_next_state(st["s"], actions)
        s = m + self.domain.sigma * rng.standard_normal(m.shape)
        n = len(s)
        return {"s": s}, np.zeros(n, np.float32), np.zeros(n, bool)

    def batch_observe(self, rng, st):
        x = self.domain.observe_clean(st["s"])
        return (x + self.domain.obs_noise * rng.standard_normal(x.shape)).astype(np.float32)


def check_generator(generator: str) -> str:
    """``generator`` if it is one of :data:`GENERATORS`; ValueError naming the argument otherwise."""
    if generator not in GENERATORS:
        raise ValueError(f"generator must be one of {GENERATORS}; got {generator!r}")
    return generator
