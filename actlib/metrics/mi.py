"""The k-NN mutual information matrix of Chapter 5 (§5.4.1, Figure 5.2).

:func:`mi_matrix` -- ``MI [K_s, K_z]``, the Kraskov-Stögbauer-Grassberger estimate (scikit-learn's
``mutual_info_regression``) of ``I(s_j; z_i)`` in nats between every ground feature and latent.
"""

from __future__ import annotations

import numpy as np

from actlib import checks

__all__ = ["mi_matrix"]


def mi_matrix(s, z, *, n_neighbors: int = 3, seed: int = 0) -> np.ndarray:
    """k-NN mutual information between every ground feature and every latent (§5.4.1, Fig. 5.2).

    ``MI[j, i]`` estimates :math:`I(s_j; z_i)` in nats with the Kraskov-Stögbauer-Grassberger
    estimator of ``sklearn.feature_selection.mutual_info_regression`` (as the thesis, which cites
    Kozachenko & Leonenko 1987 and scikit-learn).  One call per ground feature estimates it
    against all latents at once; scikit-learn scales each variable to unit variance and adds
    ``1e-10``-scale noise (seeded by ``random_state=seed``) to break ties, so the result is
    deterministic.  Estimates are clipped at 0 by scikit-learn, and a constant column (feature or
    latent) carries no information: its MI is 0.

    Args:
        s: ground features ``[N, K_s]``.
        z: latents ``[N, K_z]``.
        n_neighbors: ``k`` of the estimator (scikit-learn's default 3).
        seed: ``random_state`` for the tie-breaking noise.

    Returns:
        ``float64`` array ``[K_s, K_z]`` (note the order: rows are ground features).

    Raises:
        ValueError: ``s`` / ``z`` not finite ``[N, K]`` samples of one ``N``, ``n_neighbors`` not a
            positive integer below ``N``, or ``seed`` negative or above ``2**32 - 1``.
        TypeError: ``seed`` not an integer.
    """
    from sklearn.feature_selection import mutual_info_regression

    s2, _ = checks.samples("s", s, allow_blocks=False)
    z2, _ = checks.samples("z", z, allow_blocks=False)
    n = checks.same_n(s=s2, z=z2)
    checks.positive_int("n_neighbors", n_neighbors)
    seed = checks.seed("seed", seed, maximum=2**32 - 1)  # scikit-learn's random_state range
    if n <= n_neighbors:
        raise ValueError(f"need more samples than n_neighbors={n_neighbors}; got N={n}")
    out = np.empty((s2.shape[1], z2.shape[1]))
    for j in range(s2.shape[1]):
        out[j] = mutual_info_regression(
            z2,
            s2[:, j],
            discrete_features=False,
            n_neighbors=int(n_neighbors),
            random_state=seed,
        )
    return out
