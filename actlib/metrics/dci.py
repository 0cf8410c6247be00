"""Modularity and compactness of an importance matrix ``I [K_z, K_s]`` (Table 3.1, "M" and "C").

* :func:`modularity` -- Ridgeway & Mozer (2018): how much each latent concentrates on one factor;
* :func:`compactness` -- DCI *completeness* of Eastwood & Williams (2018): how much each factor
  is captured by one latent (base-``K_z`` entropy of the column shares, factor-weighted).
"""

from __future__ import annotations

import numpy as np

from actlib import checks

__all__ = ["modularity", "compactness"]


def modularity(importance) -> float:
    r"""Modularity of Ridgeway & Mozer (2018), reported in Table 3.1 ("M").

    For a non-negative importance matrix ``I [K_z, K_s]`` (e.g. the R² matrix; R&M use mutual
    information), per latent ``i`` with :math:`\theta_i = \max_j I_{ij}` and the template
    :math:`t_{ij} = 1` at the argmax ``j`` (0 elsewhere):

    .. math::
        \delta_i = \frac{\sum_j (I_{ij} - \theta_i t_{ij})^2}{\theta_i^2 (K_s - 1)}, \qquad
        m_i = 1 - \delta_i .

    So a latent informative about one factor only scores 1, one equally informative about all
    factors scores 0.  The result is the unweighted mean over latents, as in
    ``disentanglement_lib``; a latent whose row is all zero scores 0 there (so dead latents lower
    the score), and with ``K_s = 1`` every informative latent scores 1.

    Args:
        importance: non-negative finite ``[K_z, K_s]`` matrix.

    Returns:
        modularity in [0, 1].
    """
    m = checks.matrix("importance", importance, nonneg=True)
    ks = m.shape[1]
    theta = m.max(1)
    live = theta > 0
    scores = np.zeros(m.shape[0])
    if ks == 1:
        scores[live] = 1.0
        return float(scores.mean())
    # divide each row by theta first: delta_i = sum_j (I_ij / theta_i - t_ij)^2 / (K_s - 1),
    # algebraically the same and safe from under/overflow of theta_i^2
    rel = m[live] / theta[live, None]
    template = np.zeros_like(rel)
    template[np.arange(rel.shape[0]), rel.argmax(1)] = 1.0
    scores[live] = 1.0 - ((rel - template) ** 2).sum(1) / (ks - 1)
    return float(scores.mean())


def compactness(importance) -> float:
    r"""Compactness, i.e. DCI *completeness* of Eastwood & Williams (2018), Table 3.1 ("C").

    For a non-negative importance matrix ``I [K_z, K_s]``, per factor ``j``:

    .. math::
        p_{ij} = \frac{I_{ij}}{\sum_{i'} I_{i'j}}, \qquad
        C_j = 1 - H_{K_z}(p_{\cdot j}) = 1 + \sum_i p_{ij} \log_{K_z} p_{ij},

    (entropy in base ``K_z``, so ``C_j = 1`` when one latent captures the factor and 0 when all
    latents share it equally), aggregated with the factor weights
    :math:`\rho_j = \sum_i I_{ij} / \sum_{ij} I_{ij}` (as ``disentanglement_lib``'s
    ``dci.completeness``): :math:`C = \sum_j \rho_j C_j`.  A factor with an all-zero column has
    weight 0; an all-zero matrix gives 0 (nothing is captured); with ``K_z = 1`` every
    captured factor has ``C_j = 1``.

    Args:
        importance: non-negative finite ``[K_z, K_s]`` matrix.

    Returns:
        compactness in [0, 1].
    """
    m = checks.matrix("importance", importance, nonneg=True)
    with np.errstate(over="ignore"):
        total = m.sum()
    if not np.isfinite(total):  # entries near 1e308: C is scale-invariant, so rescale first
        m = m / m.max()
        total = m.sum()
    if total == 0:
        return 0.0
    colsum = m.sum(0)
    rho = colsum / total
    if m.shape[0] == 1:
        return float(rho[colsum > 0].sum())
    p = np.divide(m, colsum, out=np.zeros_like(m), where=colsum > 0)
    plogp = np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)
    c = 1.0 + plogp.sum(0) / np.log(m.shape[0])
    return float(np.sum(rho * c))
