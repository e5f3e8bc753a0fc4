"""Free extrema removed from a vertex function by reordering, so that only constrained vertices are extrema.

The harmonic field's guarantee (docs/field-and-endpoints.md): on the mesh's own edge graph,
the connectivity the Reeb graph is built on, no vertex other than a constrained one is a
local extremum of the repaired order. Symbolic: it reorders ranks, never nudges floats.
"""
from __future__ import annotations

import heapq

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

from skelframe.errors import StageError
from skelframe.uniq import unique_ints
from skelframe_plugins.lib.extrema import free_extrema, is_strict_max, is_strict_min, sos_rank

__all__ = ["remove_free_extrema"]


def _st_order(nbrs: dict, s, t) -> list:
    """An st-numbering of a biconnected graph (Tarjan 1986): every vertex other than ``s`` and
    ``t`` has a neighbour before it and a neighbour after it. ``nbrs`` maps each node to its
    neighbour list and must hold the edge ``s - t``. Returns the nodes in order, ``s`` first.
    """
    # iterative DFS from s whose first tree edge is s -> t
    pre, parent, order, low = {s: 0}, {}, [s], {}
    first = [t] + [w for w in nbrs[s] if w != t]
    stack = [(s, iter(first))]
    while stack:
        v, it = stack[-1]
        for w in it:
            if w not in pre:
                pre[w] = len(order)
                order.append(w)
                parent[w] = v
                stack.append((w, iter(nbrs[w])))
                break
        else:
            stack.pop()
            lv = v
            for w in nbrs[v]:           # all visited by now (depth-first)
                cand = low[w] if parent.get(w) == v else w
                if pre[cand] < pre[lv]:
                    lv = cand
            low[v] = lv
    if len(order) < 2 or order[1] != t:
        return order
    nxt, prv = {s: t, t: None}, {t: s, s: None}
    sign = {s: -1}
    for v in order[2:]:
        p = parent[v]
        if sign.get(low[v], 1) == -1:          # insert v before p
            a = prv[p]
            nxt[a], prv[v], nxt[v], prv[p] = v, a, p, v
            sign[p] = 1
        else:                                   # insert v after p
            b = nxt[p]
            nxt[p], prv[v], nxt[v] = v, p, b
            if b is not None:
                prv[b] = v
            sign[p] = -1
    out, v = [], s
    while v is not None:
        out.append(v)
        v = nxt[v]
    return out


