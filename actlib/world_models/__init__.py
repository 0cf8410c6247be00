"""Latent world models, DBN structure learning and shooting planners (thesis §3.4, Figure 3.5).

§3.4 measures how useful a frozen representation ``z`` is for decision making by training
predictive models on top of it and planning with them. This module holds the pieces, each a pure
function of arrays (JAX), independent of any environment:

* **Gaussian transition models** ``p(z' | z, a) = N(mu(z, a), diag sigma^2(z, a))`` trained by the
  Gaussian negative log-likelihood (:func:`gaussian_nll`; by default its beta-NLL weighting,
  Seitzer et al. 2022, see :class:`WorldModelConfig`) with :func:`actlib.train.fit`:

  - ``"vanilla"``: one MLP maps ``[z, onehot(a)]`` to the mean and log-std of all of ``z'``;
  - ``"factored"``: one small MLP per factor ``k`` sees only the parents of ``k`` under a DBN mask
    ``M in {0, 1}^{K x (K + 1)}`` over ``[z^1..z^K, a]`` (a masked input layer; the mask row is
    also an input, a constant bias once the mask is fixed). All ``K`` heads are evaluated at once
    (stacked weights, one ``einsum`` per layer).

  Both predict the change of the *standardised* latent (``z`` minus its training mean, over its
  training std); the factored head ``k`` adds the residual ``z^k`` only when ``M[k, k] = 1``, so a
  masked input never reaches a head, not even through the skip connection.
* a **Bernoulli reward/success model** ``p(r = 1 | z, a)`` (a logistic MLP, rewards in [0, 1]).
* **Structure learning**, :func:`learn_structure`: ENCO (Lippe et al. 2022) specialised to a DBN;
  see that function for what is kept and what is simplified.
* **Open-loop NMSE over the horizon** (Figure 3.5b), :func:`nmse_over_horizon`.
* **Planners** (Figure 3.5a): random shooting (:func:`random_shooting`, Rao 2009; Nagabandi et
  al. 2018) and the cross-entropy method over categorical action sequences (:func:`cem`), both
  scoring sequences by :func:`rollout_returns` in any model ``step_fn(z, a) -> (z', r, done)``.
  Replanning at every step (MPC) is the caller's loop (:mod:`actlib.experiments.planning`).

Shapes: ``z: float [N, K]`` (``K`` latent dimensions; each one is a "factor" of the DBN),
``a: int [N]`` in ``[0, |A|)``, masks ``[K, K + 1]`` whose last column is the action.

The package, one job per module: _validation (argument checks), transition (the Gaussian models
and their loss), model (fitting, prediction, step function), structure (ENCO), rollouts (NMSE
over the horizon), planners (random shooting, CEM); every public name is importable from here.
"""

from __future__ import annotations

from actlib.world_models.model import (
    WorldModel,
    fit_reward,
    fit_transition,
    fit_world_model,
    model_step,
    predict,
    reward_prob,
)
from actlib.world_models.planners import cem, random_shooting, rollout_returns
from actlib.world_models.rollouts import nmse_over_horizon, rollout_means
from actlib.world_models.structure import StructureResult, learn_structure
from actlib.world_models.transition import (
    VARIANTS,
    WorldModelConfig,
    apply_transition,
    gaussian_nll,
    init_transition,
    transition_loss,
)

__all__ = [
    "VARIANTS", "WorldModelConfig", "WorldModel", "StructureResult", "gaussian_nll",
    "init_transition", "apply_transition", "transition_loss", "fit_transition", "fit_reward",
    "fit_world_model", "learn_structure", "predict", "reward_prob", "model_step",
    "rollout_means", "nmse_over_horizon", "rollout_returns", "random_shooting", "cem",
]
