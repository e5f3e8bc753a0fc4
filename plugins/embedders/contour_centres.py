"""Embedder ``contour-centres`` (paper sections 3.1, 3.3 and 3.4).

* Extremity nodes (the head's too) sit at the centre of their limb's end cap
  (:func:`skelframe_plugins.lib.contours.cap_level`: the first contour from the tip whose
  centre is a contour radius from it, one limb radius in from a rounded or flat end), and
  their arc is subdivided up to that contour only; a pointed tip keeps its vertex. The tip
  vertex of a flat foot moves across it when the head click moves, the cap does not.
* An interior node ``V`` gets one *virtual node* per incident arc: the centre (Definition 7)
  of that arc's contour at ``f(V) ± ε``, taken in the limit ε → 0 (the contour of the arc's
  own piece of surface at the node's level, so no ε has to be tuned).
* Algorithm 1 finds the symmetry axis from the head. A node on the axis sits at the virtual
  node of an axis arc (the one with the smaller f, section 3.3); its other virtual nodes
  become joints of their own, rigidly linked to it (shoulders, hips). Off the axis a node
  sits at the isobarycentre of its virtual nodes.
* Arcs are subdivided into joints at contour centres (section 3.4), by count or spacing,
  at evenly spaced values (``mid``) or where the centre line bends most (``curvature``).
* The hierarchy is rooted at a node chosen by ``root``.

Loops (genus > 0, e.g. a hand resting on a hip) are cut first at their lightest arc, so the
skeleton is always a tree.
"""
from __future__ import annotations

import numpy as np
import networkx as nx

from skelframe import hookimpl
from skelframe.artifacts import Skeleton
from skelframe.context import RunContext
from skelframe.errors import StageError
from skelframe.stages import Embedder

from skelframe_plugins.toolkit.body_graph import analyse_graph, arc_end_level
from skelframe_plugins.lib.contours import arc_centres, cap_level

__all__ = ["ContourCentresEmbedder", "embed_graph"]

ROOTS = ("pelvis", "head", "centre")
PLACEMENTS = ("mid", "curvature")


