"""P1 Laplacians on triangle meshes and the Dirichlet solve of the paper's system (1).

Not a stage: shared array functions used by the ``harmonic`` field solver (and by anyone
who needs a factored Laplacian). Two discretisations of the same P1 finite elements:

* ``intrinsic``: the cotangent Laplacian of the *intrinsic Delaunay* triangulation
  (Sharp & Crane 2020; :mod:`skelframe_plugins.lib.intrinsic_delaunay`, with the package
  ``robust-laplacian`` for non-manifold meshes). Its weights are never negative, so the
  discrete maximum principle holds on the intrinsic triangulation.
* ``cotangent``: the plain cotangent Laplacian of the mesh itself; weights go negative on
  obtuse triangles and the maximum principle fails there (extra extrema).

Both return the *weak* (stiffness) matrix: symmetric positive semi-definite, rows summing
to zero, positive diagonal. The Laplacian depends only on the mesh, so a caller that needs
it more than once passes a ``store`` (the run's dict for that mesh,
``skelframe.context.RunContext.store(mesh)``): it is built once per store, and goes away
with it. Nothing is cached in this module.
"""
from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from skelframe.errors import ConfigError, StageError

__all__ = ["check_reachable", "DEFAULT_FIELD", "LAPLACIANS", "SOLVERS", "laplacian", "laplacian_source", "cotangent_laplacian",
           "intrinsic_laplacian", "solve_dirichlet", "cholespy_available", "cholmod_available", "resolve_solver",
           "factorize", "free_block_lower", "DirichletFactor", "remember_solution", "recall_solution",
           "laplacian_order", "uses_nested_dissection", "wants_order", "factor_order", "prefetch",
           "ORDERINGS"]

LAPLACIANS = ("intrinsic", "cotangent")
#: ``auto`` is CHOLMOD's supernodal Cholesky when the optional package cvxopt is installed
#: (``pip install skelframe[cholmod]``), else SuperLU with a symmetric ordering and diagonal
#: pivots, the fastest with a permissive licence. In the nested-dissection order
#: (:data:`ORDERINGS`), on one slow moment of the project's host: CHOLMOD 0.14 s on the horse
#: and 2.6 s at 1M faces, SuperLU 0.34 s and 7 s (benchmarks/bench_solvers.py,
#: docs/field-and-endpoints.md)
SOLVERS = ("auto", "cholmod", "superlu-mmd", "superlu-colamd", "spsolve", "cholespy")
#: the solvers that factor once and solve many times
FACTORING = ("cholmod", "superlu-mmd", "superlu-colamd")
#: elimination orders of the factoring solvers: ``nested-dissection`` is skelframe's
#: (``ordering.py``), ``solver`` the solver's own (CHOLMOD's AMD, SuperLU's MMD or COLAMD),
#: ``auto`` the first from :data:`ORDER_FACES` faces up and the second below
ORDERINGS = ("auto", "solver", "nested-dissection")

#: the Laplace solve's parameters when nobody chose them (``laplacian``, ``solver``,
#: ``ordering``, as the harmonic field stage names them), for code that solves without a stage
DEFAULT_FIELD = SimpleNamespace(laplacian="intrinsic", solver="auto", ordering="auto")

#: meshes with at least this many faces get their Laplacian built in a background thread by
#: :func:`prefetch` (below it, the thread costs more than the overlap saves)
PREFETCH_FACES = 50_000
#: ordering ``auto`` is nested dissection for meshes with at least this many faces; smaller
#: ones keep the solver's own, which gives less fill there and costs little
ORDER_FACES = 50_000
# guards the hand-over of a background build (its thread and result box, kept in the
# caller's store) between the thread that starts it and the one that joins it
_LOCK = threading.Lock()
#: cvxopt.cholmod.options is one dict for the process: one factorisation at a time sets it
_CHOLMOD_LOCK = threading.Lock()


