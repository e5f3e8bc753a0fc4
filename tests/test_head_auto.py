"""``plugins/lib/head_finder.py``: the head, up and facing found from the shape alone."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from conftest import EXAMPLE_MESH
from skelframe.meshio import load_mesh
from skelframe_plugins.lib.head_finder import MIN_CONFIDENCE, find_head, snap_axis

FOX_HEAD = 148


@pytest.fixture(scope="module")
def fox():
    return load_mesh(EXAMPLE_MESH)


def _axis_rotations():
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            R = np.zeros((3, 3))
            R[range(3), perm] = signs
            if np.linalg.det(R) > 0:
                out.append(R)
    return out


def _random_rotations(k, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(k):
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        q = q * np.sign(np.diag(r))
        if np.linalg.det(q) < 0:
            q[:, 0] = -q[:, 0]
        out.append(q)
    return out


def _uv_sphere(n_lat=24, n_lon=48, stretch=1.0):
    """A closed UV sphere (poles shared), optionally stretched along z into a symmetric capsule-like shape."""
    verts = [[0.0, 0.0, stretch]]
    for i in range(1, n_lat):
        t = np.pi * i / n_lat
        for j in range(n_lon):
            p = 2 * np.pi * j / n_lon
            verts.append([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), stretch * np.cos(t)])
    verts.append([0.0, 0.0, -stretch])
    faces = []
    ring = lambda i, j: 1 + (i - 1) * n_lon + (j % n_lon)
    for j in range(n_lon):
        faces.append([0, ring(1, j), ring(1, j + 1)])
    for i in range(1, n_lat - 1):
        for j in range(n_lon):
            a, b, c, d = ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1)
            faces += [[a, c, b], [b, c, d]]
    last = len(verts) - 1
    for j in range(n_lon):
        faces.append([last, ring(n_lat - 1, j + 1), ring(n_lat - 1, j)])
    return np.array(verts), np.array(faces)


def _near(mesh, v, target, frac=0.05):
    return np.linalg.norm(mesh.vertices[v] - mesh.vertices[target]) <= frac * mesh.scale


def test_fox_head_up_and_facing(fox):
    g = find_head(fox.vertices, fox.faces)
    assert _near(fox, g.vertex, FOX_HEAD)
    assert g.confident() and 0 < g.confidence <= 1
    assert snap_axis(g.up) == "+Y"                     # the glTF fox stands along +y
    assert snap_axis(g.facing) == "+Z"                 # and looks along +z (its head point is the front)
    assert abs(g.up @ g.facing) < 1e-9
    assert np.isclose(np.linalg.norm(g.up), 1) and np.isclose(np.linalg.norm(g.facing), 1)
    rec = g.record()
    assert rec["method"] == "auto" and rec["vertex"] == g.vertex and rec["up_axis"] == "+Y"
    assert rec["candidates"][0]["vertex"] == g.candidates[0]["vertex"] and len(rec["candidates"]) >= 2


@pytest.mark.parametrize("R", _axis_rotations() + _random_rotations(3), ids=lambda R: "")
def test_fox_rotation_invariant(fox, R):
    g0 = find_head(fox.vertices, fox.faces)
    g = find_head(fox.vertices @ R.T, fox.faces)
    assert _near(fox, g.vertex, FOX_HEAD)
    assert np.linalg.norm(fox.vertices[g.vertex] - fox.vertices[g0.vertex]) <= 0.01 * fox.scale
    assert g.confident()
    # up and facing turn with the model
    assert g.up @ (R @ g0.up) > np.cos(np.radians(5))
    assert g.facing @ (R @ g0.facing) > np.cos(np.radians(5))


def test_deterministic(fox):
    a = find_head(fox.vertices, fox.faces)
    b = find_head(fox.vertices.copy(), fox.faces.copy())
    assert a.vertex == b.vertex and a.confidence == b.confidence and a.how == b.how
    assert np.array_equal(a.up, b.up) and np.array_equal(a.facing, b.facing)
    assert a.candidates == b.candidates


def test_seed_changes_the_sample_not_the_answer(fox):
    g = find_head(fox.vertices, fox.faces, seed=7)
    assert _near(fox, g.vertex, FOX_HEAD)


@pytest.mark.parametrize("stretch", [1.0, 2.5], ids=["sphere", "symmetric capsule"])
def test_abstains_on_a_shape_without_a_head(stretch):
    V, F = _uv_sphere(stretch=stretch)
    g = find_head(V, F)
    assert not g.confident(), g.how
    assert g.confidence < MIN_CONFIDENCE


@pytest.mark.parametrize("bad", [np.zeros((4, 2)), np.zeros(3)])
def test_bad_vertices(bad):
    with pytest.raises(ValueError, match="vertices must have shape"):
        find_head(bad, np.array([[0, 1, 2]]))


def test_no_faces(fox):
    with pytest.raises(ValueError, match="faces"):
        find_head(fox.vertices, np.zeros((0, 3), dtype=np.int64))


def test_snap_axis():
    assert snap_axis([0.1, -0.9, 0.2]) == "-Y"
    assert snap_axis([0.0, 0.0, 1.0]) == "+Z"
    assert snap_axis([-0.7, 0.6, 0.0]) == "-X"


@pytest.mark.parametrize("name,up", [("q_trex", "+Y"), ("q_knight", "+Y"), ("rignet_2982", "+Y"), ("homer", "+Y")])
def test_dev_meshes_head_and_up(load_shared, name, up):
    mesh, row = load_shared(name)
    g = find_head(mesh.vertices, mesh.faces)
    assert g.confident(), g.how
    assert _near(mesh, g.vertex, row["head"])
    assert snap_axis(g.up) == up


def test_neck_ratio_sees_a_neck_and_not_a_bump():
    """A ball on a thin stalk narrows below the ball; a bare ball's rings only widen then close."""
    from skelframe_plugins.lib.head_finder import NECK_RATIO, _neck_ratio
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree
    from skelframe_plugins.lib.head_finder import _knn_graph

    rng = np.random.default_rng(0)
    ball = rng.normal(size=(1500, 3))
    ball = ball / np.linalg.norm(ball, axis=1, keepdims=True) + [0.0, 0.0, 3.0]
    t = rng.random(1500) * 2 * np.pi
    stalk = np.c_[0.3 * np.cos(t), 0.3 * np.sin(t), rng.random(1500) * 2.0]
    P = np.r_[ball[ball[:, 2] > 2.1], stalk]
    G = _knn_graph(P, cKDTree(P), 8)
    tip = int(np.argmax(P[:, 2]))
    d = dijkstra(G, directed=False, indices=tip)
    assert _neck_ratio(P, d, float(d.max())) <= NECK_RATIO
    B = ball - [0.0, 0.0, 3.0]
    Gb = _knn_graph(B, cKDTree(B), 8)
    db = dijkstra(Gb, directed=False, indices=int(np.argmax(B[:, 2])))
    assert _neck_ratio(B, db, float(db.max())) > NECK_RATIO      # the cap of a ball: no neck


