"""Skinning ``heat``: bone heat weights (Baran & Popović 2007, "Automatic rigging and animation
of 3D characters", section 4), the smooth weights Blender calls "automatic weights".

Each joint's weight is the equilibrium of heat diffusing over the surface, with every vertex
heated by its nearest bone if it can see it: ``(-Δ + H) w_q = H p_q``, ``H_ii = c / d_i²`` with
``d_i`` the distance to that bone, ``H_ii = 0`` where the nearest bone is hidden (as in Pinocchio
and Blender: such a vertex takes its weights from its neighbours, not from a farther bone it
happens to see; ``skelframe_plugins.lib.skin_weights.heat_weights`` has the discretisation and
the scaling). Weights fall off smoothly across joints, so a continuous surface bends instead of
creasing; each part of a many-part mesh is solved on its own, and a part where no vertex sees
its nearest bone is bound rigidly, so no vertex is ever left without weight (Blender's
"failed to find solution for one or more bones" cannot happen here).

What blocks the view (``visibility``): by default any triangle of the mesh, as in Pinocchio
and Blender; a part that no bone can see that way (a plate under another plate, an eye
behind its lid) is then looked at alone, blocked by its own triangles only. ``"part"`` uses
the own-part test for every vertex. Which joints take weight: the skeleton's ``deforms``
flags, less its placement roots (``placement_roots = "no_weight"``): a root outside the body,
farther from it than half the flesh is thick, is the rig's place on the floor, not a joint
of the body (:func:`skelframe_plugins.lib.skin_weights.placement_roots`).

``c = 3`` by default, not the paper's 1: it is about the scaling of Pinocchio's operator, whose
weights are crisper, and it was the best of 1, 2, 3 and 5 against the artists' weights when
chosen on either half of the rigged dev models, and better than 1 on the other half
(docs/skinning.md has the figures).

Conventions shared with ``rigid``: a bone's weight goes to its parent joint, a leaf joint owns
what lies beyond it, ties go to the lowest bone index. Then at most ``max_influences`` joints
per vertex, none below ``min_weight``, rows renormalised to 1.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from skelframe import hookimpl
from skelframe.artifacts import Rig
from skelframe.context import RunContext
from skelframe.stages import Skinner

from skelframe_plugins.toolkit.params import check_pruning
from skelframe_plugins.lib.laplacian import LAPLACIANS, laplacian
from skelframe_plugins.lib.skin_weights import (BoneTable, attach_effectors, barycentric_mass,
                                                 check_skinning_inputs, deforming_joints, extend_leaves,
                                                 heat_weights, limit_influences, placement_roots,
                                                 segment_visibility, triangle_scene)

__all__ = ["HeatSkinning", "VISIBILITY", "SOLVERS", "PLACEMENT_ROOTS"]

#: ``mesh``: a segment from a vertex to a bone is blocked by any triangle of the mesh, and a
#: part in which no vertex sees its nearest bone that way (a plate under another) is looked
#: at alone, as with ``part``; ``part``: only by the vertex's own part (connected component)
VISIBILITY = ("mesh", "part")
#: ``no_weight``: a root outside the body (the rig's placement on the floor) gets no weight,
#: whatever the skeleton's ``deforms`` flags say; ``as_flagged``: the flags decide
PLACEMENT_ROOTS = ("no_weight", "as_flagged")
#: the factoring solvers of skelframe_plugins.lib.laplacian (one factorisation, one
#: back-substitution per joint)
SOLVERS = ("auto", "cholmod", "superlu-mmd", "superlu-colamd")


class HeatSkinning(Skinner):
    """Smooth bone-heat weights (Baran & Popović 2007), every part solved, no vertex left out."""

    name = "heat"

    def __init__(self, max_influences: int = 4, min_weight: float = 0.01, c: float = 3.0,
                 visibility: str = "mesh", placement_roots: str = "no_weight", laplacian: str = "intrinsic",
                 solver: str = "auto"):
        self.max_influences = max_influences
        self.min_weight = min_weight
        self.c = c
        self.visibility = visibility
        self.placement_roots = placement_roots
        self.laplacian = laplacian
        self.solver = solver

    def validate(self):
        check_pruning(self)
        c = self.c
        self._check(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) and c > 0,
                    "c", "a positive number")
        self._check(isinstance(self.visibility, str) and self.visibility in VISIBILITY,
                    "visibility", " or ".join(repr(v) for v in VISIBILITY))
        self._check(isinstance(self.placement_roots, str) and self.placement_roots in PLACEMENT_ROOTS,
                    "placement_roots", " or ".join(repr(v) for v in PLACEMENT_ROOTS))
        self._check(isinstance(self.laplacian, str) and self.laplacian in LAPLACIANS,
                    "laplacian", " or ".join(repr(v) for v in LAPLACIANS))
        self._check(isinstance(self.solver, str) and self.solver in SOLVERS,
                    "solver", "one of " + ", ".join(SOLVERS))

    def run(self, mesh, skeleton, context=None):
        self.validate()
        check_skinning_inputs(f"skinning {self.name}", mesh, skeleton)
        context = RunContext.ensure(context)
        store = context.store(mesh)
        deforms = deforming_joints(skeleton)
        parents = skeleton.parents
        # one ray-casting scene of the mesh for the leaf extensions, the placement roots and
        # the visibility test (with visibility = "part" that one moves each part apart)
        scene = triangle_scene(mesh.vertices, mesh.faces) if mesh.n_faces else None
        if mesh.n_faces:     # IK targets hung from the root end the limb they belong to
            parents = attach_effectors(skeleton.joints, parents, deforms, mesh.vertices, mesh.edge_graph)
        floor_roots = np.zeros(skeleton.n_joints, dtype=bool)
        if mesh.n_faces and self.placement_roots == "no_weight":
            # after the IK join: a foot hung from a floor root still ends its leg
            floor_roots = placement_roots(skeleton.joints, parents, deforms, mesh.vertices, mesh.faces,
                                          scene=scene)
            if floor_roots.any():
                deforms = (np.ones(skeleton.n_joints, dtype=bool) if deforms is None else deforms.copy())
                deforms[floor_roots] = False
        table = BoneTable(skeleton.joints, parents, deforms)
        if mesh.n_faces:
            table = extend_leaves(table, mesh.vertices, mesh.faces, scene)
        n = mesh.n_vertices
        if mesh.n_faces:
            L = laplacian(mesh, self.laplacian, store)       # shared with the field stage
        else:
            L = sp.csr_matrix((n, n))
        pts = mesh.vertices
        extent = np.stack([np.minimum(pts.min(axis=0), skeleton.joints.min(axis=0)),
                           np.maximum(pts.max(axis=0), skeleton.joints.max(axis=0))]) if n else None
        visible = hidden = None
        if n and table.n_bones:
            def own_part():
                return segment_visibility(pts, mesh.faces, mesh.components[1], extent)

            if self.visibility == "part":
                visible = own_part()
            else:
                visible = segment_visibility(pts, mesh.faces, None, extent, scene=scene)
                if mesh.components[0] > 1:      # one part: its own triangles are all of them
                    cache = []

                    def hidden(i, x):           # built only if some part is hidden
                        if not cache:
                            cache.append(own_part())
                        return cache[0](i, x)
        W, info = heat_weights(L, barycentric_mass(pts, mesh.faces), pts, table, visible, mesh.components,
                               c=float(self.c), solver=self.solver, hidden_visible=hidden)
        info["placement_roots"] = [skeleton.names[q] for q in np.nonzero(floor_roots)[0]]
        weights = limit_influences(W, int(self.max_influences), float(self.min_weight))
        counts = np.diff(weights.indptr)
        info["max_influences_used"] = int(counts.max(initial=0))
        info["joints_weighted"] = int(len(np.unique(weights.indices)))
        return Rig(skeleton, mesh, weights, method=self.name, params=self.get_params(), info=info)


@hookimpl
def register_skinning_stages(register):
    register(HeatSkinning)
