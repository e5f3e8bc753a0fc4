"""The USD exporter, read back through pxr's own readers (UsdValidation, UsdSkel.Cache).

The validators do not catch a bind/rest transform count that differs from the joints, nor a
joint token that silently makes a joint a root, so the read-back tests assert joints,
parents, counts and world positions explicitly.
"""
from __future__ import annotations

import types

import numpy as np
import pytest
import scipy.sparse as sp

from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, UsdValidation

from _builders import chain_skeleton, fox_skeleton, run_result
from conftest import icosphere
from skelframe.outputs import RECORD
from skelframe.artifacts import Mesh, Rig, Skeleton
from skelframe.errors import ConfigError, StageError
from skelframe_plugins.lib import axes, binding
from skelframe_plugins.exporters import usd as export_usd
from skelframe_plugins.exporters.usd import UsdExporter
from skelframe_plugins.lib.axes import convert_points


@pytest.fixture(scope="module")
def fox_result(fox):
    return run_result(fox, fox_skeleton())


def validation_errors(stage) -> list:
    ctx = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    return [e for e in ctx.Validate(stage)
            if e.GetType() in (UsdValidation.ValidationErrorType.Error, UsdValidation.ValidationErrorType.Warn)]


def read_back(path):
    """(stage, skeleton query, skinning query) through UsdSkel.Cache, as a DCC would.

    Keep the stage referenced while using the queries: they die with it.
    """
    stage = Usd.Stage.Open(str(path))
    root = UsdSkel.Root(stage.GetDefaultPrim())
    assert root, "the defaultPrim must be the SkelRoot"
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.TraverseInstanceProxies())
    bindings = cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies())
    assert len(bindings) == 1
    query = cache.GetSkelQuery(bindings[0].GetSkeleton())
    targets = bindings[0].GetSkinningTargets()
    assert len(targets) == 1
    return stage, query, targets[0]


def world_positions(query) -> np.ndarray:
    """(j, 3) joint world positions computed by UsdSkel from the rest transforms."""
    xf = UsdGeom.XformCache()
    return np.array([m.ExtractTranslation() for m in query.ComputeJointWorldTransforms(xf, True)])


# -- reading back with pxr -------------------------------------------------------------

@pytest.mark.parametrize("ext", ["usda", "usdc"])
def test_round_trip_through_usdskel(tmp_path, fox_result, ext):
    sk = fox_result.skeleton
    path = tmp_path / f"skeleton.{ext}"
    UsdExporter().write(fox_result, path)
    stage, query, skinning = read_back(path)
    assert validation_errors(stage) == []

    skel = query.GetSkeleton()
    topo = query.GetTopology()
    assert len(query.GetJointOrder()) == sk.n_joints
    assert topo.GetNumJoints() == sk.n_joints
    assert list(topo.GetParentIndices()) == sk.parents.tolist()
    assert int(np.sum(np.array(topo.GetParentIndices()) < 0)) == 1   # one root, not many
    assert list(skel.GetJointNamesAttr().Get()) == list(sk.names)
    bind = skel.GetBindTransformsAttr().Get()
    rest = skel.GetRestTransformsAttr().Get()
    assert len(bind) == len(rest) == sk.n_joints
    # the mesh's own coordinates, exactly (the transforms are doubles)
    np.testing.assert_array_equal(np.array([m.ExtractTranslation() for m in bind]), sk.joints)
    np.testing.assert_allclose(world_positions(query), sk.joints, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        np.array([m.ExtractTranslation() for m in query.GetJointWorldBindTransforms()]), sk.joints,
        rtol=0, atol=0)

    # the bound mesh: the input mesh, one rigid influence per vertex
    mesh = UsdGeom.Mesh(skinning.GetPrim())
    pts = np.array(mesh.GetPointsAttr().Get())
    np.testing.assert_array_equal(pts, fox_result.mesh.vertices.astype(np.float32))
    np.testing.assert_array_equal(np.array(mesh.GetFaceVertexIndicesAttr().Get()),
                                  fox_result.mesh.faces.reshape(-1))
    assert skinning.GetNumInfluencesPerComponent() == 1
    assert skinning.GetInterpolation() == UsdGeom.Tokens.vertex
    assert skinning.GetGeomBindTransform() == Gf.Matrix4d(1.0)
    idx, wt = skinning.ComputeJointInfluences()
    expected = binding.rigid_binding(fox_result.mesh.vertices, sk.joints, sk.parents)
    np.testing.assert_array_equal(np.array(idx), expected)
    np.testing.assert_array_equal(np.array(wt), np.ones(fox_result.mesh.n_vertices))


