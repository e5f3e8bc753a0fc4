"""Skinning stages (``rigid``, ``heat``), their library (skin_weights, lbs), the pipeline's
skinning step, and the weights as the USD file carries them (read back through UsdSkel,
posed by UsdSkel.BakeSkinning, and in Blender when bpy is importable).
"""
from __future__ import annotations

import json
import types

import numpy as np
import pytest
import scipy.sparse as sp

from _builders import run_result
from _skinning_checks import artist_skeleton, assert_valid_weights, empty_bone_owners
from conftest import EXAMPLE_MESH, icosphere, shared
from skelframe.artifacts import Mesh, Rig, Skeleton
from skelframe.cli import main
from skelframe.errors import ConfigError, StageError
from skelframe.pipeline import Pipeline
from skelframe.registry import get_registry
from skelframe_plugins.lib import lbs
from skelframe_plugins.lib import skin_weights as sw

REG = get_registry()


def stage(name, **params):
    return REG.create("skinning", name, params)


@pytest.fixture(scope="module")
def fox_run(fox):
    """The fox's skelframe skeleton (quadruped template), no skinning."""
    return Pipeline({"skinning": {"name": "none"}, "export": {"formats": ["json"]}}).run(fox, 148)


# -- the stages on the fox and on a many-part mesh ----------------------------------------

@pytest.mark.parametrize("name", ["rigid", "heat"])
def test_every_vertex_is_weighted_and_rows_sum_to_one_on_the_fox(fox_run, name):
    rig = stage(name).run(fox_run.mesh, fox_run.skeleton)
    assert rig.mesh is fox_run.mesh and rig.skeleton is fox_run.skeleton and rig.method == name
    assert_valid_weights(rig, 1 if name == "rigid" else 4)


def test_heat_leaves_no_deforming_bone_empty_on_the_fox(fox_run):
    rig = stage("heat").run(fox_run.mesh, fox_run.skeleton)
    assert empty_bone_owners(rig) == []
    # every leaf (head, hands, toes, tail tip) owns vertices beyond it
    top = rig.weights.max(axis=0).toarray().ravel()
    assert all(top[q] > 0.5 for q in fox_run.skeleton.leaves)


@pytest.mark.parametrize("name", ["rigid", "heat"])
def test_on_a_many_part_mesh(many_parts, name):
    mesh, sk = many_parts
    assert mesh.components[0] == 60
    rig = stage(name).run(mesh, sk)
    assert_valid_weights(rig, 1 if name == "rigid" else 4)
    assert empty_bone_owners(rig) == []
    if name == "heat":
        assert rig.info["rigid_vertices"] == 0          # every part saw a bone
        assert rig.info["max_influences_used"] == 4


def test_joints_that_do_not_deform_get_no_weight(load_shared):
    mesh, _ = load_shared("kaykit_manny")
    sk = artist_skeleton("kaykit_manny")
    off = [q for q, d in enumerate(sk.info["deforms"]) if not d]
    assert off == [0]                                   # the floor root
    for name in ("rigid", "heat"):
        W = stage(name).run(mesh, sk).weights
        assert W[:, off].nnz == 0
        assert_valid_weights(Rig(sk, mesh, W), 4)


@pytest.mark.parametrize("name", ["rigid", "heat"])
def test_the_head_follows_the_head_joint(fox_run, name):
    # vertex 148 lies beyond the head joint along the neck -> head bone: the leaf owns it
    sk = fox_run.skeleton
    head = sk.labels.index("head")
    assert head in sk.leaves
    row = stage(name).run(fox_run.mesh, sk).weights[148].toarray().ravel()
    assert row[head] == row.max() and row[head] > 0.75


def test_heat_is_deterministic_bit_for_bit(many_parts):
    mesh, sk = many_parts
    a = stage("heat").run(mesh, sk).weights
    copy = Mesh(np.array(mesh.vertices), np.array(mesh.faces))
    b = stage("heat").run(copy, sk).weights
    for attr in ("indptr", "indices", "data"):
        assert getattr(a, attr).tobytes() == getattr(b, attr).tobytes()