def _st_pass(A: sp.csr_matrix, g: np.ndarray, seeds: np.ndarray, up: bool, span: float,
             extrema: np.ndarray | None = None):
    """Remove every free minimum (``up=True``, values rise) or maximum (``up=False``), in place,
    creating no extremum of the other kind.

    Described for the minima (the maxima are the mirror image). The "stuck" vertices have no
    strictly descending edge path to a seed (:func:`_stuck_vertices`). They split into
    connected regions R. Each R has a pass p, its lowest outside neighbour; every other
    outside neighbour is higher than its neighbours in R (a lower one would give them a way
    down). R moves into the band just above p and below the
    next outside neighbour, ordered by an st-numbering of R plus p as the source and a
    virtual sink joined to the vertices of R that have a higher outside neighbour. Then every
    vertex of R has a lower neighbour (toward p) and a higher one (inside R or outside). A
    vertex outside R keeps its value and both its neighbours: its way down never crosses a
    stuck vertex, and a stuck neighbour that rises was already above it. The st-numbering
    exists because the edge graph of a closed surface is 2-connected (a cut vertex of
    R + source + sink would be one of the mesh).

    ``extrema``: the free minima (``up``) or maxima of ``g`` as it is, when the caller knows
    them (sorted or not); computed otherwise.

    Returns (vertices changed, regions).
    """
    sgn = 1 if up else -1
    indptr, indices = A.indptr, A.indices
    stuck = _stuck_vertices(A, g, seeds, up, extrema)
    if len(stuck) == 0:
        return 0, 0
    ncomp, lab = connected_components(A[stuck][:, stuck], directed=False)
    changed = 0
    key = (lambda u: (g[u], u)) if up else (lambda u: (-g[u], -u))
    for c in range(ncomp):
        region = stuck[lab == c].tolist()
        rset = set(region)
        outside = sorted({u for v in region for u in indices[indptr[v]:indptr[v + 1]].tolist()
                          if u not in rset}, key=key)
        p = outside[0]
        # outside neighbours with exactly p's value join p as the source side (none when the
        # values are ranks, as remove_free_extrema passes them)
        base = {u for u in outside if g[u] == g[p]}
        rest = [u for u in outside if u not in base]
        if not rest:
            raise StageError(f"harmonic: the {len(region)} vertices around vertex {region[0]} are "
                             f"cut off by vertex {p} alone: the edge graph is not 2-connected there "
                             f"(a pinched, non-manifold vertex?); repair the mesh first")
        nxt = rest[0]
        T = -1                                        # the virtual sink
        nbrs = {T: [p], p: [T]}
        for v in region:
            nv = []
            for u in indices[indptr[v]:indptr[v + 1]].tolist():
                if u in rset:
                    nv.append(u)
                elif u in base:
                    if p not in nv:
                        nv.append(p)
                        nbrs[p].append(v)
                elif T not in nv:
                    nv.append(T)
                    nbrs[T].append(v)
            nbrs[v] = nv
        # the order the values already have, nearest the pass first, when it is valid (the
        # usual case, and the one that changes the least); an st-numbering otherwise
        seq = [p] + sorted(region, key=lambda v: key(v)) + [T]
        if not _is_st(seq, nbrs):
            seq = _st_order(nbrs, p, T)
        inner = seq[1:-1]
        if seq[-1] != T or len(inner) != len(region) or not _is_st(seq, nbrs):
            raise StageError(f"harmonic: cannot order the {len(region)} vertices around vertex "
                             f"{region[0]}: the edge graph is not 2-connected there (a pinched, "
                             f"non-manifold vertex?); repair the mesh first")
        # values along the order, in the pass's direction (h = sgn * g rises from p).
        # First try: every vertex keeps its value when it is already past its predecessor,
        # else steps just past it, staying short of one of its own outside neighbours. If
        # that runs out of room, the band: R spread evenly between p and the next outside
        # neighbour, which always has room (it is how the argument above is stated).
        hp = sgn * float(g[p])
        hn = sgn * float(g[nxt]) if nxt is not None else np.inf
        m = len(inner)
        eps = 1e-6 * span if span > 0 else 1e-6
        out = _place_minimal(inner, g, sgn, hp, hn, eps, rset, base, indptr, indices)
        if out is None:
            gap = (hn - hp) if np.isfinite(hn) else max(span, 1.0)
            out = (hp + gap * (np.arange(1, m + 1) / (m + 1))).tolist()
            if not (np.all(np.diff(np.r_[hp, out]) > 0) and out[-1] < hn):
                raise StageError(f"harmonic: no room in floating point next to vertex {p} to "
                                 f"order {m} vertices (between {sgn * hp!r} and {sgn * hn!r})")
        for v, x in zip(inner, out):
            if sgn * x != g[v]:
                g[v] = sgn * x
                changed += 1
    return changed, ncomp


