"""Endpoint detector ``manual``: the user names the extremity vertices (paper, section 2.2).

Each extremity gets the Dijkstra surface distance from the head as its Dirichlet value.
"""
from __future__ import annotations

import numpy as np

from skelframe import hookimpl
from skelframe.artifacts import Endpoints
from skelframe.errors import ConfigError, StageError
from skelframe.stages import EndpointDetector

from skelframe.picking import nearest_vertex

from skelframe_plugins.lib.geodesic import check_vertex, surface_distance

__all__ = ["ManualEndpoints", "manual_endpoints"]


def manual_endpoints(mesh, head: int, vertices) -> tuple[np.ndarray, np.ndarray]:
    """Check the chosen extremities and give each its distance from the head.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
    head : int
    vertices : sequence of int, length k >= 1

    Returns
    -------
    ids : (k,) int64, in the order given
    values : (k,) float64, surface distance from ``head``

    Raises
    ------
    StageError
        No vertex given, an index out of range, an endpoint equal to the head, a repeated
        endpoint, or an endpoint on another connected component than the head.
    """
    head = check_vertex(mesh, head, "head vertex")
    vertices = list(vertices)
    if not vertices:
        raise StageError("manual endpoints: no vertex given (set endpoints.vertices = [...] or use "
                         "endpoints.name = \"auto\")")
    ids = [check_vertex(mesh, v, "endpoint") for v in vertices]
    if head in ids:
        raise StageError(f"manual endpoints: endpoint {head} is the head vertex")
    seen: set = set()
    for v in ids:
        if v in seen:
            raise StageError(f"manual endpoints: endpoint {v} is given twice")
        seen.add(v)
    ids = np.asarray(ids, dtype=np.int64)
    d = surface_distance(mesh, head)[ids]
    far = ~np.isfinite(d)
    if far.any():
        raise StageError(f"manual endpoints: endpoint {int(ids[far][0])} cannot be reached from head "
                         f"{head} along the surface (another connected component)")
    return ids, d


class ManualEndpoints(EndpointDetector):
    """User-chosen extremity vertices; Dirichlet values = surface distance from the head."""

    name = "manual"
    takes_vertices = True

    def __init__(self, vertices: list | tuple = ()):
        # stored as given (scikit-learn rule), so get_params() round-trips; an immutable
        # default avoids the shared-mutable-default trap
        self.vertices = vertices

    @classmethod
    def example_params(cls):
        """The fox's four paws and tail tip (``examples/fox/fox.ply``, head 148), where the
        automatic detector finds them: the default ``()`` names no vertex, so cannot run.

        Returns
        -------
        dict
            ``{"vertices": [...]}``, five vertex ids.
        """
        # on the synthetic stand-in of an installed wheel (thousands of vertices, its head on
        # the muzzle) these are just five distinct vertices: enough to check the mechanics
        return {"vertices": [46, 86, 131, 204, 243]}

    def validate(self):
        v = self.vertices
        ok = isinstance(v, (list, tuple, np.ndarray)) and all(
            isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in v)
        if not ok:
            raise ConfigError(f"endpoints.vertices must be a list of vertex indices, got {v!r}")

    def check_mesh(self, mesh):
        """Every given vertex must be a vertex of the input mesh (checked before any work)."""
        for v in self.vertices:
            if not 0 <= int(v) < mesh.n_vertices:
                raise StageError(f"endpoint vertex {v!r} is out of range (the mesh has "
                                 f"{mesh.n_vertices} vertices)")

    def for_mesh(self, source, work):
        """The same extremities on a repaired proxy: each given vertex of ``source`` becomes
        the nearest vertex of ``work``."""
        if work is source or not len(self.vertices):
            return self
        pts = source.vertices[np.asarray(self.vertices, dtype=np.int64)]
        return type(self)(**{**self.get_params(), "vertices": [nearest_vertex(work, p) for p in pts]})

    def run(self, mesh, head):
        self.validate()
        ids, d = manual_endpoints(mesh, head, self.vertices)
        return Endpoints(int(head), ids, d, method=self.name,
                         info={"given": [int(x) for x in self.vertices]})


@hookimpl
def register_endpoint_detectors(register):
    register(ManualEndpoints)
