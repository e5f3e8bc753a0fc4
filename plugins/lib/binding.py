"""Rigid nearest-bone binding: every vertex follows exactly one joint (pure numpy).

What the ``rigid`` skinning stage computes, and what the exporters fall back to when no
skinning ran (``Rig.weights is None``). A *bone* is the segment from a joint to one of its
children; each vertex is bound to the bone at the smallest point–segment distance.

Which joint a bone maps to
--------------------------
A bone ``(parent, child)`` maps to its **parent** joint, the joint at the bone's head. In
linear blend skinning a joint's transform rotates geometry about the joint's own position,
so the segment from the shoulder to the elbow must follow the shoulder joint: bound to the
elbow it would swing about the elbow. This is Blender's convention too (a bone is named
after, and pivots about, its head). A joint with several children collects the vertices of
all its outgoing bones. A skeleton with a single joint binds every vertex to it.

**Leaf joints own what lies beyond them**: a vertex whose nearest bone ends at a leaf joint
(head, hand, toe, tail tip) and whose projection on that bone's line lies past the leaf
(parameter ``t > 1`` from parent to leaf) follows the leaf, so the head follows ``head`` and
not the neck; the rest of that last bone still follows its parent. (Before this rule a leaf
joint never received a vertex.) The rules are :mod:`skelframe_plugins.lib.skin_weights`'s
:class:`~skelframe_plugins.lib.skin_weights.BoneTable`, shared with the bone heat weights.

Ties (equal distances, e.g. zero-length bones that share a position) go to the lowest bone
index in :attr:`skelframe.artifacts.Skeleton.bones` order, so the result is deterministic.
"""
from __future__ import annotations

import numpy as np

from skelframe_plugins.lib.distances import point_segment_distances
from skelframe_plugins.lib.skin_weights import BoneTable, rigid_joint

__all__ = ["point_segment_distances", "nearest_bone", "rigid_binding"]

#: points processed per block, so memory stays ``O(CHUNK * bones)`` on large meshes
CHUNK = 32768


def nearest_bone(points: np.ndarray, joints: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Index of the nearest bone of each point, in ``(parent, child)`` bone order.

    Parameters
    ----------
    points : (n, 3) float
    joints : (j, 3) float
        Joint positions ``C``.
    parents : (j,) int
        Parent indices ``P`` (-1 for a root).

    Returns
    -------
    (n,) int64
        Row of the bone array ``BE = [(P[c], c) for c with P[c] >= 0]`` (ascending ``c``);
        empty bones (a single joint) give an all-zero array that the caller must not index.
    """
    joints = np.asarray(joints, dtype=np.float64)
    parents = np.asarray(parents, dtype=np.int64)
    child = np.nonzero(parents >= 0)[0]
    n = len(points)
    out = np.zeros(n, dtype=np.int64)
    if len(child) == 0:
        return out
    a, b = joints[parents[child]], joints[child]
    for start in range(0, n, CHUNK):
        block = points[start:start + CHUNK]
        out[start:start + CHUNK] = np.argmin(point_segment_distances(block, a, b), axis=1)
    return out


def rigid_binding(points: np.ndarray, joints: np.ndarray, parents: np.ndarray,
                  deforms: np.ndarray | None = None) -> np.ndarray:
    """The joint each point is rigidly bound to (nearest bone, mapped to its parent joint, or
    to the leaf joint beyond it).

    Parameters
    ----------
    points : (n, 3) float
        Mesh vertices, in the same coordinates as ``joints``.
    joints : (j, 3) float
        Joint positions ``C``.
    parents : (j,) int
        Parent indices ``P`` (-1 for a root).
    deforms : (j,) bool, optional
        Joints that may receive vertices (default all); see
        :class:`~skelframe_plugins.lib.skin_weights.BoneTable`.

    Returns
    -------
    (n,) int64
        Joint index per point, suitable for ``primvars:skel:jointIndices`` with element
        size 1 and weight 1.

    Examples
    --------
    >>> import numpy as np
    >>> C = np.array([[0, 0, 0], [0, 1, 0], [0, 2, 0]], float)
    >>> rigid_binding(np.array([[0.1, 0.5, 0], [0, 1.9, 0.1], [0, 2.5, 0]]), C, [-1, 0, 1]).tolist()
    [0, 1, 2]
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {points.shape}")
    joints = np.asarray(joints, dtype=np.float64)
    parents = np.asarray(parents, dtype=np.int64)
    if joints.ndim != 2 or joints.shape[1] != 3 or parents.shape != (len(joints),):
        raise ValueError(f"joints (j, 3) and parents (j,) expected, got {joints.shape} and {parents.shape}")
    if len(joints) == 0:
        raise ValueError("cannot bind to a skeleton without joints")
    return rigid_joint(points, BoneTable(joints, parents, deforms))
