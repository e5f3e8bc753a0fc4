"""The contour graph against known answers and a brute-force count of level-set components."""
import networkx as nx
import numpy as np
import pytest
import skelframe_plugins.lib.reeb_graph as rg
from _meshes import level_set_components, plate_with_holes, torus
from conftest import icosphere
from skelframe_plugins.lib.reeb_graph import critical_vertices, reeb_graph

from skelframe.errors import StageError


def _kinds(G):
    return sorted(k for _, k in G.nodes(data="kind"))


def _check_against_brute_force(faces, f, G, samples=40, seed=0):
    """At random levels, Reeb arcs spanning the level == level-set components."""
    rng = np.random.default_rng(seed)
    for t in rng.uniform(f.min(), f.max(), samples):
        if np.any(f == t):
            continue
        arcs = sum(1 for *_, e in G.edges(data=True) if e["f_lo"] < t < e["f_hi"])
        assert arcs == level_set_components(faces, f, t), f"level {t}"


def test_sphere_height_function_is_one_arc():
    V, F = icosphere(3)
    G = reeb_graph(F, V[:, 2] + 1e-3 * V[:, 0])
    assert _kinds(G) == ["max", "min"]
    assert G.number_of_edges() == 1
    assert G.graph["loops"] == 0


@pytest.mark.parametrize("genus", [1, 2, 3])
def test_loops_equal_genus(genus):
    V, F = plate_with_holes(genus, seed=genus)
    f = V[:, 0] + 0.13 * V[:, 1] + 0.07 * V[:, 2]
    G = reeb_graph(F, f)
    assert G.graph["loops"] == genus
    assert nx.is_connected(G)
    _check_against_brute_force(F, f, G)


def test_torus_standing_has_one_loop_and_two_saddles():
    V, F = torus()
    f = V[:, 0] + 0.01 * V[:, 1]
    G = reeb_graph(F, f)
    assert G.graph["loops"] == 1
    assert _kinds(G) == ["max", "min", "saddle", "saddle"]
    _check_against_brute_force(F, f, G)


def test_random_functions_agree_with_brute_force():
    V, F = icosphere(2)
    for seed in range(5):
        f = np.random.default_rng(seed).normal(size=len(V))
        G = reeb_graph(F, f)
        assert G.graph["loops"] == 0            # genus 0: a contour tree
        _check_against_brute_force(F, f, G, samples=60, seed=seed)
        # every arc's pieces lie within its level range
        for *_, e in G.edges(data=True):
            assert np.all(e["span"][:, 0] >= e["f_lo"] - 1e-12)
            assert np.all(e["span"][:, 1] <= e["f_hi"] + 1e-12)


def test_random_functions_on_genus_two():
    V, F = plate_with_holes(2, seed=3)
    for seed in range(3):
        f = np.random.default_rng(seed).normal(size=len(V))
        G = reeb_graph(F, f)
        assert G.graph["loops"] == 2
        _check_against_brute_force(F, f, G, samples=60, seed=seed)


def test_critical_vertices_of_a_height_function():
    V, F = icosphere(2)
    f = V[:, 2] + 1e-3 * V[:, 0]
    order = np.lexsort((np.arange(len(f)), f))
    rank = np.empty(len(f), dtype=np.int64)
    rank[order] = np.arange(len(f))
    crit = critical_vertices(F, rank, len(f))
    assert sorted(crit) == sorted([int(np.argmin(f)), int(np.argmax(f))])


def test_ties_are_broken_by_vertex_index():
    """A constant function is a valid input: the (value, id) order makes it injective."""
    V, F = icosphere(1)
    G = reeb_graph(F, np.zeros(len(V)))
    assert nx.is_connected(G)
    assert G.graph["loops"] == 0


def test_open_surface_with_boundary():
    V, F = icosphere(3)
    keep = V[F].mean(axis=1)[:, 2] < 0.6           # cut a cap off: a disk
    F2 = F[keep]
    f = V[:, 2] + 1e-3 * V[:, 0]
    G = reeb_graph(F2, f)
    _check_against_brute_force(F2, f, G)


# -- internals of the fast implementation ----------------------------------------------------


def _sos_rank(f):
    order = np.lexsort((np.arange(len(f)), f))
    rank = np.empty(len(f), dtype=np.int64)
    rank[order] = np.arange(len(f))
    return rank


def _test_meshes():
    V, F = icosphere(2)
    yield F, np.random.default_rng(0).normal(size=len(V))                # closed, many levels
    keep = V[F].mean(axis=1)[:, 2] < 0.6
    yield F[keep], V[:, 2] + 1e-3 * V[:, 0]                             # boundary
    V, F = plate_with_holes(2, seed=3)
    yield F, np.random.default_rng(1).normal(size=len(V))                # genus 2
    # a fin: three triangles on the edge (0, 1), which is non-manifold
    yield np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [2, 3, 4]]), np.array([0.0, 1, 2, 3, 4])


def _same_graph(A, B):
    assert list(A.nodes(data=True)) == list(B.nodes(data=True))
    assert A.graph == B.graph
    ea, eb = list(A.edges(keys=True, data=True)), list(B.edges(keys=True, data=True))
    assert [e[:3] for e in ea] == [e[:3] for e in eb]
    for (*_, da), (*_, db) in zip(ea, eb):
        assert list(da) == list(db)
        for name in da:
            if isinstance(da[name], np.ndarray):
                assert da[name].dtype == db[name].dtype and np.array_equal(da[name], db[name])
            else:
                assert da[name] == db[name]


