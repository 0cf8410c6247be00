"""Preservation families and the multi-phase criterion of Chapter 6 (§6.6) and Appendix C.

Everything lives on supports. A *dependency pattern* ``C`` is a bool ``[K, K]`` matrix (the support
of a map's Jacobian); a graph ``G`` is a bool ``[K, m]`` matrix; a *graph family* is a set of
graphs with ``K`` rows (Def. 6.6.1, duplicates collapsed: :func:`as_family`).

Conventions (Appendix C as printed):

* Def. C.0.1: ``C`` is G-preserving when ``C^T R_G subset R_G``, with ``R_G`` the matrices
  supported on ``G`` (:func:`is_preserving_by_definition`, literal). Prop. C.0.3 turns this into
  ``G_i not subset of G_j => C_ij = 0`` (:func:`allowed_entries`, :func:`is_preserving`). This is
  the transpose of the convention of :mod:`actlib.theory.sparsity_game` (``C_ji != 0 => G_i
  subset of G_j``): ``is_preserving(C, G) == sparsity_game.is_G_preserving(C.T, G)``.
* A permutation is an int array ``sigma [K]`` with matrix ``P[sigma[i], i] = 1`` (so
  ``P e_i = e_sigma(i)``); ``P^T subset C`` means ``C[i, sigma[i]]`` for all ``i`` (Lemma C.0.6),
  and ``C P`` is the column permutation ``C[:, sigma]``. Composition ``P_1 P_0`` is
  ``sigma_1[sigma_0]``.
* ``v = c o P^T`` gives the support identity ``C_v = C_c P^T``, i.e. ``C_c = C_v P``: a pair
  ``(C_v, sigma)`` determines the support of ``c``.

What is computed: F-preservation of patterns (Defs. C.0.1-C.0.2, Prop. C.0.3), bridge permutations
(Lemma C.0.6), the merge of two decompositions (Lemma 6.6.3, every step of Appendix C.0.2) and its
iteration (Prop. 6.6.4, Eq. C.10), brute-force sets of valid permutations to compare with, the
multi-phase graphical criterion (Def. 6.6.9) as printed and in an ordered form, and the comparison
of the set union of phase families with the union graph (Remark 6.6.6).
"""

from __future__ import annotations

from itertools import permutations as _iter_permutations
from typing import NamedTuple

import numpy as np
from scipy.optimize import linear_sum_assignment

from actlib import checks

__all__ = [
    "MergeResult",
    "all_permutations",
    "allowed_entries",
    "as_family",
    "block_mixing_pattern",
    "bridge_permutation",
    "bridge_permutations",
    "enumerate_preorders",
    "family_union",
    "graph_from_preorder",
    "is_preserving",
    "is_preserving_by_definition",
    "merge_all",
    "merge_two",
    "multiphase_criterion",
    "permutation_matrix",
    "phase_family",
    "preserving_permutations",
    "random_phases",
    "union_graph",
    "union_vs_set_union",
]

_MAX_K_PERMS = 7  # K! permutations are enumerated


