"""Filtering of a contour graph (paper section 2.3): σ contraction and β leaf pruning.

Each arc weighs the share of the function's range it spans,
``δ = (f_hi - f_lo) / (max f - min f)``. Interior arcs (neither end a leaf) lighter than σ
are contracted, which merges the several saddles that a symmetric morphology splits into
(figure 3); leaf arcs lighter than β are removed, lightest first, re-examining after every
removal (figure 4: without the order the whole graph can vanish). Every operation is
appended to a history, which is the multiresolution sequence of the graph.
"""
from __future__ import annotations

import heapq

import networkx as nx
import numpy as np

__all__ = ["arc_weight", "contract_interior", "prune_leaves", "auto_threshold",
           "splice_node", "graph_range", "break_loops", "multiresolution"]


def graph_range(G: nx.MultiGraph) -> float:
    """max f - min f over the nodes (1.0 for a graph of one level)."""
    f = [d["f"] for _, d in G.nodes(data=True)]
    r = (max(f) - min(f)) if f else 0.0
    return r if r > 0 else 1.0


def arc_weight(e: dict, frange: float) -> float:
    """The paper's δ of an arc, from the levels of its own two ends."""
    return abs(e["f_hi"] - e["f_lo"]) / frange


def arc_parts(e: dict) -> tuple:
    """The ``(tris, span)`` arrays an arc's own were concatenated from, in order (the arc's
    own pair for an arc of the Reeb graph): equal parts mean equal arrays, so a result cut
    from one arc's triangles can be reused for another (see ``contacts.unglue_contacts``)."""
    return e.get("parts") or ((e["tris"], e["span"]),)


def splice_node(G: nx.MultiGraph, u) -> tuple | None:
    """Replace a node of degree 2 (two distinct arcs) by one arc; returns the new arc key."""
    arcs = list(G.edges(u, keys=True, data=True))
    if len(arcs) != 2 or any(x == u for _, x, _, _ in arcs):
        return None
    (_, x, _, e1), (_, y, _, e2) = arcs
    lo_e, hi_e = (e1, e2) if e1["f_lo"] <= e2["f_lo"] else (e2, e1)
    a = x if lo_e is e1 else y
    b = y if lo_e is e1 else x
    attrs = dict(lo=a, hi=b, f_lo=min(e1["f_lo"], e2["f_lo"]), f_hi=max(e1["f_hi"], e2["f_hi"]),
                 tris=np.concatenate([lo_e["tris"], hi_e["tris"]]),
                 span=np.concatenate([lo_e["span"], hi_e["span"]]),
                 parts=arc_parts(lo_e) + arc_parts(hi_e))
    G.remove_node(u)
    k = G.add_edge(a, b, **attrs)
    return (a, b, k)


def _merge_nodes(G: nx.MultiGraph, keep, gone) -> None:
    """Move every arc of ``gone`` onto ``keep`` and merge their members."""
    dk, dg = G.nodes[keep], G.nodes[gone]
    dk["members"] = sorted(set(dk.get("members", [dk["vertex"]])) | set(dg.get("members", [dg["vertex"]])))
    dk["kind"] = "saddle"
    for _, x, k, e in list(G.edges(gone, keys=True, data=True)):
        e = dict(e)
        for end in ("lo", "hi"):
            if e[end] == gone:
                e[end] = keep
        other = keep if x == gone else x
        G.add_edge(keep, other, **e)
    G.remove_node(gone)


def contract_interior(G: nx.MultiGraph, sigma: float, history: list, protected=()) -> int:
    """Contract interior arcs lighter than ``sigma``, lightest first; returns the count.

    The node nearer the head in ``f`` absorbs the other. Self-loops that appear (a handle
    whose two arcs were both lighter than σ) are dropped, since they span less than σ.
    """
    frange = graph_range(G)
    done = 0
    while True:
        best = None
        for u, v, k, e in G.edges(keys=True, data=True):
            if u == v or G.degree(u) < 2 or G.degree(v) < 2:
                continue
            w = arc_weight(e, frange)
            if w < sigma and (best is None or (w, u, v, k) < best[0]):
                best = ((w, u, v, k), e)
        if best is None:
            break
        (w, u, v, k), e = best
        keep, gone = (u, v) if G.nodes[u]["f"] <= G.nodes[v]["f"] else (v, u)
        if gone in protected:
            keep, gone = gone, keep
        G.remove_edge(u, v, k)
        _merge_nodes(G, keep, gone)
        history.append({"op": "contract", "weight": round(float(w), 6), "kept": keep, "merged": gone})
        done += 1
        for _, _, kk in [x for x in G.edges(keep, keys=True) if x[0] == x[1]]:
            G.remove_edge(keep, keep, kk)
            history.append({"op": "drop_loop", "weight": round(float(w), 6), "node": keep})
    return done


