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

__all__ = ["Line", "sample_path", "Girdle", "find_girdles", "detection_evidence", "BodyFrame",
           "body_frame", "toward_surface", "bend_fraction", "SkeletonBuilder"]


@dataclass
class Line:
    """A centre line: ``points (q, 3)``, cumulative ``length (q,)``, and for each sample the
    arc ``(a, b)`` and level it was cut at (``None`` for a node position)."""

    points: np.ndarray
    length: np.ndarray
    arcs: list
    levels: list
    widths: np.ndarray | None = None   # (q,) contour lengths, NaN at node positions

    @property
    def total(self) -> float:
        return float(self.length[-1]) if len(self.length) else 0.0

    def index_at(self, frac: float) -> int:
        """Sample nearest to the fraction ``frac`` of the length."""
        if self.total <= 0:
            return 0
        return int(np.argmin(np.abs(self.length - frac * self.total)))

    def at(self, frac: float) -> np.ndarray:
        """Point at the fraction ``frac`` of the length (linear interpolation)."""
        if self.total <= 0:
            return self.points[0].copy()
        s = np.clip(frac, 0, 1) * self.total
        return np.array([np.interp(s, self.length, self.points[:, k]) for k in range(3)])


def sample_path(body: BodyGraph, path: list, per_arc: int = 32, start_virtual: bool = True) -> Line:
    """Contour centres along a path of nodes, from ``path[0]`` to ``path[-1]``.

    The first point is ``path[0]``'s virtual node toward ``path[1]`` (or its position), the last
    is ``path[-1]``'s position (its vertex for a leaf).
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
    for the spine); ``amount`` 0 keeps the centre, 1 reaches the surface.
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
    """Fraction of the length in ``[lo, hi]`` where the contour is shortest (a neck, a wrist)."""
    if line.widths is None or line.total <= 0:
        return default
    fr = line.length / line.total
    ok = (fr >= lo) & (fr <= hi) & np.isfinite(line.widths)
    if not ok.any():
        return default
    i = np.flatnonzero(ok)[int(np.argmin(line.widths[ok]))]
    return float(fr[i])


def bend_fraction(line: Line, lo: float, hi: float, default: float, min_angle_deg: float = 12.0) -> float:
    """Fraction of the length in ``[lo, hi]`` where the line bends most; ``default`` if it is
    nearly straight there (no bend above ``min_angle_deg`` over a window of the line)."""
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
    """A branching node of the axis with its pair of limbs (shoulders or pelvis)."""

    node: object
    limbs: list            # the two neighbour nodes starting the paired limbs
    extra: list            # other off-axis neighbours (a tail, ears ...)


def find_girdles(body: BodyGraph) -> list[Girdle]:
    """Axis nodes where the symmetry search found a pair of like branches, from the head.

    The pair is the class of two members with the longest extent; other off-axis branches
    of the node are kept as ``extra``.
    """
    out = []
    on = set(body.axis)
    f = body.f
    for step in body.sym["steps"]:
        u = step["node"]
        if u not in body.T:
            continue
        pairs = [c for c in step.get("classes", []) if len(c) == 2]
        if not pairs:
            continue
        def extent(c):
            return max(abs(f[w] - f[u]) for w in c)
        pair = max(pairs, key=lambda c: (extent(c), c))
        extra = sorted(w for w in body.T.neighbors(u) if w not in pair and w not in on)
        out.append(Girdle(u, sorted(pair), extra))
    return out


def limb_line(body: BodyGraph, girdle_node, first) -> Line:
    """Centre line of a limb, from its virtual node at the girdle to its farthest leaf."""
    return sample_path(body, body.farthest_leaf_path(girdle_node, first))


def detection_evidence(body: BodyGraph) -> dict:
    """Section 4.1: the dot products that tell a biped from a quadruped.

    ``E`` (shoulders) and ``B`` (pelvis) are the last two girdles on the axis. The paper takes
    the normals of the triangles ``E A1 A2`` and ``B P1 P2`` (``A``, ``P``: the limbs' virtual
    nodes) against the spine direction ``EB``; a quadruped gives |N·dos| ≈ 1, a biped ≈ 0.
    The virtual nodes of a biped's arms lie on either side of ``E`` at its own level, so that
    triangle is flat; we take each limb's point a quarter of the way down its centre line,
    where the triangle is well shaped, and keep the paper's test.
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
    """Orthonormal frame of the character: ``up``, ``forward``, ``left`` (3,) each."""

    up: np.ndarray
    forward: np.ndarray
    left: np.ndarray


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def body_frame(up: np.ndarray, forward: np.ndarray) -> BodyFrame:
    """Frame from an up direction and a rough forward one (made orthogonal to up).

    Left is ``up × forward``: with +Y up and facing +Z, the character's left is +X, the
    convention of glTF and of the artists' rigs in ../shared/data.
    """
    up = _unit(up)
    fwd = _unit(forward - (forward @ up) * up)
    return BodyFrame(up, fwd, _unit(np.cross(up, fwd)))


class SkeletonBuilder:
    """Collects named joints, parents before children."""

    def __init__(self):
        self.joints, self.parents, self.names, self.labels = [], [], [], []

    def add(self, name: str, p, parent: int | None, label: str | None = None) -> int:
        if name in self.names:
            raise ValueError(f"duplicate joint name {name}")
        self.joints.append(np.asarray(p, float))
        self.parents.append(-1 if parent is None else parent)
        self.names.append(name)
        self.labels.append(label or name)
        return len(self.joints) - 1

    def build(self, template: str, info: dict):
        from skelframe.artifacts import Skeleton

        return Skeleton(np.array(self.joints), np.array(self.parents), tuple(self.names),
                        tuple(self.labels), template, info)
