"""Off-screen pictures of a mesh with skeletons or a scalar field (no display).

Two drawing back ends:

* :func:`render_skeleton` (the ``png`` exporter's ``preview.png``) draws with **Pillow** and
  numpy only and never imports matplotlib, so a preview takes a few tenths of a second
  even in a fresh process.

  - *Mesh*: a numpy z-buffer (:func:`_zbuffer`, also :func:`raster_mesh`) scan-converts
    every face at the pixel centres it covers (half-open, computed edge by edge: shared
    edges have no cracks and no double pixels). Each fragment's key packs its depth (the
    face's plane, quantised) above the face index, and ``np.minimum.at`` keeps the
    nearest per pixel, the lower face index on a tie: no sort, the same picture bit for
    bit on every run. Faces are flat-shaded (Lambert, two-sided, light near the camera),
    whatever their number (``max_faces`` changes nothing here). When the mesh is closed
    and consistently oriented (every directed edge once, its reverse once), the faces
    turned away from the camera are hidden and are skipped (back-face culling, decided per
    connected component from the sign of its volume): half the work, the same picture
    but for a few pixels where a surface passes through itself.
  - *Skeleton*: bones as lines with a dark outline, in the colour of their child joint;
    joints as outlined dots coloured by :func:`joint_groups` (:data:`GROUP_COLOURS`); on
    top of the surface, not hidden by it.
  - Mesh and skeleton are drawn at twice the size and reduced with a box filter
    (antialiasing; pictures above 4 Mpixel are drawn at their size). Then the text, at
    full size with FreeType: the optional figure title, each view's title (where its
    camera is: on one, two or three lines, or smaller, so that it is never clipped nor
    over its neighbour's), the joint names on a white halo (``show_names``) and the
    legend of the joint groups at the bottom. The font is DejaVu Sans, read from
    matplotlib's data folder without importing matplotlib, else from the system, else
    Pillow's default font. The PNG is encoded with numpy and zlib (rows "Up"-filtered).

* :func:`render_skeletons_compare` and :func:`render_field` (``skelframe compare``,
  ``skelframe eval``) draw with matplotlib's Agg canvas: every function draws on its own
  :class:`matplotlib.figure.Figure` (pyplot's global state is never touched, so this is
  safe in threads and servers). Their mesh is drawn as flat-shaded triangles, farthest
  first (painter's algorithm); meshes above ``max_faces`` triangles are first decimated
  with open3d's quadric decimation (a fixed random subset of the faces if open3d cannot
  be imported).

In every picture the views share one scale, the skeletons are drawn over the surface, and
the PNG is written atomically with mode ``0666 & ~umask``.

How the views are chosen (:func:`view_frames`)
---------------------------------------------
1. *Up* ``u``, first rule that applies: the ``up`` argument (``"y"``, ``"-z"`` or a vector);
   the hind limbs (foot to hip) of a skeleton whose labels or names identify them
   (:func:`skelframe.tools.evaluation.skeleton_up`, snapped to a coordinate axis within 30°); the
   signed coordinate axis along which most skeleton leaves (at least 2: the feet) lie within
   5 % of the scale of the mesh's lowest point; the file convention, ``+Y`` (glTF, most
   OBJ/PLY) or ``+Z`` when Y is the bounding box's smallest side (a Z-up biped).
2. *Facing* ``f`` (horizontal), first rule that applies: left limb roots minus right limb
   roots, crossed with ``u`` (named sides); hips to shoulders (named limbs, quadrupeds);
   two feet on the floor: across the line between them (a biped); three or more: along
   their long axis (a quadruped), the toes' last bones giving the sign; else the principal
   axes of the vertices projected on the ground plane: the longer one when it exceeds the
   height (a quadruped), the shorter one otherwise (a biped).
3. Unsigned facings point to the skeleton's head joint (or the ``head`` point), else to the
   positive side of their largest coordinate.
4. ``front`` looks at the face, ``side`` at the model's left flank (the head points to the
   left of the picture), ``top`` looks down with the head up. Each view's title says where
   its camera is.
"""
from __future__ import annotations

import functools
import itertools
import os
from pathlib import Path

import numpy as np

from ..artifacts import Mesh, Skeleton
from ..atomic import atomic_path

__all__ = ["render_skeleton", "render_field", "render_skeletons_compare", "view_frames",
           "decimate", "joint_groups", "VIEWS", "GROUP_COLOURS"]

VIEWS = ("front", "side", "top")
#: colour of each joint group (:func:`joint_groups`)
GROUP_COLOURS = {"trunk": "#f2a81d", "left": "#2f7de1", "right": "#e0433a", "other": "#43b05c"}
_MESH_RGB = np.array([0.80, 0.81, 0.84])
_TRUNK = {"head", "neck", "spine", "chest", "hips", "hip", "pelvis", "tail", "root", "torso", "jaw"}
_DPI = 100


