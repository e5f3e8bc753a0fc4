"""Local extrema of a vertex function on the mesh edge graph, in simulation-of-simplicity order.

Not a stage: pure, vectorised helpers used by the field solvers, the endpoint detectors and
their tests. Values are compared as pairs ``(value, vertex id)`` (simulation of simplicity,
:attr:`skelframe.artifacts.ScalarField.rank`), so two vertices never tie and "extremum"
always means *strict* extremum of the injective function.

Speed (all results are exactly those of the direct definitions; the tests compare them):

* :func:`sos_rank` sorts with numpy's unstable (SIMD) argsort and re-sorts by id only the
  runs of exactly equal values, instead of a two-key ``lexsort`` (3-4x faster).
* :func:`local_extrema` needs no rank (no sort) at all: a strict maximum is ``>=`` each of
  its neighbours, so comparing every vertex with two of its neighbours, then the
  survivors with two more, leaves about 0.1 % of the vertices as candidates, and only
  those are compared with all of their neighbours, as ``(value, id)`` pairs (about 5x
  faster than a rank and two ``reduceat`` over all edges).
* :func:`is_strict_min` / :func:`is_strict_max` look only at the given vertices and their
  neighbours: O(k * degree), not O(n log n).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["sos_rank", "sos_order", "neighbour_rank_bounds", "local_extrema", "free_extrema",
           "is_strict_min", "is_strict_max"]

# candidate-filtering rounds (one edge each) before the remaining candidates are checked
# against all of their neighbours
_FILTER_ROUNDS = 4


def sos_order(values: np.ndarray) -> np.ndarray:
    """Vertex ids sorted by ``(value, id)`` (what ``np.lexsort((np.arange(n), values))`` gives).

    Parameters
    ----------
    values : (n,) float

    Returns
    -------
    order : (n,) int64
    """
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    n = len(values)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(values)                 # unstable, SIMD: equal values in any order
    vs = values[order]
    if vs[-1] != vs[-1]:                       # NaN (sorted last): keep lexsort's exact rules
        return np.lexsort((np.arange(n), values))
    tie = vs[1:] == vs[:-1]                    # -0.0 == 0.0, as in lexsort's comparison
    if tie.any():
        # runs of equal values: sort their ids, each run in place
        in_run = np.zeros(n, dtype=bool)
        in_run[:-1] = tie
        in_run[1:] |= tie
        pos = np.flatnonzero(in_run)
        # a run starts where the previous position is not tied to this one
        start = np.ones(len(pos), dtype=bool)
        start[1:] = ~tie[pos[1:] - 1]
        group = np.cumsum(start) - 1           # increasing with position, < n
        key = group * np.int64(n) + order[pos]
        key.sort()
        order[pos] = key - group * np.int64(n)
    return order.astype(np.int64, copy=False)


def sos_rank(values: np.ndarray) -> np.ndarray:
    """Position of each vertex in the order by ``(value, id)``.

    Parameters
    ----------
    values : (n,) float

    Returns
    -------
    rank : (n,) int64
        A permutation of ``0 .. n-1``; ``rank[i] < rank[j]`` iff
        ``(values[i], i) < (values[j], j)``.
    """
    order = sos_order(values)
    n = len(order)
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    return rank


def neighbour_rank_bounds(adjacency: sp.spmatrix, rank: np.ndarray):
    """Lowest and highest neighbour rank of every vertex.

    Parameters
    ----------
    adjacency : (n, n) sparse
        Symmetric, nonzero where two vertices share an edge (``Mesh.adjacency``).
    rank : (n,) int64

    Returns
    -------
    lo, hi : (n,) int64
        Minimum / maximum rank over the neighbours; ``n`` / ``-1`` for an isolated vertex
        (so an isolated vertex counts as both a minimum and a maximum).
    """
    A = _csr(adjacency)
    n = A.shape[0]
    r = np.asarray(rank, dtype=np.int64)
    indptr = A.indptr
    nbr = r[A.indices]
    if not nbr.size:
        return np.full(n, n, dtype=np.int64), np.full(n, -1, dtype=np.int64)
    deg = np.diff(indptr)
    starts = indptr[:-1]
    if deg.all():
        return np.minimum.reduceat(nbr, starts), np.maximum.reduceat(nbr, starts)
    lo = np.full(n, n, dtype=np.int64)
    hi = np.full(n, -1, dtype=np.int64)
    has = deg > 0
    starts = starts[has]
    # reduceat over non-empty rows only: an empty segment would return the next element
    lo[has] = np.minimum.reduceat(nbr, starts)
    hi[has] = np.maximum.reduceat(nbr, starts)
    return lo, hi


def local_extrema(adjacency: sp.spmatrix, values: np.ndarray, *, rank: np.ndarray | None = None):
    """Strict local minima and maxima of ``values`` on the edge graph, ties broken by id.

    Parameters
    ----------
    adjacency : (n, n) sparse
        ``Mesh.adjacency``.
    values : (n,) float
    rank : (n,) int64, optional
        ``sos_rank(values)`` when the caller has it (then ``values`` is not read).

    Returns
    -------
    minima, maxima : (a,) int64, (b,) int64
        Sorted vertex ids whose ``(value, id)`` is below (above) every neighbour's.
    """
    A = _csr(adjacency)
    if rank is not None:
        key, ties = np.asarray(rank, dtype=np.int64).reshape(-1), False
    else:
        key, ties = np.asarray(values, dtype=np.float64).reshape(-1), True
        if np.isnan(key).any():                 # lexsort's NaN rules: through the rank
            key, ties = sos_rank(key), False
    return _extrema_filter(A.indptr, A.indices, key, ties)


def free_extrema(adjacency: sp.spmatrix, values: np.ndarray, constrained, *,
                 rank: np.ndarray | None = None) -> tuple:
    """Local extrema that are not constrained vertices (the ones a Reeb graph must not see).

    Parameters
    ----------
    adjacency : (n, n) sparse
    values : (n,) float
    constrained : (k,) int
        Vertex ids allowed to be extrema (the head and the endpoints).
    rank : (n,) int64, optional
        ``sos_rank(values)`` when the caller has it.

    Returns
    -------
    minima, maxima : int64 arrays of free vertex ids
    """
    mins, maxs = local_extrema(adjacency, values, rank=rank)
    c = np.asarray(constrained, dtype=np.int64).reshape(-1)
    # mins / maxs are sorted and distinct, so this is np.setdiff1d without its np.unique
    return mins[~np.isin(mins, c)], maxs[~np.isin(maxs, c)]


def is_strict_min(adjacency, values, vertices, *, rank: np.ndarray | None = None) -> np.ndarray:
    """(k,) bool: is each of ``vertices`` a strict local minimum (SoS order)?"""
    return _is_strict(adjacency, values, vertices, rank, False)


def is_strict_max(adjacency, values, vertices, *, rank: np.ndarray | None = None) -> np.ndarray:
    """(k,) bool: is each of ``vertices`` a strict local maximum (SoS order)?"""
    return _is_strict(adjacency, values, vertices, rank, True)


# -- internals --------------------------------------------------------------------------------

def _csr(adjacency):
    return adjacency if isinstance(adjacency, sp.csr_matrix) else sp.csr_matrix(adjacency)


def _rows(indptr: np.ndarray, rows: np.ndarray):
    """Owner (position in ``rows``) and CSR position of every entry of the given rows."""
    starts = indptr[rows].astype(np.int64)
    lens = indptr[rows + 1].astype(np.int64) - starts
    total = int(lens.sum())
    own = np.repeat(np.arange(len(rows)), lens)
    pos = np.arange(total, dtype=np.int64) + np.repeat(starts - (np.cumsum(lens) - lens), lens)
    return own, pos


def _beyond(kv, v, ku, u, ties: bool, up: bool):
    """``(kv, v) > (ku, u)`` (``up``) or ``<``, elementwise (no NaN in the keys)."""
    if up:
        return (kv > ku) | ((kv == ku) & (v > u)) if ties else kv > ku
    return (kv < ku) | ((kv == ku) & (v < u)) if ties else kv < ku


def _extrema_filter(indptr, indices, key, ties: bool):
    """Sorted strict minima and maxima of ``key`` (compared with ids when ``ties``).

    A strict maximum is ``>=`` each neighbour in ``key`` alone, so comparing every vertex with
    the neighbours in its first two CSR slots, then the survivors with a few more, leaves a
    few hundredths of the vertices as candidates; only those get the exact comparison with
    all of their neighbours. Vertices of degree < ``_FILTER_ROUNDS`` compare with their last
    neighbour again, isolated ones pass every round (then the exact check, with no neighbour
    to fail, makes them both a minimum and a maximum, as in :func:`neighbour_rank_bounds`).
    """
    n = len(key)
    nnz = len(indices)
    if n == 0 or nnz == 0:
        return np.arange(n, dtype=np.int64), np.arange(n, dtype=np.int64)
    deg = np.diff(indptr)
    start = indptr[:-1]
    dmin = int(deg.min())
    iso = deg == 0 if dmin == 0 else None
    last = np.maximum(deg - 1, 0) if dmin < _FILTER_ROUNDS else None

    def nbr(rows, j):
        """The neighbour in CSR slot ``j`` (the last one if fewer) of ``rows`` (None: all)."""
        if j < dmin:
            return indices[start + j] if rows is None else indices[start[rows] + j]
        if rows is None:
            pos = start + np.minimum(last, j)
        else:
            pos = start[rows] + np.minimum(last[rows], j)
        return indices[np.minimum(pos, nnz - 1)]

    # rounds 0 and 1 on whole arrays, for both kinds at once
    k0 = key[nbr(None, 0)]
    k1 = key[nbr(None, 1)]
    cmax = (key >= k0) & (key >= k1)
    cmin = (key <= k0) & (key <= k1)
    del k0, k1
    if iso is not None:
        cmax |= iso
        cmin |= iso
    out = []
    for up, c in ((False, np.flatnonzero(cmin)), (True, np.flatnonzero(cmax))):
        kc = key[c]
        for j in range(2, _FILTER_ROUNDS):
            ku = key[nbr(c, j)]
            keep = kc >= ku if up else kc <= ku
            if iso is not None:
                keep |= iso[c]
            c, kc = c[keep], kc[keep]
        # exact check of the candidates against all of their neighbours
        own, pos = _rows(indptr, c)
        u = indices[pos]
        lose = ~_beyond(kc[own], c[own], key[u], u, ties, up)
        out.append(c[np.bincount(own[lose], minlength=len(c)) == 0].astype(np.int64, copy=False))
    return out[0], out[1]


def _is_strict(adjacency, values, vertices, rank, up: bool) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.int64)
    if rank is not None:
        key = np.asarray(rank, dtype=np.int64).reshape(-1)
    else:
        key = np.asarray(values, dtype=np.float64).reshape(-1)
    flat = v.reshape(-1)
    kv = key[flat]                              # IndexError for an out-of-range vertex, as before
    A = _csr(adjacency)
    vv = np.where(flat < 0, flat + A.shape[0], flat)
    own, pos = _rows(A.indptr, vv)
    u = A.indices[pos].astype(np.int64)
    a, ia, b, ib = kv[own], vv[own], key[u], u
    if rank is not None:
        beyond = a > b if up else a < b
    else:
        # the (value, id) order of lexsort: NaN above every number, NaNs by id, -0.0 == 0.0
        if not up:
            a, ia, b, ib = b, ib, a, ia
        na, nb = np.isnan(a), np.isnan(b)
        beyond = np.where(na | nb, (na & ~nb) | (na & nb & (ia > ib)),
                          (a > b) | ((a == b) & (ia > ib)))
    bad = np.bincount(own[~beyond], minlength=len(vv))
    out = (bad == 0).reshape(v.shape)
    return out[()] if v.ndim == 0 else out
