"""Graph builder ``reeb``: the exact contour graph of the field, then σ/β filtering."""
from __future__ import annotations

import networkx as nx
import numpy as np

from skelframe import hookimpl
from skelframe.artifacts import ContourGraph
from skelframe.errors import StageError
from skelframe.stages import GraphBuilder

from skelframe_plugins.lib.graph_filter import (arc_weight, auto_threshold, break_loops, contract_interior,
                                                graph_range, prune_leaves)
from skelframe_plugins.lib.contacts import unglue_contacts
from skelframe_plugins.lib.reeb_graph import reeb_graph
from skelframe_plugins.lib.symmetry import DEFAULT_TOLERANCE, symmetry_axis

#: auto σ tries thresholds among interior arcs lighter than this
SIGMA_CAP = 0.1
#: auto β only looks for a gap among leaf arcs lighter than this: the endpoints are already
#: filtered by persistence, and a real limb (an ear) can weigh a few percent
BETA_CAP = 0.02


def _counts(G) -> dict:
    c = {"min": 0, "max": 0, "saddle": 0}
    for _, k in G.nodes(data="kind"):
        c[k] = c.get(k, 0) + 1
    c["nodes"] = G.number_of_nodes()
    c["arcs"] = G.number_of_edges()
    c["loops"] = G.number_of_edges() - G.number_of_nodes() + (1 if G.number_of_nodes() else 0)
    return c


def axis_score(G, head, mesh, values, tol=DEFAULT_TOLERANCE, centres: dict | None = None) -> tuple:
    """How well the symmetry axis of ``G`` captures the body (loops cut on a copy).

    (sum of squared sizes of the symmetry classes of two or more found along the axis,
    minus unpaired leaves passed; axis length). ``centres``: see :func:`unglue_contacts`.
    """
    H = G.copy()
    unglue_contacts(H, mesh, values, protected={head}, centres=centres)
    break_loops(H, [])
    T = nx.Graph()
    T.add_nodes_from(H.nodes)
    T.add_edges_from((u, v) for u, v in H.edges() if u != v)
    if head not in T:
        return (0, 0)
    T = T.subgraph(nx.node_connected_component(T, head))
    sym = symmetry_axis(T, head, {u: H.nodes[u]["f"] for u in T}, tol)
    # branches that found their like ones, a class counting its size squared: merging all
    # eight tentacle saddles of an octopus (one class of 8) beats merging them in threes
    paired = sum(s["class_sizes"][0] ** 2 for s in sym["steps"] if s["class_sizes"][0] >= 2)
    unpaired = sum(s.get("unpaired_leaves", 0) for s in sym["steps"])
    return (paired - unpaired, len(sym["nodes"]))


def choose_sigma(G, head, frange, protected, mesh, values, cap=SIGMA_CAP, centres: dict | None = None,
                 tol=DEFAULT_TOLERANCE):
    """σ for the paper's purpose: the smallest threshold that best reveals the symmetry axis.

    Contracting the light interior arcs merges the saddles that one symmetric branching
    splits into (two shoulders at slightly different values, figure 3); once merged,
    Algorithm 1 can walk on. So every threshold between two consecutive light interior
    weights is tried, and the one whose axis has the most symmetric branchings (a pair or
    more of like branches, less the unpaired leaves passed) wins, the smallest σ on ties. Over-contraction (merging shoulders with hips) loses a
    branching, so it is not chosen.

    Returns
    -------
    sigma : float
    tried : list of [sigma, symmetric branchings, axis length]
    """
    w = sorted({round(arc_weight(e, frange), 12) for u, v, e in G.edges(data=True)
                if u != v and G.degree(u) > 1 and G.degree(v) > 1})
    cands = [0.0]
    for a, b in zip(w, w[1:] + [cap]):
        if a >= cap:
            break
        cands.append(float(np.sqrt(a * min(b, cap))) if b > a else a)
    tried = []
    best = None
    for s in cands:
        H = G.copy()
        contract_interior(H, s, [], protected)
        score = axis_score(H, head, mesh, values, tol, centres=centres)
        tried.append([round(s, 6), *score])
        # the smallest σ wins a tie: contraction also drops the small loops it closes, and a
        # loop is better unglued (contacts.py) than contracted away
        if best is None or score[0] > best[0][0]:
            best = (score, s)
    return best[1], tried