def test_rest_transforms_are_local(tmp_path, fox_result):
    sk = fox_result.skeleton
    UsdExporter().write(fox_result, tmp_path / "s.usda")
    stage, query, _ = read_back(tmp_path / "s.usda")
    rest = np.array([m.ExtractTranslation() for m in query.GetSkeleton().GetRestTransformsAttr().Get()])
    local = sk.joints.copy()
    local[1:] -= sk.joints[sk.parents[1:]]
    np.testing.assert_array_equal(rest, local)


def test_stage_metadata_and_documentation(tmp_path, fox_result):
    UsdExporter().write(fox_result, tmp_path / "s.usda")
    stage = Usd.Stage.Open(str(tmp_path / "s.usda"))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.HasAuthoredMetadata("metersPerUnit")
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/fox")
    layer = stage.GetRootLayer()
    assert "rigid" in layer.documentation.lower() and "nearest bone" in layer.documentation
    assert "rigid" in stage.GetDefaultPrim().GetDocumentation().lower()
    rec = layer.customLayerData["skelframe"]
    assert rec["coordinates"] == "mesh" and rec["scale"] == 1.0
    assert rec["binding"] == "rigid_nearest_bone" and rec["bone_to_joint"] == "parent"
    assert rec["up_axis"] == rec["source_up_axis"] == "Y"


def test_scale_and_up_axis_convert_and_are_recorded(tmp_path, fox_result):
    sk = fox_result.skeleton
    path = tmp_path / "s.usda"
    UsdExporter(up_axis="Z", scale=0.01, meters_per_unit=1.0, default_prim="Fox").write(fox_result, path)
    stage, query, skinning = read_back(path)
    assert validation_errors(stage) == []
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert stage.GetDefaultPrim().GetName() == "Fox"
    world = world_positions(query)
    # an actual rotation: the old height (y) is the new z, and lengths scale by 0.01
    np.testing.assert_allclose(world[:, 2], 0.01 * sk.joints[:, 1], atol=1e-12)
    np.testing.assert_allclose(world[:, 1], -0.01 * sk.joints[:, 2], atol=1e-12)
    np.testing.assert_allclose(world, convert_points(sk.joints, 0.01, "Y", "Z"), atol=1e-12)
    pts = np.array(UsdGeom.Mesh(skinning.GetPrim()).GetPointsAttr().Get())
    np.testing.assert_allclose(pts, convert_points(fox_result.mesh.vertices, 0.01, "Y", "Z"), atol=1e-6)
    rec = stage.GetRootLayer().customLayerData["skelframe"]
    assert rec["coordinates"] == "converted" and rec["scale"] == 0.01
    assert rec["source_up_axis"] == "Y" and rec["up_axis"] == "Z"
    assert rec["axis_mapping"] == "(x, y, z) -> (x, -z, y)"


def test_axis_conversion_is_a_proper_rotation():
    for src in "YZ":
        for dst in "YZ":
            r = axes.axis_conversion(src, dst)
            np.testing.assert_allclose(r @ r.T, np.eye(3))
            assert np.linalg.det(r) == pytest.approx(1.0)
    up = {"Y": [0, 1, 0], "Z": [0, 0, 1]}
    np.testing.assert_array_equal(axes.axis_conversion("Y", "Z") @ up["Y"], up["Z"])
    np.testing.assert_array_equal(axes.axis_conversion("Z", "Y") @ up["Z"], up["Y"])
    p = np.random.default_rng(0).normal(size=(5, 3))
    np.testing.assert_array_equal(convert_points(p), p)
    np.testing.assert_allclose(convert_points(convert_points(p, 2.0, "Y", "Z"), 0.5, "Z", "Y"), p)


def test_names_with_dots_spaces_colons_survive(tmp_path, fox):
    names = ("root", "arm.L", "hand:L tip", "arm:L", "3rd finger")
    c = np.array([[0, 0, 0], [0, 1, 0], [0.5, 2, 0.25], [1, 1, 0], [1, 2, 0]], float)
    sk = Skeleton(c, [-1, 0, 1, 0, 3], names=names)
    UsdExporter().write(run_result(fox, sk), tmp_path / "s.usda")
    stage, query, _ = read_back(tmp_path / "s.usda")
    assert validation_errors(stage) == []
    tokens = list(query.GetJointOrder())
    assert all(Sdf.Path.IsValidPathString(t) for t in tokens)
    leaves = [t.split("/")[-1] for t in tokens]
    assert len(set(leaves)) == len(leaves)           # arm.L and arm:L both sanitise to arm_L
    assert list(query.GetTopology().GetParentIndices()) == [-1, 0, 1, 0, 3]
    assert list(query.GetSkeleton().GetJointNamesAttr().Get()) == list(names)
    np.testing.assert_array_equal(world_positions(query), c)