def test_max_influences_and_min_weight(fox_run):
    rig = stage("heat", max_influences=2, min_weight=0.2).run(fox_run.mesh, fox_run.skeleton)
    assert_valid_weights(rig, 2)
    assert rig.weights.data.min() >= 0.2 - 1e-12 or np.diff(rig.weights.indptr).max() == 1
    one = stage("heat", max_influences=1).run(fox_run.mesh, fox_run.skeleton)
    np.testing.assert_array_equal(one.weights.data, 1.0)


# -- heat on synthetic shapes ---------------------------------------------------------------

def capsule(center=(0.0, 0.0, 0.0), radii=(0.5, 1.6, 0.5), subdiv=3) -> tuple[np.ndarray, np.ndarray]:
    v, f = icosphere(subdiv)
    return v * np.asarray(radii) + np.asarray(center), f


def two_bone_chain(x=0.0) -> Skeleton:
    return Skeleton(np.array([[x, -1.2, 0], [x, 0, 0], [x, 1.2, 0]]), [-1, 0, 1], names=("a", "b", "c"))


def test_a_joint_whose_bone_is_nearest_to_no_vertex_adopts_one():
    # b's bone is 0.001 long, between two long ones on the same line: no vertex of the
    # capsule lies in its band (y 0.3003 to 0.3013), so without adoption b would move nothing
    v, f = capsule()
    assert not ((v[:, 1] >= 0.3003) & (v[:, 1] <= 0.3013)).any()
    sk = Skeleton(np.array([[0, -1.2, 0], [0, 0.3003, 0], [0, 0.3013, 0], [0, 1.2, 0]]), [-1, 0, 1, 2],
                  names=("a", "b", "c", "d"))
    rig = stage("heat").run(Mesh(v, f), sk)
    assert rig.info["adopted"] >= 1
    assert rig.weights.toarray()[:, 1].max() > 0 and empty_bone_owners(rig) == []


def test_heat_falls_off_smoothly_along_a_limb():
    v, f = capsule()
    mesh, sk = Mesh(v, f), two_bone_chain()
    W = stage("heat", min_weight=0.0, max_influences=3).run(mesh, sk).weights.toarray()
    assert W.min() >= 0 and W.max() <= 1 + 1e-12
    band = np.abs(v[:, 1]) < 0.25                       # around the middle joint
    assert np.all((W[band, 0] > 0.05) & (W[band, 0] < 0.95))   # blended, not cut
    # the first joint's weight decreases up the limb (averaged over rings of height)
    rings = np.digitize(v[:, 1], np.linspace(-1.6, 1.6, 9))
    means = [W[rings == r, 0].mean() for r in np.unique(rings)]
    assert all(b <= a + 1e-9 for a, b in zip(means, means[1:]))
    assert W[np.argmin(v[:, 1]), 0] > 0.95
    assert W[np.argmax(v[:, 1])].argmax() == 2          # the tip beyond the last joint: the leaf


def test_each_part_is_solved_on_its_own():
    a_v, a_f = capsule()
    b_v, b_f = capsule(center=(4.0, 0, 0))
    both = Mesh(np.vstack([a_v, b_v]), np.vstack([a_f, b_f + len(a_v)]))
    sk = Skeleton(np.array([[0, -1.2, 0], [0, 0, 0], [0, 1.2, 0], [4, -1.2, 0], [4, 1.2, 0]]),
                  [-1, 0, 1, 0, 3], names=("a", "b", "c", "d", "e"))
    W = stage("heat", min_weight=0.0, max_influences=5).run(both, sk).weights.toarray()
    # the first part alone, the second limb's joints switched off (else they would adopt a vertex)
    off = Skeleton(sk.joints, sk.parents, sk.names, info={"deforms": [True] * 3 + [False] * 2})
    alone = stage("heat", min_weight=0.0, max_influences=5).run(Mesh(a_v, a_f), off).weights.toarray()
    # the second part's heat never reaches the first: same weights as the first part alone
    np.testing.assert_allclose(W[:len(a_v)], alone, atol=1e-9)
    assert W[:len(a_v), 3:].max() == 0 and W[len(a_v):, 1:3].max() == 0


