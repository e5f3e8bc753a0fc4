"""Off-screen pictures of a mesh with skeletons or a scalar field (Pillow and numpy, no display).

One renderer draws all three pictures:

* :func:`render_skeleton`: the ``png`` exporter's ``preview.png``, one skeleton over its mesh,
  the mesh plain or coloured by the skin weights (``weights=``, one colour per joint:
  :func:`joint_palette`);
* :func:`render_skeletons_compare`: two skeletons of one mesh (``skelframe compare``, the
  evaluation pictures), each in one colour;
* :func:`render_field`: a scalar field as colours on the mesh, with a colour bar.

None of them imports matplotlib, so a picture takes a few tenths of a second even in a
fresh process.

* *Layout* (:class:`skelframe.tools.sheet.Sheet`): the figure title, each view's title
  (where its camera is: on one, two or three lines, or smaller, so that it is never
  clipped nor over its neighbour's), the views side by side at one scale, the legend at
  the bottom, the colour bar on the right; every text is measured before it is placed.
* *Mesh*: the numpy z-buffer of :mod:`skelframe.tools.raster` draws every face, whatever
  their number (``max_faces`` changes nothing): flat-shaded (Lambert, two-sided, light
  near the camera), faces turned away from the camera skipped on closed, consistently
  oriented meshes. A field colours each face by the mean of its three vertices. Skin
  weights colour each vertex by the blend of its joints' colours, interpolated across the
  faces pixel by pixel (the shading stays flat per face).
* *Skeletons*: on top of the surface, not hidden by it. Bones are lines with a dark
  outline, in the colour of their child joint; joints are outlined dots. They are drawn
  back to front (painter's algorithm, :func:`_draw_order`): where two bones, a bone and
  a dot, or two dots overlap in the picture, the one nearer the camera *at the place
  where they overlap* is drawn last; a joint's dot covers the ends of its bones. Bones and
  dots farther from the camera fade towards grey (up to half way, for the farthest), so
  the near side stands out: in a side view the near legs are the bright ones. Two
  skeletons (compare) are drawn one after the other, ``truth`` under ``pred``.
* Mesh and skeletons are drawn at twice the size and reduced with a box filter
  (antialiasing; pictures above 4 Mpixel are drawn at their size). Then the text, at full
  size with FreeType: titles, the joint names on a white halo (``show_names``, placed so
  that no two overlap: a name that finds no free place around its joint is left out, the
  joints nearest the camera first), the legend and the colour bar's figures and caption.
* The PNG is encoded by Pillow (zlib level 1: fast, a little larger) into a temporary file
  that is then renamed over the target (:func:`skelframe.atomic.atomic_path`, mode
  ``0666 & ~umask``). It holds the image and nothing else (no time, no text chunk), so
  one input gives the same bytes on every run.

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

import heapq
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..artifacts import Mesh, Skeleton
from ..atomic import atomic_path
from . import raster
from .raster import raster_mesh
from .sheet import Sheet, font, line_height
from .vocabulary import is_trunk, side_of, tokens

__all__ = ["render_skeleton", "render_field", "render_skeletons_compare", "view_frames",
           "decimate", "joint_groups", "joint_palette", "weight_colours", "raster_mesh", "VIEWS",
           "GROUP_COLOURS", "COLOURMAPS", "GOLDEN_ANGLE"]

VIEWS = ("front", "side", "top")
#: colour of each joint group (:func:`joint_groups`)
GROUP_COLOURS = {"trunk": "#f2a81d", "left": "#2f7de1", "right": "#e0433a", "other": "#43b05c"}
_EDGE = "#1a1a1a"
_VIEW_TITLE = "#333333"
_TEXT = "#111111"
#: what the farthest bones and dots fade towards, and how far (0: not at all, 1: all the way)
_FADE_TO = np.array([214.0, 216.0, 222.0])
_FADE = 0.5
#: supersampling factor of the shapes, and the largest picture (pixels) that gets it
_SUPERSAMPLE = 2
_SUPERSAMPLE_MAX_PIXELS = 4_000_000
#: the PNG's zlib level: 1 encodes about twice as fast as the default 6, files ~10 % larger
_PNG_LEVEL = 1


# ---------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------
def decimate(mesh: Mesh, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_faces`` triangles that look like ``mesh`` at preview size.

    The pictures of this module do not need it (the z-buffer draws every face); it is kept
    for callers that want a lighter mesh.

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
    for sk in skeletons:
        for strings in (sk.labels, sk.names):
            hits = [i for i, s in enumerate(strings) if s and "head" in tokens(s)]
            if hits:
                return sk.joints[hits[0]]
    return None


#: vertices the floor test looks at, at most (an even subsample of a bigger mesh)
FLOOR_SAMPLE = 50_000


def _floor_leaf_ids(mesh: Mesh, sk: Skeleton, u: np.ndarray) -> np.ndarray:
    """(k,) leaf joints within 5 % of the scale of the mesh's lowest point along ``u``, plus
    their own depth inside the surface: a leaf joint at the centre of a foot's end cap sits a
    foot's radius above the sole, its distance to the nearest surface point."""
    leaves = sk.leaves
    if len(leaves) == 0:
        return leaves
    V = np.asarray(mesh.vertices)
    V = V[::max(1, -(-len(V) // FLOOR_SAMPLE))]
    floor = float((V @ u).min())
    P = sk.joints[leaves]
    depth = np.array([float(np.sqrt(np.min(np.einsum("ij,ij->i", V - p, V - p)))) for p in P])
    return leaves[(P @ u) - floor <= depth + 0.05 * mesh.scale]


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
    from .evaluation import limb_groups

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


def joint_groups(sk: Skeleton) -> list[str]:
    """Colour group of every joint: ``left``, ``right``, ``trunk`` or ``other``.

    From the label when there is one, else the name: a side token (``_l``, ``Left`` ...)
    gives left or right; head, neck, spine, hips, pelvis, tail, root give trunk.
    """
    out = []
    for lab, name in zip(sk.labels, sk.names):
        s = lab or name
        side = side_of(s)
        if side is None and lab:
            side = side_of(name)
        if side is not None:
            out.append("left" if side == "l" else "right")
        elif is_trunk(s):
            out.append("trunk")
        else:
            out.append("other")
    return out


# ---------------------------------------------------------------------------------------
# colour maps
# ---------------------------------------------------------------------------------------
#: the colour maps :func:`render_field` knows without matplotlib: 33 evenly spaced samples
#: of matplotlib's tables (sRGB, hex), linearly interpolated between (within 3/255 of
#: matplotlib's own colours; cividis within 6/255). ``gray`` (``grey``) runs from black to
#: white; a name ending in ``_r`` is the reversed map.
COLOURMAPS = {
    "viridis": (
        "440154 470d60 48186a 482374 472d7b 453781 424086 3e4989 3b528b 375b8d 33638d 2f6b8e "
        "2c728e 297a8e 26828e 23898e 21918c 1f978b 1f9f88 21a685 27ad81 31b57b 3dbc74 4cc26c "
        "5cc863 6ece58 81d34d 95d840 aadc32 c0df25 d5e21a eae51a fde725"
    ),
    "plasma": (
        "0d0887 220690 310597 3f049c 4c02a1 5901a5 6600a7 7201a8 7e03a8 8a09a5 9511a1 a01a9c "
        "aa2395 b32c8e bc3587 c43e7f cc4778 d24f71 d9586a df6263 e56b5d eb7556 f07f4f f48948 "
        "f89441 fb9f3a fdab33 feb72d fdc328 fcd025 f9dd25 f5eb27 f0f921"
    ),
    "inferno": (
        "000004 040312 0b0724 150b37 210c4a 2f0a5b 3d0965 4a0c6b 57106e 64156e 71196e 7d1e6d "
        "8a226a 972766 a32c61 b0315b bc3754 c63d4d d04545 da4e3c e35933 eb6429 f1711f f67e14 "
        "f98c0a fb9b06 fcaa0f fbba1f f9c932 f5d949 f2e865 f3f586 fcffa4"
    ),
    "magma": (
        "000004 030312 0a0822 130d34 1d1147 29115a 36106b 440f76 51127c 5d177f 6a1c81 762181 "
        "832681 902a81 9c2e7f aa337d b73779 c23b75 cf4070 db476a e55064 ee5b5e f4695c f9785d "
        "fb8761 fd9668 fea571 feb47b fec287 fed194 fde0a1 fceeb0 fcfdbf"
    ),
    "cividis": (
        "00224e 00285b 002e6a 053371 1a386f 273e6e 32436d 3b496c 434e6c 4b546c 535a6d 5a5f6e "
        "61656f 686a71 6f7073 767676 7d7c78 838179 8b8778 928d78 9a9376 a29975 aaa073 b3a670 "
        "bbad6d c3b369 ccba64 d4c15f ddc858 e6d051 efd748 f8df3c fee838"
    ),
    "turbo": (
        "30123b 392a73 4040a2 4456c7 466be3 4680f6 4294ff 37a8fa 28bceb 1ccdd8 18ddc2 1fe9af "
        "32f298 4ef97d 6dfe62 8bff4b a4fc3c b7f735 cbed34 dde037 ecd13a f7c13a fdae35 fe992c "
        "fb8122 f56918 ec530f e14109 d23105 c12302 ac1701 950d01 7a0403"
    ),
    "coolwarm": (
        "3b4cc0 445acc 4e68d8 5875e1 6282ea 6c8ff1 779af7 82a6fb 8db0fe 98b9ff a3c2fe aec9fc "
        "b9d0f9 c3d5f4 ccd9ed d5dbe5 dddcdc e4d9d2 ebd3c6 f1cdba f4c5ad f7bca1 f7b194 f7a688 "
        "f49a7b f18d6f ec7f63 e57058 de614d d55042 cb3e38 c0282f b40426"
    ),
    "gray": "000000 ffffff",
}


def _colourmap(name: str):
    """``name``'s colours: a function from (k,) values in [0, 1] to (k, 3) float in [0, 1].

    The maps of :data:`COLOURMAPS` need nothing; any other name is looked up in
    matplotlib's colormaps when matplotlib is installed.

    Raises
    ------
    ValueError
        Unknown name.
    """
    if not isinstance(name, str):
        raise ValueError(f"cmap must be a colour map name, got {name!r}")
    base, reverse = (name[:-2], True) if name.endswith("_r") else (name, False)
    base = "gray" if base == "grey" else base
    if base in COLOURMAPS:
        knots = np.array([[int(s[i:i + 2], 16) for i in (0, 2, 4)]
                          for s in COLOURMAPS[base].split()], dtype=np.float64) / 255.0
        knots = knots[::-1] if reverse else knots
        xs = np.linspace(0.0, 1.0, len(knots))
        return lambda x: np.stack([np.interp(x, xs, knots[:, c]) for c in range(3)], axis=1)
    known = f"{', '.join(sorted(COLOURMAPS))} (or their _r reverses)"
    try:
        import matplotlib
    except ImportError:
        raise ValueError(f"unknown colour map {name!r}: use one of {known}, or install "
                         "matplotlib for its other maps") from None
    try:
        cm = matplotlib.colormaps[name]
    except (KeyError, ValueError):
        raise ValueError(f"unknown colour map {name!r}: neither one of {known} nor one of "
                         "matplotlib's") from None
    return lambda x: np.asarray(cm(np.asarray(x, dtype=float)), dtype=np.float64)[:, :3]


def _rgb255(colour) -> np.ndarray:
    """(3,) float in [0, 255] of ``#rrggbb``."""
    return np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)], dtype=np.float64)


