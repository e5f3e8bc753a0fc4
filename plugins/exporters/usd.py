"""Exporter ``usd``: ``skeleton.usda`` (or ``.usdc``), a UsdSkel skeleton with the input mesh bound.

Layout of the file (``<root>`` is the ``default_prim`` parameter, or the mesh file's stem)::

    /<root>            SkelRoot, the stage's defaultPrim
    /<root>/Skeleton   Skeleton: joints, jointNames, bindTransforms, restTransforms
    /<root>/Mesh       Mesh (the *input* mesh, not a repaired proxy) with UsdSkel.BindingAPI:
                       skel:skeleton -> Skeleton, primvars:skel:jointIndices / jointWeights
                       (vertex interpolation), primvars:skel:geomBindTransform = identity

Joint tokens are paths (``Root/Spine/Neck``) in parents-before-children order; each element is
the joint's name passed through ``Tf.MakeValidIdentifier`` and made unique over the whole
skeleton (Blender names bones after the last element). The original names are kept in
``jointNames``. Bind transforms are world-space joint frames (identity rotation, translation =
joint position); rest transforms are the same frames relative to the parent joint.

Binding: the skinning stage's weights (``result.rig.weights``, an ``(n, j)`` sparse matrix) are
written as ``primvars:skel:jointIndices`` / ``jointWeights`` with vertex interpolation and
``elementSize`` = the most influences any vertex has; each vertex's influences are sorted by
weight (largest first, ties by joint index), padded with joint 0 and weight 0, and normalised
to sum to 1 (UsdSkel does not normalise on read). Without weights (``skinning.name = "none"``,
or a result built by hand) every vertex is bound rigidly (element size 1, weight 1) to its
nearest bone's parent joint, or to the leaf joint beyond it (:mod:`skelframe_plugins.lib.binding`).
The layer's documentation string and the SkelRoot's documentation say which binding it is.

Coordinates: by default the file keeps the mesh's own coordinates and units, so reading it
back gives the positions of ``skeleton.json``. ``scale`` multiplies every coordinate and
``up_axis`` different from ``source_up_axis`` rotates them (Y-up to Z-up is
``(x, y, z) -> (x, -z, y)``); what was done is recorded in the layer's
``customLayerData["skelframe"]`` (the conversions are :mod:`skelframe_plugins.lib.axes`, shared with the BVH exporter).

``pxr`` is imported on first use, so loading the plugin stays cheap.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from skelframe import __version__, hookimpl
from skelframe.atomic import atomic_path
from skelframe.errors import StageError
from skelframe.stages import Exporter

from skelframe_plugins.lib.axes import AXES, SOURCE_AXES, convert_points, coordinate_record, source_up_axis
from skelframe_plugins.lib.binding import rigid_binding
from skelframe_plugins.lib.names import make_unique

__all__ = ["UsdExporter", "joint_tokens", "joint_frames", "build_stage"]

FORMATS = ("usda", "usdc")

BINDING_NOTE = ("Rigid binding: each mesh vertex is bound with weight 1 to the joint at the head "
                "(parent end) of its nearest bone (point-segment distance), or to the leaf joint "
                "beyond it; no skinning stage ran.")


# -- pure helpers (numpy only) -----------------------------------------------------------

def joint_tokens(names, parents, sanitise) -> list[str]:
    """UsdSkel joint paths: sanitised unique names joined along the hierarchy.

    Parameters
    ----------
    names : sequence of str, length j
    parents : (j,) int
        Parents before children, -1 for a root.
    sanitise : callable str -> str
        Turns a name into a valid path element (``Tf.MakeValidIdentifier``).

    Returns
    -------
    list of str, length j
        ``"Root/Spine/Neck"``-style tokens.
    """
    leaf = make_unique([sanitise(str(n)) for n in names])
    tokens: list[str] = []
    for i, p in enumerate(np.asarray(parents, dtype=np.int64)):
        tokens.append(leaf[i] if p < 0 else f"{tokens[p]}/{leaf[i]}")
    return tokens


def joint_frames(joints: np.ndarray, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World (bind) and parent-relative (rest) joint matrices, USD row-vector convention.

    Parameters
    ----------
    joints : (j, 3) float
        Joint positions.
    parents : (j,) int
        Parent indices, -1 for a root.

    Returns
    -------
    bind : (j, 4, 4) float64
        Identity rotation, translation (last row) = joint position.
    rest : (j, 4, 4) float64
        Identity rotation, translation = position minus the parent's (the position itself
        for a root), so composing rest transforms down the hierarchy gives ``bind``.
    """
    c = np.asarray(joints, dtype=np.float64)
    p = np.asarray(parents, dtype=np.int64)
    local = c.copy()
    has = p >= 0
    local[has] = c[has] - c[p[has]]
    bind = np.tile(np.eye(4), (len(c), 1, 1))
    rest = bind.copy()
    bind[:, 3, :3] = c
    rest[:, 3, :3] = local
    return bind, rest


