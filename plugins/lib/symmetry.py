"""Symmetry axis of a contour tree rooted at the head (paper section 3.2, Algorithm 1).

Hypothesis 3 of the paper calls two subtrees isomorphic when they have the same depth and
roots of equal degree; it allows more conditions. We add one: their extents (how far each
branch reaches from the branching node) agree within a tolerance, which tells a tail from
two hind legs when all three are leaves. A class of more than two members is a radial
symmetry (the octopus: 8).

The extent is a length along the body when the caller can measure one (the body analysis
of ``skelframe_plugins.toolkit.body_graph`` passes the length of each arc's centre line):
mirror limbs are alike in length, whatever the field does along them. With the paper's
Dirichlet values (each extremity at its surface distance from the head) a limb near the
head spans almost no range of ``f`` (a bull's front legs: 0.05 and 0.09 of a range of 10),
so extents in ``f`` there are noise. Without lengths (the σ search, which tries many
contractions and traces no contours) the extent is the range of ``f``.

Where the paper stops (no unique singleton class), we go on in one case: when several
branches are unpaired but only one of them is more than a leaf. An extremity found on one
side only (one ear) is then not allowed to end the axis at the neck; the step records how
many unpaired leaves it passed.
"""
from __future__ import annotations

import networkx as nx

__all__ = ["symmetry_axis", "branch_signature"]


#: relative tolerance on branch extents that makes two branches alike (module docstring)
DEFAULT_TOLERANCE = 0.4

def _skip_chain(T: nx.Graph, u, parent, step=None):
    """Follow nodes of degree 2 (left where a loop was cut) to the next leaf or branching;
    ``step(u, w)``, if given, is called for every edge walked."""
    while T.degree(u) == 2:
        (w,) = [x for x in T.neighbors(u) if x != parent]
        if step is not None:
            step(u, w)
        parent, u = u, w
    return u, parent


def branch_signature(T: nx.Graph, root, parent, f, length=None) -> tuple[int, int, float]:
    """(depth, root degree, extent) of the subtree at ``root`` away from ``parent``.

    Depth counts branching levels: chains of degree-2 nodes (where a loop was cut, or a
    virtual split) are walked through, so they neither deepen a branch nor change its root.
    The extent is how far the branch reaches from ``parent``: with ``length`` (a callable
    ``length(u, w)`` giving the length of tree edge u-w), the longest path length from
    ``parent`` into the branch; without it, the largest ``|f[u] - f[parent]|`` in it.
    """
    if length is not None:
        return _length_signature(T, root, parent, length)
    f0 = f[parent]
    root, parent = _skip_chain(T, root, parent)
    depth = 0
    extent = abs(f[root] - f0)
    stack = [(root, parent, 0)]
    while stack:
        u, p, d = stack.pop()
        depth = max(depth, d)
        extent = max(extent, abs(f[u] - f0))
        for w in T.neighbors(u):
            if w != p:
                x, px = _skip_chain(T, w, u)
                extent = max(extent, abs(f[w] - f0))
                stack.append((x, px, d + 1))
    return depth, T.degree(root), extent


def _length_signature(T: nx.Graph, root, parent, length) -> tuple[int, int, float]:
    """:func:`branch_signature` with the extent as the longest path length from ``parent``."""
    reach = {root: float(length(parent, root))}

    def add(u, w):            # the path length to w, through u
        reach[w] = reach[u] + float(length(u, w))

    root, parent = _skip_chain(T, root, parent, add)
    depth = 0
    stack = [(root, parent, 0)]
    while stack:
        u, p, d = stack.pop()
        depth = max(depth, d)
        for w in T.neighbors(u):
            if w != p:
                add(u, w)
                x, px = _skip_chain(T, w, u, add)
                stack.append((x, px, d + 1))
    return depth, T.degree(root), max(reach.values())


def _classes(sigs: list, tol: float) -> list[list[int]]:
    """Group branch indices: equal (depth, degree), and extents that follow one another in
    increasing order without a jump of more than a factor ``1 + tol`` (single linkage, so a
    ring of eight tentacles with slightly different lengths stays one class)."""
    by_key: dict = {}
    for i, (d, g, x) in enumerate(sigs):
        by_key.setdefault((d, g), []).append(i)
    out = []
    for key in sorted(by_key):
        members = sorted(by_key[key], key=lambda i: (sigs[i][2], i))
        cur = [members[0]]
        for i in members[1:]:
            prev = sigs[cur[-1]][2]
            if sigs[i][2] <= prev * (1 + tol) + 1e-12:
                cur.append(i)
            else:
                out.append(cur)
                cur = [i]
        out.append(cur)
    return out


def symmetry_axis(T: nx.Graph, head, f: dict, tol: float = DEFAULT_TOLERANCE, length=None) -> dict:
    """Algorithm 1: the arcs on the symmetry axis, from the head.

    Parameters
    ----------
    T : networkx.Graph
        A tree (loops already cut).
    head : node
        The head node ``S0`` (a leaf).
    f : dict
        Node -> value of the field.
    tol : float
        Relative tolerance on branch extents (see module docstring).
    length : callable, optional
        ``length(u, w)``: the length of tree edge u-w along the body; branch extents are
        then path lengths (:func:`branch_signature`), else extents in ``f``.

    Returns
    -------
    dict
        ``nodes``: the axis as a node path from the head; ``steps``: for each node where the
        search looked for a continuation, its branches' class sizes; ``radial``: the largest
        class size found (> 2 means a rotational symmetry), with the node where it was found.
    """
    if T.degree(head) != 1:
        nbrs = sorted(T.neighbors(head), key=lambda w: -f[w])
        if not nbrs:
            return {"nodes": [head], "steps": [], "radial": {"size": 0, "node": None}}
        first = nbrs[0]
    else:
        first = next(iter(T.neighbors(head)))
    path = [head, first]
    steps = []
    radial = {"size": 0, "node": None}
    prev, cur = head, first
    while True:
        nbrs = sorted(w for w in T.neighbors(cur) if w != prev)
        if not nbrs:
            break
        sigs = [branch_signature(T, w, cur, f, length) for w in nbrs]
        classes = _classes(sigs, tol)
        sizes = sorted((len(c) for c in classes), reverse=True)
        steps.append({"node": cur, "class_sizes": sizes,
                      "classes": sorted(([int(nbrs[i]) for i in c] for c in classes), key=lambda c: (-len(c), c))})
        if sizes[0] > radial["size"]:
            radial = {"size": sizes[0], "node": cur}
        singles = [c for c in classes if len(c) == 1]
        if len(singles) > 1:
            # an unpaired limb (one ear found, not the other) is a leaf; the body goes on
            # through the one unpaired branch that is not a leaf, if there is exactly one
            deep = [c for c in singles if sigs[c[0]][0] > 0]
            if len(deep) == 1:
                steps[-1]["unpaired_leaves"] = len(singles) - 1
                singles = deep
        if len(singles) != 1:
            break
        nxt = nbrs[singles[0][0]]
        prev, cur = cur, nxt
        path.append(cur)
    return {"nodes": path, "steps": steps, "radial": radial}