def prune_leaves(G: nx.MultiGraph, beta: float, history: list, protected=(), keep=None) -> list:
    """Remove leaf arcs lighter than ``beta`` in increasing order of weight.

    With ``keep`` (a set of nodes), every leaf *not* in it is removed whatever its weight,
    still lightest first: the leaves that no endpoint accounts for.

    After each removal, a node left with two arcs is spliced into one arc, which may itself
    become a lighter leaf arc; so the heap is refreshed as the graph changes.

    Returns
    -------
    list of int
        Mesh vertices of the leaves removed.
    """
    frange = graph_range(G)
    removed = []
    heap = []

    def push_leaf(x):
        if x in G and G.degree(x) == 1 and x not in protected:
            (_, y, k, e), = G.edges(x, keys=True, data=True)
            heapq.heappush(heap, (arc_weight(e, frange), x, y, k))

    for x in sorted(G.nodes):
        push_leaf(x)
    while heap:
        w, x, y, k = heapq.heappop(heap)
        if w >= beta and (keep is None or x in keep):
            continue
        if x not in G or G.degree(x) != 1 or not G.has_edge(x, y, k):
            continue
        G.remove_node(x)
        removed.append(x)
        history.append({"op": "prune", "weight": round(float(w), 6), "leaf": x})
        if y in protected:
            continue
        if G.degree(y) == 2:
            new = splice_node(G, y)
            if new:
                history.append({"op": "splice", "weight": round(float(w), 6), "node": y})
                push_leaf(new[0])
                push_leaf(new[1])
        elif G.degree(y) == 1:
            push_leaf(y)
    return removed


def auto_threshold(weights, cap: float, min_ratio: float = 8.0) -> float:
    """σ or β from the weight distribution: the widest gap among the light arcs.

    Useless arcs weigh much less than the others (paper section 2.3). Sort the weights,
    look for the largest ratio between consecutive weights below ``cap``; if it is at least
    ``min_ratio`` the threshold is the geometric mean of the two, otherwise nothing is
    clearly useless and the threshold is 0.
    """
    w = np.sort(np.asarray([x for x in weights if x > 0], dtype=float))
    if len(w) < 2:
        return 0.0
    best, thr = 0.0, 0.0
    for a, b in zip(w[:-1], w[1:]):
        if a >= cap:
            break
        r = b / a
        if r > best:
            best, thr = r, float(np.sqrt(a * b))
    return thr if best >= min_ratio and thr < cap else 0.0


def break_loops(G: nx.MultiGraph, history: list) -> list:
    """Turn the graph into a tree by removing, in each cycle, its lightest arc.

    A maximum spanning tree (weights δ) keeps the heaviest arcs. Returns the removed arcs
    as ``(lo vertex, hi vertex, weight)``. Leaves this creates stay (they are where the
    handle was cut, for example a hand resting on a hip).
    """
    if G.number_of_edges() - G.number_of_nodes() + nx.number_connected_components(G) == 0:
        return []
    frange = graph_range(G)
    H = nx.Graph()
    H.add_nodes_from(G.nodes)
    best = {}
    for u, v, k, e in G.edges(keys=True, data=True):
        w = arc_weight(e, frange)
        key = (min(u, v), max(u, v))
        if u != v and (key not in best or w > best[key][0]):
            best[key] = (w, k)
    for (u, v), (w, k) in best.items():
        H.add_edge(u, v, weight=w, key=k)
    T = nx.maximum_spanning_tree(H, weight="weight")
    keepk = {(min(u, v), max(u, v)): d["key"] for u, v, d in T.edges(data=True)}
    cut = []
    for u, v, k, e in list(G.edges(keys=True, data=True)):
        if keepk.get((min(u, v), max(u, v))) != k:
            w = arc_weight(e, frange)
            G.remove_edge(u, v, k)
            cut.append((int(G.nodes[u]["vertex"]), int(G.nodes[v]["vertex"]), round(float(w), 6)))
            history.append({"op": "cut_loop", "weight": round(float(w), 6), "arc": [u, v]})
    return cut


def multiresolution(G: nx.MultiGraph, protected=()) -> list[tuple[float, nx.MultiGraph]]:
    """The multiresolution sequence of section 2.3: remove every arc, lightest first.

    At each step the lightest arc goes: a leaf arc is pruned (its leaf removed, a node left
    with two arcs spliced), an interior arc is contracted. The sequence ends when one arc (or
    one node) is left.

    Parameters
    ----------
    G : networkx.MultiGraph
        A contour graph (not modified).
    protected : set
        Nodes never removed (the head).

    Returns
    -------
    list of (float, networkx.MultiGraph)
        ``(weight of the arc removed, the graph after the step)``, the input first with
        weight 0; graphs share their arcs' arrays with ``G``.
    """
    H = G.copy()
    frange = graph_range(H)
    out = [(0.0, H.copy())]
    while H.number_of_edges() > 1:
        arcs = [(arc_weight(e, frange), u, v, k) for u, v, k, e in H.edges(keys=True, data=True)]
        w, u, v, k = min(arcs)
        if u == v:
            H.remove_edge(u, v, k)
        elif H.degree(u) == 1 and u not in protected or H.degree(v) == 1 and v not in protected:
            leaf, other = (u, v) if H.degree(u) == 1 and u not in protected else (v, u)
            H.remove_node(leaf)
            if H.degree(other) == 2 and other not in protected:
                splice_node(H, other)
        else:
            keep, gone = (u, v) if H.nodes[u]["f"] <= H.nodes[v]["f"] else (v, u)
            if gone in protected:
                keep, gone = gone, keep
            H.remove_edge(u, v, k)
            _merge_nodes(H, keep, gone)
        out.append((round(float(w), 6), H.copy()))
    return out
