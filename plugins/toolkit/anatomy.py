"""What the anatomy templates share: girdles, the body's frame, limbs and centre lines.

Section 4.1 of the paper: walking the symmetry axis from the head, the last branching node
is the pelvis ``B`` and the one before it the shoulders ``E``. The body's own frame follows
from them (spine direction, the side the limbs hang to, left and right), and every template
places joints along *centre lines*: contour centres sampled densely along a path of arcs,
each sample remembering its arc and level so that it can be pushed toward the surface
(the spine lies against the back, not in the middle of the trunk).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skelframe_plugins.toolkit.body_graph import BodyGraph, arc_end_level
from skelframe_plugins.lib.contours import arc_centres, contour_segments

__all__ = ["Line", "sample_path", "limb_line", "Girdle", "find_girdles", "detection_evidence",
           "BodyFrame", "body_frame", "toward_surface", "bend_fraction", "narrowest_fraction",
           "SkeletonBuilder"]


@dataclass
class Line:
    """A centre line: contour centres along a path of arcs, each sample knowing its arc and level.

    Made by :func:`sample_path` (or :func:`limb_line`); the parameters are also its attributes.

    Parameters
    ----------
    points : (q, 3) float64
        The samples, in order along the line.
    length : (q,) float64
        Cumulative length along ``points``, from 0 at the first sample.
    arcs : list of (int, int), length q
        The arc ``(a, b)`` of the body graph each sample lies on (``a`` nearer the start).
    levels : list of float, length q
        The field value each sample was cut at (for a node position or a virtual node: the
        arc's level at that node).
    widths : (q,) float64 or None, optional
        The length of each sample's contour (the limb's girth there), NaN at node positions
        and virtual nodes; None when unknown.
    """

    points: np.ndarray
    length: np.ndarray
    arcs: list
    levels: list
    widths: np.ndarray | None = None   # (q,) contour lengths, NaN at node positions

    @property
    def total(self) -> float:
        """The line's length, ``length[-1]`` as a float (0.0 for a line without samples)."""
        return float(self.length[-1]) if len(self.length) else 0.0

    def index_at(self, frac: float) -> int:
        """The index of the sample nearest to the fraction ``frac`` of the length.

        Parameters
        ----------
        frac : float
            Fraction of :attr:`total` from the start (0: the first sample, 1: the last).

        Returns
        -------
        int
            The index ``i`` whose ``length[i]`` is nearest to ``frac * total`` (the first one
            on a tie); 0 for a line of zero length.
        """
        if self.total <= 0:
            return 0
        return int(np.argmin(np.abs(self.length - frac * self.total)))

    def at(self, frac: float) -> np.ndarray:
        """The point at the fraction ``frac`` of the length, interpolated linearly.

        Parameters
        ----------
        frac : float
            Fraction of :attr:`total` from the start, clipped to [0, 1].

        Returns
        -------
        (3,) float64
            A new array (the first sample for a line of zero length).
        """
        if self.total <= 0:
            return self.points[0].copy()
        s = np.clip(frac, 0, 1) * self.total
        return np.array([np.interp(s, self.length, self.points[:, k]) for k in range(3)])


