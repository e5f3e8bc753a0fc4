"""Field ``geodesic``: geodesic distance from the head ([LV99], section 1.2 of the paper).

The simplest alternative to the harmonic field: ``f(v) = d(head, v)``. Level sets are geodesic
circles around the head, so the contour graph follows the limbs like the harmonic field does,
but nothing keeps the function free of extra extrema: every point where two shortest paths
from the head meet on the far side of a bulge (the rump, a heel, the belly) is a local maximum,
and the Reeb-graph filtering (σ, β) must absorb them. See docs/fields.md for measured counts.

Three discretisations (``method``):

* ``heat`` (default): the heat method (Crane, Weischedel & Wardetzky 2013) of potpourri3d on
  the intrinsic Delaunay triangulation. Smooth, about 1 % of the diameter off the true
  distance, factored once per mesh so further queries cost two back-substitutions (what
  ``geodesic-integral`` relies on).
* ``fmm``: fast marching (potpourri3d). First order, upwind: every vertex but the source
  has a neighbour with a smaller value, so no spurious minimum appears.
* ``dijkstra``: shortest paths along mesh edges (the paper's own Dirichlet values). Exact on
  the edge graph, but overestimates surface distance by the zig-zag of the edges (6 % on an
  icosphere); no spurious minimum either.

The distances are :mod:`skelframe_plugins.lib.geodesic`; the input checks and the extrema
count of ``info`` are :mod:`skelframe_plugins.toolkit.fields`, shared with the other fields.
"""
from __future__ import annotations

import time

import numpy as np

from skelframe import hookimpl
from skelframe.artifacts import ScalarField
from skelframe.context import RunContext
from skelframe.stages import FieldSolver
from skelframe_plugins.lib.geodesic import METHODS, geodesic_distance, heat_factor_seconds
from skelframe_plugins.toolkit.fields import check_field_input, extrema_info, is_positive_number

__all__ = ["GeodesicField"]

class GeodesicField(FieldSolver):
    """Geodesic distance from the head [LV99]: heat method, fast marching or edge Dijkstra.

    Parameters
    ----------
    method : {"heat", "fmm", "dijkstra"}
        Discretisation (module docstring): ``heat`` is smooth and accurate, ``fmm`` and
        ``dijkstra`` never create a spurious minimum.
    t_coef : float
        Heat-method diffusion time factor, in (0, 100]; ignored by the other methods.

    Notes
    -----
    ``values`` are distances in mesh units, 0 at the head, which is the global minimum.
    Only the head is used; the extremities are checked but do not enter the function.
    """

    name = "geodesic"

    def __init__(self, method: str = "heat", t_coef: float = 1.0):
        self.method = method
        self.t_coef = t_coef

    def validate(self):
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
        d = geodesic_distance(mesh, head, self.method, self.t_coef, store)
        t2 = time.perf_counter()
        info = {"method": self.method,
                "time": {"factor": round(factor, 6), "solve": round(t2 - t1, 6),
                         "total": round(t2 - t0, 6)},
                "max_distance": float(d.max()),
                "extrema": extrema_info(mesh, d, np.concatenate([[head], ext]))}
        return ScalarField(values=d, name=self.name, params=self.get_params(), info=info)


@hookimpl
def register_field_solvers(register):
    register(GeodesicField)
