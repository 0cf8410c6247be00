"""The G-sparsity game (Def. 4.4.1, Thm. 4.4.2, Appendix A), checked exhaustively on small K.

Everything here lives on supports (Remark A.1.9): a pattern ``C`` is a ``K x K`` matrix read as
``C_ji != 0``; ``G in {0,1}^{K x d}`` is the ground-truth sparsity pattern, row ``G_i`` the parents
(and actions) of factor ``i``. Row ``j`` of the learned graph must contain the union of the rows
``G_i`` that ``C`` mixes into latent ``j`` (Prop. A.1.5), so player ``j``'s smallest achievable
loss is the *row floor* ``M_j(C) = |U_{i: C_ji != 0} G_i|`` (Def. A.1.6, Lemmas A.1.7-A.1.8).

The game is played over binary patterns with non-zero diagonal (the alignment permutation ``P``
of Lemma A.1.2 already applied), exactly as Step 2 of the proof reduces it; every such pattern is
realisable by an invertible matrix (a dominant diagonal), so all ``2^(K(K-1))`` are feasible.
Player ``j``'s loss is ``M_j(C)``; the Pareto set is taken over the loss vectors ``M(C) in N^K``
indexed by player, without permuting players. ``permutations=True`` in :func:`check_theorem`
drops the alignment: it enumerates every structurally invertible pattern ``J`` (one containing a
permutation's support), gives player ``j`` the loss ``|U_{i: J_ji != 0} G_i|`` (Lemma A.1.3 needs
no alignment) and calls ``J`` preserving when *some* alignment ``sigma`` (``J_{j, sigma(j)} != 0``)
makes every ``G_i`` with ``J_ji != 0`` a subset of ``G_{sigma(j)}``.

What the exhaustive checks find (``tests/test_theory.py``): for every ``G`` tried (all ``G`` with
``K <= 3``, random ``G`` with ``K = 4``, ``G`` with identical or empty rows) the Pareto set equals
the G-preserving set and the front is flat, with and without permutations; the composite game
of Remark 4.4.4 has the Pareto set "G^a- and G^z- and (G^z)^T-preserving". Note why: the identity
pattern attains every floor ``|G_j|`` at once, so the front is the single componentwise-minimal
vector and the theorem's combinatorial core cannot fail. Its real content is the support
inclusion (Lemma A.1.3, from Lachapelle et al.) and realisability (Assumption A.1.1), which a
finite enumeration cannot test.
"""

from __future__ import annotations

from itertools import permutations as _iter_permutations
from typing import NamedTuple

import numpy as np

from actlib import checks
from actlib.theory.rotation import pareto_mask

__all__ = [
    "EntryClasses",
    "LearnedGraphGame",
    "ParetoPatterns",
    "check_theorem",
    "composite_game",
    "enumerate_invertible_patterns",
    "enumerate_patterns",
    "is_G_preserving",
    "learned_graph_game",
    "pareto_patterns",
    "preserving_entries",
    "row_floors",
    "row_local_fix",
    "two_sided_support",
]

_MAX_K = 5
_MAX_K_PERMUTED = 4
_MAX_GRAPH_BITS = 12  # learned_graph_game enumerates 2^(K d) learned graphs


