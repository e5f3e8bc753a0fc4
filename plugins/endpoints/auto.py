"""Endpoint detector ``auto``: the extremities are the persistent maxima of the distance from the head.

Method, and why:

1. ``d`` = Dijkstra surface distance from the head (the paper's Dirichlet values, section 2.2):
   limbs, tail, ears stick out, so their tips are local maxima of ``d``.
2. Topological persistence of those maxima, from the merge tree of the superlevel sets of
   ``d`` (elder rule: a union-find over a maximum spanning tree, which scipy builds in C, of
   the small graph of steepest-ascent basins, one per maximum, see :func:`max_persistence`).
   A maximum's persistence is the height of
   its bump above the saddle where it meets an older one: the length of the protrusion it
   tips. Keeping maxima whose persistence exceeds ``persistence * mesh.scale`` drops the
   bumps of a hoof or a paw and keeps the limbs; each dropped maximum is *clustered* into the
   elder maximum it merges with (the tip of the same limb), recorded in ``info``.
3. Verification against the field that will be solved with them: the Laplace problem is
   solved with the candidates (with the Laplacian, solver and ordering of the run's field
   stage when it has those parameters, as ``harmonic`` does; the defaults otherwise), and a
   candidate that is not a
   strict local maximum of it (two tips on one limb, or a tip whose distance is lower than
   the field around it) is dropped, lowest persistence first, and the field solved again,
   until every endpoint is one. So every returned endpoint is a leaf of the contour graph by
   construction, not by luck (docs/field-and-endpoints.md). The Laplacian and the final
   solution are kept in the run's context (:class:`skelframe.context.RunContext`), so the
   field stage that follows reuses them.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import minimum_spanning_tree

from skelframe import hookimpl
from skelframe.artifacts import Endpoints
from skelframe.errors import StageError
from skelframe.context import RunContext
from skelframe.stages import EndpointDetector

from skelframe_plugins.lib.extrema import is_strict_max, sos_rank
from skelframe_plugins.lib.extrema_repair import remove_free_extrema
from skelframe_plugins.lib.laplacian import (DEFAULT_FIELD, LAPLACIANS, ORDERINGS, SOLVERS, DirichletFactor,
                                             check_reachable, factor_order, laplacian, remember_solution)
from skelframe_plugins.lib.geodesic import check_vertex, surface_distance

__all__ = ["AutoEndpoints", "ascent_basins", "max_persistence", "persistent_maxima"]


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


def persistent_maxima(adjacency, values, threshold: float):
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
    """
    maxs, pers, eld, _ = max_persistence(adjacency, values)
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
    return maxs[keep], pers[keep], clusters, dropped


class AutoEndpoints(EndpointDetector):
    """Extremities = persistent maxima of the surface distance from the head, checked against the harmonic field."""

    name = "auto"

    def __init__(self, persistence: float = 0.04, verify: bool = True):
        self.persistence = persistence
        self.verify = verify

    def validate(self):
        self._check(isinstance(self.persistence, (int, float)) and not isinstance(self.persistence, bool)
                    and 0 <= self.persistence < 1, "persistence",
                    "a number in [0, 1) (fraction of the mesh's largest bounding-box side)")
        self._check(isinstance(self.verify, bool), "verify", "true or false")

    def run(self, mesh, head, context=None):
        self.validate()
        context = RunContext.ensure(context)
        head = check_vertex(mesh, head, "head vertex")
        d = surface_distance(mesh, head)
        reach = np.isfinite(d)
        # other components can hold no extremity of this skeleton: give them a value below
        # every reachable one so they merge into nothing and yield no maximum we keep
        dd = np.where(reach, d, -1.0)
        thr = float(self.persistence) * mesh.scale
        kept, kp, clusters, dropped = persistent_maxima(mesh.adjacency, dd, thr)
        ok = reach[kept] & (kept != head)
        kept, kp = kept[ok], kp[ok]
        if len(kept) == 0:
            raise StageError("auto endpoints: no extremity found (the distance from the head has "
                             "no maximum away from it); give endpoints.vertices with endpoints.name = \"manual\"")
        rejected = []
        if self.verify:
            kept, kp = _verify_candidates(mesh, head, d, kept, kp, rejected,
                                          _solve_params(context.stage("field")), context.store(mesh))
        # stable output order: by vertex id
        o = np.argsort(kept)
        kept, kp = kept[o], kp[o]
        info = {
            "threshold": thr,
            "persistence_fraction": float(self.persistence),
            "persistence": {str(int(v)): _num(p) for v, p in zip(kept, kp)},
            "clusters": {str(int(m)): int(e) for m, e in sorted(clusters.items())
                         if reach[m] and dropped[m] > 0},
            "dropped_persistence": {str(int(m)): _num(dropped[m]) for m in sorted(clusters)
                                    if reach[m] and dropped[m] > 0},
            "rejected": rejected,
            "unreachable_vertices": int(np.count_nonzero(~reach)),
        }
        return Endpoints(head, kept, d[kept], method=self.name, info=info)