def _stuck_vertices(A: sp.csr_matrix, g: np.ndarray, seeds: np.ndarray, up: bool,
                    extrema: np.ndarray | None = None) -> np.ndarray:
    """The vertices (sorted by id) with no edge path to a seed that strictly descends
    (``up``; ascends otherwise) in ``(value, id)`` order.

    A vertex is stuck iff it is not a seed and each of its lower neighbours is stuck (then
    the lowest stuck vertices are the free minima). So the set grows from the free minima
    ``extrema`` upward in ``(value, id)`` order (a heap): by the time a vertex is popped,
    all of its lower neighbours are decided. That touches only the stuck vertices and their
    neighbours (a handful, usually). Past a fraction of the mesh, or when a value is NaN, the
    set is found globally instead, as the complement of a breadth-first search in C from
    the seeds along strictly ascending edges; both give the same set (the tests compare
    them). ``A`` is symmetric (``Mesh.adjacency``).
    """
    n = len(g)
    indptr, indices = A.indptr, A.indices
    if extrema is None:
        mins, maxs = free_extrema(A, g, seeds)
        extrema = mins if up else maxs
    extrema = np.asarray(extrema, dtype=np.int64)
    if len(extrema) == 0:
        return np.zeros(0, dtype=np.int64)      # every descending path ends at a seed
    if not np.isnan(g).any():
        stuck = _grow_stuck(indptr, indices, g, seeds, up, extrema, max(2000, n // 25))
        if stuck is not None:
            return stuck
    sgn = 1 if up else -1
    rank = sos_rank(g)
    src = np.repeat(np.arange(n), np.diff(indptr))
    way = (sgn * rank[indices]) > (sgn * rank[src])  # src -> nbr goes away from the seeds
    rows = np.concatenate([src[way], np.full(len(seeds), n)])
    cols = np.concatenate([indices[way], seeds])
    G = sp.csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n + 1, n + 1))
    reached = np.zeros(n + 1, dtype=bool)
    reached[breadth_first_order(G, n, directed=True, return_predecessors=False)] = True
    return np.flatnonzero(~reached[:n])


def _grow_stuck(indptr, indices, g, seeds, up: bool, extrema, limit: int):
    """The stuck set of :func:`_stuck_vertices` grown from the free extrema, or ``None`` past
    ``limit`` vertices. ``g`` holds no NaN."""
    seed = set(np.asarray(seeds, dtype=np.int64).tolist())
    if up:
        def key(u):
            return (float(g[u]), u)
    else:
        def key(u):
            return (-float(g[u]), -u)
    heap = [(key(v), v) for v in set(extrema.tolist()) if v not in seed]
    heapq.heapify(heap)
    stuck, done = set(), set()
    while heap:
        kv, v = heapq.heappop(heap)
        if v in done:
            continue
        done.add(v)
        nb = indices[indptr[v]:indptr[v + 1]].tolist()
        ks = [key(u) for u in nb]
        if any(k < kv and u not in stuck for u, k in zip(nb, ks)):
            continue                            # a lower neighbour has a way down: so has v
        stuck.add(v)
        if len(stuck) > limit:
            return None
        for u, k in zip(nb, ks):
            if k > kv and u not in done and u not in seed:
                heapq.heappush(heap, (k, u))
    return np.array(sorted(stuck), dtype=np.int64)


def _place_minimal(inner, g, sgn, hp, hn, eps, rset, base, indptr, indices):
    """Values (in ``h = sgn * g``) for ``inner`` in order that move each vertex the least, or
    ``None`` when a vertex would have to pass all of its outside neighbours."""
    out, prev, m = [], hp, len(inner)
    for k, v in enumerate(inner):
        h0 = sgn * float(g[v])
        if h0 > prev:
            x = h0
        else:
            x = prev + min(eps, (hn - prev) / (m - k + 1)) if np.isfinite(hn) else prev + eps
            nb = [sgn * float(g[u]) for u in indices[indptr[v]:indptr[v + 1]].tolist()
                  if u not in rset and u not in base]
            if nb and not x < max(nb):
                return None
        if not x > prev:
            return None
        out.append(x)
        prev = x
    return out


def _is_st(seq: list, nbrs: dict) -> bool:
    pos = {v: i for i, v in enumerate(seq)}
    for v in seq[1:-1]:
        ps = [pos[u] for u in nbrs[v]]
        if not ps or min(ps) > pos[v] or max(ps) < pos[v]:
            return False
    return True


