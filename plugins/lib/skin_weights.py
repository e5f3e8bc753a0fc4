"""Skin weights: which joints move each vertex, and how much (numpy, scipy, open3d's ray caster).

Not a stage: the numerical core of the skinning stages ``rigid`` and ``heat``
(``skelframe_plugins.skinning``). Everything here works on arrays: vertex positions, the
skeleton's joints ``C (j, 3)`` and parents ``P (j,)``, a Laplacian, and returns weights as an
``(n, j)`` array or ``scipy.sparse.csr_matrix`` whose rows sum to 1.

Conventions
-----------
*Bones.* Every skeleton edge ``P[c] -> c`` is a bone, the segment from the parent joint to
the child joint (:attr:`skelframe.artifacts.Skeleton.bones` order: ascending child index).

*A bone's weight goes to its parent joint*, the joint at the head of the bone: in linear blend
skinning a joint's transform rotates geometry about the joint's own position, so the segment
from the shoulder to the elbow follows the shoulder (UsdSkel and glTF weight joints, not
bones; Blender names a bone after its head joint too).

*A leaf joint owns what lies beyond it.* A vertex whose nearest bone ends at a leaf joint
(head, hand, toe, tail tip) and whose projection on that bone's line lies past the leaf
(parameter ``t > 1`` along parent -> leaf) follows the leaf: the head follows ``head``, not the
neck. Without this rule leaf joints would never move a vertex.

*Joints that do not deform.* A ``deforms`` mask (j,) bool (game rigs carry a floor root or
control joints that must get no weight) removes joints from the weights: a bone whose parent
does not deform is dropped, and a leaf that does not deform leaves what lies beyond it to its
bone. The segment from a joint that does not deform to its child is not a bone of the body:
in game rigs it runs from a root on the floor to the pelvis, or to a foot hung from the root
for inverse kinematics, through the legs or through the air, and giving it to the child would
let the foot pull the whole leg (as in glTF and Blender, a joint's bone starts at the joint).
A deforming joint left without any bone (such a foot, when it is a leaf) is a *point bone*,
a segment of length 0 at the joint, so that it still moves what lies around it.

*Ties* (equal distances, e.g. the zero-length bones of a joint duplicated to branch) go to
the lowest bone index, so every result is deterministic.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from skelframe.errors import StageError
from skelframe_plugins.lib.distances import point_segment_distances

__all__ = ["BoneTable", "bone_table", "empty_weights", "deforming_joints", "nearest_bones", "rigid_joint", "one_hot", "barycentric_mass",
           "segment_visibility", "nearest_visible_bones", "adopt_orphans", "heat_weights", "limit_influences",
           "check_skinning_inputs", "attach_effectors", "placement_roots", "triangle_scene", "CHUNK"]

#: points per block in the distance computations, so memory stays ``O(CHUNK * bones)``
CHUNK = 32768


class BoneTable:
    """The bones of a skeleton and the joint each bone's weight goes to.

    Parameters
    ----------
    joints : (j, 3) float
        Joint positions ``C``.
    parents : (j,) int
        Parent indices ``P`` (-1 for a root), parents before children.
    deforms : (j,) bool, optional
        Which joints may receive weight; default all.

    Attributes
    ----------
    a, b : (k, 3) float64
        Start (parent end) and end (child end) of every kept bone.
    bone : (k, 2) int64
        ``(parent, child)`` joint indices of every kept bone, ascending child index, then
        the point bones ``(q, q)`` in joint order.
    owner : (k,) int64
        The joint a kept bone's weight goes to: its parent (``bone[:, 0]``), which deforms.
        Point bones (``bone[i, 0] == bone[i, 1]``, length 0) come last, one for every
        deforming joint that owns no bone and is no bone's tip.
    tip : (k,) int64
        The joint that owns what lies beyond the bone's child end: the child if it is a
        deforming leaf of positive bone length, else ``owner``.
    n_joints : int
    deforms : (j,) bool
    """

    def __init__(self, joints, parents, deforms=None):
        C = np.asarray(joints, dtype=np.float64)
        P = np.asarray(parents, dtype=np.int64)
        j = len(C)
        d = np.ones(j, dtype=bool) if deforms is None else np.asarray(deforms, dtype=bool).reshape(-1)
        if d.shape != (j,):
            raise ValueError(f"deforms must have shape ({j},), got {d.shape}")
        child = np.nonzero(P >= 0)[0]
        child = child[d[P[child]]]                 # bones start at a joint that deforms
        par = P[child]
        has_child = np.zeros(j, dtype=bool)
        has_child[P[P >= 0]] = True
        length = np.linalg.norm(C[child] - C[par], axis=1)
        leaf = ~has_child[child] & d[child] & (length > 0)
        tip = np.where(leaf, child, par)
        # a deforming joint that would move nothing gets a point bone at its own position
        covered = np.zeros(j, dtype=bool)
        covered[par] = True
        covered[tip] = True
        point = np.nonzero(d & ~covered)[0]
        par, child = np.concatenate([par, point]), np.concatenate([child, point])
        self.n_joints = j
        self.deforms = d
        self.joints = C
        self.bone = np.stack([par, child], axis=1).astype(np.int64)
        self.a, self.b = C[par], C[child]
        self.owner = par.astype(np.int64)
        self.tip = np.concatenate([tip, point]).astype(np.int64)

    @property
    def n_bones(self) -> int:
        return int(len(self.owner))


def bone_table(joints, parents, deforms=None) -> BoneTable:
    """:class:`BoneTable` of a skeleton (see there for the parameters)."""
    return BoneTable(joints, parents, deforms)


def deforming_joints(skeleton) -> np.ndarray | None:
    """(j,) bool from ``skeleton.info["deforms"]`` (a list of booleans), or None: every joint
    deforms. Check it first with :func:`check_skinning_inputs`."""
    d = skeleton.info.get("deforms") if isinstance(skeleton.info, dict) else None
    return None if d is None else np.asarray(d, dtype=bool)


def _segment_params(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) parameter of each point's projection on the line of its own segment ``a[i] -> b[i]``,
    unclamped (0 for a zero-length segment)."""
    ab = b - a
    len2 = np.einsum("ij,ij->i", ab, ab)
    t = np.einsum("ij,ij->i", points - a, ab)
    return np.divide(t, len2, out=np.zeros_like(t), where=len2 > 0)


