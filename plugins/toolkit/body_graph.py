"""The embedded contour tree that the embedder and the anatomy templates share.

:func:`analyse_graph` unglues touching parts, cuts the loops that remain, runs the symmetry search from the head and places every
node and virtual node at its contour centre (paper sections 3.1 to 3.3). Templates then walk
the same structure: the axis from the head, the branches off it, and centre lines sampled
along any path of arcs.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from skelframe.errors import StageError

from skelframe_plugins.lib.contacts import unglue_contacts
from skelframe_plugins.lib.contours import arc_centres, contour_centre
from skelframe_plugins.lib.graph_filter import break_loops
from skelframe_plugins.lib.symmetry import DEFAULT_TOLERANCE, symmetry_axis

__all__ = ["BodyGraph", "analyse_graph", "arc_end_level"]


def arc_end_level(e: dict, node) -> float:
    """The field value at which arc ``e`` meets its end ``node``.

    Parameters
    ----------
    e : dict
        Attributes of one arc of a contour graph, as :meth:`BodyGraph.arc` gives them: its
        end nodes ``lo`` and ``hi`` and the field values ``f_lo`` and ``f_hi`` there.
    node : int
        One end of the arc.

    Returns
    -------
    float
        ``e["f_lo"]`` when ``node`` is the arc's lower end ``e["lo"]``, else ``e["f_hi"]``
        (also for a node that is not an end of the arc: pass one of its ends).

    Raises
    ------
    KeyError
        ``e`` has no ``lo``, ``f_lo`` or ``f_hi`` (it is not an arc's attributes).
    """
    return e["f_lo"] if e["lo"] == node else e["f_hi"]


@dataclass
class BodyGraph:
    """A contour tree rooted at the head, embedded: what :func:`analyse_graph` returns.

    Build it with :func:`analyse_graph`, not by hand; the parameters are also its attributes.
    Nodes are the contour graph's node ids (ints).

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
        The mesh the graph was built on (``vertices (n, 3) float64``, ``faces (m, 3) int64``).
    values : (n,) float64
        The scalar field on its vertices (``ScalarField.values``).
    G : networkx.MultiGraph
        The filtered graph with its loops cut (a tree). Nodes carry ``f``, ``vertex`` and
        ``kind``; arcs carry ``lo``, ``hi``, ``f_lo``, ``f_hi`` and the triangles they stand
        for, ``tris (p,) int`` with their value intervals ``span (p, 2) float64``.
    T : networkx.Graph
        The same tree without arc attributes.
    head : int
        The head node, root of the symmetry search.
    axis : list of int
        The symmetry axis as a node path from the head (Algorithm 1).
    pos : dict of int to (3,) float64
        Where each node is embedded: a leaf at its vertex, an axis node at its virtual node
        toward the head, any other node at the mean of its virtual nodes.
    virtual : dict of (int, int) to (3,) float64
        ``virtual[(u, w)]``: the virtual node of ``u`` on its arc toward ``w`` (the centre of
        that arc's contour at ``u``'s level), for every interior node ``u``.
    sym : dict
        The symmetry search's evidence: ``nodes`` (the axis), ``steps`` (per axis node: its
        ``node``, the ``classes`` of like branches and their ``class_sizes``) and ``radial``
        (the largest class's ``size`` and its ``node``).
    cut : list, optional
        Arcs removed to cut the loops that ungluing left.
    contacts : list, optional
        Join nodes unglued (touching parts), see :mod:`skelframe_plugins.lib.contacts`.
    """

    mesh: object
    values: np.ndarray
    G: nx.MultiGraph
    T: nx.Graph
    head: object
    axis: list
    pos: dict
    virtual: dict
    sym: dict
    cut: list = field(default_factory=list)
    contacts: list = field(default_factory=list)

    @property
    def f(self) -> dict:
        """The field value of every node of ``G``: a new ``dict`` of int to float at each access."""
        return {u: d["f"] for u, d in self.G.nodes(data=True)}

    def arc(self, u, w) -> dict:
        """The attributes of the arc between the neighbouring nodes ``u`` and ``w``.

        Parameters
        ----------
        u, w : int
            Two nodes of ``G`` joined by an arc, in either order.

        Returns
        -------
        dict
            The arc's attributes (``lo``, ``hi``, ``f_lo``, ``f_hi``, ``tris (p,) int``,
            ``span (p, 2) float64``), the graph's own dict: do not modify it.

        Raises
        ------
        KeyError
            ``u`` or ``w`` is not a node of ``G``, or no arc joins them.
        """
        (k, e), = ((k, e) for k, e in self.G[u][w].items())
        return e

    def is_leaf(self, u) -> bool:
        """Whether ``u`` is a leaf of the tree (an extremity or the head).

        Parameters
        ----------
        u : int
            A node of ``T``.

        Returns
        -------
        bool
            True when ``u`` has at most one neighbour in ``T``.

        Raises
        ------
        networkx.NetworkXError
            ``u`` is not a node of ``T``.
        """
        return self.T.degree(u) <= 1

    def interior_axis(self) -> list:
        """The nodes of the symmetry axis that are not leaves, in order from the head.

        Returns
        -------
        list of int
            ``axis`` without its leaves (the head and, usually, the tail's tip).
        """
        return [u for u in self.axis if not self.is_leaf(u)]

    def branches(self, u) -> list:
        """The neighbours of an axis node that are off the axis (its limbs, a tail ...).

        Parameters
        ----------
        u : int
            A node of ``axis``.

        Returns
        -------
        list of int
            The neighbours of ``u`` in ``T`` other than the axis nodes just before and after
            it, sorted.

        Raises
        ------
        ValueError
            ``u`` is not on the axis.
        """
        on = set(self.axis)
        i = self.axis.index(u)
        axis_nbrs = {self.axis[j] for j in (i - 1, i + 1) if 0 <= j < len(self.axis)}
        return sorted(w for w in self.T.neighbors(u) if w not in axis_nbrs or w not in on)

    def farthest_leaf_path(self, u, w) -> list:
        """The path from ``u`` through ``w`` to the leaf of that branch reaching furthest in f.

        At every fork the walk takes the sub-branch whose nodes reach furthest from ``f[u]``
        (ties: the lower node id), so a limb's path ends at its longest finger or toe.

        Parameters
        ----------
        u : int
            The node the branch starts from (a girdle).
        w : int
            A neighbour of ``u`` in ``T``: the first node of the branch.

        Returns
        -------
        list of int
            ``[u, w, ..., leaf]``.

        Raises
        ------
        networkx.NetworkXError
            ``w`` is not a node of ``T``.
        """
        f = self.f
        path = [u, w]
        prev, cur = u, w
        while True:
            nxt = [x for x in self.T.neighbors(cur) if x != prev]
            if not nxt:
                return path
            ext = {}
            for x in nxt:
                sub = nx.node_connected_component(self.T.subgraph(set(self.T) - {cur}), x)
                ext[x] = max(abs(f[y] - f[u]) for y in sub)
            x = max(nxt, key=lambda y: (ext[y], -y))
            path.append(x)
            prev, cur = cur, x

    def centre_line(self, path: list, samples_per_arc: int = 24, from_virtual=True) -> np.ndarray:
        """Contour centres along a path of nodes, end points included, as bare points.

        :func:`skelframe_plugins.toolkit.anatomy.sample_path` gives the same kind of line
        with each sample's arc, level and contour length.

        Parameters
        ----------
        path : list of int
            At least two nodes, each joined to the next by an arc of ``G``.
        samples_per_arc : int, optional
            Levels sampled strictly inside each arc, evenly in f (an empty contour is skipped).
        from_virtual : bool, optional
            Start at ``path[0]``'s virtual node toward ``path[1]`` (default) rather than at
            ``path[0]``'s position.

        Returns
        -------
        (q, 3) float64
            From the first node (or its virtual node toward the path) to the last node (its
            virtual node toward the path, or its position for a leaf), through the virtual
            nodes of the nodes in between; repeated points are dropped.

        Raises
        ------
        KeyError
            Two consecutive nodes of ``path`` are not joined by an arc.
        """
        pts = []
        for a, b in zip(path[:-1], path[1:]):
            e = self.arc(a, b)
            fa, fb = arc_end_level(e, a), arc_end_level(e, b)
            start = self.virtual.get((a, b), self.pos[a]) if (from_virtual or pts) else self.pos[a]
            pts.append(np.asarray(start))
            ts = np.linspace(fa, fb, samples_per_arc + 2)[1:-1]
            cs, _ = arc_centres(self.mesh, self.values, e, ts)
            pts.extend(c for c in cs if not np.isnan(c[0]))
            end = self.virtual.get((b, a), self.pos[b])
            pts.append(np.asarray(end))
        out = [pts[0]]
        for p in pts[1:]:
            if np.linalg.norm(p - out[-1]) > 0:
                out.append(p)
        return np.array(out)


def _virtual(mesh, values, e, node, fallback) -> np.ndarray:
    c, _ = contour_centre(mesh.vertices, mesh.faces, values, e["tris"], e["span"], arc_end_level(e, node))
    return fallback.copy() if c is None else c


def _arc_lengths(mesh, values, G, T, virtual: dict):
    """``length(u, w)``: the length of arc u-w along its centre line, for the symmetry search.

    The polyline through the arc's end points (where it meets a branching node: its virtual
    node there, ``virtual[(node, other end)]``, :func:`_virtual`; a leaf's own vertex) and the
    centres of its contours at 8 levels evenly between its two end levels. Mirror limbs are
    alike in this length whatever the field does along them
    (:mod:`skelframe_plugins.lib.symmetry`). Computed on demand, once per arc.
    """
    lengths: dict = {}

    def end(u, w):
        return mesh.vertices[G.nodes[u]["vertex"]] if T.degree(u) <= 1 else virtual[(u, w)]

    def length(u, w):
        key = (min(u, w), max(u, w))
        if key not in lengths:
            (e,) = G[u][w].values()
            lo, hi = e["f_lo"], e["f_hi"]
            c, _ = arc_centres(mesh, values, e, lo + (hi - lo) * (np.arange(1, 9) / 9.0))
            a, b = e["lo"], e["hi"]
            pts = np.vstack([end(a, b)[None], c[np.all(np.isfinite(c), axis=1)], end(b, a)[None]])
            lengths[key] = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        return lengths[key]

    return length


def analyse_graph(mesh, field, cg, store: dict | None = None) -> BodyGraph:
    """Cut loops, find the symmetry axis, embed nodes and virtual nodes (sections 3.1-3.3).

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
        The mesh the graph was built on (a template's ``mesh`` argument).
    field : skelframe.artifacts.ScalarField
        The field the graph was built from, ``values (n,) float64``.
    cg : skelframe.artifacts.ContourGraph
        The filtered graph. The symmetry search uses the tolerance the graph builder chose
        the graph with (``cg.info["symmetry_tolerance"]``; the library's default when the
        builder does not say), so every stage sees the same axis.
    store : dict, optional
        The run's store for ``cg`` (``RunContext.store(graph)``): the analysis is computed
        once per (mesh, field) there and shared by the embedder and every template's
        ``match`` and ``run``. Without one it is computed for this call.

    Returns
    -------
    BodyGraph
        Shared between the stages of a run: treat it as read-only.

    Raises
    ------
    StageError
        The head node is gone from the graph (one clear line).
    """
    tol = float(cg.info.get("symmetry_tolerance", DEFAULT_TOLERANCE))
    if store is None:
        return _analyse(mesh, field, cg, tol)
    key = ("body-graph", mesh, field)
    if key not in store:
        store[key] = _analyse(mesh, field, cg, tol)
    return store[key]


def _analyse(mesh, field, cg, symmetry_tolerance: float) -> BodyGraph:
    values = field.values
    G = cg.graph.copy()
    head = cg.head_node
    contacts = unglue_contacts(G, mesh, values, protected={head})
    cut = break_loops(G, [])
    if head not in G:
        raise StageError("embedder: the graph has no head node")
    G = G.subgraph(nx.node_connected_component(G, head)).copy()
    f = {u: d["f"] for u, d in G.nodes(data=True)}
    T = nx.Graph()
    T.add_nodes_from(G.nodes)
    T.add_edges_from((u, v) for u, v in G.edges())
    # one virtual node per incident arc of every interior node (section 3.3): the arcs' ends
    # for the symmetry search's lengths, then the nodes' positions
    virtual: dict = {}
    for u in G.nodes:
        if T.degree(u) > 1:
            vpos = mesh.vertices[G.nodes[u]["vertex"]]
            for w in T.neighbors(u):
                (e,) = G[u][w].values()
                virtual[(u, w)] = _virtual(mesh, values, e, u, vpos)
    sym = symmetry_axis(T, head, f, symmetry_tolerance, _arc_lengths(mesh, values, G, T, virtual))
    axis = sym["nodes"]
    on_axis = set(axis)
    axis_arcs = {frozenset((axis[i], axis[i + 1])) for i in range(len(axis) - 1)}
    pos: dict = {}
    for u in G.nodes:
        if T.degree(u) <= 1:
            pos[u] = mesh.vertices[G.nodes[u]["vertex"]].copy()
            continue
        vs = {w: virtual[(u, w)] for w in T.neighbors(u)}
        if u in on_axis:
            ax = [w for w in vs if frozenset((u, w)) in axis_arcs]
            # section 3.3: the axis virtual node with the smaller f (nearer the head)
            w0 = min(ax, key=lambda w: (arc_end_level(next(iter(G[u][w].values())), u), w))
            pos[u] = vs[w0]
        else:
            pos[u] = np.mean(np.stack(list(vs.values())), axis=0)
    return BodyGraph(mesh=mesh, values=values, G=G, T=T, head=head, axis=axis, pos=pos,
                     virtual=virtual, sym=sym, cut=cut, contacts=contacts)
