"""Inside or outside a surface: the generalized winding number (Jacobson, Kavan & Sorkine-Hornung 2013).

Array in, array out. For a closed, outward-oriented triangle surface the winding number of a
point is 1 inside and 0 outside; for a surface with holes (a torso open at the neck, a sleeve)
or made of overlapping parts it degrades gracefully, near 1 deep inside and near 0 well
outside, so ``>= 0.5`` is a robust inside test where a ray-parity test would flip at every
hole. The cost is ``O(points x faces)`` (about 0.04 s per point at 100k faces), evaluated
in blocks of triangles so memory stays bounded whatever the mesh's size.
"""
from __future__ import annotations

import numpy as np

__all__ = ["winding_numbers", "BLOCK"]

#: triangles per block, for one point at a time: a dozen (BLOCK, 3) float64 arrays, about 20 MB
BLOCK = 1 << 16


def winding_numbers(points, vertices, faces) -> np.ndarray:
    """Generalized winding number of each point with respect to a triangle surface.

    Parameters
    ----------
    points : (q, 3) float
    vertices : (n, 3) float
    faces : (m, 3) int
        Triangles, oriented (counter-clockwise seen from outside).

    Returns
    -------
    (q,) float64
        The sum over the triangles of their signed solid angle seen from the point, over 4π
        (Van Oosterom & Strackee's formula): 1 inside, 0 outside a closed surface, -1 inside
        an inward-oriented one.
    """
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    out = np.zeros(len(x))
    if len(x) == 0 or len(f) == 0:
        return out
    for i in range(len(x)):
        total = 0.0
        for s in range(0, len(f), BLOCK):
            fb = f[s:s + BLOCK]
            a, b, c = v[fb[:, 0]] - x[i], v[fb[:, 1]] - x[i], v[fb[:, 2]] - x[i]
            la, lb, lc = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1), np.linalg.norm(c, axis=1)
            det = np.einsum("ij,ij->i", a, np.cross(b, c))
            den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la
                   + np.einsum("ij,ij->i", c, a) * lb)
            total += float(np.arctan2(det, den).sum())
        out[i] = total / (2.0 * np.pi)
    return out