def _distances(points: np.ndarray, table: BoneTable) -> np.ndarray:
    return point_segment_distances(points, table.a, table.b)


def _target_joint(points: np.ndarray, table: BoneTable, bone: np.ndarray) -> np.ndarray:
    """(n,) the joint that bone ``bone[i]`` gives point ``i`` to: its owner, or the leaf beyond it."""
    t = _segment_params(points, table.a[bone], table.b[bone])
    return np.where(t > 1.0, table.tip[bone], table.owner[bone])


def nearest_bones(points: np.ndarray, table: BoneTable) -> np.ndarray:
    """(n,) int64 index of each point's nearest kept bone (ties: the lowest index)."""
    points = np.asarray(points, dtype=np.float64)
    out = np.zeros(len(points), dtype=np.int64)
    if table.n_bones == 0:
        return out
    for s in range(0, len(points), CHUNK):
        out[s:s + CHUNK] = np.argmin(_distances(points[s:s + CHUNK], table), axis=1)
    return out


def rigid_joint(points: np.ndarray, table: BoneTable) -> np.ndarray:
    """The one joint each point follows: its nearest bone's joint, or the leaf beyond it.

    Parameters
    ----------
    points : (n, 3) float
    table : BoneTable

    Returns
    -------
    (n,) int64
        Joint indices. A skeleton without a usable bone (one joint, or no deforming bone)
        binds each point to its nearest deforming joint (ties: the lowest index).
    """
    points = np.asarray(points, dtype=np.float64)
    if table.n_bones == 0:
        ids = np.nonzero(table.deforms)[0]
        if len(ids) == 0:
            raise StageError("skinning: no joint of the skeleton deforms (every 'deforms' flag is false)")
        out = np.empty(len(points), dtype=np.int64)
        for s in range(0, len(points), CHUNK):
            d = np.linalg.norm(points[s:s + CHUNK, None, :] - table.joints[ids][None], axis=2)
            out[s:s + CHUNK] = ids[np.argmin(d, axis=1)]
        return out
    return _target_joint(points, table, nearest_bones(points, table))


def one_hot(joint: np.ndarray, n_joints: int) -> sp.csr_matrix:
    """(n, j) CSR matrix with a single 1 per row, at ``joint[i]``."""
    joint = np.asarray(joint, dtype=np.int64)
    n = len(joint)
    return sp.csr_matrix((np.ones(n), joint, np.arange(n + 1)), shape=(n, n_joints))


def barycentric_mass(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n,) float64 lumped mass: a third of the area of every triangle around each vertex."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    return np.bincount(f.reshape(-1), weights=np.repeat(area / 3.0, 3), minlength=len(v))


def triangle_scene(vertices, faces, why: str = "the ray caster"):
    """open3d's ray-casting scene (Embree) of the triangles, as float32; one a stage can share.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    why : str
        What needs it, for the error when open3d is missing.

    Returns
    -------
    open3d.t.geometry.RaycastingScene
        Empty when there are no faces.
    """
    try:
        import open3d as o3d
    except ImportError as exc:  # fail on first use with the original error
        raise StageError(f"skinning: {why} needs open3d ({exc})") from None
    scene = o3d.t.geometry.RaycastingScene()
    if len(faces):
        scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, dtype=np.float64).astype(np.float32)),
                            o3d.core.Tensor(np.asarray(faces, dtype=np.int64).astype(np.uint32)))
    return scene


