"""What the skinning tests check on every skin: valid weight rows, no deforming bone left
empty, and the artists' skeletons of ../shared/data to bind to.
"""
from __future__ import annotations

import json

import numpy as np
import scipy.sparse as sp

from conftest import shared
from skelframe.artifacts import Rig, Skeleton
from skelframe_plugins.lib import skin_weights as sw


def artist_skeleton(name: str) -> Skeleton:
    """The artist's skeleton of a dev mesh (``../shared/data/skeletons``; the fox's ships in
    examples/fox), ``deforms`` in ``info``; the test is skipped when it is not there."""
    joints = json.loads(shared(name)["truth"].read_text(encoding="utf-8"))["joints"]
    return Skeleton(np.array([j["position"] for j in joints], float), [j["parent"] for j in joints],
                    names=tuple(j["name"] for j in joints),
                    info={"deforms": [bool(j.get("deforms", True)) for j in joints]})


def assert_valid_weights(rig: Rig, max_influences: int):
    W = rig.weights
    n, j = rig.mesh.n_vertices, rig.skeleton.n_joints
    assert sp.isspmatrix_csr(W) and W.shape == (n, j) and W.has_canonical_format
    assert W.data.min() > 0 and np.all(np.isfinite(W.data))
    np.testing.assert_allclose(np.asarray(W.sum(axis=1)).ravel(), 1.0, rtol=0, atol=1e-12)
    counts = np.diff(W.indptr)
    assert counts.min() >= 1, "a vertex without weight"
    assert counts.max() <= max_influences


def empty_bone_owners(rig: Rig) -> list:
    """Joints that own a bone of positive length (or a point bone) and got no weight anywhere.

    The bones are :class:`~skelframe_plugins.lib.skin_weights.BoneTable`'s: a deforming joint
    left without a bone has a point bone there, so it must get weight too. A root the stage
    reports as the rig's placement (``info["placement_roots"]``, heat) does not deform.
    """
    sk = rig.skeleton
    deforms = sw.deforming_joints(sk)
    placed = rig.info.get("placement_roots", []) if isinstance(rig.info, dict) else []
    if placed:
        deforms = (np.ones(sk.n_joints, dtype=bool) if deforms is None else deforms.copy())
        deforms[[sk.names.index(q) for q in placed]] = False
    table = sw.BoneTable(sk.joints, sk.parents, deforms)
    real = (np.linalg.norm(table.b - table.a, axis=1) > 0) | (table.bone[:, 0] == table.bone[:, 1])
    top = rig.weights.max(axis=0).toarray().ravel()
    return [sk.names[q] for q in np.unique(table.owner[real]) if top[q] == 0]
