"""The numpy intrinsic Delaunay Laplacian against robust-laplacian, and its own invariants."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import icosphere
from skelframe_plugins.lib.intrinsic_delaunay import (
    DELAUNAY_EPS,
    intrinsic_delaunay_laplacian,
)
from skelframe_plugins.lib.laplacian import cotangent_laplacian


def _reference(V, F):
    robust_laplacian = pytest.importorskip("robust_laplacian")
    return sp.csr_matrix(robust_laplacian.mesh_laplacian(np.asarray(V, np.float64),
                                                         np.asarray(F, np.int64))[0])


def _rel_diff(A, B):
    return abs(A - B).max() / abs(B).max()


def _max_off_diagonal(L):
    """The largest stored off-diagonal entry (positive: a negative edge weight)."""
    L = sp.coo_matrix(L)
    return L.data[L.row != L.col].max()


def _grid(nx, ny, seed, stretch=1.0, jitter=0.35, torus=False):
    """A jittered grid with random diagonals: many obtuse and skinny triangles.

    Open (a height field, with boundary) or closed (a torus). ``stretch`` squeezes one
    direction to make the triangles skinny.
    """
    rng = np.random.default_rng(seed)
    cols, rows = (nx, ny) if torus else (nx + 1, ny + 1)
    I, J = np.meshgrid(np.arange(cols), np.arange(rows), indexing="ij")
    u = I.ravel() + jitter * rng.uniform(-1, 1, I.size)
    v = J.ravel() + jitter * rng.uniform(-1, 1, I.size)

    def idx(i, j):
        return (i % cols) * rows + (j % rows)

    faces = []
    for i in range(nx):
        for j in range(ny):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            faces += [(a, b, c), (a, c, d)] if rng.random() < 0.5 else [(a, b, d), (b, c, d)]
    if torus:
        th, ph = 2 * np.pi * u / nx, 2 * np.pi * v / ny
        V = np.stack([(3 + np.cos(ph)) * np.cos(th), (3 + np.cos(ph)) * np.sin(th) * stretch,
                      np.sin(ph)], axis=1)
    else:
        V = np.stack([u, v * stretch, 0.1 * np.sin(u) * np.cos(v)], axis=1)
    return V, np.array(faces, dtype=np.int64)


def _check_invariants(L, n):
    assert isinstance(L, sp.csr_matrix) and L.shape == (n, n) and L.dtype == np.float64
    assert abs(L - L.T).max() == 0.0                       # exactly symmetric
    assert _max_off_diagonal(L) <= DELAUNAY_EPS            # no negative edge weight
    scale = abs(L).max()
    assert np.abs(np.asarray(L.sum(axis=1))).max() <= 1e-12 * scale
    assert L.diagonal().min() >= 0.0
    assert np.isfinite(L.data).all()


# ------------------------------------------------------------------------------------
# against the reference


@pytest.mark.parametrize("name", ["fox", "homer", "horse"])
def test_matches_robust_laplacian_on_real_meshes(load_shared, name):
    mesh, _ = load_shared(name)
    L = intrinsic_delaunay_laplacian(mesh.vertices, mesh.faces)
    R = _reference(mesh.vertices, mesh.faces)
    assert L is not None
    assert _rel_diff(L, R) < 1e-9
    _check_invariants(L, len(mesh.vertices))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_robust_laplacian_on_an_open_skinny_grid(seed):
    # the boundary matters: robust-laplacian flips a boundary edge opposite an obtuse angle
    # (through the tufted cover), which a "boundary edges stay" implementation would miss
    V, F = _grid(24, 16, seed, stretch=0.15)
    L = intrinsic_delaunay_laplacian(V, F)
    R = _reference(V, F)
    C = cotangent_laplacian(V, F)
    assert _max_off_diagonal(C) > 1.0                    # the test mesh is really obtuse
    assert _rel_diff(L, R) < 1e-9
    _check_invariants(L, len(V))


@pytest.mark.parametrize("seed", [0, 1])
def test_matches_robust_laplacian_on_a_closed_obtuse_torus(seed):
    V, F = _grid(40, 10, seed, jitter=0.4, torus=True)
    L = intrinsic_delaunay_laplacian(V, F)
    assert _max_off_diagonal(cotangent_laplacian(V, F)) > 0.1
    assert _rel_diff(L, _reference(V, F)) < 1e-9
    _check_invariants(L, len(V))


def test_orientation_of_the_faces_does_not_matter():
    V, F = _grid(40, 10, 3, jitter=0.4, torus=True)
    flip = np.random.default_rng(0).random(len(F)) < 0.3
    G = F.copy()
    G[flip] = G[flip][:, ::-1]
    L = intrinsic_delaunay_laplacian(V, G)
    assert _rel_diff(L, intrinsic_delaunay_laplacian(V, F)) < 1e-12
    assert _rel_diff(L, _reference(V, G)) < 1e-9


def test_a_moebius_strip_non_orientable_with_boundary():
    n, w = 30, 5
    rng = np.random.default_rng(0)
    t = 2 * np.pi * np.arange(n)[:, None] / n + 0.05 * rng.uniform(-1, 1, (n, w + 1))
    s = (np.arange(w + 1)[None, :] / w - 0.5) * 1.5 + 0.05 * rng.uniform(-1, 1, (n, w + 1))
    V = np.stack([(2 + s * np.cos(t / 2)) * np.cos(t), (2 + s * np.cos(t / 2)) * np.sin(t),
                  s * np.sin(t / 2)], axis=-1).reshape(-1, 3)
    F = []
    for i in range(n):
        for j in range(w):
            a, d = i * (w + 1) + j, i * (w + 1) + j + 1
            if i < n - 1:
                b, c = a + w + 1, d + w + 1
            else:                                           # glued with a half twist
                b, c = w - j, w - j - 1
            F += [(a, b, c), (a, c, d)]
    F = np.array(F, dtype=np.int64)
    L = intrinsic_delaunay_laplacian(V, F)
    assert _rel_diff(L, _reference(V, F)) < 1e-9
    _check_invariants(L, len(V))


def test_a_zero_area_triangle_is_mollified_as_in_the_reference():
    V, F = _grid(8, 8, 2, jitter=0.2)
    a, b, c = F[7]
    V[c] = 0.5 * (V[a] + V[b])                              # collinear corners
    assert np.linalg.norm(np.cross(V[b] - V[a], V[c] - V[a])) < 1e-12
    L = intrinsic_delaunay_laplacian(V, F)
    assert np.isfinite(L.data).all()
    assert _rel_diff(L, _reference(V, F)) < 1e-9


# ------------------------------------------------------------------------------------
# own contract


def test_an_already_delaunay_mesh_gives_the_cotangent_matrix():
    V, F = icosphere(3)
    C = cotangent_laplacian(V, F)
    assert _max_off_diagonal(C) < 0                       # every weight positive already
    assert _rel_diff(intrinsic_delaunay_laplacian(V, F), C) < 1e-12


def test_an_edge_with_three_faces_falls_back():
    V, F = _grid(4, 4, 0)
    a, b, _ = F[5]
    V = np.vstack([V, [[0.5, 0.5, 2.0]]])
    F = np.vstack([F, [[a, b, len(V) - 1]]])               # a fin on an interior edge
    assert intrinsic_delaunay_laplacian(V, F) is None


@pytest.mark.parametrize("faces", [np.zeros((0, 3), np.int64), np.array([[0, 1, 1]])])
def test_no_face_or_a_face_repeating_a_vertex_falls_back(faces):
    assert intrinsic_delaunay_laplacian(np.eye(3), faces) is None


def test_bad_arrays_raise():
    with pytest.raises(ValueError):
        intrinsic_delaunay_laplacian(np.eye(3), np.array([[0, 1, 3]]))
    with pytest.raises(ValueError):
        intrinsic_delaunay_laplacian(np.eye(3)[:, :2], np.array([[0, 1, 2]]))


def test_deterministic_and_inputs_untouched():
    V, F = _grid(24, 16, 1, stretch=0.15)
    Vc, Fc = V.copy(), F.copy()
    A = intrinsic_delaunay_laplacian(V, F)
    B = intrinsic_delaunay_laplacian(V, np.asfortranarray(F))
    assert np.array_equal(V, Vc) and np.array_equal(F, Fc)
    for x, y in ((A.data, B.data), (A.indices, B.indices), (A.indptr, B.indptr)):
        assert x.tobytes() == y.tobytes()                   # bit-identical


def test_a_vertex_of_no_face_gets_a_unit_diagonal_like_the_reference():
    V, F = _grid(6, 6, 0)
    V = np.vstack([V[:10], [[9.0, 9.0, 9.0]], V[10:]])
    F = np.where(F >= 10, F + 1, F)
    L = intrinsic_delaunay_laplacian(V, F)
    row = L[10].toarray().ravel()
    assert row[10] == 1.0 and np.count_nonzero(row) == 1
    assert _rel_diff(L, _reference(V, F)) < 1e-9


@pytest.mark.parametrize("closed", [True, False])
def test_the_argsort_fallback_for_big_meshes_gives_the_same_matrix(monkeypatch, closed):
    # meshes of ~0.75M vertices and more do not fit the packed sort keys; force that path
    import skelframe_plugins.lib.intrinsic_delaunay as idl

    V, F = _grid(30, 12, 3, jitter=0.4, torus=closed) if closed else _grid(24, 16, 1, stretch=0.15)
    packed = intrinsic_delaunay_laplacian(V, F)
    monkeypatch.setattr(idl, "_PACK_BITS", 16)
    fallback = intrinsic_delaunay_laplacian(V, F)
    assert (packed != fallback).nnz == 0