def remove_free_extrema(adjacency: sp.spmatrix, values: np.ndarray, constrained: np.ndarray):
    """Make every free vertex have a lower and a higher neighbour, reordering minimally.

    Parameters
    ----------
    adjacency : (n, n) sparse
        The edge graph the guarantee is for (``Mesh.adjacency``).
    values : (n,) float64
        The solved field.
    constrained : (k,) int64
        Vertices that keep their value and may be extrema (head and endpoints).

    Returns
    -------
    g : (n,) float64
        Repaired values, equal to ``values`` on ``constrained`` and on every vertex the
        repair did not move; non-decreasing along ``rank``.
    rank : (n,) int64 or None
        The repaired order (a permutation of ``0 .. n-1``): in it, no free vertex is a
        local extremum. Where ``g`` ties, ``rank`` says which vertex comes first. None when
        nothing needed a repair: the order is then the ``(value, id)`` order of ``g``.
    report : dict
        ``extrema_before`` (free minima / maxima of the input), ``filled`` / ``carved``
        (vertices moved by each pass), ``regions`` (stuck regions reordered), ``touched``
        (vertices whose value changed) and ``max_change`` (largest absolute change divided
        by the value range).

    Notes
    -----
    The repair is symbolic, as simulation of simplicity is: it works on the ``(value, id)``
    order of the vertices, not on their floating-point values, so it cannot run out of
    room between two values one ulp apart (solved fields have such near-ties). Two sweeps,
    none iterated, on the ranks (integers, so every gap holds any region):

    1. *fill*, :func:`_st_pass` upward: every free minimum goes, vertices only rise, to just
       above the pass of their pit (the least rise that empties it, as depression filling);
       no maximum is created.
    2. *carve*, the mirror, on the ranks after the fill: every free maximum goes, vertices
       only fall; no minimum is created.

    Flooding order alone is not enough: an epsilon fill leaves a maximum at the last vertex it
    floods, the mirrored epsilon carve a minimum, and alternating them (Tierny & Pascucci
    2012) cycles on a constant field. Ordering each moved region by an st-numbering is what
    makes one pass in each direction sufficient. The moved vertices then get values
    interpolated between the unmoved vertices before and after them in the new order
    (equal values where floating point has no room between those two: the order decides).
    The result is checked; a failure raises :class:`StageError` (only a non-2-connected
    edge graph, e.g. a pinched non-manifold vertex, can cause one).
    """
    A = adjacency if isinstance(adjacency, sp.csr_matrix) else sp.csr_matrix(adjacency)
    f = np.asarray(values, dtype=np.float64)
    n = len(f)
    seeds = unique_ints(np.asarray(constrained, dtype=np.int64).reshape(-1))
    # (value, id) comparisons without a sort: the usual answer is "nothing to repair"
    f_mins, f_maxs = free_extrema(A, f, seeds)
    before = {"minima": int(len(f_mins)), "maxima": int(len(f_maxs))}
    filled = carved = regions = 0
    g = f.copy()
    rank = None
    span = float(f.max() - f.min()) if n else 0.0
    if len(f_mins) or len(f_maxs):
        rank = sos_rank(f)
        order = _inverse(rank)
        h = rank.astype(np.float64)                 # exact integers: a gap of 1 between any two
        filled, r1 = _st_pass(A, h, seeds, True, float(n), extrema=f_mins)
        moved = h != rank
        if filled:
            # integers again, so the carve has room; only the moved vertices change places
            rank, order = _reorder(order, h, moved)
            h = rank.astype(np.float64)
            f_maxs = _extrema_near(A, rank, seeds, f_maxs, np.flatnonzero(moved), is_strict_max)
        h_fill = h.copy()
        carved, r2 = _st_pass(A, h, seeds, False, float(n), extrema=f_maxs)
        moved_carve = h != h_fill
        if carved:
            rank, order = _reorder(order, h, moved_carve)
        moved |= moved_carve
        regions = r1 + r2
        near = np.flatnonzero(moved)
        mins = _extrema_near(A, rank, seeds, f_mins, near, is_strict_min)
        maxs = _extrema_near(A, rank, seeds, f_maxs, near, is_strict_max)
        if len(mins) or len(maxs):
            raise StageError(f"harmonic: {len(mins)} free minima and {len(maxs)} free maxima remain "
                             f"after the repair (please report this mesh)")
        g = _values_along(f, rank, order, moved)
    diff = np.abs(g - f)
    report = {
        "extrema_before": before,
        "filled": int(filled),
        "carved": int(carved),
        "regions": int(regions),
        "touched": int(np.count_nonzero(diff)),
        "max_change": float(diff.max() / span) if span > 0 and n else 0.0,
    }
    return g, rank, report


