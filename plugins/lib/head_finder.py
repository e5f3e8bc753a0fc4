"""Find the head, the up direction and the facing of a character from its shape alone.

Array in, array out: ``find_head(vertices, faces)`` returns a :class:`HeadGuess`. Nothing
here looks at the coordinate axes, so the answer turns with the model (up to floating-point
rounding) whatever orientation the file arrives in.

Method, and why (docs/head-auto.md has the measured figures):

1. **A graph that ignores how the model was cut into parts.** Game characters come in tens
   or hundreds of parts (eyes, hair, clothes), so surface geodesics on the mesh's own edges
   are broken. We draw ``n_samples`` points uniformly by area (a fixed seed: the draw uses
   only the face areas and the random stream, never a coordinate, so it is the same draw in
   any orientation) and join each to its ``k`` nearest neighbours; pieces that are still
   apart are bridged at their closest points. Its size does not depend on the mesh's, which
   keeps the whole search near 0.1 s on a 50k-vertex mesh.
2. **Extremities.** The average geodesic distance (AGD, from ``n_landmarks`` farthest-point
   landmarks) is small in the middle of the body and grows towards every protrusion: each
   tip of a limb, tail, neck or ear is a local maximum. Its topological persistence (the
   height of its bump above the saddle where it meets an older one) is the length of the
   protrusion, so it tells a leg from a wrinkle (``min_persistence``).
3. **The plane of bilateral symmetry.** Vertebrates, insects and spiders are mirror
   symmetric; paired limbs sit either side of the plane, the head (and the tail) on it.
   Candidate planes are the three principal planes and the bisector planes of every pair of
   extremities (a posed character keeps its feet mirror images more faithfully than its
   inertia axes); each is refined by reflective ICP and scored by how well the reflected
   samples land on the shape.
4. **The head among the unpaired extremities.** A head is a blob at the end of a neck or a
   snout: the surface within a short geodesic radius of its tip is large, where a tail, a
   fin, a foot or a tentacle is thin. The score of an extremity is that area (as a fraction
   of the whole surface, within ``0.2 x`` the geodesic diameter of the tip), weighted by how
   close the tip lies to the symmetry plane. A head protrudes: it ends a neck (the geodesic
   rings around its tip narrow, ``NECK_RATIO``, before they take in half of the surface) or it
   sticks far out (AGD persistence at least ``BUMP_PERSISTENCE``: a snout, a long neck); an
   unpaired extremity that does neither is a bump of the body (a back, a belly, a plate, a
   tucked pair of feet) and is not a candidate.
5. **Confidence.** The relative margin of the best score over the runner-up, set to 0 when
   the best is not a plausible head: thin (``min_thickness``), off the symmetry plane, on a
   shape with no clear mirror plane, or one of a ring of five or more alike extremities (a
   radial body, whose head is the hub the arms radiate from, not a tip), or when the body has
   three or more pairs of legs (an arthropod: its legs all leave one segment, and its thick
   unpaired end may be the abdomen behind a waist as well as the head). Callers abstain below a threshold
   (:data:`MIN_CONFIDENCE`) rather than rig from a foot.
6. **Up and facing, from the ground contact.** The feet are the pair of mirrored
   extremities geodesically farthest from the head. Up is the direction in the symmetry
   plane in which those feet are the lowest points of the body: of all directions for which
   the lowest sample lies on a foot, the middle one. When a second pair of legs stands on
   the same ground (a quadruped), up is instead the normal of the ground line through both
   pairs. Up points from the feet to the body. The facing is the direction from the body's
   centre to the head, in the ground plane.

The numbers (``min_persistence``, ``min_thickness``, :data:`MIN_CONFIDENCE`,
``BUMP_PERSISTENCE``, ``LEG_LENGTH``) are checked by choosing them on half of the development
meshes and reporting them on the other half; docs/head-auto.md reports both.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from skelframe_plugins.lib.extrema import sos_rank
from skelframe_plugins.lib.persistence import ascent_basins, max_persistence

__all__ = ["HeadGuess", "find_head", "head_on_mirror_plane", "snap_axis", "surface_samples", "mesh_arrays",
           "MIN_CONFIDENCE"]

#: below this confidence a caller should abstain and ask for the head (docs/head-auto.md)
MIN_CONFIDENCE = 0.3
#: an extremity is a protrusion whose AGD persistence exceeds this fraction of the AGD range
MIN_PERSISTENCE = 0.1
#: a head's area within 0.2 geodesic diameters of its tip is at least this share of the surface
MIN_THICKNESS = 0.06
#: geodesic radius of the thickness measure, as a fraction of the geodesic diameter
THICKNESS_RADIUS = 0.2
#: tolerance of "on the symmetry plane" and of "a mirror image", fraction of the largest side
PLANE_TOLERANCE = 0.05
#: a radial body has at least this many extremities alike in thickness (a starfish has 5)
RADIAL_ORDER = 5
#: "alike": thickness within this fraction of the best extremity's
RADIAL_LIKENESS = 0.25
#: thickness of the floor slab that counts as contact, fraction of the largest side
CONTACT_SLAB = 0.01
#: a mirror plane whose robust residual exceeds this (0 perfect, 1 none) does not count
MAX_PLANE_RESIDUAL = 0.3
#: the size of a head, as a fraction of the model's largest side (about an eighth of a
#: human's height, a fifth of a horse's length): where the head's own mirror plane is fitted
HEAD_SIZE = 0.1
#: a neck: the cross-section (radius of gyration of the geodesic ring around the tip) falls
#: to at most this fraction of its widest value nearer the tip (the head is wider than its neck)
NECK_RATIO = 0.8
#: a protrusion shorter than this (AGD persistence, fraction of the AGD range) with no neck is
#: a bump of the body (a back, a belly, a plate), not a head (split-half: docs/head-auto.md)
BUMP_PERSISTENCE = 0.3
#: a leg is a paired extremity at least this fraction as long (persistence) as the longest
#: extremity; three or more pairs of legs on one body segment: an arthropod (split-half)
LEG_LENGTH = 0.5
#: vertebrates have at most two pairs of limbs; arthropods three (insects) or four (spiders)
ARTHROPOD_PAIRS = 3


@dataclass(frozen=True)
class HeadGuess:
    """What :func:`find_head` found.

    Attributes
    ----------
    vertex : int
        A mesh vertex on the head (the one nearest to the tip of the head's protrusion).
    point : (3,) float64
        That vertex's position.
    up : (3,) float64
        Unit up vector (from the feet towards the body), in the mesh's coordinates.
    facing : (3,) float64
        Unit vector from the body towards the head, perpendicular to ``up``.
    confidence : float
        In [0, 1]: the best score's relative margin over the runner-up, 0 when the best is
        not a plausible head.
    candidates : list of dict
        Every extremity with its ``vertex``, ``score`` and features, best first.
    how : str
        One line on how the head was found (or why it is doubtful).
    plane_normal, plane_point : (3,) float64
        The bilateral symmetry plane.
    plane_residual : float
        Robust mean distance of the mirrored shape to itself, 0 (perfect mirror) to 1.
    up_method : str
        ``"two pairs of feet"``, ``"one pair of feet"`` or ``"principal axis"``.
    margin : float
        The best score's relative margin over the runner-up before the plausibility checks
        (equal to ``confidence`` when they pass).
    doubts : tuple of str
        The plausibility checks that failed (empty when none did).
    tip_points : (t, 3) float64
        The tip of every extremity (every protrusion of the body), in the order of
        ``sample_tip``'s indices.
    samples : (N, 3) float64
        The surface samples the analysis ran on.
    sample_tip : (N,) int64
        For each sample, the extremity whose protrusion it lies on: the index in
        ``tip_points`` of the persistent maximum its steepest ascent of the AGD leads to (a
        maximum too short to count merges into the elder one it meets).
    tip_is_head_like : (t,) bool
        Whether each extremity could be a head: unpaired, on the mirror plane and thick
        (``min_thickness``); a limb, a tentacle or a fin is not.
    """

    vertex: int
    point: np.ndarray
    up: np.ndarray
    facing: np.ndarray
    confidence: float
    candidates: list = field(default_factory=list)
    how: str = ""
    plane_normal: np.ndarray | None = None
    plane_point: np.ndarray | None = None
    plane_residual: float = 1.0
    up_method: str = ""
    margin: float = 0.0
    doubts: tuple = ()
    tip_points: np.ndarray | None = None
    samples: np.ndarray | None = None
    sample_tip: np.ndarray | None = None
    tip_is_head_like: np.ndarray | None = None

    def confident(self, threshold: float = MIN_CONFIDENCE) -> bool:
        """Whether ``confidence`` reaches ``threshold``."""
        return self.confidence >= threshold

    def record(self) -> dict:
        """JSON-ready summary (for ``skeleton.json``)."""
        return {
            "method": "auto",
            "vertex": int(self.vertex),
            "point": [float(x) for x in self.point],
            "confidence": round(float(self.confidence), 4),
            "how": self.how,
            "up": [round(float(x), 6) for x in self.up],
            "up_axis": snap_axis(self.up),
            "up_method": self.up_method,
            "facing": [round(float(x), 6) for x in self.facing],
            "symmetry_plane": {"normal": [round(float(x), 6) for x in self.plane_normal],
                               "residual": round(float(self.plane_residual), 4)},
            "candidates": [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in c.items()}
                           for c in self.candidates[:6]],
        }


def snap_axis(v) -> str:
    """The signed coordinate axis nearest to ``v``: one of ``+X -X +Y -Y +Z -Z``."""
    v = np.asarray(v, dtype=np.float64).reshape(3)
    i = int(np.argmax(np.abs(v)))
    return ("+" if v[i] >= 0 else "-") + "XYZ"[i]


# --------------------------------------------------------------------------- sampling

def mesh_arrays(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """``vertices`` as ``(n, 3)`` float64 and ``faces`` as ``(m, 3)`` int64, ``m > 0``.

    Raises
    ------
    ValueError
        Wrong shapes, or no faces.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise ValueError(f"faces must have shape (m, 3) with m > 0, got {F.shape}")
    return V, F.astype(np.int64, copy=False)


def surface_samples(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int):
    """``n`` points uniform by area, and the total area.

    Only face areas and the random stream decide which face and which barycentric point is
    drawn, so a rotated mesh gets the rotated samples.
    """
    a = vertices[faces[:, 1]] - vertices[faces[:, 0]]
    b = vertices[faces[:, 2]] - vertices[faces[:, 0]]
    with np.errstate(over="ignore", invalid="ignore"):     # huge coordinates: checked below
        area = 0.5 * np.linalg.norm(np.cross(a, b), axis=1)
        total = float(area.sum())
    if not (total > 0 and np.isfinite(total)):
        raise ValueError("the mesh has no area, or an area beyond floating point")
    rng = np.random.default_rng(seed)
    cum = np.cumsum(area)
    cum /= cum[-1]
    fi = np.minimum(np.searchsorted(cum, rng.random(n), side="right"), len(faces) - 1)
    r1 = np.sqrt(rng.random(n))
    r2 = rng.random(n)
    f = faces[fi]
    return (vertices[f[:, 0]] * (1 - r1)[:, None] + vertices[f[:, 1]] * (r1 * (1 - r2))[:, None]
            + vertices[f[:, 2]] * (r1 * r2)[:, None]), total


def _knn_graph(P: np.ndarray, tree: cKDTree, k: int) -> sp.csr_matrix:
    """Symmetric k-nearest-neighbour graph of ``P`` with Euclidean weights, made connected by
    joining every smaller piece to its closest point on another piece (the eyes to the head,
    a sleeve to its arm)."""
    n = len(P)
    d, j = tree.query(P, k + 1)
    rows = np.repeat(np.arange(n), k)
    w = np.maximum(d[:, 1:].ravel(), 1e-300)     # coincident samples: keep the edge
    G = sp.csr_matrix((w, (rows, j[:, 1:].ravel())), shape=(n, n))
    G = G.maximum(G.T)
    for _ in range(n):
        nc, lab = connected_components(G, directed=False)
        if nc == 1:
            break
        big = int(np.argmax(np.bincount(lab)))
        r, c, ww = [], [], []
        for comp in range(nc):
            if comp == big:
                continue
            inside = np.flatnonzero(lab == comp)
            outside = np.flatnonzero(lab != comp)
            dd, jj = cKDTree(P[outside]).query(P[inside])
            i = int(np.argmin(dd))
            r.append(inside[i])
            c.append(outside[jj[i]])
            ww.append(max(float(dd[i]), 1e-300))
        A = sp.csr_matrix((ww, (r, c)), shape=(n, n))
        G = G.maximum(A).maximum(A.T)
    return G.tocsr()


# --------------------------------------------------------------------------- symmetry

def _reflect(X, normal, point):
    return X - 2.0 * ((X - point) @ normal)[:, None] * normal


def _symmetry_plane(P, tree, tips, scale, n_sub=600, iterations=8):
    """Best mirror plane ``(residual, normal, point)`` (module docstring, step 3)."""
    sub = P[np.linspace(0, len(P) - 1, min(n_sub, len(P))).astype(np.int64)]
    c0 = P.mean(axis=0)
    _, U = np.linalg.eigh((P - c0).T @ (P - c0))
    cands = [(U[:, i].copy(), c0) for i in range(3)]
    for a in range(len(tips)):
        for b in range(a + 1, len(tips)):
            d = P[tips[a]] - P[tips[b]]
            nd = float(np.linalg.norm(d))
            if nd > 1e-9 * scale:
                cands.append((d / nd, 0.5 * (P[tips[a]] + P[tips[b]])))
    tau = PLANE_TOLERANCE * scale

    def residual(n, c):
        dd, _ = tree.query(_reflect(sub, n, c))
        return float(np.mean(np.minimum(dd, tau)) / tau)

    scores = np.array([residual(n, c) for n, c in cands])
    best = (np.inf, cands[0][0], cands[0][1])
    for i in np.lexsort((np.arange(len(scores)), scores))[:5]:
        n, c = _refine_plane(sub, P, tree, *cands[i], tau, iterations)
        s = residual(n, c)
        if s < best[0]:
            best = (s, n, c)
    return best


def _refine_plane(sub, P, tree, n, c, tau, iterations):
    """Reflective ICP: the plane ``(normal, point)`` that maps the points ``sub`` (q, 3) onto
    the cloud ``P`` (k-d tree ``tree``), pairs farther than ``tau`` ignored."""
    for _ in range(iterations):
        dd, j = tree.query(_reflect(sub, n, c))
        ok = dd < tau
        if ok.sum() < 10:
            break
        p, q = sub[ok], P[j[ok]]
        dv = p - q
        # the mirror's normal is the direction the matched pairs differ along
        _, W = np.linalg.eigh(dv.T @ dv)
        nn = W[:, -1]
        n = nn if nn @ n >= 0 else -nn
        c = 0.5 * (p + q).mean(axis=0)
    return n, c


# --------------------------------------------------------------------------- up

def _unit(v):
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def _up_from_feet(P, dist_tips, tips, pairs, head_i, normal, centre, scale, n_dirs=360):
    """Up vector and how it was found (module docstring, step 6).

    ``pairs``: mirrored extremities as index pairs into ``tips``. Candidate up directions
    ``u`` sweep the symmetry plane; for each, the lowest sample (least ``P @ u``) is on the
    feet of a pair or not; of those that are, the one with the most samples in a thin slab
    above the floor wins (the feet stand flat). Without feet: the principal axis of the body
    in the plane, towards the head.
    """
    head = P[tips[head_i]]
    # the sweep starts from the body-to-head direction, so it turns with the model
    e1 = _unit((head - centre) - ((head - centre) @ normal) * normal)
    if not np.linalg.norm(e1) > 0.5:
        e1 = _unit(np.cross(normal, [1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.cross(normal, [0.0, 1.0, 0.0]))
    e2 = np.cross(normal, e1)
    pairs = sorted(pairs, key=lambda ij: (-(dist_tips[head_i][tips[ij[0]]] + dist_tips[head_i][tips[ij[1]]]), ij))
    th = np.arange(n_dirs) * (2 * np.pi / n_dirs)
    U = np.outer(np.cos(th), e1) + np.outer(np.sin(th), e2)     # candidate up directions
    low = np.argmin(P @ U.T, axis=0)                             # the lowest sample for each
    foot_r = PLANE_TOLERANCE * scale
    owner = np.full(n_dirs, -1)
    for k in range(len(pairs) - 1, -1, -1):     # the pair farthest from the head wins ties
        i, j = pairs[k]
        foot = (dist_tips[i] < foot_r) | (dist_tips[j] < foot_r)
        owner[foot[low]] = k
    if (owner >= 0).any():
        # of the directions whose lowest point is a foot, the one in which the most of the
        # body touches the floor: soles and hooves are flat, so standing is where the contact
        # is largest (a biped's run of foot-lowest directions is lopsided, toes stick out
        # further forward than heels do backwards, so its middle would lean forward)
        H = P @ U.T
        contact = (H - H[low, np.arange(n_dirs)] < CONTACT_SLAB * scale).sum(axis=0).astype(np.float64)
        w = 5
        sm = np.convolve(np.r_[contact[-w:], contact, contact[:w]], np.ones(2 * w + 1), "valid")
        sm = np.where(owner >= 0, sm, -1.0)
        t = int(np.argmax(sm))
        how = "two pairs of feet" if len({owner[(t + d) % n_dirs] for d in range(-w, w + 1)} - {-1}) > 1 else "one pair of feet"
        return U[t].copy(), how
    X = P - centre
    X = X - np.outer(X @ normal, normal)
    _, W = np.linalg.eigh(X.T @ X)
    up = W[:, -1]
    return (up if (head - centre) @ up >= 0 else -up), "principal axis"


# --------------------------------------------------------------------------- neck

def _neck_ratio(P, d, diameter, n_bins=40, reach=0.6):
    """How much the cross-section narrows between a tip's blob and the body: the least ratio
    of the geodesic ring's radius of gyration to the widest ring nearer the tip (1: never
    narrows). Rings of width ``diameter / n_bins`` (each twice as wide, overlapping, which
    smooths them) out to ``reach`` geodesic diameters, and only while the region inside the
    ring holds less than half of the surface (a head is smaller than the rest of the body;
    beyond that the ring is in the body, not on the neck)."""
    w = diameter / n_bins
    N = len(P)
    widest, ratio = 0.0, 1.0
    for k in range(int(reach * n_bins)):
        r = (k + 1) * w
        if np.count_nonzero(d < r) >= 0.5 * N:
            break
        sel = (d >= r - w) & (d < r + w)
        if np.count_nonzero(sel) < 3:
            continue
        X = P[sel]
        g = float(np.sqrt(((X - X.mean(axis=0)) ** 2).sum(axis=1).mean()))
        widest = max(widest, g)
        if widest > 0:
            ratio = min(ratio, g / widest)
    return ratio


def _choose(thick, pers, off, paired, leg, neck, residual, tol, *, min_thickness=MIN_THICKNESS,
            bump_persistence=BUMP_PERSISTENCE, leg_length=LEG_LENGTH, neck_ratio=NECK_RATIO,
            tiebreak=None):
    """The head among the extremities (module docstring, steps 4 and 5).

    ``thick``, ``pers``, ``off`` (distance to the plane, in the units of ``tol``), ``paired``
    (bool), ``leg`` (for a paired tip, its pair's shorter persistence relative to the longest
    extremity's; else 0) and ``neck`` (:func:`_neck_ratio`), one entry per extremity.
    Returns ``(order, score, margin, doubts)``: the extremities best first, their scores, the
    best score's relative margin over the runner-up, and the failed plausibility checks.
    """
    thick = np.asarray(thick, dtype=np.float64)
    pers = np.asarray(pers, dtype=np.float64)
    off = np.asarray(off, dtype=np.float64)
    paired = np.asarray(paired, dtype=bool)
    necked = np.asarray(neck, dtype=np.float64) <= neck_ratio
    score = thick * np.exp(-(off / tol) ** 2)
    score[paired] = 0.0                       # a paired limb is never the head
    # a head protrudes: at the end of a neck, or far out (a snout, a long neck). A short
    # protrusion that does not narrow is a bump of the body (a back, a belly, a plate)
    bump = ~paired & ~necked & (pers < bump_persistence)
    score[bump] = 0.0
    tb = np.arange(len(score)) if tiebreak is None else np.asarray(tiebreak)
    order = np.lexsort((tb, -score))
    best = int(order[0])
    second = float(score[order[1]]) if len(order) > 1 else 0.0
    margin = (float(score[best]) - second) / float(score[best]) if score[best] > 0 else 0.0
    doubts = []
    if residual > MAX_PLANE_RESIDUAL:
        doubts.append(f"no clear mirror plane (residual {residual:.2f})")
    if score[best] <= 0:
        doubts.append("no extremity protrudes like a head (every unpaired one is a bump of the body)")
    if thick[best] < min_thickness:
        doubts.append(f"the best extremity is thin ({thick[best]:.3f} of the surface near its tip)")
    if off[best] >= tol:
        doubts.append("the best extremity is off the symmetry plane")
    # a ring of five or more alike extremities is a radial body (a starfish, an octopus):
    # its head is the hub the arms radiate from, not the tip of one of them
    alike = np.abs(thick - thick[best]) <= RADIAL_LIKENESS * thick[best]
    if int(alike.sum()) >= RADIAL_ORDER:
        doubts.append(f"radial body ({int(alike.sum())} alike extremities): the head is its hub")
    # three or more pairs of legs: an arthropod, whose legs all leave one segment; its thick
    # unpaired end may be the abdomen (a spider's, behind its waist) as well as the head
    n_legs = int(np.count_nonzero(paired & (np.asarray(leg, dtype=np.float64) >= leg_length))) // 2
    if n_legs >= ARTHROPOD_PAIRS:
        doubts.append(f"{n_legs} pairs of legs: the thick end may be an abdomen, not the head")
    return order, score, margin, doubts


# --------------------------------------------------------------------------- main

def find_head(vertices, faces, *, n_samples: int = 3000, n_landmarks: int = 32, k: int = 8,
              seed: int = 0, min_persistence: float = MIN_PERSISTENCE,
              min_thickness: float = MIN_THICKNESS) -> HeadGuess:
    """Head vertex, up and facing of a character, from its shape alone.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    n_samples : int
        Surface samples the analysis runs on (its cost depends on this, not on ``n``).
    n_landmarks : int
        Farthest-point landmarks of the average geodesic distance.
    k : int
        Neighbours per sample in the geodesic graph.
    seed : int
        Seed of the area-uniform sampling (the result is deterministic for a seed).
    min_persistence : float
        Shortest protrusion counted as an extremity, as a fraction of the AGD range.
    min_thickness : float
        Least share of the surface within ``0.2`` geodesic diameters of a head's tip.

    Returns
    -------
    HeadGuess

    Raises
    ------
    ValueError
        Wrong shapes, no faces or no area.
    """
    V, F = mesh_arrays(vertices, faces)
    scale = float(np.max(V.max(axis=0) - V.min(axis=0)))
    P, _ = surface_samples(V, F, int(n_samples), int(seed))
    N = len(P)
    tree = cKDTree(P)
    G = _knn_graph(P, tree, int(k))

    # landmarks by geodesic farthest-point sampling, from the sample farthest from the centroid
    centre = P.mean(axis=0)
    s = int(np.argmax(np.linalg.norm(P - centre, axis=1)))
    dmin = np.full(N, np.inf)
    rows = []
    for _ in range(int(n_landmarks)):
        d = dijkstra(G, directed=False, indices=s)
        rows.append(d)
        dmin = np.minimum(dmin, d)
        s = int(np.argmax(dmin))
    D = np.array(rows)
    agd = D.mean(axis=0)
    diameter = float(D.max())
    span = float(agd.max() - agd.min()) or 1.0

    rank = sos_rank(agd)
    maxs, pers, elder, _ = max_persistence(G, agd, rank)
    rel = np.where(np.isfinite(pers), pers / span, 1.0)
    keep = rel >= float(min_persistence)
    tips, tip_pers = maxs[keep], rel[keep]
    sample_tip = _protrusion_of(ascent_basins(G, rank), maxs, elder, keep)
    dist_tips = dijkstra(G, directed=False, indices=tips)       # (t, N)

    residual, normal, ppoint = _symmetry_plane(P, tree, tips, scale)
    tol = PLANE_TOLERANCE * scale
    off = np.abs((P[tips] - ppoint) @ normal)
    mirrors = _reflect(P[tips], normal, ppoint)
    # mutual mirror partners among the extremities: the paired limbs. A tip whose mirror
    # image is nearest to itself lies on the plane; one whose mirror image is nearest to
    # another tip, and that tip's to it, is half of a pair (no length scale involved)
    near = np.array([int(np.argmin(np.linalg.norm(P[tips] - m, axis=1))) for m in mirrors])
    pairs = sorted({(min(i, int(j)), max(i, int(j))) for i, j in enumerate(near) if j != i and near[j] == i})
    paired = {i for ij in pairs for i in ij}
    thick = (dist_tips < THICKNESS_RADIUS * diameter).sum(axis=1) / N
    paired_mask = np.zeros(len(tips), dtype=bool)
    paired_mask[list(paired)] = True
    longest = float(tip_pers.max()) or 1.0
    leg = np.zeros(len(tips))
    for i, j in pairs:
        leg[i] = leg[j] = min(tip_pers[i], tip_pers[j]) / longest
    neck = np.ones(len(tips))
    for i in range(len(tips)):
        if not paired_mask[i]:
            neck[i] = _neck_ratio(P, dist_tips[i], diameter)
    order, score, margin, doubts = _choose(thick, tip_pers, off, paired_mask, leg, neck, residual, tol,
                                           min_thickness=min_thickness, tiebreak=tips)
    best = int(order[0])
    second = float(score[order[1]]) if len(order) > 1 else 0.0
    confidence = 0.0 if doubts else float(np.clip(margin, 0.0, 1.0))

    # the mesh vertex nearest to the head tip (ties: lowest id)
    head_p = P[tips[best]]
    vd = np.linalg.norm(V - head_p, axis=1)
    vertex = int(np.flatnonzero(vd == vd.min())[0])

    up, up_method = _up_from_feet(P, dist_tips, tips, pairs, best, normal, centre, scale)
    up = _unit(up)
    fac = head_p - centre
    fac = fac - (fac @ up) * up
    fac = fac - (fac @ normal) * normal
    if np.linalg.norm(fac) < 1e-12 * scale:
        fac = np.cross(up, normal)
    facing = _unit(fac)

    cands = []
    for i in order:
        vd_i = np.linalg.norm(V - P[tips[i]], axis=1)
        cands.append({"vertex": int(np.argmin(vd_i)), "score": float(score[i]),
                      "thickness": float(thick[i]), "persistence": float(tip_pers[i]),
                      "plane_distance": float(off[i] / scale), "paired": bool(i in paired),
                      "leg": float(leg[i]), "neck": float(neck[i])})
    kind = "two pairs of feet" if up_method == "two pairs of feet" else up_method
    how = (f"the thickest unpaired extremity of {len(tips)} (on the mirror plane, "
           f"{thick[best]:.2f} of the surface near its tip; runner-up {second:.2f}); up from {kind}")
    if doubts:
        how += "; doubtful: " + "; ".join(doubts)
    return HeadGuess(vertex=vertex, point=V[vertex].copy(), up=up, facing=facing,
                     confidence=confidence, candidates=cands, how=how, plane_normal=normal,
                     plane_point=ppoint, plane_residual=float(residual), up_method=up_method,
                     margin=float(np.clip(margin, 0.0, 1.0)), doubts=tuple(doubts),
                     tip_points=P[tips].copy(), samples=P, sample_tip=sample_tip,
                     tip_is_head_like=(~paired_mask) & (off <= tol) & (thick >= float(min_thickness)))


def _protrusion_of(basin: np.ndarray, maxs: np.ndarray, elder: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Which kept maximum's protrusion each sample lies on.

    Parameters
    ----------
    basin : (N,) int64
        The maximum steepest ascent reaches from each sample (:func:`ascent_basins`).
    maxs : (a,) int64
        Every maximum, as :func:`max_persistence` orders them.
    elder : (a,) int64
        The maximum each one merges into (-1: a component's highest, always kept).
    keep : (a,) bool
        The maxima kept as extremities.

    Returns
    -------
    (N,) int64
        Index among the kept maxima (``maxs[keep]``, in that order).
    """
    where = {int(m): i for i, m in enumerate(maxs)}
    kept_index = np.cumsum(keep) - 1
    owner = np.empty(len(maxs), dtype=np.int64)
    for i in range(len(maxs)):
        j = i
        while not keep[j]:          # a short bump: its protrusion is the one it merges into
            j = where[int(elder[j])]
        owner[i] = kept_index[j]
    return owner[np.array([where[int(b)] for b in basin], dtype=np.int64)] if len(basin) else basin


def head_on_mirror_plane(vertices, faces, edge_graph, head: int, *, n_samples: int = 3000,
                         seed: int = 0, to_tip: bool = False) -> tuple[int, dict]:
    """Move a head click onto the body's mirror plane, near where it was.

    The skeleton is built from the head click outward, and its symmetry axis (the paper's
    section 3.2) needs the harmonic field to be symmetric: a click a few percent beside the
    plane of the face makes the two arms, or the two legs, unlike, and the template is lost.
    A click is a choice of *the head*, not of a point on it, so it is moved to the nearest
    vertex that lies on the mirror plane (:func:`find_head`'s reflective fit). It stays as
    given when the shape has no clear mirror plane (residual above ``MAX_PLANE_RESIDUAL``: a
    radial creature, an asymmetric pose), when it already lies on the plane, or when it is
    farther from the plane than a head is wide (``PLANE_TOLERANCE`` of the model's size on
    either side would be the head's own half-width at most; beyond it the click is on a limb).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    edge_graph : (n, n) scipy.sparse matrix
        Edge lengths (``Mesh.edge_graph``): the search stays on the click's own part.
    head : int
        The vertex clicked.
    n_samples, seed : int
        As for :func:`find_head`.
    to_tip : bool
        First move the click to the tip of the head's protrusion (:func:`_to_head_tip`), so
        that every click on one head gives one vertex.

    Returns
    -------
    vertex : int
        The head vertex to use (``head`` itself when it stays).
    info : dict
        ``given``, ``used``, ``moved`` (distance in fractions of the largest side),
        ``plane_residual``, ``why`` (a short reason). JSON-ready.
    """
    from scipy.sparse.csgraph import dijkstra

    V = np.asarray(vertices, dtype=np.float64)
    head = int(head)
    scale = float(np.max(V.max(axis=0) - V.min(axis=0))) or 1.0
    g = find_head(V, faces, n_samples=n_samples, seed=seed)
    info = {"given": head, "used": head, "moved": 0.0, "plane_residual": round(float(g.plane_residual), 4)}
    if g.plane_normal is None or g.plane_residual > MAX_PLANE_RESIDUAL:
        info["why"] = "no clear mirror plane"
        return head, info
    normal, point = g.plane_normal, g.plane_point
    if to_tip:
        head = _to_head_tip(V, edge_graph, head, g, info)
    # the head's own mirror plane: the body's, refitted on the head (a body plane fitted over
    # the whole character tilts by a degree or two, which is several percent at the head of a
    # tall figure, and a turned head has a plane of its own). The head is about a tenth of a
    # body's size (an eighth of a human's height, a fifth of a horse's length)
    # (a ball in space, not along the surface: the head of a many-part character is several
    # pieces, each of them alone lopsided)
    # centred on the click's foot on the body's plane, so that the ball holds both sides alike
    foot = V[head] - float((V[head] - point) @ normal) * normal
    local = np.nonzero(np.linalg.norm(V - foot, axis=1) <= HEAD_SIZE * scale)[0]
    if len(local) >= 10:                    # what the fit needs to match (_refine_plane)
        from scipy.spatial import cKDTree

        H = V[local]
        normal, point = _refine_plane(H, H, cKDTree(H), normal, point, 0.25 * HEAD_SIZE * scale, 8)
    s = (V - point) @ normal                                  # signed distance to the plane
    off = abs(float(s[head]))
    moved = round(float(np.linalg.norm(V[head] - V[info["given"]])) / scale, 6)
    if off > PLANE_TOLERANCE * scale:
        info.update(moved=moved, why=info.get("why", "the click is farther from the mirror plane than a head is wide"))
        return head, info
    # the vertices within twice the click's distance from the plane, along the surface: the
    # path to the click's mirror image crosses the plane inside that ball
    d = dijkstra(edge_graph, directed=False, indices=head, limit=2.0 * off + 1e-12 * scale)
    ring = edge_graph[head].indices
    region = np.union1d(np.nonzero(np.isfinite(d))[0], ring)
    edge = float(np.mean(edge_graph[head].data)) if len(ring) else 0.0
    # on the plane: the vertices of the region nearest to it, within a tenth of an edge (the
    # plane is a fit, the mesh's midline a row of vertices); of those, the nearest to the
    # click (ties: the lowest id)
    a = np.abs(s[region])
    slack = float(a.min()) + 0.1 * edge
    if off <= slack:
        info.update(moved=moved, why=info.get("why", "on the mirror plane"))
        return head, info
    on = region[a <= slack]
    dist = np.linalg.norm(V[on] - V[head], axis=1)
    used = int(on[np.flatnonzero(dist == dist.min())[0]])
    info.update(used=used, moved=round(float(np.linalg.norm(V[used] - V[info["given"]])) / scale, 6),
                why=("moved to the tip of the head, then onto the mirror plane" if "why" in info
                     else "moved onto the mirror plane"))
    return used, info


def _to_head_tip(V, edge_graph, head: int, g: HeadGuess, info: dict) -> int:
    """The click moved to the tip of the protrusion it lies on, when that could be a head.

    A click anywhere on a head (the crown, the forehead, the snout) ascends the average
    geodesic distance to the same extremity, the tip of the head's protrusion, so every click
    on one head gives the same vertex, hence the same skeleton. It stays where it is when the
    extremity could not be a head (paired, off the mirror plane or thin: the click is on a
    limb or a tentacle), and when the tip lies farther from the mirror plane than an edge at
    the click (an ornament). The vertex is the one of the click's own part nearest to the tip.
    """
    from scipy.sparse.csgraph import connected_components

    i = int(np.argmin(np.linalg.norm(g.samples - V[head], axis=1)))
    t = int(g.sample_tip[i])
    if not g.tip_is_head_like[t]:
        return head
    # a head is mirror symmetric, so the tip of a head lies on the mirror plane, within the
    # mesh's resolution there (an edge at the click); a tip off it is the end of a horn, a
    # crest or a lock of hair that makes the protrusion lopsided, and the click stays
    ring = edge_graph[head]
    edge = float(np.mean(ring.data)) if ring.nnz else 0.0
    if abs(float((g.tip_points[t] - g.plane_point) @ g.plane_normal)) > edge:
        return head
    _, label = connected_components(edge_graph, directed=False)
    own = np.flatnonzero(label == label[head])
    d = np.linalg.norm(V[own] - g.tip_points[t], axis=1)
    tip = int(own[np.flatnonzero(d == d.min())[0]])
    if tip != head:
        info.update(used=tip, why="moved to the tip of the head")
    return tip