def test_mesh_is_the_input_not_the_repaired_proxy(tmp_path, fox):
    v, f = icosphere(1)
    proxy = Mesh(v * 50.0, f)
    UsdExporter().write(run_result(fox, fox_skeleton(), work_mesh=proxy), tmp_path / "s.usda")
    stage, _, skinning = read_back(tmp_path / "s.usda")
    pts = np.array(UsdGeom.Mesh(skinning.GetPrim()).GetPointsAttr().Get())
    assert pts.shape == (fox.n_vertices, 3)


def test_skin_weights_from_a_rig_are_used(tmp_path, fox):
    sk = chain_skeleton(("a", "b", "c"))
    n = fox.n_vertices
    rows = np.repeat(np.arange(n), 2)
    cols = np.tile([0, 1], n)
    w = sp.csr_matrix((np.full(2 * n, 0.5), (rows, cols)), shape=(n, 3))
    result = types.SimpleNamespace(skeleton=sk, mesh=fox, rig=Rig(sk, fox, w))
    stage = export_usd.build_stage(result)
    stage.GetRootLayer().Export(str(tmp_path / "s.usda"))
    stage, _, skinning = read_back(tmp_path / "s.usda")
    assert validation_errors(stage) == []
    assert skinning.GetNumInfluencesPerComponent() == 2
    idx, wt = skinning.ComputeJointInfluences()
    np.testing.assert_array_equal(np.array(idx), cols)
    np.testing.assert_allclose(np.array(wt), 0.5)
    assert stage.GetRootLayer().customLayerData["skelframe"]["binding"] == "skin_weights"


# -- formats, parameters, atomicity ----------------------------------------------------

def test_format_follows_extension_or_parameter(tmp_path, fox_result):
    assert UsdExporter().filename == "skeleton.usda"
    assert UsdExporter(format="usdc").filename == "skeleton.usdc"
    UsdExporter().write(fox_result, tmp_path / "a.usdc")
    UsdExporter(format="usdc").write(fox_result, tmp_path / "b.usd")
    UsdExporter(format="usda").write(fox_result, tmp_path / "c.usd")
    UsdExporter(format="usdc").write(fox_result, tmp_path / "d.usda")   # the name wins
    assert (tmp_path / "a.usdc").read_bytes().startswith(b"PXR-USDC")
    assert (tmp_path / "b.usd").read_bytes().startswith(b"PXR-USDC")
    assert (tmp_path / "c.usd").read_bytes().startswith(b"#usda 1.0")
    assert (tmp_path / "d.usda").read_bytes().startswith(b"#usda 1.0")
    for name in ("b.usd", "c.usd"):
        stage, query, _ = read_back(tmp_path / name)
        assert list(query.GetTopology().GetParentIndices()) == fox_result.skeleton.parents.tolist()


@pytest.mark.parametrize("params", [{"format": "fbx"}, {"up_axis": "X"}, {"source_up_axis": "y"},
                                    {"scale": 0}, {"scale": float("nan")}, {"meters_per_unit": -1},
                                    {"default_prim": "has space"}])
def test_bad_parameters_fail_clearly(params):
    with pytest.raises(ConfigError):
        UsdExporter(**params).validate()


def test_params_round_trip():
    e = UsdExporter(format="usdc", up_axis="Z", scale=0.01)
    assert type(e)(**e.get_params()).get_params() == e.get_params()


def test_failed_write_leaves_no_partial_file(tmp_path, fox_result, monkeypatch):
    target = tmp_path / "skeleton.usda"

    def half_written(self, path, *args, **kwargs):
        with open(path, "w") as fh:
            fh.write("#usda 1.0\n(\n")          # a truncated file ...
        raise OSError("disk full")                # ... then the writer dies

    monkeypatch.setattr(Sdf.Layer, "Export", half_written)
    with pytest.raises(OSError, match="disk full"):
        UsdExporter().write(fox_result, target)
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_the_previous_file(tmp_path, fox_result, monkeypatch):
    target = tmp_path / "skeleton.usda"
    target.write_text("previous")
    monkeypatch.setattr(Sdf.Layer, "Export", lambda self, path, *a, **k: False)
    with pytest.raises(StageError):
        UsdExporter().write(fox_result, target)
    assert target.read_text() == "previous"
    assert [p.name for p in tmp_path.iterdir()] == ["skeleton.usda"]


def test_validators_are_live(tmp_path):
    """A deliberately bad stage is flagged, so 'no error' above is not vacuous."""
    stage = Usd.Stage.CreateInMemory()
    mesh = UsdGeom.Mesh.Define(stage, "/Model/Mesh")       # skel primvars without BindingAPI
    mesh.GetPrim().CreateAttribute("primvars:skel:jointIndices", Sdf.ValueTypeNames.IntArray).Set([0])
    assert validation_errors(stage) != []


