"""Exporter ``glb``: ``skeleton.glb``, one binary glTF 2.0 file with the input mesh skinned to the skeleton.

Layout of the file::

    scenes[0].nodes   [mesh node, skeleton root node]
    nodes[0..j-1]     one node per joint, in the skeleton's order: ``name`` (the joint names
                      made unique), ``translation`` = position minus the parent's (the
                      position itself for a root), ``children``; no rotation, no scale
    nodes[j]          ``skelframe_root`` at the origin, only when the skeleton has several
                      roots (a skin's joints need one common root; the validator checks it)
    nodes[-1]         the mesh node: ``mesh`` 0, ``skin`` 0, no transform
    meshes[0]         one triangle primitive: POSITION (float32, min/max), JOINTS_0
                      (unsigned short VEC4), WEIGHTS_0 (float32 VEC4), indices (uint32)
    skins[0]          ``joints`` = the joint nodes in the skeleton's order (JOINTS_0 values
                      are skeleton joint indices), ``skeleton`` = the root node,
                      ``inverseBindMatrices`` = one column-major mat4 per joint, the inverse
                      of the joint's world bind matrix (translation by minus its position)

The mesh is the *input* mesh (``result.mesh``), not the repaired proxy.

Binding: up to 4 influences per vertex. With the skinning stage's weights
(``result.rig.weights``) each vertex keeps its 4 largest weights
(:func:`skelframe_plugins.lib.skin_weights.limit_influences`: ties by the lower joint index,
renormalised), listed by decreasing weight (ties: lower joint index first). Without weights
every vertex is bound rigidly with weight 1 to the joint of its nearest bone
(:func:`skelframe_plugins.lib.binding.rigid_binding`, the USD exporter's convention). Unused
slots hold joint 0 and weight 0. Weights are float32 and sum to exactly 1 for one or two
influences: the last used weight is one minus the others, computed in float32 (the Khronos
validator's tolerance is 0 there).

Coordinates: glTF is Y-up, in metres. By default the file keeps the mesh's own coordinates
(so the positions are those of ``skeleton.json``); ``source_up_axis = "Z"`` rotates a Z-up
mesh to Y-up (``(x, y, z) -> (x, z, -y)``) and ``scale`` multiplies every coordinate
(:mod:`skelframe_plugins.lib.axes`). ``asset.extras["skelframe"]`` records what was done, the
binding and the skeleton's template; ``asset.generator`` is ``"skelframe <version>"``.

The bytes are deterministic: the same result and parameters give the same file.
"""
from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np

from skelframe import __version__, hookimpl
from skelframe.atomic import atomic_path
from skelframe.errors import StageError
from skelframe.stages import Exporter

from skelframe_plugins.lib.axes import SOURCE_AXES, convert_points, coordinate_record, source_up_axis
from skelframe_plugins.lib.binding import rigid_binding
from skelframe_plugins.lib.names import make_unique
from skelframe_plugins.lib.skin_weights import limit_influences

__all__ = ["GltfExporter", "influences", "build_gltf", "INFLUENCES", "EXTRA_ROOT"]

#: influences per vertex (one JOINTS_0 / WEIGHTS_0 set)
INFLUENCES = 4
#: name of the node added above several roots
EXTRA_ROOT = "skelframe_root"
#: rows of the weight matrix made dense at once by :func:`influences`
CHUNK = 16384

_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def _sum_to_one(wt: np.ndarray, used: np.ndarray) -> np.ndarray:
    """float32 weights whose float32 sum is 1: the last used slot is one minus the others."""
    w = wt.astype(np.float32)
    n = len(w)
    last = used.sum(axis=1) - 1                    # slot of the last used weight (>= 0)
    rows = np.arange(n)
    w[rows, last] = 0.0
    rest = np.zeros(n, np.float32)
    for s in range(w.shape[1]):                    # float32 sum, slot order
        rest = (rest + w[:, s]).astype(np.float32)
    w[rows, last] = (np.float32(1.0) - rest).astype(np.float32)
    if np.any(w[rows, last] <= 0):
        bad = int(np.nonzero(w[rows, last] <= 0)[0][0])
        raise StageError(f"glb: vertex {bad}: its weights do not sum to 1 in single precision")
    return w


