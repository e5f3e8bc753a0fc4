"""Mesh input: every supported format round-trips, coordinates untouched; bad files fail clearly.

What each format keeps (checked below, open3d 0.20):

- PLY (open3d/RPly): vertex order and values exact: float64 properties as written, float32
  properties widened exactly. Unreferenced vertices are kept, polygons fan-triangulated.
- OBJ, OFF (read by skelframe itself, see ``skelframe/meshio.py``): exact doubles from the text,
  file vertex order, polygons fan-triangulated. open3d's own OBJ path (assimp) renumbers
  vertices by first use, splits them at UV seams and drops quads; its OFF reader rounds to float32.
- PLY face lists are checked before open3d sees them: it crashes the process (SIGSEGV) on a
  face with no index and on a polygon with an index out of range.
- STL: float32 by definition (open3d's ASCII STL parser is off by up to an ulp) and no shared vertices; open3d welds only some corners (1504 of
  the fox's 1728 corners for 290 positions), so ``load_mesh`` joins corners at exactly equal
  positions, numbered by first appearance: the fox comes back with its 290 vertices.
- glTF / GLB (read by skelframe with pygltflib and numpy): float32 by definition; vertices in
  the order of their POSITION accessors, unreferenced ones kept, primitives, meshes and node
  instances merged in file order, node transforms applied. (open3d's assimp path renumbered
  the vertices in order of first use by the faces and dropped unreferenced ones.)
"""
from __future__ import annotations

import base64
import json
import os
import struct

import numpy as np
import pytest

from conftest import EXAMPLE_MESH, icosphere
from skelframe.errors import MeshError
from skelframe.meshio import load_mesh


# -- writers --------------------------------------------------------------------------------
def write_ply_ascii(path, v, f):
    lines = ["ply", "format ascii 1.0", f"element vertex {len(v)}", "property double x",
             "property double y", "property double z", f"element face {len(f)}",
             "property list uchar int vertex_indices", "end_header"]
    lines += [" ".join(repr(float(x)) for x in p) for p in v]
    lines += ["3 " + " ".join(str(int(i)) for i in t) for t in f]
    path.write_text("\n".join(lines) + "\n")


def ply_binary_bytes(v, f, vtype="double", nf=None, raw_faces=None):
    """A little-endian binary PLY written by hand (faces as uchar count + int32 indices)."""
    v = np.asarray(v, dtype="<f8" if vtype == "double" else "<f4")
    nf = len(f) if nf is None else nf
    hdr = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\n"
           f"property {vtype} x\nproperty {vtype} y\nproperty {vtype} z\n"
           f"element face {nf}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    body = raw_faces if raw_faces is not None else b"".join(struct.pack("<B3i", 3, *map(int, t)) for t in f)
    return hdr + v.tobytes() + body


def write_obj(path, v, f):
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in map(lambda p: map(float, p), v))
                    + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))


def write_off(path, v, f):
    path.write_text(f"OFF\n{len(v)} {len(f)} 0\n"
                    + "".join(" ".join(repr(float(x)) for x in p) + "\n" for p in v)
                    + "".join("3 " + " ".join(str(int(i)) for i in t) + "\n" for t in f))


def _gltf_parts(v, f, matrix=None):
    v = np.asarray(v, dtype="<f4")
    ib = np.asarray(f, dtype="<u4").reshape(-1).tobytes()
    vb = v.tobytes()
    blob = ib + vb
    node = {"mesh": 0}
    if matrix is not None:
        node["matrix"] = [float(x) for x in matrix]
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [node],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0, "mode": 4}]}],
           "buffers": [{"byteLength": len(blob)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(ib)},
                           {"buffer": 0, "byteOffset": len(ib), "byteLength": len(vb)}],
           "accessors": [{"bufferView": 0, "componentType": 5125, "count": int(np.size(f)), "type": "SCALAR"},
                         {"bufferView": 1, "componentType": 5126, "count": len(v), "type": "VEC3",
                          "min": v.min(0).tolist(), "max": v.max(0).tolist()}]}
    return doc, blob


