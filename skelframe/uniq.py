"""Sort-based ``unique`` for large integer arrays.

numpy 2.3+ answers a plain ``np.unique(x)`` on integers through a hash table, which on this
project's machine is 30-60x slower than sorting (6M int64 keys: 3.9 s against 0.06 s for
``np.sort``, whose SIMD quicksort is the fastest thing numpy has for them). Edge keys of a
1M-face mesh are exactly that size, so the hot paths use these instead.
"""
from __future__ import annotations

import numpy as np

__all__ = ["unique_ints", "unique_counts", "count_distinct", "edge_keys"]


def unique_ints(a: np.ndarray) -> np.ndarray:
    """Sorted distinct values of an integer array.

    Parameters
    ----------
    a : (k,) or any shape, integer

    Returns
    -------
    (u,) same dtype, increasing
    """
    s = np.sort(np.asarray(a).ravel())
    if len(s) == 0:
        return s
    keep = np.empty(len(s), dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]


def unique_counts(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted distinct values and how often each occurs.

    Returns
    -------
    values : (u,) same dtype, increasing
    counts : (u,) int64
    """
    s = np.sort(np.asarray(a).ravel())
    if len(s) == 0:
        return s, np.zeros(0, dtype=np.int64)
    starts = np.flatnonzero(np.r_[True, s[1:] != s[:-1]])
    return s[starts], np.diff(np.r_[starts, len(s)]).astype(np.int64)


def count_distinct(labels: np.ndarray, n_labels: int) -> int:
    """Number of distinct values in ``labels``, all in ``0 .. n_labels - 1`` (one bincount)."""
    if len(labels) == 0:
        return 0
    return int(np.count_nonzero(np.bincount(np.asarray(labels).ravel(), minlength=n_labels)))


def edge_keys(faces: np.ndarray, n: int) -> np.ndarray:
    """One int64 key ``lo * n + hi`` per face side (``lo <= hi`` its two vertex ids; equal
    for a face with a repeated vertex).

    Parameters
    ----------
    faces : (m, 3) int
    n : int
        Number of vertices (or any bound above every id).

    Returns
    -------
    (3m,) int64
        Side ``k`` of face ``i`` (from corner ``k`` to corner ``k + 1``) at ``3 i + k``; an
        edge shared by two faces appears twice. 1-D keys sort ten times faster than rows.
    """
    f = np.asarray(faces, dtype=np.int64)
    g = f[:, [1, 2, 0]]                  # (np.roll is several times slower)
    lo = np.minimum(f, g)
    lo *= np.int64(n)
    lo += np.maximum(f, g)
    return lo.ravel()