def cotangent_laplacian(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """Cotangent (P1 stiffness) matrix of a triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix float64
        ``L[i, j] = -(cot a_ij + cot b_ij) / 2`` for an edge, ``L[i, i] = -sum_j L[i, j]``;
        positive semi-definite. Off-diagonal entries are positive (negative weights) across
        edges opposite obtuse angles that sum to more than pi.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, o = f[:, (k + 1) % 3], f[:, (k + 2) % 3], f[:, k]   # edge (i, j) opposite o
        a = v[i] - v[o]
        b = v[j] - v[o]
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        # a degenerate triangle has no defined angle; give it no weight rather than inf
        cot = np.where(cross > 0, np.einsum("ij,ij->i", a, b) / np.maximum(cross, 1e-300), 0.0)
        w = 0.5 * cot
        rows += [i, j]
        cols += [j, i]
        vals += [-w, -w]
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    vals = np.concatenate(vals)
    off = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    diag = -np.asarray(off.sum(axis=1)).ravel()
    return (off + sp.diags(diag)).tocsr()


def intrinsic_laplacian(vertices: np.ndarray, faces: np.ndarray,
                        mollify_factor: float = 1e-5) -> sp.csr_matrix:
    """Intrinsic Delaunay cotangent matrix (Sharp & Crane 2020).

    Computed by :func:`skelframe_plugins.lib.intrinsic_delaunay.intrinsic_delaunay_laplacian`
    (vectorised numpy, 10x faster than robust-laplacian and equal to it to 1e-13) on every
    edge-manifold mesh; robust-laplacian's general (non-manifold) construction takes the
    rest, and any mesh whose flips would not terminate.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    mollify_factor : float
        Intrinsic mollification (relative edge-length padding) for near-degenerate triangles.

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix float64
        Positive semi-definite, off-diagonal entries <= 1e-6 (no negative weight beyond the
        flip tolerance).
    """
    return _intrinsic_with_source(vertices, faces, mollify_factor)[0]


def _numpy_intrinsic(vertices, faces, mollify_factor: float = 1e-5):
    """skelframe's own intrinsic Laplacian, or None where it declines (not manifold, too many
    flips): the construction both the caller's thread and :func:`prefetch`'s thread run."""
    from skelframe_plugins.lib.intrinsic_delaunay import FlipLimitError, intrinsic_delaunay_laplacian

    try:
        return intrinsic_delaunay_laplacian(np.asarray(vertices, dtype=np.float64),
                                            np.asarray(faces, dtype=np.int64), mollify_factor=mollify_factor)
    except FlipLimitError:
        return None


def _intrinsic_with_source(vertices, faces, mollify_factor: float = 1e-5):
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if f.size == 0:   # robust-laplacian would fail with a C++ assertion
        raise ValueError(f"intrinsic Laplacian: the mesh has no faces (faces {f.shape})")
    L = _numpy_intrinsic(v, f, mollify_factor)
    if L is not None:
        return L, "skelframe"
    import robust_laplacian

    L, _mass = robust_laplacian.mesh_laplacian(v, f, mollify_factor=mollify_factor)
    return sp.csr_matrix(L), "robust-laplacian"


def laplacian(mesh, kind: str = "intrinsic", store: dict | None = None) -> sp.csr_matrix:
    """The Laplacian of ``mesh`` of the given kind.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
    kind : {"intrinsic", "cotangent"}
    store : dict, optional
        Where this mesh's derived data is kept for the run (``RunContext.store(mesh)``):
        the matrix is built once per store, and a build :func:`prefetch` started there is
        joined. Without one, the matrix is built for this call alone.

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix float64, read-only by convention (shared)
    """
    return _cached(mesh, kind, store)[0]


def laplacian_source(mesh, kind: str = "intrinsic", store: dict | None = None) -> str:
    """Which code built ``laplacian(mesh, kind, store)``: ``skelframe``, ``robust-laplacian``
    (the non-manifold fallback of the intrinsic one) or ``cotangent``."""
    return _cached(mesh, kind, store)[1]


def prefetch(mesh, kind: str = "intrinsic", solver: str = "auto", ordering: str = "auto",
             store: dict | None = None) -> None:
    """Start building ``laplacian(mesh, kind, store)`` in a background thread; return at once.

    The pipeline calls this (through :meth:`FieldSolver.prepare`) before its other mesh-only
    work (the mesh report, the distance from the head, the persistence of its maxima). The
    build is vectorised numpy, which releases the GIL in its array operations, so on two
    cores the two overlap: 0.4-0.7 s saved at 1M faces. The thread computes exactly what
    :func:`laplacian` and :func:`laplacian_order` would (same functions, same arrays), so
    results do not depend on it. Only the numpy constructions run there (the Laplacian, and
    the nested-dissection order when asked): a mesh they cannot take (not manifold, or any
    error) leaves nothing behind, and :func:`laplacian` then builds it (falling back to
    robust-laplacian, or reporting the error) in the caller's thread, as without a prefetch.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
        Meshes with fewer than :data:`PREFETCH_FACES` faces are left alone.
    kind : {"intrinsic", "cotangent"}
    solver, ordering : see :data:`SOLVERS`, :data:`ORDERINGS`
        When they ask for a nested-dissection order (:func:`factor_order`), the thread
        computes it too. Unknown values start nothing (the stage's validation reports them).
    store : dict
        The run's store for ``mesh`` (``RunContext.store(mesh)``), where the build is kept
        until :func:`laplacian` joins it; without one nothing is started. Dropping the store
        drops the build (a running thread cannot be stopped; its result is let go).
    """
    if store is None or kind not in LAPLACIANS or solver not in SOLVERS or ordering not in ORDERINGS:
        return
    if mesh.n_faces < PREFETCH_FACES:
        return
    with_order = wants_order(mesh, solver, ordering)
    with _LOCK:
        if ("laplacian", kind) in store or ("laplacian-pending", kind) in store:
            return
        vertices, faces = mesh.vertices, mesh.faces     # the thread must not hold the mesh itself
        box: dict = {}

        def build():
            try:
                if kind == "intrinsic":
                    L = _numpy_intrinsic(vertices, faces)
                    if L is not None:
                        box["value"] = (L, "skelframe")
                else:
                    box["value"] = (cotangent_laplacian(vertices, faces), "cotangent")
                if "value" in box and with_order:
                    box["order"] = _nd_order(vertices, box["value"][0])
            except Exception:       # noqa: BLE001 - the caller's thread builds it again and reports
                box.clear()

        thread = threading.Thread(target=build, name=f"skelframe-laplacian-{kind}", daemon=True)
        store[("laplacian-pending", kind)] = (thread, box)
        thread.start()


def uses_nested_dissection(mesh, ordering: str) -> bool:
    """Whether ``ordering`` means skelframe's nested dissection on ``mesh`` (its size decides
    for ``auto``); a ConfigError for an unknown ordering."""
    if ordering not in ORDERINGS:
        raise ConfigError(f"ordering must be one of {', '.join(ORDERINGS)}, got {ordering!r}")
    return ordering == "nested-dissection" or (ordering == "auto" and mesh.n_faces >= ORDER_FACES)


def wants_order(mesh, solver: str, ordering: str) -> bool:
    """Whether ``solver`` factors and ``ordering`` gives it skelframe's nested dissection on
    ``mesh``."""
    return resolve_solver(solver) in FACTORING and uses_nested_dissection(mesh, ordering)


def factor_order(mesh, kind: str, solver: str, ordering: str, store: dict | None = None) -> np.ndarray | None:
    """The elimination order to hand ``solver`` for ``laplacian(mesh, kind, store)``: the
    nested-dissection order when :func:`wants_order`, else None (the solver orders)."""
    return laplacian_order(mesh, kind, ordering, store) if wants_order(mesh, solver, ordering) else None


def laplacian_order(mesh, kind: str = "intrinsic", ordering: str = "auto",
                    store: dict | None = None) -> np.ndarray | None:
    """The elimination order ``ordering`` stands for on ``laplacian(mesh, kind, store)``.

    Nested dissection (:func:`ordering.nested_dissection`) of the matrix's own pattern, or
    None: "let the solver order it" (``ordering = "solver"``, or ``auto`` on meshes under
    :data:`ORDER_FACES` faces). Computed once per ``store``, in the prefetch thread when
    there is one.

    Returns
    -------
    (n,) int64 permutation of the vertices, or None
    """
    if not uses_nested_dissection(mesh, ordering):
        return None
    store = {} if store is None else store
    L = laplacian(mesh, kind, store)    # joins a prefetch, which may bring the order too
    if ("laplacian-order", kind) not in store:
        store[("laplacian-order", kind)] = _nd_order(mesh.vertices, L)
    return store[("laplacian-order", kind)]


def _nd_order(vertices, L) -> np.ndarray:
    from skelframe_plugins.lib.ordering import laplacian_edges, nested_dissection

    rows, cols = laplacian_edges(L)
    return nested_dissection(vertices, rows, cols)


def _cached(mesh, kind: str, store: dict | None):
    if kind not in LAPLACIANS:
        raise ConfigError(f"laplacian must be one of {', '.join(LAPLACIANS)}, got {kind!r}")
    store = {} if store is None else store
    with _LOCK:
        pending = store.pop(("laplacian-pending", kind), None)
    if pending is not None:
        thread, box = pending
        thread.join()
        if "value" in box and ("laplacian", kind) not in store:
            store[("laplacian", kind)] = box["value"]
            if "order" in box:
                store[("laplacian-order", kind)] = box["order"]
    if ("laplacian", kind) not in store:
        if kind == "intrinsic":
            store[("laplacian", kind)] = _intrinsic_with_source(mesh.vertices, mesh.faces)
        else:
            store[("laplacian", kind)] = (cotangent_laplacian(mesh.vertices, mesh.faces), "cotangent")
    return store[("laplacian", kind)]


def cholmod_available() -> bool:
    """Whether CHOLMOD is importable (through cvxopt, the optional ``cholmod`` extra)."""
    try:
        import cvxopt.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_solver(solver: str) -> str:
    """The concrete solver ``solver`` stands for (``auto`` is decided by what is installed)."""
    if solver not in SOLVERS:
        raise ConfigError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
    if solver == "auto":
        return "cholmod" if cholmod_available() else "superlu-mmd"
    return solver


def cholespy_available() -> bool:
    try:
        import cholespy  # noqa: F401
    except ImportError:
        return False
    return True


_SINGULAR = ("the Laplace system is singular: part of the mesh has no area (degenerate faces) or "
             "no path to an endpoint; use repair.name = \"clean\" or \"wrap\"")


class _CholmodFactor:
    """CHOLMOD's Cholesky factor of a symmetric positive definite matrix (through cvxopt).

    Supernodal, ordered with AMD or with the given order; on surface-mesh Laplacians it is
    2-3x faster than SuperLU in the same order (docs/field-and-endpoints.md).
    """

    def __init__(self, A: sp.spmatrix | None = None, lower: tuple | None = None,
                 order: np.ndarray | None = None):
        """Factor ``A``, or the matrix given by its lower-triangle triplets ``(rows, cols, values, size)``.

        ``order``, a (p,) permutation, is the elimination order to use instead of AMD's.
        """
        try:
            import cvxopt
            from cvxopt import cholmod
        except ImportError as exc:   # optional: fail on first use with the original error
            raise StageError(f"solver 'cholmod' needs the package cvxopt: pip install skelframe[cholmod] ({exc})") from None
        if lower is None:
            low = sp.tril(A, format="coo")     # CHOLMOD reads the lower triangle
            lower = (low.row, low.col, low.data, A.shape[0])
        r, c, x, size = lower
        M = cvxopt.spmatrix(x, np.asarray(r, dtype=np.int64), np.asarray(c, dtype=np.int64), (size, size))
        self._cvxopt, self._cholmod = cvxopt, cholmod
        # cholmod.options is one dict for the whole process: set exactly what this factor
        # uses (CHOLMOD's defaults; with an order, that order only: nmethods 0 would run AMD
        # too and keep the better), and give the caller's settings back afterwards
        with _CHOLMOD_LOCK:
            saved = dict(cholmod.options)
            cholmod.options.clear()
            try:
                if order is None:
                    self._F = cholmod.symbolic(M)
                else:
                    cholmod.options["nmethods"] = 1
                    self._F = cholmod.symbolic(M, p=cvxopt.matrix(_check_order(order, size)))
                    cholmod.options.clear()
                cholmod.numeric(M, self._F)
            except ArithmeticError:           # not positive definite: a part with no endpoint
                raise StageError(_SINGULAR + " (CHOLMOD: not positive definite)") from None
            finally:
                cholmod.options.clear()
                cholmod.options.update(saved)

    def solve(self, b: np.ndarray) -> np.ndarray:
        B = self._cvxopt.matrix(np.asarray(b, dtype=np.float64))
        self._cholmod.solve(self._F, B)
        return np.array(B).reshape(np.shape(b))


def free_block_lower(L: sp.csr_matrix, free: np.ndarray) -> tuple:
    """Lower-triangle triplets of ``L[free][:, free]``, straight from ``L``'s CSR arrays.

    One vectorised pass over the non-zeros instead of two fancy-indexing copies, a ``tril``
    and format conversions (a third of a second at 1M faces).

    Returns
    -------
    rows, cols : (z,) int64
        Indices into ``free``, ``cols <= rows``.
    values : (z,) float64
    size : int
    """
    L = sp.csr_matrix(L)
    n = L.shape[0]
    new = np.full(n, -1, dtype=np.int64)
    new[free] = np.arange(len(free))
    r = new[np.repeat(np.arange(n), np.diff(L.indptr))]
    c = new[L.indices]
    keep = (c >= 0) & (c <= r)          # c <= r also drops r == -1, as c >= 0 there
    return r[keep], c[keep], L.data[keep], len(free)


def _check_order(order, n: int) -> np.ndarray:
    """``order`` as (n,) int64 if it is a permutation of ``0 .. n-1``; else a ConfigError."""
    o = np.asarray(order)
    if o.shape != (n,) or not np.issubdtype(o.dtype, np.integer) or (
            n and (o.min() < 0 or o.max() >= n or np.bincount(o, minlength=n).max() != 1)):
        raise ConfigError(f"order must be a permutation of the {n} unknowns, got an array of "
                          f"shape {o.shape} and dtype {o.dtype} that is not one")
    return o.astype(np.int64, copy=False)


class _Permuted:
    """A factor of ``A[order][:, order]`` that solves systems in ``A``'s own numbering."""

    def __init__(self, factor, order: np.ndarray):
        self._factor, self._order = factor, order

    def solve(self, b: np.ndarray) -> np.ndarray:
        x = np.empty_like(np.asarray(b, dtype=np.float64))
        x[self._order] = self._factor.solve(np.ascontiguousarray(np.asarray(b, dtype=np.float64)[self._order]))
        return x