def write_gltf(path, v, f, matrix=None):
    """A minimal glTF 2.0 (one triangle primitive, buffer embedded as a data: URI)."""
    doc, blob = _gltf_parts(v, f, matrix)
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    path.write_text(json.dumps(doc))


def write_glb(path, v, f, matrix=None):
    """A minimal GLB (JSON chunk + BIN chunk); open3d's own GLB writer makes files it cannot read."""
    doc, blob = _gltf_parts(v, f, matrix)
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    blob += b"\0" * (-len(blob) % 4)
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 28 + len(js) + len(blob))
                     + struct.pack("<II", len(js), 0x4E4F534A) + js
                     + struct.pack("<II", len(blob), 0x004E4942) + blob)


def write_stl_ascii(path, v, f):
    """open3d cannot write ASCII STL; by hand, coordinates as float32 repr."""
    out = ["solid m"]
    for t in f:
        out += ["facet normal 0 0 0", "outer loop"]
        out += ["vertex " + " ".join(repr(float(np.float32(x))) for x in v[i]) for i in t]
        out += ["endloop", "endfacet"]
    path.write_text("\n".join(out + ["endsolid m"]) + "\n")


def write_open3d(path, v, f, **kw):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(v, dtype=np.float64)),
                                  o3d.utility.Vector3iVector(np.array(f, dtype=np.int32)))
    m.compute_triangle_normals()
    assert o3d.io.write_triangle_mesh(str(path), m, **kw)


# -- meshes ---------------------------------------------------------------------------------
def _synthetic():
    v, f = icosphere(1)
    rng = np.random.default_rng(7)
    return v * 3.7 + rng.normal(scale=0.1, size=v.shape) + [1e3, -2.5, 1 / 3], f  # full doubles


@pytest.fixture(params=["fox", "synthetic"])
def source(request, fox):
    if request.param == "fox":
        return np.array(fox.vertices), np.array(fox.faces)
    return _synthetic()


WRITERS = {
    "ply-ascii": (".ply", write_ply_ascii, "exact"),
    "ply-binary-open3d": (".ply", lambda p, v, f: write_open3d(p, v, f), "exact"),
    "ply-binary-float32": (".ply", lambda p, v, f: p.write_bytes(ply_binary_bytes(v, f, "float")), "float32"),
    "obj": (".obj", write_obj, "exact"),
    "off": (".off", write_off, "exact"),
    "stl-binary": (".stl", lambda p, v, f: write_open3d(p, v, f), "float32-welded"),
    "stl-ascii": (".stl", lambda p, v, f: write_stl_ascii(p, v, f), "welded-ascii"),
    "gltf": (".gltf", write_gltf, "float32"),
    "glb": (".glb", write_glb, "float32"),
}


@pytest.mark.parametrize("fmt", sorted(WRITERS))
def test_round_trip(tmp_path, source, fmt):
    v, f = source
    ext, write, kind = WRITERS[fmt]
    path = tmp_path / f"mesh{ext}"
    write(path, v, f)
    m = load_mesh(path)
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    assert m.n_faces == len(f)
    if kind == "exact":
        np.testing.assert_array_equal(m.vertices, v)
        np.testing.assert_array_equal(m.faces, f)
        return
    if kind == "float32":
        np.testing.assert_array_equal(m.vertices, v.astype(np.float32).astype(np.float64))
        np.testing.assert_array_equal(m.faces, f)
        return
    # STL renumbers the vertices: map every loaded vertex back to the source's by position
    want = v.astype(np.float32).astype(np.float64)
    d = np.linalg.norm(m.vertices[:, None, :] - want[None, :, :], axis=2)
    back = d.argmin(axis=1)
    if kind == "welded-ascii":  # open3d's ASCII STL number parser is not correctly rounded
        assert d.min(axis=1).max() <= 1e-15 * np.abs(want).max()
    else:
        assert d.min(axis=1).max() == 0.0, "coordinates must come back bit for bit (float32)"
    assert m.n_vertices == len(v), "every position once: STL welded"
    assert len(np.unique(back)) == len(v)
    np.testing.assert_array_equal(back[m.faces], f)  # same triangles, same order, same winding