def _interior_levels(f0: float, f1: float, count: int, placement: str, mesh, values, e) -> list[float]:
    """Values of ``count`` subdivision joints strictly between ``f0`` and ``f1``."""
    if count <= 0:
        return []
    if placement == "mid" or count <= 0:
        return [f0 + (f1 - f0) * (i + 1) / (count + 1) for i in range(count)]
    # curvature: sample the centre line, put joints at its sharpest bends
    q = max(24, 6 * count)
    ts = np.linspace(f0, f1, q + 2)[1:-1]
    cs, _ = arc_centres(mesh, values, e, ts)
    ok = ~np.isnan(cs[:, 0])
    if ok.sum() < 5:
        return _interior_levels(f0, f1, count, "mid", mesh, values, e)
    ts, cs = ts[ok], cs[ok]
    d1 = np.diff(cs, axis=0)
    n1 = np.linalg.norm(d1, axis=1) + 1e-300
    cosang = np.einsum("ij,ij->i", d1[:-1], d1[1:]) / (n1[:-1] * n1[1:])
    turn = np.arccos(np.clip(cosang, -1, 1))     # (len-2,) bend at interior samples
    order = np.argsort(-turn, kind="stable")
    min_gap = max(1, len(ts) // (2 * (count + 1)))
    chosen: list[int] = []
    for i in order:
        j = i + 1
        if all(abs(j - c) >= min_gap for c in chosen):
            chosen.append(j)
        if len(chosen) == count:
            break
    if len(chosen) < count:
        return _interior_levels(f0, f1, count, "mid", mesh, values, e)
    return sorted(float(ts[j]) for j in chosen)


def embed_graph(mesh, field, cg, root="pelvis", joints_per_arc=None, spacing="auto",
                placement="mid", store: dict | None = None) -> Skeleton:
    """Embed a contour graph; see the module docstring. Returns a :class:`Skeleton`.

    ``store``: the run's store for ``cg``, where the graph analysis is shared with the
    templates (:func:`analyse_graph`).
    """
    values = field.values
    body = analyse_graph(mesh, field, cg, store)
    G, T, head, axis, pos = body.G, body.T, body.head, body.axis, body.pos
    f = body.f
    on_axis = set(axis)
    axis_arcs = {frozenset((axis[i], axis[i + 1])) for i in range(len(axis) - 1)}
    arc_of = {frozenset((u, v)): (u, v, k) for u, v, k in G.edges(keys=True)}
    # off-axis virtual nodes of axis nodes become joints of their own (shoulders, hips)
    virtual = {(u, w): p for (u, w), p in body.virtual.items()
               if u in on_axis and frozenset((u, w)) not in axis_arcs}
    sym, cut = body.sym, body.cut

    # -- extremities (the head too): at the centre of their end cap, the arc cut there -----
    tip_pos: dict = {}
    tip_level: dict = {}
    for u in sorted(G.nodes):
        if G.degree(u) != 1:
            continue
        (w,) = list(T.neighbors(u))
        e = G.edges[arc_of[frozenset((u, w))]]
        cap = cap_level(mesh, values, e, pos[u], arc_end_level(e, u), arc_end_level(e, w))
        if cap is not None:
            tip_level[u], tip_pos[u] = cap

    def end_pos(u):
        return tip_pos.get(u, pos[u])

    def end_level(e, u):
        return tip_level.get(u, arc_end_level(e, u))

    # -- root ---------------------------------------------------------------------------
    interior_axis = [u for u in axis if G.degree(u) > 1]
    if root == "head" or not interior_axis:
        root_node = head
    elif root == "pelvis":
        root_node = interior_axis[-1]
    else:  # centre
        root_node = interior_axis[len(interior_axis) // 2]

    # -- subdivision spacing ------------------------------------------------------------------
    scale = mesh.scale
    step = None
    if joints_per_arc is None:
        step = scale / 12.0 if spacing == "auto" else float(spacing) * scale

    # -- build the joint tree by walking from the root ---------------------------------------
    joints: list = []
    parents: list = []
    names: list = []
    labels: list = []
    roles: list = []
    node_joint: dict = {}
    counter = {"end": 0, "node": 0}

    def node_name(u):
        if u == head:
            return "head", "head"
        if G.degree(u) <= 1:
            counter["end"] += 1
            return f"end_{counter['end']:02d}", "extremity"
        counter["node"] += 1
        return f"node_{counter['node']:02d}", ("axis" if u in on_axis else "branch")

    def add(p, parent, name, label, role):
        joints.append(np.asarray(p, dtype=float))
        parents.append(parent)
        names.append(name)
        labels.append(label)
        roles.append(role)
        return len(joints) - 1

    nm, lb = node_name(root_node)
    node_joint[root_node] = add(end_pos(root_node), -1, nm, lb, {"node": int(root_node), "vertex": int(G.nodes[root_node]["vertex"])})
    order = list(nx.bfs_edges(T, root_node, sort_neighbors=lambda ns: sorted(ns, key=lambda w: (f[w], w))))
    for u, w in order:
        uk, wk = u, w
        e = G.edges[arc_of[frozenset((u, w))]]
        parent = node_joint[u]
        if (u, w) in virtual:
            parent = add(virtual[(u, w)], parent, f"{names[node_joint[u]]}_to_{len(joints):03d}", "virtual",
                         {"node": int(u), "toward": int(w)})
        f0 = end_level(e, u)
        f1 = end_level(e, w)
        # chain between the two ends
        start = virtual.get((u, w), end_pos(u))
        end = virtual.get((w, u), end_pos(w))
        if joints_per_arc is not None:
            count = int(joints_per_arc)
        else:
            probe, _ = arc_centres(mesh, values, e, np.linspace(f0, f1, 10)[1:-1])
            pts = [start] + [p for p in probe if not np.isnan(p[0])] + [end]
            length = float(sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:])))
            count = max(0, int(round(length / step)) - 1)
        levels = _interior_levels(f0, f1, count, placement, mesh, values, e)
        cs, _ = arc_centres(mesh, values, e, levels) if levels else (np.zeros((0, 3)), None)
        for t, c in zip(levels, cs):
            if np.isnan(c[0]):
                continue
            parent = add(c, parent, f"arc_{len(joints):03d}", "arc", {"arc": [int(uk), int(wk)], "f": float(t)})
        if (w, u) in virtual:
            parent = add(virtual[(w, u)], parent, f"virtual_{len(joints):03d}", "virtual",
                         {"node": int(w), "toward": int(u)})
        nm, lb = node_name(w)
        node_joint[w] = add(end_pos(w), parent, nm, lb, {"node": int(w), "vertex": int(G.nodes[w]["vertex"])})

    # stable, readable names for joints named by index
    names = [n if not n.startswith(("arc_", "virtual_")) and "_to_" not in n else f"{labels[i]}_{i:03d}"
             for i, n in enumerate(names)]
    info = {
        "embedder": "contour-centres",
        "root_node": int(root_node),
        "axis_nodes": [int(u) for u in axis],
        "axis_joints": [node_joint[u] for u in axis if u in node_joint],
        "symmetry_steps": [{**s, "node": int(s["node"])} for s in sym["steps"]],
        "radial": {"size": int(sym["radial"]["size"]), "node": sym["radial"]["node"]},
        "loops_cut": cut,
        "contacts_unglued": body.contacts,
        "node_joints": {int(u): j for u, j in node_joint.items()},
        "roles": roles,
    }
    return Skeleton(np.array(joints), np.array(parents), tuple(names), tuple(labels), "none", info)


