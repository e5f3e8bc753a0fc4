"""Nested-dissection ordering of the Laplacian (plugins/lib/ordering.py) and its use by CHOLMOD."""
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from skelframe.artifacts import Mesh
from skelframe.pipeline import Pipeline
from skelframe_plugins.lib import laplacian as lap
from skelframe_plugins.lib.ordering import laplacian_edges, morton_codes, nested_dissection

from conftest import icosphere

needs_cholmod = pytest.mark.skipif(not lap.cholmod_available(), reason="cvxopt (the cholmod extra) is not installed")


def _fill(A: sp.spmatrix, perm=None) -> int:
    """Non-zeros of the Cholesky factor of the SPD ``A`` eliminated in the order ``perm``
    (SuperLU without pivoting on the permuted matrix; its U has L's pattern)."""
    A = sp.csc_matrix(A)
    if perm is not None:
        A = A[perm][:, perm].tocsc()
    lu = splu(A, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    return lu.U.nnz


def _spd(mesh):
    L = lap.laplacian(mesh, "intrinsic")
    return (L + sp.identity(L.shape[0]) * 1e-3).tocsc()


def test_morton_codes_interleave_the_axes():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1.0]])
    top = np.uint64(1) << np.uint64(47)       # x's highest bit is the code's highest
    c = morton_codes(p)
    assert c[0] == 0 and c[1] & top and not c[2] & top and c[2] & (top >> np.uint64(1))
    assert c[3] & (top >> np.uint64(2)) and c[4] == (np.uint64(1) << np.uint64(48)) - np.uint64(1)


def test_a_permutation_deterministic_and_independent_of_edge_orientation(load_shared):
    mesh, _ = load_shared("homer")
    rows, cols = laplacian_edges(lap.laplacian(mesh, "intrinsic"))
    perm = nested_dissection(mesh.vertices, rows, cols)
    assert np.array_equal(np.sort(perm), np.arange(mesh.n_vertices))
    assert np.array_equal(perm, nested_dissection(mesh.vertices, rows, cols))
    both = nested_dissection(mesh.vertices, np.r_[cols, rows], np.r_[rows, cols])
    assert np.array_equal(perm, both)


@pytest.mark.parametrize("name", ["homer", "spot"])
def test_fill_is_far_below_the_natural_order_and_near_minimum_degree(load_shared, name):
    mesh, _ = load_shared(name)
    A = _spd(mesh)
    rows, cols = laplacian_edges(A)
    nd = _fill(A, nested_dissection(mesh.vertices, rows, cols))
    natural = _fill(A)
    mmd = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}).U.nnz
    assert nd < 0.5 * natural
    # measured: 1.9x on homer, 1.3x on the horse; CHOLMOD still factors faster with it from
    # 50k faces up (ORDER_FACES), as AMD's own time is most of its cost there
    assert nd < 2.2 * mmd


def test_the_root_separator_is_eliminated_last_and_cuts_the_halves_apart():
    V, F = icosphere(4)
    mesh = Mesh(V, F)
    rows, cols = laplacian_edges(lap.laplacian(mesh, "cotangent"))
    perm = nested_dissection(V, rows, cols)
    code = morton_codes(V)
    upper = (code >> np.uint64(47)).astype(bool)          # the root cell's cut (x)
    crossing = upper[rows] != upper[cols]
    sep = set(np.where(code[rows] < code[cols], rows, cols)[crossing].tolist())
    assert 0 < len(sep) < 0.1 * len(V)                   # a curve on the sphere, not an area
    assert set(perm[-len(sep):].tolist()) == sep          # eliminated last
    rest = np.ones(len(V), dtype=bool)
    rest[list(sep)] = False
    assert not np.any(crossing & rest[rows] & rest[cols])  # without it, the halves share no edge
    # each half comes whole before the separator: lower half first (post-order)
    rank = np.empty_like(perm)
    rank[perm] = np.arange(len(perm))
    lower_ranks = rank[rest & ~upper]
    upper_ranks = rank[rest & upper]
    assert lower_ranks.max() < upper_ranks.min()


FACTORING = [pytest.param(s, marks=needs_cholmod) if s == "cholmod" else s
             for s in ("cholmod", "superlu-mmd", "superlu-colamd")]