def _influences(rig, points_count: int, joints, parents, points):
    """(indices (n, k) int32, weights (n, k) float32, k, how) from the rig's weights or rigidly.

    Each row lists its vertex's joints by decreasing weight (ties: lower joint index first),
    padded with joint 0 and weight 0, weights normalised to sum to 1.
    """
    w = getattr(rig, "weights", None)
    if w is None:
        idx = rigid_binding(points, joints, parents).astype(np.int32)
        return idx[:, None], np.ones((points_count, 1), np.float32), 1, "rigid_nearest_bone"
    import scipy.sparse as sp

    w = sp.csr_matrix(w, dtype=np.float64, copy=True)
    if w.shape != (points_count, len(joints)):
        raise StageError(f"skin weights must have shape ({points_count}, {len(joints)}), got {w.shape}")
    w.sum_duplicates()
    w.eliminate_zeros()
    if w.nnz and (not np.all(np.isfinite(w.data)) or w.data.min() < 0):
        raise StageError("skin weights must be finite and non-negative")
    counts = np.diff(w.indptr)
    total = np.asarray(w.sum(axis=1)).ravel()
    if points_count and not np.all(total > 0):
        bad = int(np.nonzero(~(total > 0))[0][0])
        raise StageError(f"skin weights: vertex {bad} has no weight (every vertex needs one)")
    k = max(1, int(counts.max(initial=0)))
    rows = np.repeat(np.arange(points_count), counts)
    # within each row: the largest weight first, ties by joint index (rows stay grouped)
    o = np.lexsort((w.indices, -w.data, rows))
    slot = np.arange(w.nnz) - w.indptr[rows]
    idx = np.zeros((points_count, k), np.int32)
    wt = np.zeros((points_count, k), np.float64)
    idx[rows, slot] = w.indices[o]
    wt[rows, slot] = w.data[o] / total[rows]
    return idx, wt.astype(np.float32), k, "skin_weights"


def _identifier(name: str) -> str:
    from pxr import Tf

    return Tf.MakeValidIdentifier(name)