class ContourCentresEmbedder(Embedder):
    """Joints at contour centres, virtual nodes at saddles, symmetry axis, subdivided arcs.

    Parameters
    ----------
    root : {"pelvis", "head", "centre"}
        Root of the hierarchy: the last branching node on the symmetry axis (the pelvis,
        section 4.1), the head, or the middle branching node of the axis.
    joints_per_arc : int or None
        Subdivision joints per arc; ``None`` to use ``spacing``.
    spacing : "auto" or float
        Target distance between joints along an arc, as a fraction of the mesh's largest
        side (``"auto"`` = 1/12).
    placement : {"mid", "curvature"}
        Values of the subdivision joints: evenly spaced in f, or at the sharpest bends of
        the centre line (elbows and knees when a limb is bent).

    The symmetry axis is the one the graph builder chose the graph with (its
    ``symmetry_tolerance``, recorded in the graph's ``info``).
    """

    name = "contour-centres"

    def __init__(self, root="pelvis", joints_per_arc=None, spacing="auto", placement="mid"):
        self.root = root
        self.joints_per_arc = joints_per_arc
        self.spacing = spacing
        self.placement = placement

    def validate(self):
        self._check(self.root in ROOTS, "root", " or ".join(ROOTS))
        self._check(self.joints_per_arc is None or (isinstance(self.joints_per_arc, int)
                    and not isinstance(self.joints_per_arc, bool) and 0 <= self.joints_per_arc <= 50),
                    "joints_per_arc", "an integer 0-50 or absent")
        self._check(self.spacing == "auto" or (isinstance(self.spacing, (int, float))
                    and not isinstance(self.spacing, bool) and 0 < self.spacing <= 1),
                    "spacing", '"auto" or a number in (0, 1]')
        self._check(self.placement in PLACEMENTS, "placement", " or ".join(PLACEMENTS))

    def run(self, mesh, field, graph, context=None):
        if graph.graph.number_of_nodes() == 0:
            raise StageError("embedder: the contour graph is empty")
        return embed_graph(mesh, field, graph, root=self.root, joints_per_arc=self.joints_per_arc,
                           spacing=self.spacing, placement=self.placement,
                           store=RunContext.ensure(context).store(graph))


@hookimpl
def register_embedders(register):
    register(ContourCentresEmbedder)