# ---------------------------------------------------------------------------------------
# skin weights as colours
# ---------------------------------------------------------------------------------------
#: 360° / φ²: successive multiples are as far apart on the colour wheel as they can be
GOLDEN_ANGLE = 180.0 * (3.0 - np.sqrt(5.0))
#: the smallest hue difference (degrees) wanted between joints whose regions touch
PALETTE_MIN_GAP = 40.0
#: saturation and value of the joint colours (HSV, before shading)
_PALETTE_SV = (0.78, 0.95)
#: the shading of a face seen edge-on in the weights view (1: square on); lighter than the
#: plain view's 0.3 so that the colours stay readable on the dark side
_WEIGHTS_AMBIENT = 0.5


def _hsv_rgb(h, s: float, v: float) -> np.ndarray:
    """(k, 3) RGB in [0, 1] of hues ``h`` (degrees)."""
    import colorsys

    return np.array([colorsys.hsv_to_rgb((float(x) % 360.0) / 360.0, s, v) for x in np.ravel(h)],
                    dtype=np.float64).reshape(-1, 3)


def joint_palette(skeleton: Skeleton, min_gap: float = PALETTE_MIN_GAP) -> np.ndarray:
    """One colour per joint, fixed by the skeleton's hierarchy alone: the weights view's colours.

    Joints take hues from the golden-angle sequence (0°, 137.5°, 275°, 52.5° ...: every new
    hue falls in the largest gap left), in joint order: joint ``i`` takes the first hue of
    the sequence not taken yet that is at least ``min_gap`` degrees from the hues of its
    *neighbours* already coloured (its parent, its children, its siblings: the joints whose
    skin regions meet its own), or, when no hue of the next ``j + 64`` is, the one farthest
    from them. No two joints share a hue; the same skeleton always gets the same colours.

    Parameters
    ----------
    skeleton : Skeleton
        ``parents (j,)``.
    min_gap : float
        Degrees.

    Returns
    -------
    (j, 3) float64
        RGB in [0, 1] (HSV saturation 0.78, value 0.95).
    """
    parents = np.asarray(skeleton.parents, dtype=np.int64).reshape(-1)
    j = len(parents)
    children: list = [[] for _ in range(j)]
    for i, p in enumerate(parents.tolist()):
        if p >= 0:
            children[p].append(i)
    hues = np.zeros(j)
    used: set = set()
    for i in range(j):
        p = int(parents[i])
        near = set(children[i]) | ({p} | set(children[p]) if p >= 0 else set())
        near = [hues[k] for k in near if k < i]
        best, best_gap = None, -1.0
        for c in range(j + 64 + len(used)):
            if c in used:
                continue
            h = (c * GOLDEN_ANGLE) % 360.0
            gap = min((min(abs(h - q), 360.0 - abs(h - q)) for q in near), default=360.0)
            if gap >= min_gap:
                best = c
                break
            if gap > best_gap:
                best, best_gap = c, gap
        used.add(best)
        hues[i] = (best * GOLDEN_ANGLE) % 360.0
    return _hsv_rgb(hues, *_PALETTE_SV)