def test_stl_is_welded_in_order_of_first_appearance(tmp_path):
    v, f = _synthetic()
    write_open3d(tmp_path / "m.stl", v, f)
    m = load_mesh(tmp_path / "m.stl")
    first_use = list(dict.fromkeys(f.ravel().tolist()))
    np.testing.assert_array_equal(m.vertices, v[first_use].astype(np.float32).astype(np.float64))
    from skelframe.topology import mesh_report
    assert mesh_report(m)["closed_manifold"]  # the corners are joined again


def test_gltf_node_transform_is_applied(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    write_glb(tmp_path / "m.glb", v, f, matrix=[2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0, 10, 0, 0, 1])
    m = load_mesh(tmp_path / "m.glb")
    np.testing.assert_array_equal(m.vertices, v * 2 + [10, 0, 0])
    np.testing.assert_array_equal(m.faces, f)


# -- glTF: the file's vertex order ------------------------------------------------------------
def pygltflib_glb(path, primitives, nodes=None, scene_nodes=None, extra=None):
    """A GLB written by pygltflib: ``primitives`` is a list of meshes, each a list of
    ``(vertices, indices or None, mode)``; ``nodes`` a list of pygltflib node keyword dicts
    (default: one node per mesh); ``extra`` more fields of the document."""
    import pygltflib as g

    blob = bytearray()
    views, accessors, meshes = [], [], []

    def add(array, component, kind):
        array = np.ascontiguousarray(array)
        views.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=array.nbytes))
        blob.extend(array.tobytes())
        blob.extend(b"\0" * (-len(blob) % 4))
        acc = g.Accessor(bufferView=len(views) - 1, componentType=component,
                         count=len(array) if kind != "SCALAR" else array.size, type=kind)
        if kind == "VEC3":
            acc.min, acc.max = array.min(0).tolist(), array.max(0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    for prims in primitives:
        out = []
        for v, ids, mode in prims:
            pos = add(np.asarray(v, dtype="<f4"), g.FLOAT, "VEC3")
            ind = None if ids is None else add(np.asarray(ids, dtype="<u4").ravel(), g.UNSIGNED_INT, "SCALAR")
            out.append(g.Primitive(attributes=g.Attributes(POSITION=pos), indices=ind, mode=mode))
        meshes.append(g.Mesh(primitives=out))
    if nodes is None:
        nodes = [{"mesh": i} for i in range(len(meshes))]
    doc = g.GLTF2(scene=0, scenes=[g.Scene(nodes=list(range(len(nodes))) if scene_nodes is None else scene_nodes)],
                  nodes=[g.Node(**n) for n in nodes], meshes=meshes, accessors=accessors,
                  bufferViews=views, buffers=[g.Buffer(byteLength=len(blob))], **(extra or {}))
    doc.set_binary_blob(bytes(blob))
    doc.save_binary(str(path))


def test_glb_keeps_the_vertex_order_of_the_ply(tmp_path, fox):
    """``--head 148`` on a GLB holding the fox in the PLY's vertex order is the PLY's vertex
    148, the middle of the head (open3d's reader renumbered the vertices in order of first
    use by the faces: vertex 148 was then low on the body, 59 units from the head)."""
    import json

    from skelframe.cli import main

    assert list(dict.fromkeys(fox.faces.ravel().tolist())) != list(range(fox.n_vertices))
    glb = tmp_path / "fox.glb"
    pygltflib_glb(glb, [[(fox.vertices, fox.faces, 4)]])
    m = load_mesh(glb)
    assert m.n_vertices == fox.n_vertices
    np.testing.assert_array_equal(m.vertices[148], fox.vertices[148])   # float32 in both files
    np.testing.assert_array_equal(m.vertices, fox.vertices)
    np.testing.assert_array_equal(m.faces, fox.faces)
    docs = []
    for src, name in ((EXAMPLE_MESH, "ply"), (glb, "glb")):
        assert main(["run", str(src), "--head", "148", "-o", str(tmp_path / name), "--export", "json"]) == 0
        docs.append(json.loads((tmp_path / name / "skeleton.json").read_text()))
    ply, gl = docs
    assert gl["joints"] == ply["joints"]
    assert gl["endpoints"]["head_position"] == ply["endpoints"]["head_position"]
    assert gl["endpoints"]["info"]["head"] == ply["endpoints"]["info"]["head"]
    assert ply["endpoints"]["info"]["head"]["given"] == 148       # then moved to the snout's tip
    np.testing.assert_allclose(ply["endpoints"]["head_position"], fox.vertices[ply["endpoints"]["head"]])


def test_gltf_primitives_meshes_and_nodes_are_merged_in_file_order(tmp_path):
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [7, 7, 7]], float)   # vertex 3 unreferenced
    quad = np.array([[0, 0, 5], [1, 0, 5], [1, 1, 5], [0, 1, 5]], float)
    path = tmp_path / "m.glb"
    pygltflib_glb(
        path,
        [[(tri, [2, 1, 0], 4), (quad, [[0, 1, 2], [0, 2, 3]], 4), (tri, [0, 1], 1)],  # + lines
         [(quad, [0, 1, 3, 2], 5), (quad, None, 6)]],                                 # strip, fan
        nodes=[{"mesh": 1, "translation": [0, 0, 100]},                   # node 0
               {"children": [2], "scale": [2, 2, 2]},                     # node 1: no mesh
               {"mesh": 0, "translation": [1, 0, 0]},                     # node 2, under node 1
               {"mesh": 0, "rotation": [0, 0, 1, 0]}],                    # node 3: 180° about z
        scene_nodes=[3, 1, 0])
    m = load_mesh(path)
    # instances in node order (0, 2, 3), not in the scene's order; lines skipped
    want = np.vstack([quad + [0, 0, 100], quad + [0, 0, 100],                        # node 0
                      (tri + [1, 0, 0]) * 2, (quad + [1, 0, 0]) * 2,                 # node 2
                      tri * [-1, -1, 1], quad * [-1, -1, 1]])                        # node 3
    np.testing.assert_allclose(m.vertices, want, atol=1e-12)
    assert m.faces.tolist() == [
        [0, 1, 3], [1, 2, 3],            # strip 0 1 3 2: the second triangle flipped
        [4, 5, 6], [4, 6, 7],            # fan
        [10, 9, 8], [12, 13, 14], [12, 14, 15],
        [18, 17, 16], [20, 21, 22], [20, 22, 23]]