def sample_path(body: BodyGraph, path: list, per_arc: int = 32, start_virtual: bool = True) -> Line:
    """Contour centres along a path of nodes, from ``path[0]`` to ``path[-1]``.

    The first point is ``path[0]``'s virtual node toward ``path[1]`` (or its position), the last
    is ``path[-1]``'s position (its vertex for a leaf); the line passes through the virtual
    node of each node in between, on the arc it arrives by.

    Parameters
    ----------
    body : BodyGraph
        From :func:`skelframe_plugins.toolkit.body_graph.analyse_graph`.
    path : list of int
        At least two nodes, each joined to the next by an arc (for example
        ``body.farthest_leaf_path(u, w)`` or a stretch of ``body.axis``).
    per_arc : int, optional
        Levels sampled strictly inside each arc, evenly in f (an empty contour is skipped).
    start_virtual : bool, optional
        Start at ``path[0]``'s virtual node toward ``path[1]`` (default) rather than at
        ``path[0]``'s position.

    Returns
    -------
    Line
        ``points (q, 3) float64`` with their arcs, levels and contour widths.

    Raises
    ------
    KeyError
        Two consecutive nodes of ``path`` are not joined by an arc of ``body.G``.
    """
    pts, arcs, levels, widths = [], [], [], []
    for i, (a, b) in enumerate(zip(path[:-1], path[1:])):
        e = body.arc(a, b)
        fa, fb = arc_end_level(e, a), arc_end_level(e, b)
        if i == 0:
            p0 = body.virtual.get((a, b), body.pos[a]) if start_virtual else body.pos[a]
            pts.append(np.asarray(p0, float))
            arcs.append((a, b))
            levels.append(fa)
            widths.append(np.nan)
        ts = np.linspace(fa, fb, per_arc + 2)[1:-1]
        cs, ls = arc_centres(body.mesh, body.values, e, ts)
        for t, c, w in zip(ts, cs, ls):
            if not np.isnan(c[0]):
                pts.append(c)
                arcs.append((a, b))
                levels.append(float(t))
                widths.append(float(w))
        end = body.virtual.get((b, a)) if i < len(path) - 2 else None
        pend = end if end is not None else body.pos[b]
        pts.append(np.asarray(pend, float))
        arcs.append((a, b))
        levels.append(fb)
        widths.append(np.nan)
    P = np.array(pts)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1) if len(P) > 1 else np.zeros(0)
    L = np.concatenate([[0.0], np.cumsum(seg)])
    return Line(P, L, arcs, levels, np.array(widths))


def toward_surface(body: BodyGraph, line: Line, i: int, direction: np.ndarray, amount: float) -> np.ndarray:
    """Sample ``i`` of ``line`` moved toward the surface along ``direction``.

    The target is the point of that sample's contour furthest along ``direction`` (the back,
    for the spine); ``amount`` 0 keeps the centre, 1 reaches the surface. The joint moves
    along ``direction`` only, so it stays in the body's mid-plane.

    Parameters
    ----------
    body : BodyGraph
        The body graph ``line`` was sampled on.
    line : Line
        A centre line from :func:`sample_path` or :func:`limb_line`.
    i : int
        Index of the sample to move (``line.index_at(frac)`` for a fraction of its length).
    direction : (3,) float64
        Where to move, any length (``frame.up`` for the back); a zero vector moves nothing.
    amount : float
        Fraction of the way from the centre to the surface.

    Returns
    -------
    (3,) float64
        The moved point, a new array (the sample itself when its contour is empty).

    Raises
    ------
    IndexError
        ``i`` is not an index of ``line``.
    KeyError
        The sample's arc is not in ``body`` (``line`` was sampled on another body graph).
    """
    p = line.points[i]
    a, b = line.arcs[i]
    e = body.arc(a, b)
    p0, p1 = contour_segments(body.mesh.vertices, body.mesh.faces, body.values, e["tris"], e["span"],
                              line.levels[i])
    if len(p0) == 0:
        return p.copy()
    q = np.concatenate([p0, p1])
    d = direction / (np.linalg.norm(direction) + 1e-300)
    top = q[int(np.argmax(q @ d))]
    # move along the direction only, so the joint stays in the body's mid-plane
    return p + amount * float((top - p) @ d) * d


def narrowest_fraction(line: Line, lo: float, hi: float, default: float) -> float:
    """The fraction of the length in ``[lo, hi]`` where the contour is shortest (a neck, a wrist).

    Parameters
    ----------
    line : Line
        A centre line with contour ``widths`` (from :func:`sample_path`).
    lo, hi : float
        The range of fractions of ``line.total`` to search, ends included.
    default : float
        What to return when there is nothing to measure.

    Returns
    -------
    float
        ``length[i] / total`` of the sample with the shortest contour in the range (the
        first one on a tie); ``default`` when the line has no widths, zero length, or no
        measured sample in the range.
    """
    if line.widths is None or line.total <= 0:
        return default
    fr = line.length / line.total
    ok = (fr >= lo) & (fr <= hi) & np.isfinite(line.widths)
    if not ok.any():
        return default
    i = np.flatnonzero(ok)[int(np.argmin(line.widths[ok]))]
    return float(fr[i])