def influences(rig, points: np.ndarray, joints: np.ndarray, parents: np.ndarray):
    """JOINTS_0 and WEIGHTS_0 of every vertex.

    Parameters
    ----------
    rig : skelframe.artifacts.Rig or None
        ``rig.weights`` ((n, j) sparse, rows summing to 1) when a skinning stage ran.
    points : (n, 3) float
        Mesh vertices, in the same coordinates as ``joints`` (for the rigid binding).
    joints : (j, 3) float
    parents : (j,) int

    Returns
    -------
    joint_idx : (n, 4) uint16
        Skeleton joint indices by decreasing weight (ties: lower index), unused slots 0.
    weights : (n, 4) float32
        Unused slots 0; the float32 sum of every row is exactly 1.
    how : str
        ``"skin_weights"`` or ``"rigid_nearest_bone"``.
    """
    n, j = len(points), len(joints)
    if j > 65536:
        raise StageError(f"glb: {j} joints do not fit JOINTS_0 (unsigned short)")
    w = getattr(rig, "weights", None)
    idx = np.zeros((n, INFLUENCES), np.uint16)
    wt = np.zeros((n, INFLUENCES), np.float64)
    if w is None:
        idx[:, 0] = rigid_binding(points, joints, parents)
        wt[:, 0] = 1.0
        how = "rigid_nearest_bone"
    else:
        import scipy.sparse as sp

        w = sp.csr_matrix(w, dtype=np.float64)
        if w.shape != (n, j):
            raise StageError(f"skin weights must have shape ({n}, {j}), got {w.shape}")
        if w.nnz and (not np.all(np.isfinite(w.data)) or w.data.min() < 0):
            raise StageError("skin weights must be finite and non-negative")
        for start in range(0, n, CHUNK):
            top = limit_influences(w[start:start + CHUNK], INFLUENCES)
            dense = np.zeros((top.shape[0], INFLUENCES + 1), np.float64)
            cols = np.full((top.shape[0], INFLUENCES + 1), j, np.int64)
            counts = np.diff(top.indptr)
            rows = np.repeat(np.arange(top.shape[0]), counts)
            slot = np.arange(top.nnz) - top.indptr[rows]
            cols[rows, slot] = top.indices
            dense[rows, slot] = top.data
            # by decreasing weight, ties by joint index (unused slots: weight 0, index j, last)
            o = np.lexsort((cols, -dense), axis=1)[:, :INFLUENCES]
            c = np.take_along_axis(cols, o, axis=1)
            v = np.take_along_axis(dense, o, axis=1)
            unused = v <= 0
            c[unused], v[unused] = 0, 0.0
            idx[start:start + CHUNK] = c
            wt[start:start + CHUNK] = v
        how = "skin_weights"
    return idx, _sum_to_one(wt, wt > 0), how


def _translation_matrix(t: np.ndarray) -> np.ndarray:
    """(j, 16) float32 column-major mat4s translating by ``t`` ((j, 3))."""
    m = np.tile(np.eye(4, dtype=np.float32).reshape(-1), (len(t), 1))
    m[:, 12:15] = t
    return m


