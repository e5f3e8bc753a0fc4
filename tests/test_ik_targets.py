"""Game rigs hang a foot from the root for inverse kinematics; heat skinning joins it to the end
of the leg it belongs to (``attach_effectors``), so the lower leg follows the leg."""
import numpy as np
import pytest

from skelframe.skeletonio import read_skeleton
from skelframe_plugins.lib.skin_weights import attach_effectors, deforming_joints


def _joined(name, load_shared):
    mesh, row = load_shared(name)
    sk = read_skeleton(row["truth"])
    P = attach_effectors(sk.joints, sk.parents, deforming_joints(sk), mesh.vertices, mesh.edge_graph)
    return sk, P, {(sk.names[i], sk.names[P[i]]) for i in range(sk.n_joints) if P[i] != sk.parents[i]}


@pytest.mark.parametrize("name, pairs", [
    ("q_frog", {("FrontFoot.L", "FrontLowLeg.L"), ("FrontFoot.R", "FrontLowLeg.R"),
                ("BackFoot.L", "BackLowLeg.L"), ("BackFoot.R", "BackLowLeg.R")}),
    ("q_knight", {("Foot.L", "LowerLeg.L"), ("Foot.R", "LowerLeg.R")}),
])
def test_each_ik_foot_is_joined_to_its_own_lower_leg(load_shared, name, pairs):
    sk, P, joined = _joined(name, load_shared)
    assert joined == pairs
    assert (P >= -1).all() and (P < sk.n_joints).all()


def test_a_rig_without_ik_targets_is_left_alone(load_shared):
    sk, P, joined = _joined("fox", load_shared)
    assert joined == set()
    np.testing.assert_array_equal(P, sk.parents)