def test_a_part_hidden_from_every_bone_is_looked_at_alone():
    body_v, body_f = capsule()
    shell_v, shell_f = capsule(center=(3.0, 0, 0), radii=(0.6, 0.6, 0.6), subdiv=2)
    core_v, core_f = capsule(center=(3.0, 0, 0), radii=(0.2, 0.2, 0.2), subdiv=2)
    parts = [(body_v, body_f), (shell_v, shell_f), (core_v, core_f)]
    start = np.cumsum([0] + [len(p[0]) for p in parts])
    mesh = Mesh(np.vstack([p[0] for p in parts]), np.vstack([p[1] + s for p, s in zip(parts, start)]))
    sk = two_bone_chain()
    rigid = stage("rigid").run(mesh, sk).weights
    # blocked by every triangle (the default), the shell and the core (inside the shell) see
    # no bone: each is then looked at alone, blocked by its own triangles, and heated
    rig = stage("heat").run(mesh, sk)
    assert rig.info["hidden_parts"] == 2 and rig.info["rigid_vertices"] == 0
    assert np.diff(rig.weights.indptr)[: start[1]].max() > 1          # the body is smooth
    # blocked by its own part only everywhere: the two hidden parts get the same weights
    own = stage("heat", visibility="part").run(mesh, sk)
    assert own.info["hidden_parts"] == 0 and own.info["rigid_vertices"] == 0
    outer = slice(start[1], start[3])
    np.testing.assert_allclose(rig.weights[outer].toarray(), own.weights[outer].toarray(), atol=1e-12)
    assert (rig.weights[outer] != rigid[outer]).nnz > 0               # smooth, not the rigid fallback
    # the library's fallback with a visibility test that sees nothing for the core
    table = sw.BoneTable(sk.joints, sk.parents)
    see_all = sw.segment_visibility(mesh.vertices, mesh.faces, mesh.components[1])
    core = np.zeros(mesh.n_vertices, bool)
    core[start[2]:] = True

    def blind_core(i, x):
        return see_all(i, x) & ~core[i]

    from skelframe_plugins.lib.laplacian import laplacian

    W, info = sw.heat_weights(laplacian(mesh), sw.barycentric_mass(mesh.vertices, mesh.faces),
                              mesh.vertices, table, blind_core, mesh.components)
    assert info["rigid_components"] == 1 and info["rigid_vertices"] == core.sum()
    np.testing.assert_array_equal(W[core], rigid[core].toarray())
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)


def test_a_mesh_without_faces_is_bound_rigidly():
    pts = np.array([[0, -0.5, 0.1], [0, 0.5, 0.1], [0, 2.0, 0]], float)
    rig = stage("heat").run(Mesh(pts, np.zeros((0, 3), np.int64)), two_bone_chain())
    assert rig.weights.toarray().tolist() == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]


# -- parameters and inputs ---------------------------------------------------------------------

@pytest.mark.parametrize("params", [
    {"max_influences": 0}, {"max_influences": 2.5}, {"max_influences": True}, {"max_influences": "4"},
    {"min_weight": -0.1}, {"min_weight": 0.5}, {"min_weight": float("nan")}, {"c": 0}, {"c": -1},
    {"c": float("inf")}, {"visibility": "rays"}, {"laplacian": "uniform"}, {"solver": "spsolve"},
])
def test_bad_heat_parameters_are_config_errors(params):
    with pytest.raises(ConfigError, match=r"^skinning\.\w+ must be "):
        stage("heat", **params)


def test_bad_config_is_a_config_error_before_any_work():
    with pytest.raises(ConfigError, match="skinning.max_influences must be"):
        Pipeline({"skinning": {"name": "heat", "max_influences": 0}})
    with pytest.raises(ConfigError, match="unknown parameter for skinning stage 'rigid': max_influences"):
        Pipeline({"skinning": {"name": "rigid", "max_influences": 2}})
    with pytest.raises(ConfigError, match="unknown skinning stage 'smooth'"):
        Pipeline({"skinning": {"name": "smooth"}})
    with pytest.raises(ConfigError, match="takes no parameters"):
        Pipeline({"skinning": {"name": "none", "max_influences": 2}})


