"""Field ``geodesic-integral``: the integral of geodesic distances [HSKK01] (Hilaga et al. 2001).

``mu(v) = sum_i a_i d(v, s_i)`` over sources ``s_i`` spread evenly on the surface, ``a_i`` the
area each source stands for. The result is the mean geodesic distance from ``v`` to the whole
surface: small at the centre of the body, large at the tips of the limbs, the head included.
It needs no head and no endpoints at all, which makes it the field to try when endpoint
detection is the problem, and it is invariant to pose (isometry) by construction.

Orientation: ``mu`` is kept as it is (minimum at the body's centre). The head is then one of
the maxima, or on a shoulder of the function, not the minimum; the graph builder finds the
head node as the leaf nearest the head vertex when the head is no extremum
(``graph_reeb.find_head_node``), so the skeleton is still rooted at the head. Flipping the
sign would not help: ``-mu`` has its minima at *all* extremities, the head among them.
"""
from __future__ import annotations

import time

import numpy as np

from skelframe import hookimpl
from skelframe.artifacts import ScalarField
from skelframe.context import RunContext
from skelframe.stages import FieldSolver
from skelframe_plugins.lib.extrema import is_strict_max
from skelframe_plugins.lib.geodesic import geodesic_distance, heat_factor_seconds
from skelframe_plugins.toolkit.fields import check_field_input, extrema_info, is_positive_number

__all__ = ["METHODS", "vertex_areas", "farthest_point_sources", "geodesic_integral",
           "GeodesicIntegralField"]

METHODS = ("heat", "dijkstra")
MAX_SOURCES = 1024


def vertex_areas(mesh) -> np.ndarray:
    """Barycentric vertex areas: a third of the area of every incident triangle.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh

    Returns
    -------
    A : (n,) float64
        Sums to the surface area.
    """
    A = np.zeros(mesh.n_vertices, dtype=np.float64)
    third = np.repeat(mesh.face_areas / 3.0, 3)
    # np.add.at sums in index order: deterministic, unlike a parallel scatter
    np.add.at(A, mesh.faces.reshape(-1), third)
    return A


def farthest_point_sources(mesh, first: int, k: int, method: str = "heat",
                           t_coef: float = 1.0, store: dict | None = None):
    """Farthest-point sampling of ``k`` sources, starting at ``first``, and their distances.

    Each new source is the vertex farthest from all sources so far (ties: lowest id), so the
    sources spread evenly over the surface; the distance field of each source is computed once
    and serves both the sampling and the integral.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
    first : int
        First source (the head: makes the sampling reproducible and independent of ids).
    k : int
        Number of sources; capped at the number of vertices.
    method : {"heat", "dijkstra"}
    t_coef : float
    store : dict, optional
        The run's store for ``mesh``: the heat solver is factored once for all sources.

    Returns
    -------
    sources : (k,) int64
    D : (k, n) float64
        ``D[i]`` is the geodesic distance from ``sources[i]``.
    """
    n = mesh.n_vertices
    k = min(int(k), n)
    store = {} if store is None else store          # one heat factorisation for all sources
    sources = np.empty(k, dtype=np.int64)
    D = np.empty((k, n), dtype=np.float64)
    s = int(first)
    dmin = None
    for i in range(k):
        sources[i] = s
        D[i] = geodesic_distance(mesh, s, method, t_coef, store)
        dmin = D[i].copy() if dmin is None else np.minimum(dmin, D[i])
        dmin[sources[: i + 1]] = -1.0   # never pick a source twice (heat values are ~0, not 0)
        s = int(np.argmax(dmin))
    return sources, D