def test_sorted_corners_sorts_by_rank_and_drops_flat_faces():
    rank = np.array([3, 0, 4, 1, 2])
    F = np.array([[0, 1, 2], [2, 2, 3], [4, 3, 0], [1, 3, 1]])
    ra, rb, rc = rg._sorted_corners(F, rank)
    assert np.array_equal(np.stack([ra, rb, rc], 1), [[0, 3, 4], [1, 2, 3]])


def test_critical_levels_agree_with_critical_vertices():
    """The rank-space candidates (bincount of middle corners, one half-edge sort) are the
    candidates of the direct definition."""
    for F, f in _test_meshes():
        n = len(f)
        rank = _sos_rank(f)
        order = np.argsort(rank)
        ra, rb, rc = rg._sorted_corners(F, rank)
        edge, _, B = rg._sorted_half_edges(ra, rb, rc, n)
        same = np.zeros(len(edge) + 1, dtype=bool)
        same[1:-1] = edge[1:] == edge[:-1]
        is_level = rg._critical_levels(ra, rb, rc, edge, same, B, n)
        assert np.array_equal(np.sort(order[np.flatnonzero(is_level)]), critical_vertices(F, rank, n))


def test_vertex_link_switches_against_a_loop():
    V, F = icosphere(1)
    rank = _sos_rank(np.random.default_rng(5).normal(size=len(V)))
    want = np.zeros(len(V), dtype=np.int64)
    for tri in F:
        for c in range(3):
            v, p, q = tri[c], tri[(c + 1) % 3], tri[(c + 2) % 3]
            want[v] += (rank[p] < rank[v]) != (rank[q] < rank[v])
    assert np.array_equal(rg.vertex_link_switches(F, rank, len(V)), want)


@pytest.mark.parametrize("pack_bits", [rg._PACK_BITS, 0])
def test_sort_with_index_is_a_stable_argsort(monkeypatch, pack_bits):
    monkeypatch.setattr(rg, "_PACK_BITS", pack_bits)
    keys = np.random.default_rng(2).integers(0, 50, 1000)
    s, perm = rg._sort_with_index(keys, 49)
    assert np.array_equal(perm, np.argsort(keys, kind="stable"))
    assert np.array_equal(s, keys[perm])


@pytest.mark.parametrize("pack_bits, radix_max", [(0, 0), (0, 1 << 16), (rg._PACK_BITS, 0), (rg._PACK_BITS, 1)])
def test_fallbacks_give_the_same_graph(monkeypatch, pack_bits, radix_max):
    """The argsort paths that only meshes too big for the packed sorts take, and the packed
    grouping of many sub-arcs, give the graph of the default paths."""
    cases = [(F, f) for F, f in _test_meshes()][:3]
    want = [reeb_graph(F, f) for F, f in cases]
    monkeypatch.setattr(rg, "_PACK_BITS", pack_bits)
    monkeypatch.setattr(rg, "_RADIX_MAX", radix_max)
    for (F, f), G in zip(cases, want):
        _same_graph(reeb_graph(F, f), G)


def test_keys_too_big_for_an_int64_are_renumbered_first(monkeypatch):
    """Above ~5M vertices with many critical levels, level * (n*n + n) would overflow: the
    element ids are then renumbered densely, which gives the same graph."""
    cases = [(F, f) for F, f in _test_meshes()][:3]
    want = [reeb_graph(F, f) for F, f in cases]
    monkeypatch.setattr(rg, "_KEY_LIMIT", 0)
    for (F, f), G in zip(cases, want):
        _same_graph(reeb_graph(F, f), G)


def test_rank_must_be_a_permutation():
    V, F = icosphere(1)
    f = V[:, 2]
    rank = _sos_rank(f)
    _same_graph(reeb_graph(F, f, rank), reeb_graph(F, f))
    bad = rank.copy()
    bad[0] = bad[1]
    with pytest.raises(ValueError):
        reeb_graph(F, f, bad)
    with pytest.raises(ValueError):
        reeb_graph(F, f, rank[:-1])


def test_an_edge_in_three_triangles_is_refused():
    F, f = list(_test_meshes())[-1]
    with pytest.raises(StageError):
        reeb_graph(F, f)


def test_arc_triangles_index_the_callers_faces_when_some_are_degenerate():
    v, f = icosphere(2)
    h = v[:, 1] + 0.3 * np.sin(3 * v[:, 0])
    bad = np.array([[0, 0, 1], [2, 3, 3], [4, 5, 4]])
    with_bad = np.vstack([bad, f[:40], bad, f[40:]])
    G0, G1 = reeb_graph(f, h), reeb_graph(with_bad, h)
    assert G0.number_of_edges() == G1.number_of_edges()
    for (_, _, a), (_, _, b) in zip(G0.edges(data=True), G1.edges(data=True)):
        # the same triangles, named by their row in the faces that were passed in
        assert np.array_equal(f[a["tris"]], with_bad[b["tris"]])