# ---------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------
def decimate(mesh: Mesh, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_faces`` triangles that look like ``mesh`` at preview size.

    Parameters
    ----------
    mesh : Mesh
    max_faces : int

    Returns
    -------
    vertices : (n', 3) float64
    faces : (m', 3) int64
        The mesh itself when it is small enough; else open3d's quadric decimation; else (no
        open3d) a fixed random subset of ``max_faces`` faces.
    """
    if mesh.n_faces <= max_faces:
        return np.asarray(mesh.vertices), np.asarray(mesh.faces)
    try:
        import open3d as o3d

        om = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(mesh.vertices)),
                                       o3d.utility.Vector3iVector(np.array(mesh.faces, dtype=np.int32)))
        d = om.simplify_quadric_decimation(target_number_of_triangles=int(max_faces))
        v, f = np.asarray(d.vertices), np.asarray(d.triangles, dtype=np.int64)
        if len(f):
            return v, f
    except Exception:  # noqa: BLE001 - any failure of the optional decimator: fall back
        pass
    pick = np.random.default_rng(0).choice(mesh.n_faces, int(max_faces), replace=False)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)[np.sort(pick)]


def _axis_vector(up) -> np.ndarray:
    if isinstance(up, str):
        s = up.strip().lower()
        sign = -1.0 if s.startswith("-") else 1.0
        s = s.lstrip("+-")
        if s not in ("x", "y", "z"):
            raise ValueError(f"up must be x, y, z, -x, -y, -z or a 3-vector, got {up!r}")
        e = np.zeros(3)
        e["xyz".index(s)] = sign
        return e
    u = np.asarray(up, dtype=float).reshape(-1)
    if u.shape != (3,) or not np.all(np.isfinite(u)) or np.linalg.norm(u) == 0:
        raise ValueError(f"up must be a non-zero 3-vector, got shape {u.shape}")
    return u / np.linalg.norm(u)


def _head_point(skeletons) -> np.ndarray | None:
    from .evaluation import _tokens

    for sk in skeletons:
        for strings in (sk.labels, sk.names):
            hits = [i for i, s in enumerate(strings) if s and "head" in _tokens(s)]
            if hits:
                return sk.joints[hits[0]]
    return None


def _floor_leaf_ids(mesh: Mesh, sk: Skeleton, u: np.ndarray) -> np.ndarray:
    """(k,) leaf joints within 5 % of the scale of the mesh's lowest point along ``u``."""
    leaves = sk.leaves
    floor = float((np.asarray(mesh.vertices) @ u).min())
    return leaves[(sk.joints[leaves] @ u) - floor <= 0.05 * mesh.scale]


def _skeleton_floor_up(mesh: Mesh, sk: Skeleton) -> np.ndarray | None:
    """The signed axis with the most skeleton leaves (feet) on the mesh's floor, if >= 2."""
    best, best_n = None, 1
    for e in (np.eye(3)[1], np.eye(3)[2], np.eye(3)[0], -np.eye(3)[1], -np.eye(3)[2], -np.eye(3)[0]):
        n = len(_floor_leaf_ids(mesh, sk, e))
        if n > best_n:
            best, best_n = e, n
    return best


def _horizontal(d: np.ndarray, u: np.ndarray) -> np.ndarray | None:
    d = d - (d @ u) * u
    n = float(np.linalg.norm(d))
    return d / n if n > 1e-12 else None


def _facing_from_skeleton(mesh: Mesh, sk: Skeleton, u: np.ndarray):
    """(facing (3,) or None, signed: bool) from limb sides, hips->shoulders or the feet."""
    from .evaluation import limb_groups, side_of

    limbs = limb_groups(sk)
    if limbs is not None:
        strings = sk.labels if limbs["source"] == "labels" else sk.names
        roots = [r for r, _ in limbs["front"] + limbs["hind"]]
        left = [sk.joints[r] for r in roots if side_of(strings[r]) == "l"]
        right = [sk.joints[r] for r in roots if side_of(strings[r]) == "r"]
        if left and right:
            f = _horizontal(np.cross(np.mean(left, axis=0) - np.mean(right, axis=0), u), u)
            if f is not None:
                return f, True
        hips = np.mean([sk.joints[r] for r, _ in limbs["hind"]], axis=0)
        shoulders = np.mean([sk.joints[r] for r, _ in limbs["front"]], axis=0)
        d = shoulders - hips
        f = _horizontal(d, u)
        if f is not None and np.linalg.norm(d - (d @ u) * u) > 0.3 * np.linalg.norm(d):
            return f, True
    leaf_ids = _floor_leaf_ids(mesh, sk, u)
    feet = sk.joints[leaf_ids]
    f = None
    if len(feet) == 2:           # a biped: it faces across the line between its feet
        f = _horizontal(np.cross(u, feet[1] - feet[0]), u)
    elif len(feet) >= 3:         # a quadruped: it faces along the long axis of its feet
        q = feet - feet.mean(axis=0)
        f = _horizontal(np.linalg.eigh(q.T @ q)[1][:, -1], u)
    if f is not None:
        # toes point forward: the last bone of each foot gives the sign
        par = sk.parents[leaf_ids]
        toe = sum(((sk.joints[i] - sk.joints[p]) @ f) for i, p in zip(leaf_ids, par) if p >= 0)
        if abs(toe) > 1e-3 * mesh.scale:
            return f * np.sign(toe), True
        return f, False
    return None, False


def view_frames(mesh: Mesh, views=("front", "side"), skeletons=(), up=None,
                head=None) -> list[tuple[str, np.ndarray]]:
    """Camera frames of the named views (rules in the module docstring).

    Parameters
    ----------
    mesh : Mesh
    views : sequence of str
        Among ``front``, ``side``, ``top``.
    skeletons : sequence of Skeleton
        Evidence for the up and facing directions (limb labels or names, feet on the floor).
    up : str or (3,) float, optional
        Force the up direction.
    head : (3,) float, optional
        A point on the head: the front camera is put on its side.

    Returns
    -------
    list of (str, (3, 3) float64)
        Per view, rows ``right``, ``screen_up``, ``forward`` (the viewing direction, from
        the camera into the scene); screen coordinates are ``x = p·right``, ``y = p·up`` and
        the depth is ``p·forward``.
    """
    from .evaluation import skeleton_up

    bad = [v for v in views if v not in VIEWS]
    if bad or not views:
        raise ValueError(f"views must be a non-empty list among {', '.join(VIEWS)}, got {list(views)!r}")
    skeletons = [sk for sk in skeletons if sk is not None and sk.n_joints]
    v = np.asarray(mesh.vertices)
    u = _axis_vector(up) if up is not None else None
    facing, signed = None, False
    # an anatomy template records the body's own frame: the best evidence there is
    for sk in skeletons:
        fr = (sk.info or {}).get("frame") if isinstance(sk.info, dict) else None
        if u is None and fr and "up" in fr and "forward" in fr:
            u = np.asarray(fr["up"], float) / np.linalg.norm(fr["up"])
            fw = np.asarray(fr["forward"], float)
            fw = fw - (fw @ u) * u
            if np.linalg.norm(fw) > 0:
                facing, signed = fw / np.linalg.norm(fw), True
    for finder in (skeleton_up, lambda sk: _skeleton_floor_up(mesh, sk)):
        for sk in skeletons:
            if u is None:
                u = finder(sk)
    if u is None:
        side = mesh.bbox[1] - mesh.bbox[0]
        y_smallest = side[1] < side[0] and side[1] < side[2]
        u = np.array([0.0, 0.0, 1.0]) if y_smallest else np.array([0.0, 1.0, 0.0])
    centre = (mesh.bbox[0] + mesh.bbox[1]) / 2
    for sk in skeletons:
        if facing is None:
            facing, signed = _facing_from_skeleton(mesh, sk, u)
    if facing is None:
        # principal axes of the vertices projected on the ground plane
        e1 = np.cross(u, [1.0, 0, 0]) if abs(u[0]) < 0.9 else np.cross(u, [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        sample = v if len(v) <= 20000 else v[np.random.default_rng(0).choice(len(v), 20000, replace=False)]
        q = (sample - sample.mean(axis=0)) @ np.stack([e1, e2]).T
        w, vec = np.linalg.eigh(q.T @ q)
        a = vec[0, 1] * e1 + vec[1, 1] * e2       # larger eigenvalue
        b = vec[0, 0] * e1 + vec[1, 0] * e2
        facing = a if np.ptp(v @ a) > np.ptp(v @ u) else b
    hp = np.asarray(head, float) if head is not None else (None if signed else _head_point(skeletons))
    if hp is not None and abs(float((hp - centre) @ facing)) > 1e-9 * mesh.scale:
        facing = facing * np.sign((hp - centre) @ facing)
    elif not signed:
        facing = facing * (1.0 if facing[np.argmax(np.abs(facing))] > 0 else -1.0)
    left = np.cross(u, facing)
    out = []
    for name in views:
        if name == "front":
            fwd, sup = -facing, u
        elif name == "side":
            fwd, sup = -left, u
        else:
            fwd, sup = -u, facing
        right = np.cross(fwd, sup)
        out.append((name, np.stack([right, sup, fwd])))
    return out


def _describe(frame: np.ndarray) -> str:
    """``camera +Z, up +Y`` when the frame is axis-aligned."""
    def ax(d):
        k = int(np.argmax(np.abs(d)))
        if abs(d[k]) > 0.999:
            return ("+" if d[k] > 0 else "-") + "XYZ"[k]
        return "(" + ", ".join(f"{x:.2f}" for x in d) + ")"
    return f"camera {ax(-frame[2])}, up {ax(frame[1])}"


def joint_groups(sk: Skeleton) -> list[str]:
    """Colour group of every joint: ``left``, ``right``, ``trunk`` or ``other``.

    From the label when there is one, else the name: a side token (``_l``, ``Left`` ...)
    gives left or right; head, neck, spine, hips, pelvis, tail, root give trunk.
    """
    from .evaluation import _tokens, side_of

    out = []
    for lab, name in zip(sk.labels, sk.names):
        s = lab or name
        side = side_of(s)
        if side is None and lab:
            side = side_of(name)
        if side is not None:
            out.append("left" if side == "l" else "right")
        elif set(_tokens(s)) & _TRUNK:
            out.append("trunk")
        else:
            out.append("other")
    return out



# ---------------------------------------------------------------------------------------
# z-buffer
# ---------------------------------------------------------------------------------------
_NO_FACE = np.iinfo(np.int64).max
#: the z-buffer works on chunks of about this many faces, rows and fragments: its
#: temporaries stay small (in cache, and reused by the allocator instead of page-faulted)
_FACES_PER_CHUNK = 1 << 13
_ROWS_PER_CHUNK = 1 << 14
_FRAGMENTS_PER_CHUNK = 1 << 15


def _face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(m, 3) unit normals (zero for degenerate faces)."""
    n = _face_cross(v, f)
    ln = np.sqrt(np.einsum("ij,ij->i", n, n))[:, None]
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


def _face_cross(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(m, 3) ``(v1 - v0) x (v2 - v0)``: twice the area along the normal."""
    x, y, z = (np.ascontiguousarray(v[:, k]) for k in range(3))
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    ux, uy, uz = x[b] - x[a], y[b] - y[a], z[b] - z[a]
    wx, wy, wz = x[c] - x[a], y[c] - y[a], z[c] - z[a]
    return np.stack([uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx], axis=1)


def _components(n: int, f: np.ndarray) -> np.ndarray:
    """(n,) a label per vertex, the same for the vertices of one connected component.

    Union-find in numpy: hook every root to the smallest root it shares an edge with, then
    jump pointers to the roots, until no edge joins two roots (a few rounds on a mesh).
    """
    lab = np.arange(n)
    u = np.concatenate([f[:, 0], f[:, 1]])
    w = np.concatenate([f[:, 1], f[:, 2]])
    while len(u):
        lu, lw = lab[u], lab[w]
        differ = lu != lw
        if not differ.any():
            break
        u, w, lu, lw = u[differ], w[differ], lu[differ], lw[differ]
        np.minimum.at(lab, np.maximum(lu, lw), np.minimum(lu, lw))
        while True:
            up = lab[lab]
            if np.array_equal(up, lab):
                break
            lab = up
    return lab


def _outward_sides(v: np.ndarray, f: np.ndarray, cross: np.ndarray,
                   known: dict | None = None) -> np.ndarray | None:
    """Which side of each face is out of the mesh, if the mesh says so unambiguously.

    When every directed edge (a, b) of the faces appears once and (b, a) once too, the
    mesh is closed and consistently oriented: every connected component is then a closed
    surface whose signed volume tells whether its faces' normals point out (+1) or in
    (-1). From outside (an orthographic camera always is), the first surface a ray meets
    is then one it enters, so the faces turned away from the camera are hidden and need
    not be drawn (back-face culling: about half the work).

    ``known``: the :class:`Mesh`'s cached properties (``mesh.__dict__``); its
    ``edge_counts`` and ``components``, when a stage computed them, save the work (the
    answer is the same).

    Returns
    -------
    (m,) float64 or None
        +1 / -1 per face, 0 where its component has no clear volume; None when the mesh is
        not closed and consistently oriented (then every face is drawn).
    """
    n, m = len(v), len(f)
    known = known or {}
    if m == 0 or n >= 2**31:
        return None
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    if ((a == b) | (b == c) | (a == c)).any():       # a face with a repeated vertex: no culling,
        return None                                   # whatever the mesh has cached
    src = np.concatenate([a, b, c])
    dst = np.concatenate([b, c, a])
    edges = np.sort(src * n + dst)
    if (edges[1:] == edges[:-1]).any():              # a directed edge twice: not oriented
        return None
    counts = known.get("edge_counts")
    if counts is not None:                            # every side shared by two faces
        if not (np.asarray(counts[1]) == 2).all():
            return None
    elif not np.array_equal(edges, np.sort(dst * n + src)):
        return None
    labels = known.get("components")
    labels = _components(n, f) if labels is None else np.asarray(labels[1])
    comp = labels[a]
    # 6 x the signed volume of (centre, a, b, c); the centre keeps the terms small
    vol = np.einsum("ij,ij->i", v[a] - v.mean(axis=0), cross)
    total = np.bincount(comp, weights=vol, minlength=n)
    size = np.bincount(comp, weights=np.abs(vol), minlength=n)
    side = np.where(np.abs(total) > 1e-6 * size, np.sign(total), 0.0)
    return side[comp]


def _shade(v: np.ndarray, f: np.ndarray, frame: np.ndarray, ambient: float = 0.3,
           normals: np.ndarray | None = None) -> np.ndarray:
    """(m,) Lambert intensity in [ambient, 1] of each face, two-sided, light near the camera."""
    n = _face_normals(v, f) if normals is None else normals
    right, up, fwd = frame
    light = -fwd + 0.5 * up - 0.35 * right
    light /= np.linalg.norm(light)
    return ambient + (1.0 - ambient) * np.abs(n @ light)


def _chunks(counts: np.ndarray, limit: int) -> list[tuple[int, int]]:
    """Consecutive ranges of ``counts`` summing to about ``limit`` each (at least one entry)."""
    if not len(counts):
        return []
    cum = np.cumsum(counts)
    total = int(cum[-1])
    if total <= limit:
        return [(0, len(counts))]
    cuts = np.searchsorted(cum, np.arange(1, total // limit + 1) * limit, side="right")
    edges = np.unique(np.concatenate([[0], cuts, [len(counts)]]))
    return [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]


def _zbuffer(X: np.ndarray, Y: np.ndarray, Z: np.ndarray, faces: np.ndarray, w: int,
             h: int, out: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """The nearest face of every pixel.

    Pixel ``(row, col)`` has its centre at ``(col + 0.5, row + 0.5)``. A face covers the
    pixel centres inside it, half-open: a centre exactly on an edge shared by two faces
    belongs to one of them (the one on its right, or below), so a closed mesh shows no
    cracks. Each face is split at its middle corner into two trapezoids whose rows are
    spans between two edges; an edge's crossing of a row is computed from the edge alone
    (upper end first), so the two faces sharing it agree to the last bit.

    Every covered pixel centre is a fragment whose key packs the depth (the face's plane,
    quantised) above the face index: the smallest key of a pixel is its nearest face, the
    lower index on a tie (``np.minimum.at``; no sort), so the result is the same on every
    run. The work goes in chunks of faces, rows and fragments, so the temporaries are small.

    Parameters
    ----------
    X, Y : (n,) float64
        Vertex positions in pixels, within ``[0, w] x [0, h]``; ``Y`` grows downwards.
    Z : (n,) float64
        Depth: larger is farther.
    faces : (m, 3) int
    w, h : int
        Picture size in pixels.
    out : (>= h * w,) int64, optional
        Scratch memory for the result (reused between pictures).

    Returns
    -------
    winner : (h * w,) int64
        Face index of each pixel, row after row; ``2**bits - 1`` (``>= m``) where no face.
    bits : int
        ``winner < 2**bits``.
    """
    t = np.asarray(faces, dtype=np.int64)
    m = len(t)
    bits = max(1, int(m).bit_length())
    best = np.empty(h * w, dtype=np.int64) if out is None else out[:h * w]
    best.fill(_NO_FACE)
    if m:
        # key = depth * 2**bits + face; depth in [0, 2**depth_bits), the headroom bits make
        # sure that stepping along a span can never overflow
        depth_bits = 62 - bits - (int(max(w, h)).bit_length() + 1)
        zmin, zmax = float(Z.min()), float(Z.max())
        qs = 2.0 ** (depth_bits - 1) / ((zmax - zmin) or 1.0)
        for k in range(0, m, _FACES_PER_CHUNK):
            _scan(X, Y, (Z - zmin) * qs + 2.0 ** (depth_bits - 2), t[k:k + _FACES_PER_CHUNK],
                  k, w, bits, depth_bits, best)
    best &= (1 << bits) - 1
    return best, bits


def _scan(X, Y, Q, t, first_face: int, w: int, bits: int, depth_bits: int,
          best: np.ndarray) -> None:
    """Scan-convert faces ``t`` (indices from ``first_face``) into ``best`` (:func:`_zbuffer`).

    ``Q`` is the vertices' depth in key units, within ``[2**(d-2), 3 * 2**(d-2)]``.
    """
    m = len(t)
    # corners sorted by Y (a sorting network, no argsort)
    i0, i1, i2 = t[:, 0], t[:, 1], t[:, 2]
    s = Y[i1] < Y[i0]
    i0, i1 = np.where(s, i1, i0), np.where(s, i0, i1)
    s = Y[i2] < Y[i1]
    i1, i2 = np.where(s, i2, i1), np.where(s, i1, i2)
    s = Y[i1] < Y[i0]
    i0, i1 = np.where(s, i1, i0), np.where(s, i0, i1)
    x0, x1, x2 = X[i0], X[i1], X[i2]
    y0, y1, y2 = Y[i0], Y[i1], Y[i2]

    def edge(xa, ya, xb, yb):
        """``(c, s)``: the edge crosses row ``r`` (centre ``r + 0.5``) at ``c + r * s + 0.5``."""
        dy = yb - ya
        sl = np.divide(xb - xa, dy, out=np.zeros_like(dy), where=dy > 0)
        return xa - ya * sl + 0.5 * sl - 0.5, sl

    c02, s02 = edge(x0, y0, x2, y2)   # the long edge
    c01, s01 = edge(x0, y0, x1, y1)   # the upper trapezoid's other edge
    c12, s12 = edge(x1, y1, x2, y2)   # the lower one's
    long_left = c02 + (y1 - 0.5) * s02 + 0.5 < x1
    # the face's plane: depth at pixel (col, row) = A + qx * col + qy * row
    q0 = Q[i0]
    ax, ay, bx, by = x1 - x0, y1 - y0, x2 - x0, y2 - y0
    az, bz = Q[i1] - q0, Q[i2] - q0
    a2 = ax * by - ay * bx
    inv = np.divide(1.0, a2, out=np.zeros_like(a2), where=a2 != 0)
    qx = (az * by - bz * ay) * inv
    qy = (ax * bz - bx * az) * inv
    A = q0 + qx * (0.5 - x0) + qy * (0.5 - y0)
    unit = 1 << bits
    step = np.rint(np.clip(qx, -2.0 ** (depth_bits - 1), 2.0 ** (depth_bits - 1)))
    step = step.astype(np.int64) * unit           # key step from one pixel to the next
    r0 = np.ceil(y0 - 0.5).astype(np.int64)
    r1 = np.ceil(y1 - 0.5).astype(np.int64)
    r2 = np.ceil(y2 - 0.5).astype(np.int64)
    # trapezoids: rows [r0, r1) between edges 02 and 01, rows [r1, r2) between 02 and 12
    nr = np.concatenate([r1 - r0, r2 - r1])
    keep = np.flatnonzero(nr > 0)
    nr = nr[keep]
    face = keep % m
    lower = keep >= m
    ll = long_left[face]
    co = np.where(lower, c12[face], c01[face])
    so = np.where(lower, s12[face], s01[face])
    cL, sL = c02[face], s02[face]
    cl, sl = np.where(ll, cL, co), np.where(ll, sL, so)
    cr, sr = np.where(ll, co, cL), np.where(ll, so, sL)
    first = np.where(lower, r1[face], r0[face])
    top = 2.0 ** depth_bits - 1
    for ta, tb in _chunks(nr, _ROWS_PER_CHUNK):
        # one entry per (trapezoid, row): the span [a, b) of pixel centres
        cnt = nr[ta:tb]
        ti = np.repeat(np.arange(ta, tb), cnt)
        row = np.take(first[ta:tb] - (np.cumsum(cnt) - cnt), ti - ta)
        row += np.arange(len(ti))
        rowf = row.astype(np.float64)
        a = np.take(sl, ti)
        a *= rowf
        a += np.take(cl, ti)
        np.ceil(a, out=a)
        np.clip(a, 0, w, out=a)
        b = np.take(sr, ti)
        b *= rowf
        b += np.take(cr, ti)
        np.ceil(b, out=b)
        np.clip(b, 0, w, out=b)
        fi = np.take(face, ti)
        q = np.take(qx, fi)
        q *= a
        q += np.take(A, fi)
        rowf *= np.take(qy, fi)
        q += rowf
        np.clip(q, 0, top, out=q)
        key0 = q.astype(np.int64)
        key0 *= unit
        key0 += fi + first_face
        dk = np.take(step, fi)
        b -= a
        n = b.astype(np.int64)
        np.maximum(n, 0, out=n)
        pix0 = row * w
        pix0 += a.astype(np.int64)
        for ra, rb in _chunks(n, _FRAGMENTS_PER_CHUNK):
            # one entry per fragment: row start + offset (wrapping int64 arithmetic: the
            # offset terms cancel exactly)
            cn = n[ra:rb]
            start = np.cumsum(cn) - cn
            F = int(start[-1] + cn[-1])
            if F == 0:
                continue
            d = dk[ra:rb]
            k0 = key0[ra:rb] - start * d
            p0 = pix0[ra:rb] - start
            off = np.arange(F)
            if F >= 8 * (rb - ra):      # long spans: np.repeat beats a gather
                pix = np.repeat(p0, cn)
                pix += off
                key = np.repeat(d, cn)
                key *= off
                key += np.repeat(k0, cn)
            else:
                fr = np.repeat(np.arange(rb - ra), cn)
                pix = np.take(p0, fr)
                pix += off
                key = np.take(d, fr)
                key *= off
                key += np.take(k0, fr)
            np.minimum.at(best, pix, key)


def raster_mesh(v: np.ndarray, f: np.ndarray, frame: np.ndarray, lims, scale: float,
                face_rgb=None, ambient: float = 0.3) -> np.ndarray:
    """A shaded picture of the mesh by the z-buffer (module docstring).

    Parameters
    ----------
    v : (n, 3) float64
    f : (m, 3) int64
    frame : (3, 3) float64
        Rows ``right``, ``up``, ``forward`` (:func:`view_frames`).
    lims : (xmin, xmax, ymin, ymax)
        The picture's extent in view coordinates.
    scale : float
        Pixels per unit of length.
    face_rgb : (m, 3) float, optional
        Face colours in [0, 1] (default light grey), times the shading.
    ambient : float

    Returns
    -------
    (h, w, 4) float64
        RGBA, transparent where no triangle is; row 0 is the top.
    """
    xmin, xmax, ymin, ymax = lims
    w = max(1, int(np.ceil((xmax - xmin) * scale)))
    h = max(1, int(np.ceil((ymax - ymin) * scale)))
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f, dtype=np.int64)
    X = np.clip((v @ frame[0] - xmin) * scale, 0, w)
    Y = np.clip((ymax - v @ frame[1]) * scale, 0, h)
    winner, bits = _zbuffer(X, Y, v @ frame[2], f, w, h)
    rgb = np.broadcast_to(_MESH_RGB, (len(f), 3)) if face_rgb is None else np.asarray(face_rgb)
    lut = np.zeros((1 << bits, 4))
    lut[:len(f), :3] = np.clip(rgb * _shade(v, f, frame, ambient)[:, None], 0, 1)
    lut[:len(f), 3] = 1.0
    return lut[winner].reshape(h, w, 4)


# ---------------------------------------------------------------------------------------
# the preview (Pillow)
# ---------------------------------------------------------------------------------------
_EDGE = "#1a1a1a"
_VIEW_TITLE = "#333333"
_TEXT = "#111111"
#: supersampling factor of the shapes, and the largest picture (pixels) that gets it
_SUPERSAMPLE = 2
_SUPERSAMPLE_MAX_PIXELS = 4_000_000


def _check_size(size) -> tuple[int, int]:
    try:
        w, h = (int(size[0]), int(size[1]))
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"size must be (width, height) in pixels, got {size!r}") from None
    if not (100 <= w <= 8000 and 100 <= h <= 8000) or (w, h) != tuple(size):
        raise ValueError(f"size must be two integers in 100..8000 pixels, got {size!r}")
    return w, h


@functools.lru_cache(maxsize=1)
def _font_file() -> str | None:
    """DejaVu Sans from matplotlib's data folder (found, not imported) or the system."""
    import importlib.util

    places = []
    try:
        spec = importlib.util.find_spec("matplotlib")
    except (ImportError, ValueError):
        spec = None
    for d in (spec.submodule_search_locations or []) if spec is not None else []:
        places.append(Path(d) / "mpl-data" / "fonts" / "ttf" / "DejaVuSans.ttf")
    places += [Path("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"),
               Path("/usr/share/fonts/TTF/DejaVuSans.ttf"),
               Path("/usr/share/fonts/dejavu/DejaVuSans.ttf"),
               Path("/Library/Fonts/DejaVuSans.ttf")]
    for p in places:
        if p.is_file():
            return str(p)
    return None


@functools.lru_cache(maxsize=32)
def _font(px: float):
    """A font whose em is ``px`` pixels: DejaVu Sans, else Pillow's default font."""
    from PIL import ImageFont

    path = _font_file()
    if path is not None:
        try:
            return ImageFont.truetype(path, px)
        except OSError:
            pass
    try:
        return ImageFont.load_default(size=px)
    except TypeError:  # Pillow < 10.1: a fixed bitmap font
        return ImageFont.load_default()


def _text_width(font, text: str) -> float:
    return float(max((font.getlength(line) for line in text.split("\n")), default=0.0))


def _line_height(font) -> float:
    try:
        ascent, descent = font.getmetrics()
        return float(ascent + descent)
    except AttributeError:
        return float(font.getbbox("Hg")[3])


def _wrap(font, text: str, width: float) -> str:
    """``text`` broken into lines no wider than ``width``: at spaces, else inside words."""
    lines: list[str] = []
    for para in text.split("\n"):
        line = ""
        for word in para.split(" "):
            trial = f"{line} {word}" if line else word
            if font.getlength(trial) <= width or not trial.strip():
                line = trial
                continue
            if line:
                lines.append(line)
            line = ""
            for ch in word:         # a word wider than the line: break it anywhere
                if line and font.getlength(line + ch) > width:
                    lines.append(line)
                    line = ""
                line += ch
        lines.append(line)
    return "\n".join(lines)


class _Panel:
    """One view on the sheet: view coordinates to pixels (full-size picture, floats)."""

    def __init__(self, name, frame, left, top, xmin, ymax, width, height, scale):
        self.name, self.frame = name, frame
        self.left, self.top = left, top
        self.xmin, self.ymax = xmin, ymax
        self.width, self.height, self.scale = width, height, scale

    def project(self, p: np.ndarray) -> np.ndarray:
        """(k, 2) pixel positions of the (k, 3) points ``p``."""
        x = self.left + (p @ self.frame[0] - self.xmin) * self.scale
        y = self.top + (self.ymax - p @ self.frame[1]) * self.scale
        return np.stack([x, y], axis=1)


class _Sheet:
    """Where everything goes on a preview of ``size`` pixels (all in full-size pixels).

    From the top: the figure title (smaller, then wrapped, until it fits), the views'
    titles, the views, the legend (smaller until it fits, left out if it never does).
    Views share one scale (the matplotlib layout: 3 % padding, one common height) and fill
    the space between; what is left across is shared equally between the views, each
    sitting in the middle of its slot. A view's title is centred over it, on one line if
    it fits in the slot, else on two (name, then camera), else on three (name, camera,
    up), else in a smaller font: never clipped, never over its neighbour's.
    """

    def __init__(self, frames, points, size, title: str | None, legend: list[str]):
        w, h = size
        self.size = size
        k = self.k = max(1.0, min(w / 1600.0, h / 900.0))
        self.margin = margin = max(4.0, 0.01 * w)
        self.gap = gap = max(12.0, 0.015 * w)
        inner = w - 2 * margin
        y = 10 * k
        self.title = None
        if title:
            font = None
            px = 18 * k
            while px >= 10 * k:
                if _text_width(_font(px), title) <= inner:
                    font = _font(px)
                    break
                px *= 0.92
            if font is None:
                font = _font(max(9.0, 12 * k))
                title = _wrap(font, title, inner)
            self.title, self.title_font, self.title_y = title, font, y
            self.title_line_h = _line_height(font)
            y += self.title_line_h * (title.count("\n") + 1) + 12 * k
        top = y
        self.legend, bottom = [], h - 8 * k
        if legend:
            px = 12.5 * k
            while px >= 7 and self._legend_width(_font(px), legend) > inner:
                px *= 0.92
            if px >= 7:
                self.legend, self.legend_font = legend, _font(px)
                lh = max(_line_height(self.legend_font), 12 * k)
                self.legend_y = h - 10 * k - lh / 2
                bottom = h - 20 * k - lh
        boxes = []
        for _, frame in frames:
            xy = points @ frame[:2].T
            boxes.append((xy.min(axis=0), xy.max(axis=0)))
        span = max(float(max(hi - lo)) for lo, hi in boxes) or 1.0
        pad = 0.03 * span
        height = max(float(hi[1] - lo[1]) for lo, hi in boxes) + 2 * pad
        widths = [float(hi[0] - lo[0]) + 2 * pad for lo, hi in boxes]
        n = len(frames)
        full = 14 * k
        forms = [[f"{name}  ({_describe(fr)})" for name, fr in frames],
                 [f"{name}\n({_describe(fr)})" for name, fr in frames],
                 [f"{name}\n" + _describe(fr).replace(", up ", "\nup ") for name, fr in frames]]
        tries = [(forms[0], full), (forms[1], full), (forms[2], full)]
        px = full * 0.9
        while px >= 8:
            tries.append((forms[2], px))
            px *= 0.9
        tries.append((None, 8.0))                       # last resort: wrapped to the slot
        for texts, px in tries:
            font = _font(px)
            lines = 3 if texts is None else texts[0].count("\n") + 1
            line_h = _line_height(font)
            head = lines * line_h + 6 * k
            avail_h = max(bottom - top - head, 10.0)
            scale = min(max(inner - (n - 1) * gap, 10.0) / sum(widths), avail_h / height)
            slot_extra = (inner - scale * sum(widths)) / n
            slots = [scale * wd + slot_extra for wd in widths]
            if texts is None:
                texts = [_wrap(font, t, max(s - 4 * k, 1.0)) for t, s in zip(forms[2], slots)]
                lines = max(t.count("\n") + 1 for t in texts)
                head = lines * line_h + 6 * k
                avail_h = max(bottom - top - head, 10.0)
                scale = min(scale, avail_h / height)
                slot_extra = (inner - scale * sum(widths)) / n
                slots = [scale * wd + slot_extra for wd in widths]
                break
            if all(_text_width(font, t) <= s - 4 * k for t, s in zip(texts, slots)):
                break
        self.view_font, self.view_texts, self.view_line_h = font, texts, line_h
        # the block (titles + views) is centred vertically in the space left
        block_top = top + max(0.0, (avail_h - scale * height) / 2)
        panel_top = block_top + head
        self.view_title_y = block_top
        self.panels, self.slots = [], []
        x = margin
        for (name, frame), (lo, hi), wd, slot in zip(frames, boxes, widths, slots):
            cy = (lo[1] + hi[1]) / 2
            left = x + (slot - scale * wd) / 2
            self.panels.append(_Panel(name, frame, left, panel_top, lo[0] - pad, cy + height / 2,
                                      scale * wd, scale * height, scale))
            self.slots.append((x, x + slot))
            x += slot

    def _legend_width(self, font, legend) -> float:
        k = self.k
        return sum(28 * k + _text_width(font, g) for g in legend) + 18 * k * (len(legend) - 1)

    def legend_items(self):
        """(handle centre x, label x, label text) of each legend entry."""
        if not self.legend:
            return []
        k = self.k
        x = (self.size[0] - self._legend_width(self.legend_font, self.legend)) / 2
        out = []
        for g in self.legend:
            out.append((x + 11 * k, x + 28 * k, g))
            x += 28 * k + _text_width(self.legend_font, g) + 18 * k
        return out


def _draw_bones(draw, p: np.ndarray, bones: np.ndarray, colours, k: float, ss: int,
                dots: np.ndarray | None = None):
    """Bones (a dark outline, then the colour of the child joint), then the outlined dots.

    ``p`` are the joints' pixel positions, ``dots`` the dots' if not at the joints (legend).
    """
    wo = max(1, round(5.0 * k * ss))
    wi = max(1, round(2.8 * k * ss))
    r = 3.7 * k * ss
    ew = max(1, round(1.1 * k * ss))
    segs = [((float(p[a, 0]), float(p[a, 1])), (float(p[b, 0]), float(p[b, 1])), colours[b])
            for a, b in bones]
    for a, b, _ in segs:
        draw.line((a, b), fill=_EDGE, width=wo)
    for a, b, c in segs:
        draw.line((a, b), fill=c, width=wi)
    for (x, y), c in zip(p if dots is None else dots, colours):
        draw.ellipse((x - r, y - r, x + r, y + r), fill=c, outline=_EDGE, width=ew)


def _mesh_picture(v, f, normals, outward, panel: _Panel, box, ss: int, scratch: np.ndarray):
    """The z-buffered mesh in ``box`` (full-size pixels) at ``ss`` times the size.

    ``outward``: :func:`_outward_sides` (faces turned away from the camera are skipped).
    Returns ``(h * w,)`` RGBX pixels as little-endian uint32 (white where no face), in the
    memory of ``scratch`` (int64, at least ``h * w``), and ``(w, h)``.
    """
    x0, y0, x1, y1 = box
    w, h = ss * (x1 - x0), ss * (y1 - y0)
    q = panel.project(v)
    X = np.clip((q[:, 0] - x0) * ss, 0, w)
    Y = np.clip((q[:, 1] - y0) * ss, 0, h)
    if outward is None:
        drawn = np.arange(len(f))
    else:
        # Y grows downwards: a face turned to the camera has a negative signed area
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        area = (X[b] - X[a]) * (Y[c] - Y[a]) - (X[c] - X[a]) * (Y[b] - Y[a])
        drawn = np.flatnonzero(area * outward <= 0)
    winner, bits = _zbuffer(X, Y, v @ panel.frame[2], f[drawn], w, h, out=scratch)
    shade = _shade(v, f, panel.frame, normals=normals[drawn])
    rgb = np.rint(255 * np.clip(shade[:, None] * _MESH_RGB, 0, 1)).astype(np.uint32)
    lut = np.full(1 << bits, 0xFFFFFFFF, dtype="<u4")   # white where no face
    lut[:len(drawn)] = rgb[:, 0] | (rgb[:, 1] << 8) | (rgb[:, 2] << 16) | (0xFF << 24)
    # colours over the winners, chunk by chunk, into the first half of the same memory:
    # chunk [a, a + step) writes bytes [4a, 4a + 4 step), below the 8a not yet read
    n, step = h * w, 1 << 16
    pixels = scratch.view("<u4")[:n]
    for a in range(0, n, step):
        pixels[a:a + step] = np.take(lut, winner[a:a + step])
    return pixels, (w, h)


def _draw_view(im, panel: _Panel, box, pixels, wh, joints, bones, colours, k: float, ss: int):
    """Paste one view (mesh ``pixels`` of ``box`` at ``ss`` x, then the skeleton) into ``im``.

    The mesh is reduced as it is; only the rectangle under the skeleton is copied, drawn on
    and reduced again over it (box filter, aligned: the same pixels as drawing on it all).
    """
    from PIL import Image, ImageDraw

    tile = Image.frombuffer("RGBX", wh, pixels, "raw", "RGBX", 0, 1)   # no copy, read-only
    im.paste(tile.reduce(ss) if ss > 1 else tile, box[:2])
    if not len(joints):
        return
    p = (panel.project(joints) - box[:2]) * ss
    r = int(np.ceil(5 * k * ss)) + 2                              # dot or bone end, with margin
    lo = np.maximum((np.floor(p.min(axis=0)) - r) // ss * ss, 0).astype(int)
    hi = np.minimum((np.ceil(p.max(axis=0)) + r) // ss * ss + ss, wh).astype(int)
    lo = np.minimum(lo, np.asarray(wh) - 1)        # joints off the tile (a tiny picture)
    hi = np.maximum(hi, lo + 1)
    part = tile.crop((lo[0], lo[1], hi[0], hi[1]))
    _draw_bones(ImageDraw.Draw(part), p - lo, bones, colours, k, ss)
    im.paste(part.reduce(ss) if ss > 1 else part, (box[0] + lo[0] // ss, box[1] + lo[1] // ss))


def _preview_image(mesh: Mesh, skeleton: Skeleton, frames, size, show_names: bool,
                   title: str | None):
    """The preview as a Pillow RGBX image of ``size`` (module docstring)."""
    from PIL import Image, ImageDraw

    w, h = size
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    joints = np.asarray(skeleton.joints, dtype=np.float64)
    groups = joint_groups(skeleton)
    colours = [GROUP_COLOURS[g] for g in groups]
    sheet = _Sheet(frames, np.concatenate([v, joints]), size, title,
                   [g for g in GROUP_COLOURS if g in groups])
    k = sheet.k
    ss = _SUPERSAMPLE if w * h <= _SUPERSAMPLE_MAX_PIXELS else 1
    # RGBX all along (Pillow's layout of RGB): the z-buffer's pixels map without conversion
    im = Image.new("RGBX", (w, h), (255, 255, 255, 255))
    # each view: its box (plus a margin for the dots, less than half the gap between
    # views) drawn ss times larger, then reduced (box filter) into the picture
    e = max(1.0, min(8.0 * k, sheet.gap / 2 - 1))
    boxes = []
    for p in sheet.panels:
        x0 = min(w - 1, max(0, int(np.floor(p.left - e))))
        y0 = min(h - 1, max(0, int(np.floor(p.top - e))))
        # a tiny picture's titles can push a panel past the bottom: keep a box of at least
        # one pixel (what falls outside the picture is not drawn)
        boxes.append((x0, y0, max(x0 + 1, min(w, int(np.ceil(p.left + p.width + e)))),
                      max(y0 + 1, min(h, int(np.ceil(p.top + p.height + e))))))
    scratch = np.empty(max((b[2] - b[0]) * (b[3] - b[1]) for b in boxes) * ss * ss, dtype=np.int64)
    cross = _face_cross(v, f)
    length = np.sqrt(np.einsum("ij,ij->i", cross, cross))[:, None]
    normals = np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)
    outward = _outward_sides(v, f, cross, getattr(mesh, "__dict__", None))
    del cross, length
    for panel, box in zip(sheet.panels, boxes):
        pixels, wh = _mesh_picture(v, f, normals, outward, panel, box, ss, scratch)
        _draw_view(im, panel, box, pixels, wh, joints, skeleton.bones, colours, k, ss)
    del scratch, pixels
    if sheet.legend:
        items = sheet.legend_items()
        y = sheet.legend_y
        x0, x1 = int(np.floor(items[0][0] - 16 * k)), int(np.ceil(items[-1][0] + 16 * k))
        y0, y1 = int(np.floor(y - 8 * k)), int(np.ceil(y + 8 * k))
        tile = Image.new("RGBX", ((x1 - x0) * ss, (y1 - y0) * ss), (255, 255, 255, 255))
        draw = ImageDraw.Draw(tile)
        for cx, _, g in items:
            p = (np.array([[cx - 11 * k, y], [cx + 11 * k, y]]) - (x0, y0)) * ss
            _draw_bones(draw, p, np.array([[0, 1]]), [GROUP_COLOURS[g]] * 2, k, ss,
                        dots=p.mean(axis=0, keepdims=True))
        im.paste(tile.reduce(ss) if ss > 1 else tile, (x0, y0))
    draw = ImageDraw.Draw(im)
    if sheet.title:
        for i, line in enumerate(sheet.title.split("\n")):
            draw.text((w / 2, sheet.title_y + i * sheet.title_line_h), line,
                      font=sheet.title_font, fill=_TEXT, anchor="ma")
    for panel, (lo, hi), text in zip(sheet.panels, sheet.slots, sheet.view_texts):
        for i, line in enumerate(text.split("\n")):
            tw = _text_width(sheet.view_font, line)
            cx = min(max(panel.left + panel.width / 2, lo + tw / 2), hi - tw / 2)
            draw.text((cx, sheet.view_title_y + i * sheet.view_line_h), line,
                      font=sheet.view_font, fill=_VIEW_TITLE, anchor="ma")
    if show_names:
        font = _font(9 * k)
        halo = max(1, round(1.5 * k))
        for panel in sheet.panels:
            for (x, y), name in zip(panel.project(joints), skeleton.names):
                draw.text((x + 5.5 * k, y - 4 * k), name, font=font, fill=_TEXT, anchor="ls",
                          stroke_width=halo, stroke_fill="white")
    for _, lx, g in sheet.legend_items():
        draw.text((lx, sheet.legend_y), g, font=sheet.legend_font, fill=_TEXT, anchor="lm")
    return im


def _png(im) -> bytes:
    """``im`` (Pillow RGB or RGBX) as PNG bytes (RGB): rows "Up"-filtered with numpy, zlib level 1.

    About twice as fast as Pillow's encoder (which tries every filter on every row) for the
    same size.
    """
    import zlib

    w, h = im.size
    a = np.frombuffer(im.tobytes("raw", "RGB"), dtype=np.uint8).reshape(h, 3 * w)
    rows = np.empty((h, 3 * w + 1), dtype=np.uint8)
    rows[:, 0] = 2                                  # filter type "Up"
    rows[0, 1:] = a[0]
    np.subtract(a[1:], a[:-1], out=rows[1:, 1:])    # wraps modulo 256, as PNG wants

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (len(data).to_bytes(4, "big") + tag + data
                + (zlib.crc32(data, zlib.crc32(tag)) & 0xFFFFFFFF).to_bytes(4, "big"))

    ihdr = w.to_bytes(4, "big") + h.to_bytes(4, "big") + bytes([8, 2, 0, 0, 0])
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
            + chunk(b"IDAT", zlib.compress(rows, 1)) + chunk(b"IEND", b""))


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _save_image(im, path) -> Path:
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        tmp.write_bytes(_png(im))
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp made it 0600; a picture is for sharing
    return path



def render_skeleton(mesh: Mesh, skeleton: Skeleton, path, views=("front", "side"),
                    show_names: bool = False, size=(1600, 900), up=None, head=None,
                    max_faces: int = 30000, title: str | None = None) -> Path:
    """Draw a skeleton over its mesh, from several sides, into a PNG (Pillow, no matplotlib).

    Parameters
    ----------
    mesh : Mesh
        ``vertices (n, 3)``, ``faces (m, 3)``; every face is drawn by the z-buffer.
    skeleton : Skeleton
        ``joints (j, 3)`` in the mesh's coordinates; bones as outlined lines, joints as
        outlined dots coloured by :func:`joint_groups`.
    path : str or Path
        The PNG to write (atomically).
    views : sequence of str
        Among ``front``, ``side``, ``top`` (:func:`view_frames`), drawn left to right.
    show_names : bool
        Write each joint's name next to it.
    size : (int, int)
        Width and height in pixels, 100 to 8000.
    up : str or (3,) float, optional
        Force the up direction (``"y"``, ``"-z"`` ...).
    head : (3,) float, optional
        A point on the head, if the skeleton names none.
    max_faces : int
        Accepted for compatibility with the other pictures; the z-buffer draws every face
        whatever their number.
    title : str, optional

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        Bad ``size`` or ``views``, or coordinates that are not finite; nothing is written
        then.
    """
    size = _check_size(size)
    if not (np.isfinite(mesh.vertices).all() and np.isfinite(skeleton.joints).all()):
        raise ValueError("the mesh's vertices and the skeleton's joints must be finite")
    frames = view_frames(mesh, views, skeletons=(skeleton,), up=up, head=head)
    im = _preview_image(mesh, skeleton, frames, size, show_names, title)
    return _save_image(im, path)


# ---------------------------------------------------------------------------------------
# matplotlib pictures (compare, field)
# ---------------------------------------------------------------------------------------
def _figure(size):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w, h = _check_size(size)
    fig = Figure(figsize=(w / _DPI, h / _DPI), dpi=_DPI, facecolor="white")
    FigureCanvasAgg(fig)
    return fig


def _layout(fig, frames, points, title: str | None, bottom: float = 0.07, right: float = 0.99):
    """One axes per view, all at the same scale: widths in proportion to the views' widths.

    Returns a list of ``(axes, (xmin, xmax, ymin, ymax))``.
    """
    top = 0.90 if title else 0.95
    boxes = []
    for _, frame in frames:
        xy = points @ frame[:2].T
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        boxes.append((lo, hi))
    span = max(float(max(hi - lo)) for lo, hi in boxes) or 1.0
    pad = 0.03 * span
    height = max(float(hi[1] - lo[1]) for lo, hi in boxes) + 2 * pad
    widths = [float(hi[0] - lo[0]) + 2 * pad for lo, hi in boxes]
    gs = fig.add_gridspec(1, len(frames), width_ratios=widths, left=0.01, right=right,
                          bottom=bottom, top=top, wspace=0.03)
    if title:
        fig.suptitle(title, fontsize=13)
    out = []
    for k, (lo, hi) in enumerate(boxes):
        cy = (lo[1] + hi[1]) / 2
        lims = (lo[0] - pad, hi[0] + pad, cy - height / 2, cy + height / 2)
        out.append((fig.add_subplot(gs[0, k]), lims))
    return out


def _draw_mesh(ax, v, f, frame, face_rgb=None, ambient=0.3):
    """Painter's algorithm: faces sorted far to near, one PolyCollection."""
    from matplotlib.collections import PolyCollection

    right, up, fwd = frame
    xy = np.stack([v @ right, v @ up], axis=1)
    depth = (v @ fwd)[f].mean(axis=1)
    order = np.argsort(-depth, kind="stable")
    shade = _shade(v, f, frame, ambient)
    rgb = np.broadcast_to(_MESH_RGB, (len(f), 3)) if face_rgb is None else face_rgb
    colours = np.clip(rgb * shade[:, None], 0, 1)[order]
    pc = PolyCollection(xy[f[order]], facecolors=colours, edgecolors=colours,
                        linewidths=0.25, antialiased=False, zorder=1)
    ax.add_collection(pc)
    return xy


def _draw_skeleton(ax, sk: Skeleton, frame, colours=None, show_names=False, size=28.0,
                   zorder=3, edge="#1a1a1a"):
    """Bones as outlined lines, joints as dots; ``colours`` per joint (default by group)."""
    from matplotlib import patheffects
    from matplotlib.collections import LineCollection

    right, up, _ = frame
    p = np.stack([sk.joints @ right, sk.joints @ up], axis=1)
    if colours is None:
        colours = [GROUP_COLOURS[g] for g in joint_groups(sk)]
    bones = sk.bones
    if len(bones):
        segs = p[bones]
        ax.add_collection(LineCollection(segs, colors=edge, linewidths=3.6, zorder=zorder,
                                         capstyle="round"))
        ax.add_collection(LineCollection(segs, colors=[colours[c] for c in bones[:, 1]],
                                         linewidths=2.0, zorder=zorder + 0.1, capstyle="round"))
    ax.scatter(p[:, 0], p[:, 1], s=size, c=colours, edgecolors=edge, linewidths=0.8,
               zorder=zorder + 0.2)
    if show_names:
        stroke = [patheffects.withStroke(linewidth=2.2, foreground="white")]
        for (x, y), name in zip(p, sk.names):
            ax.annotate(name, (x, y), xytext=(4, 3), textcoords="offset points", fontsize=6.5,
                        color="#111111", zorder=zorder + 0.3, path_effects=stroke)
    return p


def _frame_axes(ax, lims, name: str, frame):
    ax.set_xlim(lims[0], lims[1])
    ax.set_ylim(lims[2], lims[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_axis_off()
    ax.set_title(f"{name}  ({_describe(frame)})", fontsize=10, color="#333333")


def _save(fig, path) -> Path:
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI, facecolor=fig.get_facecolor())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp made it 0600; a picture is for sharing
    return path


def render_skeletons_compare(mesh: Mesh, pred: Skeleton, truth: Skeleton, path,
                             views=("front", "side"), size=(1600, 900), show_names=False,
                             labels=("pred", "truth"), colours=("#e0433a", "#2f7de1"),
                             up=None, head=None, max_faces: int = 30000,
                             title: str | None = None) -> Path:
    """Draw two skeletons of one mesh over it, each in one colour, into a PNG.

    Parameters
    ----------
    mesh : Mesh
    pred, truth : Skeleton
        ``joints (j, 3)`` each; ``truth`` is drawn first (under ``pred``) and decides the
        up and facing directions when its names allow.
    path : str or Path
    views, size, show_names, up, head, max_faces, title
        As in :func:`render_skeleton`.
    labels : (str, str)
        Legend entries of ``pred`` and ``truth``.
    colours : (str, str)
        Colours of ``pred`` and ``truth``.

    Returns
    -------
    Path
    """
    from matplotlib.lines import Line2D

    fig = _figure(size)
    v, f = decimate(mesh, max_faces)
    frames = view_frames(mesh, views, skeletons=(truth, pred), up=up, head=head)
    axes = _layout(fig, frames, np.concatenate([v, truth.joints, pred.joints]), title)
    for (ax, lims), (name, frame) in zip(axes, frames):
        _draw_mesh(ax, v, f, frame)
        _draw_skeleton(ax, truth, frame, colours=[colours[1]] * truth.n_joints,
                       show_names=show_names, size=34.0, zorder=3)
        _draw_skeleton(ax, pred, frame, colours=[colours[0]] * pred.n_joints,
                       show_names=show_names, size=22.0, zorder=4)
        _frame_axes(ax, lims, name, frame)
    handles = [Line2D([], [], marker="o", color=c, markeredgecolor="#1a1a1a", label=lab)
               for lab, c in zip(labels, colours)]
    fig.legend(handles=handles, loc="lower center", ncol=2, frameon=False, fontsize=10)
    return _save(fig, path)


def render_field(mesh: Mesh, values, path, views=("front", "side"), size=(1600, 900),
                 cmap: str = "viridis", skeleton: Skeleton | None = None, up=None, head=None,
                 max_faces: int = 30000, title: str | None = None,
                 label: str | None = None) -> Path:
    """Draw a scalar field on the mesh as colours (optionally with a skeleton) into a PNG.

    Parameters
    ----------
    mesh : Mesh
    values : (n,) float
        One value per vertex of ``mesh``; each face takes the mean of its three vertices
        (after decimation, each new vertex takes the value of the nearest original one).
    path : str or Path
    views, size, up, head, max_faces, title
        As in :func:`render_skeleton`.
    cmap : str
        A matplotlib colormap name.
    skeleton : Skeleton, optional
        Drawn on top, in dark grey.
    label : str, optional
        Colour-bar caption.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        ``values`` is not ``(n,)`` or has no finite value.
    """
    import matplotlib
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    x = np.asarray(values, dtype=float).reshape(-1)
    if x.shape != (mesh.n_vertices,):
        raise ValueError(f"values must have shape ({mesh.n_vertices},), got {np.shape(values)}")
    finite = np.isfinite(x)
    if not finite.any():
        raise ValueError("values has no finite entry")
    fig = _figure(size)
    v, f = decimate(mesh, max_faces)
    if v is not mesh.vertices:  # decimated: nearest original vertex
        from scipy.spatial import cKDTree

        x = x[cKDTree(mesh.vertices).query(v)[1]]
        finite = np.isfinite(x)
    lo, hi = float(np.min(x[finite])), float(np.max(x[finite]))
    norm = Normalize(lo, hi if hi > lo else lo + 1.0)
    cm = matplotlib.colormaps[cmap]
    fx = np.where(finite, x, lo)[f].mean(axis=1)
    rgb = cm(norm(fx))[:, :3]
    frames = view_frames(mesh, views, skeletons=(skeleton,) if skeleton is not None else (),
                         up=up, head=head)
    pts = v if skeleton is None else np.concatenate([v, skeleton.joints])
    axes = _layout(fig, frames, pts, title, bottom=0.05, right=0.92)
    for (ax, lims), (name, frame) in zip(axes, frames):
        _draw_mesh(ax, v, f, frame, face_rgb=rgb, ambient=0.6)
        if skeleton is not None:
            _draw_skeleton(ax, skeleton, frame, colours=["#303030"] * skeleton.n_joints, size=18.0)
        _frame_axes(ax, lims, name, frame)
    cax = fig.add_axes([0.935, 0.15, 0.015, 0.65])
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap=cm), cax=cax)
    if label:
        cb.set_label(label)
    return _save(fig, path)