def geodesic_integral(mesh, sources: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted integral of geodesic distances, normalised to [0, 1].

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
    sources : (k,) int64
    D : (k, n) float64
        Distance from each source to every vertex.

    Returns
    -------
    mu : (n,) float64
        ``(m - min m) / (max m - min m)`` with ``m(v) = sum_i a_i D[i, v]``. Hilaga et al.
        divide by ``max m`` only; the affine change does not move any critical point.
    a : (k,) float64
        Weight of each source: the area of its geodesic Voronoi cell (vertices nearest to it,
        ties to the lower source index) over the total area, so ``sum(a) == 1``.
    """
    A = vertex_areas(mesh)
    nearest = np.argmin(D, axis=0)             # first minimum: deterministic ties
    a = np.bincount(nearest, weights=A, minlength=len(sources))
    a = a / a.sum()
    m = a @ D
    lo, hi = float(m.min()), float(m.max())
    mu = (m - lo) / (hi - lo) if hi > lo else np.zeros_like(m)
    return mu, a


class GeodesicIntegralField(FieldSolver):
    """Integral of geodesic distances [HSKK01]: minimum at the body's centre, maxima at the tips.

    Parameters
    ----------
    sources : int
        Number of farthest-point sources, 2-1024. Default 64: ``mu`` integrates a Lipschitz
        function, so an evenly spread sample converges fast, but the maxima (the future
        leaves) are what must come out right. Measured against the exact discrete integral
        (every vertex a source) on fox (290 vertices) and spot (2,930), error as a fraction
        of the range: 32 sources leave 3.3-3.6 % max / 1.0 % mean and on spot one maximum
        0.14 of the model's size away from any exact one; 64 leave 0.8-1.1 % max / 0.2 %
        mean with exactly the exact maxima; 128 add little. (Hilaga et al.'s sampling radius
        sqrt(0.005 area) gives about 64 cells too.) Cost is one heat query per source: on
        the 97k-face horse about 1.3 s with 32 sources, 2.0-2.5 s with 64.
    method : {"heat", "dijkstra"}
        Distance per source. ``heat`` is factored once and queried ``sources`` times.
    t_coef : float
        Heat-method diffusion time factor, in (0, 100].

    Notes
    -----
    Endpoints are not used (only checked); the head seeds the sampling. ``info`` records the
    sources, their weights and whether the head is a maximum. Memory: ``sources x n`` floats.
    """

    name = "geodesic-integral"

    def __init__(self, sources: int = 64, method: str = "heat", t_coef: float = 1.0):
        self.sources = sources
        self.method = method
        self.t_coef = t_coef

    def validate(self):
        self._check(isinstance(self.sources, int) and not isinstance(self.sources, bool)
                    and 2 <= self.sources <= MAX_SOURCES, "sources", f"an integer 2-{MAX_SOURCES}")
        self._check(isinstance(self.method, str) and self.method in METHODS, "method",
                    f"one of {', '.join(METHODS)}")
        self._check(is_positive_number(self.t_coef, 0.0, 100.0), "t_coef", "a number in (0, 100]")

    def run(self, mesh, endpoints, context=None):
        self.validate()
        store = RunContext.ensure(context).store(mesh)
        head, ext = check_field_input(mesh, endpoints, self.name)
        t0 = time.perf_counter()
        factor = heat_factor_seconds(mesh, self.method, self.t_coef, store)
        t1 = time.perf_counter()
        src, D = farthest_point_sources(mesh, head, self.sources, self.method, self.t_coef, store)
        t2 = time.perf_counter()
        mu, a = geodesic_integral(mesh, src, D)
        t3 = time.perf_counter()
        ex = extrema_info(mesh, mu, np.concatenate([[head], ext]))
        ex["head_is_max"] = bool(is_strict_max(mesh.adjacency, mu, [head])[0])
        info = {"method": self.method, "orientation": "minimum at the body centre (mu as is)",
                "sources": [int(s) for s in src], "weights": [float(x) for x in a],
                "centre_vertex": int(np.lexsort((np.arange(len(mu)), mu))[0]),
                "time": {"factor": round(factor, 6), "distances": round(t2 - t1, 6),
                         "integral": round(t3 - t2, 6), "total": round(t3 - t0, 6)},
                "extrema": ex}
        return ScalarField(values=mu, name=self.name, params=self.get_params(), info=info)


@hookimpl
def register_field_solvers(register):
    register(GeodesicIntegralField)