def test_gltf_external_buffer_data_uri_sparse_and_quantized_positions(tmp_path):
    import base64
    import json

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4")
    ids = np.array([0, 2, 1, 0, 1, 3], "<u2")
    (tmp_path / "my data.bin").write_bytes(v.tobytes())
    q = np.array([[0, 0, 0], [32767, 0, 0], [0, -32767, 0]], "<i2")   # normalised shorts
    sparse_ids = np.array([1], "<u1")
    sparse_val = np.array([[5, 5, 5]], "<f4")
    inline = ids.tobytes() + q.tobytes() + b"\0\0" + sparse_ids.tobytes() + b"\0" * 3 + sparse_val.tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1, 2]}],
           "nodes": [{"mesh": 0}, {"mesh": 1}, {"mesh": 2}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]},
                      {"primitives": [{"attributes": {"POSITION": 2}}]},
                      {"primitives": [{"attributes": {"POSITION": 3}, "indices": 1}]}],
           "buffers": [{"uri": "my%20data.bin", "byteLength": v.nbytes},
                       {"uri": "data:application/gltf-buffer;base64," + base64.b64encode(inline).decode(),
                        "byteLength": len(inline)}],
           "bufferViews": [{"buffer": 0, "byteLength": v.nbytes},
                           {"buffer": 1, "byteLength": ids.nbytes},
                           {"buffer": 1, "byteOffset": 12, "byteLength": q.nbytes},
                           {"buffer": 1, "byteOffset": 32, "byteLength": 1},
                           {"buffer": 1, "byteOffset": 36, "byteLength": 12}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
                         {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},
                         {"bufferView": 2, "componentType": 5122, "normalized": True, "count": 3, "type": "VEC3"},
                         {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                          "sparse": {"count": 1, "indices": {"bufferView": 3, "componentType": 5121},
                                     "values": {"bufferView": 4}}}]}
    (tmp_path / "m.gltf").write_text(json.dumps(doc))
    m = load_mesh(tmp_path / "m.gltf")
    np.testing.assert_array_equal(m.vertices, np.vstack([v, [[0, 0, 0], [1, 0, 0], [0, -1, 0]],
                                                         v[:1], [[5, 5, 5]], v[2:]]))
    assert m.faces.tolist() == [[0, 2, 1], [0, 1, 3], [4, 5, 6], [7, 9, 8], [7, 8, 10]]