def factorize(A: sp.spmatrix, solver: str = "auto", order: np.ndarray | None = None):
    """Factor the symmetric positive definite ``A`` once; the result has ``solve(b)``.

    Parameters
    ----------
    A : (p, p) sparse float64
    solver : one of :data:`FACTORING` or ``auto``
    order : (p,) int64, optional
        Elimination order to use instead of the solver's own. SuperLU then factors the
        permuted matrix in that order with diagonal pivots (both ``superlu-*`` alike).

    Returns
    -------
    object with ``solve(b: (p,) or (p, q) float64) -> same shape``
    """
    solver = resolve_solver(solver)
    if solver == "cholmod":
        return _CholmodFactor(A, order=order)
    if solver not in ("superlu-mmd", "superlu-colamd"):
        raise ConfigError(f"solver {solver!r} does not factor; use one of {', '.join(FACTORING)}")
    from scipy.sparse.linalg import splu

    A = sp.csc_matrix(A)
    try:
        if order is not None:
            order = _check_order(order, A.shape[0])
            lu = splu(A[order][:, order].tocsc(), permc_spec="NATURAL", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True})
            return _Permuted(lu, order)
        if solver == "superlu-mmd":
            # A is symmetric positive definite: a symmetric ordering of A + A^T and no row
            # pivoting (diagonal pivots are always acceptable) keep the fill-in of a Cholesky
            return splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                        options={"SymmetricMode": True})
        return splu(A, permc_spec="COLAMD")
    except RuntimeError as exc:   # "Factor is exactly singular"
        raise StageError(_SINGULAR + f" ({exc})") from None