@pytest.mark.parametrize("name", ["rigid", "heat"])
def test_bad_input_is_a_one_line_stage_error(fox, name):
    sk = two_bone_chain()
    with pytest.raises(StageError, match="deforms"):
        stage(name).run(fox, Skeleton(sk.joints, sk.parents, info={"deforms": [False] * 3}))
    with pytest.raises(StageError, match="non-finite"):
        stage(name).run(fox, Skeleton(np.full((3, 3), np.nan), sk.parents))


def test_a_rig_checks_the_shape_of_its_weights(fox):
    sk = two_bone_chain()
    with pytest.raises(ValueError, match=r"\(290, 3\)"):
        Rig(sk, fox, sp.csr_matrix((290, 4)))
    with pytest.raises(ValueError, match="sparse"):
        Rig(sk, fox, np.zeros((290, 3)))


# -- the library ----------------------------------------------------------------------------------

def test_limit_influences_keeps_the_largest_with_stable_ties():
    W = np.array([[0.25, 0.25, 0.25, 0.25], [0.5, 0.005, 0.3, 0.195], [0, 0, 0, 1.0]])
    out = sw.limit_influences(W, max_influences=2, min_weight=0.01).toarray()
    np.testing.assert_allclose(out, [[0.5, 0.5, 0, 0], [0.5 / 0.8, 0, 0.3 / 0.8, 0], [0, 0, 0, 1]])
    out = sw.limit_influences(W, max_influences=4, min_weight=0.01).toarray()
    np.testing.assert_allclose(out[1], np.array([0.5, 0, 0.3, 0.195]) / 0.995)


def test_the_leaf_rule_and_the_bone_owners():
    C = np.array([[0, 0, 0], [0, 1, 0], [0, 2, 0], [1, 1, 0]], float)
    P = np.array([-1, 0, 1, 1])
    table = sw.BoneTable(C, P)
    assert table.bone.tolist() == [[0, 1], [1, 2], [1, 3]]
    assert table.owner.tolist() == [0, 1, 1] and table.tip.tolist() == [0, 2, 3]
    pts = np.array([[0, 0.5, 0.1], [0, 1.5, 0.1], [0, 2.5, 0], [1.5, 1, 0], [0, -1, 0]])
    assert sw.rigid_joint(pts, table).tolist() == [0, 1, 2, 3, 0]
    # a root that does not deform has no bone: the segment from it is not a bone of the body
    no_root = sw.BoneTable(C, P, deforms=[False, True, True, True])
    assert no_root.bone.tolist() == [[1, 2], [1, 3]] and no_root.owner.tolist() == [1, 1]
    assert sw.rigid_joint(pts, no_root).tolist() == [1, 1, 2, 3, 1]
    # a deforming leaf hung from a joint that does not deform (a game rig's IK foot) is a point bone
    C2 = np.array([[0, 0, 0], [0, 1, 0], [0, 2, 0], [1, 0, 0]], float)
    feet = sw.BoneTable(C2, [-1, 0, 1, 0], deforms=[False, True, True, True])
    assert feet.bone.tolist() == [[1, 2], [3, 3]] and feet.owner.tolist() == [1, 3]
    assert feet.tip.tolist() == [2, 3]
    assert sw.rigid_joint(np.array([[1.1, 0.1, 0], [0, 1.2, 0], [0, 3, 0]]), feet).tolist() == [3, 1, 2]


def test_lbs_matches_a_hand_computed_pose():
    C = np.array([[0, 0, 0], [0, 1, 0]], float)
    bind = np.tile(np.eye(4), (2, 1, 1))
    bind[:, 3, :3] = C
    local = np.tile(np.eye(4), (2, 1, 1))
    local[0, :3, :3] = lbs.rotation_matrix([0, 0, 1], np.pi / 2)     # the root turns 90 degrees
    local[1, 3, :3] = [0, 1, 0]
    pose = lbs.world_transforms(local, [-1, 0])
    T = lbs.skinning_transforms(bind, pose)
    p = np.array([[0, 2, 0], [0.0, 0.5, 0]])
    # about z by +90 degrees: (0, 2) -> (-2, 0), whichever joint it follows (no joint turns alone)
    np.testing.assert_allclose(lbs.linear_blend_skinning(p, np.array([[0, 1.0], [1.0, 0]]), T),
                               [[-2, 0, 0], [-0.5, 0, 0]], atol=1e-12)
    half = lbs.linear_blend_skinning(p, sp.csr_matrix([[0.5, 0.5], [0.5, 0.5]]), T)
    np.testing.assert_allclose(half, [[-2, 0, 0], [-0.5, 0, 0]], atol=1e-12)