@pytest.mark.parametrize("solver", FACTORING)
def test_a_factor_in_the_given_order_solves_the_same_system(load_shared, solver):
    mesh, _ = load_shared("homer")
    L = lap.laplacian(mesh, "intrinsic")
    fixed = np.array([3026, 100, 2000, 4000])
    values = np.array([0.0, 1.0, 2.0, 3.0])
    rows, cols = laplacian_edges(L)
    order = nested_dissection(mesh.vertices, rows, cols)
    with_order = lap.solve_dirichlet(L, fixed, values, solver, order=order)
    own = lap.solve_dirichlet(L, fixed, values, solver)
    np.testing.assert_allclose(with_order, own, rtol=0, atol=1e-10)
    assert np.array_equal(with_order, lap.solve_dirichlet(L, fixed, values, solver, order=order))
    # several right-hand sides at once, in the caller's numbering
    A = sp.csc_matrix(L + sp.identity(L.shape[0]))
    B = np.random.default_rng(1).normal(size=(L.shape[0], 2))
    X = lap.factorize(A, solver, order=order).solve(B)
    np.testing.assert_allclose(A @ X, B, rtol=0, atol=1e-9)


def test_small_meshes_leave_the_order_to_the_solver_unless_asked(fox):
    assert fox.n_faces < lap.ORDER_FACES
    assert lap.laplacian_order(fox, "intrinsic") is None
    assert lap.laplacian_order(fox, "intrinsic", "solver") is None
    order = lap.laplacian_order(fox, "intrinsic", "nested-dissection")
    assert np.array_equal(np.sort(order), np.arange(fox.n_vertices))


def test_an_unknown_ordering_is_a_config_error(fox):
    from skelframe.errors import ConfigError

    with pytest.raises(ConfigError, match="ordering"):
        Pipeline({"field": {"name": "harmonic", "ordering": "metis"}})
    with pytest.raises(ConfigError, match="ordering"):
        lap.laplacian_order(fox, "intrinsic", "metis")


@pytest.mark.parametrize("solver", ["auto", "superlu-mmd"])
def test_the_pipeline_in_either_order_is_deterministic_and_agrees(fox, monkeypatch, solver):
    runs = {}
    for ordering, prefetch in (("solver", 10**12), ("nested-dissection", 10**12), ("nested-dissection", 0)):
        monkeypatch.setattr(lap, "PREFETCH_FACES", prefetch)
        config = {"field": {"name": "harmonic", "solver": solver, "ordering": ordering},
                  "template": {"name": "none"}, "export": {"formats": ["json"]}}
        runs[ordering, prefetch] = Pipeline(config).run(Mesh(fox.vertices, fox.faces), 148)
    own, nd, nd_prefetched = runs.values()
    assert nd.field.info["ordering"] == "nested-dissection"
    assert own.field.info["ordering"] in ("amd", "mmd")
    assert np.array_equal(nd.field.values, nd_prefetched.field.values)     # bit for bit
    assert np.array_equal(nd.skeleton.joints, nd_prefetched.skeleton.joints)
    np.testing.assert_allclose(nd.field.values, own.field.values, rtol=0, atol=1e-9)
    assert nd.skeleton.n_joints == own.skeleton.n_joints


@needs_cholmod
def test_the_callers_cholmod_options_are_left_as_they_were(fox):
    from cvxopt import cholmod

    L = lap.laplacian(fox, "intrinsic")
    order = lap.laplacian_order(fox, "intrinsic", "nested-dissection")
    cholmod.options["postorder"] = True
    try:
        u = lap.solve_dirichlet(L, np.array([148, 46]), np.array([0.0, 1.0]), "cholmod", order=order)
        assert cholmod.options == {"postorder": True}
    finally:
        cholmod.options.clear()
    assert np.all(np.isfinite(u))


@pytest.mark.parametrize("solver", FACTORING)
def test_an_order_that_is_not_a_permutation_is_refused(fox, solver):
    from skelframe.errors import ConfigError

    L = lap.laplacian(fox, "intrinsic")
    order = lap.laplacian_order(fox, "intrinsic", "nested-dissection")
    for bad in (order[:-5], np.r_[order[:-1], order[0]], order.astype(float)):
        with pytest.raises(ConfigError, match="permutation"):
            lap.solve_dirichlet(L, np.array([148, 46]), np.array([0.0, 1.0]), solver, order=bad)


@needs_cholmod
def test_factorisations_in_two_threads_keep_their_options(fox, monkeypatch):
    import sys
    import threading

    from cvxopt import cholmod

    L = lap.laplacian(fox, "intrinsic")
    order = lap.laplacian_order(fox, "intrinsic", "nested-dissection")
    fixed, values = np.array([148, 46]), np.array([0.0, 1.0])
    ref = {True: lap.solve_dirichlet(L, fixed, values, "cholmod", order=order),
           False: lap.solve_dirichlet(L, fixed, values, "cholmod")}
    bad = []

    def work(with_order):
        for _ in range(300):
            u = lap.solve_dirichlet(L, fixed, values, "cholmod", order=order if with_order else None)
            if not np.array_equal(u, ref[with_order]):
                bad.append(with_order)

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)            # switch threads as often as possible
    try:
        threads = [threading.Thread(target=work, args=(w,)) for w in (True, False)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(old)
    assert not bad and cholmod.options == {}
