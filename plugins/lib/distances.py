"""Point-to-segment distances, shared by the rigid binding and the skeleton comparison."""
from __future__ import annotations

import numpy as np

__all__ = ["point_segment_distances"]


def point_segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance from every point to every segment.

    Parameters
    ----------
    points : (n, 3) float
        Query points.
    a, b : (s, 3) float
        Segment end points; a zero-length segment (``a == b``) is the point ``a``.

    Returns
    -------
    (n, s) float64
        ``d[i, k]`` is the distance from ``points[i]`` to segment ``k``.
    """
    p = np.asarray(points, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {p.shape}")
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"segment ends must both have shape (s, 3), got {a.shape} and {b.shape}")
    ab = b - a                                   # (s, 3)
    len2 = np.einsum("ij,ij->i", ab, ab)         # (s,)
    # one bone at a time, on each coordinate as its own contiguous (n,) array: a few dozen
    # bones, no (n, s, 3) temporaries (5x faster on the horse than broadcasting over all)
    x, y, z = (np.ascontiguousarray(p[:, i]) for i in range(3))
    out = np.empty((len(p), len(a)), dtype=np.float64)
    for k in range(len(a)):
        dx, dy, dz = x - a[k, 0], y - a[k, 1], z - a[k, 2]
        if len2[k] > 0:
            t = (dx * ab[k, 0] + dy * ab[k, 1] + dz * ab[k, 2]) / len2[k]   # (n,) projection
            np.clip(t, 0.0, 1.0, out=t)
            dx -= t * ab[k, 0]
            dy -= t * ab[k, 1]
            dz -= t * ab[k, 2]
        out[:, k] = np.sqrt(dx * dx + dy * dy + dz * dz)
    return out
