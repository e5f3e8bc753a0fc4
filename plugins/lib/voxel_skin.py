"""Geodesic voxel binding (Dionne & de Lasa 2013): skin weights from distances through the solid.

Not a stage: the numerical core of the ``voxel`` skinning stage
(``skelframe_plugins.skinning.voxel``). Everything here works on arrays (vertex positions,
faces, a :class:`~skelframe_plugins.lib.skin_weights.BoneTable`) and returns arrays.

The chain, all of it in :func:`voxel_weights`::

    solid_voxels ─▶ leaf_extensions ─▶ vertex_bone_distances (voxel_graph, bone_seeds, Dijkstra)
        ─▶ falloff_weights ─▶ joint_weights          then, after the stage's pruning rules:
    adopt_orphan_joints ─▶ skin_weights.limit_influences

Why voxels. Bone heat (``heat``) diffuses over the *surface*, so it needs a surface that
connects what should move together; on a game character made of dozens of intersecting,
open or non-manifold pieces (a sleeve over an arm, a helmet over a head, a belt through a
torso) each piece is its own island. Dionne & de Lasa ("Geodesic Voxel Binding for
Production Character Meshes", SCA 2013) bind through the *volume* instead: the union of all
the pieces is voxelised as one solid, and a vertex's distance to a bone is the length of the
shortest path from the bone to the vertex that stays inside that solid. Overlapping pieces
share voxels, so they are one volume; a path never jumps through air, so an arm hanging
close to the thigh does not follow the thigh.

Grid. Voxel ``(i, j, k)`` has its centre at ``origin + h * (i, j, k)``
(:mod:`skelframe_plugins.lib.voxel`'s convention); ``h`` is the mesh's longest
bounding-box side divided by the resolution.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from skelframe_plugins.lib import voxel as vx
from skelframe_plugins.lib.distances import point_segment_distances
from skelframe_plugins.lib.skin_weights import BoneTable, empty_weights, rigid_joint

__all__ = ["solid_voxels", "voxel_graph", "bone_seeds", "vertex_bone_distances", "falloff_weights",
           "leaf_extensions", "joint_weights", "adopt_orphan_joints", "voxel_weights", "PAD", "SPREAD", "CELLS"]

#: empty voxels around the mesh's box (the conservative shell reaches 0.8 voxel past it), so
#: that the grid's border is empty and a single exterior component
PAD = 2
#: half-side, in voxels, of the cube around each surface sample whose voxels the shell gets:
#: above the 0.29 voxel that a sample lattice of half a voxel leaves uncovered
SPREAD = 0.3
#: bounds the ``(bones, voxels)`` blocks of distances of :func:`vertex_bone_distances`
#: (32 MB of float64): the searches run this many distances at a time
CELLS = 4_000_000

#: the 13 "forward" offsets of the 26-neighbourhood (the other 13 are their opposites)
_OFFSETS = np.array([(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                     if (dx, dy, dz) > (0, 0, 0)], dtype=np.int64)
#: the 8 corners of a grid cell, as (0/1, 0/1, 0/1)
_CORNERS = np.array([(i, j, k) for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.int64)


def solid_voxels(vertices: np.ndarray, faces: np.ndarray, resolution: int):
    """The mesh as a solid of voxels: every voxel the surface touches, and everything enclosed.

    The surface is rasterised conservatively (:func:`skelframe_plugins.lib.voxel.rasterize_surface`
    with ``spread = 0.3``: every voxel a triangle touches, plus the voxel of every vertex, so
    that a loose vertex has one too). The *outside* is then the 6-connected component of the
    other voxels that holds the grid's border (a flood fill), and the solid is its complement:
    a closed part is filled, a cavity inside counts as solid, and an open or non-manifold piece
    (a cape, a single-sided plane, a shell with a hole) is never "filled wrong" -- where the
    flood reaches through a hole, only the shell voxels themselves remain, and they are kept.
    A conservative shell has no 6-connected tunnel (the segment between two face-adjacent
    voxel centres that crosses the surface does so in one of the two voxels), so the flood
    needs no dilation of the shell: two pieces a couple of voxels apart stay apart, and cracks
    narrower than about half a voxel (T-junctions, welds that missed) are sealed.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    resolution : int
        Voxels along the longest side of the vertices' bounding box.

    Returns
    -------
    solid : (nx, ny, nz) bool
    origin : (3,) float64
        Centre of voxel ``(0, 0, 0)``.
    h : float
        Voxel side.
    """
    from scipy import ndimage   # here: only this stage and the wrap repair need it

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    lo, hi = v.min(axis=0), v.max(axis=0)
    side = float(np.max(hi - lo))
    h = side / int(resolution) if side > 0 else 1.0
    origin, shape = vx.grid_for(np.stack([lo, hi]), h, PAD)
    shell = (vx.rasterize_surface(v, f, origin, h, shape, spread=SPREAD) if len(f)
             else np.zeros(shape, dtype=bool))
    idx = np.rint((v - origin) / h).astype(np.int64)
    shell[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    label, _ = ndimage.label(~shell, structure=ndimage.generate_binary_structure(3, 1))
    # the border is empty (PAD): all of it lies in one component, the one at a corner
    return label != label[0, 0, 0], origin, h


def voxel_graph(solid: np.ndarray, h: float):
    """The 26-neighbourhood graph of the solid voxels, edges weighted by centre distance.

    Parameters
    ----------
    solid : (nx, ny, nz) bool
    h : float
        Voxel side.

    Returns
    -------
    ids : (nx, ny, nz) int64
        Node index of every solid voxel (C order), -1 elsewhere.
    rows, cols, weights : (e,) int64, int64, float64
        Every undirected edge once (``rows < cols``): 26-neighbours, weight ``h``,
        ``h * sqrt(2)`` or ``h * sqrt(3)``, so that paths measure Euclidean length up to the
        grid's metrication error: a straight line is at most 12.8 % longer along 26-neighbour
        steps (in the direction (1, 0.41, 0.32)), and much less along the axes and diagonals.
    """
    ids = np.full(solid.shape, -1, dtype=np.int64)
    ids[solid] = np.arange(int(np.count_nonzero(solid)))
    rows, cols, weights = [], [], []
    nx, ny, nz = solid.shape
    for off in _OFFSETS:
        # voxel p and p + off are both solid: slices of the grid, no per-voxel loop
        src = tuple(slice(max(0, -o), n - max(0, o)) for o, n in zip(off, (nx, ny, nz)))
        dst = tuple(slice(max(0, o), n - max(0, -o)) for o, n in zip(off, (nx, ny, nz)))
        a, b = ids[src], ids[dst]
        both = (a >= 0) & (b >= 0)
        r, c = a[both], b[both]
        rows.append(np.minimum(r, c))
        cols.append(np.maximum(r, c))
        weights.append(np.full(len(r), h * float(np.sqrt(np.dot(off, off)))))
    return ids, np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)


def bone_seeds(a: np.ndarray, b: np.ndarray, ids: np.ndarray, origin: np.ndarray, h: float):
    """The solid voxels each bone starts from, and its distance to each.

    Every bone is sampled every half voxel; a sample's own voxel is a seed when it is solid.
    A sample outside the solid (a bone that leaves the mesh, a floor root, a bone in the air
    between two separate pieces, a hollow shell whose inside the flood reached) is connected
    to the nearest solid voxel instead. A seed starts at its centre's exact distance to the
    bone segment rather than 0, so distances near a bone keep sub-voxel precision and two
    bones crossing one voxel (fingers at a coarse resolution) still differ.

    Parameters
    ----------
    a, b : (k, 3) float
        The bones' segments (a point where ``a == b``).
    ids : (nx, ny, nz) int64
        :func:`voxel_graph`'s node indices.
    origin : (3,) float
    h : float

    Returns
    -------
    bone, node : (s,) int64
        Seed pairs, sorted by bone then node, unique.
    distance : (s,) float64
        Distance from the node's centre to the bone segment.
    outside : (k,) bool
        Bones with at least one sample outside the solid.
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
    k = len(a)
    shape = np.asarray(ids.shape)
    length = np.linalg.norm(b - a, axis=1)
    steps = np.maximum(1, np.ceil(length / (0.5 * h))).astype(np.int64)
    bone = np.repeat(np.arange(k), steps + 1)
    start = np.concatenate([[0], np.cumsum(steps + 1)[:-1]]) if k else np.zeros(0, np.int64)
    t = (np.arange(len(bone)) - start[bone]) / steps[bone]
    pts = a[bone] + t[:, None] * (b - a)[bone]
    g = np.rint((pts - origin) / h).astype(np.int64)
    inside = np.all((g >= 0) & (g < shape), axis=1)
    node = np.full(len(pts), -1, dtype=np.int64)
    node[inside] = ids[g[inside, 0], g[inside, 1], g[inside, 2]]
    miss = node < 0
    if miss.any():
        from scipy.spatial import cKDTree

        solid_idx = np.argwhere(ids >= 0)           # C order: row r is node r
        tree = cKDTree(origin + h * solid_idx)
        _, nearest = tree.query(pts[miss])
        node[miss] = np.asarray(nearest, dtype=np.int64)
    outside = np.zeros(k, dtype=bool)
    outside[bone[miss]] = True
    key = np.unique(bone * (int(ids.max()) + 1) + node)
    bone, node = key // (int(ids.max()) + 1), key % (int(ids.max()) + 1)
    centres = origin + h * np.argwhere(ids >= 0)[node] if len(node) else np.zeros((0, 3))
    distance = np.empty(len(node))
    for q in range(k):                                  # each seed to its own bone
        sel = np.nonzero(bone == q)[0]
        if len(sel):
            distance[sel] = point_segment_distances(centres[sel], a[q:q + 1], b[q:q + 1])[:, 0]
    return bone, node, distance, outside


