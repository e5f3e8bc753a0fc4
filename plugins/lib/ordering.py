"""A fill-reducing ordering for the Cholesky factor of a surface mesh's Laplacian.

Geometric nested dissection on a Morton (Z-order) octree of the vertex positions. The octree
cell of a vertex at depth ``d`` is the first ``d`` bits of its Morton code, so the tree is
implicit: an edge whose two vertices first fall in different cells at depth ``d`` crosses the
cut of their common cell there, and one of its two vertices (the one with the lower code)
goes into that cell's separator. A vertex chosen by several edges joins the separator of the
shallowest cell (the one nearest the root), which also cuts the deeper edges. Ordering every
cell's two halves before its separator (a post-order of the tree) gives the nested-dissection
order: a plane cuts a surface along a curve, so separators have about ``sqrt(n)`` vertices.

Why not CHOLMOD's own AMD: on these matrices AMD is about 40 % of CHOLMOD's time, and this
ordering costs a tenth of AMD (numpy: one Morton code per vertex, one pass over the edges,
one sort). Its factor has more fill (1.3x minimum degree's on the horse, up to 1.9x on the
12k-face homer or the gorilla), but the whole is faster from ~50k faces up. Measured on one
host at one time (best of 5, the factor of the free block alone): horse 0.103 s
with AMD against 0.078 s (+0.014 s ordering), horse4 1.01 against 0.67 (+0.05), 1M faces
2.73 against 2.14 (+0.17). The ordering is also computed in the background thread that
builds the Laplacian (``laplacian.prefetch``), so it is off the critical path. METIS's
nested dissection (pymetis) gives less fill than AMD but took 3.8 s at 1M faces.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["morton_codes", "nested_dissection", "laplacian_edges"]

#: bits per axis of the Morton code (3 x 16 = 48 bits, leaving room for the key's depth)
BITS = 16


def _spread(q: np.ndarray) -> np.ndarray:
    """(k,) integers below 2**16 -> uint64 with bit ``i`` moved to bit ``3 i``."""
    x = q.astype(np.uint64) & np.uint64(0xFFFF)
    x = (x | (x << np.uint64(16))) & np.uint64(0x0000FF0000FF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x00F00F00F00F)
    x = (x | (x << np.uint64(4))) & np.uint64(0x0C30C30C30C3)
    x = (x | (x << np.uint64(2))) & np.uint64(0x249249249249)
    return x


def morton_codes(points: np.ndarray) -> np.ndarray:
    """Morton code of each point in the cube around them (x the highest bit of each triple).

    Parameters
    ----------
    points : (n, 3) float64

    Returns
    -------
    (n,) uint64, below ``2**48``
    """
    p = np.asarray(points, dtype=np.float64)
    lo = p.min(axis=0)
    side = float((p.max(axis=0) - lo).max())
    scale = (2**BITS - 1) / side if side > 0 else 0.0
    q = np.floor((p - lo) * scale).astype(np.int64)
    return (_spread(q[:, 0]) << np.uint64(2)) | (_spread(q[:, 1]) << np.uint64(1)) | _spread(q[:, 2])


def laplacian_edges(L: sp.spmatrix) -> tuple[np.ndarray, np.ndarray]:
    """The off-diagonal pattern of a symmetric matrix, each pair once (``rows < cols``).

    Returns
    -------
    rows, cols : (e,) int64
    """
    A = sp.csr_matrix(L)
    rows = np.repeat(np.arange(A.shape[0], dtype=np.int64), np.diff(A.indptr))
    cols = A.indices.astype(np.int64)
    upper = rows < cols
    return rows[upper], cols[upper]


def nested_dissection(points: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Nested-dissection elimination order of a graph embedded in space.

    Parameters
    ----------
    points : (n, 3) float64
        Vertex positions.
    rows, cols : (e,) int
        The graph's edges, ``rows != cols`` (either orientation, repeats allowed).

    Returns
    -------
    (n,) int64
        A permutation: ``perm[k]`` is the vertex eliminated ``k``-th. Deterministic: integer
        keys and one stable sort.
    """
    n = len(points)
    depth_max = 3 * BITS
    code = morton_codes(points)
    u = np.asarray(rows, dtype=np.int64)
    v = np.asarray(cols, dtype=np.int64)
    cu, cv = code[u], code[v]
    x = cu ^ cv
    cut = x != 0                       # edges inside one finest cell are never cut
    u, v, cu, cv, x = u[cut], v[cut], cu[cut], cv[cut], x[cut]
    # highest differing bit: frexp is exact for integers below 2**53, as these are
    high = np.frexp(x.astype(np.float64))[1].astype(np.int64) - 1
    depth = np.full(n, depth_max, dtype=np.int64)        # depth_max: not in any separator
    np.minimum.at(depth, np.where(cu < cv, u, v), (depth_max - 1) - high)
    # post-order key: a separator vertex of the cell at depth d sorts after every code of the
    # cell (its prefix followed by ones), deeper separators of the same last code first
    d = depth.astype(np.uint64)
    ones = (np.uint64(1) << (np.uint64(depth_max) - d)) - np.uint64(1)
    key = ((code | ones) << np.uint64(6)) | (np.uint64(63) - d)
    return np.argsort(key, kind="stable").astype(np.int64)
