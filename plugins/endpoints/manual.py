"""Endpoint detector ``manual``: the user names the extremity vertices (paper, section 2.2).

Each extremity gets the Dijkstra surface distance from the head as its Dirichlet value.
"""
from __future__ import annotations

import numpy as np

from skelframe import hookimpl
from skelframe.artifacts import Endpoints
from skelframe.errors import ConfigError, StageError
from skelframe.stages import EndpointDetector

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

    def __init__(self, vertices: list | tuple = ()):
        # stored as given (scikit-learn rule), so get_params() round-trips; an immutable
        # default avoids the shared-mutable-default trap
        self.vertices = vertices

    def validate(self):
        v = self.vertices
        ok = isinstance(v, (list, tuple, np.ndarray)) and all(
            isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in v)
        if not ok:
            raise ConfigError(f"endpoints.vertices must be a list of vertex indices, got {v!r}")

    def run(self, mesh, head):
        self.validate()
        ids, d = manual_endpoints(mesh, head, self.vertices)
        return Endpoints(int(head), ids, d, method=self.name,
                         info={"given": [int(x) for x in self.vertices]})


@hookimpl
def register_endpoint_detectors(register):
    register(ManualEndpoints)