def weight_colours(weights, palette: np.ndarray) -> np.ndarray:
    """(n, 3) colour of every vertex: its joints' colours blended by its skin weights.

    Parameters
    ----------
    weights : (n, j) scipy.sparse matrix or array
        Skin weights (:class:`~skelframe.artifacts.Rig`); each row is normalised by its sum
        here, and a vertex without positive weight gets the plain mesh grey.
    palette : (j, 3) float
        :func:`joint_palette`.

    Returns
    -------
    (n, 3) float64 in [0, 1]
    """
    import scipy.sparse as sp

    W = sp.csr_matrix(weights, dtype=np.float64)
    W.data = np.where(np.isfinite(W.data) & (W.data > 0), W.data, 0.0)
    pal = np.asarray(palette, dtype=np.float64).reshape(-1, 3)
    if W.shape[1] != len(pal):
        raise ValueError(f"weights have {W.shape[1]} columns, the palette {len(pal)} joints")
    total = np.asarray(W.sum(axis=1)).reshape(-1)
    rgb = np.asarray(W @ pal).reshape(-1, 3)
    ok = total > 0
    rgb[ok] /= total[ok, None]
    rgb[~ok] = raster.MESH_RGB
    return np.clip(rgb, 0.0, 1.0)


def _check_weights(weights, n: int, j: int):
    """``weights`` as a CSR matrix of shape ``(n, j)``, or a ValueError naming the shape."""
    import scipy.sparse as sp

    try:
        W = sp.csr_matrix(weights, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"weights must be an (n, j) matrix, got {type(weights).__name__}") from None
    if W.shape != (n, j):
        raise ValueError(f"weights must have shape ({n}, {j}) (vertices, joints), got {W.shape}")
    return W


# ---------------------------------------------------------------------------------------
# skeletons: painter's order
# ---------------------------------------------------------------------------------------
class _Style(NamedTuple):
    """Sizes (full-size pixels at 1600 x 900) of a skeleton's strokes."""

    outline: float = 5.0   #: a bone with its dark outline
    width: float = 2.8     #: the bone's colour inside
    radius: float = 3.7    #: a joint's dot
    edge: float = 1.1      #: the dot's outline


class _Layer(NamedTuple):
    """One skeleton as drawn: ``joints (j, 3)``, ``bones (b, 2)`` (parent, child),
    ``colours (j, 3)`` in [0, 255] (a bone takes its child's, unless ``bone_colours (b, 3)``
    is given), its style and names."""

    joints: np.ndarray
    bones: np.ndarray
    colours: np.ndarray
    style: _Style
    names: tuple
    bone_colours: np.ndarray | None = None


#: pairs per block of the pairwise overlap test: its temporaries stay below a few MB
#: whatever the skeleton's size
_PAIRS_PER_BLOCK = 1 << 16