def test_choose_rules():
    """A short protrusion without a neck (a bump) is never the head; three pairs of legs doubt."""
    from skelframe_plugins.lib.head_finder import _choose

    thick, pers, off = [0.2, 0.1, 0.03, 0.03], [0.1, 0.6, 1.0, 0.9], [0.0, 0.0, 0.3, 0.3]
    paired, leg, neck = [False, False, True, True], [0, 0, 0.9, 0.9], [1.0, 1.0, 1.0, 1.0]
    order, score, margin, doubts = _choose(thick, pers, off, paired, leg, neck, 0.1, 0.05)
    assert order[0] == 1 and score[0] == 0 and not doubts          # the bump is out, the snout wins
    order, *_ = _choose(thick, pers, off, paired, leg, [0.5, 1.0, 1, 1], 0.1, 0.05)
    assert order[0] == 0                                            # with a neck it is a head
    six = _choose(thick + [0.03] * 4, pers + [0.9] * 4, off + [0.3] * 4, paired + [True] * 4,
                  leg + [0.9] * 4, neck + [1.0] * 4, 0.1, 0.05)
    assert any("pairs of legs" in x for x in six[3])


@pytest.mark.parametrize("name", ["q_spider", "flamingo", "phoenix_bird"])
def test_dev_meshes_no_longer_confidently_wrong(load_shared, name):
    """The spider's abdomen and the birds' body bumps were confident heads; now they abstain."""
    mesh, row = load_shared(name)
    g = find_head(mesh.vertices, mesh.faces)
    assert not g.confident() or _near(mesh, g.vertex, row["head"]), g.how


def test_stegosaurus_head_beats_its_back_plates(load_shared):
    mesh, row = load_shared("q_stegosaurus")
    g = find_head(mesh.vertices, mesh.faces)
    assert g.confident(), g.how
    assert _near(mesh, g.vertex, row["head"])
