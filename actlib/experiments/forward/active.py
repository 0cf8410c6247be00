"""Structure discovery as intrinsic motivation (thesis §7.1.1, §7.1.5): a sketch.

An agent lives in a linear-Gaussian DBN (:mod:`actlib.experiments.forward.bayes_dbn`) and keeps
the exact posterior over its graph. At every step it may do nothing (the no-op ``a0``) or
*clamp* one factor ``j`` to ``+v`` or ``-v`` before the transition happens (``2K + 1`` actions,
a do-intervention on ``s^j_t``); the transition ``x -> s'`` with ``x`` the clamped state is then
added to the posterior and the process continues from ``s'``. Three agents:

* ``"active"``: picks the action whose start state maximises the (approximate) expected
  information about the graph, :meth:`EdgePosterior.info_gain`: curiosity about *structure*,
  not about prediction error;
* ``"random"``: uniform over the ``2K + 1`` actions;
* ``"passive"``: always the no-op (observational data).

After every transition the estimated graph (posterior edge probability > 0.5) is compared with
the true one by the structural Hamming distance.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from actlib import checks
from actlib.experiments.forward.bayes_dbn import EdgePosterior, LinearDBN, random_linear_dbn, shd

__all__ = ["AGENTS", "ActiveConfig", "candidate_starts", "run_agent", "run_active"]

AGENTS: tuple[str, ...] = ("active", "random", "passive")


@dataclasses.dataclass(frozen=True)
class ActiveConfig:
    """Settings of the active-discovery sketch.

    Attributes:
        n_factors, n_edges, weight_range, sigma: the random DBN (:func:`random_linear_dbn`),
            one per seed.
        clamp: the value ``v`` an intervention clamps a factor to.
        steps: transitions per run.
        edge_prior, tau: the posterior's prior (:class:`EdgePosterior`).
    """

    n_factors: int = 6
    n_edges: int = 6
    weight_range: tuple[float, float] = (0.3, 0.6)
    sigma: float = 0.5
    clamp: float = 2.0
    steps: int = 150
    edge_prior: float = 0.3
    tau: float = 1.0

    def __post_init__(self):
        checks.fields(self)
        if not self.steps >= 1:
            raise ValueError(f"steps must be >= 1; got {self.steps}")
        if not self.clamp > 0:
            raise ValueError(f"clamp must be > 0; got {self.clamp}")


def candidate_starts(s, clamp: float) -> np.ndarray:
    """``float [2K + 1, K]``: the start state after each action (row 0 the no-op, then
    ``+v`` and ``-v`` clamps of factor 0, 1, ...)."""
    s = np.asarray(s, np.float64)
    k = s.shape[-1]
    out = np.repeat(s[None], 2 * k + 1, axis=0)
    for j in range(k):
        out[1 + 2 * j, j], out[2 + 2 * j, j] = clamp, -clamp
    return out


def run_agent(agent: str, dbn: LinearDBN, config: ActiveConfig, seed: int) -> np.ndarray:
    """Run one agent for ``config.steps`` transitions; returns ``int [steps + 1]`` SHD after
    0, 1, ... transitions."""
    if agent not in AGENTS:
        raise ValueError(f"unknown agent {agent!r}; expected one of {AGENTS}")
    rng = np.random.default_rng(seed)
    post = EdgePosterior(dbn.n_factors, sigma=dbn.sigma, tau=config.tau, edge_prior=config.edge_prior)
    s = rng.standard_normal(dbn.n_factors)
    errors = [shd(post.graph(), dbn.graph)]
    for _ in range(config.steps):
        starts = candidate_starts(s, config.clamp)
        if agent == "active":
            gain = post.info_gain(starts)
            best = np.flatnonzero(gain >= gain.max() - 1e-12)
            choice = int(rng.choice(best))
        elif agent == "random":
            choice = int(rng.integers(len(starts)))
        else:
            choice = 0
        x = starts[choice]
        s = dbn.step(x, rng)
        post.update(x, s)
        errors.append(shd(post.graph(), dbn.graph))
    return np.asarray(errors)


def _first_zero_for_good(curve: np.ndarray) -> float:
    """Transitions after which the SHD is 0 until the end (NaN if it never settles at 0)."""
    bad = np.flatnonzero(curve != 0)
    if len(bad) == 0:
        return 0.0
    return float(bad[-1] + 1) if bad[-1] + 1 < len(curve) else float("nan")


def run_active(config: ActiveConfig = ActiveConfig(), seeds=(0, 1, 2, 3, 4, 5, 6, 7)) -> dict[str, Any]:
    """Every agent on one random DBN per seed (the same DBN and start for the three agents).

    Returns:
        a dict with ``"shd"``: ``{agent: int [S, steps + 1]}``, ``"identified_at"``:
        ``{agent: float [S]}`` (transitions until the SHD is 0 for good, NaN if never), and
        ``"timing_s"``.
    """
    start = time.perf_counter()
    curves = {agent: [] for agent in AGENTS}
    for seed in seeds:
        dbn = random_linear_dbn(1000 + int(seed), config.n_factors, config.n_edges,
                                weight_range=config.weight_range, sigma=config.sigma)
        for agent in AGENTS:
            curves[agent].append(run_agent(agent, dbn, config, int(seed)))
    shd_curves = {a: np.stack(c) for a, c in curves.items()}
    identified = {a: np.array([_first_zero_for_good(c) for c in v]) for a, v in shd_curves.items()}
    return {"shd": shd_curves, "identified_at": identified,
            "timing_s": {"total": time.perf_counter() - start}}
