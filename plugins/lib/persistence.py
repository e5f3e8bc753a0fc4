"""Topological persistence of the maxima of a vertex function: which bumps are limbs.

The persistence of a maximum is the height of its bump above the saddle where it meets an
older one (elder rule), from the merge tree of the superlevel sets, computed on the small
graph of steepest-ascent basins (one node per maximum) with a maximum spanning tree that
scipy builds in C. The automatic endpoints keep the maxima of the distance from the head
whose persistence exceeds a fraction of the mesh's size.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import minimum_spanning_tree

from skelframe_plugins.lib.extrema import sos_rank

__all__ = ["ascent_basins", "max_persistence", "persistent_maxima"]


def ascent_basins(adjacency: sp.spmatrix, rank: np.ndarray) -> np.ndarray:
    """The local maximum that steepest ascent reaches from every vertex.

    Parameters
    ----------
    adjacency : (n, n) sparse
        Symmetric edge graph.
    rank : (n,) int64
        A permutation: the order of the vertices (simulation of simplicity).

    Returns
    -------
    basin : (n,) int64
        ``basin[v]`` is the maximum at the end of the path that always steps to the highest
        neighbour; ``basin[m] == m`` exactly for the local maxima (and isolated vertices).
    """
    A = sp.csr_matrix(adjacency)
    n = A.shape[0]
    r = np.asarray(rank, dtype=np.int64)
    by_rank = np.empty(n, dtype=np.int64)
    by_rank[r] = np.arange(n)
    hi = np.full(n, -1, dtype=np.int64)
    has = np.diff(A.indptr) > 0
    if A.nnz:
        hi[has] = np.maximum.reduceat(r[A.indices], A.indptr[:-1][has])
    up = np.where(hi > r, by_rank[np.maximum(hi, 0)], np.arange(n))
    # pointer jumping: each pass doubles the length of the path followed, so log2(longest
    # ascent) vectorised passes instead of a per-vertex walk
    while True:
        nxt = up[up]
        if np.array_equal(nxt, up):
            return up
        up = nxt


def max_persistence(adjacency: sp.spmatrix, values: np.ndarray, rank: np.ndarray | None = None):
    """Persistence of every local maximum of ``values`` (superlevel-set merge tree, elder rule).

    The superlevel set ``rank >= t`` holds, with every vertex, its whole steepest-ascent
    path, so it is connected inside each ascent basin; two basins join at level ``t`` exactly
    when a chain of edges between basins, each with ``min(rank) >= t``, links them. The merge
    tree is therefore that of the small graph of basins, with one edge per pair of touching
    basins weighted by its highest crossing: a maximum spanning tree of it (scipy, in C) and
    a union-find over its ``a - 1`` edges (``a`` = number of maxima) give every death. Only
    that last loop is Python, and it is as long as the list of maxima, not of vertices.

    Parameters
    ----------
    adjacency : (n, n) sparse
        Edge graph (``Mesh.adjacency``); it may have several components.
    values : (n,) float64
        Finite values, compared as ``(value, id)``.
    rank : (n,) int64, optional
        The ``(value, id)`` order of ``values`` if already known (:func:`sos_rank`).

    Returns
    -------
    maxima : (a,) int64
        Local maxima, by decreasing persistence (ties: by vertex id).
    persistence : (a,) float64
        ``values[max] - values[saddle]``; ``inf`` for the highest maximum of each component.
    elder : (a,) int64
        The maximum it merges into at its saddle (the oldest of all that meet there), -1 for
        a component's highest.
    saddle : (a,) int64
        The vertex where it merges, -1 for a component's highest.
    """
    f = np.asarray(values, dtype=np.float64)
    n = len(f)
    rank = sos_rank(f) if rank is None else np.asarray(rank, dtype=np.int64)
    by_rank = np.empty(n, dtype=np.int64)
    by_rank[rank] = np.arange(n)
    basin = ascent_basins(adjacency, rank)
    maxs = np.flatnonzero(basin == np.arange(n))
    a = len(maxs)
    label = np.full(n, -1, dtype=np.int64)
    label[maxs] = np.arange(a)
    # edges between two basins, weighted by the rank at which they enter the superlevel set
    A = sp.triu(sp.csr_matrix(adjacency), k=1).tocoo()
    ba, bb = label[basin[A.row]], label[basin[A.col]]
    cross = ba != bb
    lo, hi = np.minimum(ba[cross], bb[cross]), np.maximum(ba[cross], bb[cross])
    w = np.minimum(rank[A.row[cross]], rank[A.col[cross]])
    # keep the highest crossing of each pair of basins (sort by pair, then by weight)
    key = lo * np.int64(max(a, 1)) + hi
    o = np.lexsort((w, key))
    last = np.r_[key[o][1:] != key[o][:-1], True] if len(o) else np.zeros(0, dtype=bool)
    o = o[last]
    lo, hi, w = lo[o], hi[o], w[o]
    death_elder = np.full(a, -1, dtype=np.int64)
    death_saddle = np.full(a, -1, dtype=np.int64)
    if len(w):
        # maximum spanning tree == minimum spanning tree on n - w (weights must be > 0)
        T = minimum_spanning_tree(sp.coo_matrix(((n - w).astype(np.float64), (lo, hi)),
                                                shape=(a, a))).tocoo()
        tw = n - np.rint(T.data).astype(np.int64)
        o = np.lexsort((T.col, T.row, -tw))
        parent = list(range(a))
        top = list(range(a))                      # the oldest maximum of each root
        rk = rank[maxs].tolist()

        def find(x):
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        died: list[tuple[int, int]] = []
        rows, cols, ws = T.row[o].tolist(), T.col[o].tolist(), tw[o].tolist()
        for i, (p, q, s) in enumerate(zip(rows, cols, ws)):
            rp, rq = find(p), find(q)
            if rk[top[rp]] < rk[top[rq]]:
                rp, rq = rq, rp
            died.append((top[rq], s))                 # the younger maximum dies at this saddle
            parent[rq] = rp
            if i + 1 == len(ws) or ws[i + 1] != s:
                # all merges at this saddle done: each one died into the oldest that met here
                for d, _s in died:
                    death_elder[d] = top[find(d)]
                    death_saddle[d] = by_rank[s]
                died = []
    sad = death_saddle
    pers = np.where(sad >= 0, f[maxs] - f[np.maximum(sad, 0)], np.inf)
    k = np.lexsort((maxs, -pers))
    return maxs[k], pers[k], np.where(death_elder >= 0, maxs[np.maximum(death_elder, 0)], -1)[k], sad[k]


def persistent_maxima(adjacency, values, threshold: float, saddles: bool = False):
    """Maxima with persistence >= ``threshold``, and where each dropped one is clustered.

    Returns
    -------
    kept : (k,) int64
        By decreasing persistence.
    kept_persistence : (k,) float64
    clusters : dict
        Dropped maximum id -> kept maximum id it merges into (following elders).
    dropped_persistence : dict
        Dropped maximum id -> its persistence.
    kept_saddles : (k,) int64
        Only with ``saddles``: the vertex where each kept maximum merges into an elder one
        (the base of its protrusion), -1 for a component's highest.
    """
    maxs, pers, eld, sad = max_persistence(adjacency, values)
    keep = pers >= threshold
    kept = set(maxs[keep].tolist())
    elder = dict(zip(maxs.tolist(), eld.tolist()))
    clusters, dropped = {}, {}
    for m, p in zip(maxs[~keep].tolist(), pers[~keep].tolist()):
        e = m
        while e not in kept and elder.get(e, -1) >= 0:
            e = elder[e]
        clusters[m] = e
        dropped[m] = p
    if saddles:
        return maxs[keep], pers[keep], clusters, dropped, sad[keep]
    return maxs[keep], pers[keep], clusters, dropped
