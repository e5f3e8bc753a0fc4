"""Field solver ``harmonic``: the Laplace equation with Dirichlet conditions (paper, system (1)).

P1 finite elements (intrinsic Delaunay Laplacian by default), f = 0 at the head and the
endpoint values at the endpoints, then a combinatorial repair so that, on the mesh's own
edge graph (the connectivity the Reeb graph is built on), no vertex other than a
constrained one is a local extremum, comparing ``(value, vertex id)`` pairs.

Why a repair: the intrinsic Laplacian satisfies the maximum principle on the *intrinsic*
triangulation, whose edges are not the mesh's; on the mesh's edges 1 or 2 free extrema
remain on homer, horse and rignet_2982 (:mod:`skelframe_plugins.lib.extrema_repair`;
docs/field-and-endpoints.md explains the repair).
"""
from __future__ import annotations

import time

import numpy as np

from skelframe import hookimpl
from skelframe.artifacts import ScalarField
from skelframe.context import RunContext
from skelframe.errors import ConfigError, StageError
from skelframe.stages import FieldSolver

from skelframe_plugins.lib.extrema import free_extrema, is_strict_max, is_strict_min, sos_rank
from skelframe_plugins.lib.extrema_repair import remove_free_extrema
from skelframe_plugins.lib import laplacian as _laplacian
from skelframe_plugins.lib.laplacian import (DEFAULT_FIELD, LAPLACIANS, ORDERINGS, SOLVERS, check_reachable,
                                             factor_order, laplacian, laplacian_source, recall_solution,
                                             resolve_solver, solve_dirichlet, wants_order)

__all__ = ["HarmonicField", "harmonic_field"]

# -- pure functions -------------------------------------------------------------------------

def harmonic_field(mesh, fixed: np.ndarray, values: np.ndarray, laplacian_kind: str = "intrinsic",
                   solver: str = "auto", repair: bool = True, ordering: str = "auto",
                   store: dict | None = None):
    """Solve system (1) on ``mesh`` and repair the free extrema.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
    fixed : (k,) int64
        Constrained vertex ids (distinct).
    values : (k,) float64
        Their Dirichlet values.
    laplacian_kind : {"intrinsic", "cotangent"}
    solver : see :data:`skelframe_plugins.lib.laplacian.SOLVERS`
    repair : bool
        Run :func:`remove_free_extrema` (turn off only to study the raw solve).
    ordering : see :data:`skelframe_plugins.lib.laplacian.ORDERINGS`
        Elimination order of the factoring solvers (:func:`laplacian_order`).

    Returns
    -------
    f : (n,) float64
    rank : (n,) int64
        The order of the vertices the guarantee holds for (:func:`remove_free_extrema`;
        the ``(value, id)`` order without the repair).
    info : dict
        Timings (``seconds_laplacian``, ``seconds_solve``, ``seconds_repair``), the repair
        report and the raw free-extremum counts.
    """
    fixed = np.asarray(fixed, dtype=np.int64)
    check_reachable(mesh.adjacency, fixed, mesh.components)
    t0 = time.perf_counter()
    store = {} if store is None else store
    L = laplacian(mesh, laplacian_kind, store)
    t1 = time.perf_counter()
    f = recall_solution(store, laplacian_kind, solver, fixed, values, ordering)
    reused = f is not None
    concrete = resolve_solver(solver)
    if f is None:
        f = solve_dirichlet(L, fixed, values, solver=solver,
                            order=factor_order(mesh, laplacian_kind, solver, ordering, store))
    t2 = time.perf_counter()
    info = {"laplacian": laplacian_kind, "laplacian_source": laplacian_source(mesh, laplacian_kind, store),
            "solver": concrete, "ordering": _ordering_used(concrete, wants_order(mesh, solver, ordering)),
            "seconds_laplacian": round(t1 - t0, 6), "seconds_solve": round(t2 - t1, 6),
            "solve_reused": reused}
    if repair:
        f, rank, rep = remove_free_extrema(mesh.adjacency, f, fixed)
        if rank is None:               # nothing moved: the (value, id) order, sorted fast
            rank = sos_rank(f)
        info["repair"] = rep
    else:
        rank = sos_rank(f)
        mins, maxs = free_extrema(mesh.adjacency, f, fixed, rank=rank)
        info["repair"] = None
        info["free_extrema"] = {"minima": int(len(mins)), "maxima": int(len(maxs))}
    info["seconds_repair"] = round(time.perf_counter() - t2, 6)
    return f, rank, info