# -- the pipeline and the command line ---------------------------------------------------------

def test_the_pipeline_records_the_skinning(fox):
    res = Pipeline({"skinning": {"name": "heat", "max_influences": 3},
                    "export": {"formats": ["json"]}}).run(fox, 148)
    assert res.config["skinning"] == {"name": "heat", **stage("heat", max_influences=3).get_params()}
    assert "skinning" in res.timings and res.info["skinning"]["max_influences_used"] == 3
    assert res.rig.mesh is res.mesh and res.rig.skeleton is res.skeleton
    assert_valid_weights(res.rig, 3)
    none = Pipeline({"skinning": {"name": "none"}, "export": {"formats": ["json"]}}).run(fox, 148)
    assert none.config["skinning"] == {"name": "none"} and "skinning" not in none.timings
    assert none.rig.weights is None and none.rig.skeleton is none.skeleton
    default = Pipeline({"export": {"formats": ["json"]}}).run(fox, 148)
    assert default.config["skinning"]["name"] == "rigid"
    # a result built by hand binds without weights, as before
    assert run_result(fox, none.skeleton).rig.weights is None


def test_the_command_line_sets_and_lists_skinning(tmp_path, capsys):
    from pxr import Usd, UsdSkel

    out = tmp_path / "out"
    code = main(["run", str(EXAMPLE_MESH), "--head", "148", "-o", str(out), "--export", "json,usd",
                 "--set", "skinning.name=heat", "--set", "skinning.max_influences=2"])
    _, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads((out / "skeleton.json").read_text())
    assert doc["config"]["skinning"]["name"] == "heat" and doc["config"]["skinning"]["max_influences"] == 2
    assert "skinning" in doc["timings"]
    usd = Usd.Stage.Open(str(out / "skeleton.usda"))
    binding = UsdSkel.BindingAPI(usd.GetDefaultPrim().GetChild("Mesh"))
    assert binding.GetJointIndicesPrimvar().GetElementSize() == 2
    assert usd.GetRootLayer().customLayerData["skelframe"]["skinning"] == "heat"

    for sets, message in [(["skinning.name=heat", "skinning.max_influences=0"], "skinning.max_influences must be"),
                          # the default stage, rigid, takes no max_influences
                          (["skinning.max_influences=2"], "unknown parameter for skinning stage 'rigid'")]:
        code = main(["run", str(EXAMPLE_MESH), "--head", "148", "-o", str(tmp_path / "bad"), "--export", "json",
                     *[x for item in sets for x in ("--set", item)]])
        _, err = capsys.readouterr()
        assert code == 2 and err.strip().count("\n") == 0 and message in err, err
    assert not (tmp_path / "bad").exists()

    assert main(["plugins"]) == 0
    listing = capsys.readouterr().out
    section = listing.split("skinning:")[1].split("exporter:")[0]
    assert "heat" in section and "rigid" in section and "max_influences=4" in section


# -- USD: the weights in the file, read back and posed -----------------------------------------

@pytest.fixture(scope="module")
def fox_heat(fox_run):
    """The fox run with heat weights, as a RunResult."""
    rig = stage("heat").run(fox_run.mesh, fox_run.skeleton)
    return types.SimpleNamespace(**{**fox_run.__dict__, "rig": rig})


def written_influences(W: sp.csr_matrix, k: int):
    """What the file must hold: per vertex its joints by decreasing weight, padded with 0 / 0."""
    W = W.toarray()
    idx = np.zeros((len(W), k), int)
    wt = np.zeros((len(W), k))
    for i, row in enumerate(W):
        nz = np.nonzero(row)[0]
        order = sorted(nz, key=lambda q: (-row[q], q))
        idx[i, :len(order)] = order
        wt[i, :len(order)] = row[order]
    return idx, wt