# ----------------------------------------------------------------------------- input checks
def _binary(G, name: str = "G", *, allow_empty_cols: bool = True) -> np.ndarray:
    try:
        a = np.asarray(G, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a binary 2-D array, got {type(G).__name__}") from exc
    if a.ndim != 2 or a.shape[0] == 0 or (a.shape[1] == 0 and not allow_empty_cols):
        raise ValueError(f"{name} must be a binary [K, m] array with K >= 1, got shape {a.shape}")
    if not np.all((a == 0) | (a == 1)):
        raise ValueError(f"{name} must contain only 0/1 entries")
    return a.astype(bool)


def _support(C, K: int | None = None, name: str = "C") -> np.ndarray:
    """Support ``C != 0`` as bool ``[..., K, K]``."""
    try:
        a = np.asarray(C, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric [K, K] array, got {type(C).__name__}") from exc
    if a.ndim < 2 or a.shape[-1] != a.shape[-2] or (K is not None and a.shape[-1] != K):
        want = f"[..., {K}, {K}]" if K is not None else "[..., K, K]"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a != 0


def _sigma(sigma, K: int, name: str = "sigma") -> np.ndarray:
    s = np.asarray(sigma)
    if (
        s.shape != (K,)
        or not np.issubdtype(s.dtype, np.integer)
        or sorted(s.tolist()) != list(range(K))
    ):
        raise ValueError(f"{name} must be a permutation of 0..{K - 1} as int [K], got {sigma!r}")
    return s.astype(np.int64)


# ----------------------------------------------------------------------------- families
def as_family(graphs) -> tuple[np.ndarray, ...]:
    """A graph family (Def. 6.6.1): validated bool graphs with equal ``K``, duplicates collapsed.

    Args:
        graphs: one ``[K, m]`` binary matrix or a sequence of them (``m`` may vary).

    Returns:
        tuple of bool arrays in a canonical order (by shape, then bytes), without duplicates.
    """
    if isinstance(graphs, np.ndarray) and graphs.ndim == 2:
        graphs = [graphs]
    graphs = [_binary(G, f"graph {r}") for r, G in enumerate(graphs)]
    if not graphs:
        raise ValueError("a graph family needs at least one graph")
    K = graphs[0].shape[0]
    if any(G.shape[0] != K for G in graphs):
        raise ValueError(
            f"all graphs of a family must have K = {K} rows; got {[G.shape for G in graphs]}"
        )
    unique = {(G.shape, G.tobytes()): G for G in graphs}
    return tuple(unique[k] for k in sorted(unique))


def family_union(*families) -> tuple[np.ndarray, ...]:
    """Set union of families (the ``F_1 u F_2`` of §6.6.1): a family, not a single graph."""
    return as_family([G for F in families for G in as_family(F)])


def union_graph(graphs) -> np.ndarray:
    """The union graph ``V_phi G_phi`` (§6.3): entrywise OR of graphs of one shape."""
    graphs = [_binary(G) for G in (graphs if not isinstance(graphs, np.ndarray) else [graphs])]
    if len({G.shape for G in graphs}) != 1:
        raise ValueError(
            f"the union graph needs graphs of one shape; got {[G.shape for G in graphs]}"
        )
    return np.logical_or.reduce(np.stack(graphs), axis=0)


def phase_family(G_a, G_z) -> tuple[np.ndarray, ...]:
    """``F_phi = {G_a, G_z, G_z^T}`` of Eq. 6.17 (``G_a [K, d_a]``, ``G_z [K, K]``)."""
    G_z = _binary(G_z, "G_z")
    if G_z.shape[0] != G_z.shape[1]:
        raise ValueError(f"G_z must be square [K, K]; got {G_z.shape}")
    G_a = _binary(G_a, "G_a")
    if G_a.shape[0] != G_z.shape[0]:
        raise ValueError(f"G_a must have K = {G_z.shape[0]} rows; got {G_a.shape}")
    return as_family([G_a, G_z, G_z.T])


# ----------------------------------------------------------------------------- preservation
def allowed_entries(family) -> np.ndarray:
    """Prop. C.0.3 for a family: ``A[i, j] = (G_i subset of G_j for every G in F)``, bool ``[K, K]``.

    A pattern is F-preserving iff its support lies inside ``A``. ``A`` is a preorder (reflexive,
    transitive), so preserving patterns are closed under boolean products (Props. C.0.4-C.0.5).
    """
    F = as_family(family)
    A = np.ones((F[0].shape[0],) * 2, dtype=bool)
    for G in F:
        A &= np.all(~G[:, None, :] | G[None, :, :], axis=-1)
    return A


def is_preserving(C, family) -> bool | np.ndarray:
    """F-preservation of a pattern (Def. 6.6.1 via Prop. C.0.3): ``supp(C) subset allowed_entries(F)``.

    Args:
        C: ``[K, K]`` or ``[..., K, K]`` (only the support counts; no diagonal requirement).
        family: a graph or a family of graphs with ``K`` rows.

    Returns:
        bool, or bool ``[...]`` for a batch.
    """
    A = allowed_entries(family)
    S = _support(C, A.shape[0])
    out = np.all(~S | A, axis=(-2, -1))
    return bool(out) if out.ndim == 0 else out


def is_preserving_by_definition(C, G) -> bool:
    """Def. C.0.1 literally: ``C^T M`` is supported on ``G`` for every basis matrix ``M = e_i e_k^T``
    of ``R_G`` (``G_ik = 1``); linearity extends it to all of ``R_G``. ``C`` real ``[K, K]``."""
    G = _binary(G)
    C = np.asarray(C, dtype=np.float64)
    if C.shape != (G.shape[0],) * 2:
        raise ValueError(f"C must be [K, K] with K = {G.shape[0]}; got {C.shape}")
    for i, k in zip(*np.nonzero(G), strict=True):
        M = np.zeros(G.shape)
        M[i, k] = 1.0
        if np.any((C.T @ M != 0) & ~G):
            return False
    return True


# ----------------------------------------------------------------------------- permutations
def all_permutations(K: int) -> np.ndarray:
    """All ``K!`` permutations as int ``[K!, K]`` in lexicographic order (row 0 the identity)."""
    K = checks.integer("K", K, minimum=1, maximum=_MAX_K_PERMS)
    return np.array(list(_iter_permutations(range(int(K)))), dtype=np.int64)


def permutation_matrix(sigma) -> np.ndarray:
    """The matrix ``P`` with ``P e_i = e_sigma(i)`` (``P[sigma[i], i] = 1``), int ``[K, K]``."""
    s = np.asarray(sigma)
    s = _sigma(s, s.shape[0] if s.ndim == 1 else -1)
    P = np.zeros((s.size, s.size), dtype=np.int64)
    P[s, np.arange(s.size)] = 1
    return P


def bridge_permutations(C) -> np.ndarray:
    """Every permutation ``sigma`` with ``P^T subset C`` (``C[i, sigma(i)]`` for all ``i``; Lemma C.0.6).

    Args:
        C: ``[..., K, K]`` supports.

    Returns:
        bool ``[..., K!]`` over :func:`all_permutations` ``(K)``; all False iff ``C`` is
        structurally singular.
    """
    S = _support(C)
    perms = all_permutations(S.shape[-1])
    K = S.shape[-1]
    return np.all(S[..., np.arange(K)[None, :], perms], axis=-1)


def bridge_permutation(C) -> np.ndarray:
    """One bridge permutation of Lemma C.0.6 (a perfect matching in the support, by
    ``scipy.optimize.linear_sum_assignment``); ValueError if ``C`` is structurally singular."""
    S = _support(C)
    if S.ndim != 2:
        raise ValueError(f"C must be a single [K, K] pattern, got shape {S.shape}")
    rows, cols = linear_sum_assignment(~S)
    if np.any(~S[rows, cols]):
        raise ValueError(
            "C is structurally singular: no permutation sigma has C[i, sigma(i)] != 0 "
            "for every i (Lemma C.0.6 needs an invertible Jacobian)"
        )
    sigma = np.empty(S.shape[0], dtype=np.int64)
    sigma[rows] = cols
    return sigma


def preserving_permutations(C_v, family) -> np.ndarray:
    """Brute force: which ``sigma`` make ``c = v o P`` (support ``C_v P = C_v[:, sigma]``) F-preserving.

    Args:
        C_v: ``[..., K, K]`` support of the entanglement map ``v``.
        family: graph family with ``K`` rows.

    Returns:
        bool ``[..., K!]`` over :func:`all_permutations` ``(K)``.
    """
    A = allowed_entries(family)
    S = _support(C_v, A.shape[0])
    perms = all_permutations(A.shape[0])
    Cc = S[..., :, perms]  # [..., K, K!, K]: Cc[..., i, p, j] = C_v[..., i, perms[p, j]]
    return np.all(~Cc | A[:, None, :], axis=(-3, -1))


def block_mixing_pattern(blocks) -> np.ndarray:
    """Pattern of a map that mixes factors freely inside blocks: ``C[i, j] = (block[i] == block[j])``.

    Args:
        blocks: ``int [K]`` block label of each factor.

    Returns:
        bool ``[K, K]``. It is F-preserving iff factors in a block have equal rows in every graph
        of ``F`` (the block lies in one class of ``A_F and A_F^T``).
    """
    b = np.asarray(blocks)
    if b.ndim != 1 or b.size == 0 or not np.issubdtype(b.dtype, np.integer):
        raise ValueError(f"blocks must be a non-empty int [K] array, got {blocks!r}")
    return b[:, None] == b[None, :]


# ----------------------------------------------------------------------------- Lemma 6.6.3
class MergeResult(NamedTuple):
    """One merge of Lemma 6.6.3 (Appendix C.0.2) on supports, with every step's check.

    Attributes:
        sigma0: the bridge permutation ``P_0`` (Step 1; ``P_0^T subset C_1``).
        sigma12: ``P_12 = P_1 P_0``; ``C12``: bool ``[K, K]`` support of ``c_12 = c_1 o P_0``.
        hypotheses: ``c_1`` is F_1-preserving and ``c_2`` is F_2-preserving (Eq. 6.13).
        step2: ``P_0^T`` and ``c_1 o P_0`` are F_1-preserving.
        step3: ``P_0^T P_1^T P_2 subset C_2`` (Eq. C.4), it is F_2-preserving, and ``C_1 P_0`` is
            F_2-preserving (Eq. C.5).
        recomposes: ``C_12 P_12^T == C_v`` (Eq. C.6).
        conclusion: ``c_12`` is ``(F_1 u F_2)``-preserving (Eq. 6.14).
    """

    sigma0: np.ndarray
    sigma12: np.ndarray
    C12: np.ndarray
    hypotheses: bool
    step2: bool
    step3: bool
    recomposes: bool
    conclusion: bool


def _bool_mm(A, B):
    return (A.astype(np.int64) @ B.astype(np.int64)) > 0


def merge_two(C_v, sigma1, sigma2, F1, F2, *, sigma0=None) -> MergeResult:
    """Lemma 6.6.3: merge ``v = c_1 o P_1^T = c_2 o P_2^T`` into ``v = c_12 o P_12^T``.

    ``C_1 = C_v P_1``, ``C_2 = C_v P_2`` (so Eq. C.3, ``C_1 P_1^T P_2 = C_2``, holds by
    construction). Step 1 takes a bridge ``P_0`` of ``C_1`` (``sigma0``, default
    :func:`bridge_permutation`); Step 4 sets ``c_12 = c_1 o P_0``, ``P_12 = P_1 P_0``. The result
    records each step's claim; it does not raise when the hypotheses fail (to show what breaks).

    Args:
        C_v: ``[K, K]`` support of ``v`` (structurally invertible).
        sigma1, sigma2: permutations ``P_1``, ``P_2``.
        F1, F2: graph families with ``K`` rows.
        sigma0: optional bridge permutation of ``C_1`` (must satisfy ``P_0^T subset C_1``).

    Returns:
        :class:`MergeResult`.
    """
    S = _support(C_v)
    if S.ndim != 2:
        raise ValueError(f"C_v must be a single [K, K] pattern; got {S.shape}")
    K = S.shape[0]
    s1, s2 = _sigma(sigma1, K, "sigma1"), _sigma(sigma2, K, "sigma2")
    C1, C2 = S[:, s1], S[:, s2]
    s0 = bridge_permutation(C1) if sigma0 is None else _sigma(sigma0, K, "sigma0")
    P0, P1, P2 = (permutation_matrix(s) for s in (s0, s1, s2))
    if not np.all(C1[np.arange(K), s0]):
        raise ValueError("sigma0 is not a bridge of C_1: need C_1[i, sigma0(i)] != 0 for all i")
    C12 = C1[:, s0]
    s12 = s1[s0]
    hyp = bool(is_preserving(C1, F1) and is_preserving(C2, F2))
    step2 = bool(is_preserving(P0.T, F1) and is_preserving(C12, F1))
    Q = P0.T @ P1.T @ P2
    step3 = bool(
        np.all(~(Q > 0) | C2)
        and is_preserving(Q, F2)
        and is_preserving(_bool_mm(C2, Q.T), F2)
        and np.array_equal(_bool_mm(C2, Q.T), C12)
    )
    recomposes = bool(np.array_equal(_bool_mm(C12, permutation_matrix(s12).T), S))
    conclusion = bool(is_preserving(C12, family_union(F1, F2)))
    return MergeResult(s0, s12, C12, hyp, step2, step3, recomposes, conclusion)


def merge_all(C_v, sigmas, families, *, seed=None) -> dict:
    """Prop. 6.6.4: merge ``n`` decompositions ``v = c_k o P_k^T`` by iterating Lemma 6.6.3.

    Only ``P_1`` and the bridges enter the result (``P_2, ..., P_n`` are used by the proof, through
    the hypothesis that they exist); each bridge is a perfect matching of the current pattern.

    Args:
        C_v: ``[K, K]`` support of ``v``.
        sigmas: ``n`` permutations ``P_k``; families: ``n`` graph families ``F_k``.
        seed: None for the deterministic bridge of :func:`bridge_permutation`; an int or
            Generator to draw each bridge uniformly among all bridges (the proof allows any).

    Returns:
        dict with ``sigma_star`` (``P_star``), ``C_star`` (support of ``c_star``), ``bridges``
        (``P_0^(k)`` for ``k = 2..n``), ``hypotheses`` (each ``c_k`` F_k-preserving),
        ``steps_ok`` (every merge's Steps 2-3 and recomposition), ``explicit_form`` (Eq. C.10:
        ``P_star = P_1 P_0^(2) ... P_0^(n)``) and ``conclusion`` (``c_star`` is preserving for the
        union of all families).
    """
    S = _support(C_v)
    sigmas, families = list(sigmas), [as_family(F) for F in families]
    if len(sigmas) != len(families) or not sigmas:
        raise ValueError(
            f"need as many permutations as families (>= 1); got {len(sigmas)} and {len(families)}"
        )
    K = S.shape[-1]
    sig = [_sigma(s, K) for s in sigmas]
    hyp = all(bool(is_preserving(S[:, s], F)) for s, F in zip(sig, families, strict=True))
    cur, merged, bridges, steps_ok = sig[0], families[0], [], True
    rng = None if seed is None else np.random.default_rng(seed)
    for s, F in zip(sig[1:], families[1:], strict=True):
        s0 = None
        if rng is not None:
            choices = all_permutations(K)[bridge_permutations(S[:, cur])]
            s0 = choices[rng.integers(len(choices))] if len(choices) else None
        res = merge_two(S, cur, s, merged, F, sigma0=s0)
        bridges.append(res.sigma0)
        steps_ok &= res.step2 and res.step3 and res.recomposes
        cur, merged = res.sigma12, family_union(merged, F)
    explicit = sig[0]
    for b in bridges:
        explicit = explicit[b]
    C_star = S[:, cur]
    return {
        "sigma_star": cur,
        "C_star": C_star,
        "bridges": bridges,
        "hypotheses": hyp,
        "steps_ok": bool(steps_ok),
        "explicit_form": bool(np.array_equal(explicit, cur)),
        "conclusion": bool(is_preserving(C_star, merged)),
    }


# ----------------------------------------------------------------------------- preorders
def enumerate_preorders(K: int) -> np.ndarray:
    """All preorders on ``[K]`` (reflexive, transitive relations) as bool ``[n, K, K]``.

    These are exactly the possible :func:`allowed_entries` of a family (29 for ``K = 3``, 355 for
    ``K = 4``); :func:`graph_from_preorder` realises each by one graph.
    """
    K = checks.integer("K", K, minimum=1, maximum=4)
    m = K * (K - 1)
    codes = np.arange(2**m, dtype=np.int64)
    R = np.zeros((2**m, K, K), dtype=bool)
    rows, cols = np.nonzero(~np.eye(K, dtype=bool))
    R[:, rows, cols] = ((codes[:, None] >> np.arange(m)) & 1).astype(bool)
    R[:, np.arange(K), np.arange(K)] = True
    closed = np.all(~_bool_mm(R, R) | R, axis=(-2, -1))
    return R[closed]


def graph_from_preorder(A) -> np.ndarray:
    """A graph ``G`` with ``G_i subset of G_j`` iff ``A[i, j]``: ``G = A^T`` (``G_i = {k : A[k, i]}``)."""
    A = _support(A)
    if A.ndim != 2 or not np.all(np.diag(A)) or np.any(_bool_mm(A, A) & ~A):
        raise ValueError("A must be a reflexive, transitive bool [K, K] relation")
    return A.T.copy()


# ----------------------------------------------------------------------------- Def. 6.6.9
def multiphase_criterion(phases, *, ordered: bool = False) -> dict:
    """The multi-phase graphical criterion (Def. 6.6.9, Eq. 6.18), as printed or ordered.

    As printed (``ordered=False``): every pair ``i != j`` is told apart by some phase, through a row
    of ``G_phi = [G_z | G_a]`` (``(G_phi)_{i,l} != (G_phi)_{j,l}``) or a column of ``G_z``.
    Ordered (``ordered=True``): for every *ordered* pair ``(i, j)``, ``i != j``, some graph ``G`` of
    ``F_Phi`` has ``G_i not subset of G_j`` — the statement the proof of Cor. 6.6.10 uses; by
    Prop. C.0.3 it holds iff every ``F_Phi``-preserving pattern is diagonal.

    Args:
        phases: sequence of ``(G_a [K, d_a], G_z [K, K])``.
        ordered: which form to evaluate.

    Returns:
        dict with ``holds``, ``failing_pairs`` (list of ``(i, j)``; unordered ``i < j`` when
        ``ordered`` is False), ``only_diagonal`` (every F_Phi-preserving pattern is diagonal) and
        ``allowed`` (:func:`allowed_entries` of ``F_Phi``).
    """
    phases = list(phases)
    if not phases:
        raise ValueError("need at least one phase (G_a, G_z)")
    fams = [phase_family(Ga, Gz) for Ga, Gz in phases]
    K = fams[0][0].shape[0]
    if any(F[0].shape[0] != K for F in fams):
        raise ValueError("all phases must have the same K")
    A = allowed_entries(family_union(*fams))
    off = ~np.eye(K, dtype=bool)
    if ordered:
        bad = A & off
        failing = [(int(i), int(j)) for i, j in zip(*np.nonzero(bad), strict=True)]
    else:
        differ = np.zeros((K, K), dtype=bool)
        for Ga, Gz in phases:
            Gz = _binary(Gz, "G_z")
            G = np.concatenate([Gz, _binary(Ga, "G_a")], axis=1)
            differ |= np.any(G[:, None, :] != G[None, :, :], axis=-1)
            differ |= np.any(Gz.T[:, None, :] != Gz.T[None, :, :], axis=-1)
        failing = [
            (int(i), int(j)) for i, j in zip(*np.nonzero(~differ & off), strict=True) if i < j
        ]
    return {
        "holds": not failing,
        "failing_pairs": failing,
        "only_diagonal": not bool(np.any(A & off)),
        "allowed": A,
    }


# ----------------------------------------------------------------------------- Remark 6.6.6
def union_vs_set_union(phases) -> dict:
    """Remark 6.6.6: preserving ``F_Phi`` (set union of phase families) versus preserving the
    union-graph family ``{G_a_u, G_z_u, (G_z_u)^T}`` with ``G_u = V_phi G_phi``.

    Returns:
        dict with ``allowed_set_union`` and ``allowed_union_graph`` (bool ``[K, K]``), ``n_set_union``
        and ``n_union_graph`` (their off-diagonal counts), ``stronger`` (set-union allowed entries
        a subset of union-graph ones — always true), ``strict`` (proper subset), ``n_toggling``
        (entries of ``G_a`` or ``G_z`` that differ across phases) and ``witness`` (a pattern
        preserving the union-graph family but not ``F_Phi``: identity plus one entry, or None).
    """
    phases = [(_binary(Ga, "G_a"), _binary(Gz, "G_z")) for Ga, Gz in phases]
    if not phases:
        raise ValueError("need at least one phase (G_a, G_z)")
    F_set = family_union(*[phase_family(Ga, Gz) for Ga, Gz in phases])
    Ga_u = union_graph([Ga for Ga, _ in phases])
    Gz_u = union_graph([Gz for _, Gz in phases])
    A_set, A_u = allowed_entries(F_set), allowed_entries(phase_family(Ga_u, Gz_u))
    K = A_set.shape[0]
    off = ~np.eye(K, dtype=bool)
    toggling = int(np.sum(Ga_u & ~np.logical_and.reduce([Ga for Ga, _ in phases])))
    toggling += int(np.sum(Gz_u & ~np.logical_and.reduce([Gz for _, Gz in phases])))
    extra = A_u & ~A_set & off
    witness = None
    if extra.any():
        i, j = (int(x) for x in np.argwhere(extra)[0])
        witness = np.eye(K, dtype=bool)
        witness[i, j] = True
    return {
        "allowed_set_union": A_set,
        "allowed_union_graph": A_u,
        "n_set_union": int((A_set & off).sum()),
        "n_union_graph": int((A_u & off).sum()),
        "stronger": bool(np.all(~A_set | A_u)),
        "strict": bool(extra.any()),
        "n_toggling": toggling,
        "witness": witness,
    }


def random_phases(K: int, n_phases: int, d_a: int = 1, seed=0, *, density: float = 0.4):
    """Seeded random phases ``[(G_a [K, d_a], G_z [K, K]), ...]`` with i.i.d. Bernoulli entries."""
    if K < 1 or n_phases < 1 or d_a < 0 or not 0.0 <= density <= 1.0:
        raise ValueError(
            f"need K, n_phases >= 1, d_a >= 0, density in [0, 1]; got {K}, {n_phases}, {d_a}, {density}"
        )
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return [(rng.random((K, d_a)) < density, rng.random((K, K)) < density) for _ in range(n_phases)]