def _ordering_used(solver: str, nested_dissection: bool) -> str:
    """What ordered the factor: ``nested-dissection``, or the solver's own method."""
    if nested_dissection:
        return "nested-dissection"
    return {"cholmod": "amd", "superlu-mmd": "mmd", "superlu-colamd": "colamd"}.get(solver, "solver")


# -- the stage ------------------------------------------------------------------------------

class HarmonicField(FieldSolver):
    """Harmonic field (Laplace, Dirichlet at head and endpoints), free extrema repaired."""

    name = "harmonic"

    def __init__(self, laplacian: str = DEFAULT_FIELD.laplacian, solver: str = DEFAULT_FIELD.solver,
                 ordering: str = DEFAULT_FIELD.ordering):
        self.laplacian = laplacian
        self.solver = solver
        self.ordering = ordering

    def validate(self):
        self._check(self.laplacian in LAPLACIANS, "laplacian", "one of " + ", ".join(LAPLACIANS))
        self._check(self.solver in SOLVERS, "solver", "one of " + ", ".join(SOLVERS))
        self._check(self.ordering in ORDERINGS, "ordering", "one of " + ", ".join(ORDERINGS))
        if self.solver == "cholmod" and not _laplacian.cholmod_available():
            # checked with the config, before any work, rather than at the solve
            raise ConfigError("field.solver = \"cholmod\" needs the package cvxopt: "
                              "pip install \"skelframe[cholmod]\" (or use solver = \"auto\")")

    def prepare(self, mesh, context=None):
        """Build the Laplacian of big meshes in a background thread (:func:`laplacian.prefetch`),
        and the elimination order when the solver factors and the ordering asks for one,
        into the run's store of ``mesh`` (nothing without a context: no one would join it)."""
        if context is not None:    # bad values start nothing: validate() reports them
            _laplacian.prefetch(mesh, self.laplacian, self.solver, self.ordering, context.store(mesh))

    def run(self, mesh, endpoints, context=None):
        self.validate()
        context = RunContext.ensure(context)
        fixed = endpoints.all_vertices
        vals = endpoints.all_values
        bad = fixed[(fixed < 0) | (fixed >= mesh.n_vertices)]
        if len(bad):
            raise StageError(f"harmonic: constrained vertex {int(bad[0])} is out of range (the mesh "
                             f"has {mesh.n_vertices} vertices)")
        if len(fixed) < 2:
            raise StageError("harmonic: needs the head and at least one endpoint")
        if len(np.unique(fixed)) != len(fixed):
            raise StageError("harmonic: the head and the endpoints must be distinct vertices")
        if not np.all(np.isfinite(vals)):
            raise StageError("harmonic: endpoint values must be finite")
        f, rank, info = harmonic_field(mesh, fixed, vals, self.laplacian, self.solver, ordering=self.ordering,
                                       store=context.store(mesh))
        A = mesh.adjacency
        # the leaves of the skeleton are the constrained vertices only if each is an extremum
        # of the expected kind; say which are not (the detector's problem, not the solver's)
        head_ok = bool(is_strict_min(A, f, [endpoints.head], rank=rank)[0])
        ep_ok = (is_strict_max(A, f, endpoints.vertices, rank=rank) if len(endpoints.vertices)
                 else np.zeros(0, bool))
        info["head_is_min"] = head_ok
        info["endpoints_not_max"] = [int(v) for v in endpoints.vertices[~ep_ok]]
        return ScalarField(f, name=self.name, params=self.get_params(), info=info, rank=rank)


@hookimpl
def register_field_solvers(register):
    register(HarmonicField)
