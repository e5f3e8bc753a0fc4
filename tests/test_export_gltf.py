"""The glb exporter, read back through pygltflib and checked by the Khronos glTF validator.

The validator is the npm package ``gltf-validator`` (a JS library, run with node), which
``make test`` installs into ``tests/.node`` when npm is there; its tests are skipped, with
that reason, when node or the package is missing. It is looked up in ``$GLTF_VALIDATOR_DIR``,
``tests/.node``, ``/tmp/gltfv`` and the global npm root.
"""
from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

pygltflib = pytest.importorskip("pygltflib")

from skelframe import __version__
from skelframe.artifacts import Rig, Skeleton
from skelframe.errors import ConfigError
from skelframe.pipeline import Pipeline
from skelframe_plugins.exporters.gltf import GltfExporter, influences
from skelframe_plugins.lib.axes import convert_points
from skelframe_plugins.lib.binding import rigid_binding

HEAD = 148
_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


@pytest.fixture(scope="module", params=["heat", "rigid", "none"])
def fox_run(request, fox):
    """A fox run with heat weights, the default rigid skinning, and no skinning (rig without weights)."""
    return Pipeline({"export": {"formats": ["glb"]}, "skinning": {"name": request.param}}).run(fox, head=HEAD)


def load(path):
    doc = pygltflib.GLTF2.load_binary(str(path))
    return doc, doc.binary_blob()


def accessor(doc, blob, i) -> np.ndarray:
    a = doc.accessors[i]
    v = doc.bufferViews[a.bufferView]
    assert v.byteStride in (None, 0)
    dt = np.dtype(_DTYPES[a.componentType]).newbyteorder("<")
    w = _WIDTH[a.type]
    start = (v.byteOffset or 0) + (a.byteOffset or 0)
    out = np.frombuffer(blob, dtype=dt, count=a.count * w, offset=start)
    return out.reshape(a.count, w) if w > 1 else out


def node_parents(doc) -> dict[int, int]:
    parent = {}
    for i, n in enumerate(doc.nodes):
        for c in n.children or []:
            assert c not in parent, "a node with two parents"
            parent[c] = i
    return parent


def world_positions(doc, nodes) -> np.ndarray:
    parent = node_parents(doc)
    out = []
    for i in nodes:
        p, k = np.zeros(3), i
        while k is not None:
            n = doc.nodes[k]
            assert n.rotation in (None, [0, 0, 0, 1]) and n.scale in (None, [1, 1, 1]) and n.matrix is None
            p += np.asarray(n.translation if n.translation else [0.0, 0.0, 0.0], dtype=np.float64)
            k = parent.get(k)
        out.append(p)
    return np.array(out)


def expected_influences(rig, points, joints, parents):
    """(n, 4) joints and weights: the 4 largest weights (ties: lower joint), renormalised."""
    n = len(points)
    idx = np.zeros((n, 4), np.int64)
    wt = np.zeros((n, 4))
    if rig is None or rig.weights is None:
        idx[:, 0] = rigid_binding(points, joints, parents)
        wt[:, 0] = 1.0
        return idx, wt
    W = rig.weights.toarray()
    for r in range(n):
        order = sorted(np.nonzero(W[r] > 0)[0], key=lambda c: (-W[r, c], c))[:4]
        idx[r, :len(order)] = order
        wt[r, :len(order)] = W[r, order] / W[r, order].sum()
    return idx, wt