def refine_contractions(G, head, frange, protected, mesh, values, history, cap=SIGMA_CAP,
                        max_steps=32, centres: dict | None = None, tol=DEFAULT_TOLERANCE) -> list:
    """After the σ threshold: contract single light interior arcs that improve the axis.

    One threshold cannot always do it: when the spine weighs less than the arc between the two
    shoulder saddles (a long-legged horse decimated to 1M faces), every σ that merges the
    shoulders merges the spine too. So each interior arc lighter than ``cap`` is tried on its
    own, lightest first, and kept if the symmetry score (:func:`axis_score`) strictly rises;
    repeated until nothing helps. Contracts ``G`` in place; returns the weights contracted.
    """
    done = []
    base = axis_score(G, head, mesh, values, tol, centres=centres)
    for _ in range(max_steps):
        arcs = sorted((arc_weight(e, frange), u, v, k) for u, v, k, e in G.edges(keys=True, data=True)
                      if u != v and G.degree(u) > 1 and G.degree(v) > 1 and arc_weight(e, frange) < cap)
        for w, u, v, k in arcs:
            H = G.copy()
            if not _contract_one(H, u, v, k, protected, []):
                continue
            score = axis_score(H, head, mesh, values, tol, centres=centres)
            if score[0] > base[0]:
                _contract_one(G, u, v, k, protected, history)
                base = score
                done.append(round(float(w), 6))
                break
        else:
            break
    return done


def _contract_one(G, u, v, k, protected, history) -> bool:
    """Contract the arc (u, v, k) as :func:`contract_interior` would; False if it cannot."""
    from skelframe_plugins.lib.graph_filter import _merge_nodes

    if not G.has_edge(u, v, k) or u == v:
        return False
    keep, gone = (u, v) if G.nodes[u]["f"] <= G.nodes[v]["f"] else (v, u)
    if gone in protected:
        keep, gone = gone, keep
        if gone in protected:
            return False
    G.remove_edge(u, v, k)
    _merge_nodes(G, keep, gone)
    history.append({"op": "contract", "kept": keep, "merged": gone, "refined": True})
    for _, _, kk in [x for x in G.edges(keep, keys=True) if x[0] == x[1]]:
        G.remove_edge(keep, keep, kk)
        history.append({"op": "drop_loop", "node": keep})
    return True


def claimed_leaves(G, mesh, endpoints, head_node, radius=0.05) -> set:
    """Leaves that an endpoint accounts for: each endpoint claims its nearest leaf within
    ``radius`` times the mesh's size (the leaf *is* the endpoint for the harmonic field)."""
    leaves = sorted(u for u in G.nodes if G.degree(u) == 1)
    if not leaves:
        return {head_node}
    lp = mesh.vertices[[G.nodes[u]["vertex"] for u in leaves]]
    keep = {head_node}
    for v in endpoints.vertices:
        d = np.linalg.norm(lp - mesh.vertices[int(v)], axis=1)
        i = int(np.argmin(d))
        if d[i] <= radius * mesh.scale:
            keep.add(leaves[i])
    return keep


def find_head_node(G, mesh, head: int):
    """The node holding the head vertex; else the leaf nearest to it (fields where the head
    is not an extremum)."""
    for u, d in G.nodes(data=True):
        if head in d.get("members", [d["vertex"]]):
            return u
    leaves = [u for u in G.nodes if G.degree(u) <= 1]
    if not leaves:
        leaves = list(G.nodes)
    p = mesh.vertices[head]
    return min(leaves, key=lambda u: (float(np.linalg.norm(mesh.vertices[G.nodes[u]["vertex"]] - p)), u))


