"""The harmonic field: Dirichlet values, no free extremum on the mesh's edges, determinism."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import CLOSED, icosphere
from skelframe.artifacts import Endpoints, Mesh, ScalarField
from skelframe.errors import ConfigError, StageError
from skelframe_plugins.endpoints.auto import AutoEndpoints
from skelframe_plugins.lib.extrema import free_extrema, is_strict_max, local_extrema
from skelframe_plugins.fields.harmonic import HarmonicField, harmonic_field
from skelframe_plugins.lib.extrema_repair import remove_free_extrema


def _endpoints(mesh, head):
    # unverified auto endpoints: cheap, and independent of the solver under test
    return AutoEndpoints(verify=False).run(mesh, head)


def _obtuse_sphere(seed=0):
    """An icosphere jittered and stretched 3:1:1: full of obtuse triangles."""
    v, f = icosphere(3)
    rng = np.random.default_rng(seed)
    v = (v + rng.normal(scale=0.05, size=v.shape)) * np.array([3.0, 1.0, 1.0])
    return Mesh(v, f)


@pytest.mark.parametrize("name", CLOSED)
def test_no_free_extremum_on_dev_meshes(load_work, name):
    mesh, head, _ = load_work(name)
    ep = _endpoints(mesh, head)
    fld = HarmonicField().run(mesh, ep)
    mins, maxs = free_extrema(mesh.adjacency, fld.values, ep.all_vertices, rank=fld.rank)
    assert (len(mins), len(maxs)) == (0, 0)
    np.testing.assert_array_equal(fld.values[ep.all_vertices], ep.all_values)
    rep = fld.info["repair"]
    assert rep["touched"] >= 0 and 0 <= rep["max_change"] < 1e-2


def test_no_free_extremum_on_fox(fox):
    ep = _endpoints(fox, 148)
    fld = HarmonicField().run(fox, ep)
    assert [len(x) for x in free_extrema(fox.adjacency, fld.values, ep.all_vertices, rank=fld.rank)] == [0, 0]


@pytest.mark.parametrize("kind", ["cotangent", "intrinsic"])
def test_repair_on_obtuse_mesh(kind):
    mesh = _obtuse_sphere()
    x = mesh.vertices[:, 0]
    fixed = np.array([int(np.argmin(x)), int(np.argmax(x)), int(np.argmax(mesh.vertices[:, 1]))])
    vals = np.array([0.0, 12.0, 5.0])
    raw, _, _ = harmonic_field(mesh, fixed, vals, kind, repair=False)
    f, rank, info = harmonic_field(mesh, fixed, vals, kind)
    if kind == "cotangent":
        # the case the repair exists for: negative weights leave free extrema in the raw solve
        assert sum(len(a) for a in free_extrema(mesh.adjacency, raw, fixed)) > 0
        assert info["repair"]["touched"] > 0
    assert [len(a) for a in free_extrema(mesh.adjacency, f, fixed, rank=rank)] == [0, 0]
    np.testing.assert_array_equal(f[fixed], vals)


def test_repair_fills_a_wide_pit_and_carves_a_peak():
    v, faces = icosphere(3)
    mesh = Mesh(v, faces)
    x, y, z = mesh.vertices.T
    f = z + 0.01 * np.sin(7 * x + 3 * y)          # generic: no two values tie
    near = np.linalg.norm(mesh.vertices - [1, 0, 0], axis=1) < 0.45      # a multi-vertex pit
    f[near] -= 0.8
    peak = np.linalg.norm(mesh.vertices - [-1, 0, 0], axis=1) < 0.3      # and a plateau peak
    f[peak] = 0.9
    fixed = np.array([int(np.argmin(z)), int(np.argmax(z))])
    assert sum(len(a) for a in free_extrema(mesh.adjacency, f, fixed)) > 0
    g, rank, rep = remove_free_extrema(mesh.adjacency, f, fixed)
    assert [len(a) for a in free_extrema(mesh.adjacency, g, fixed, rank=rank)] == [0, 0]
    assert rep["touched"] > near.sum() // 2
    # only the pit and the peak move: the fill raises, the carve lowers, nothing else changes
    moved = g != f
    assert not moved[~(near | peak)].any()
    assert np.all(g[near] >= f[near]) and np.all(g[peak] <= f[peak])
    np.testing.assert_array_equal(g[fixed], f[fixed])


def test_repair_resolves_exact_ties():
    # a constant field: every free vertex is tied with all its neighbours
    v, faces = icosphere(2)
    mesh = Mesh(v, faces)
    f = np.zeros(mesh.n_vertices)
    fixed = np.array([0, 3])
    f[3] = 1.0
    g, rank, _ = remove_free_extrema(mesh.adjacency, f, fixed)
    assert [len(a) for a in free_extrema(mesh.adjacency, g, fixed, rank=rank)] == [0, 0]


def test_deterministic_bit_identical(fox):
    a = Mesh(fox.vertices.copy(), fox.faces.copy())
    b = Mesh(fox.vertices.copy(), fox.faces.copy())     # new objects: no shared cache
    ep = _endpoints(a, 148)
    fa = HarmonicField().run(a, ep).values
    fb = HarmonicField().run(b, ep).values
    assert fa.tobytes() == fb.tobytes()


def test_head_is_min_and_endpoints_are_max(fox):
    ep = _endpoints(fox, 148)
    fld = HarmonicField().run(fox, ep)
    assert fld.info["head_is_min"] is True
    assert fld.info["endpoints_not_max"] == []
    mins, _ = local_extrema(fox.adjacency, fld.values, rank=fld.rank)
    assert mins.tolist() == [ep.head]


def test_disconnected_part_is_a_clear_error():
    v, f = icosphere(1)
    mesh = Mesh(np.vstack([v, v + 5.0]), np.vstack([f, f + len(v)]))
    ep = Endpoints(0, [3], [1.0])
    with pytest.raises(StageError, match="not connected"):
        HarmonicField().run(mesh, ep)


def test_head_equal_to_endpoint_is_an_error(fox):
    with pytest.raises(StageError, match="distinct"):
        HarmonicField().run(fox, Endpoints(148, [148, 5], [1.0, 2.0]))


def test_params_round_trip_and_validation():
    s = HarmonicField(laplacian="cotangent", solver="spsolve")
    assert HarmonicField(**s.get_params()).get_params() == s.get_params()
    for bad in ({"laplacian": "fem"}, {"solver": "magic"}):
        with pytest.raises(ConfigError):
            HarmonicField(**bad).validate()


@pytest.mark.parametrize("solver", ["superlu-colamd", "spsolve", "superlu-mmd"])
def test_solvers_agree(fox, solver):
    ep = _endpoints(fox, 148)
    ref = HarmonicField(solver="auto").run(fox, ep).values
    fld = HarmonicField(solver=solver).run(fox, ep)
    np.testing.assert_allclose(fld.values, ref, rtol=0, atol=1e-9 * ep.values.max())
    assert is_strict_max(fox.adjacency, fld.values, ep.vertices, rank=fld.rank).all()


def test_field_is_harmonic_where_untouched(fox):
    # the solve, not only the repair: free vertices satisfy L f = 0
    from skelframe_plugins.lib.laplacian import laplacian

    ep = _endpoints(fox, 148)
    f = HarmonicField().run(fox, ep).values
    r = laplacian(fox, "intrinsic") @ f
    free = np.setdiff1d(np.arange(fox.n_vertices), ep.all_vertices)
    assert np.abs(r[free]).max() < 1e-9 * np.abs(r[ep.all_vertices]).max()


@pytest.mark.parametrize("seed", range(12))
def test_repair_random_fields_with_ties(seed):
    # random fields are the worst case: dozens of extrema, plateaus, constraints anywhere
    v, faces = icosphere(2 + seed % 2)
    mesh = Mesh(v, faces)
    rng = np.random.default_rng(seed)
    n = mesh.n_vertices
    f = np.round(rng.random(n) * 4) if seed % 3 == 0 else rng.random(n)
    fixed = rng.choice(n, size=2 + seed % 5, replace=False)
    f[fixed[0]], f[fixed[1]] = -1.0, 5.0            # constrained values not all equal
    assert sum(len(a) for a in free_extrema(mesh.adjacency, f, fixed)) > 0
    g, rank, rep = remove_free_extrema(mesh.adjacency, f, fixed)
    assert [len(a) for a in free_extrema(mesh.adjacency, g, fixed, rank=rank)] == [0, 0]
    np.testing.assert_array_equal(g[fixed], f[fixed])
    assert np.all(np.diff(g[np.argsort(rank)]) >= 0)      # values follow the order
    assert rep["touched"] > 0


@pytest.mark.parametrize("ep, match", [
    (Endpoints(148, [5, 100000], [1.0, 2.0]), "out of range"),
    (Endpoints(148, [], []), "at least one endpoint"),
    (Endpoints(148, [5], [float("nan")]), "finite"),
])
def test_bad_endpoints_are_clear_errors(fox, ep, match):
    with pytest.raises(StageError, match=match):
        HarmonicField().run(fox, ep)


# -- the fast extremum helpers give exactly what their direct definitions give -----------------

def _reference_rank(values):
    """(value, id) rank by a two-key lexsort: the definition sos_rank must reproduce."""
    values = np.asarray(values, dtype=np.float64)
    order = np.lexsort((np.arange(len(values)), values))
    rank = np.empty(len(values), dtype=np.int64)
    rank[order] = np.arange(len(values))
    return rank


def _reference_extrema(A, values):
    """Strict minima / maxima straight from the rank: below / above every neighbour."""
    import scipy.sparse as sp

    A = sp.csr_matrix(A)
    rank = _reference_rank(values)
    mins, maxs = [], []
    for v in range(A.shape[0]):
        nb = rank[A.indices[A.indptr[v]:A.indptr[v + 1]]]
        if not len(nb) or rank[v] < nb.min():
            mins.append(v)
        if not len(nb) or rank[v] > nb.max():
            maxs.append(v)
    return np.array(mins, dtype=np.int64), np.array(maxs, dtype=np.int64)


def _random_graph(rng, n, density):
    import scipy.sparse as sp

    m = int(density * n)
    a, b = rng.integers(0, n, m), rng.integers(0, n, m)
    keep = a != b
    a, b = a[keep], b[keep]
    return sp.coo_matrix((np.ones(2 * len(a)), (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()


def _random_values(rng, n, kind):
    if kind == "ties":
        return rng.choice([-0.0, 0.0, 1.0, 2.0], size=n)
    if kind == "nan":
        return rng.choice([np.nan, -np.inf, -0.0, 0.0, 1.0, np.inf], size=n)
    if kind == "constant":
        return np.zeros(n)
    return rng.normal(size=n)


@pytest.mark.parametrize("kind", ["generic", "ties", "nan", "constant"])
def test_sos_rank_is_the_lexsort_rank(kind):
    from skelframe_plugins.lib.extrema import sos_order, sos_rank

    rng = np.random.default_rng(3)
    for n in [0, 1, 2, 7, 100, 5000]:
        f = _random_values(rng, n, kind)
        r = sos_rank(f)
        assert r.dtype == np.int64
        np.testing.assert_array_equal(r, _reference_rank(f))
        np.testing.assert_array_equal(sos_order(f), np.lexsort((np.arange(n), f)))


@pytest.mark.parametrize("density", [0.5, 2.0, 8.0])      # isolated, low-degree, all degree >= 4
@pytest.mark.parametrize("kind", ["generic", "ties", "nan", "constant"])
def test_extremum_helpers_match_their_definitions(density, kind):
    from skelframe_plugins.lib.extrema import is_strict_min, neighbour_rank_bounds, sos_rank

    rng = np.random.default_rng(int(density * 10) + len(kind))
    for _ in range(40):
        n = int(rng.integers(1, 80))
        A = _random_graph(rng, n, density)
        f = _random_values(rng, n, kind)
        ref_min, ref_max = _reference_extrema(A, f)
        for got in (local_extrema(A, f), local_extrema(A, f, rank=sos_rank(f))):
            for a, b in zip(got, (ref_min, ref_max)):
                assert a.dtype == np.int64
                np.testing.assert_array_equal(a, b)
        lo, hi = neighbour_rank_bounds(A, sos_rank(f))
        r = _reference_rank(f)
        np.testing.assert_array_equal(r < lo, np.isin(np.arange(n), ref_min))
        np.testing.assert_array_equal(r > hi, np.isin(np.arange(n), ref_max))
        c = rng.integers(0, n, 3)
        fm, fx = free_extrema(A, f, c)
        np.testing.assert_array_equal(fm, np.setdiff1d(ref_min, c))
        np.testing.assert_array_equal(fx, np.setdiff1d(ref_max, c))
        v = rng.integers(-n, n, 6)
        np.testing.assert_array_equal(is_strict_min(A, f, v), np.isin(v % n, ref_min))
        np.testing.assert_array_equal(is_strict_max(A, f, v), np.isin(v % n, ref_max))
        np.testing.assert_array_equal(is_strict_max(A, f, v, rank=sos_rank(f)),
                                      np.isin(v % n, ref_max))
        assert is_strict_max(A, f, np.zeros(0, np.int64)).shape == (0,)


@pytest.mark.parametrize("seed", range(8))
def test_local_stuck_search_equals_the_global_one(monkeypatch, seed):
    # the stuck set grown from the free extrema is the one the breadth-first search from the
    # seeds finds, so the repair is the same either way (bit for bit)
    import skelframe_plugins.lib.extrema_repair as fh

    v, faces = icosphere(3)
    mesh = Mesh(v, faces)
    rng = np.random.default_rng(seed)
    n = mesh.n_vertices
    z = mesh.vertices[:, 2]
    f = z + (0.3 if seed % 2 else 0.02) * rng.normal(size=n)
    if seed % 4 == 3:
        f = np.round(f, 1)                                   # plateaus: the untie step too
    fixed = rng.choice(n, size=2 + seed % 4, replace=False)
    f[fixed[0]], f[fixed[1]] = -2.0, 2.0
    A = mesh.adjacency
    for up in (True, False):
        local = fh._stuck_vertices(A, f, fixed, up, None)
        assert len(local) > 0
        monkeypatch.setattr(fh, "_grow_stuck", lambda *a: None)
        np.testing.assert_array_equal(fh._stuck_vertices(A, f, fixed, up, None), local)
        monkeypatch.undo()
    g_local, r_local, rep_local = remove_free_extrema(A, f, fixed)
    monkeypatch.setattr(fh, "_grow_stuck", lambda *a: None)       # always the global search
    g_global, r_global, rep_global = remove_free_extrema(A, f, fixed)
    assert g_local.tobytes() == g_global.tobytes() and rep_local == rep_global
    np.testing.assert_array_equal(r_local, r_global)


def test_repair_orders_a_pit_whose_rim_is_one_ulp_wide():
    # a pit whose pass and next rim vertex are adjacent floats: no float fits between them,
    # so the repaired order must be symbolic (values tie, the rank decides), never a crash
    v, faces = icosphere(3)
    mesh = Mesh(v, faces)
    x, y, z = mesh.vertices.T
    f = z + 0.01 * np.sin(7 * x + 3 * y)
    near = np.linalg.norm(mesh.vertices - [1, 0, 0], axis=1) < 0.3
    A = mesh.adjacency
    rim = np.setdiff1d(A[np.flatnonzero(near)].indices, np.flatnonzero(near))
    c = 0.5
    f[near] = c - 0.5
    f[rim] = np.nextafter(c, np.inf)
    f[rim[0]] = c                                   # the pass; every other rim vertex one ulp above
    fixed = np.array([int(np.argmin(z)), int(np.argmax(z))])
    g, rank, rep = remove_free_extrema(A, f, fixed)
    assert [len(a) for a in free_extrema(A, g, fixed, rank=rank)] == [0, 0]
    assert rep["filled"] >= near.sum()
    order = np.argsort(rank)
    assert np.all(np.diff(g[order]) >= 0)
    np.testing.assert_array_equal(g[fixed], f[fixed])
    fld = ScalarField(g, rank=rank)                 # the artifact takes the symbolic order
    np.testing.assert_array_equal(fld.order, order)


def test_scalar_field_refuses_an_order_its_values_contradict():
    with pytest.raises(ValueError, match="must not decrease"):
        ScalarField(np.array([0.0, 1.0, 2.0]), rank=np.array([0, 2, 1]))
    with pytest.raises(ValueError, match="permutation"):
        ScalarField(np.array([0.0, 1.0, 2.0]), rank=np.array([0, 0, 1]))


@pytest.mark.parametrize("seed", range(6))
def test_merged_reorder_is_the_full_sort(seed):
    # the repair re-ranks by merging the moved vertices into the unmoved ones' order; it must
    # give exactly the (value, id) sort, ties with unmoved values included
    from skelframe_plugins.lib import extrema_repair as er
    from skelframe_plugins.lib.extrema import sos_rank

    rng = np.random.default_rng(seed)
    n = 500
    rank0 = rng.permutation(n)
    order0 = np.empty(n, dtype=np.int64)
    order0[rank0] = np.arange(n)
    h = rank0.astype(np.float64)
    moved = rng.random(n) < (0.02, 0.2, 0.5, 0.9, 0.01, 0.3)[seed]
    k = int(moved.sum())
    # new values: some between ranks, some exactly on an unmoved vertex's rank, some tied
    new = rng.integers(-2, n + 2, size=k).astype(float) + rng.choice([0.0, 0.5, 0.25], size=k)
    h[moved] = new
    rank, order = er._reorder(order0, h, moved)
    np.testing.assert_array_equal(rank, sos_rank(h))
    np.testing.assert_array_equal(order, np.argsort(rank))