def test_damaged_glb_files_are_one_line_errors(tmp_path, fox, capfd):
    """Truncations and bit flips of a valid GLB: a mesh or a one-line MeshError, nothing else."""
    pygltflib_glb(tmp_path / "ok.glb", [[(fox.vertices, fox.faces, 4)]])
    data = (tmp_path / "ok.glb").read_bytes()
    rng = np.random.default_rng(3)
    cases = [data[:n] for n in (0, 3, 11, 12, 19, 20, 40, 300, len(data) // 2, len(data) - 1)]
    json_end = 20 + int.from_bytes(data[12:16], "little")
    for _ in range(120):
        buf = bytearray(data)
        for i in rng.integers(0, json_end if rng.random() < 0.7 else len(buf), size=rng.integers(1, 4)):
            buf[i] ^= 1 << int(rng.integers(0, 8))
        cases.append(bytes(buf))
    outcomes = set()
    for k, case in enumerate(cases):
        path = tmp_path / f"c{k}.glb"
        path.write_bytes(case)
        try:
            m = load_mesh(path)
            outcomes.add("mesh")
            assert m.n_faces > 0
        except MeshError as exc:
            assert "\n" not in str(exc) and str(exc).startswith(str(path))
            outcomes.add("error")
    assert outcomes == {"mesh", "error"}
    assert capfd.readouterr() == ("", "")


# -- OBJ and OFF details --------------------------------------------------------------------
def test_obj_keeps_file_order_quads_uv_seams_and_unused_vertices(tmp_path):
    (tmp_path / "m.obj").write_text(
        "# a comment\no thing\nv 0 0 0\nv 1 0 0 1.0\nv 1 1 0 0.5 0.5 0.5\nv 0 1 0\nv 9 9 9\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n"
        "f 4/1/1 3/2/1 2/3/1 1/1/1\n"       # a quad with uv and normals
        "f -5//1 -4//1 -2//1\n"             # negative (relative) indices
        "s off\nl 1 2\n")
    m = load_mesh(tmp_path / "m.obj")
    assert m.vertices.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [9, 9, 9]]
    assert m.faces.tolist() == [[3, 2, 1], [3, 1, 0], [0, 1, 3]]


def test_off_polygons_comments_and_counts_on_the_header_line(tmp_path):
    (tmp_path / "m.off").write_text("OFF 5 2 0\n# comment\n0.1 0.2 0.30000000000000004\n1 0 0\n"
                                    "0 1 0\n0 0 1 # trailing\n9 9 9\n4 0 1 2 3\n3 3 2 1 255 0 0\n")
    m = load_mesh(tmp_path / "m.off")
    assert m.vertices[0].tolist() == [0.1, 0.2, 0.30000000000000004]  # not rounded to float32
    assert m.faces.tolist() == [[0, 1, 2], [0, 2, 3], [3, 2, 1]]


# -- paths ----------------------------------------------------------------------------------
def test_uppercase_extensions_and_spaces_in_paths(tmp_path, fox):
    d = tmp_path / "a folder with spaces"
    d.mkdir()
    (d / "My Fox.PLY").write_bytes(EXAMPLE_MESH.read_bytes())
    write_obj(d / "My Fox.OBJ", fox.vertices, fox.faces)
    for name in ("My Fox.PLY", "My Fox.OBJ"):
        m = load_mesh(d / name)
        np.testing.assert_array_equal(m.vertices, fox.vertices)
        assert m.path == str(d / name)


# -- bad files ------------------------------------------------------------------------------
TET_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def _fox_bytes():
    return EXAMPLE_MESH.read_bytes()


def _make_bad(tmp_path, case):
    """Create the bad input ``case``; return (path, expected words in the message)."""
    p = tmp_path / "bad.ply"
    if case == "missing":
        return tmp_path / "nope.ply", "no such file"
    if case == "directory":
        (tmp_path / "dir.ply").mkdir()
        return tmp_path / "dir.ply", "is a directory"
    if case == "fifo":
        os.mkfifo(tmp_path / "fifo.ply")
        return tmp_path / "fifo.ply", "not a file"
    if case == "broken-symlink":
        (tmp_path / "link.ply").symlink_to(tmp_path / "gone.ply")
        return tmp_path / "link.ply", "no such file"
    if case == "unknown-extension":
        (tmp_path / "m.xyz").write_text("1 2 3\n")
        return tmp_path / "m.xyz", "unknown mesh extension"
    if case == "no-extension":
        (tmp_path / "mesh").write_bytes(_fox_bytes())
        return tmp_path / "mesh", "unknown mesh extension"
    if case == "empty-file":
        p.write_bytes(b"")
        return p, "empty file"
    if case == "not-a-mesh":
        p.write_text("hello, I am a text file\n")
        return p, "not a PLY file"
    if case in ("truncated-binary-ply", "truncated-in-faces", "truncated-in-vertices"):
        data = _fox_bytes()
        cut = {"truncated-binary-ply": len(data) // 2, "truncated-in-faces": len(data) - 7,
               "truncated-in-vertices": 400}[case]
        p.write_bytes(data[:cut])
        return p, "PLY"
    if case == "truncated-header":
        p.write_bytes(_fox_bytes()[:60])
        return p, "end_header"
    if case == "huge-counts":  # open3d would hang trying to read a billion vertices
        p.write_bytes(ply_binary_bytes(TET_V, TET_F).replace(b"vertex 4", b"vertex 999999999"))
        return p, "truncated PLY"
    if case == "nan":
        v = TET_V.copy()
        v[2, 1] = np.nan
        p.write_bytes(ply_binary_bytes(v, TET_F))
        return p, "NaN"
    if case == "inf":
        v = TET_V.copy()
        v[0, 0] = -np.inf
        p.write_bytes(ply_binary_bytes(v, TET_F))
        return p, "infinite"
    if case == "face-index-out-of-range":
        p.write_bytes(ply_binary_bytes(TET_V, [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 4)]))
        return p, "out of range"
    if case == "negative-face-index":
        p.write_bytes(ply_binary_bytes(TET_V, [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, -1)]))
        return p, "out of range"
    if case == "ply-face-without-indices":  # open3d segfaults on this one unless load_mesh checks
        p.write_bytes(ply_binary_bytes(TET_V, TET_F[:3], nf=4, raw_faces=b"".join(
            struct.pack("<B3i", 3, *map(int, t)) for t in TET_F[:3]) + b"\0"))
        return p, "a face with 0 vertex indices"
    if case == "ply-quad-index-out-of-range":  # and on this one (polygon triangulation)
        p.write_bytes(ply_binary_bytes(TET_V, [], nf=1, raw_faces=struct.pack("<B4i", 4, 0, 1, 2, 99999)))
        return p, "out of range"
    if case == "point-cloud":
        p.write_bytes(ply_binary_bytes(TET_V, []))
        return p, "no triangles"
    if case == "zero-face-obj":
        (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
        return tmp_path / "m.obj", "no triangles"
    if case == "obj-index-out-of-range":
        (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n")
        return tmp_path / "m.obj", "out of range"
    if case == "obj-index-zero":
        (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n")
        return tmp_path / "m.obj", "out of range"
    if case == "obj-nan":
        (tmp_path / "m.obj").write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
        return tmp_path / "m.obj", "NaN"
    if case == "obj-garbage-number":
        (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n")
        return tmp_path / "m.obj", "expected numbers"
    if case == "obj-binary-junk":
        (tmp_path / "m.obj").write_bytes(bytes(range(256)) * 4)
        return tmp_path / "m.obj", "no vertices"
    if case == "off-truncated":
        (tmp_path / "m.off").write_text("OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n")
        return tmp_path / "m.off", "truncated OFF"
    if case == "off-not-off":
        (tmp_path / "m.off").write_text("solid nothing\n")
        return tmp_path / "m.off", "not an OFF file"
    if case == "stl-junk":
        (tmp_path / "m.stl").write_bytes(b"\x00\xff" * 100)
        return tmp_path / "m.stl", "no vertices"
    if case == "gltf-junk":
        (tmp_path / "m.gltf").write_text("{not json")
        return tmp_path / "m.gltf", "bad JSON"
    if case == "gltf-not-a-document":
        (tmp_path / "m.gltf").write_text('{"nodes": {"a": 1}}')
        return tmp_path / "m.gltf", "malformed glTF"
    if case == "glb-junk":
        (tmp_path / "m.glb").write_bytes(b"glTF\x02\x00\x00\x00" + b"\xff" * 64)
        return tmp_path / "m.glb", "truncated GLB"
    if case == "glb-not-glb":
        (tmp_path / "m.glb").write_bytes(_fox_bytes())
        return tmp_path / "m.glb", "not a GLB file"
    if case == "glb-version-1":
        write_glb(tmp_path / "m.glb", TET_V, TET_F)
        data = bytearray((tmp_path / "m.glb").read_bytes())
        data[4] = 1
        (tmp_path / "m.glb").write_bytes(bytes(data))
        return tmp_path / "m.glb", "only glTF 2.0"
    if case == "glb-truncated":
        write_glb(tmp_path / "m.glb", TET_V, TET_F)
        (tmp_path / "m.glb").write_bytes((tmp_path / "m.glb").read_bytes()[:-20])
        return tmp_path / "m.glb", "truncated GLB"
    if case in ("gltf-index-out-of-range", "gltf-accessor-past-the-end", "gltf-missing-bin",
                "gltf-draco", "gltf-no-triangles", "gltf-bad-node"):
        doc, blob = _gltf_parts(TET_V, [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 4)]
                                if case == "gltf-index-out-of-range" else TET_F)
        doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
        words = {"gltf-index-out-of-range": "vertex index 4 out of range [0, 3]",
                 "gltf-accessor-past-the-end": "reads past the end of buffer view 1",
                 "gltf-missing-bin": "cannot read", "gltf-draco": "Draco",
                 "gltf-no-triangles": "no triangle mesh", "gltf-bad-node": "refers to meshes 3"}[case]
        if case == "gltf-accessor-past-the-end":
            doc["accessors"][1]["count"] = 5
        elif case == "gltf-missing-bin":
            doc["buffers"][0]["uri"] = "gone.bin"
        elif case == "gltf-draco":
            doc["meshes"][0]["primitives"][0]["extensions"] = {"KHR_draco_mesh_compression": {}}
        elif case == "gltf-no-triangles":
            doc["meshes"][0]["primitives"][0]["mode"] = 1
        elif case == "gltf-bad-node":
            doc["nodes"][0]["mesh"] = 3
        (tmp_path / "m.gltf").write_text(json.dumps(doc))
        return tmp_path / "m.gltf", words
    raise AssertionError(case)


BAD_FILES = ["missing", "directory", "fifo", "broken-symlink", "unknown-extension", "no-extension",
             "empty-file", "not-a-mesh", "truncated-binary-ply", "truncated-in-faces",
             "truncated-in-vertices", "truncated-header", "huge-counts", "nan", "inf",
             "face-index-out-of-range", "negative-face-index", "ply-face-without-indices", "ply-quad-index-out-of-range", "point-cloud", "zero-face-obj",
             "obj-index-out-of-range", "obj-index-zero", "obj-nan", "obj-garbage-number",
             "obj-binary-junk", "off-truncated", "off-not-off", "stl-junk", "gltf-junk",
             "gltf-not-a-document", "glb-junk", "glb-not-glb", "glb-version-1", "glb-truncated",
             "gltf-index-out-of-range", "gltf-accessor-past-the-end", "gltf-missing-bin",
             "gltf-draco", "gltf-no-triangles", "gltf-bad-node"]


@pytest.mark.parametrize("case", BAD_FILES)
def test_bad_files_raise_one_line_mesh_errors(tmp_path, capfd, case):
    path, words = _make_bad(tmp_path, case)
    with pytest.raises(MeshError) as info:
        load_mesh(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert words in msg, msg
    out, err = capfd.readouterr()
    assert out == "" and err == "", "open3d/RPly must not print on the terminal"