def _inverse(rank: np.ndarray) -> np.ndarray:
    order = np.empty(len(rank), dtype=np.int64)
    order[rank] = np.arange(len(rank))
    return order


def _reorder(order: np.ndarray, h: np.ndarray, moved: np.ndarray):
    """The ``(h, id)`` order and rank when only the ``moved`` vertices changed value.

    The others keep their relative order (their values did not change), so the new order
    is theirs with the moved vertices merged in: O(n) array passes and a sort of the moved
    few, instead of a sort of all n. Gives exactly ``sos_rank(h)`` (the tests compare them).
    Requires the unmoved vertices' values to be distinct (they are ranks).
    """
    n = len(order)
    keep = order[~moved[order]]                       # unmoved, in order: h strictly increasing
    mv = np.flatnonzero(moved)
    mv = mv[np.lexsort((mv, h[mv]))]                  # moved, by (value, id)
    hk = h[keep]
    pos = np.searchsorted(hk, h[mv], side="left")
    # a moved value equal to an unmoved one goes after it when its id is larger
    tie = pos < len(keep)
    tie[tie] = (hk[pos[tie]] == h[mv[tie]]) & (keep[pos[tie]] < mv[tie])
    pos[tie] += 1
    new_order = np.insert(keep, pos, mv)
    rank = np.empty(n, dtype=np.int64)
    rank[new_order] = np.arange(n)
    return rank, new_order


def _extrema_near(A, rank, seeds, old, near, test) -> np.ndarray:
    """Free extrema (``test``: :func:`is_strict_min` / :func:`is_strict_max`) of ``rank``,
    given ``old``, the free extrema before the vertices ``near`` changed: whether a vertex
    is an extremum depends on it and its neighbours alone, so only those are looked at."""
    if len(near) == 0:
        return np.sort(np.asarray(old, dtype=np.int64))
    around = unique_ints(np.concatenate([near, A[near].indices.astype(np.int64)]))
    around = around[~np.isin(around, seeds)]
    old = np.asarray(old, dtype=np.int64)
    kept = old[~np.isin(old, around)]
    found = around[test(A, None, around, rank=rank)] if len(around) else around
    return np.sort(np.concatenate([kept, found]))


def _values_along(f: np.ndarray, rank: np.ndarray, order: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """Values for the new order: ``f`` where not ``moved``, else spread evenly between the
    unmoved vertices just before and after in the order (non-decreasing along it).

    The unmoved vertices keep their relative order through the repair, so their values are
    already non-decreasing along ``rank``; IEEE rounding is monotone, so the interpolation
    keeps that, and the clip keeps rounding inside the bracket. Only the moved vertices are
    looked at (a search among the unmoved positions), not all n.
    """
    n = len(f)
    g = f.copy()
    mv = np.flatnonzero(moved)
    if len(mv) == 0 or len(mv) == n:
        return g
    unmoved_pos = np.flatnonzero(~moved[order])       # positions of unmoved vertices, sorted
    pos = rank[mv]
    j = np.searchsorted(unmoved_pos, pos)             # first unmoved position after each
    lo_pos = np.where(j > 0, unmoved_pos[np.maximum(j - 1, 0)], -1)
    hi_pos = np.where(j < len(unmoved_pos), unmoved_pos[np.minimum(j, len(unmoved_pos) - 1)], n)
    lo_pos, hi_pos = np.where(lo_pos >= 0, lo_pos, hi_pos), np.where(hi_pos < n, hi_pos, lo_pos)
    lo, hi = f[order[lo_pos]], f[order[hi_pos]]
    width = (hi_pos - lo_pos).astype(np.float64)
    t = np.divide(pos - lo_pos, width, out=np.zeros(len(mv)), where=width > 0)
    g[mv] = np.clip(lo + (hi - lo) * t, lo, hi)
    return g
