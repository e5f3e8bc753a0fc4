"""The alternative fields of section 1.2: geodesic [LV99], geodesic-integral [HSKK01], poisson [DKG05]."""
import json

import numpy as np
import pytest

from conftest import icosphere
from skelframe.artifacts import Endpoints, Mesh
from skelframe.errors import ConfigError, StageError
from skelframe.registry import get_registry
from skelframe_plugins.fields.geodesic import GeodesicField
from skelframe_plugins.lib.geodesic import geodesic_distance
from skelframe_plugins.fields.geodesic_integral import (
    GeodesicIntegralField, farthest_point_sources, geodesic_integral, vertex_areas)
from skelframe_plugins.fields.poisson import PoissonField

REG = get_registry()
NAMES = ["geodesic", "geodesic-integral", "poisson"]
FOX_HEAD = 148
FOX_EXTREMITIES = [46, 86, 131, 204, 243]   # endpoints_auto on the fox (4 feet and the tail)


@pytest.fixture(scope="module")
def sphere():
    v, f = icosphere(3)
    return Mesh(v, f)


def _fox_endpoints():
    return Endpoints(FOX_HEAD, FOX_EXTREMITIES, [1.0] * len(FOX_EXTREMITIES))


def _sphere_endpoints(mesh):
    # the head at vertex 0, sinks at the antipode and on the equator
    p = mesh.vertices
    antipode = int(np.argmin(p @ p[0]))
    equator = int(np.argmin(np.abs(p @ p[0]) + 1e-3 * np.arange(len(p))))
    return Endpoints(0, [antipode, equator], [np.pi, np.pi / 2])


@pytest.mark.parametrize("method, tol", [("heat", 0.02), ("fmm", 0.02), ("dijkstra", 0.08)])
def test_geodesic_matches_great_circle_distance(sphere, method, tol):
    p = sphere.vertices
    exact = np.arccos(np.clip(p @ p[0], -1.0, 1.0))
    d = GeodesicField(method=method).run(sphere, _sphere_endpoints(sphere)).values
    err = np.abs(d - exact).max() / np.pi           # relative to the largest distance
    assert err < tol, f"{method}: max error {err:.3f} of pi"
    assert d[0] == 0.0


@pytest.mark.parametrize("name", ["geodesic", "poisson"])
def test_head_is_the_global_minimum(name, fox, sphere):
    for mesh, ep in ((fox, _fox_endpoints()), (sphere, _sphere_endpoints(sphere))):
        f = REG.create("field", name).run(mesh, ep)
        assert f.order[0] == ep.head
        assert f.info["extrema"]["head_is_min"] is True


def test_poisson_extremities_are_maxima_and_nothing_else_is_on_fox(fox):
    f = PoissonField().run(fox, _fox_endpoints())
    ex = f.info["extrema"]
    assert ex["free_minima"] == 0 and ex["free_maxima"] == 0
    assert ex["maxima"] == len(FOX_EXTREMITIES) and ex["minima"] == 1
    assert f.values.min() == 0.0 and f.values.max() == 1.0


def test_geodesic_integral_is_centred_and_normalised(fox):
    f = GeodesicIntegralField(sources=16).run(fox, _fox_endpoints())
    mu = f.values
    assert mu.min() == 0.0 and mu.max() == 1.0
    # minimum at the body's centre: far from the head, near the area centroid
    centre = f.info["centre_vertex"]
    centroid = (vertex_areas(fox)[:, None] * fox.vertices).sum(0) / vertex_areas(fox).sum()
    assert np.linalg.norm(fox.vertices[centre] - centroid) < 0.25 * fox.scale
    assert mu[FOX_HEAD] > 0.5
    assert len(f.info["sources"]) == 16 and f.info["sources"][0] == FOX_HEAD
    assert abs(sum(f.info["weights"]) - 1.0) < 1e-12