# ----------------------------------------------------------------------------- input checks
def _as_binary(G, name: str = "G") -> np.ndarray:
    """``G`` as a bool ``[K, d]`` array; ValueError unless it is 2-D with entries in {0, 1}."""
    try:
        a = np.asarray(G, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a binary [K, d] array, got {type(G).__name__}") from exc
    if a.ndim != 2 or a.shape[0] == 0:
        raise ValueError(f"{name} must be a binary [K, d] array with K >= 1, got shape {a.shape}")
    if not np.all((a == 0) | (a == 1)):
        raise ValueError(f"{name} must contain only 0/1 entries (no NaN), got {a!r}")
    return a.astype(bool)


def _as_support(
    C, K: int, name: str = "C", *, batch: bool = False, diag: bool = True
) -> np.ndarray:
    """Support ``C != 0`` as bool ``[K, K]`` (or ``[..., K, K]`` when ``batch``)."""
    try:
        a = np.asarray(C, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric [K, K] array, got {type(C).__name__}") from exc
    if (a.ndim < 2 if batch else a.ndim != 2) or a.shape[-2:] != (K, K):
        want = "[..., K, K]" if batch else "[K, K]"
        raise ValueError(f"{name} must have shape {want} with K = {K} (rows of G), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite (no NaN/inf), got {a!r}")
    S = a != 0
    if diag and not np.all(np.diagonal(S, axis1=-2, axis2=-1)):
        raise ValueError(f"{name} must have a non-zero diagonal (Def. A.1.6), got {a!r}")
    return S


def _subset_matrix(G: np.ndarray) -> np.ndarray:
    """``S[j, i] = (G_i subset of G_j)`` as bool ``[K, K]``."""
    return np.all(~G[None, :, :] | G[:, None, :], axis=-1)


def _floors(S: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Row floors of supports ``S [n, K, K]`` under ``G [K, d]``: int ``[n, K]``."""
    if G.shape[1] == 0:
        return np.zeros(S.shape[:-1], dtype=np.int64)
    union = (S.astype(np.int32) @ G.astype(np.int32)) > 0  # [n, K, d]
    return union.sum(axis=-1).astype(np.int64)


def _preserving_batch(S: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Def. A.1.11 on supports ``[n, K, K]``: bool ``[n]``."""
    ok = ~S | _subset_matrix(G)[None]
    return np.all(ok, axis=(-2, -1))


# ----------------------------------------------------------------------------- definitions
def row_floors(C, G) -> np.ndarray:
    """Row floors of Def. A.1.6 (Eq. A.4): ``M_j(C) = |U_{i: C_ji != 0} G_i,.|``.

    Args:
        C: ``[K, K]`` (or a batch ``[..., K, K]``) with non-zero diagonal; only its support counts.
        G: ``[K, d]`` binary ground-truth pattern.

    Returns:
        int ``[K]`` (or ``[..., K]``), each ``>= |G_j|``.
    """
    G = _as_binary(G)
    S = _as_support(C, G.shape[0], batch=True)
    return _floors(S.reshape(-1, *S.shape[-2:]), G).reshape(S.shape[:-1])


def is_G_preserving(C, G) -> bool | np.ndarray:
    """Def. A.1.11: ``C_ji != 0 => G_i subset of G_j`` for all ``i != j``.

    Args:
        C: ``[K, K]`` (or ``[..., K, K]``) with non-zero diagonal.
        G: ``[K, d]`` binary.

    Returns:
        bool (or bool ``[...]`` for a batch).
    """
    G = _as_binary(G)
    S = _as_support(C, G.shape[0], batch=True)
    out = _preserving_batch(S.reshape(-1, *S.shape[-2:]), G).reshape(S.shape[:-2])
    return bool(out) if out.ndim == 0 else out


class EntryClasses(NamedTuple):
    """Def. A.1.10 classification of the off-diagonal non-zeros of ``C``; each bool ``[K, K]``.

    ``preserving[j, i]``: ``C_ji != 0``, ``i != j`` and ``G_i subset of G_j`` (harmless).
    ``non_preserving[j, i]``: ``C_ji != 0``, ``i != j`` and ``G_i`` not a subset of ``G_j``.
    Diagonal and zero entries are False in both.
    """

    preserving: np.ndarray
    non_preserving: np.ndarray


def preserving_entries(C, G) -> EntryClasses:
    """Classify the off-diagonal non-zeros of ``C`` as G-preserving or not (Def. A.1.10).

    Args:
        C: ``[K, K]`` with non-zero diagonal.
        G: ``[K, d]`` binary.

    Returns:
        :class:`EntryClasses` of two bool ``[K, K]`` masks.
    """
    G = _as_binary(G)
    S = _as_support(C, G.shape[0])
    off = S & ~np.eye(G.shape[0], dtype=bool)
    sub = _subset_matrix(G)
    return EntryClasses(preserving=off & sub, non_preserving=off & ~sub)


def row_local_fix(C, G, j: int | None = None) -> np.ndarray:
    """The row-local modification of Prop. A.1.13(ii): zero the non-preserving entries of row ``j``.

    If row ``j`` has a non-preserving entry, the result has ``M_j`` strictly smaller and every
    other row floor unchanged (Eqs. A.5-A.6). Without non-preserving entries in row ``j`` (or, for
    ``j=None``, in ``C`` at all) ``C`` is returned unchanged (as a copy).

    Args:
        C: ``[K, K]`` with non-zero diagonal (values are kept, only entries are zeroed).
        G: ``[K, d]`` binary.
        j: row to fix; ``None`` picks the first row holding a non-preserving entry.

    Returns:
        float64 ``[K, K]``.
    """
    cls = preserving_entries(C, G)
    C = np.array(C, dtype=np.float64)
    K = C.shape[0]
    if j is None:
        rows = np.flatnonzero(cls.non_preserving.any(axis=1))
        if rows.size == 0:
            return C
        j = int(rows[0])
    j = checks.index("j", j, K, note="or None: the first non-preserving row")
    C[j, cls.non_preserving[j]] = 0.0
    return C


# ----------------------------------------------------------------------------- enumeration
def _check_K(K, limit: int) -> int:
    return checks.integer("K", K, minimum=1, maximum=limit, note="for exhaustive enumeration")


def enumerate_patterns(K: int) -> np.ndarray:
    """All binary ``K x K`` patterns with non-zero diagonal: the strategy set of Step 2.

    Args:
        K: number of factors, ``1 <= K <= 5`` (``2^20`` patterns at ``K = 5``).

    Returns:
        bool ``[2^(K(K-1)), K, K]``; pattern ``n``'s off-diagonal entries (row-major) are the
        bits of ``n``, so pattern 0 is the identity.
    """
    K = _check_K(K, _MAX_K)
    m = K * (K - 1)
    codes = np.arange(2**m, dtype=np.int64)
    bits = ((codes[:, None] >> np.arange(m)) & 1).astype(bool)  # [n, m]
    out = np.zeros((2**m, K, K), dtype=bool)
    rows, cols = np.nonzero(~np.eye(K, dtype=bool))
    out[:, rows, cols] = bits
    out[:, np.arange(K), np.arange(K)] = True
    return out


def _all_permutations(K: int) -> np.ndarray:
    return np.array(list(_iter_permutations(range(K))), dtype=np.int64).reshape(-1, K)


def enumerate_invertible_patterns(K: int) -> np.ndarray:
    """All structurally invertible binary ``K x K`` patterns (no alignment applied).

    A pattern is structurally invertible iff it contains the support of a permutation matrix
    (then generic values make it invertible; otherwise every realisation is singular).

    Args:
        K: ``1 <= K <= 4`` (``2^16`` candidates at ``K = 4``).

    Returns:
        bool ``[n, K, K]``.
    """
    K = _check_K(K, _MAX_K_PERMUTED)
    codes = np.arange(2 ** (K * K), dtype=np.int64)
    allp = ((codes[:, None] >> np.arange(K * K)) & 1).astype(bool).reshape(-1, K, K)
    perms = _all_permutations(K)
    has_matching = np.zeros(allp.shape[0], dtype=bool)
    for sigma in perms:
        has_matching |= np.all(allp[:, np.arange(K), sigma], axis=1)
    return allp[has_matching]


def _perm_preserving(S: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Some alignment ``sigma`` of ``S [n,K,K]`` makes it G-preserving: bool ``[n]``."""
    K = G.shape[0]
    sub = _subset_matrix(G)  # sub[a, i] = G_i subset of G_a
    out = np.zeros(S.shape[0], dtype=bool)
    for sigma in _all_permutations(K):
        matched = np.all(S[:, np.arange(K), sigma], axis=1)
        ok = np.all(~S | sub[sigma][None], axis=(-2, -1))
        out |= matched & ok
    return out


# ----------------------------------------------------------------------------- the game
class ParetoPatterns(NamedTuple):
    """Pareto-minimal strategies of the sparsity game.

    Attributes:
        patterns: bool ``[p, K, K]`` the Pareto-optimal supports.
        floors: int ``[p, K]`` their loss (row-floor) vectors.
    """

    patterns: np.ndarray
    floors: np.ndarray


def _game(G: np.ndarray, permutations: bool):
    K = G.shape[0]
    if permutations:
        _check_K(K, _MAX_K_PERMUTED)
        S = enumerate_invertible_patterns(K)
    else:
        _check_K(K, _MAX_K)
        S = enumerate_patterns(K)
    F = _floors(S, G)
    return S, F, pareto_mask(F)


def pareto_patterns(G, *, permutations: bool = False) -> ParetoPatterns:
    """Pareto-minimal patterns of the G-sparsity game (Def. 4.4.1 reduced by Steps 1-2).

    Player ``j``'s loss is the row floor ``M_j`` (Lemma A.1.8 makes it achievable); the Pareto set
    is taken over loss vectors in ``N^K`` indexed by player (minimisation).

    Args:
        G: ``[K, d]`` binary pattern, ``K <= 5`` (``K <= 4`` with ``permutations``).
        permutations: if False (default) enumerate aligned patterns with non-zero diagonal
            (:func:`enumerate_patterns`); if True every structurally invertible pattern
            (:func:`enumerate_invertible_patterns`), with no alignment.

    Returns:
        :class:`ParetoPatterns` (patterns and their floor vectors).
    """
    G = _as_binary(G)
    S, F, mask = _game(G, permutations)
    return ParetoPatterns(patterns=S[mask], floors=F[mask])


def check_theorem(G, *, permutations: bool = False) -> dict:
    """Exhaustive check of Thm. 4.4.2 / Cor. A.1.14 / Thm. A.1.15 for one pattern ``G``.

    Verifies over every strategy pattern: (1) Pareto set == G-preserving set (Def. A.1.11; with
    ``permutations``, preserving under some alignment); (2) flat front: every Pareto point has the
    floor vector ``(|G_1|, ..., |G_K|)`` (with ``permutations``: a permutation of it);
    (3) without permutations, Prop. A.1.13(ii) for every row of every non-preserving pattern: the
    row-local fix strictly lowers that row's floor and leaves the others unchanged.

    Args:
        G: ``[K, d]`` binary pattern, ``K <= 5`` (``K <= 4`` with ``permutations``).
        permutations: see :func:`pareto_patterns`.

    Returns:
        dict with ``K``, ``d``, ``permutations``, ``n_patterns``, ``n_pareto``,
        ``n_preserving``, ``n_nontrivial_pareto`` (Pareto patterns other than the identity /
        permutation matrices), ``floor_vector`` (tuple), ``pareto_floor_vectors`` (sorted list of
        tuples), ``pareto_equals_preserving``, ``flat_front``, ``row_local_fix_ok`` (None with
        permutations) and ``holds`` (all checks True).
    """
    G = _as_binary(G)
    K, d = G.shape
    S, F, mask = _game(G, permutations)
    preserving = _perm_preserving(S, G) if permutations else _preserving_batch(S, G)
    floor = G.sum(axis=1).astype(np.int64)
    pareto_vectors = sorted({tuple(int(x) for x in row) for row in F[mask]})
    if permutations:
        flat = all(sorted(v) == sorted(floor.tolist()) for v in pareto_vectors)
        fix_ok = None
    else:
        flat = pareto_vectors == [tuple(int(x) for x in floor)]
        fix_ok = _check_row_local_fix(S, G, F, preserving)
    n_offdiag = S.sum(axis=(-2, -1))
    checks = [bool(np.array_equal(mask, preserving)), bool(flat)] + (
        [] if fix_ok is None else [fix_ok]
    )
    return {
        "K": K,
        "d": d,
        "permutations": bool(permutations),
        "n_patterns": int(S.shape[0]),
        "n_pareto": int(mask.sum()),
        "n_preserving": int(preserving.sum()),
        "n_nontrivial_pareto": int((mask & (n_offdiag > K)).sum()),
        "floor_vector": tuple(int(x) for x in floor),
        "pareto_floor_vectors": pareto_vectors,
        "pareto_equals_preserving": checks[0],
        "flat_front": checks[1],
        "row_local_fix_ok": fix_ok,
        "holds": all(checks),
    }


def _check_row_local_fix(S, G, F, preserving) -> bool:
    """Prop. A.1.13(ii) for every row with a non-preserving entry of every pattern."""
    K = G.shape[0]
    non_pres = S & ~np.eye(K, dtype=bool)[None] & ~_subset_matrix(G)[None]
    ok = True
    for j in range(K):
        has = non_pres[:, j, :].any(axis=1)
        if not has.any():
            continue
        fixed = S[has].copy()
        fixed[:, j, :] &= ~non_pres[has, j, :]
        Ff = _floors(fixed, G)
        others = np.arange(K) != j
        ok &= bool(np.all(Ff[:, j] < F[has, j]))
        ok &= bool(np.all(Ff[:, others] == F[has][:, others]))
        ok &= bool(np.all(Ff[:, j] == G[j].sum()))
    # every non-preserving pattern has at least one such row (Def. A.1.11)
    ok &= bool(np.all(non_pres[~preserving].any(axis=(-2, -1))))
    return ok


def composite_game(G_a, G_z) -> dict:
    """The composite sparsity game of Remark 4.4.4 (Eqs. 4.16-4.17).

    ``2K`` players on one shared aligned pattern ``C`` (non-zero diagonal, no permutations): ``K``
    row players on ``G = [G_z | G_a]`` (loss ``M_j^G(C)``) and ``K`` row players on ``(G_z)^T``
    (column side, loss ``M_j^{G_z^T}(C)``). Both sides use the same ``C``, as when the encoder's
    Jacobian has one support at ``z_t`` and ``z_{t+1}``.

    Verifies: Eq. 4.16 (G-preserving == G_a- and G_z-preserving) on every pattern; the Pareto set
    of the ``2K``-player game == patterns preserving ``G_a``, ``G_z`` and ``(G_z)^T``; the front is
    flat at ``(|G_j|)_j ++ (|(G_z)^T_j|)_j``; and whether the composite set is strictly smaller than
    the Pareto set of the row-only game on ``G`` (the directional ambiguity of Eq. 4.17).

    Args:
        G_a: ``[K, d_a]`` binary action pattern (``d_a`` may be 0).
        G_z: ``[K, K]`` binary temporal pattern, ``K <= 5``.

    Returns:
        dict with ``K``, ``n_patterns``, ``n_pareto``, ``n_pareto_row_game``,
        ``n_triple_preserving``, ``eq_4_16``, ``pareto_equals_triple``, ``flat_front``,
        ``strictly_stronger`` (composite set a proper subset of the row-game set), ``holds``
        (the first three checks), ``pareto_patterns`` (bool ``[p, K, K]``) and
        ``row_game_only_patterns`` (Pareto for ``G`` but not for the composite game).
    """
    G_z = _as_binary(G_z, "G_z")
    K = G_z.shape[0]
    if G_z.shape != (K, K):
        raise ValueError(f"G_z must be a square [K, K] binary matrix, got shape {G_z.shape}")
    G_a_arr = np.asarray(G_a, dtype=np.float64)
    if G_a_arr.ndim == 2 and G_a_arr.shape == (K, 0):
        G_a = np.zeros((K, 0), dtype=bool)
    else:
        G_a = _as_binary(G_a, "G_a")
        if G_a.shape[0] != K:
            raise ValueError(f"G_a must have K = {K} rows like G_z, got shape {G_a.shape}")
    G = np.concatenate([G_z, G_a], axis=1)
    S = enumerate_patterns(_check_K(K, _MAX_K))
    F_row, F_col = _floors(S, G), _floors(S, G_z.T)
    mask = pareto_mask(np.concatenate([F_row, F_col], axis=1))
    row_mask = pareto_mask(F_row)
    pres_G, pres_a = _preserving_batch(S, G), _preserving_batch(S, G_a)
    pres_z, pres_zt = _preserving_batch(S, G_z), _preserving_batch(S, G_z.T)
    triple = pres_a & pres_z & pres_zt
    target = np.concatenate([G.sum(1), G_z.T.sum(1)]).astype(np.int64)
    loss = np.concatenate([F_row, F_col], axis=1)[mask]
    eq_416 = bool(np.array_equal(pres_G, pres_a & pres_z))
    equal = bool(np.array_equal(mask, triple))
    flat = bool(np.all(loss == target[None]))
    return {
        "K": K,
        "n_patterns": int(S.shape[0]),
        "n_pareto": int(mask.sum()),
        "n_pareto_row_game": int(row_mask.sum()),
        "n_triple_preserving": int(triple.sum()),
        "eq_4_16": eq_416,
        "pareto_equals_triple": equal,
        "flat_front": flat,
        "strictly_stronger": bool(np.all(~mask | row_mask) and row_mask.sum() > mask.sum()),
        "holds": eq_416 and equal and flat,
        "pareto_patterns": S[mask],
        "row_game_only_patterns": S[row_mask & ~mask],
    }


# ----------------------------------------------------------------------------- proof steps
def two_sided_support(C_next, C_now, G_z) -> np.ndarray:
    """Support of the learned cross-Hessian forced by the two-sided transform (Eq. 4.4, Eq. 4.17).

    The learned cross-Hessian is ``J(z_{t+1})^T H J(z_t)`` (Eq. 4.4; Lachapelle et al. 2024a,
    Eq. 22). Read on supports, learned latent ``m`` is a parent of learned latent ``j`` when latent
    ``j`` mixes some factor ``i`` at ``t+1`` (``C_next[j, i]``), factor ``k`` is a parent of ``i``
    (``G_z[i, k]``) and latent ``m`` mixes ``k`` at ``t`` (``C_now[m, k]``): the boolean product
    ``C_next G_z C_now^T``. For generic values this is the support of the product; cancellations can
    only make the real support smaller. "Directed identification" (Eq. 4.17) in this model means
    ``two_sided_support(C_next, C_now, G_z) == G_z``.

    Args:
        C_next: ``[..., K, K]`` mixing pattern at ``t+1`` (row ``j``: the factors latent ``j`` mixes).
        C_now: ``[..., K, K]`` mixing pattern at ``t`` (broadcast against ``C_next``).
        G_z: ``[K, K]`` binary temporal pattern, ``G_z[i, k] = 1`` when ``k`` is a parent of ``i``.

    Returns:
        bool ``[..., K, K]``.
    """
    G_z = _as_binary(G_z, "G_z")
    K = G_z.shape[0]
    if G_z.shape != (K, K):
        raise ValueError(f"G_z must be a square [K, K] binary matrix, got shape {G_z.shape}")
    A = _as_support(C_next, K, "C_next", batch=True, diag=False).astype(np.int32)
    B = _as_support(C_now, K, "C_now", batch=True, diag=False).astype(np.int32)
    return (A @ G_z.astype(np.int32) @ np.swapaxes(B, -1, -2)) > 0


class LearnedGraphGame(NamedTuple):
    """The sparsity game of Def. 4.4.1 on pairs (pattern, learned graph), in the binary model.

    Attributes:
        patterns: bool ``[n, K, K]`` the strategy patterns (aligned with non-zero diagonal, or every
            structurally invertible pattern with ``permutations=True``).
        graphs: bool ``[m, K, d]`` every candidate learned graph ``G_hat`` (``m = 2^(K d)``).
        feasible: bool ``[n, m]``: row ``j`` of ``G_hat`` contains the union of the rows ``G_i``
            that pattern ``n`` mixes into latent ``j`` (Prop. A.1.5, Eq. 4.15).
        losses: int ``[m, K]`` the row counts ``|G_hat_j|`` (player losses).
        pareto: bool ``[n, m]`` feasible pairs whose loss vector is Pareto-minimal among all
            feasible pairs.
    """

    patterns: np.ndarray
    graphs: np.ndarray
    feasible: np.ndarray
    losses: np.ndarray
    pareto: np.ndarray


def learned_graph_game(G, *, permutations: bool = False) -> LearnedGraphGame:
    """Enumerate the G-sparsity game over pairs ``(C, G_hat)`` (Def. 4.4.1, Prop. A.1.16).

    A strategy is a mixing pattern ``C`` together with a learned graph ``G_hat``; it is feasible
    when ``G_hat`` satisfies the row-wise support inclusion of Eq. 4.15 / Prop. A.1.5 for ``C``
    (the imported Lemma A.1.3, taken as the feasibility rule) and, by Assumption A.1.1, every such
    pair is realisable. Player ``j``'s loss is ``|G_hat_j|``. Unlike :func:`pareto_patterns`,
    nothing is reduced to row floors first, so Lemma A.1.8, Prop. A.1.16 and Cor. A.1.17 can be
    checked on the Pareto pairs directly (e.g. every Pareto ``G_hat`` equals ``G``).

    Args:
        G: ``[K, d]`` binary pattern with ``K d <= 12``.
        permutations: if True, ``C`` ranges over every structurally invertible pattern (no
            alignment), so Pareto graphs are row permutations of ``G``.

    Returns:
        :class:`LearnedGraphGame`.
    """
    G = _as_binary(G)
    K, d = G.shape
    if K * d > _MAX_GRAPH_BITS:
        raise ValueError(
            f"learned_graph_game enumerates 2^(K d) graphs and needs K d <= {_MAX_GRAPH_BITS}, "
            f"got K = {K}, d = {d}"
        )
    S = enumerate_invertible_patterns(K) if permutations else enumerate_patterns(K)
    weights = np.left_shift(1, np.arange(d, dtype=np.int64))
    g_rows = (G.astype(np.int64) * weights).sum(axis=1)  # [K] bitmask of each G_i
    union = np.bitwise_or.reduce(np.where(S, g_rows[None, None, :], 0), axis=-1)  # [n, K]
    codes = np.arange(2 ** (K * d), dtype=np.int64)
    rows = (codes[:, None] >> (d * np.arange(K))[None, :]) & ((1 << d) - 1)  # [m, K]
    feasible = np.all((rows[None] & union[:, None]) == union[:, None], axis=-1)  # [n, m]
    graphs = ((rows[:, :, None] >> np.arange(d)) & 1).astype(bool)  # [m, K, d]
    losses = graphs.sum(axis=-1).astype(np.int64)
    reachable = feasible.any(axis=0)
    graph_pareto = np.zeros(codes.shape[0], dtype=bool)
    graph_pareto[reachable] = pareto_mask(losses[reachable])
    return LearnedGraphGame(
        patterns=S,
        graphs=graphs,
        feasible=feasible,
        losses=losses,
        pareto=feasible & graph_pareto[None, :],
    )