def _cholespy(A: sp.csc_matrix, b: np.ndarray) -> np.ndarray:
    try:
        from cholespy import CholeskySolverD, MatrixType
    except ImportError as exc:   # optional: fail on first use with the original error
        raise StageError(f"solver 'cholespy' needs the package cholespy ({exc})") from None
    A = A.tocoo()
    solver = CholeskySolverD(A.shape[0], A.row.astype(np.int32), A.col.astype(np.int32),
                             A.data.astype(np.float64), MatrixType.COO)
    x = np.zeros_like(b)
    solver.solve(np.ascontiguousarray(b), x)
    return x


def solve_dirichlet(L: sp.spmatrix, fixed: np.ndarray, values: np.ndarray,
                    solver: str = "auto", order: np.ndarray | None = None) -> np.ndarray:
    """Solve ``L u = 0`` on the free vertices with ``u[fixed] = values``.

    Parameters
    ----------
    L : (n, n) sparse float64
        Symmetric positive semi-definite Laplacian whose free block is definite (every
        connected component of the mesh holds a fixed vertex; the caller checks this).
    fixed : (k,) int64
        Distinct vertex ids with a Dirichlet value.
    values : (k,) float64
        Their values.
    solver : {"auto", "cholmod", "superlu-mmd", "superlu-colamd", "spsolve", "cholespy"}
    order : (n,) int64, optional
        Elimination order of the vertices for the factoring solvers (:func:`laplacian_order`);
        None lets the solver order. ``spsolve`` and ``cholespy`` order themselves.

    Returns
    -------
    u : (n,) float64
        The solution, exactly ``values`` at ``fixed``.
    """
    solver = resolve_solver(solver)
    L = sp.csr_matrix(L)
    n = L.shape[0]
    fixed = np.asarray(fixed, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    is_free = np.ones(n, dtype=bool)
    is_free[fixed] = False
    free = np.flatnonzero(is_free)
    u = np.zeros(n, dtype=np.float64)
    u[fixed] = values
    if len(free) == 0:
        return u
    if solver in FACTORING:
        return DirichletFactor(L, fixed, solver, order).solve(values)
    A = L[free][:, free].tocsc()
    b = -(L[free][:, fixed] @ values)
    if solver == "spsolve":
        from scipy.sparse.linalg import spsolve

        x = spsolve(A, b)
    else:
        x = _cholespy(A, b)
    if not np.all(np.isfinite(x)):
        raise StageError("the Laplace solve produced non-finite values (singular system: is every "
                         "part of the mesh connected to an endpoint?)")
    u[free] = x
    return u


# -- factor once, solve many -------------------------------------------------------------------

def _key(kind: str, solver: str, fixed: np.ndarray, values: np.ndarray, ordering: str) -> tuple:
    o = np.argsort(fixed, kind="stable")
    return ("solution", kind, solver, ordering, np.asarray(fixed)[o].tobytes(),
            np.asarray(values, dtype=np.float64)[o].tobytes())


def remember_solution(store: dict | None, kind: str, solver: str, fixed, values, u: np.ndarray,
                      ordering: str = "auto") -> None:
    """Keep a raw solution in the run's store of its mesh, so a later solve of the same problem
    in the same run reuses it (the auto endpoint detector solves the harmonic field the field
    stage then asks for). Without a store, nothing is kept."""
    if store is not None:
        store[_key(kind, solver, fixed, values, ordering)] = u.copy()


def recall_solution(store: dict | None, kind: str, solver: str, fixed, values,
                    ordering: str = "auto") -> np.ndarray | None:
    """The solution :func:`remember_solution` kept for this problem, or None."""
    u = None if store is None else store.get(_key(kind, solver, fixed, values, ordering))
    return None if u is None else u.copy()


def _free_order(order: np.ndarray | None, is_free: np.ndarray) -> np.ndarray | None:
    """An elimination order of all vertices, restricted to the free ones (free indices).

    Dropping the few constrained vertices from a nested-dissection order leaves one of the
    free block (their separators only lose a vertex).
    """
    if order is None:
        return None
    order = _check_order(order, len(is_free))
    index = np.cumsum(is_free) - 1                  # free index of each free vertex
    return index[order[is_free[order]]]


class DirichletFactor:
    """``L`` factored on the free vertices of one constraint set, for many solves.

    :meth:`solve` gives the solution for any Dirichlet values on that set. :meth:`solve_freed`
    gives the solution with some constrained vertices set *free* again, without factoring
    anew: with ``φ_j`` the harmonic function that is 1 at ``j`` and 0 at the other constrained
    vertices (one back-substitution each), the solution with ``D`` freed is
    ``u0 + Σ c_j φ_j`` where the small system ``Σ_k c_k (L φ_k)_j = -(L u0)_j``, ``j ∈ D``,
    makes the Laplacian vanish at the freed vertices (a Schur complement).

    Parameters
    ----------
    L : (n, n) sparse float64
    fixed : (k,) int64
    solver : str
        One of :data:`SOLVERS`; those in :data:`FACTORING` (and ``auto``) factor once, the
        others solve directly each time.
    order : (n,) int64, optional
        Elimination order of all the vertices for the factoring solvers
        (:func:`laplacian_order`), restricted here to the free ones; None lets the solver
        order (CHOLMOD's AMD, SuperLU's MMD or COLAMD).
    """

    def __init__(self, L: sp.spmatrix, fixed: np.ndarray, solver: str = "auto",
                 order: np.ndarray | None = None):
        solver = resolve_solver(solver)
        self.L = sp.csr_matrix(L)
        self.fixed = np.asarray(fixed, dtype=np.int64)
        self.solver = solver
        n = self.L.shape[0]
        is_free = np.ones(n, dtype=bool)
        is_free[self.fixed] = False
        self.free = np.flatnonzero(is_free)
        # L is symmetric: its few fixed rows, transposed, are the free-by-fixed block
        self.Lfc = sp.csr_matrix(self.L[self.fixed].T)[self.free]
        self._lu = None
        if solver == "cholmod" and len(self.free):
            self._lu = _CholmodFactor(lower=free_block_lower(self.L, self.free),
                                      order=_free_order(order, is_free))
        elif solver in FACTORING and len(self.free):
            self._lu = factorize(self.L[self.free][:, self.free], solver, _free_order(order, is_free))
        self._phi: dict = {}
        self._last: tuple | None = None     # (values, solution) of the last solve_freed

    def solve(self, values: np.ndarray) -> np.ndarray:
        """(n,) solution with ``u[fixed] = values``."""
        values = np.asarray(values, dtype=np.float64)
        if self._lu is None:
            return solve_dirichlet(self.L, self.fixed, values, self.solver)
        u = np.zeros(self.L.shape[0])
        u[self.fixed] = values
        if len(self.free):
            u[self.free] = self._lu.solve(-(self.Lfc @ values))
        if not np.all(np.isfinite(u)):
            raise StageError("the Laplace solve produced non-finite values (singular system: is every "
                             "part of the mesh connected to an endpoint?)")
        return u

    def _basis(self, i: int) -> np.ndarray:
        if i not in self._phi:
            e = np.zeros(len(self.fixed))
            e[i] = 1.0
            self._phi[i] = self.solve(e)
        return self._phi[i]

    def solve_freed(self, values: np.ndarray, freed: list[int]) -> np.ndarray:
        """Solution with the constrained vertices ``fixed[freed]`` made free (indices into fixed)."""
        values = np.asarray(values, dtype=np.float64)
        # the auto detector frees candidates one by one with the same values: solve u0 once
        if self._last is not None and np.array_equal(self._last[0], values):
            u0 = self._last[1]
        else:
            u0 = self.solve(values)
            self._last = (values.copy(), u0)
        if not freed:
            return u0.copy()          # callers may change it; the cached one must stay as solved
        if self._lu is None:
            keep = np.setdiff1d(np.arange(len(self.fixed)), freed)
            return solve_dirichlet(self.L, self.fixed[keep], np.asarray(values)[keep], self.solver)
        D = self.fixed[list(freed)]
        phis = np.stack([self._basis(i) for i in freed], axis=1)      # (n, d)
        M = (self.L[D] @ phis)                                         # (d, d)
        r0 = self.L[D] @ u0                                            # (d,)
        c = np.linalg.solve(M, -r0)
        return u0 + phis @ c


def check_reachable(adjacency: sp.spmatrix, constrained: np.ndarray,
                    components: tuple[int, np.ndarray] | None = None) -> None:
    """Raise :class:`StageError` unless every vertex is connected to a constrained vertex.

    A connected component without a Dirichlet vertex makes the Laplace system singular
    (its solution is defined only up to a constant), so it is an error, not a guess.

    Parameters
    ----------
    adjacency : (n, n) sparse
    constrained : (k,) int64
    components : (int, (n,) int64), optional
        ``connected_components`` of ``adjacency`` if already known (``Mesh.components``).
    """
    n = adjacency.shape[0]
    ncomp, label = components if components is not None else connected_components(adjacency, directed=False)
    if ncomp == 1:
        return
    ok = np.zeros(ncomp, dtype=bool)
    ok[label[np.asarray(constrained, dtype=np.int64)]] = True
    bad = ~ok[label]
    if bad.any():
        nbad_comp = int(np.count_nonzero(~ok))
        raise StageError(
            f"{int(bad.sum())} of {n} vertices ({nbad_comp} connected component(s), e.g. vertex "
            f"{int(np.flatnonzero(bad)[0])}) are not connected to the head or any endpoint; "
            f"the harmonic field is undefined there: use a repair stage (repair.name = \"wrap\" "
            f"or \"clean\") or remove those parts")