def test_usd_carries_the_weights(tmp_path, fox_heat):
    from test_export_usd import read_back, validation_errors
    from pxr import UsdGeom
    from skelframe_plugins.exporters.usd import UsdExporter

    path = tmp_path / "s.usda"
    UsdExporter().write(fox_heat, path)
    stage_, query, skinning = read_back(path)
    assert validation_errors(stage_) == []
    k = int(np.diff(fox_heat.rig.weights.indptr).max())
    assert k == 4 and skinning.GetNumInfluencesPerComponent() == k
    assert skinning.GetInterpolation() == UsdGeom.Tokens.vertex
    idx, wt = skinning.ComputeJointInfluences()
    want_idx, want_wt = written_influences(fox_heat.rig.weights, k)
    np.testing.assert_array_equal(np.array(idx).reshape(-1, k), want_idx)
    np.testing.assert_allclose(np.array(wt).reshape(-1, k), want_wt, rtol=0, atol=1e-7)
    np.testing.assert_allclose(np.array(wt).reshape(-1, k).sum(axis=1), 1.0, atol=1e-6)
    rec = stage_.GetRootLayer().customLayerData["skelframe"]
    assert rec["binding"] == "skin_weights" and rec["skinning"] == "heat" and rec["influences"] == k
    assert "heat" in stage_.GetRootLayer().documentation
    # leaf names are unique (Blender names vertex groups by the last element of the path)
    leaves = [t.split("/")[-1] for t in query.GetJointOrder()]
    assert len(set(leaves)) == len(leaves)


def test_usd_bake_skinning_matches_numpy_lbs(tmp_path, fox_heat):
    """A test pose authored as a SkelAnimation: UsdSkel's baked points = skelframe's LBS."""
    from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt
    from skelframe_plugins.exporters.usd import UsdExporter

    path = tmp_path / "s.usda"
    UsdExporter().write(fox_heat, path)
    usd = Usd.Stage.Open(str(path))
    root = UsdSkel.Root(usd.GetDefaultPrim())
    skel = UsdSkel.Skeleton(root.GetPrim().GetChild("Skeleton"))
    sk = fox_heat.skeleton
    rng = np.random.default_rng(3)
    axes, degrees = rng.normal(size=(sk.n_joints, 3)), rng.uniform(-40, 40, sk.n_joints)
    local = np.tile(np.eye(4), (sk.n_joints, 1, 1))
    quats, moves = [], []
    for q in range(sk.n_joints):
        rot = Gf.Rotation(Gf.Vec3d(*axes[q]), float(degrees[q]))
        local[q, :3, :3] = lbs.rotation_matrix(axes[q], np.radians(degrees[q]))
        np.testing.assert_allclose(np.array(Gf.Matrix4d().SetRotate(rot))[:3, :3], local[q, :3, :3], atol=1e-12)
        t = sk.joints[q] - (sk.joints[sk.parents[q]] if sk.parents[q] >= 0 else 0.0)
        local[q, 3, :3] = t
        quats.append(Gf.Quatf(rot.GetQuat()))
        moves.append(Gf.Vec3f(*t.tolist()))
    anim = UsdSkel.Animation.Define(usd, root.GetPath().AppendChild("Pose"))
    anim.CreateJointsAttr(skel.GetJointsAttr().Get())
    anim.CreateRotationsAttr().Set(Vt.QuatfArray(quats), 1.0)
    anim.CreateTranslationsAttr().Set(Vt.Vec3fArray(moves), 1.0)
    anim.CreateScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * sk.n_joints), 1.0)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    assert UsdSkel.BakeSkinning(root, Gf.Interval(1.0, 1.0))
    baked = np.array(UsdGeom.Mesh(root.GetPrim().GetChild("Mesh")).GetPointsAttr().Get(1.0), float)

    bind = np.tile(np.eye(4), (sk.n_joints, 1, 1))
    bind[:, 3, :3] = sk.joints
    T = lbs.skinning_transforms(bind, lbs.world_transforms(local, sk.parents))
    mine = lbs.linear_blend_skinning(fox_heat.mesh.vertices, fox_heat.rig.weights, T)
    size = fox_heat.mesh.scale
    assert np.abs(baked - fox_heat.mesh.vertices).max() > 0.1 * size        # it did move
    np.testing.assert_allclose(baked, mine, rtol=0, atol=1e-5 * size)


