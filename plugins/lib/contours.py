"""Level-set contours on the pieces of a Reeb-graph arc, and their centres (Definition 7).

All levels of an arc are cut in one vectorised pass: each triangle piece is paired with the
levels inside its value range (two ``searchsorted`` calls on the sorted levels), the
segments of every pair are computed together and summed per level with ``bincount``. A
per-level loop would rescan the arc's triangles once per level.
"""
from __future__ import annotations

import numpy as np

__all__ = ["contour_segments", "contour_centre", "arc_centres", "level_segments", "cap_level"]


def level_segments(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray,
                   tris: np.ndarray, span: np.ndarray, levels: np.ndarray):
    """The segments of the level sets ``f = t`` for several ``t``, inside the given triangle pieces.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    values : (n,) float64
    tris : (p,) int64
        Triangles of an arc.
    span : (p, 2) float64
        The part of each triangle's value range that belongs to the arc.
    levels : (q,) float64
        The levels, in any order.

    Returns
    -------
    level : (s,) int64
        Index into ``levels`` of each segment, non-decreasing in sorted-level order.
    p0, p1 : (s, 3) float64
        Segment end points (zero-length segments are dropped).
    """
    levels = np.asarray(levels, dtype=np.float64).reshape(-1)
    tris = np.asarray(tris, dtype=np.int64)
    span = np.asarray(span, dtype=np.float64).reshape(-1, 2)
    if len(levels) == 1:
        # one level (contact tests ask thousands of these): a mask, no pairing
        lo_order = np.zeros(1, dtype=np.int64)
        sl = levels
        piece = np.flatnonzero((span[:, 0] <= levels[0]) & (levels[0] <= span[:, 1]))
        lev = np.zeros(len(piece), dtype=np.int64)
    else:
        lo_order = np.argsort(levels, kind="stable")
        sl = levels[lo_order]
        first = np.searchsorted(sl, span[:, 0], side="left")     # first level >= span start
        stop = np.searchsorted(sl, span[:, 1], side="right")     # past the last level <= span end
        count = np.maximum(stop - first, 0)
        total = int(count.sum())
        piece = np.repeat(np.arange(len(tris)), count)
        # position inside each piece's run of levels: 0, 1, ... count - 1
        run_start = np.repeat(np.cumsum(count) - count, count)
        lev = np.repeat(first, count) + (np.arange(total) - run_start)
    if len(piece) == 0:
        z = np.zeros((0, 3))
        return np.zeros(0, dtype=np.int64), z, z.copy()
    t = sl[lev]
    tt = tris[piece]
    fv = values[faces[tt]]                          # (s, 3)
    o = np.argsort(fv, axis=1, kind="stable")
    idx = np.take_along_axis(faces[tt], o, axis=1)
    fs = np.take_along_axis(fv, o, axis=1)
    a, b, c = (vertices[idx[:, i]] for i in range(3))
    fa, fb, fc = fs[:, 0], fs[:, 1], fs[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s_ac = np.clip(np.where(fc > fa, (t - fa) / (fc - fa), 0.0), 0, 1)[:, None]
        s_ab = np.clip(np.where(fb > fa, (t - fa) / (fb - fa), 1.0), 0, 1)[:, None]
        s_bc = np.clip(np.where(fc > fb, (t - fb) / (fc - fb), 0.0), 0, 1)[:, None]
    p0 = a + s_ac * (c - a)
    p1 = np.where((t < fb)[:, None], a + s_ab * (b - a), b + s_bc * (c - b))
    keep = np.linalg.norm(p1 - p0, axis=1) > 0
    if len(levels) == 1:
        return lev[keep], p0[keep], p1[keep]
    # segments come piece by piece; order them by level (stable: piece order inside a level)
    so = np.argsort(lev[keep], kind="stable")
    return lo_order[lev[keep][so]], p0[keep][so], p1[keep][so]


def contour_segments(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray,
                     tris: np.ndarray, span: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """The segments of the level set ``f = t`` inside the given triangle pieces.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    values : (n,) float64
    tris : (p,) int64
    span : (p, 2) float64
    t : float

    Returns
    -------
    p0, p1 : (s, 3) float64
        Segment end points (zero-length segments are dropped).
    """
    _, p0, p1 = level_segments(vertices, faces, values, tris, span, np.array([float(t)]))
    return p0, p1


def _centres(level: np.ndarray, p0: np.ndarray, p1: np.ndarray, q: int):
    """Length-weighted barycentres per level: (q, 3) NaN where empty, and (q,) lengths."""
    w = np.linalg.norm(p1 - p0, axis=1)
    mid = 0.5 * (p0 + p1)
    lens = np.bincount(level, weights=w, minlength=q)
    sums = np.stack([np.bincount(level, weights=w * mid[:, k], minlength=q) for k in range(3)], axis=1)
    out = np.full((q, 3), np.nan)
    ok = lens > 0
    out[ok] = sums[ok] / lens[ok, None]
    return out, np.where(ok, lens, 0.0)


def contour_centre(vertices, faces, values, tris, span, t) -> tuple[np.ndarray | None, float]:
    """Length-weighted barycentre of the contour segments at level ``t`` (Definition 7).

    Returns
    -------
    centre : (3,) float64 or None
        ``None`` when the contour is empty or a single point.
    length : float
        Total length of the contour.
    """
    lev, p0, p1 = level_segments(vertices, faces, values, tris, span, np.array([float(t)]))
    c, lens = _centres(lev, p0, p1, 1)
    if not lens[0] > 0:
        return None, 0.0
    return c[0], float(lens[0])


def arc_centres(mesh, values, arc: dict, levels) -> tuple[np.ndarray, np.ndarray]:
    """Contour centres of one arc at several levels.

    Returns
    -------
    centres : (q, 3) float64
        NaN rows where the contour is empty.
    lengths : (q,) float64
    """
    levels = np.asarray(levels, dtype=np.float64).reshape(-1)
    lev, p0, p1 = level_segments(mesh.vertices, mesh.faces, values, arc["tris"], arc["span"], levels)
    return _centres(lev, p0, p1, len(levels))


def cap_level(mesh, values, arc: dict, tip: np.ndarray, f_tip: float, f_other: float,
              iterations: int = 30):
    """Where a limb's end cap stops: the first contour, coming from the tip, one radius from it.

    Near a limb's tip the contours are small loops around the tip vertex (their centre is
    nearer the tip than their radius); further in, they are cross-sections of the limb. The
    cap ends at the first level ``t`` where the contour's centre is as far from the tip as
    the contour's radius (its length over 2π): one limb radius in from a rounded or flat
    end, the centre of the hemisphere that caps a cylinder. A pointed tip (a cone sharper
    than 90°, whose first contours are already farther from the tip than they are wide) has
    no cap; neither has a stub shorter than its radius.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
    values : (n,) float64
    arc : dict
        The leaf's arc (``tris``, ``span``).
    tip : (3,) float64
        The leaf's vertex.
    f_tip, f_other : float
        The arc's levels at the leaf and at its other end.
    iterations : int, optional
        Bisection steps inside the first bracketing interval of the scan.

    Returns
    -------
    (level, centre) : (float, (3,) float64), or None when the tip has no cap.
    """
    tip = np.asarray(tip, dtype=np.float64)
    span = float(f_other) - float(f_tip)
    if not span != 0:
        return None
    # fractions of the arc from the tip: dense near it (the field changes fastest around
    # the tip vertex) and even along the rest
    u = np.unique(np.concatenate([np.logspace(-5, 0, 41), np.linspace(0, 1, 41)[1:]]))
    u = u[(u > 0) & (u < 1)]

    def gap(levels):
        c, ln = arc_centres(mesh, values, arc, levels)
        g = np.linalg.norm(c - tip, axis=1) - ln / (2 * np.pi)
        return np.where(ln > 0, g, np.nan), c

    g, c = gap(f_tip + span * u)
    ok = np.flatnonzero(np.isfinite(g))
    if len(ok) == 0 or g[ok[0]] >= 0:
        return None                      # pointed tip
    after = ok[g[ok] >= 0]
    if len(after) == 0:
        return None                      # no contour a radius away: a stub
    k = int(after[0])
    lo_u = float(u[ok[ok < k][-1]])      # last sample still inside the cap
    hi_u, best = float(u[k]), c[k]
    for _ in range(iterations):
        mid = 0.5 * (lo_u + hi_u)
        gm, cm = gap(np.array([f_tip + span * mid]))
        if np.isfinite(gm[0]) and gm[0] >= 0:
            hi_u, best = mid, cm[0]
        else:
            lo_u = mid
    return float(f_tip + span * hi_u), np.asarray(best, dtype=np.float64)