def _closest(p0, p1, q0, q1):
    """Closest points of the 2-D segments ``p0 p1`` and ``q0 q1``, pair by pair.

    Ericson, *Real-Time Collision Detection* (2005), 5.1.9, with numpy: a segment may be a
    single point; for crossing segments the distance is 0 at the crossing.

    Parameters
    ----------
    p0, p1, q0, q1 : (k, 2) float

    Returns
    -------
    s, t : (k,) float
        Where the closest points are along each segment, in [0, 1].
    dist : (k,) float
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    tiny = 1e-12
    pa, pe = a > tiny, e > tiny
    a_ = np.where(pa, a, 1.0)
    e_ = np.where(pe, e, 1.0)
    denom = a * e - b * b
    general = pa & pe & (denom > 1e-12 * a_ * e_)      # not parallel
    s = np.where(general, np.clip((b * f - c * e) / np.where(general, denom, 1.0), 0, 1), 0.0)
    t = (b * s + f) / e_
    below, above = t < 0, t > 1
    t = np.clip(t, 0, 1)
    s = np.where(below, np.clip(-c / a_, 0, 1), np.where(above, np.clip((b - c) / a_, 0, 1), s))
    s = np.where(pa, s, 0.0)
    s = np.where(pe, s, np.where(pa, np.clip(-c / a_, 0, 1), 0.0))
    t = np.where(pe, t, 0.0)
    gap = p0 + d1 * s[:, None] - q0 - d2 * t[:, None]
    return s, t, np.sqrt(np.einsum("ij,ij->i", gap, gap))


def _box_pairs(box: np.ndarray):
    """The pairs of overlapping boxes, in blocks (sort and sweep along x).

    Sorted by their left side, each box meets the boxes after it whose left side is left of
    its right side; of those, the ones that overlap it along y too are kept. The work is
    about the number of pairs that overlap along x, not the square of the number of boxes.

    Parameters
    ----------
    box : (k, 4) float
        ``x0, x1, y0, y1`` per box.

    Yields
    ------
    i, j : (q,) int64
        Indices of overlapping boxes, ``i != j``, each pair once; at most about
        :data:`_PAIRS_PER_BLOCK` candidates are looked at per block.
    """
    k = len(box)
    order = np.argsort(box[:, 0], kind="stable")
    end = np.searchsorted(box[order, 0], box[order, 1], side="left")
    counts = np.maximum(end - np.arange(1, k + 1), 0)
    for a, b in raster._chunks(counts, _PAIRS_PER_BLOCK):
        cnt = counts[a:b]
        total = int(cnt.sum())
        if not total:
            continue
        first = np.repeat(np.arange(a, b), cnt)
        second = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt) + first + 1
        i, j = order[first], order[second]
        both = (box[i, 2] < box[j, 3]) & (box[j, 2] < box[i, 3])
        yield i[both], j[both]


def _draw_order(p: np.ndarray, depth: np.ndarray, bones: np.ndarray, bone_reach: float,
                dot_reach: float) -> np.ndarray:
    """Painter's order of a skeleton's bones and dots: each drawn after what it hides.

    Every bone and every dot is an item. Wherever two items overlap in the picture (their
    centre lines come closer than their reaches), the one farther from the camera at the
    closest points must be drawn first; a dot is drawn after the bones that end at it (it
    covers their ends). Bones sharing a joint do not constrain each other (their overlap is
    under that joint's dot). The items are then taken farthest first (a bone's depth: the
    mean of its ends'; ties by index, bones before dots) among those whose constraints are
    met; a cycle of constraints (three bones over one another in a ring) is broken at its
    farthest item. Comparing depths where the items overlap, not their mean depths, keeps
    a long bone that passes in front of another in front even when its far end is far.

    Parameters
    ----------
    p : (j, 2) float
        Joints in pixels.
    depth : (j,) float
        Joints' depth along the viewing direction (larger: farther).
    bones : (b, 2) int
        Joint pairs.
    bone_reach : float
        Half the width of a drawn bone (outline included), in pixels.
    dot_reach : float
        A dot's radius, in pixels.

    Returns
    -------
    (b + j,) int64
        The items in drawing order: bone ``i`` as ``i``, joint ``i``'s dot as ``b + i``.
    """
    p = np.asarray(p, dtype=np.float64)
    depth = np.asarray(depth, dtype=np.float64)
    bones = np.asarray(bones, dtype=np.int64).reshape(-1, 2)
    nb, nj = len(bones), len(p)
    n = nb + nj
    ends = np.concatenate([bones, np.stack([np.arange(nj)] * 2, axis=1)])   # (n, 2) joints
    key = depth[ends].mean(axis=1)
    reach = np.concatenate([np.full(nb, bone_reach), np.full(nj, dot_reach)])
    tol = 1e-9 * max(float(np.abs(depth).max()) if nj else 0.0, 1e-300)
    succ: list[list[int]] = [[] for _ in range(n)]
    indeg = np.zeros(n, dtype=np.int64)
    for i, (u, v) in enumerate(bones):               # a dot covers the ends of its bones
        for d in {int(u), int(v)}:
            succ[i].append(nb + d)
            indeg[nb + d] += 1
    lo = p[ends].min(axis=1) - reach[:, None]
    hi = p[ends].max(axis=1) + reach[:, None]
    for x, y in _box_pairs(np.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]], axis=1)):
        ex, ey = ends[x], ends[y]
        apart = ~((ex[:, :1] == ey).any(axis=1) | (ex[:, 1:] == ey).any(axis=1))
        x, y, ex, ey = x[apart], y[apart], ex[apart], ey[apart]
        s, t, dist = _closest(p[ex[:, 0]], p[ex[:, 1]], p[ey[:, 0]], p[ey[:, 1]])
        hit = dist < reach[x] + reach[y]
        dx = depth[ex[:, 0]] + s * (depth[ex[:, 1]] - depth[ex[:, 0]])
        dy = depth[ey[:, 0]] + t * (depth[ey[:, 1]] - depth[ey[:, 0]])
        for a, b, da, db in zip(x[hit].tolist(), y[hit].tolist(), dx[hit].tolist(), dy[hit].tolist()):
            if da > db + tol:
                succ[a].append(b)
                indeg[b] += 1
            elif db > da + tol:
                succ[b].append(a)
                indeg[a] += 1
    heap = [(-float(key[i]), i) for i in range(n) if indeg[i] == 0]
    heapq.heapify(heap)
    done = np.zeros(n, dtype=bool)
    order: list[int] = []
    while len(order) < n:
        if not heap:                                   # a cycle: its farthest item goes first
            rest = np.flatnonzero(~done)
            i = int(rest[np.argmax(key[rest])])
            heap.append((-float(key[i]), i))
        _, i = heapq.heappop(heap)
        if done[i]:
            continue
        done[i] = True
        order.append(i)
        for j in succ[i]:
            indeg[j] -= 1
            if indeg[j] == 0 and not done[j]:
                heapq.heappush(heap, (-float(key[j]), j))
    return np.array(order, dtype=np.int64)


def _fade_range(layers, frame) -> tuple[float, float]:
    """``(nearest depth, depth span)`` over which the skeletons fade in the view ``frame``.

    The span is the joints' depth range, but at least half the skeletons' largest extent:
    a skeleton that is nearly flat in this view (a biped from the front) hardly fades.
    """
    joints = [layer.joints for layer in layers if len(layer.joints)]
    if not joints:
        return 0.0, 1.0
    j = np.concatenate(joints)
    d = j @ frame[2]
    extent = float(np.max(np.ptp(j, axis=0)))
    span = max(float(np.ptp(d)), 0.5 * extent)
    return float(d.min()), span if span > 0 else 1.0


def _faded(rgb: np.ndarray, amount) -> tuple:
    """``rgb`` (3,) in [0, 255] moved ``amount`` of the way towards :data:`_FADE_TO`, as a Pillow ink."""
    c = np.rint(rgb + (_FADE_TO - rgb) * amount).astype(int)
    return (int(c[0]), int(c[1]), int(c[2]), 255)


def _draw_layer(draw, layer: _Layer, panel, offset, k: float, ss: int, fade_ref) -> None:
    """One skeleton in painter's order (:func:`_draw_order`), farther items faded.

    ``offset``: the full-size pixel position of the drawing's top-left corner; the drawing
    is ``ss`` times the full size.
    """
    if not len(layer.joints):
        return
    st = layer.style
    p = (panel.project(layer.joints) - offset) * ss
    depth = panel.depth(layer.joints)
    wo = max(1, round(st.outline * k * ss))
    wi = max(1, round(st.width * k * ss))
    r = st.radius * k * ss
    ew = max(1, round(st.edge * k * ss))
    bones = layer.bones
    nb = len(bones)
    near, span = fade_ref
    order = _draw_order(p, depth, bones, wo / 2, r)
    edge = _rgb255(_EDGE)
    for item in order.tolist():
        if item < nb:
            a, b = bones[item]
            amount = _FADE * min(max((0.5 * (depth[a] + depth[b]) - near) / span, 0.0), 1.0)
            seg = ((float(p[a, 0]), float(p[a, 1])), (float(p[b, 0]), float(p[b, 1])))
            draw.line(seg, fill=_faded(edge, amount), width=wo)
            inside = layer.colours[b] if layer.bone_colours is None else layer.bone_colours[item]
            draw.line(seg, fill=_faded(inside, amount), width=wi)
        else:
            j = item - nb
            amount = _FADE * min(max((depth[j] - near) / span, 0.0), 1.0)
            x, y = float(p[j, 0]), float(p[j, 1])
            draw.ellipse((x - r, y - r, x + r, y + r), fill=_faded(layer.colours[j], amount),
                         outline=_faded(edge, amount), width=ew)


def _draw_handle(draw, centre, colour: str, style: _Style, k: float, ss: int) -> None:
    """A legend handle at ``centre`` (pixels of the drawing): a short bone with its dot."""
    x, y = centre
    rgb = _rgb255(colour)
    wo = max(1, round(style.outline * k * ss))
    wi = max(1, round(style.width * k * ss))
    r = style.radius * k * ss
    ew = max(1, round(style.edge * k * ss))
    seg = ((x - 11 * k * ss, y), (x + 11 * k * ss, y))
    draw.line(seg, fill=_EDGE, width=wo)
    draw.line(seg, fill=_faded(rgb, 0.0), width=wi)
    draw.ellipse((x - r, y - r, x + r, y + r), fill=_faded(rgb, 0.0), outline=_EDGE, width=ew)


def _reach(layers, k: float) -> float:
    """How far (full-size pixels) the strokes of ``layers`` reach out of their joints."""
    return max((max(L.style.outline / 2, L.style.radius + L.style.edge) for L in layers),
               default=5.0) * k


# ---------------------------------------------------------------------------------------
# the picture
# ---------------------------------------------------------------------------------------
def _name_labels(sheet: Sheet, layers) -> list[tuple[tuple, tuple, str]]:
    """The joint names to write and where: ``(box, origin, text)`` per label.

    Per view, the joints nearest the camera are placed first, each at the first free place
    around its dot (:func:`skelframe.tools.sheet.place_labels`); a name that finds none is
    left out. ``box`` is ``(x0, y0, x1, y1)``, the text's ink with its halo, inside the
    view's slot; ``origin`` is where to draw the text with anchor ``"lt"``.
    """
    from .sheet import place_labels

    k = sheet.k
    fnt = font(9 * k)
    halo = max(1, round(1.5 * k))
    radius = max((L.style.radius + L.style.edge for L in layers), default=3.7) * k
    out = []
    for panel, (lo, hi) in zip(sheet.panels, sheet.slots):
        pts, dep, texts = [], [], []
        for layer in layers:
            if not len(layer.joints):
                continue
            q = panel.project(layer.joints)
            d = panel.depth(layer.joints)
            for j, name in enumerate(layer.names):
                if name:
                    pts.append(q[j])
                    dep.append(d[j])
                    texts.append(str(name))
        if not pts:
            continue
        ink = [fnt.getbbox(t, anchor="lt", stroke_width=halo) for t in texts]
        sizes = np.array([(b[2] - b[0], b[3] - b[1]) for b in ink], dtype=np.float64)
        order = np.lexsort((np.arange(len(pts)), np.asarray(dep)))        # nearest first
        bounds = (lo, max(0.0, panel.top - 2 * k), hi,
                  min(float(sheet.size[1]), panel.top + panel.height + 2 * k))
        where = place_labels(np.array(pts), sizes, radius, 1.5 * k, bounds, order=order.tolist())
        for corner, (w, h), b, t in zip(where, sizes, ink, texts):
            if corner is not None:
                x0, y0 = corner
                out.append(((x0, y0, x0 + w, y0 + h), (x0 - b[0], y0 - b[1]), t))
    return out


def _picture(v: np.ndarray, f: np.ndarray, sheet: Sheet, layers, *, show_names: bool = False,
             face_rgb: np.ndarray | None = None, ambient: float = 0.3, legend_marks=(),
             cmap=None, known: dict | None = None, vertex_rgb: np.ndarray | None = None):
    """The whole picture as a Pillow RGBX image of ``sheet.size`` (module docstring).

    Parameters
    ----------
    v : (n, 3) float64
    f : (m, 3) int64
    sheet : Sheet
    layers : list of _Layer
        The skeletons, in drawing order.
    show_names : bool
    face_rgb : (m, 3) float, optional
        Face colours in [0, 1] (default the mesh grey).
    ambient : float
    vertex_rgb : (n, 3) float, optional
        Vertex colours in [0, 1], interpolated across the faces (instead of ``face_rgb``).
    legend_marks : list of (str, _Style)
        Colour and style of each of ``sheet.legend``'s handles.
    cmap : callable, optional
        The colour bar's colours (:func:`_colourmap`), if the sheet has a colour bar.
    known : dict, optional
        The mesh's cached properties (:func:`skelframe.tools.raster._outward_sides`).
    """
    from PIL import Image, ImageDraw

    w, h = sheet.size
    k = sheet.k
    ss = _SUPERSAMPLE if w * h <= _SUPERSAMPLE_MAX_PIXELS else 1
    # RGBX all along (Pillow's layout of RGB): the z-buffer's pixels map without conversion
    im = Image.new("RGBX", (w, h), (255, 255, 255, 255))
    # each view: its box (plus a margin for the dots, less than half the gap between
    # views) drawn ss times larger, then reduced (box filter) into the picture
    e = max(1.0, min(max(8.0 * k, _reach(layers, k) + 1), sheet.gap / 2 - 1))
    boxes = []
    for p in sheet.panels:
        x0 = min(w - 1, max(0, int(np.floor(p.left - e))))
        y0 = min(h - 1, max(0, int(np.floor(p.top - e))))
        # a tiny picture's titles can push a panel past the bottom: keep a box of at least
        # one pixel (what falls outside the picture is not drawn)
        boxes.append((x0, y0, max(x0 + 1, min(w, int(np.ceil(p.left + p.width + e)))),
                      max(y0 + 1, min(h, int(np.ceil(p.top + p.height + e))))))
    scratch = np.empty(max((b[2] - b[0]) * (b[3] - b[1]) for b in boxes) * ss * ss, dtype=np.int64)
    cross = raster._face_cross(v, f)
    length = np.sqrt(np.einsum("ij,ij->i", cross, cross))[:, None]
    normals = np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)
    outward = raster._outward_sides(v, f, cross, known)
    del cross, length
    for panel, box in zip(sheet.panels, boxes):
        pixels, wh = raster.mesh_picture(v, f, normals, outward, panel, box, ss, scratch,
                                         face_rgb=face_rgb, ambient=ambient, vertex_rgb=vertex_rgb)
        _draw_view(im, panel, box, pixels, wh, layers, k, ss)
        del pixels
    del scratch
    if sheet.legend:
        items = sheet.legend_items()
        y = sheet.legend_y
        x0, x1 = int(np.floor(items[0][0] - 16 * k)), int(np.ceil(items[-1][0] + 16 * k))
        y0, y1 = int(np.floor(y - 8 * k)), int(np.ceil(y + 8 * k))
        tile = Image.new("RGBX", ((x1 - x0) * ss, (y1 - y0) * ss), (255, 255, 255, 255))
        draw = ImageDraw.Draw(tile)
        for (cx, _, _), (colour, style) in zip(items, legend_marks):
            _draw_handle(draw, ((cx - x0) * ss, (y - y0) * ss), colour, style, k, ss)
        im.paste(tile.reduce(ss) if ss > 1 else tile, (x0, y0))
    draw = ImageDraw.Draw(im)
    if sheet.title:
        for i, line in enumerate(sheet.title.split("\n")):
            draw.text((w / 2, sheet.title_y + i * sheet.title_line_h), line,
                      font=sheet.title_font, fill=_TEXT, anchor="ma")
    for panel, (lo, hi), text in zip(sheet.panels, sheet.slots, sheet.view_texts):
        for i, line in enumerate(text.split("\n")):
            tw = float(sheet.view_font.getlength(line))
            cx = min(max(panel.left + panel.width / 2, lo + tw / 2), hi - tw / 2)
            draw.text((cx, sheet.view_title_y + i * sheet.view_line_h), line,
                      font=sheet.view_font, fill=_VIEW_TITLE, anchor="ma")
    if show_names:
        fnt = font(9 * k)
        halo = max(1, round(1.5 * k))
        for _, origin, text in _name_labels(sheet, layers):
            draw.text(origin, text, font=fnt, fill=_TEXT, anchor="lt", stroke_width=halo,
                      stroke_fill="white")
    for _, lx, g in sheet.legend_items():
        draw.text((lx, sheet.legend_y), g, font=sheet.legend_font, fill=_TEXT, anchor="lm")
    if sheet.colourbar is not None and cmap is not None:
        _draw_colourbar(im, draw, sheet.colourbar, cmap)
    return im


def _draw_colourbar(im, draw, cb, cmap) -> None:
    """The bar (``cmap`` from ``hi`` at the top to ``lo``), its ticks, figures and caption."""
    from PIL import Image, ImageDraw

    w, h = im.size
    x0, x1 = int(round(cb.x)), int(round(cb.x + cb.bar_w))
    y0, y1 = int(round(cb.top)), int(round(cb.bottom))
    rows = max(1, y1 - y0)
    t = 1.0 - (np.arange(rows) + 0.5) / rows
    rgb = np.rint(255 * np.clip(cmap(t), 0, 1)).astype(np.uint8)
    bar = np.ascontiguousarray(np.broadcast_to(rgb[:, None, :], (rows, max(1, x1 - x0), 3)))
    im.paste(Image.fromarray(bar, "RGB"), (x0, y0))
    draw.rectangle((x0 - 1, y0 - 1, x1, y0 + rows), outline=_VIEW_TITLE, width=1)
    th = line_height(cb.tick_font)
    for value, text in zip(cb.ticks, cb.labels):
        y = float(cb.y_of(value))
        draw.line(((x1, y), (x1 + cb.tick_len, y)), fill=_VIEW_TITLE, width=max(1, round(cb.k)))
        ty = min(max(y, th / 2), h - th / 2)
        draw.text((x1 + cb.tick_len + cb.pad, ty), text, font=cb.tick_font, fill=_TEXT, anchor="lm")
    if cb.caption:
        fnt = cb.caption_font
        l, t_, r, b = fnt.getbbox(cb.caption, anchor="lt")
        mask = Image.new("L", (max(1, int(np.ceil(r - l))), max(1, int(np.ceil(cb.caption_h)))), 0)
        ImageDraw.Draw(mask).text((-l, 0), cb.caption, font=fnt, fill=255, anchor="lt")
        mask = mask.transpose(Image.Transpose.ROTATE_90)          # reads upwards
        cy = (cb.top + cb.bottom) / 2
        top = int(round(min(max(cy - mask.size[1] / 2, 0), h - mask.size[1])))
        left = int(round(min(cb.caption_x, w - mask.size[0])))
        im.paste(Image.new("RGBX", mask.size, _TEXT), (left, top), mask)


def _draw_view(im, panel, box, pixels, wh, layers, k: float, ss: int) -> None:
    """Paste one view (mesh ``pixels`` of ``box`` at ``ss`` x, then the skeletons) into ``im``.

    The mesh is reduced as it is; only the rectangle under the skeletons is copied, drawn
    on and reduced again over it (box filter, aligned: the same pixels as drawing on it all).
    """
    from PIL import Image, ImageDraw

    tile = Image.frombuffer("RGBX", wh, pixels, "raw", "RGBX", 0, 1)   # no copy, read-only
    im.paste(tile.reduce(ss) if ss > 1 else tile, box[:2])
    pts = [panel.project(L.joints) for L in layers if len(L.joints)]
    if not pts:
        return
    p = (np.concatenate(pts) - box[:2]) * ss
    r = int(np.ceil(_reach(layers, k) * ss)) + 2              # dot or bone end, with margin
    lo = np.maximum((np.floor(p.min(axis=0)) - r) // ss * ss, 0).astype(int)
    hi = np.minimum((np.ceil(p.max(axis=0)) + r) // ss * ss + ss, wh).astype(int)
    lo = np.minimum(lo, np.asarray(wh) - 1)        # joints off the tile (a tiny picture)
    hi = np.maximum(hi, lo + 1)
    part = tile.crop((lo[0], lo[1], hi[0], hi[1]))
    draw = ImageDraw.Draw(part)
    fade_ref = _fade_range(layers, panel.frame)
    offset = np.asarray(box[:2], dtype=np.float64) + lo / ss
    for layer in layers:
        _draw_layer(draw, layer, panel, offset, k, ss, fade_ref)
    im.paste(part.reduce(ss) if ss > 1 else part, (box[0] + lo[0] // ss, box[1] + lo[1] // ss))


def _save_image(im, path) -> Path:
    """Write ``im`` as an RGB PNG at ``path``, atomically, with nothing in it but the pixels.

    Pillow writes only IHDR, IDAT and IEND for an image whose ``info`` is empty and no
    ``pnginfo``, ``dpi``, ``icc_profile`` or ``exif`` is passed: no time stamp, no text, so
    the same pixels give the same bytes.
    """
    path = Path(path)
    rgb = im.convert("RGB") if im.mode != "RGB" else im.copy()
    rgb.info.clear()   # nothing inherited (an ICC profile, a transparency) reaches the file
    with atomic_path(path, suffix=".png") as tmp:
        rgb.save(tmp, format="PNG", compress_level=_PNG_LEVEL, optimize=False)
    return path


def _check_size(size) -> tuple[int, int]:
    try:
        w, h = (int(size[0]), int(size[1]))
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"size must be (width, height) in pixels, got {size!r}") from None
    if not (100 <= w <= 8000 and 100 <= h <= 8000) or (w, h) != tuple(size):
        raise ValueError(f"size must be two integers in 100..8000 pixels, got {size!r}")
    return w, h


def _arrays(mesh: Mesh, *skeletons) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's vertices and faces as float64 / int64; every coordinate must be finite."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.isfinite(v).all() or not all(np.isfinite(sk.joints).all() for sk in skeletons):
        raise ValueError("the mesh's vertices and the skeleton's joints must be finite")
    return v, np.asarray(mesh.faces, dtype=np.int64)


def _layer(sk: Skeleton, colours, style: _Style, names: bool) -> _Layer:
    joints = np.asarray(sk.joints, dtype=np.float64).reshape(-1, 3)
    rgb = np.array([_rgb255(c) for c in colours], dtype=np.float64).reshape(-1, 3)
    return _Layer(joints, np.asarray(sk.bones, dtype=np.int64).reshape(-1, 2), rgb, style,
                  tuple(sk.names) if names else ())


# ---------------------------------------------------------------------------------------
# the three pictures
# ---------------------------------------------------------------------------------------
_PREVIEW = _Style()
_TRUTH = _Style(outline=6.0, width=3.6, radius=4.6, edge=1.1)
_PRED = _Style(outline=4.4, width=2.4, radius=3.4, edge=1.0)
_FIELD_SKELETON = _Style(outline=4.0, width=2.2, radius=3.0, edge=1.0)


def render_skeleton(mesh: Mesh, skeleton: Skeleton, path, views=("front", "side"),
                    show_names: bool = False, size=(1600, 900), up=None, head=None,
                    max_faces: int = 30000, title: str | None = None,
                    weights=None) -> Path:
    """Draw a skeleton over its mesh, from several sides, into a PNG.

    With ``weights`` the mesh shows the skin weights instead of plain grey: every joint has
    a colour (:func:`joint_palette`), every vertex the blend of its joints' colours by its
    weights (:func:`weight_colours`), interpolated across the faces. Each
    joint's dot and the bones leaving it (whose skin a bone's weight gives to its parent
    joint) are drawn in the joint's colour, so a region and the joint that moves it match.

    Parameters
    ----------
    mesh : Mesh
        ``vertices (n, 3)``, ``faces (m, 3)``; every face is drawn by the z-buffer.
    skeleton : Skeleton
        ``joints (j, 3)`` in the mesh's coordinates; bones as outlined lines, joints as
        outlined dots coloured by :func:`joint_groups`, back to front.
    path : str or Path
        The PNG to write (atomically).
    views : sequence of str
        Among ``front``, ``side``, ``top`` (:func:`view_frames`), drawn left to right.
    show_names : bool
        Write each joint's name next to it (names that would overlap others are moved, or
        left out when there is no room).
    size : (int, int)
        Width and height in pixels, 100 to 8000.
    up : str or (3,) float, optional
        Force the up direction (``"y"``, ``"-z"`` ...).
    head : (3,) float, optional
        A point on the head, if the skeleton names none.
    max_faces : int
        Accepted for compatibility; the z-buffer draws every face whatever their number.
    title : str, optional
    weights : (n, j) scipy.sparse matrix or array, optional
        Skin weights of ``mesh``'s vertices to ``skeleton``'s joints
        (:attr:`skelframe.artifacts.Rig.weights`): colour the mesh by them. No joint-group
        legend then (the colours are the joints').

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        Bad ``size`` or ``views``, coordinates that are not finite, ``weights`` not of shape
        ``(n, j)``; nothing is written then.
    """
    size = _check_size(size)
    v, f = _arrays(mesh, skeleton)
    W = None if weights is None else _check_weights(weights, len(v), skeleton.n_joints)
    frames = view_frames(mesh, views, skeletons=(skeleton,), up=up, head=head)
    vertex_rgb, ambient = None, 0.3
    if W is None:
        groups = joint_groups(skeleton)
        layer = _layer(skeleton, [GROUP_COLOURS[g] for g in groups], _PREVIEW, show_names)
        legend = [g for g in GROUP_COLOURS if g in groups]
    else:
        palette = joint_palette(skeleton)
        bones = np.asarray(skeleton.bones, dtype=np.int64).reshape(-1, 2)
        layer = _Layer(np.asarray(skeleton.joints, dtype=np.float64).reshape(-1, 3), bones,
                       255.0 * palette, _PREVIEW, tuple(skeleton.names) if show_names else (),
                       bone_colours=255.0 * palette[bones[:, 0]])
        legend = []
        vertex_rgb = weight_colours(W, palette)
        ambient = _WEIGHTS_AMBIENT
    sheet = Sheet(frames, np.concatenate([v, layer.joints]), size, title, legend)
    im = _picture(v, f, sheet, [layer], show_names=show_names, vertex_rgb=vertex_rgb,
                  ambient=ambient, legend_marks=[(GROUP_COLOURS[g], _PREVIEW) for g in legend],
                  known=getattr(mesh, "__dict__", None))
    return _save_image(im, path)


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
        ``joints (j, 3)`` each; ``truth`` is drawn first (under ``pred``, with thicker
        strokes) and decides the up and facing directions when its names allow. Each is
        drawn back to front, its far side faded.
    path : str or Path
    views, size, show_names, up, head, max_faces, title
        As in :func:`render_skeleton`.
    labels : (str, str)
        Legend entries of ``pred`` and ``truth``.
    colours : (str, str)
        Colours (``#rrggbb``) of ``pred`` and ``truth``.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        As :func:`render_skeleton`.
    """
    size = _check_size(size)
    v, f = _arrays(mesh, pred, truth)
    frames = view_frames(mesh, views, skeletons=(truth, pred), up=up, head=head)
    layers = [_layer(truth, [colours[1]] * truth.n_joints, _TRUTH, show_names),
              _layer(pred, [colours[0]] * pred.n_joints, _PRED, show_names)]
    sheet = Sheet(frames, np.concatenate([v] + [L.joints for L in layers]), size, title,
                  [str(s) for s in labels])
    im = _picture(v, f, sheet, layers, show_names=show_names,
                  legend_marks=[(colours[0], _PRED), (colours[1], _TRUTH)],
                  known=getattr(mesh, "__dict__", None))
    return _save_image(im, path)


def render_field(mesh: Mesh, values, path, views=("front", "side"), size=(1600, 900),
                 cmap: str = "viridis", skeleton: Skeleton | None = None, up=None, head=None,
                 max_faces: int = 30000, title: str | None = None,
                 label: str | None = None) -> Path:
    """Draw a scalar field on the mesh as colours (optionally with a skeleton) into a PNG.

    Parameters
    ----------
    mesh : Mesh
    values : (n,) float
        One value per vertex of ``mesh``; each face takes the mean of its three vertices.
        Values that are not finite count as the smallest finite one.
    path : str or Path
    views, size, up, head, max_faces, title
        As in :func:`render_skeleton`.
    cmap : str
        A colour map of :data:`COLOURMAPS` (``viridis``, ``plasma``, ``inferno``,
        ``magma``, ``cividis``, ``turbo``, ``coolwarm``, ``gray``, or one of those with
        ``_r``); other matplotlib names work when matplotlib is installed.
    skeleton : Skeleton, optional
        Drawn on top, in dark grey, back to front.
    label : str, optional
        Colour-bar caption (written upwards beside the bar; shortened with an ellipsis
        if longer than the bar).

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        ``values`` is not ``(n,)`` or has no finite value; an unknown ``cmap``; as
        :func:`render_skeleton`.
    """
    size = _check_size(size)
    x = np.asarray(values, dtype=float).reshape(-1)
    if x.shape != (mesh.n_vertices,):
        raise ValueError(f"values must have shape ({mesh.n_vertices},), got {np.shape(values)}")
    finite = np.isfinite(x)
    if not finite.any():
        raise ValueError("values has no finite entry")
    colour_of = _colourmap(cmap)
    v, f = _arrays(mesh, *([skeleton] if skeleton is not None else []))
    lo, hi = float(np.min(x[finite])), float(np.max(x[finite]))
    hi = hi if hi > lo else lo + 1.0
    fx = np.where(finite, x, lo)[f].mean(axis=1) if len(f) else np.zeros(0)
    face_rgb = colour_of(np.clip((fx - lo) / (hi - lo), 0.0, 1.0))
    frames = view_frames(mesh, views, skeletons=(skeleton,) if skeleton is not None else (),
                         up=up, head=head)
    layers = []
    if skeleton is not None:
        layers.append(_layer(skeleton, ["#303030"] * skeleton.n_joints, _FIELD_SKELETON, False))
    sheet = Sheet(frames, np.concatenate([v] + [L.joints for L in layers]), size, title, [],
                  colourbar=(lo, hi, label))
    im = _picture(v, f, sheet, layers, face_rgb=face_rgb, ambient=0.6, cmap=colour_of,
                  known=getattr(mesh, "__dict__", None))
    return _save_image(im, path)
