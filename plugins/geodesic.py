"""Surface distance along mesh edges (Dijkstra), shared by the endpoint detectors.

Not a stage. The paper (section 2.2) gives every extremity the Dijkstra distance from the
head as its Dirichlet value; the same distance drives automatic extremity detection.
"""
from __future__ import annotations

import numpy as np

from skelframe.errors import StageError

__all__ = ["surface_distance", "check_vertex"]


def check_vertex(mesh, v, what: str = "vertex") -> int:
    """``v`` as an int, or a one-line :class:`StageError` if it is not a vertex id of ``mesh``."""
    try:
        i = int(v)
    except (TypeError, ValueError):
        raise StageError(f"{what} {v!r} is not a vertex index") from None
    if i != v or not 0 <= i < mesh.n_vertices:
        raise StageError(f"{what} {v!r} is out of range (the mesh has {mesh.n_vertices} vertices)")
    return i


def surface_distance(mesh, source: int) -> np.ndarray:
    """Shortest-path length along edges from one vertex to every vertex.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
        Its cached :attr:`~skelframe.artifacts.Mesh.edge_graph` (Euclidean edge lengths) is used.
    source : int
        Source vertex id.

    Returns
    -------
    d : (n,) float64
        Distance from ``source``; ``inf`` on vertices of other connected components.

    Notes
    -----
    One source only: ``scipy.sparse.csgraph.dijkstra`` with a single index runs one search
    (about 10 ms on the 48k-vertex horse), not the all-pairs problem.
    """
    from scipy.sparse.csgraph import dijkstra

    s = check_vertex(mesh, source, "source vertex")
    # edge_graph is symmetric: directed=True reads it as it is (directed=False would build
    # its symmetrised copy first, a third of the time at 1M faces)
    return np.asarray(dijkstra(mesh.edge_graph, directed=True, indices=s), dtype=np.float64)