def check_file(path, result):
    """Read the file back and compare it with the run's skeleton, mesh and rig."""
    doc, blob = load(path)
    sk, mesh = result.skeleton, result.mesh
    assert doc.asset.version == "2.0" and doc.asset.generator == f"skelframe {__version__}"
    assert len(doc.meshes) == 1 and len(doc.meshes[0].primitives) == 1 and len(doc.skins) == 1
    prim = doc.meshes[0].primitives[0]
    pos = accessor(doc, blob, prim.attributes.POSITION)
    assert pos.shape == (mesh.n_vertices, 3)
    np.testing.assert_array_equal(pos, mesh.vertices.astype(np.float32))
    a = doc.accessors[prim.attributes.POSITION]
    np.testing.assert_array_equal(a.min, pos.min(axis=0)) and np.testing.assert_array_equal(a.max, pos.max(axis=0))
    np.testing.assert_array_equal(accessor(doc, blob, prim.indices).reshape(-1, 3), mesh.faces)

    skin = doc.skins[0]
    joints = list(skin.joints)
    assert len(joints) == sk.n_joints
    names = [doc.nodes[i].name for i in joints]
    assert names == [str(n) for n in sk.names] and len(set(names)) == len(names)
    parent = node_parents(doc)
    for i, p in enumerate(sk.parents):
        if p >= 0:
            assert parent.get(joints[i]) == joints[p]
        else:
            assert parent.get(joints[i]) in (None, skin.skeleton)
    # one common root, at the skeleton's root
    assert skin.skeleton not in parent
    world = world_positions(doc, joints)
    np.testing.assert_allclose(world, sk.joints, atol=1e-5)
    ibm = accessor(doc, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major
    assert ibm.shape == (sk.n_joints, 4, 4)
    bind = np.tile(np.eye(4), (sk.n_joints, 1, 1))
    bind[:, :3, 3] = world
    np.testing.assert_allclose(ibm @ bind, np.tile(np.eye(4), (sk.n_joints, 1, 1)), atol=1e-5)

    mesh_nodes = [n for n in doc.nodes if n.mesh is not None]
    assert len(mesh_nodes) == 1 and mesh_nodes[0].skin == 0
    J = accessor(doc, blob, prim.attributes.JOINTS_0)
    W = accessor(doc, blob, prim.attributes.WEIGHTS_0)
    assert J.dtype == np.uint16 and W.dtype == np.float32 and J.shape == W.shape == (mesh.n_vertices, 4)
    e_idx, e_wt = expected_influences(result.rig, mesh.vertices, sk.joints, sk.parents)
    np.testing.assert_array_equal(J, e_idx)
    np.testing.assert_allclose(W, e_wt, atol=1e-6, rtol=0)
    s32 = W[:, 0] + W[:, 1] + W[:, 2] + W[:, 3]              # float32 arithmetic
    assert s32.dtype == np.float32 and np.all(s32 == np.float32(1.0))
    used = (W > 0).sum(axis=1)
    few = used <= 2
    assert np.all(W[few].astype(np.float64).sum(axis=1) == 1.0)    # exact: the validator's tolerance is 0
    assert np.all(J[W == 0] == 0)
    return doc


def test_round_trip_through_pygltflib(tmp_path, fox_run):
    path = tmp_path / "fox.glb"
    GltfExporter().write(fox_run, path)
    doc = check_file(path, fox_run)
    extras = doc.asset.extras["skelframe"]
    assert extras["binding"] == ("rigid_nearest_bone" if fox_run.rig.weights is None else "skin_weights")


def test_pipeline_export_writes_skeleton_glb(tmp_path, fox):
    pipe = Pipeline({"export": {"formats": ["glb"]}, "skinning": {"name": "heat"}})
    res = pipe.run(fox, head=HEAD)
    out = tmp_path / "out"
    pipe.export(res, out)
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["skeleton.glb"]
    check_file(out / "skeleton.glb", res)


def test_deterministic_bytes(tmp_path, fox_run):
    a, b = tmp_path / "a.glb", tmp_path / "b.glb"
    GltfExporter().write(fox_run, a)
    GltfExporter().write(fox_run, b)
    assert a.read_bytes() == b.read_bytes()


def test_more_than_four_influences_keep_the_four_largest(tmp_path, fox_run):
    """Dense random weights (up to 7 per vertex, with ties): the 4 largest, renormalised."""
    sk, mesh = fox_run.skeleton, fox_run.mesh
    rng = np.random.default_rng(0)
    n, j = mesh.n_vertices, sk.n_joints
    W = np.zeros((n, j))
    for r in range(n):
        cols = rng.choice(j, size=rng.integers(1, 8), replace=False)
        W[r, cols] = rng.choice([0.1, 0.2, 0.25, 0.3, 1.0], size=len(cols))    # ties on purpose
    W /= W.sum(axis=1, keepdims=True)
    res = dataclasses.replace(fox_run, rig=Rig(sk, mesh, sp.csr_matrix(W), method="test"))
    path = tmp_path / "dense.glb"
    GltfExporter().write(res, path)
    check_file(path, res)
    validate_or_skip(path)


def test_several_roots_get_a_common_root(tmp_path, fox_run):
    sk = fox_run.skeleton
    parents = sk.parents.copy()
    kids = np.nonzero(parents == 0)[0]
    parents[kids[0]] = -1                             # a second root: one child subtree
    two = Skeleton(sk.joints, parents, names=sk.names, labels=sk.labels, template=sk.template)
    res = dataclasses.replace(fox_run, skeleton=two, rig=None)
    path = tmp_path / "two_roots.glb"
    GltfExporter().write(res, path)
    doc = check_file(path, res)
    root = doc.nodes[doc.skins[0].skeleton]
    assert root.name == "skelframe_root" and sorted(root.children) == [0, int(kids[0])]
    assert root.translation in (None, [0.0, 0.0, 0.0])
    validate_or_skip(path)


def test_scale_and_source_up_axis_convert(tmp_path, fox_run):
    path = tmp_path / "z.glb"
    GltfExporter(scale=0.01, source_up_axis="Z").write(fox_run, path)
    doc, blob = load(path)
    world = world_positions(doc, doc.skins[0].joints)
    np.testing.assert_allclose(world, convert_points(fox_run.skeleton.joints, 0.01, "Z", "Y"), atol=1e-7)
    pos = accessor(doc, blob, doc.meshes[0].primitives[0].attributes.POSITION)
    np.testing.assert_allclose(pos, convert_points(fox_run.mesh.vertices, 0.01, "Z", "Y"), atol=1e-6)
    rec = doc.asset.extras["skelframe"]
    assert rec["coordinates"] == "converted" and rec["source_up_axis"] == "Z" and rec["scale"] == 0.01


@pytest.mark.parametrize("params", [{"scale": 0}, {"scale": -1.0}, {"scale": float("nan")}, {"scale": True},
                                    {"source_up_axis": "X"}])
def test_bad_parameters_fail_clearly(params):
    with pytest.raises(ConfigError):
        GltfExporter(**params).validate()


def test_failed_write_leaves_no_partial_file(tmp_path, fox_run, monkeypatch):
    path = tmp_path / "fox.glb"
    path.write_bytes(b"old")
    import pygltflib as g

    monkeypatch.setattr(g.GLTF2, "save_to_bytes", lambda self: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError):
        GltfExporter().write(fox_run, path)
    assert path.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["fox.glb"]


# -- the Khronos glTF validator (optional: node + the npm package gltf-validator) ---------------

_SCRIPT = """
const fs = require("fs");
const validator = require(process.argv[1]);
validator.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2])))
  .then(r => console.log(JSON.stringify(r.issues)))
  .catch(e => { console.error(String(e)); process.exit(2); });
"""


def _validator_package() -> str | None:
    node = shutil.which("node")
    if node is None:
        return None
    roots = [os.environ.get("GLTF_VALIDATOR_DIR", ""), str(Path(__file__).parent / ".node"), "/tmp/gltfv"]
    npm = shutil.which("npm")
    if npm:
        try:
            roots.append(str(Path(subprocess.run([npm, "root", "-g"], capture_output=True, text=True,
                                                 timeout=30).stdout.strip()).parent))
        except (OSError, subprocess.SubprocessError):
            pass
    for r in roots:
        if not r:
            continue
        for cand in (Path(r) / "node_modules" / "gltf-validator", Path(r) / "gltf-validator"):
            if (cand / "package.json").is_file():
                return str(cand)
    return None


def validate(path) -> dict:
    pkg = _validator_package()
    out = subprocess.run(["node", "-e", _SCRIPT, pkg, str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def validate_or_skip(path):
    if _validator_package() is None:
        return
    issues = validate(path)
    assert issues["numErrors"] == 0, issues["messages"]


def test_khronos_validator_finds_no_error(tmp_path, fox_run):
    if _validator_package() is None:
        pytest.skip("the Khronos glTF validator needs node and the npm package gltf-validator, "
                    "which `make test` installs into tests/.node when npm is there")
    path = tmp_path / "fox.glb"
    GltfExporter().write(fox_run, path)
    issues = validate(path)
    assert issues["numErrors"] == 0, issues["messages"]
    assert issues["numWarnings"] == 0, issues["messages"]


def test_khronos_validator_is_live(tmp_path, fox_run):
    """A file with weights that do not sum to 1 is an error: the check above can fail."""
    if _validator_package() is None:
        pytest.skip("the Khronos glTF validator needs node and the npm package gltf-validator, "
                    "which `make test` installs into tests/.node when npm is there")
    path = tmp_path / "fox.glb"
    GltfExporter().write(fox_run, path)
    doc, blob = load(path)
    a = doc.accessors[doc.meshes[0].primitives[0].attributes.WEIGHTS_0]
    off = doc.bufferViews[a.bufferView].byteOffset
    data = bytearray(path.read_bytes())
    start = data.index(blob)                          # the BIN chunk's data
    np.frombuffer(data, np.float32, count=1, offset=start + off)  # sanity: in range
    data[start + off:start + off + 4] = np.float32(0.5).tobytes()
    bad = tmp_path / "bad.glb"
    bad.write_bytes(bytes(data))
    assert validate(bad)["numErrors"] > 0


# -- Blender (optional) ---------------------------------------------------------------------

def test_blender_imports_the_armature(tmp_path, fox_run):
    try:
        import bpy
    except ImportError:
        pytest.skip("bpy (Blender as a Python module, PyPI bpy) is not installed")
    sk = fox_run.skeleton
    path = tmp_path / "fox.glb"
    GltfExporter().write(fox_run, path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert bpy.ops.import_scene.gltf(filepath=str(path)) == {"FINISHED"}
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    assert len(arms) == 1
    bones = arms[0].data.bones
    expected = convert_points(sk.joints, 1.0, "Y", "Z")        # Blender is Z-up
    heads = np.array([list(arms[0].matrix_world @ bones[str(n)].head_local) for n in sk.names])
    np.testing.assert_allclose(heads, expected, atol=1e-4 * fox_run.mesh.scale)
    for i, n in enumerate(sk.names):
        p = bones[str(n)].parent
        assert (p.name if p else None) == (str(sk.names[sk.parents[i]]) if sk.parents[i] >= 0 else None)
    # the importer also makes a hidden "Icosphere" to draw the bones with: keep the skinned mesh
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and any(m.type == "ARMATURE" for m in o.modifiers)]
    assert len(meshes) == 1 and len(meshes[0].data.vertices) >= fox_run.mesh.n_vertices
