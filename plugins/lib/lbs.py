"""Linear blend skinning in numpy: skin weights and joint transforms to deformed points.

Not a stage: what the tests and the skinning benchmark pose a rig with, to compare skelframe's
weights with USD's own skinning (``UsdSkel.BakeSkinning``) and with an artist's weights.

Matrices follow USD's *row-vector* convention (``Gf.Matrix4d``): a point ``p`` is the row
``[x, y, z, 1]``, transformed as ``p @ M``, the translation in the last row, and a child's
world transform is ``local @ parent_world``. Linear blend skinning is then

    p' = Σ_q  w_q  (p @ inv(bind_q) @ pose_q)

with ``bind_q`` the joint's world transform in the bind pose and ``pose_q`` in the pose
(UsdSkel's "skinning transforms" are ``inv(bind_q) @ pose_q``).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["world_transforms", "skinning_transforms", "linear_blend_skinning", "rotation_matrix",
           "random_pose"]


def world_transforms(local: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Compose parent-relative joint transforms down the hierarchy.

    Parameters
    ----------
    local : (j, 4, 4) float
        Each joint's transform relative to its parent (a root's is its world transform).
    parents : (j,) int
        Parents before children, -1 for a root.

    Returns
    -------
    (j, 4, 4) float64
        ``world[q] = local[q] @ world[parents[q]]``.
    """
    local = np.asarray(local, dtype=np.float64)
    parents = np.asarray(parents, dtype=np.int64)
    world = np.empty_like(local)
    for q, p in enumerate(parents):
        world[q] = local[q] if p < 0 else local[q] @ world[p]
    return world


def skinning_transforms(bind: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(j, 4, 4) ``inv(bind[q]) @ pose[q]``: what moves a bound point with joint ``q``.

    Parameters
    ----------
    bind, pose : (j, 4, 4) float
        World transforms of the joints in the bind pose and in the pose.
    """
    return np.linalg.inv(np.asarray(bind, dtype=np.float64)) @ np.asarray(pose, dtype=np.float64)


def linear_blend_skinning(points: np.ndarray, weights, transforms: np.ndarray) -> np.ndarray:
    """The points moved by the weighted blend of their joints' skinning transforms.

    Parameters
    ----------
    points : (n, 3) float
        Rest (bind-pose) positions.
    weights : (n, j) array or scipy.sparse matrix
        Skin weights; rows are used as they are (normalise them first).
    transforms : (j, 4, 4) float
        Skinning transforms (:func:`skinning_transforms`), row-vector convention.

    Returns
    -------
    (n, 3) float64

    Examples
    --------
    >>> import numpy as np
    >>> T = np.tile(np.eye(4), (2, 1, 1)); T[1, 3, :3] = [0, 2, 0]     # joint 1 moves up by 2
    >>> linear_blend_skinning(np.zeros((1, 3)), np.array([[0.5, 0.5]]), T).tolist()
    [[0.0, 1.0, 0.0]]
    """
    p = np.asarray(points, dtype=np.float64)
    T = np.asarray(transforms, dtype=np.float64)
    ph = np.concatenate([p, np.ones((len(p), 1))], axis=1)           # (n, 4)
    moved = np.einsum("nk,jkl->jnl", ph, T)[..., :3]                 # (j, n, 3) per joint
    out = np.zeros_like(p)
    if sp.issparse(weights):
        W = sp.coo_matrix(weights)
        np.add.at(out, W.row, W.data[:, None] * moved[W.col, W.row])
        return out
    W = np.asarray(weights, dtype=np.float64)
    return np.einsum("nj,jnl->nl", W, moved)


def rotation_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about ``axis``, for row vectors (``p @ R``)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    x, y, z = a
    c, s = np.cos(angle), np.sin(angle)
    K = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    R = np.eye(3) + s * K + (1 - c) * K @ K                          # column-vector rotation
    return R.T


def random_pose(joints: np.ndarray, parents: np.ndarray, max_angle: float, seed: int = 0):
    """World transforms of a random pose: every joint turned about itself, then the children follow.

    Parameters
    ----------
    joints : (j, 3) float
        Bind-pose positions (identity rotations in the bind pose, as skelframe writes them).
    parents : (j,) int
    max_angle : float
        Each joint turns by an angle uniform in ``[-max_angle, max_angle]`` radians about a
        random axis.
    seed : int

    Returns
    -------
    bind, pose : (j, 4, 4) float64
        World transforms in the bind pose (translations only) and in the pose.
    """
    C = np.asarray(joints, dtype=np.float64)
    P = np.asarray(parents, dtype=np.int64)
    rng = np.random.default_rng(seed)
    j = len(C)
    bind = np.tile(np.eye(4), (j, 1, 1))
    bind[:, 3, :3] = C
    local = np.tile(np.eye(4), (j, 1, 1))
    for q in range(j):
        local[q, :3, :3] = rotation_matrix(rng.normal(size=3), rng.uniform(-max_angle, max_angle))
        local[q, 3, :3] = C[q] - (C[P[q]] if P[q] >= 0 else 0.0)
    return bind, world_transforms(local, P)
