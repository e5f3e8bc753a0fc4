"""Endpoint detectors: manual errors and values, auto extremities on the dev meshes."""
from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest

from conftest import CLOSED, icosphere
from skelframe.artifacts import Mesh
from skelframe.errors import ConfigError, StageError
from skelframe_plugins.endpoints.auto import AutoEndpoints
from skelframe_plugins.lib.persistence import max_persistence
from skelframe_plugins.endpoints.manual import ManualEndpoints
from skelframe_plugins.lib.extrema import is_strict_max, is_strict_min
from skelframe_plugins.fields.harmonic import HarmonicField


def test_manual_values_are_dijkstra_distances(fox):
    ep = ManualEndpoints(vertices=[46, 86, 131]).run(fox, 148)
    g = nx.Graph()
    for a, b in fox.edges:
        g.add_edge(int(a), int(b), weight=float(np.linalg.norm(fox.vertices[a] - fox.vertices[b])))
    want = [nx.dijkstra_path_length(g, 148, v) for v in (46, 86, 131)]
    np.testing.assert_allclose(ep.values, want, rtol=1e-12)
    assert ep.vertices.tolist() == [46, 86, 131] and ep.head == 148 and ep.method == "manual"


@pytest.mark.parametrize("vertices, match", [
    ([], "no vertex"),
    ([5, 100000], "out of range"),
    ([-1], "out of range"),
    ([5, 148], "head"),
    ([5, 7, 5], "twice"),
])
def test_manual_errors(fox, vertices, match):
    with pytest.raises(StageError, match=match):
        ManualEndpoints(vertices=vertices).run(fox, 148)


def test_manual_unreachable_endpoint():
    v, f = icosphere(1)
    mesh = Mesh(np.vstack([v, v + 5.0]), np.vstack([f, f + len(v)]))
    with pytest.raises(StageError, match="another connected component"):
        ManualEndpoints(vertices=[3, len(v) + 2]).run(mesh, 0)


def test_manual_bad_config_and_round_trip():
    with pytest.raises(ConfigError):
        ManualEndpoints(vertices="1,2").validate()
    with pytest.raises(ConfigError):
        ManualEndpoints(vertices=[1.5]).validate()
    s = ManualEndpoints(vertices=[3, 4])
    assert ManualEndpoints(**s.get_params()).get_params() == {"vertices": [3, 4]}
    assert ManualEndpoints().get_params() == {"vertices": ()}


def test_max_persistence_two_bumps():
    v, f = icosphere(3)
    mesh = Mesh(v, f)
    p1, p2 = np.array([1.0, 0, 0]), np.array([-1.0, 0, 0])
    val = (np.exp(-4 * np.sum((v - p1) ** 2, 1)) + 0.5 * np.exp(-4 * np.sum((v - p2) ** 2, 1)))
    maxs, pers, elder, saddle = max_persistence(mesh.adjacency, val)
    assert len(maxs) == 2 and np.isinf(pers[0]) and np.isfinite(pers[1])
    assert maxs[0] == np.argmax(val) and elder[1] == maxs[0]
    assert 0.3 < pers[1] < 0.5                     # bump height above the saddle ring
    assert val[saddle[1]] < val[maxs[1]]


def _persistence_by_sweep(adjacency, values):
    """Reference: the textbook sweep, vertex by vertex from the top, elder rule at each join."""
    import scipy.sparse as sp

    A = sp.csr_matrix(adjacency)
    n = len(values)
    order = sorted(range(n), key=lambda v: (values[v], v), reverse=True)
    rank = {v: i for i, v in enumerate(reversed(order))}
    comp, top, out = {}, {}, {}

    def find(x):
        while comp[x] != x:
            x = comp[x]
        return x

    for v in order:
        roots = {find(u) for u in A.indices[A.indptr[v]:A.indptr[v + 1]] if u in comp}
        comp[v] = v
        if not roots:
            top[v] = v                                   # a new maximum is born
            continue
        oldest = max(roots, key=lambda r: rank[top[r]])
        for r in roots - {oldest}:
            # the younger ones die here, into the oldest of all that meet
            out[top[r]] = (values[top[r]] - values[v], v, top[oldest])
            comp[r] = oldest
        comp[v] = oldest
    for r in {find(v) for v in comp}:
        out[top[r]] = (np.inf, -1, -1)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_max_persistence_matches_a_vertex_sweep(seed):
    rng = np.random.default_rng(seed)
    v, f = icosphere(2)
    mesh = Mesh(v, f)
    val = np.round(rng.normal(size=len(v)), 1 if seed % 2 else 8)   # odd seeds: many ties
    want = _persistence_by_sweep(mesh.adjacency, val)
    maxs, pers, elder, saddle = max_persistence(mesh.adjacency, val)
    assert sorted(maxs.tolist()) == sorted(want)
    for m, p, s, e in zip(maxs.tolist(), pers.tolist(), saddle.tolist(), elder.tolist()):
        assert (p, s, e) == want[m]
    assert np.all(np.diff(pers) <= 0)


def test_auto_on_fox_is_plausible(fox):
    ep = AutoEndpoints().run(fox, 148)
    assert 5 <= len(ep.vertices) <= 8               # 4 feet + tail, maybe ears / snout
    lo, hi = fox.bbox
    height = (fox.vertices[ep.vertices, 1] - lo[1]) / (hi[1] - lo[1])
    assert np.sum(height < 0.05) == 4               # the four feet touch the ground
    json.dumps(ep.info, allow_nan=False)
    assert AutoEndpoints(**AutoEndpoints().get_params()).get_params() == AutoEndpoints().get_params()


@pytest.mark.parametrize("name", CLOSED)
def test_auto_endpoints_are_leaves_of_the_harmonic_field(load_work, name):
    mesh, head, _ = load_work(name)
    ep = AutoEndpoints().run(mesh, head)
    assert len(ep.vertices) >= 2
    fld = HarmonicField().run(mesh, ep)
    assert is_strict_max(mesh.adjacency, fld.values, ep.vertices, rank=fld.rank).all()
    assert is_strict_min(mesh.adjacency, fld.values, [ep.head], rank=fld.rank).all()
    assert np.all(ep.values > 0)
    json.dumps(ep.info, allow_nan=False)


@pytest.mark.parametrize("bad", [{"persistence": -0.1}, {"persistence": 1.5}, {"persistence": "x"},
                                 {"verify": "yes"}])
def test_auto_bad_params(bad):
    with pytest.raises(ConfigError):
        AutoEndpoints(**bad).validate()


@pytest.mark.parametrize("field", [{"solver": "superlu-mmd"}, {"laplacian": "cotangent"}])
def test_auto_endpoints_are_checked_with_the_configured_field(fox, field):
    # the check solves with the field stage's own parameters, so the field stage reuses it
    from skelframe.pipeline import Pipeline

    res = Pipeline({"field": {"name": "harmonic", **field}, "template": {"name": "none"}}).run(fox, 148)
    info = res.field.info
    assert info["solve_reused"] is True
    assert all(info[k] == v for k, v in field.items())
    assert is_strict_max(fox.adjacency, res.field.values, res.endpoints.vertices, rank=res.field.rank).all()
