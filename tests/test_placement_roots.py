"""Game rigs start at a root on the floor that places the character; heat skinning gives it no
weight (``placement_roots``), whatever the file's ``deforms`` flags say, and keeps the root of
a skeleton embedded in the mesh."""
import numpy as np
import pytest

from conftest import icosphere
from skelframe.artifacts import Mesh, Skeleton
from skelframe.registry import get_registry
from skelframe.skeletonio import read_skeleton
from skelframe_plugins.lib.skin_weights import deforming_joints, placement_roots


def _body():
    """A standing capsule, 1.6 tall around y = 2 (feet at y 0.4), and a chain inside it."""
    v, f = icosphere(3)
    return Mesh(v * np.array([0.5, 1.6, 0.5]) + np.array([0.0, 2.0, 0.0]), f)


def _rig(root_y):
    """root (at height root_y, on the mesh's axis) -> hips -> chest, all flagged deforming."""
    return Skeleton(np.array([[0.0, root_y, 0.0], [0.0, 1.2, 0.0], [0.0, 2.8, 0.0]]), [-1, 0, 1],
                    names=("root", "hips", "chest"), info={"deforms": [True, True, True]})


def heat(**params):
    return get_registry().create("skinning", "heat", params)


def test_a_root_on_the_floor_under_the_body_gets_no_weight():
    mesh, sk = _body(), _rig(0.0)
    assert placement_roots(sk.joints, sk.parents, deforming_joints(sk), mesh.vertices, mesh.faces).tolist() \
        == [True, False, False]
    rig = heat().run(mesh, sk)
    assert rig.info["placement_roots"] == ["root"]
    W = rig.weights.toarray()
    assert W[:, 0].max() == 0.0
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    # the file's flags decide when asked: the root's bone to the hips then takes the feet
    flagged = heat(placement_roots="as_flagged").run(mesh, sk)
    assert flagged.info["placement_roots"] == [] and flagged.weights.toarray()[:, 0].max() > 0.5


@pytest.mark.parametrize("root_y", [1.0, 0.38])
def test_a_root_inside_the_body_or_at_its_surface_deforms(root_y):
    # inside the body, or just below its lowest point (less than half the flesh's thickness
    # out): the root of a skeleton embedded in the mesh, as skelframe's own pelvis
    mesh, sk = _body(), _rig(root_y)
    assert not placement_roots(sk.joints, sk.parents, None, mesh.vertices, mesh.faces).any()
    assert heat().run(mesh, sk).info["placement_roots"] == []


def test_a_skeleton_of_one_joint_keeps_it():
    mesh = _body()
    sk = Skeleton(np.array([[0.0, -5.0, 0.0]]), [-1], names=("root",))
    assert not placement_roots(sk.joints, sk.parents, None, mesh.vertices, mesh.faces).any()


#: the floor roots the artists' files flag as deforming; every other rig's roots are a pelvis
#: inside the body, a root the file already flags as not deforming, or an IK foot
FLOOR_ROOTS = {"q_trex": ["root"], "q_stegosaurus": ["root"], "fox": ["_rootJoint"]}


SKINNED = ["brainstem", "fox", "godot_mannequiny", "kaykit_manny", "phoenix_bird", "q_bull", "q_dolphin",
           "q_frog", "q_husky", "q_knight", "q_mech_george", "q_spider", "q_stegosaurus", "q_trex",
           "q_woman_witch", "rignet_2982"]


@pytest.mark.parametrize("name", SKINNED)
def test_heat_on_every_artist_rig_weights_every_vertex_and_every_deforming_joint(load_shared, name):
    from _skinning_checks import assert_valid_weights, empty_bone_owners

    mesh, row = load_shared(name)
    sk = read_skeleton(row["truth"])
    rig = heat().run(mesh, sk)
    assert_valid_weights(rig, 4)
    # every joint that deforms and owns a bone moves some vertex; a placement root is reported
    assert empty_bone_owners(rig) == []
    assert rig.info["placement_roots"] == FLOOR_ROOTS.get(name, [])
    found = placement_roots(sk.joints, sk.parents, deforming_joints(sk), mesh.vertices, mesh.faces)
    assert [sk.names[i] for i in np.nonzero(found)[0]] == FLOOR_ROOTS.get(name, [])
