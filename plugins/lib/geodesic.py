"""Geodesic distances on a mesh: along its edges (Dijkstra), by the heat method, by fast marching.

The paper (section 2.2) gives every extremity the Dijkstra distance from the head as its
Dirichlet value; the same distance drives automatic extremity detection. The heat method
and fast marching (potpourri3d) serve the geodesic fields.
"""
from __future__ import annotations

import time

import numpy as np

from skelframe.errors import StageError

__all__ = ["METHODS", "surface_distance", "check_vertex", "heat_solver", "heat_factor_seconds", "geodesic_distance"]

#: the discretisations of :func:`geodesic_distance`
METHODS = ("heat", "fmm", "dijkstra")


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


def heat_solver(mesh, t_coef: float = 1.0, store: dict | None = None):
    """The potpourri3d heat-method solver of ``mesh``, factored once per ``store``.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
    t_coef : float
        Diffusion time as a multiple of the squared mean edge length (1 is Crane et al.'s
        choice; larger is smoother and less accurate).
    store : dict, optional
        The run's store for ``mesh`` (``RunContext.store(mesh)``) that keeps the factored
        solver; without one, it is factored for this call alone.

    Returns
    -------
    solver : potpourri3d.MeshHeatMethodDistanceSolver
        ``solver.compute_distance(v) -> (n,) float64``; about 36 ms per query on the
        48k-vertex horse once the 0.5 s factorisation is done.
    factor_seconds : float
        Time spent factoring in this call (0 when it came from the store).
    """
    store = {} if store is None else store
    key = ("heat-solver", float(t_coef))
    if key in store:
        return store[key], 0.0
    try:
        import potpourri3d as pp3d
    except ImportError as exc:   # optional at import time, fails on first use with the reason
        raise StageError(f"geodesic method 'heat' needs potpourri3d ({exc})") from None
    t0 = time.perf_counter()
    try:
        solver = pp3d.MeshHeatMethodDistanceSolver(mesh.vertices, mesh.faces, t_coef=key[1],
                                                   use_robust=True)
    except (ValueError, RuntimeError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise StageError(f"the heat method cannot use this mesh ({msg}); try "
                         "method='dijkstra' or a repair stage") from None
    store[key] = solver
    return solver, time.perf_counter() - t0


def heat_factor_seconds(mesh, method: str, t_coef: float, store: dict | None) -> float:
    """Factor the heat solver of ``mesh`` into ``store`` now when ``method`` is ``heat``, so that
    a field can report the factorisation apart from its queries; the seconds it took (0 for
    the other methods, or when ``store`` already held it)."""
    if method != "heat":
        return 0.0
    return heat_solver(mesh, t_coef, store)[1]


def geodesic_distance(mesh, source: int, method: str = "heat", t_coef: float = 1.0,
                      store: dict | None = None) -> np.ndarray:
    """Geodesic distance from one vertex to every vertex.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
        One connected piece (see :func:`skelframe_plugins.toolkit.fields.check_field_input`).
    source : int
        Source vertex id.
    method : {"heat", "fmm", "dijkstra"}
    t_coef : float
        Heat-method diffusion time factor (``heat`` only).
    store : dict, optional
        Keeps the heat solver between calls (:func:`heat_solver`).

    Returns
    -------
    d : (n,) float64
        ``d[source] == 0``, non-negative, in mesh units.
    """
    if method == "heat":
        solver, _ = heat_solver(mesh, t_coef, store)
        d = np.asarray(solver.compute_distance(int(source)), dtype=np.float64).reshape(-1)
    elif method == "fmm":
        import potpourri3d as pp3d

        try:
            fm = pp3d.MeshFastMarchingDistanceSolver(mesh.vertices, mesh.faces)
            d = np.asarray(fm.compute_distance([[(int(source), [])]]), dtype=np.float64).reshape(-1)
        except (ValueError, RuntimeError) as exc:
            raise StageError(f"fast marching cannot use this mesh ({exc}); try "
                             "method='dijkstra'") from None
    elif method == "dijkstra":
        d = surface_distance(mesh, source)
    else:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if not np.all(np.isfinite(d)):
        raise StageError(f"geodesic distance ({method}) is not finite on "
                         f"{int(np.count_nonzero(~np.isfinite(d)))} vertices")
    return d
