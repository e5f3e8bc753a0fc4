"""Skinning ``rigid``: every vertex follows one joint, its nearest bone's (numpy only).

The nearest bone by point–segment distance gives its vertex to its parent joint, and a leaf
joint (head, hand, toe, tail tip) owns the vertices that lie beyond it along its bone
(:mod:`skelframe_plugins.lib.binding`). Fast and exact where parts are rigid (armour, robots);
a continuous surface creases at every joint when posed. Weights: one 1 per row.
"""
from __future__ import annotations

import numpy as np

from skelframe import hookimpl
from skelframe.artifacts import Rig
from skelframe.stages import Skinner

from skelframe_plugins.lib.skin_weights import (BoneTable, check_skinning_inputs, deforming_joints,
                                                 one_hot, rigid_joint)

__all__ = ["RigidSkinning"]


class RigidSkinning(Skinner):
    """Each vertex follows one joint: its nearest bone's, or the leaf joint beyond it."""

    name = "rigid"

    def run(self, mesh, skeleton):
        check_skinning_inputs(f"skinning {self.name}", mesh, skeleton)
        table = BoneTable(skeleton.joints, skeleton.parents, deforming_joints(skeleton))
        joint = rigid_joint(mesh.vertices, table)
        W = one_hot(joint, skeleton.n_joints)
        used = np.bincount(joint, minlength=skeleton.n_joints)
        info = {"max_influences_used": 1 if mesh.n_vertices else 0,
                "joints_weighted": int(np.count_nonzero(used))}
        return Rig(skeleton, mesh, W, method=self.name, params=self.get_params(), info=info)


@hookimpl
def register_skinning_stages(register):
    register(RigidSkinning)