def build_gltf(result, *, scale: float = 1.0, source_up_axis: str = "Y"):
    """The glTF document of a :class:`~skelframe.pipeline.RunResult`, in memory.

    Parameters
    ----------
    result : RunResult
        Uses ``result.skeleton``, ``result.mesh`` (the input mesh) and ``result.rig``.
    scale : float
    source_up_axis : {"Y", "Z"}

    Returns
    -------
    pygltflib.GLTF2
        With its binary blob set; ``b"".join(doc.save_to_bytes())`` is the GLB file.
    """
    import pygltflib as g

    sk = result.skeleton
    mesh = result.mesh
    rig = getattr(result, "rig", None)
    parents = np.asarray(sk.parents, dtype=np.int64)
    joints = convert_points(sk.joints, scale, source_up_axis, "Y")
    points = convert_points(mesh.vertices, scale, source_up_axis, "Y")
    nj = len(joints)
    if nj == 0:
        raise StageError("glb: the skeleton has no joints")

    jidx, wts, how = influences(rig, points, joints, parents)

    pos = points.astype(np.float32)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.uint32).reshape(-1)
    ibm = _translation_matrix(-joints.astype(np.float32))

    blob = bytearray()
    views, accessors = [], []

    def add(data: np.ndarray, count: int, ctype: int, atype: str, target=None, minmax=False):
        while len(blob) % 4:
            blob.append(0)
        raw = np.ascontiguousarray(data).astype(data.dtype.newbyteorder("<"), copy=False).tobytes()
        views.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(raw), target=target))
        blob.extend(raw)
        acc = g.Accessor(bufferView=len(views) - 1, byteOffset=0, componentType=ctype, count=count, type=atype)
        if minmax and count:
            acc.min = [float(x) for x in data.min(axis=0)]
            acc.max = [float(x) for x in data.max(axis=0)]
        accessors.append(acc)
        return len(accessors) - 1

    a_pos = add(pos, len(pos), _FLOAT, "VEC3", _ARRAY_BUFFER, minmax=True)
    a_jnt = add(jidx, len(jidx), _USHORT, "VEC4", _ARRAY_BUFFER)
    a_wgt = add(wts, len(wts), _FLOAT, "VEC4", _ARRAY_BUFFER)
    a_idx = add(faces, len(faces), _UINT, "SCALAR", _ELEMENT_ARRAY_BUFFER)
    a_ibm = add(ibm, nj, _FLOAT, "MAT4")
    while len(blob) % 4:
        blob.append(0)

    names = make_unique([str(n) for n in sk.names] if len(sk.names) == nj else [f"joint_{i}" for i in range(nj)])
    local = joints.copy()
    has = parents >= 0
    local[has] = joints[has] - joints[parents[has]]
    nodes = []
    for i in range(nj):
        kids = [int(c) for c in np.nonzero(parents == i)[0]]
        nodes.append(g.Node(name=names[i], translation=[float(x) for x in local[i]],
                            children=kids or []))
    roots = [int(r) for r in np.nonzero(parents < 0)[0]]
    if len(roots) == 1:
        root = roots[0]
    else:
        root = len(nodes)
        extra = make_unique(names + [EXTRA_ROOT])[-1]
        nodes.append(g.Node(name=extra, children=roots))
    mesh_name = (Path(mesh.path).stem if getattr(mesh, "path", None) else "") or "Mesh"
    mesh_node = len(nodes)
    nodes.append(g.Node(name=mesh_name, mesh=0, skin=0))

    prim = g.Primitive(attributes=g.Attributes(POSITION=a_pos, JOINTS_0=a_jnt, WEIGHTS_0=a_wgt),
                       indices=a_idx, mode=4)
    coords = coordinate_record(float(scale), source_up_axis, "Y", 1.0)
    coords.pop("meters_per_unit", None)
    method = str(getattr(rig, "method", "") or "") if how == "skin_weights" else ""
    doc = g.GLTF2(
        asset=g.Asset(version="2.0", generator=f"skelframe {__version__}",
                      extras={"skelframe": {
                          "version": __version__, "binding": how, "influences": INFLUENCES,
                          **({"skinning": method} if method else {}),
                          "joints": int(nj), "template": str(sk.template), **coords}}),
        scene=0,
        scenes=[g.Scene(nodes=[mesh_node, root])],
        nodes=nodes,
        meshes=[g.Mesh(name=mesh_name, primitives=[prim])],
        skins=[g.Skin(name="Skeleton", joints=list(range(nj)), skeleton=root, inverseBindMatrices=a_ibm)],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=len(blob))],
    )
    doc.set_binary_blob(bytes(blob))
    return doc


class GltfExporter(Exporter):
    """skeleton.glb: binary glTF 2.0, the input mesh skinned to the skeleton (4 influences per vertex)."""

    name = "glb"
    filename = "skeleton.glb"
    default = False

    def __init__(self, scale: float = 1.0, source_up_axis: str = "Y"):
        self.scale = scale
        self.source_up_axis = source_up_axis

    def validate(self):
        self._check(self.source_up_axis in SOURCE_AXES, "source_up_axis", "'Y', 'Z' or 'auto'")
        v = self.scale
        self._check(isinstance(v, (int, float)) and not isinstance(v, bool)
                    and math.isfinite(v) and v > 0, "scale", "a positive number")

    def write(self, result, path):
        """Write ``path`` (a GLB file, whatever its extension)."""
        self.validate()
        source = source_up_axis(result, self.source_up_axis, "export.glb")
        doc = build_gltf(result, scale=float(self.scale), source_up_axis=source)
        data = b"".join(doc.save_to_bytes())
        if data[:4] != b"glTF" or struct.unpack_from("<I", data, 8)[0] != len(data):
            raise StageError(f"glb: could not encode {path}")
        with atomic_path(Path(path)) as tmp:
            Path(tmp).write_bytes(data)


@hookimpl
def register_exporters(register):
    register(GltfExporter)