def test_geodesic_integral_converges_to_the_exact_integral(fox):
    # every vertex a source, weighted by its own area: the exact (discrete) integral
    n = fox.n_vertices
    D = np.stack([geodesic_distance(fox, s) for s in range(n)])
    A = vertex_areas(fox)
    exact = A @ D
    exact = (exact - exact.min()) / (exact.max() - exact.min())
    src, Dk = farthest_point_sources(fox, FOX_HEAD, 64)
    mu, _ = geodesic_integral(fox, src, Dk)
    assert len(set(src.tolist())) == 64                    # no source picked twice
    assert np.abs(mu - exact).max() < 0.03
    assert np.abs(mu - exact).mean() < 0.005


@pytest.mark.parametrize("name", NAMES)
def test_deterministic_and_info_is_plain_json(name, fox):
    a = REG.create("field", name).run(fox, _fox_endpoints())
    b = REG.create("field", name).run(fox, _fox_endpoints())
    assert a.values.dtype == np.float64 and a.values.shape == (fox.n_vertices,)
    assert a.values.tobytes() == b.values.tobytes()
    assert a.name == name and a.params == REG.create("field", name).get_params()
    json.dumps(a.info, allow_nan=False)
    ex = a.info["extrema"]
    assert {"minima", "maxima", "free_minima", "free_maxima"} <= set(ex)
    assert all(isinstance(ex[k], int) and ex[k] >= 0 for k in ("minima", "maxima"))
    assert ex["minima"] >= 1 and ex["maxima"] >= 1
    assert "method" in a.info and "total" in a.info["time"]


def test_geodesic_methods_all_deterministic(fox):
    for method in ("heat", "fmm", "dijkstra"):
        a = GeodesicField(method=method).run(fox, _fox_endpoints()).values
        b = GeodesicField(method=method).run(fox, _fox_endpoints()).values
        assert np.array_equal(a, b)


BAD = {
    "geodesic": [{"method": "exact"}, {"method": 1}, {"t_coef": 0}, {"t_coef": -1.0},
                 {"t_coef": float("nan")}, {"t_coef": True}, {"t_coef": "1"}],
    "geodesic-integral": [{"sources": 0}, {"sources": 1}, {"sources": 2.5}, {"sources": True},
                          {"sources": 10 ** 6}, {"method": "fmm"}, {"t_coef": float("inf")}],
    "poisson": [{"laplacian": "uniform"}, {"laplacian": None}],
}


@pytest.mark.parametrize("name", NAMES)
def test_nonsense_parameters_are_config_errors(name):
    cls = REG.info("field", name).cls
    for p in cls.param_names():
        with pytest.raises(ConfigError):
            REG.create("field", name, {p: object()})
    for params in BAD[name]:
        with pytest.raises(ConfigError):
            REG.create("field", name, params)


@pytest.mark.parametrize("name", NAMES)
def test_bad_input_is_one_line_stage_error(name, fox, sphere):
    stage = REG.create("field", name)
    n = fox.n_vertices
    cases = [
        (fox, Endpoints(n + 3, [1], [1.0]), "out of range"),
        (fox, Endpoints(-1, [1], [1.0]), "out of range"),
        (fox, Endpoints(FOX_HEAD, [n], [1.0]), "out of range"),
        (Mesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=np.int64)), Endpoints(0, [1], [1.0]),
         "no faces"),
    ]
    # two spheres: the second one is not reachable from the head
    v, f = sphere.vertices, sphere.faces
    two = Mesh(np.concatenate([v, v + 3.0]), np.concatenate([f, f + len(v)]))
    cases.append((two, Endpoints(0, [5], [1.0]), "connected pieces"))
    for mesh, ep, words in cases:
        with pytest.raises(StageError) as err:
            stage.run(mesh, ep)
        msg = str(err.value)
        assert words in msg and "\n" not in msg


def test_poisson_needs_a_sink(fox):
    with pytest.raises(StageError, match="extremity"):
        PoissonField().run(fox, Endpoints(FOX_HEAD, [FOX_HEAD], [0.0]))


@pytest.mark.parametrize("name", NAMES)
def test_the_pipeline_builds_a_skeleton_with_each_field(name, fox):
    from skelframe.pipeline import Pipeline

    res = Pipeline({"field": {"name": name}, "template": {"name": "none"},
                    "export": {"formats": ["json"]}}).run(fox, head=FOX_HEAD)
    assert res.field.name == name
    assert res.graph.head_node in res.graph.graph
    assert res.skeleton.n_joints >= 2