def bend_fraction(line: Line, lo: float, hi: float, default: float, min_angle_deg: float = 12.0) -> float:
    """The fraction of the length in ``[lo, hi]`` where the line bends most (an elbow, a knee).

    The bend at a sample is the angle between the chords to the samples a window before and
    after it (a tenth of the samples, at least 2).

    Parameters
    ----------
    line : Line
        A centre line (from :func:`sample_path` or :func:`limb_line`).
    lo, hi : float
        The range of fractions of ``line.total`` to search, ends included.
    default : float
        What to return when the line is nearly straight there.
    min_angle_deg : float, optional
        The smallest bend, in degrees, that counts.

    Returns
    -------
    float
        ``length[i] / total`` of the sharpest bend in the range (the first one on a tie);
        ``default`` when no bend reaches ``min_angle_deg``, the line has fewer than 7
        samples or zero length.
    """
    P, L = line.points, line.length
    if len(P) < 7 or line.total <= 0:
        return default
    w = max(2, len(P) // 10)
    best, best_f = 0.0, default
    for i in range(w, len(P) - w):
        f = L[i] / line.total
        if not lo <= f <= hi:
            continue
        u = P[i] - P[i - w]
        v = P[i + w] - P[i]
        nu, nv = np.linalg.norm(u), np.linalg.norm(v)
        if nu == 0 or nv == 0:
            continue
        ang = np.degrees(np.arccos(np.clip(u @ v / (nu * nv), -1, 1)))
        if ang > best:
            best, best_f = ang, f
    return best_f if best >= min_angle_deg else default


@dataclass
class Girdle:
    """A branching node of the axis with its pair of limbs (shoulders or pelvis).

    Made by :func:`find_girdles`; the parameters are also its attributes.

    Parameters
    ----------
    node : int
        The axis node the limbs branch from.
    limbs : list of int, length 2
        The two neighbour nodes starting the paired limbs, sorted
        (``limb_line(body, node, limbs[k])`` is limb ``k``'s centre line).
    extra : list of int
        The node's other off-axis neighbours (a tail, ears ...), sorted.
    """

    node: object
    limbs: list            # the two neighbour nodes starting the paired limbs
    extra: list            # other off-axis neighbours (a tail, ears ...)


def _pair_of_three(body: BodyGraph, u, members) -> list:
    """The mirror pair among three like branches of node ``u``: two hind legs and a tail of
    about their length, two arms and a head. A bilateral body has one part on its mirror
    plane, and a point on that plane is equidistant from two mirror-image points; so the
    midline branch is the one whose tip is the most nearly equidistant from the other two
    tips (relative to their distance apart), and the pair is the other two. Only on a body
    without four or more like branches at any node: those show a radial body (an octopus, a
    spider's legs), whose classes of three are arms, not a pair and a midline part."""
    tips = {w: body.pos[body.farthest_leaf_path(u, w)[-1]] for w in members}

    def asymmetry(m):
        a, b = (w for w in members if w != m)
        gap = float(np.linalg.norm(tips[a] - tips[b])) or 1.0
        return abs(float(np.linalg.norm(tips[m] - tips[a]) - np.linalg.norm(tips[m] - tips[b]))) / gap

    mid = min(members, key=lambda m: (asymmetry(m), m))
    return sorted(w for w in members if w != mid)


def find_girdles(body: BodyGraph) -> list[Girdle]:
    """The axis nodes where the symmetry search found a pair of like branches, from the head.

    The pair is the class of two members with the longest extent; a class of three like
    branches is a pair and a midline part (:func:`_pair_of_three`: two hind legs and a tail)
    unless the body shows four or more like branches at a node (a radial body).
    Other off-axis branches of the node are kept as ``extra``. For a biped or a quadruped the last two girdles are
    the shoulders ``E`` and the pelvis ``B``.

    Parameters
    ----------
    body : BodyGraph
        From :func:`skelframe_plugins.toolkit.body_graph.analyse_graph`.

    Returns
    -------
    list of Girdle
        In order along the axis from the head; empty when no axis node has a pair.
    """
    out = []
    on = set(body.axis)
    f = body.f
    for step in body.sym["steps"]:
        u = step["node"]
        if u not in body.T:
            continue
        pairs = [c for c in step.get("classes", []) if len(c) == 2]
        if body.sym["radial"]["size"] <= 3:     # not where four or more like arms show a radial body
            pairs += [_pair_of_three(body, u, c) for c in step.get("classes", []) if len(c) == 3]
        if not pairs:
            continue
        def extent(c):
            return max(abs(f[w] - f[u]) for w in c)
        pair = max(pairs, key=lambda c: (extent(c), c))
        extra = sorted(w for w in body.T.neighbors(u) if w not in pair and w not in on)
        out.append(Girdle(u, sorted(pair), extra))
    return out


def limb_line(body: BodyGraph, girdle_node, first) -> Line:
    """The centre line of a limb, from its virtual node at the girdle to its farthest leaf.

    ``sample_path(body, body.farthest_leaf_path(girdle_node, first))``.

    Parameters
    ----------
    body : BodyGraph
        From :func:`skelframe_plugins.toolkit.body_graph.analyse_graph`.
    girdle_node : int
        The node the limb branches from (``Girdle.node``).
    first : int
        The limb's first node, a neighbour of ``girdle_node`` (one of ``Girdle.limbs``).

    Returns
    -------
    Line
        From the limb's virtual node at the girdle to the tip of its longest branch.

    Raises
    ------
    KeyError
        ``first`` is not a neighbour of ``girdle_node`` in ``body``.
    networkx.NetworkXError
        ``first`` is not a node of ``body.T``.
    """
    return sample_path(body, body.farthest_leaf_path(girdle_node, first))


def detection_evidence(body: BodyGraph) -> dict:
    """Section 4.1: the dot products that tell a biped from a quadruped.

    ``E`` (shoulders) and ``B`` (pelvis) are the last two girdles on the axis. The paper takes
    the normals of the triangles ``E A1 A2`` and ``B P1 P2`` (``A``, ``P``: the limbs' virtual
    nodes) against the spine direction ``EB``; a quadruped gives |N·dos| ≈ 1, a biped ≈ 0.
    The virtual nodes of a biped's arms lie on either side of ``E`` at its own level, so that
    triangle is flat; we take each limb's point a quarter of the way down its centre line,
    where the triangle is well shaped, and keep the paper's test.

    Parameters
    ----------
    body : BodyGraph
        From :func:`skelframe_plugins.toolkit.body_graph.analyse_graph`.

    Returns
    -------
    dict
        ``girdles`` (int: how many, see :func:`find_girdles`), ``radial`` (int: the largest
        class of like branches), ``class_sizes`` (list of list of int, per axis step); with
        two girdles or more at distinct places also ``dot_shoulders`` and ``dot_hips``
        (float in [0, 1], rounded to 4 decimals). Plain Python values, JSON-ready.
    """
    g = find_girdles(body)
    ev = {"girdles": len(g), "radial": int(body.sym["radial"]["size"]),
          "class_sizes": [s["class_sizes"] for s in body.sym["steps"]]}
    if len(g) < 2:
        return ev
    E, B = g[-2], g[-1]
    pE, pB = body.pos[E.node], body.pos[B.node]
    dos = pB - pE
    if np.linalg.norm(dos) == 0:
        return ev
    dos = dos / np.linalg.norm(dos)

    def normal(gd):
        p = body.pos[gd.node]
        a = limb_line(body, gd.node, gd.limbs[0]).at(0.25) - p
        b = limb_line(body, gd.node, gd.limbs[1]).at(0.25) - p
        n = np.cross(a, b)
        return n / (np.linalg.norm(n) + 1e-300)

    ev["dot_shoulders"] = round(float(abs(normal(E) @ dos)), 4)
    ev["dot_hips"] = round(float(abs(normal(B) @ dos)), 4)
    return ev


@dataclass
class BodyFrame:
    """The orthonormal frame of the character, made by :func:`body_frame`.

    The parameters are also its attributes.

    Parameters
    ----------
    up : (3,) float64
        Unit vector away from the feet.
    forward : (3,) float64
        Unit vector the character faces, orthogonal to ``up``.
    left : (3,) float64
        ``up × forward``: the character's own left.
    """

    up: np.ndarray
    forward: np.ndarray
    left: np.ndarray


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def body_frame(up: np.ndarray, forward: np.ndarray) -> BodyFrame:
    """The body's frame from an up direction and a rough forward one (made orthogonal to up).

    Left is ``up × forward``: with +Y up and facing +Z, the character's left is +X, the
    convention of glTF and of the artists' rigs in ../shared/data.

    Parameters
    ----------
    up : (3,) float64
        Up, any length (e.g. from the feet toward the pelvis); a numpy array.
    forward : (3,) float64
        Roughly forward, any length (e.g. from the pelvis toward the shoulders); only its
        part orthogonal to ``up`` counts.

    Returns
    -------
    BodyFrame
        Unit vectors ``up``, ``forward``, ``left``. Nothing is raised: a zero ``up``, or a
        ``forward`` parallel to ``up``, gives zero vectors where no direction is defined.
    """
    up = _unit(up)
    fwd = _unit(forward - (forward @ up) * up)
    return BodyFrame(up, fwd, _unit(np.cross(up, fwd)))


class SkeletonBuilder:
    """Collects named joints, parents before children, then builds the Skeleton.

    Takes no parameters. Its attributes ``joints`` (list of (3,) float64), ``parents``
    (list of int, -1 for the root), ``names`` and ``labels`` (lists of str) hold what
    :meth:`add` was given, in order.
    """

    def __init__(self):
        self.joints, self.parents, self.names, self.labels = [], [], [], []

    def add(self, name: str, p, parent: int | None, label: str | None = None) -> int:
        """Add one joint.

        Parameters
        ----------
        name : str
            The joint's name, unique in the skeleton (``"upper_arm_l"``).
        p : (3,) float
            Its position, in the mesh's coordinates.
        parent : int or None
            Index of its parent, as an earlier :meth:`add` returned it; None for the root.
        label : str, optional
            Its anatomical label; the name when not given (or empty).

        Returns
        -------
        int
            The new joint's index, to pass as ``parent`` to its children.

        Raises
        ------
        ValueError
            A joint of that name was already added.
        """
        if name in self.names:
            raise ValueError(f"duplicate joint name {name}")
        self.joints.append(np.asarray(p, float))
        self.parents.append(-1 if parent is None else parent)
        self.names.append(name)
        self.labels.append(label or name)
        return len(self.joints) - 1

    def build(self, template: str, info: dict):
        """The joints added so far as a Skeleton.

        Parameters
        ----------
        template : str
            The template's name, recorded as ``Skeleton.template``.
        info : dict
            JSON-serialisable evidence, recorded as ``Skeleton.info``.

        Returns
        -------
        skelframe.artifacts.Skeleton
            ``joints (j, 3) float64``, ``parents (j,) int64``, names and labels in the
            order of :meth:`add`.

        Raises
        ------
        ValueError
            No joint was added, or a parent is not an earlier joint (the Skeleton's checks).
        """
        from skelframe.artifacts import Skeleton

        return Skeleton(np.array(self.joints), np.array(self.parents), tuple(self.names),
                        tuple(self.labels), template, info)


# -- private helpers of the built-in templates (not part of the toolkit's versioned API) --

def _limb_radius(line: Line, lo: float, hi: float) -> float | None:
    """The limb's radius near its root: the median contour length (girth) of the samples at
    fractions ``[lo, hi]`` of ``line``, over 2π; None when no sample there has a contour."""
    if line.widths is None or line.total <= 0:
        return None
    f = line.length / line.total
    ok = (f >= lo) & (f <= hi) & np.isfinite(line.widths) & (line.widths > 0)
    if not ok.any():
        return None
    return float(np.median(line.widths[ok])) / (2 * np.pi)


def _index_at_length(line: Line, s: float) -> int:
    """The first sample at least ``s`` along ``line`` (its last sample if the line is shorter)."""
    i = int(np.searchsorted(line.length, s, side="left"))
    return min(i, len(line.points) - 1)


def _line_from_index(line: Line, i: int) -> Line:
    """``line`` from its sample ``i`` on, lengths measured from there."""
    return Line(line.points[i:].copy(), line.length[i:] - line.length[i], list(line.arcs[i:]),
                list(line.levels[i:]), None if line.widths is None else line.widths[i:].copy())
