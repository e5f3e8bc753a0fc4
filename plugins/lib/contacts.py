"""Undo the handles that touching parts make: knees that meet, a hand resting on a hip.

With the head as the only minimum of the field, every contour splits as ``f`` grows, and a
*join* node (two contours merging into one) can only come from parts that touch. That is a
loop of the contour graph which is not anatomy. We unglue it: the arcs arriving at the join
from below (the separate parts) are paired with the arcs leaving it above by the distance
between their contour centres at the node, and each pair becomes one arc through a node of
its own; a part left without a partner ends there (the hand that touched the hip).

When the merged contour only lasts a short while (the two knees touch, then part again),
the join is followed by a short arc to a split node: we look through that bridge, so each
upper leg is paired with its own lower leg.
"""
from __future__ import annotations

import networkx as nx
import numpy as np

from skelframe_plugins.lib.contours import contour_centre
from skelframe_plugins.lib.graph_filter import arc_parts, arc_weight, graph_range, splice_node

__all__ = ["unglue_contacts"]


def arc_end_level(e: dict, node) -> float:
    return e["f_lo"] if e["lo"] == node else e["f_hi"]


def _arcs(G, u, side):
    """Arcs at ``u`` whose other end is below (``side="below"``) or above it."""
    end = "hi" if side == "below" else "lo"
    return [(x, k, e) for _, x, k, e in G.edges(u, keys=True, data=True) if x != u and e[end] == u]


def _centre(mesh, values, G, e, node, cache: dict | None = None) -> np.ndarray:
    level = arc_end_level(e, node)
    parts = arc_parts(e)
    # an arc is known by the arrays it was concatenated from: the copies of one graph share
    # them, and splicing the same arcs again concatenates the same parts in the same order
    key = (tuple(id(a) for pair in parts for a in pair), float(level))
    hit = cache.get(key) if cache is not None else None
    if hit is not None and all(a is b for pa, pb in zip(hit[0], parts) for a, b in zip(pa, pb)):
        c = hit[1]
    else:
        c, _ = contour_centre(mesh.vertices, mesh.faces, values, e["tris"], e["span"], level)
        if cache is not None:        # keep the arrays: their ids stay theirs while cached
            cache[key] = (parts, c)
    return mesh.vertices[G.nodes[node]["vertex"]] if c is None else c


def unglue_contacts(G: nx.MultiGraph, mesh, values: np.ndarray, protected=(), max_bridge: float = 0.2,
                    centres: dict | None = None) -> list:
    """Replace every join node of ``G`` (in place) as the module docstring says.

    Parameters
    ----------
    G : networkx.MultiGraph
        A contour graph (arc attributes ``lo``, ``hi``, ``f_lo``, ``f_hi``, ``tris``, ``span``).
    mesh : Mesh
    values : (n,) float64
        The field.
    protected : set
        Nodes to leave alone (the head).
    max_bridge : float
        Longest arc weight δ between a join and a split to look through.
    centres : dict, optional
        Contour centres already cut, for callers that unglue many variants of one graph on
        one field (the σ search scores each candidate this way): an arc's triangles are
        shared by the graph's copies, so a centre is cut once per arc and level.

    Returns
    -------
    list of dict
        One record per join undone: its vertex, how many parts met, how many ended there.
    """
    frange = graph_range(G)
    done = []
    next_id = max(G.nodes) + 1 if G.number_of_nodes() else 0
    skip = set(protected)
    for _ in range(4 * G.number_of_nodes() + 4):
        joins = sorted(u for u in G.nodes if u not in skip and len(_arcs(G, u, "below")) >= 2)
        if not joins:
            break
        j = joins[0]
        rec = {"vertex": int(G.nodes[j]["vertex"]), "bridged": False}
        above = _arcs(G, j, "above")
        if len(above) == 1:
            s, k, e = above[0]
            if (s not in protected and len(_arcs(G, s, "below")) == 1 and len(_arcs(G, s, "above")) >= 2
                    and arc_weight(e, frange) < max_bridge):
                # look through the short bridge: the split's upper arcs now start at j
                G.remove_edge(j, s, k)
                for _, x, kk, ee in list(G.edges(s, keys=True, data=True)):
                    ee = dict(ee)
                    ee["lo"] = j if ee["lo"] == s else ee["lo"]
                    ee["hi"] = j if ee["hi"] == s else ee["hi"]
                    G.add_edge(j, x if x != s else j, **ee)
                G.remove_node(s)
                rec["bridged"] = True
        below = _arcs(G, j, "below")
        above = _arcs(G, j, "above")
        if len(below) < 2 or not above:
            skip.add(j)        # a plain end of the graph (or nothing to pair): leave it
            continue
        pa = [_centre(mesh, values, G, e, j, centres) for _, _, e in below]
        pb = [_centre(mesh, values, G, e, j, centres) for _, _, e in above]
        # greedy pairing, nearest pairs first (deterministic: ties by index)
        pairs = sorted((float(np.linalg.norm(a - b)), i, t) for i, a in enumerate(pa) for t, b in enumerate(pb))
        partner: dict = {}
        taken = set()
        for _, i, t in pairs:
            if i not in partner and t not in taken:
                partner[i] = t
                taken.add(t)
        owner = {t: i for i, t in partner.items()}
        for t in range(len(pb)):   # an upper arc nobody took goes with the nearest part
            if t not in owner:
                owner[t] = min(range(len(pa)), key=lambda i: (float(np.linalg.norm(pa[i] - pb[t])), i))
        attrs = dict(G.nodes[j])
        new = []
        for i in range(len(below)):
            n = next_id
            next_id += 1
            G.add_node(n, **{**attrs, "kind": "saddle"})
            new.append(n)
        for i, (x, k, e) in enumerate(below):
            G.add_edge(x, new[i], **{**e, "hi": new[i]})
        for t, (x, k, e) in enumerate(above):
            G.add_edge(new[owner[t]], x, **{**e, "lo": new[owner[t]]})
        G.remove_node(j)
        ended = 0
        for n in new:
            if G.degree(n) == 2:
                splice_node(G, n)
            elif G.degree(n) == 1:
                G.nodes[n]["kind"] = "contact"
                ended += 1
        rec.update(parts=len(below), ended=ended)
        done.append(rec)
    return done