def segment_visibility(vertices: np.ndarray, faces: np.ndarray, parts: np.ndarray | None = None,
                       extent: np.ndarray | None = None, offset: float | None = None, scene=None):
    """A test of which segments the mesh does not block, with open3d's ray caster (Embree).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    parts : (n,) int, optional
        A part label per vertex (``Mesh.components``): a segment from vertex ``i`` is then
        blocked only by the triangles of ``i``'s own part. Default: by every triangle.
    extent : (2, 3) float, optional
        A box holding every segment end (the mesh's and the skeleton's bounding box); needed
        with ``parts``, default the mesh's bounding box.
    offset : float, optional
        How far from its start a segment begins to count (its start is a vertex *on* the
        mesh, which every ray from it would hit at once); default ``1e-4`` of the box's
        largest side.
    scene : open3d.t.geometry.RaycastingScene, optional
        Without ``parts``: the mesh's own scene (:func:`triangle_scene`), if the caller has
        built it already.

    Returns
    -------
    callable ``visible(i (q,) int, x (q, 3)) -> (q,) bool``
        True where no triangle crosses the segment from vertex ``i[k]`` (less ``offset``) to
        the point ``x[k]``; segments shorter than ``2 * offset`` count as visible.

    Notes
    -----
    With ``parts``, one scene still holds every triangle: each part is moved to its own cell
    of a grid whose cells are three times the box (the rays of a part are moved with it), so
    no ray can reach another part. The cells stay within ``3 * ceil(parts ** (1/3))`` boxes,
    so float32 rounding (1e-7 of the coordinates) stays far below ``offset``.
    """
    import open3d as o3d  # noqa: F401  (triangle_scene says so when it is missing)

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if extent is None:
        extent = np.stack([v.min(axis=0), v.max(axis=0)]) if len(v) else np.zeros((2, 3))
    extent = np.asarray(extent, dtype=np.float64)
    side = float(np.max(extent[1] - extent[0]))
    if offset is None:
        offset = 1e-4 * side
    shift = np.zeros((len(v), 3))
    if parts is not None and len(v):
        parts = np.asarray(parts, dtype=np.int64)
        g = max(1, int(np.ceil(np.cbrt(parts.max() + 1) - 1e-9)))
        cell = np.stack([parts % g, (parts // g) % g, parts // (g * g)], axis=1)
        shift = cell * (3.0 * max(side, 1e-300)) - extent[0]          # each part near its cell's origin
    if scene is None or parts is not None:
        scene = triangle_scene(v + shift, f, "the visibility test")

    def visible(i: np.ndarray, x: np.ndarray) -> np.ndarray:
        i = np.asarray(i, dtype=np.int64)
        p = v[i]
        d = np.asarray(x, dtype=np.float64) - p
        length = np.linalg.norm(d, axis=1)
        out = np.ones(len(i), dtype=bool)
        test = np.nonzero(length > 2 * offset)[0]
        if len(test) == 0 or len(f) == 0:
            return out
        u = d[test] / length[test, None]
        origin = p[test] + shift[i[test]] + offset * u
        # the direction is the rest of the segment, so t in [0, 1] spans it
        rays = np.concatenate([origin, d[test] - offset * u], axis=1).astype(np.float32)
        hit = scene.test_occlusions(o3d.core.Tensor(rays), tnear=0.0, tfar=1.0).numpy()
        out[test] = ~hit.astype(bool)
        return out

    return visible


def nearest_visible_bones(points: np.ndarray, table: BoneTable, visible, rel_tie: float = 1e-4):
    """Each point's nearest bones, and which of them it can see (Pinocchio's rule).

    A point's candidates are its nearest bone and every bone within ``1 + rel_tie`` times
    that distance (ties by bone index); the visible ones among them heat it. A point that
    sees none of its nearest bones gets no heat of its own, and its weights come from its
    neighbours by diffusion rather than from a farther bone it happens to see: the nearest
    bone says which body part a vertex belongs to, the visibility test only whether that
    bone may heat it. This is the rule of both reference implementations: Pinocchio
    (``attachment.cpp``) tests visibility only for the bones within 1.0001 x the nearest
    distance, Blender's heat weighting (``heat_source_closest``) within ``1 + 1e-4``, hence
    the default; neither falls back to a farther bone. (On the 16 rigged dev models, against
    the artists' weights, falling back to the nearest *visible* bone instead gives RigNet L1
    0.509 against this rule's 0.500, and posed vertex error 0.94 % against 0.89 %.)

    Parameters
    ----------
    points : (n, 3) float
    table : BoneTable
    visible : callable ``(i (q,) int, x (q, 3)) -> (q,) bool`` (:func:`segment_visibility`):
        whether point ``i`` sees the point ``x``
    rel_tie : float
        Relative tolerance of a tie with the nearest bone.

    Returns
    -------
    distance : (n,) float64
        Distance to the nearest bone where the point sees one of its candidates, ``inf``
        where it sees none of them.
    rows, bones : (z,) int64
        Point ``rows[k]`` sees its candidate bone ``bones[k]`` (ascending point, then bone
        index; points that see none are absent).
    """
    points = np.asarray(points, dtype=np.float64)
    n, k = len(points), table.n_bones
    dist = np.full(n, np.inf)
    rows_out, bones_out = [], []
    if k == 0 or n == 0:
        return dist, np.zeros(0, np.int64), np.zeros(0, np.int64)
    for s in range(0, n, CHUNK):
        pts = points[s:s + CHUNK]
        D = _distances(pts, table)                                  # (q, k)
        near = D.min(axis=1)                                        # (q,)
        # row-major: ascending point, then bone index
        r, b = np.nonzero(D <= near[:, None] * (1.0 + rel_tie))
        a_, b_ = table.a[b], table.b[b]
        t = np.clip(_segment_params(pts[r], a_, b_), 0.0, 1.0)
        seen = visible(r + s, a_ + t[:, None] * (b_ - a_))
        r, b = r[seen], b[seen]
        dist[s + r] = near[r]
        rows_out.append(r + s)
        bones_out.append(b)
    return (dist, np.concatenate(rows_out).astype(np.int64, copy=False),
            np.concatenate(bones_out).astype(np.int64, copy=False))


def adopt_orphans(points: np.ndarray, table: BoneTable, visible, dist: np.ndarray, rows: np.ndarray,
                  bones: np.ndarray, candidates: int = 64):
    """Heat sources for the joints that heat no vertex (:func:`nearest_visible_bones`).

    A joint that owns a bone of positive length but heats no vertex (no vertex sees it as
    its nearest bone: a short spine segment between two longer ones on a coarse mesh) would
    get no heat, hence no weight at all, and would move nothing when animated. Such a joint
    *adopts* one vertex: among the vertices that see some bone, the one whose distance to one
    of the joint's bones is the smallest multiple of its distance to its own nearest bone
    (ties: the lower vertex, then the lower bone) and that can see that bone (the
    ``candidates`` best are tried). That vertex is then heated by both bones, each by ``c / d²`` of its own distance.
    A joint whose bones no vertex can see stays without weight.

    Parameters
    ----------
    points : (n, 3) float
    table : BoneTable
    visible : callable (:func:`segment_visibility`)
    dist, rows, bones : what :func:`nearest_visible_bones` returned
    candidates : int

    Returns
    -------
    rows, bones : (z,) int64
        The adopted (vertex, bone) pairs, one per adopting joint, in joint order.
    """
    points = np.asarray(points, dtype=np.float64)
    extra_r, extra_b = [], []
    if table.n_bones == 0 or len(rows) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    got = np.zeros(table.n_joints, dtype=bool)
    got[_target_joint(points[rows], table, bones)] = True
    # bones of positive length, and the point bones; not the zero-length bones that only
    # duplicate a joint to branch (their joint's weight is its twin's)
    real = (np.linalg.norm(table.b - table.a, axis=1) > 0) | (table.bone[:, 0] == table.bone[:, 1])
    seen = np.nonzero(np.isfinite(dist))[0]
    for q in np.unique(table.owner[real]):
        if got[q]:
            continue
        own = np.nonzero((table.owner == q) & real)[0]
        D = point_segment_distances(points[seen], table.a[own], table.b[own])   # (s, |own|)
        ratio = D / np.maximum(dist[seen], 1e-300)[:, None]               # (s, |own|)
        flat = np.argsort(ratio.reshape(-1), kind="stable")[:candidates]  # vertex-major: ties by vertex
        vi, bi = seen[flat // len(own)], own[flat % len(own)]
        ok = _target_joint(points[vi], table, bi) == q                    # not beyond a leaf
        vi, bi = vi[ok], bi[ok]
        if len(vi) == 0:
            continue
        a, b = table.a[bi], table.b[bi]
        t = np.clip(_segment_params(points[vi], a, b), 0.0, 1.0)
        sees = np.nonzero(visible(vi, a + t[:, None] * (b - a)))[0]
        if len(sees):
            extra_r.append(vi[sees[0]])
            extra_b.append(bi[sees[0]])
    return np.asarray(extra_r, dtype=np.int64), np.asarray(extra_b, dtype=np.int64)


def empty_weights(points: np.ndarray, table: BoneTable, info: dict) -> tuple[np.ndarray, dict]:
    """The start of every smooth skinning method: zero weights, and the cases with nothing to
    solve done already (no vertex; no bone, where every vertex follows its joint rigidly).

    Parameters
    ----------
    points : (n, 3) float
    table : BoneTable
    info : dict
        The method's report, with a ``rigid_vertices`` count to fill.

    Returns
    -------
    W : (n, j) float64
        Zeros, or one-hot rows when ``table`` has no bone.
    info : dict
        ``info``, with ``rigid_vertices = n`` when ``table`` has no bone.
    """
    n = len(points)
    W = np.zeros((n, table.n_joints))
    if n and table.n_bones == 0:
        W[np.arange(n), rigid_joint(points, table)] = 1.0
        info["rigid_vertices"] = n
    return W, info


def heat_weights(L: sp.spmatrix, mass: np.ndarray, points: np.ndarray, table: BoneTable, visible,
                 components: tuple[int, np.ndarray], *, c: float = 1.0, solver: str = "auto",
                 min_distance: float | None = None, hidden_visible=None):
    """Bone heat weights (Baran & Popović 2007), every connected component solved.

    For every joint ``q`` that receives heat, solve ``(-Δ + H) w_q = H p_q`` on the surface:

    * ``Δ = -M⁻¹ L`` is the surface Laplacian, ``L`` the (positive semi-definite) cotangent
      stiffness matrix and ``M`` the lumped vertex areas. ``L`` alone is the *integrated*
      operator (units of length⁰), ``H`` has units of length⁻² like Δ itself, so the two may
      only be added once ``L`` is divided by the areas: the system is ``(M⁻¹ L + H) w = H p``.
      Multiplied through by ``M`` it is ``(L + M H) w = M H p``, the same solution with a
      symmetric positive definite matrix, factored once (Cholesky) for every joint. Without
      the areas the balance between diffusion and heat would depend on the mesh's
      resolution and units.
    * ``H`` is diagonal, ``H_ii = k c / d_i²`` with ``d_i`` the distance from vertex ``i`` to
      its nearest bone and ``k`` the number of the bones tied at that distance that it sees,
      0 when it sees none of them (:func:`nearest_visible_bones`: not a farther bone instead);
      ``p_q[i] = 1/k`` for each of those bones whose weight goes to ``q``
      (:class:`BoneTable`: the parent joint, or the leaf beyond a last bone). In general
      every bone ``b`` that heats vertex ``i`` adds ``c / d_ib²`` to ``H_ii`` and its share
      to ``p``: the same for exact ties, and what a vertex adopted by an otherwise unheated
      joint gets (:func:`adopt_orphans`). ``c = 1`` is the paper's choice ("corresponding to
      anisotropic heat diffusion", more natural than the volumetric equilibrium's 0.22).
      Reference implementations scale their operator differently (by our reading of their
      code, Pinocchio divides its cotangent rows by the one-ring's doubled triangle areas and
      Blender's ``meshlaplacian`` halves Meyer's operator), so their ``c = 1`` is about this
      function's ``c = 3`` and ``c = 2``: crisper weights than the paper's equation.

    The weights of every vertex sum to 1 (the sum of the ``p_q`` is 1 wherever ``H`` is not
    0), and lie in [0, 1] when ``L`` has no negative weight (the intrinsic Laplacian). The
    matrix is block diagonal, one block per connected component; a component where no vertex
    sees its nearest bone (or has no area) has a singular block and is bound rigidly instead
    (:func:`rigid_joint`), so no vertex is left without weight.

    Parameters
    ----------
    L : (n, n) sparse float64
        Cotangent stiffness matrix, positive semi-definite (``skelframe_plugins.lib.laplacian``).
    mass : (n,) float64
        Lumped vertex areas (:func:`barycentric_mass`).
    points : (n, 3) float
        Vertex positions.
    table : BoneTable
    visible : callable
        :func:`segment_visibility` of the mesh.
    components : (int, (n,) int64)
        Connected components of the mesh (``Mesh.components``).
    c : float
    solver : str
        A factoring solver of :mod:`skelframe_plugins.lib.laplacian` (``auto``: CHOLMOD when
        cvxopt is installed, else SuperLU).
    min_distance : float, optional
        Distances are clamped to at least this (a vertex on a bone); default 1e-6 of the
        bounding box.
    hidden_visible : callable ``(i (q,) int, x (q, 3)) -> (q,) bool``, optional
        A second visibility test, like ``visible``, for the components in which no vertex
        sees its nearest bone with ``visible`` (the heat stage's ``visibility = "mesh"``: any triangle blocks,
        and then a part hidden under others is looked at alone, blocked by its own triangles
        only). Default: none, such a component is bound rigidly.

    Returns
    -------
    W : (n, j) float64
        Dense weights, rows summing to 1.
    info : dict
        ``rigid_vertices`` (bound rigidly: their component saw no bone), ``rigid_components``,
        ``unseen_vertices`` (see none of their nearest bones, weighted by diffusion),
        ``solved_joints``,
        ``adopted`` (joints heated through an adopted vertex, :func:`adopt_orphans`),
        ``hidden_parts`` (components heated through ``hidden_visible``).
    """
    from skelframe_plugins.lib.laplacian import factorize

    points = np.asarray(points, dtype=np.float64)
    n, j = len(points), table.n_joints
    W, info = empty_weights(points, table, {"rigid_vertices": 0, "rigid_components": 0,
                                            "unseen_vertices": 0, "solved_joints": 0, "adopted": 0,
                                            "hidden_parts": 0})
    if n == 0 or table.n_bones == 0:
        return W, info
    if min_distance is None:
        min_distance = 1e-6 * float(np.max(points.max(axis=0) - points.min(axis=0)) or 1.0)
    dist, rows, bones = nearest_visible_bones(points, table, visible)
    count, label = components
    if hidden_visible is not None:
        # a part in which no vertex sees its nearest bone (a plate under another plate, an
        # eye behind its lid) is looked at again with the second test, its own triangles only
        lit = np.zeros(count, dtype=bool)
        lit[label[rows]] = True
        dark = np.nonzero(~lit[label])[0]
        if len(dark):
            d2, r2, b2 = nearest_visible_bones(points[dark], table, lambda i, x: hidden_visible(dark[i], x))
            dist[dark] = d2
            rows, bones = np.concatenate([rows, dark[r2]]), np.concatenate([bones, b2])
            order = np.lexsort((bones, rows))                 # ascending vertex, then bone
            rows, bones = rows[order], bones[order]
            info["hidden_parts"] = int(len(np.unique(label[dark[r2]]))) if len(r2) else 0
            in_dark = np.zeros(n, dtype=bool)
            in_dark[dark] = True
            first = visible

            def visible(i, x):      # a hidden part's vertex adopts through its own test too
                i = np.asarray(i, dtype=np.int64)
                out = first(i, x)
                d = in_dark[i]
                if d.any():
                    out[d] = hidden_visible(i[d], np.asarray(x)[d])
                return out
    more_r, more_b = adopt_orphans(points, table, visible, dist, rows, bones)
    info["adopted"] = int(len(more_r))
    rows, bones = np.concatenate([rows, more_r]), np.concatenate([bones, more_b])
    # every (vertex, bone) pair heats with c / d²: k c / d² for k bones tied at d (Baran)
    a, b = table.a[bones], table.b[bones]
    t = np.clip(_segment_params(points[rows], a, b), 0.0, 1.0)
    d_pair = np.maximum(np.linalg.norm(points[rows] - (a + t[:, None] * (b - a)), axis=1), min_distance)
    heat = c / d_pair ** 2
    H = np.bincount(rows, weights=heat, minlength=n)
    seen = H > 0
    MH = np.asarray(mass, dtype=np.float64) * H
    # which joint each pair heats (the bone's owner, or the leaf beyond it), with its share
    target = _target_joint(points[rows], table, bones)
    P = sp.csr_matrix((heat / H[rows], (rows, target)), shape=(n, j))

    heated = np.zeros(count, dtype=bool)
    heated[label[MH > 0]] = True
    solve = heated[label]
    rigid = np.nonzero(~solve)[0]
    if len(rigid):
        W[rigid, rigid_joint(points[rigid], table)] = 1.0
        info["rigid_vertices"] = int(len(rigid))
        info["rigid_components"] = int(np.count_nonzero(~heated[np.unique(label)]))
    info["unseen_vertices"] = int(np.count_nonzero(solve & ~seen))
    S = np.nonzero(solve)[0]
    if len(S) == 0:
        return W, info
    # (-Δ + H) w = H p with -Δ = M⁻¹ L (L: cotangent stiffness, dimensionless; M: vertex areas,
    # length²; H: length⁻²), times M: (L + M H) w = M H p, symmetric positive definite on every
    # heated component, and invariant to the mesh's units and resolution
    Ls = sp.csr_matrix(L)[S][:, S]
    A = (Ls + sp.diags(MH[S])).tocsc()
    B = sp.csr_matrix(P[S].multiply(MH[S][:, None]))
    cols = np.unique(B.indices)                               # joints that receive heat
    info["solved_joints"] = int(len(cols))
    # the solver's own ordering: the field stage's nested dissection was no faster here (horse,
    # 1M faces: the back-substitutions, one per joint, got slower than the factorisation gained)
    factor = factorize(A, solver)
    X = factor.solve(np.ascontiguousarray(B[:, cols].toarray()))
    if not np.all(np.isfinite(X)):
        raise StageError("skinning heat: the weight solve produced non-finite values (a part of "
                         "the mesh without area?); use skinning.name = \"rigid\"")
    np.maximum(X, 0.0, out=X)                                 # round-off below 0
    W[np.ix_(S, cols)] = X
    return W, info


def limit_influences(W, max_influences: int = 4, min_weight: float = 0.0) -> sp.csr_matrix:
    """At most ``max_influences`` joints per vertex, none below ``min_weight``, rows summing to 1.

    Parameters
    ----------
    W : (n, j) array or sparse, non-negative
        Every row has a positive entry.
    max_influences : int
        Keep this many of the largest weights per row (ties: the lower joint index).
    min_weight : float
        Then drop weights below this (the largest weight of a row is always kept).

    Returns
    -------
    (n, j) scipy.sparse.csr_matrix float64
        Canonical (sorted column indices per row), every row summing to 1.
    """
    W = W.toarray() if sp.issparse(W) else np.asarray(W, dtype=np.float64)
    n, j = W.shape
    k = max(1, min(int(max_influences), j))
    if n == 0:
        return sp.csr_matrix((0, j))
    # the k largest of each row, ties by joint index: a stable sort of -W
    top = np.argsort(-W, axis=1, kind="stable")[:, :k]
    w = np.take_along_axis(W, top, axis=1)
    keep = (w >= min_weight) & (w > 0)
    keep[:, 0] = True                     # the largest weight of a row stays, whatever it is
    w = np.where(keep, w, 0.0)
    total = w.sum(axis=1)
    if np.any(total <= 0) or not np.all(np.isfinite(total)):
        bad = int(np.nonzero(~(total > 0) | ~np.isfinite(total))[0][0])
        raise StageError(f"skinning: vertex {bad} has no positive weight")
    w /= total[:, None]
    # CSR with columns ascending in every row
    o = np.argsort(np.where(keep, top, j), axis=1, kind="stable")
    cols = np.take_along_axis(top, o, axis=1)
    vals = np.take_along_axis(w, o, axis=1)
    mask = np.take_along_axis(keep, o, axis=1)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(mask.sum(axis=1), out=indptr[1:])
    out = sp.csr_matrix((vals[mask], cols[mask], indptr), shape=(n, j))
    out.has_sorted_indices = True
    return out


def check_skinning_inputs(kind_name: str, mesh, skeleton) -> None:
    """Raise a one-line StageError unless ``mesh`` and ``skeleton`` can be skinned.

    Parameters
    ----------
    kind_name : str
        ``skinning <name>``, the start of the message.
    mesh : skelframe.artifacts.Mesh
    skeleton : skelframe.artifacts.Skeleton
    """
    from skelframe.artifacts import Mesh, Skeleton

    if not isinstance(mesh, Mesh) or not isinstance(skeleton, Skeleton):
        raise StageError(f"{kind_name}: expected a Mesh and a Skeleton, got {type(mesh).__name__} "
                         f"and {type(skeleton).__name__}")
    if skeleton.n_joints == 0:
        raise StageError(f"{kind_name}: the skeleton has no joint")
    if not np.all(np.isfinite(skeleton.joints)):
        bad = int(np.nonzero(~np.all(np.isfinite(skeleton.joints), axis=1))[0][0])
        raise StageError(f"{kind_name}: joint {bad} ({skeleton.names[bad]}) has a non-finite position")
    if not np.all(np.isfinite(mesh.vertices)):
        bad = int(np.nonzero(~np.all(np.isfinite(mesh.vertices), axis=1))[0][0])
        raise StageError(f"{kind_name}: vertex {bad} has a non-finite position")
    if mesh.n_faces and (int(mesh.faces.min()) < 0 or int(mesh.faces.max()) >= mesh.n_vertices):
        raise StageError(f"{kind_name}: a face refers to a vertex the mesh does not have "
                         f"(it has {mesh.n_vertices})")
    deforms = skeleton.info.get("deforms") if isinstance(skeleton.info, dict) else None
    if deforms is not None:
        d = np.asarray(deforms)
        if d.shape != (skeleton.n_joints,) or d.dtype != bool:
            raise StageError(f"{kind_name}: skeleton.info['deforms'] must be {skeleton.n_joints} "
                             f"booleans, got {d.dtype}{d.shape}")
        if not d.any():
            raise StageError(f"{kind_name}: no joint of the skeleton deforms (every 'deforms' flag is false)")


def extend_leaves(table: BoneTable, vertices: np.ndarray, faces: np.ndarray, scene=None) -> BoneTable:
    """The table with a bone of its own for every leaf joint: its last bone's line continued
    from the leaf to where it leaves the mesh.

    The leaf rule (a vertex past the end of a chain follows the leaf) looks at the last bone
    alone; a head or a hand whose joint sits at its base is then claimed, wherever it bulges
    sideways, by whatever other bone passes near it (a spider's front legs take its head).
    The body part a leaf moves is the part its bone points into: the segment from the leaf
    along the bone to the first surface the ray meets (open3d's ray caster), and no farther
    than the points nearer to the leaf joint than to any other bone, is a bone owned by the
    leaf. A ray that meets no surface (a leaf at or outside the surface, pointing out) adds
    nothing.

    Parameters
    ----------
    table : BoneTable
    vertices : (n, 3) float
    faces : (m, 3) int
    scene : open3d.t.geometry.RaycastingScene, optional
        The mesh's scene (:func:`triangle_scene`), if the caller has built it already.

    Returns
    -------
    BoneTable
        A copy with the extensions appended (``bone`` ``(leaf, leaf)``, owner and tip the leaf).
    """
    import copy

    leaf = np.nonzero(table.tip != table.owner)[0]
    out = copy.copy(table)
    if len(leaf) == 0 or len(faces) == 0:
        return out
    if scene is None:
        scene = triangle_scene(vertices, faces, "the leaf extensions")
    import open3d as o3d

    a = table.b[leaf]
    u = a - table.a[leaf]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    rays = np.concatenate([a, u], axis=1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
    hit = np.isfinite(t) & (t > 0)
    leaf, a, u, t = leaf[hit], a[hit], u[hit], t[hit]
    # the leaf's territory ends where another bone is nearer than the leaf joint itself: a
    # torso joint whose line runs on through the chest into the head stops at the chest
    for i in range(len(leaf)):
        x = a[i] + np.linspace(0.0, t[i], 65)[:, None] * u[i]              # (65, 3)
        others = np.ones(table.n_bones, dtype=bool)
        others[leaf[i]] = False
        if not others.any():
            continue
        near = point_segment_distances(x, table.a[others], table.b[others]).min(axis=1)
        beyond = np.nonzero(near < np.linalg.norm(x - a[i], axis=1))[0]
        if len(beyond):
            t[i] = np.linspace(0.0, t[i], 65)[max(beyond[0] - 1, 0)]
    keep = t > 0
    leaf, a, u, t = leaf[keep], a[keep], u[keep], t[keep]
    q = table.tip[leaf]
    out.bone = np.concatenate([table.bone, np.stack([q, q], axis=1)]).astype(np.int64)
    out.a = np.concatenate([table.a, a])
    out.b = np.concatenate([table.b, a + t[:, None] * u])
    out.owner = np.concatenate([table.owner, q]).astype(np.int64)
    out.tip = np.concatenate([table.tip, q]).astype(np.int64)
    return out


def attach_effectors(joints, parents, deforms, vertices, edge_graph) -> np.ndarray:
    """Parents with every inverse-kinematics target joined to the end of the limb it ends.

    Game rigs hang a foot from the root (or make it a root of its own) so that an IK solver
    can place it, and the leg chain then ends at a leaf whose bone tail, where the foot is,
    the joint positions do not record. The lower leg, from that leaf to the foot, is nearer to
    the foot than to any bone of the leg, so without the chain's last bone it follows the
    foot, and with it the root rather than the leg. A target is a deforming joint without a
    deforming parent whose children are all leaves (a foot, or a foot and its toe); it is
    joined to a leaf of another chain (a deforming joint of positive bone length without
    children, not in the target's tree) when (1) each is the other's nearest along the
    surface (edge-graph distance between the vertices nearest to the two joints; a target on
    another piece of the mesh is never joined), that distance being at least half the
    straight one (the ends of a limb, not two joints inside one bulk), and (2) the segment
    between them enters no other bone's territory: at no point of it is a bone other than the
    leaf's own last bone and the target's bones nearer than both end joints (the segment is
    the missing bone, in the gap between the leaf and the target, not a short cut across the
    body).

    Parameters
    ----------
    joints : (j, 3) float
    parents : (j,) int
    deforms : (j,) bool or None
    vertices : (n, 3) float
    edge_graph : (n, n) scipy.sparse matrix
        Edge lengths of the mesh (``Mesh.edge_graph``), for the distances along the surface.

    Returns
    -------
    (j,) int64
        ``parents`` with ``parents[target] = leaf`` for every joined pair.
    """
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    C = np.asarray(joints, dtype=np.float64)
    P = np.asarray(parents, dtype=np.int64).copy()
    j = len(C)
    d = np.ones(j, dtype=bool) if deforms is None else np.asarray(deforms, dtype=bool)
    V = np.asarray(vertices, dtype=np.float64)
    if j < 2 or edge_graph.nnz == 0:
        return P
    children = [[] for _ in range(j)]
    for q in range(j):
        if P[q] >= 0:
            children[P[q]].append(q)
    targets = [q for q in range(j) if d[q] and (P[q] < 0 or not d[P[q]])
               and all(not children[c] for c in children[q])]
    leaves = [q for q in range(j) if d[q] and not children[q] and P[q] >= 0 and d[P[q]]
              and np.linalg.norm(C[q] - C[P[q]]) > 0]
    if not targets or not leaves:
        return P

    def ancestors(q):
        out = set()
        while q >= 0:
            out.add(q)
            q = P[q]
        return out

    _, nv = cKDTree(V).query(C)
    D = dijkstra(edge_graph, directed=False, indices=nv[targets])[:, nv[leaves]]      # (targets, leaves)
    tol = 1e-6 * float(np.max(V.max(axis=0) - V.min(axis=0)) or 1.0)
    for ti, f in enumerate(targets):
        own = {f, *children[f]}
        for li, q in enumerate(leaves):
            gap = float(np.linalg.norm(C[q] - C[f]))
            # a limb's two ends are about as far apart along the surface as in space; two
            # joints deep in one bulk (a spider's head and abdomen) share their nearest vertices
            if q in own or f in ancestors(q) or gap == 0 or D[ti, li] < 0.5 * gap - tol:
                D[ti, li] = np.inf
    table = BoneTable(C, P, d)
    for ti, f in enumerate(targets):
        li = int(np.argmin(D[ti]))
        if not np.isfinite(D[ti, li]) or int(np.argmin(D[:, li])) != ti:
            continue
        q = leaves[li]
        x = C[q] + np.linspace(0.0, 1.0, 33)[1:-1, None] * (C[f] - C[q])
        other = ~((table.bone[:, 1] == q) | np.isin(table.bone[:, 0], list({f, *children[f]})))
        if other.any():
            near = point_segment_distances(x, table.a[other], table.b[other]).min(axis=1)
            ends = np.minimum(np.linalg.norm(x - C[q], axis=1), np.linalg.norm(x - C[f], axis=1))
            if np.any(near < ends):
                continue
        P[f] = q
    return P


def placement_roots(joints, parents, deforms, vertices, faces, max_samples: int = 20000,
                    scene=None) -> np.ndarray:
    """Root joints that place the rig in the scene rather than move the body: none of its flesh.

    Game and DCC rigs start at a root on the floor between the feet (or at the scene's
    origin) that carries the character around; glTF lists it among the skin's joints, so its
    file calls it deforming, but it is no pivot of the body: the bones from it to the pelvis
    and to IK-placed feet run through the air, and heat from them would take the feet and the
    belly from the legs. A root is such a placement root when it lies outside the body's
    volume (generalized winding number below ½ in magnitude, so an inside-out mesh counts as
    well) *and* farther from the surface than half the flesh is thick (the median distance
    from the surface to the nearest bone): the root of a skeleton embedded in the mesh (a
    pelvis at a contour centre) lies inside, or just outside where the surface is concave.

    Parameters
    ----------
    joints : (j, 3) float
    parents : (j,) int
        -1 for a root.
    deforms : (j,) bool or None
    vertices : (n, 3) float
    faces : (m, 3) int
    max_samples : int
        Vertices the flesh's median thickness is measured on (evenly spaced by index, so the
        answer is deterministic and the cost bounded on a million-vertex mesh).
    scene : open3d.t.geometry.RaycastingScene, optional
        The mesh's scene (:func:`triangle_scene`), if the caller has built it already.

    Returns
    -------
    (j,) bool
        True for every placement root that ``deforms`` flags as deforming. All False without
        faces, or when no other joint deforms (a one-joint skeleton keeps its joint).
    """
    from skelframe_plugins.lib.winding import winding_numbers

    C = np.asarray(joints, dtype=np.float64)
    P = np.asarray(parents, dtype=np.int64)
    j = len(C)
    d = np.ones(j, dtype=bool) if deforms is None else np.asarray(deforms, dtype=bool)
    out = np.zeros(j, dtype=bool)
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    roots = np.nonzero((P < 0) & d)[0]
    table = BoneTable(C, P, d)
    if len(roots) == 0 or len(F) == 0 or len(V) == 0 or table.n_bones == 0:
        return out
    # outside first (0.03 s a root at 100k faces, 0.3 s at 1.3M): the usual root, a pelvis
    # inside the body, stops here; the surface distance (an Embree closest-point query,
    # about 1 s to set up at 1.3M faces) is asked only of the roots outside
    roots = roots[np.abs(winding_numbers(C[roots], V, F)) < 0.5]
    if len(roots) == 0:
        return out
    sample = V[np.linspace(0, len(V) - 1, min(len(V), int(max_samples))).astype(np.int64)]
    flesh = float(np.median(point_segment_distances(sample, table.a, table.b).min(axis=1)))
    if scene is None:
        scene = triangle_scene(V, F, "the placement-root test")
    import open3d as o3d

    gap = scene.compute_distance(o3d.core.Tensor(C[roots].astype(np.float32))).numpy().astype(np.float64)
    out[roots[gap > 0.5 * flesh]] = True
    if not (d & ~out).any():
        out[:] = False
    return out