# -- rigid binding (plugins/lib/binding.py) -------------------------------------------------

def test_point_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(7)
    p = rng.normal(size=(40, 3))
    a = rng.normal(size=(6, 3))
    b = rng.normal(size=(6, 3))
    b[2] = a[2]                                     # a zero-length segment is a point
    t = np.linspace(0, 1, 4001)
    samples = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
    brute = np.linalg.norm(p[:, None, None, :] - samples[None], axis=-1).min(axis=2)
    np.testing.assert_allclose(binding.point_segment_distances(p, a, b), brute, atol=2e-3)
    np.testing.assert_allclose(binding.point_segment_distances(p, a[2:3], b[2:3])[:, 0],
                               np.linalg.norm(p - a[2], axis=1))


def test_rigid_binding_maps_a_bone_to_its_parent_joint(monkeypatch):
    c = np.array([[0, 0, 0], [0, 1, 0], [0, 2, 0], [1, 1, 0], [2, 1, 0]], float)
    parents = np.array([-1, 0, 1, 1, 3])
    pts = np.array([[0.05, 0.5, 0], [0, 1.8, 0.05], [1.5, 1.05, 0], [2.5, 1.0, 0], [0, -1, 0]])
    # (0, 1.8) lies on the bone 1 -> 2 before the leaf 2: the parent 1; (2.5, 1) lies beyond the
    # leaf 4 along the bone 3 -> 4: the leaf owns it
    expected = [0, 1, 3, 4, 0]
    assert binding.rigid_binding(pts, c, parents).tolist() == expected
    monkeypatch.setattr(binding, "CHUNK", 2)        # chunked evaluation gives the same answer
    assert binding.rigid_binding(pts, c, parents).tolist() == expected
    assert binding.rigid_binding(pts, c[:1], [-1]).tolist() == [0] * 5
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        binding.rigid_binding(pts[:, :2], c, parents)


# -- Blender (optional) ----------------------------------------------------------------

def test_blender_imports_the_armature(tmp_path, fox_result):
    bpy = pytest.importorskip("bpy")
    sk = fox_result.skeleton
    expected = convert_points(sk.joints, 1.0, "Y", "Z")      # Blender is Z-up
    for up in ("Y", "Z"):
        path = tmp_path / f"fox_{up}.usda"
        UsdExporter(up_axis=up).write(fox_result, path)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        assert bpy.ops.wm.usd_import(filepath=str(path), import_skeletons=True) == {"FINISHED"}
        arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
        assert len(arms) == 1
        arm = arms[0]
        bones = arm.data.bones
        assert len(bones) == sk.n_joints
        tokens = export_usd.joint_tokens(sk.names, sk.parents, Tf.MakeValidIdentifier)
        heads = np.array([list(arm.matrix_world @ bones[t.split("/")[-1]].head_local) for t in tokens])
        np.testing.assert_allclose(heads, expected, atol=1e-4 * fox_result.mesh.scale)
        for i, t in enumerate(tokens):
            p = bones[t.split("/")[-1]].parent
            assert (p.name if p else None) == (tokens[sk.parents[i]].split("/")[-1] if sk.parents[i] >= 0 else None)
        meshes = [o for o in bpy.data.objects if o.type == "MESH"]
        assert len(meshes) == 1 and any(m.type == "ARMATURE" for m in meshes[0].modifiers)
        assert all(len(v.groups) == 1 and v.groups[0].weight == 1.0 for v in meshes[0].data.vertices)


def test_pipeline_export_is_all_or_nothing(tmp_path, fox_result, monkeypatch):
    """USD succeeds, BVH dies halfway: the output folder gets neither file, nor a staging dir."""
    from skelframe.pipeline import Pipeline
    from skelframe_plugins.exporters import bvh as export_bvh

    # only export() is exercised, so build the pipeline without the other stages
    from skelframe.registry import get_registry

    pipe = object.__new__(Pipeline)
    pipe.registry = get_registry()
    pipe._exporters = {"usd": UsdExporter(), "bvh": export_bvh.BvhExporter()}

    def dies(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(export_bvh, "bvh_document", dies)
    out = tmp_path / "out"
    with pytest.raises(OSError, match="disk full"):
        pipe.export(fox_result, out)
    assert list(out.iterdir()) == []
    monkeypatch.undo()
    files = pipe.export(fox_result, out)
    assert sorted(p.name for p in files) == ["skeleton.bvh", "skeleton.usda"]
    assert sorted(p.name for p in out.iterdir() if p.name != RECORD) == ["skeleton.bvh", "skeleton.usda"]
