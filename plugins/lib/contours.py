"""Level-set contours on the pieces of a Reeb-graph arc, and their centres (Definition 7).

All levels of an arc are cut in one vectorised pass: each triangle piece is paired with the
levels inside its value range (two ``searchsorted`` calls on the sorted levels), the
segments of every pair are computed together and summed per level with ``bincount``. A
per-level loop would rescan the arc's triangles once per level.
"""
from __future__ import annotations

import numpy as np

__all__ = ["contour_segments", "contour_centre", "arc_centres", "level_segments"]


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