def vertex_bone_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray, solid: np.ndarray,
                          origin: np.ndarray, h: float):
    """Geodesic distance through the solid from every bone to every point.

    One Dijkstra search per bone (``scipy.sparse.csgraph.dijkstra``) on the 26-neighbourhood
    graph, from a virtual source node joined to the bone's seeds by edges as long as each
    seed's distance to the bone (:func:`bone_seeds`): a multi-source search with starting
    distances, in C. A point's distance is the trilinear interpolation of the distances at
    the 8 voxel centres around it, over those that are solid (renormalised; the point's own,
    rounded, voxel always is): the 8 corners of a cell are mutual 26-neighbours, so their
    distances differ by at most ``h * sqrt(3)`` and a bone reaches all of them or none, and
    weights stay continuous across voxel boundaries instead of stepping per voxel.

    Memory: the graph (13 undirected edges per solid voxel at most, stored both ways), and
    the searches run in blocks of bones of at most ``CELLS`` distances.

    Parameters
    ----------
    points : (n, 3) float
        Inside the box the grid was built on.
    a, b : (k, 3) float
        The bones' segments (:func:`bone_seeds`).
    solid : (nx, ny, nz) bool
        :func:`solid_voxels`.
    origin : (3,) float
    h : float

    Returns
    -------
    D : (n, k) float64
        Distance from point ``i`` to bone ``b``; ``inf`` where the point's solid component
        holds no seed of that bone.
    info : dict
        ``voxels`` (solid voxels, graph nodes), ``edges``, ``seeds``, ``outside`` ((k,) bool:
        the bones partly outside the solid, joined to the nearest solid voxels).
    """
    from scipy.sparse.csgraph import dijkstra

    points = np.asarray(points, dtype=np.float64)
    n, k = len(points), len(a)
    ids, rows, cols, w = voxel_graph(solid, h)
    N = int(np.count_nonzero(solid))
    seed_bone, seed_node, seed_dist, outside = bone_seeds(a, b, ids, origin, h)
    # csgraph reads an explicit 0 as "no edge": a seed exactly on a bone starts at 1e-9 voxel
    seed_w = np.maximum(seed_dist, 1e-9 * h)
    size = N + k
    G = sp.csr_matrix((np.concatenate([w, w, seed_w]),
                       (np.concatenate([rows, cols, N + seed_bone]), np.concatenate([cols, rows, seed_node]))),
                      shape=(size, size))
    # the 8 voxel centres around each point and their trilinear weights, as one sparse
    # (n, N) interpolation matrix: the 8 corners of a cell are mutual 26-neighbours, so the
    # solid ones all lie in one component of the graph and a bone reaches all or none of
    # them; the weights need no per-bone renormalisation and one product interpolates all
    g = (points - origin) / h
    base = np.floor(g).astype(np.int64)
    fr = g - base
    corner = base[:, None, :] + _CORNERS[None]                      # (n, 8, 3)
    cid = ids[corner[..., 0], corner[..., 1], corner[..., 2]]       # (n, 8), -1 off the solid
    tw = np.prod(np.where(_CORNERS[None] == 1, fr[:, None, :], 1.0 - fr[:, None, :]), axis=2)
    ok = (cid >= 0) & (tw > 0)       # the point's own voxel (rounded) is solid, weight >= 1/8
    tw = np.where(ok, tw, 0.0)
    tw /= tw.sum(axis=1, keepdims=True)
    r = np.repeat(np.arange(n), 8).reshape(n, 8)
    M = sp.csr_matrix((tw[ok], (r[ok], cid[ok])), shape=(n, size))
    D = np.empty((n, k))
    block = max(1, CELLS // max(1, size))
    for s in range(0, k, block):
        src = np.arange(s, min(k, s + block))
        dist = dijkstra(G, directed=True, indices=N + src)          # (c, N + k), inf: not reached
        D[:, src] = M @ dist.T                                       # inf stays inf (weights > 0)
    info = {"voxels": N, "edges": int(len(rows)), "seeds": int(len(seed_node)), "outside": outside}
    return D, info


def falloff_weights(D: np.ndarray, alpha: float, scale: float, min_distance: float | None = None) -> np.ndarray:
    """Dionne & de Lasa's falloff of geodesic distances: ``w = ((1 - a) d + a d²)⁻²``.

    ``d`` is the distance divided by ``scale`` (the mesh's bounding-box diagonal, so the
    weights do not depend on the model's units; the normalisation of the public
    implementations that follow the paper). ``a = 0`` is an inverse-square falloff, the
    smoothest; towards ``a = 1`` the squared term takes over (``d⁻⁴`` at 1), so the nearest
    bone dominates more and the binding is stiffer. As ``d`` is at most about 1, ``d²`` is
    small beside ``d`` and the effect of ``a`` is concentrated near 1: the relative weights
    change by the factor ``((1 - a) + a d)⁻²``. Not normalised.

    Parameters
    ----------
    D : (n, k) float
        Distances, ``inf`` for none (weight 0).
    alpha : float
        In [0, 1].
    scale : float
        Positive.
    min_distance : float, optional
        Distances are clamped to at least this (a point on a bone); default ``1e-6 * scale``.

    Returns
    -------
    (n, k) float64
    """
    D = np.asarray(D, dtype=np.float64)
    if min_distance is None:
        min_distance = 1e-6 * scale
    reached = np.isfinite(D)
    d = np.maximum(np.where(reached, D, scale), min_distance) / scale
    w = ((1.0 - alpha) * d + alpha * d * d) ** -2.0
    return np.where(reached, w, 0.0)


def leaf_extensions(table: BoneTable, solid: np.ndarray, origin: np.ndarray, h: float):
    """The segments through which leaf joints own what lies beyond them.

    :class:`~skelframe_plugins.lib.skin_weights.BoneTable`'s rule: a vertex beyond a leaf
    joint (past the end of the last bone of a chain: the head, a hand, a toe) follows the
    leaf. Applied per vertex and bone as ``rigid`` does, it switches a bone's weight from its
    owner to the leaf on the plane through the leaf, a step that creases the surface there.
    Here the leaf is a bone of its own instead: the bone's line continued beyond the leaf for
    as long as it stays inside the solid (sampled every half voxel), so its distance falls off
    like any bone's -- half and half on the plane through the leaf, the leaf's beyond it. A
    leaf outside the solid is a point.

    Parameters
    ----------
    table : BoneTable
    solid : (nx, ny, nz) bool
    origin : (3,) float
    h : float

    Returns
    -------
    bone : (t,) int64
        The bones that end at a leaf (``table.tip != table.owner``).
    a, b : (t, 3) float64
        The extension segments: from the leaf along the bone, to the last sample inside.
    """
    bone = np.nonzero(table.tip != table.owner)[0]
    a = table.b[bone]
    u = a - table.a[bone]
    u /= np.linalg.norm(u, axis=1, keepdims=True)            # leaves have positive length
    shape = np.asarray(solid.shape)
    reach = np.zeros(len(bone))
    steps = np.arange(int(np.ceil(np.linalg.norm(shape) * 2)) + 1) * (0.5 * h)   # the grid's diagonal
    for i in range(len(bone)):
        g = np.rint((a[i] + steps[:, None] * u[i] - origin) / h).astype(np.int64)
        inside = np.all((g >= 0) & (g < shape), axis=1)
        inside[inside] = solid[g[inside, 0], g[inside, 1], g[inside, 2]]
        # the first run of inside samples from the leaf on (none: the leaf is a point)
        out = np.nonzero(~inside)[0]
        last = (out[0] if len(out) else len(steps)) - 1
        reach[i] = steps[last] if last >= 0 else 0.0
    return bone.astype(np.int64), a, a + reach[:, None] * u


def joint_weights(Wb: np.ndarray, target: np.ndarray, n_joints: int) -> np.ndarray:
    """Bone weights to joint weights, rows normalised.

    Bone ``b``'s weight goes to joint ``target[b]`` (its owner, the parent joint, or for a
    leaf's extension the leaf: :func:`leaf_extensions`). A joint with several bones (a
    pelvis, a hand with its finger bones) takes the largest of them -- its nearest bone --
    not their sum, so a joint does not gain influence for having many children.

    Parameters
    ----------
    Wb : (n, k) float, non-negative
        Per-bone weights (:func:`falloff_weights`).
    target : (k,) int
        The joint of each bone.
    n_joints : int

    Returns
    -------
    (n, j) float64
        Rows summing to 1; a row of zeros where ``Wb`` has none.
    """
    n = len(Wb)
    W = np.zeros((n, int(n_joints)))
    for b, q in enumerate(np.asarray(target, dtype=np.int64)):
        np.maximum(W[:, q], Wb[:, b], out=W[:, q])
    total = W.sum(axis=1, keepdims=True)
    return np.divide(W, total, out=np.zeros_like(W), where=total > 0)


def adopt_orphan_joints(W: np.ndarray, table: BoneTable, max_influences: int, min_weight: float):
    """Make sure every joint that owns a bone keeps some weight after the pruning.

    :func:`~skelframe_plugins.lib.skin_weights.limit_influences` keeps the largest
    ``max_influences`` weights per vertex, then drops those below ``min_weight``; a short
    bone between two longer ones (a spine segment on a coarse mesh) can lose everywhere, and
    its joint would move nothing. Such a joint *adopts* the vertex where its weight is
    largest (ties: the lower vertex; a vertex adopted once is not taken again): its weight
    there is raised just above the row's ``max_influences``-th largest weight and to at
    least ``min_weight``, so that it survives the same cut; the pruning renormalises the row.
    The counterpart of :func:`~skelframe_plugins.lib.skin_weights.adopt_orphans` for heat.
    A joint whose bones reach no vertex (weight 0 everywhere) stays without weight.

    Parameters
    ----------
    W : (n, j) float, non-negative
        Joint weights (:func:`joint_weights`); changed in place (adopted rows no longer sum
        to 1 until they are pruned).
    table : BoneTable
    max_influences : int
    min_weight : float

    Returns
    -------
    list of int
        The joints that adopted a vertex, in joint order of their pass.
    """
    n, j = W.shape
    if n == 0:
        return []
    kmax = max(1, min(int(max_influences), j))
    # joints of a bone of positive length, or of a point bone (a deforming joint without a
    # bone, BoneTable); not a zero-length bone that only duplicates a joint to branch
    real = (np.linalg.norm(table.b - table.a, axis=1) > 0) | (table.bone[:, 0] == table.bone[:, 1])
    owners = np.unique(table.owner[real])
    adopted = []
    taken = np.zeros(n, dtype=bool)
    for _ in range(j):            # an adoption pushes a weight out of its row: check again
        # what limit_influences keeps: the k largest per row (ties: lower joint), >= min_weight
        top = np.argsort(-W, axis=1, kind="stable")[:, :kmax]
        wtop = np.take_along_axis(W, top, axis=1)
        keep = (wtop >= min_weight) & (wtop > 0)
        keep[:, 0] = True
        kept = np.zeros(j, dtype=bool)
        kept[top[keep]] = True
        changed = False
        for q in owners:
            if kept[q]:
                continue
            cand = np.where(taken, 0.0, W[:, q])
            v = int(np.argmax(cand))
            if cand[v] <= 0:
                continue
            W[v, q] = float(np.nextafter(max(wtop[v, kmax - 1], min_weight), np.inf))
            taken[v] = True
            adopted.append(int(q))
            changed = True
        if not changed:
            break
    return adopted


def voxel_weights(points: np.ndarray, faces: np.ndarray, table: BoneTable, *, resolution: int = 96,
                  alpha: float = 1.0):
    """Geodesic voxel binding weights of a mesh (Dionne & de Lasa 2013), every vertex weighted.

    Parameters
    ----------
    points : (n, 3) float
        Vertex positions.
    faces : (m, 3) int
    table : BoneTable
    resolution : int
        Voxels along the longest side of the mesh's bounding box.
    alpha : float
        The falloff's stiffness, in [0, 1] (:func:`falloff_weights`).

    Returns
    -------
    W : (n, j) float64
        Dense weights, rows summing to 1, not pruned.
    info : dict
        ``voxels``, ``grid`` (its shape), ``voxel_size``, ``edges``, ``seeds``,
        ``bones_outside``, ``rigid_vertices`` (reached by no bone through the solid: bound
        to their nearest bone, :func:`~skelframe_plugins.lib.skin_weights.rigid_joint`).
    """
    points = np.asarray(points, dtype=np.float64)
    n, j = len(points), table.n_joints
    W, info = empty_weights(points, table, {"voxels": 0, "grid": [0, 0, 0], "voxel_size": 0.0, "edges": 0,
                                            "seeds": 0, "bones_outside": 0, "rigid_vertices": 0})
    if n == 0 or table.n_bones == 0:
        return W, info
    solid, origin, h = solid_voxels(points, faces, resolution)
    leaf, ext_a, ext_b = leaf_extensions(table, solid, origin, h)
    a, b = np.vstack([table.a, ext_a]), np.vstack([table.b, ext_b])
    target = np.concatenate([table.owner, table.tip[leaf]])
    D, dinfo = vertex_bone_distances(points, a, b, solid, origin, h)
    info.update(voxels=dinfo["voxels"], edges=dinfo["edges"], seeds=dinfo["seeds"],
                bones_outside=int(np.count_nonzero(dinfo["outside"][:table.n_bones])),
                grid=[int(x) for x in solid.shape], voxel_size=float(h))
    scale = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) or 1.0
    W = joint_weights(falloff_weights(D, alpha, scale), target, j)
    lost = np.nonzero(W.sum(axis=1) == 0)[0]
    if len(lost):
        W[lost, rigid_joint(points[lost], table)] = 1.0
        info["rigid_vertices"] = int(len(lost))
    return W, info
