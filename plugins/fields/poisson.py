"""Field ``poisson``: a diffusion field with a source at the head and sinks at the extremities.

Dong, Kircher & Garland 2005 [DKG05] build their Morse functions by solving a Poisson problem
with point sources and sinks instead of a Laplace problem with Dirichlet values. Here:

    L u = s,   u(head) = 0,   s = 1/k at each of the k extremities, 0 elsewhere,

with ``L`` the P1 stiffness matrix (intrinsic Delaunay by default, shared with the
``harmonic`` field through ``laplacian.laplacian``). Pinning the head replaces its source:
on a closed surface the head then absorbs exactly the unit flux the sinks emit.

What it changes compared with ``harmonic``: the extremity values are no longer chosen (the
paper takes the Dirichlet value of each extremity from its distance to the head); each
extremity becomes a logarithmic peak whose height follows the geometry (a long, thin limb
carries the flux further and ends higher). The guarantee is the same: every free vertex
that is no extremity satisfies ``(L u)_i = 0``, a convex average of its neighbours on the
intrinsic triangulation, so it is no extremum there; each extremity has ``(L u)_e > 0`` and
is above the average of its neighbours (a maximum unless a neighbour is higher); the head is
the global minimum. On the original mesh edges a few extrema can remain, as for harmonic.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from skelframe import hookimpl
from skelframe.artifacts import ScalarField
from skelframe.context import RunContext
from skelframe.errors import StageError
from skelframe.stages import FieldSolver
from skelframe_plugins.toolkit.fields import check_field_input, extrema_info
from skelframe_plugins.lib.laplacian import LAPLACIANS, laplacian

__all__ = ["poisson_field", "PoissonField"]


def poisson_field(L: sp.spmatrix, head: int, sinks: np.ndarray) -> np.ndarray:
    """Solve ``L u = s`` with ``u[head] = 0`` and unit total flux into ``sinks``.

    Parameters
    ----------
    L : (n, n) sparse float64
        Symmetric positive semi-definite Laplacian of a connected mesh (constants only in its
        kernel), so the block without the head is definite.
    head : int
        Pinned vertex (the source).
    sinks : (k,) int64
        Distinct vertex ids other than ``head``; each receives ``1/k``.

    Returns
    -------
    u : (n,) float64
        0 at the head, positive elsewhere, normalised so that ``max(u) == 1``.

    Raises
    ------
    StageError
        No sink, or the solve is singular / not finite.
    """
    from scipy.sparse.linalg import splu

    L = sp.csr_matrix(L)
    n = L.shape[0]
    sinks = np.asarray(sinks, dtype=np.int64)
    if len(sinks) == 0:
        raise StageError("field poisson needs at least one extremity (a sink) besides the head")
    free = np.flatnonzero(np.arange(n) != head)
    s = np.zeros(n, dtype=np.float64)
    s[sinks] = 1.0 / len(sinks)
    A = L[free][:, free].tocsc()
    # A is symmetric positive definite: symmetric ordering, no row pivoting (as laplacian.py)
    try:
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
    except RuntimeError as exc:
        raise StageError(f"field poisson: the Laplacian is singular ({exc})") from None
    x = lu.solve(s[free])
    if not np.all(np.isfinite(x)):
        raise StageError("field poisson: the solve produced non-finite values")
    u = np.zeros(n, dtype=np.float64)
    u[free] = x
    top = float(u.max())
    if not top > 0:
        raise StageError("field poisson: the solution is not positive (degenerate mesh?)")
    return u / top


class PoissonField(FieldSolver):
    """Poisson diffusion [DKG05]: source at the head, unit sinks at the extremities.

    Parameters
    ----------
    laplacian : {"intrinsic", "cotangent"}
        ``intrinsic`` (robust-laplacian) keeps the maximum principle on obtuse triangles;
        ``cotangent`` is the plain P1 matrix, for comparison.

    Notes
    -----
    Uses the endpoints' vertices but not their Dirichlet values. ``values`` lie in [0, 1]:
    0 at the head (global minimum), 1 at the highest extremity.
    """

    name = "poisson"

    def __init__(self, laplacian: str = "intrinsic"):
        self.laplacian = laplacian

    def validate(self):
        self._check(isinstance(self.laplacian, str) and self.laplacian in LAPLACIANS,
                    "laplacian", f"one of {', '.join(LAPLACIANS)}")

    def run(self, mesh, endpoints, context=None):
        self.validate()
        store = RunContext.ensure(context).store(mesh)
        head, ext = check_field_input(mesh, endpoints, self.name)
        if len(ext) == 0:
            raise StageError("field poisson needs at least one extremity (a sink) besides the head")
        t0 = time.perf_counter()
        L = laplacian(mesh, self.laplacian, store)
        t1 = time.perf_counter()
        u = poisson_field(L, head, ext)
        t2 = time.perf_counter()
        info = {"method": f"poisson, {self.laplacian} Laplacian, SuperLU",
                "sinks": int(len(ext)),
                "extremity_values": [float(u[e]) for e in ext],
                "time": {"laplacian": round(t1 - t0, 6), "solve": round(t2 - t1, 6),
                         "total": round(t2 - t0, 6)},
                "extrema": extrema_info(mesh, u, np.concatenate([[head], ext]))}
        return ScalarField(values=u, name=self.name, params=self.get_params(), info=info)


@hookimpl
def register_field_solvers(register):
    register(PoissonField)