class ReebGraphBuilder(GraphBuilder):
    """Exact contour (Reeb) graph of the PL field, loops included; σ contraction, β pruning.

    Parameters
    ----------
    sigma : float or "auto"
        Interior arcs with weight δ below σ are contracted (paper: 0.007 for the octopus).
        ``"auto"``: the widest gap in the distribution of light interior weights.
    beta : float or "auto"
        Leaf arcs with weight below β are removed, lightest first. ``"auto"``: likewise, from
        the leaf weights; 0 when no leaf is clearly spurious.
    leaves : {"endpoints", "all"}
        ``"endpoints"``: the skeleton's extremities are the endpoints and only them (paper,
        section 1.3), so a leaf that no endpoint accounts for (an extremum of a field that,
        unlike the harmonic one, has extrema of its own) is removed too, lightest first. An
        endpoint accounts for the nearest leaf within 5% of the mesh's size. ``"all"`` keeps
        every leaf heavier than β.
    symmetry_tolerance : float
        Relative tolerance on branch extents that makes two branches alike in the symmetry
        search (Algorithm 1). The one setting of it for the run: the automatic σ is chosen to
        reveal the symmetry axis with it, and it is recorded in ``ContourGraph.info``, where
        the embedder and the templates read it, so they all see the same axis.
    """

    name = "reeb"

    def __init__(self, sigma="auto", beta="auto", leaves="endpoints", symmetry_tolerance=DEFAULT_TOLERANCE):
        self.sigma = sigma
        self.beta = beta
        self.leaves = leaves
        self.symmetry_tolerance = symmetry_tolerance

    def validate(self):
        for p in ("sigma", "beta"):
            v = getattr(self, p)
            ok = v == "auto" or (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v < 1)
            self._check(ok, p, '"auto" or a number in [0, 1)')
        self._check(self.leaves in ("endpoints", "all"), "leaves", '"endpoints" or "all"')
        tol = self.symmetry_tolerance
        self._check(isinstance(tol, (int, float)) and not isinstance(tol, bool) and 0 <= tol <= 2,
                    "symmetry_tolerance", "a number in [0, 2]")

    def run(self, mesh, field, endpoints):
        self.validate()
        tol = float(self.symmetry_tolerance)
        values = field.values
        if values.shape != (mesh.n_vertices,):
            raise StageError(f"graph: the field has shape {values.shape}, expected ({mesh.n_vertices},)")
        if not np.all(np.isfinite(values)):
            raise StageError("graph: the field has NaN or infinite values")
        G = reeb_graph(mesh.faces, values, field.rank)
        for _, d in G.nodes(data=True):
            d["members"] = [d["vertex"]]
        before = _counts(G)
        head_node = find_head_node(G, mesh, endpoints.head)
        frange = graph_range(G)
        history: list = []
        protected = {head_node}

        def leaf_weights():
            return [arc_weight(e, frange) for u, v, e in G.edges(data=True)
                    if (G.degree(u) == 1 and u not in protected) or (G.degree(v) == 1 and v not in protected)]

        # β first: a spurious leaf (an extremity detected twice) would hide the symmetry
        # that σ is chosen for; then σ; then both again, since each can expose work for the other
        beta = auto_threshold(leaf_weights(), BETA_CAP) if self.beta == "auto" else float(self.beta)
        vertex_of = {u: G.nodes[u]["vertex"] for u in G.nodes}
        keep = claimed_leaves(G, mesh, endpoints, head_node) if self.leaves == "endpoints" else None
        removed = prune_leaves(G, beta, history, protected, keep)
        tried = None
        # contour centres cut while scoring candidate graphs, shared by all of them (the
        # arcs of the copies share their triangle arrays; brainstem 3.8 -> 0.7 s), see contacts.py
        centres: dict = {}
        if self.sigma == "auto":
            sigma, tried = choose_sigma(G, head_node, frange, protected, mesh, values, centres=centres, tol=tol)
        else:
            sigma = float(self.sigma)
        refined = []
        if self.sigma == "auto":
            # two routes to the best axis: the best threshold then single contractions on top,
            # or single contractions alone (when every good threshold merges too much)
            routes = []
            for s0 in (sigma, 0.0):
                H, hist = G.copy(), []
                contract_interior(H, s0, hist, protected)
                ref = refine_contractions(H, head_node, frange, protected, mesh, values, hist, centres=centres,
                                          tol=tol)
                routes.append((axis_score(H, head_node, mesh, values, tol, centres=centres)[0], -len(routes), s0, H,
                               hist, ref))
            _, _, sigma, H, hist, refined = max(routes, key=lambda r: (r[0], r[1]))
            G.clear()
            G.update(H)
            history.extend(hist)
        else:
            contract_interior(G, sigma, history, protected)
        removed += prune_leaves(G, beta, history, protected, keep)
        contract_interior(G, sigma, history, protected)
        constrained = set(int(v) for v in endpoints.vertices)
        pruned_vertices = [int(vertex_of[x]) for x in removed]
        info = {
            "builder": self.name,
            "sigma": round(float(sigma), 6),
            "beta": round(float(beta), 6),
            "sigma_auto": self.sigma == "auto",
            "sigma_tried": tried,
            "sigma_refined": refined,
            "beta_auto": self.beta == "auto",
            "critical_points": {"before": before, "after": _counts(G)},
            "pruned_leaves": pruned_vertices,
            "pruned_endpoints": sorted(constrained & set(pruned_vertices)),
            "leaves": self.leaves,
            "symmetry_tolerance": tol,
            "operations": len(history),
        }
        return ContourGraph(graph=G, head_node=head_node, info=info, history=history)


@hookimpl
def register_graph_builders(register):
    register(ReebGraphBuilder)