def test_blender_imports_every_vertex_in_its_groups(tmp_path, fox_heat):
    try:
        import bpy
    except ImportError as exc:
        pytest.skip(f"bpy (Blender as a Python module, ~1 GB) is not installed: {exc}")
    from pxr import Tf
    from skelframe_plugins.exporters import usd as export_usd

    path = tmp_path / "fox.usda"
    export_usd.UsdExporter().write(fox_heat, path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert bpy.ops.wm.usd_import(filepath=str(path), import_skeletons=True) == {"FINISHED"}
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    assert len(meshes) == 1
    obj = meshes[0]
    sk = fox_heat.skeleton
    leaf = [t.split("/")[-1] for t in export_usd.joint_tokens(sk.names, sk.parents, Tf.MakeValidIdentifier)]
    group_joint = {g.index: leaf.index(g.name) for g in obj.vertex_groups}
    W = fox_heat.rig.weights.toarray()
    assert len(obj.data.vertices) == len(W)
    for v in obj.data.vertices:
        assert len(v.groups) >= 1, f"vertex {v.index} is in no group"
        got = np.zeros(sk.n_joints)
        for g in v.groups:
            got[group_joint[g.group]] = g.weight
        np.testing.assert_allclose(got, W[v.index], atol=1e-5)


def test_usd_of_the_default_rigid_stage(tmp_path, fox_run):
    from test_export_usd import read_back, validation_errors
    from skelframe_plugins.exporters.usd import UsdExporter
    from skelframe_plugins.lib.binding import rigid_binding

    sk = fox_run.skeleton
    rig = stage("rigid").run(fox_run.mesh, sk)
    UsdExporter().write(types.SimpleNamespace(**{**fox_run.__dict__, "rig": rig}), tmp_path / "s.usda")
    stage_, _, skinning = read_back(tmp_path / "s.usda")
    assert validation_errors(stage_) == []
    assert skinning.GetNumInfluencesPerComponent() == 1
    idx, wt = skinning.ComputeJointInfluences()
    # the same joints as the exporter's own rigid fallback (skinning.name = "none")
    np.testing.assert_array_equal(np.array(idx), rigid_binding(fox_run.mesh.vertices, sk.joints, sk.parents))
    np.testing.assert_array_equal(np.array(wt), 1.0)
    assert stage_.GetRootLayer().customLayerData["skelframe"]["skinning"] == "rigid"


def test_a_leaf_owns_the_part_its_bone_points_into():
    v, f = icosphere(3)                               # the unit sphere
    C = np.array([[-0.8, 0, 0], [-0.2, 0, 0]], float)
    table = sw.extend_leaves(sw.BoneTable(C, [-1, 0]), v, f)
    # the leaf's line, continued from the leaf to the surface (a polyhedron just inside r = 1)
    assert table.bone[-1].tolist() == [1, 1] and table.owner[-1] == 1
    np.testing.assert_allclose(table.a[-1], C[1])
    assert 0.97 < table.b[-1, 0] <= 1.0 and np.allclose(table.b[-1, 1:], 0, atol=1e-6)
    # another bone near its way: the leaf's part ends where that bone is nearer than the leaf
    C = np.array([[-0.8, 0, 0], [-0.2, 0, 0], [-0.8, 0.5, 0], [0.8, 0.5, 0]], float)
    table = sw.extend_leaves(sw.BoneTable(C, [-1, 0, -1, 2]), v, f)
    ext = np.nonzero(table.bone[:, 0] == table.bone[:, 1])[0]
    tip = table.b[ext[table.owner[ext] == 1][0]]
    # past x = 0.3 the segment y = 0.5 is nearer than the leaf at x = -0.2 (both 0.5 away there)
    assert 0.25 < tip[0] <= 0.3
    # a leaf pointing out of the mesh from outside it adds nothing
    C = np.array([[0.9, 0, 0], [1.5, 0, 0]], float)
    assert sw.extend_leaves(sw.BoneTable(C, [-1, 0]), v, f).n_bones == 1
