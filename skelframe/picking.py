"""Turning ``--head`` and ``--endpoints`` specs into vertex ids."""
from __future__ import annotations

import numpy as np

from .artifacts import Mesh
from .errors import SkelframeError

__all__ = ["resolve_vertex", "resolve_head", "resolve_vertices", "named_endpoints", "nearest_vertex",
           "MAX_SNAP_FRACTION"]

#: a point further than this fraction of the bounding-box diagonal from every vertex is refused
MAX_SNAP_FRACTION = 0.05


def resolve_vertex(mesh: Mesh, spec: str, what: str = "head") -> int:
    """A vertex id from ``"123"`` or a point ``"x,y,z"`` snapped to the nearest vertex.

    Raises
    ------
    SkelframeError
        Malformed spec, index out of range, or a point far from the surface (more than
        5% of the bounding-box diagonal from any vertex).
    """
    s = str(spec).strip()
    parts = [x.strip() for x in s.split(",")]
    if len(parts) == 1:
        try:
            idx = int(parts[0])
        except ValueError:
            raise SkelframeError(f"{what} must be a vertex index or a point x,y,z; got {spec!r}") from None
        if not 0 <= idx < mesh.n_vertices:
            raise SkelframeError(f"{what} vertex {idx} is out of range (the mesh has {mesh.n_vertices} vertices)")
        return idx
    if len(parts) != 3:
        raise SkelframeError(f"{what} point must have 3 coordinates x,y,z; got {spec!r}")
    try:
        p = np.array([float(x) for x in parts])
    except ValueError:
        raise SkelframeError(f"{what} point must be numbers x,y,z; got {spec!r}") from None
    if not np.all(np.isfinite(p)):
        raise SkelframeError(f"{what} point must be finite; got {spec!r}")
    d = np.linalg.norm(mesh.vertices - p, axis=1)
    idx = int(np.argmin(d))
    diag = float(np.linalg.norm(mesh.bbox[1] - mesh.bbox[0]))
    if d[idx] > MAX_SNAP_FRACTION * diag:
        raise SkelframeError(
            f"{what} point {spec} is {d[idx]:.4g} from the nearest vertex, more than "
            f"{MAX_SNAP_FRACTION:.0%} of the mesh's size ({diag:.4g}): is it in the mesh's units and axes?")
    return idx


def resolve_head(mesh: Mesh, spec: str) -> int | str:
    """``--head``: ``"auto"`` (the run's ``head`` stage finds it) or a vertex, as
    :func:`resolve_vertex` reads it."""
    if str(spec).strip().lower() == "auto":
        return "auto"
    return resolve_vertex(mesh, spec, "head")


def named_endpoints(config: dict, mesh: Mesh, spec: str | None, registry) -> dict:
    """``config`` with the endpoints ``--endpoints SPEC`` names, for ``mesh``: the registry's
    vertex detector and the vertices of ``spec`` (:func:`resolve_vertices`); ``config``
    itself when ``spec`` is None or ``"auto"``."""
    if spec is None or spec.strip() == "auto":
        return config
    from .config import merge

    verts = resolve_vertices(mesh, spec)
    return merge(config, {"endpoints": {"name": registry.vertex_detector(), "vertices": verts}})


def resolve_vertices(mesh: Mesh, spec: str, what: str = "endpoint") -> list[int]:
    """Vertex ids from a ``;``-separated list of indices or points."""
    items = [x for x in str(spec).split(";") if x.strip()]
    if not items:
        raise SkelframeError(f"--endpoints got an empty list: {spec!r}")
    return [resolve_vertex(mesh, x, what) for x in items]


def nearest_vertex(mesh: Mesh, point) -> int:
    """The id of the vertex of ``mesh`` nearest to ``point`` ((3,) float; ties: lowest id)."""
    return int(np.argmin(np.linalg.norm(mesh.vertices - np.asarray(point, dtype=np.float64), axis=1)))
