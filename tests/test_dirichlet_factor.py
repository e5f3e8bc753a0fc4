"""Factor once, free some constraints without factoring again (the endpoint verification)."""
import numpy as np
import pytest
import scipy.sparse as sp

from skelframe.errors import ConfigError, StageError
from skelframe_plugins.lib import laplacian as lap
from skelframe_plugins.lib.laplacian import DirichletFactor, laplacian, recall_solution, remember_solution, solve_dirichlet

FACTORING = [pytest.param(s, marks=pytest.mark.skipif(s == "cholmod" and not lap.cholmod_available(),
                                                      reason="cvxopt (the cholmod extra) is not installed"))
             for s in ("cholmod", "superlu-mmd", "superlu-colamd")]


@pytest.mark.parametrize("solver", FACTORING)
def test_freeing_constraints_equals_solving_without_them(fox, solver):
    L = laplacian(fox, "intrinsic")
    fixed = np.array([148, 46, 86, 131, 204, 243])
    values = np.array([0.0, 95.0, 101.0, 120.0, 130.0, 160.0])
    fac = DirichletFactor(L, fixed, solver)
    np.testing.assert_allclose(fac.solve(values), solve_dirichlet(L, fixed, values, "spsolve"), rtol=0, atol=1e-9)
    for freed in ([2], [1, 4], [5, 3]):
        keep = np.setdiff1d(np.arange(len(fixed)), freed)
        direct = solve_dirichlet(L, fixed[keep], values[keep], "spsolve")
        via = fac.solve_freed(values, freed)
        np.testing.assert_allclose(via, direct, rtol=0, atol=1e-8 * values.max())


def test_freeing_reuses_the_base_solution_only_for_the_same_values(fox):
    L = laplacian(fox, "intrinsic")
    fixed = np.array([148, 46, 86, 131])
    a = np.array([0.0, 95.0, 101.0, 120.0])
    b = np.array([0.0, 90.0, 110.0, 125.0])
    fac = DirichletFactor(L, fixed, "superlu-mmd")
    first = fac.solve_freed(a, [])
    first[:] = -1.0                           # a caller changing its copy leaves the cache alone
    for values, freed in ((a, []), (a, [2]), (b, [2]), (b, []), (a, [1, 3])):
        fresh = DirichletFactor(L, fixed, "superlu-mmd").solve_freed(values, freed)
        np.testing.assert_array_equal(fac.solve_freed(values, freed), fresh)


@pytest.mark.parametrize("solver", FACTORING)
def test_a_factor_solves_several_right_hand_sides(fox, solver):
    L = laplacian(fox, "intrinsic")
    A = (L + sp.identity(L.shape[0]) * 1e-3).tocsc()
    B = np.random.default_rng(0).normal(size=(L.shape[0], 3))
    F = lap.factorize(A, solver)
    np.testing.assert_allclose(A @ F.solve(B), B, rtol=0, atol=1e-9)
    np.testing.assert_allclose(F.solve(B[:, 1]), F.solve(B)[:, 1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("solver", FACTORING)
def test_a_singular_system_is_a_clear_error(solver):
    # two disconnected vertices pairs, one with no Dirichlet value: its block is singular
    L = sp.csr_matrix(np.array([[1.0, -1, 0, 0], [-1, 1, 0, 0], [0, 0, 1, -1], [0, 0, -1, 1]]))
    with pytest.raises(StageError, match="singular"):
        solve_dirichlet(L, np.array([0]), np.array([1.0]), solver)


def test_auto_is_cholmod_when_installed_and_superlu_otherwise(monkeypatch):
    assert lap.resolve_solver("auto") == ("cholmod" if lap.cholmod_available() else "superlu-mmd")
    monkeypatch.setattr(lap, "cholmod_available", lambda: False)
    assert lap.resolve_solver("auto") == "superlu-mmd"
    assert lap.resolve_solver("spsolve") == "spsolve"
    with pytest.raises(ConfigError, match="solver must be one of"):
        lap.resolve_solver("magic")


def test_a_remembered_solution_is_found_whatever_the_order(fox):
    store: dict = {}                        # the run's store for the fox
    u = np.arange(fox.n_vertices, dtype=float)
    remember_solution(store, "intrinsic", "auto", [148, 46], [0.0, 2.0], u)
    got = recall_solution(store, "intrinsic", "auto", [46, 148], [2.0, 0.0])
    assert got is not None and np.array_equal(got, u)
    assert recall_solution(store, "intrinsic", "auto", [46, 148], [2.5, 0.0]) is None
    assert recall_solution(store, "cotangent", "auto", [46, 148], [2.0, 0.0]) is None
    assert recall_solution({}, "intrinsic", "auto", [46, 148], [2.0, 0.0]) is None   # another run
    assert recall_solution(None, "intrinsic", "auto", [46, 148], [2.0, 0.0]) is None


def test_asking_for_cholmod_without_cvxopt_fails_with_the_config(monkeypatch):
    from skelframe.pipeline import Pipeline

    monkeypatch.setattr(lap, "cholmod_available", lambda: False)
    with pytest.raises(ConfigError, match=r"pip install \"skelframe\[cholmod\]\""):
        Pipeline({"field": {"name": "harmonic", "solver": "cholmod"}})


def test_a_mesh_without_faces_is_a_clear_error():
    with pytest.raises(ValueError, match="no faces"):
        lap.intrinsic_laplacian(np.zeros((3, 3)), np.zeros((0, 3), dtype=np.int64))