def build_stage(result, *, up_axis: str = "Y", source_up_axis: str = "Y",
                meters_per_unit: float = 1.0, scale: float = 1.0, default_prim: str | None = None):
    """The UsdSkel stage of a :class:`~skelframe.pipeline.RunResult`, in memory.

    Parameters
    ----------
    result : RunResult
        Uses ``result.skeleton`` and ``result.mesh`` (the input mesh, never the repaired
        ``work_mesh``), and ``result.rig.weights`` when a skinning stage provided them.
    up_axis, source_up_axis : {"Y", "Z"}
    meters_per_unit, scale : float
    default_prim : str, optional
        Name of the SkelRoot; defaults to the mesh file's stem, else ``"Model"``.

    Returns
    -------
    pxr.Usd.Stage
        On an anonymous layer; ``stage.GetRootLayer().Export(path)`` writes it.
    """
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

    sk = result.skeleton
    mesh = result.mesh
    rig = result.rig if hasattr(result, "rig") else None
    joints = convert_points(sk.joints, scale, source_up_axis, up_axis)
    points = convert_points(mesh.vertices, scale, source_up_axis, up_axis)

    root_name = default_prim or (Path(mesh.path).stem if mesh.path else "") or "Model"
    root_name = _identifier(root_name)

    layer = Sdf.Layer.CreateAnonymous("skeleton.usda")
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))

    root = UsdSkel.Root.Define(stage, Sdf.Path("/" + root_name))
    stage.SetDefaultPrim(root.GetPrim())

    skel = UsdSkel.Skeleton.Define(stage, root.GetPath().AppendChild("Skeleton"))
    tokens = joint_tokens(sk.names, sk.parents, _identifier)
    skel.CreateJointsAttr(Vt.TokenArray(tokens))
    skel.CreateJointNamesAttr(Vt.TokenArray([str(n) for n in sk.names]))
    bind, rest = joint_frames(joints, sk.parents)
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(*m.ravel().tolist()) for m in bind]))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(*m.ravel().tolist()) for m in rest]))

    geom = UsdGeom.Mesh.Define(stage, root.GetPath().AppendChild("Mesh"))
    pts32 = points.astype(np.float32)
    geom.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts32))
    geom.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(mesh.n_faces, 3, np.int32)))
    geom.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.faces.reshape(-1).astype(np.int32)))
    geom.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    geom.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    if len(pts32):
        lo, hi = pts32.min(axis=0), pts32.max(axis=0)
        geom.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*lo.tolist()), Gf.Vec3f(*hi.tolist())]))

    idx, wt, k, how = _influences(rig, mesh.n_vertices, joints, sk.parents, points)
    binding = UsdSkel.BindingAPI.Apply(geom.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray.FromNumpy(idx.reshape(-1)))
    binding.CreateJointWeightsPrimvar(False, k).Set(Vt.FloatArray.FromNumpy(wt.reshape(-1)))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))

    method = str(getattr(rig, "method", "") or "") if how == "skin_weights" else ""
    note = BINDING_NOTE if how == "rigid_nearest_bone" else (
        f"Skin weights from the skinning stage {method or '(unnamed)'!r}, up to {k} influence"
        f"{'s' if k > 1 else ''} per vertex.")
    coords = coordinate_record(scale, source_up_axis, up_axis, meters_per_unit)
    where = "in the mesh's own coordinates and units" if coords["coordinates"] == "mesh" else (
        f"converted: {coords['axis_mapping']}, scaled by {coords['scale']!r}")
    doc = (f"skelframe {__version__}: animation skeleton ({sk.n_joints} joints, template "
           f"{sk.template!r}) bound to {mesh.path or 'the input mesh'}, {where}. {note}")
    layer.documentation = doc
    root.GetPrim().SetDocumentation(doc)
    layer.customLayerData = {"skelframe": {
        "version": __version__, "binding": how, "influences": int(k),
        "bone_to_joint": "parent" if how == "rigid_nearest_bone" else "weights",
        **({"skinning": method} if method else {}),
        "joints": int(sk.n_joints), "template": str(sk.template), **coords,
    }}
    return stage


class UsdExporter(Exporter):
    """skeleton.usda: UsdSkel skeleton with the input mesh bound by its skin weights (Blender, usdview)."""

    name = "usd"
    filename = "skeleton.usda"
    default = True

    def __init__(self, format: str = "usda", up_axis: str = "Y", source_up_axis: str = "Y",
                 meters_per_unit: float = 1.0, scale: float = 1.0, default_prim: str | None = None):
        self.format = format
        self.up_axis = up_axis
        self.source_up_axis = source_up_axis
        self.meters_per_unit = meters_per_unit
        self.scale = scale
        self.default_prim = default_prim
        if format in FORMATS:
            self.filename = f"skeleton.{format}"

    def validate(self):
        self._check(self.format in FORMATS, "format", "'usda' or 'usdc'")
        self._check(self.up_axis in AXES, "up_axis", "'Y' or 'Z'")
        self._check(self.source_up_axis in SOURCE_AXES, "source_up_axis", "'Y', 'Z' or 'auto'")
        for p in ("meters_per_unit", "scale"):
            v = getattr(self, p)
            self._check(isinstance(v, (int, float)) and not isinstance(v, bool)
                        and math.isfinite(v) and v > 0, p, "a positive number")
        self._check(self.default_prim is None or (isinstance(self.default_prim, str)
                    and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", self.default_prim) is not None),
                    "default_prim", "a valid prim name (letters, digits, _) or None")

    def write(self, result, path):
        """Write ``path``; ``.usda`` / ``.usdc`` in its name choose the format, else ``format``."""
        self.validate()
        source = source_up_axis(result, self.source_up_axis, "export.usd")
        stage = build_stage(result, up_axis=self.up_axis, source_up_axis=source,
                            meters_per_unit=float(self.meters_per_unit), scale=float(self.scale),
                            default_prim=self.default_prim)
        path = Path(path)
        ext = path.suffix.lower().lstrip(".")
        fmt = ext if ext in FORMATS else self.format
        with atomic_path(path) as tmp:
            if not stage.GetRootLayer().Export(str(tmp), args={"format": fmt}):
                raise StageError(f"usd: could not write {path}")


@hookimpl
def register_exporters(register):
    register(UsdExporter)