def _solve_params(field_stage) -> SimpleNamespace:
    """The Laplace solve to check the candidates with: the ``laplacian``, ``solver`` and
    ``ordering`` parameters of the run's field stage where it has them (valid values only),
    the library's defaults otherwise (another field, or a detector run on its own)."""
    params = field_stage.get_params() if field_stage is not None else {}
    choices = {"laplacian": LAPLACIANS, "solver": SOLVERS, "ordering": ORDERINGS}
    return SimpleNamespace(**{k: params[k] if params.get(k) in allowed else getattr(DEFAULT_FIELD, k)
                              for k, allowed in choices.items()})


def _verify_candidates(mesh, head, d, kept, kp, rejected, field, store):
    """Drop candidates until each is a strict maximum of the harmonic field solved with them.

    The Laplacian is factored once for all candidates; dropping one frees its vertex through
    :meth:`DirichletFactor.solve_freed` (no new factorisation), and the final raw solution is
    kept in ``store`` (the run's store of ``mesh``) so the field stage that follows does not
    solve it again. ``field``: the solve's ``laplacian``, ``solver`` and ``ordering``.
    """
    check_reachable(mesh.adjacency, np.concatenate([[head], kept]).astype(np.int64), mesh.components)
    L = laplacian(mesh, field.laplacian, store)
    fixed = np.concatenate([[head], kept]).astype(np.int64)
    vals = np.concatenate([[0.0], d[kept]])
    fac = DirichletFactor(L, fixed, field.solver,
                          factor_order(mesh, field.laplacian, field.solver, field.ordering, store))
    freed: list[int] = []
    while True:
        raw = fac.solve_freed(vals, freed)
        alive = np.array([i for i in range(1, len(fixed)) if i not in freed], dtype=np.int64)
        cons = fixed[np.concatenate([[0], alive])]
        f, rank, _ = remove_free_extrema(mesh.adjacency, raw, cons)
        bad = ~is_strict_max(mesh.adjacency, f, fixed[alive], rank=rank)
        if not bad.any():
            break
        # drop the least persistent failure only: removing one tip of a limb
        # usually turns its twin back into a maximum
        i = int(alive[np.flatnonzero(bad)[-1]])
        rejected.append({"vertex": int(fixed[i]), "persistence": _num(kp[i - 1]),
                         "reason": "not a strict maximum of the harmonic field"})
        freed.append(i)
        if len(freed) == len(kept):
            raise StageError("auto endpoints: no candidate is a maximum of the harmonic field")
    keep = alive - 1
    remember_solution(store, field.laplacian, field.solver, fixed[np.concatenate([[0], alive])],
                      vals[np.concatenate([[0], alive])], raw, field.ordering)
    return kept[keep], kp[keep]


def _num(x) -> float | None:
    """JSON-safe float: ``None`` for the infinite persistence of the highest maximum."""
    x = float(x)
    return x if np.isfinite(x) else None


@hookimpl
def register_endpoint_detectors(register):
    register(AutoEndpoints)
