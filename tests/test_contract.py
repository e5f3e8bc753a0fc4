"""One contract for every registered stage, built-in or not (scikit-learn's
``parametrize_with_checks`` idea): output types and shapes, determinism, the params round
trip, validation of nonsense parameters, and a clear error on bad input."""
import numpy as np
import networkx as nx
import pytest

from skelframe.artifacts import ContourGraph, Endpoints, Mesh, ScalarField, Skeleton
from skelframe.errors import ConfigError, SkelframeError
from skelframe.pipeline import Pipeline
from skelframe.registry import get_registry

REG = get_registry()
STAGES = [(kind, name) for kind in REG.kinds() for name in REG.names(kind)]


@pytest.fixture(scope="module")
def fox_artifacts(fox):
    return Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}}).run(fox, head=148)


@pytest.fixture(scope="module")
def octopus_artifacts():
    from _meshes import octopus

    v, f, head = octopus()
    return Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}}).run(Mesh(v, f), head=head)


@pytest.fixture
def artifacts(request, fox_artifacts, octopus_artifacts):
    """The fox's run, or for a template that does not apply to a quadruped (its ``match``
    scores 0 there), the synthetic octopus's."""
    kind, name = request.node.callspec.params["kind"], request.node.callspec.params["name"]
    if kind == "template":
        a = fox_artifacts
        if REG.create(kind, name).match(a.mesh, a.field, a.graph, a.raw_skeleton)[0] <= 0:
            return octopus_artifacts
    return fox_artifacts


def _same(a, b):
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    if isinstance(a, Mesh):
        return _same(a.vertices, b.vertices) and _same(a.faces, b.faces)
    if isinstance(a, Endpoints):
        return a.head == b.head and _same(a.vertices, b.vertices) and _same(a.values, b.values)
    if isinstance(a, ScalarField):
        return _same(a.values, b.values)
    if isinstance(a, ContourGraph):
        ga, gb = a.graph, b.graph
        return (sorted(ga.nodes(data="vertex")) == sorted(gb.nodes(data="vertex"))
                and sorted((u, v) for u, v in ga.edges()) == sorted((u, v) for u, v in gb.edges())
                and a.head_node == b.head_node)
    if isinstance(a, Skeleton):
        return (_same(a.joints, b.joints) and _same(a.parents, b.parents) and a.names == b.names
                and a.labels == b.labels)
    if isinstance(a, tuple):
        return all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _run(stage, kind, art, tmp_path=None):
    if kind == "repair":
        return stage.run(art.mesh)
    if kind == "endpoints":
        if stage.name == "manual":
            stage = type(stage)(**{**stage.get_params(), "vertices": [int(v) for v in art.endpoints.vertices]})
        return stage.run(art.mesh, art.endpoints.head)
    if kind == "field":
        return stage.run(art.mesh, art.endpoints)
    if kind == "graph":
        return stage.run(art.mesh, art.field, art.endpoints)
    if kind == "embedder":
        return stage.run(art.mesh, art.field, art.graph)
    if kind == "template":
        return stage.run(art.mesh, art.field, art.graph, art.raw_skeleton)
    if kind == "exporter":
        path = tmp_path / stage.filename
        stage.write(art, path)
        return path.read_bytes()
    raise AssertionError(kind)


def _check_type(kind, out, art):
    if kind == "repair":
        mesh, report = out
        assert isinstance(mesh, Mesh) and isinstance(report, dict)
        assert mesh.vertices.dtype == np.float64 and mesh.faces.dtype == np.int64
    elif kind == "endpoints":
        assert isinstance(out, Endpoints)
        assert out.vertices.shape == out.values.shape and out.head == art.endpoints.head
        assert np.all((0 <= out.vertices) & (out.vertices < art.mesh.n_vertices))
    elif kind == "field":
        assert isinstance(out, ScalarField) and out.values.shape == (art.mesh.n_vertices,)
        assert np.all(np.isfinite(out.values))
    elif kind == "graph":
        assert isinstance(out, ContourGraph) and isinstance(out.graph, nx.MultiGraph)
        assert out.head_node in out.graph
        for _, d in out.graph.nodes(data=True):
            assert {"f", "vertex", "kind"} <= set(d)
    elif kind in ("embedder", "template"):
        assert isinstance(out, Skeleton) and out.n_joints >= 2
        assert np.all(np.isfinite(out.joints))
    elif kind == "exporter":
        assert isinstance(out, bytes) and len(out) > 0


@pytest.mark.parametrize("kind, name", STAGES, ids=[f"{k}:{n}" for k, n in STAGES])
def test_stage_contract(kind, name, artifacts, tmp_path):
    stage = REG.create(kind, name)
    # params round trip
    params = stage.get_params()
    again = REG.create(kind, name, params)
    assert again.get_params() == params
    assert set(params) == set(type(stage).param_names())
    # output type and shapes; determinism, bit for bit
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    out1 = _run(stage, kind, artifacts, tmp_path / "a")
    out2 = _run(again, kind, artifacts, tmp_path / "b")
    _check_type(kind, out1, artifacts)
    if not (kind == "exporter" and name == "png"):   # PNG metadata may carry a timestamp
        assert _same(out1, out2), f"{kind} {name} is not deterministic"


@pytest.mark.parametrize("kind, name", STAGES, ids=[f"{k}:{n}" for k, n in STAGES])
def test_stage_rejects_nonsense_parameters(kind, name):
    cls = REG.info(kind, name).cls
    for p in cls.param_names():
        with pytest.raises(ConfigError):
            REG.create(kind, name, {p: object()})


def _bad_input(kind, art):
    m = art.mesh
    if kind == "repair":
        return (Mesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=np.int64)),)
    if kind == "endpoints":
        return (m, m.n_vertices + 5)
    if kind == "field":
        return (m, Endpoints(0, [m.n_vertices + 3], [1.0]))
    if kind == "graph":
        return (m, ScalarField(np.zeros(3)), art.endpoints)
    if kind == "embedder":
        return (m, art.field, ContourGraph(nx.MultiGraph()))
    if kind == "template":
        return (m, art.field, ContourGraph(nx.MultiGraph()), Skeleton(np.zeros((1, 3)), [-1]))
    return None


@pytest.mark.parametrize("kind, name", [s for s in STAGES if s[0] != "exporter"],
                         ids=[f"{k}:{n}" for k, n in STAGES if k != "exporter"])
def test_stage_bad_input_is_a_clear_error(kind, name, artifacts):
    stage = REG.create(kind, name)
    args = _bad_input(kind, artifacts)
    if kind == "endpoints" and name == "manual":
        stage = type(stage)(vertices=[1, 2])
    with pytest.raises(SkelframeError):
        stage.write(*args) if kind == "exporter" else stage.run(*args)
