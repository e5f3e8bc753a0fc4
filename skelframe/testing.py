"""The stage contract, as checks a plugin's own test suite can run.

Every stage, built-in or a studio's, promises the same things (docs/plugins.md): its
parameters round-trip through ``get_params()``, it returns the artifact of its kind with the
documented shapes, the same input gives the same output bit for bit, nonsense parameters
are a :class:`~skelframe.errors.ConfigError`, and bad input is a
:class:`~skelframe.errors.SkelframeError` with one clear line. The checks are scikit-learn's
``parametrize_with_checks`` idea; in a plugin's tests::

    from skelframe.testing import parametrize_with_checks
    from my_studio_skelframe import BirdTemplate

    @parametrize_with_checks([BirdTemplate])
    def test_contract(stage, check):
        check(stage)

A stage is checked as built from :meth:`Stage.example_params() <skelframe.stages.Stage.example_params>`
(default: its defaults), on :meth:`Stage.example_inputs() <skelframe.stages.Stage.example_inputs>`
or, by default, on a small run of the shipped fox (a synthetic quadruped when skelframe is
installed without its ``examples/``). A template whose ``match`` scores 0 there is checked
on a synthetic biped in a T-pose instead, and one that scores 0 there too on a synthetic
octopus, a radial creature.

Each check raises :class:`AssertionError` naming the stage and the check. This module imports
pytest only inside :func:`parametrize_with_checks`.
"""
from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import math
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .artifacts import ContourGraph, Endpoints, Head, Mesh, Rig, ScalarField, Skeleton
from .errors import ConfigError, SkelframeError
from .stages import Stage

__all__ = [
    "check_stage", "stage_checks", "parametrize_with_checks",
    "check_params_round_trip", "check_output_types", "check_deterministic",
    "check_rejects_nonsense_parameters", "check_bad_input_is_a_clear_error",
    "make_inputs", "quadruped_inputs", "radial_inputs",
]

#: the part of a run the checks need: no template (the raw embedding is a template's input)
_INPUT_CONFIG = {"template": {"name": "none"}, "export": {"formats": ["json"]}}
#: what a contour graph node's ``kind`` may be (skelframe.artifacts.ContourGraph)
_NODE_KINDS = {"min", "max", "saddle", "virtual"}


# -- inputs ------------------------------------------------------------------------------
def make_inputs(mesh: Mesh, head: int):
    """The artifacts the checks run stages on: a run of the default pipeline, no template.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
    head : int
        Vertex id on the head.

    Returns
    -------
    skelframe.pipeline.RunResult
        ``work_mesh``, ``endpoints``, ``field``, ``graph``, ``raw_skeleton``: the input of
        each stage kind; the whole result is an exporter's input.
    """
    from .pipeline import Pipeline

    return Pipeline(_INPUT_CONFIG).run(mesh, head=head)


@functools.lru_cache(maxsize=None)
def quadruped_inputs():
    """The default inputs: the shipped fox (``examples/fox/fox.ply``, head 148), or a synthetic
    quadruped when the fox is not there (skelframe installed from a wheel).

    Computed once per process. Returns a :class:`skelframe.pipeline.RunResult`.
    """
    from . import _examples

    path = _examples.fox_path()
    if path is not None:
        from .meshio import load_mesh

        return make_inputs(load_mesh(path), _examples.FOX_HEAD)
    v, f, head = _examples.quadruped()
    return make_inputs(Mesh(v, f), head)


@functools.lru_cache(maxsize=None)
def biped_inputs():
    """A synthetic figure in a T-pose (a trunk, a head, two arms spread, two legs): the inputs of
    a template that does not apply to a quadruped but to a biped. Computed once per process; a
    RunResult."""
    from . import _examples

    v, f, head = _examples.biped()
    return make_inputs(Mesh(v, f), head)


@functools.lru_cache(maxsize=None)
def radial_inputs():
    """A synthetic octopus (eight tentacles around a head on top): the inputs of a template
    that does not apply to a quadruped. Computed once per process; a RunResult."""
    from . import _examples

    v, f, head = _examples.octopus()
    return make_inputs(Mesh(v, f), head)


def _as_inputs(inputs):
    """A RunResult from what a caller or a stage's ``example_inputs()`` gave."""
    from .pipeline import RunResult

    if isinstance(inputs, RunResult):
        return inputs
    if isinstance(inputs, tuple) and len(inputs) == 2 and isinstance(inputs[0], Mesh):
        return make_inputs(*inputs)
    raise TypeError("inputs must be a skelframe.pipeline.RunResult (see skelframe.testing.make_inputs) "
                    f"or a (Mesh, head) pair, got {type(inputs).__name__}")


def _inputs_for(stage: Stage, inputs):
    """``inputs`` if given, else the stage's ``example_inputs()``, else the defaults (for a
    template, the first of the quadruped, the biped and the octopus that its ``match`` scores
    above 0, the octopus when none)."""
    if inputs is None:
        inputs = stage.example_inputs()
    if inputs is not None:
        return _as_inputs(inputs)
    art = quadruped_inputs()
    if stage.kind == "template":
        for make in (biped_inputs, radial_inputs):
            score, _ = stage.match(art.work_mesh, art.field, art.graph, art.raw_skeleton)
            if score > 0:
                break
            art = make()
    return art


def _fresh(art):
    """The same inputs as new objects (the mesh, the graph), so that a second run cannot
    read what the first one left in a cache keyed by its input."""
    def copy_mesh(m):
        return Mesh(np.array(m.vertices), np.array(m.faces), path=m.path)

    mesh = copy_mesh(art.mesh)
    work = mesh if art.work_mesh is art.mesh else copy_mesh(art.work_mesh)
    graph = dataclasses.replace(art.graph, graph=art.graph.graph.copy())
    rig = art.rig
    if rig is not None:
        rig = dataclasses.replace(rig, mesh=mesh, weights=None if rig.weights is None else rig.weights.copy())
    return dataclasses.replace(art, mesh=mesh, work_mesh=work, graph=graph, rig=rig)


# -- building and running a stage --------------------------------------------------------
def _label(stage) -> str:
    """``kind:name`` of a stage class or instance, e.g. ``template:bird``."""
    cls = stage if isinstance(stage, type) else type(stage)
    return f"{cls.kind or '?'}:{cls.name or cls.__name__}"


_EMPTY = inspect.Parameter.empty          # the default of a parameter that has none


def _instance(stage) -> Stage:
    """The stage under test: an instance as given, or a class built from its example parameters."""
    if not isinstance(stage, type):
        return stage
    params = stage.example_params()
    _expect(isinstance(params, dict), f"example_params() must return a dict, got {type(params).__name__}")
    unknown = sorted(set(params) - set(stage.param_names()))
    _expect(not unknown, f"example_params() names unknown parameters: {', '.join(unknown)}")
    missing = [n for n, d in stage.param_defaults().items() if d is _EMPTY and n not in params]
    _expect(not missing, f"parameters without a default need a value in example_params(): {', '.join(missing)}")
    s = stage(**params)
    s.validate()
    return s


def _build_like_the_registry(cls: type, params: dict) -> Stage:
    """``cls(**params)`` validated, as :meth:`Registry.create` builds it from a config (a
    TypeError of the constructor is the registry's ConfigError there)."""
    try:
        s = cls(**params)
    except TypeError as exc:
        raise ConfigError(str(exc)) from None
    s.validate()
    return s


def _run(stage: Stage, art, outdir: Path):
    """The stage's output on the inputs ``art``; an exporter's is the bytes of its file."""
    kind, m = stage.kind, art.work_mesh
    if kind == "head":
        return stage.run(art.mesh)                    # find the head on the input mesh
    if kind == "repair":
        return stage.run(art.mesh)
    if kind == "endpoints":
        return stage.run(m, art.endpoints.head)
    if kind == "field":
        return stage.run(m, art.endpoints)
    if kind == "graph":
        return stage.run(m, art.field, art.endpoints)
    if kind == "embedder":
        return stage.run(m, art.field, art.graph)
    if kind == "template":
        return stage.run(m, art.field, art.graph, art.raw_skeleton)
    if kind == "skinning":
        return stage.run(art.mesh, art.skeleton)      # the input mesh, the final skeleton
    if kind == "exporter":
        _expect(bool(stage.filename), "an exporter needs a class attribute filename (its default file name)")
        path = outdir / stage.filename
        stage.write(art, path)
        return path.read_bytes()
    raise AssertionError(f"unknown stage kind {kind!r}")


def _expect(ok: bool, message: str) -> None:
    # not ``assert``: the checks must still check under ``python -O``
    if not ok:
        raise AssertionError(message)


def _check(func: Callable) -> Callable:
    """Make ``func(stage, inputs)`` a check: any failure is an AssertionError that names the
    stage and the check (an exception of the stage itself included, chained)."""
    @functools.wraps(func)
    def check(stage, *, inputs=None):
        where = f"{_label(stage)} failed {func.__name__}"
        try:
            func(stage, inputs)
        except AssertionError as exc:
            raise AssertionError(f"{where}: {exc}") from exc
        except Exception as exc:   # the stage broke: report it as this check's failure
            raise AssertionError(f"{where}: {type(exc).__name__}: {exc}") from exc
    return check


# -- comparing outputs bit for bit -------------------------------------------------------
def _difference(a, b, where: str = "output") -> str | None:
    """Where ``a`` and ``b`` differ (``None`` when identical): arrays bit for bit, artifacts
    field by field except ``info`` (evidence such as timings), graphs node and arc data in order."""
    if type(a) is not type(b):
        return f"{where}: {type(a).__name__} against {type(b).__name__}"
    if isinstance(a, np.ndarray):
        if a.dtype != b.dtype or a.shape != b.shape:
            return f"{where}: {a.dtype}{a.shape} against {b.dtype}{b.shape}"
        if a.dtype.kind == "O":
            return _difference(a.tolist(), b.tolist(), where)
        return None if a.tobytes() == b.tobytes() else f"{where}: the values differ"
    if _is_sparse(a):
        a, b = a.tocsr(), b.tocsr()
        if a.shape != b.shape:
            return f"{where}: shape {a.shape} against {b.shape}"
        return next((d for name in ("indptr", "indices", "data")
                     if (d := _difference(getattr(a, name), getattr(b, name), f"{where}.{name}"))), None)
    if isinstance(a, (Mesh, Head, Endpoints, ScalarField, ContourGraph, Skeleton, Rig)):
        for f in dataclasses.fields(a):
            if f.name != "info":
                d = _difference(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
                if d:
                    return d
        return None
    if _is_graph(a):
        nodes = _difference(list(a.nodes(data=True)), list(b.nodes(data=True)), f"{where} nodes")
        return nodes or _difference(list(_edges(a)), list(_edges(b)), f"{where} arcs")
    if isinstance(a, dict):
        if set(a) != set(b):
            return f"{where}: keys {sorted(map(str, a))} against {sorted(map(str, b))}"
        return next((d for k in a if (d := _difference(a[k], b[k], f"{where}[{k!r}]"))), None)
    if isinstance(a, (list, tuple)):
        if len(a) != len(b):
            return f"{where}: length {len(a)} against {len(b)}"
        return next((d for i, (x, y) in enumerate(zip(a, b)) if (d := _difference(x, y, f"{where}[{i}]"))), None)
    if isinstance(a, bytes):
        return None if _png_pixels(a) == _png_pixels(b) else f"{where}: the files differ"
    if isinstance(a, float) and math.isnan(a) and math.isnan(b):
        return None
    return None if a == b else f"{where}: {a!r} against {b!r}"


def _is_sparse(x) -> bool:
    import scipy.sparse as sp

    return sp.issparse(x)


def _is_graph(g) -> bool:
    return hasattr(g, "nodes") and hasattr(g, "edges") and hasattr(g, "is_multigraph")


def _edges(g):
    return g.edges(keys=True, data=True) if g.is_multigraph() else g.edges(data=True)


_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_pixels(data: bytes) -> bytes:
    """A PNG file without its ancillary chunks (metadata such as a time stamp), other files as
    they are: a picture is deterministic when its critical chunks are."""
    if not data.startswith(_PNG_MAGIC):
        return data
    out, i = [], len(_PNG_MAGIC)
    while i + 8 <= len(data):
        n = int.from_bytes(data[i:i + 4], "big")
        chunk = data[i:i + 12 + n]                 # length, type, data, CRC
        if chunk[4:5].isupper():                   # a critical chunk (IHDR, PLTE, IDAT, IEND)
            out.append(chunk)
        i += 12 + n
    return b"".join(out)


# -- the checks --------------------------------------------------------------------------
@_check
def check_params_round_trip(stage, inputs=None):
    """``get_params()`` returns every parameter, JSON-serialisable, and
    ``type(s)(**s.get_params())`` rebuilds a stage with the same parameters.

    Built from a class, the stage must also store its parameters unchanged: ``get_params()``
    gives the defaults updated with ``example_params()``.
    """
    s = _instance(stage)
    cls = type(s)
    params = s.get_params()
    _expect(isinstance(params, dict), f"get_params() must return a dict, got {type(params).__name__}")
    _expect(set(params) == set(cls.param_names()),
            f"get_params() gives {sorted(params)}, the constructor takes {sorted(cls.param_names())}")
    for name, value in params.items():
        _expect(hasattr(s, name) and _difference(getattr(s, name), value) is None,
                f"parameter {name!r} is not stored unchanged as attribute {name!r}")
    try:
        json.dumps(params)
    except (TypeError, ValueError) as exc:
        raise AssertionError(f"get_params() is not JSON-serialisable (a run records it): {exc}") from None
    if isinstance(stage, type):
        given = {**cls.param_defaults(), **cls.example_params()}
        d = _difference(params, given, "get_params()")
        _expect(d is None, f"the constructor changed its parameters: {d}")
    again = cls(**params)
    again.validate()
    d = _difference(again.get_params(), params, "get_params()")
    _expect(d is None, f"type(s)(**s.get_params()) is a different stage: {d}")


@_check
def check_output_types(stage, inputs=None):
    """The output is the artifact of the stage's kind, with the documented shapes and dtypes."""
    s = _instance(stage)
    art = _inputs_for(s, inputs)
    with tempfile.TemporaryDirectory(prefix="skelframe-check-") as tmp:
        out = _run(s, art, Path(tmp))
        if s.kind == "exporter":
            left = sorted(p.name for p in Path(tmp).iterdir())
            _expect(left == [s.filename], f"the output folder holds {left}, expected only "
                                          f"[{s.filename!r}] (write through skelframe.atomic.atomic_path)")
    _OUTPUT_CHECKS[s.kind](out, art)


def _repair_output(out, art):
    _expect(isinstance(out, tuple) and len(out) == 2, "run(mesh) must return (Mesh, report)")
    mesh, report = out
    _expect(isinstance(mesh, Mesh) and isinstance(report, dict), "run(mesh) must return (Mesh, dict)")
    _expect(mesh.n_faces > 0, "the repaired mesh has no faces")
    _expect(int(mesh.faces.max()) < mesh.n_vertices and int(mesh.faces.min()) >= 0,
            "the repaired mesh has face indices out of range")
    _expect(bool(np.all(np.isfinite(mesh.vertices))), "the repaired mesh has non-finite vertices")


def _endpoints_output(out, art):
    _expect(isinstance(out, Endpoints), f"run(mesh, head) must return Endpoints, got {type(out).__name__}")
    n = art.work_mesh.n_vertices
    _expect(out.head == art.endpoints.head, f"head {out.head} is not the head given ({art.endpoints.head})")
    _expect(len(out.vertices) >= 1, "no extremity found")
    _expect(bool(np.all((0 <= out.vertices) & (out.vertices < n))), f"an extremity id is not a vertex (n = {n})")
    _expect(out.head not in out.vertices, "the head is one of the extremities")
    _expect(bool(np.all(np.isfinite(out.values))), "the Dirichlet values are not all finite")


def _field_output(out, art):
    _expect(isinstance(out, ScalarField), f"run(mesh, endpoints) must return a ScalarField, got {type(out).__name__}")
    n = art.work_mesh.n_vertices
    _expect(out.values.shape == (n,), f"values have shape {out.values.shape}, expected ({n},)")
    _expect(bool(np.all(np.isfinite(out.values))), "the field is not finite everywhere")


def _graph_output(out, art):
    import networkx as nx

    _expect(isinstance(out, ContourGraph), f"run(...) must return a ContourGraph, got {type(out).__name__}")
    _expect(isinstance(out.graph, nx.MultiGraph), f"graph must be a networkx.MultiGraph, got {type(out.graph).__name__}")
    _expect(out.head_node in out.graph, f"head_node {out.head_node!r} is not a node of the graph")
    n = art.work_mesh.n_vertices
    for node, d in out.graph.nodes(data=True):
        _expect({"f", "vertex", "kind"} <= set(d), f"node {node!r} lacks f, vertex or kind: {sorted(d)}")
        _expect(0 <= d["vertex"] < n, f"node {node!r}: vertex {d['vertex']} is not a vertex (n = {n})")
        _expect(d["kind"] in _NODE_KINDS, f"node {node!r}: kind {d['kind']!r} is not one of {sorted(_NODE_KINDS)}")


def _skeleton_output(out, art):
    _expect(isinstance(out, Skeleton), f"run(...) must return a Skeleton, got {type(out).__name__}")
    _expect(out.n_joints >= 2, f"a skeleton of {out.n_joints} joint(s)")
    _expect(bool(np.all(np.isfinite(out.joints))), "joint positions are not all finite")
    _expect(int(np.count_nonzero(out.parents < 0)) == 1, "a skeleton has exactly one root (parent -1)")


def _head_output(out, art):
    _expect(isinstance(out, Head), f"run(mesh) must return a Head, got {type(out).__name__}")
    _expect(0 <= out.vertex < art.mesh.n_vertices,
            f"head vertex {out.vertex} is not a vertex (n = {art.mesh.n_vertices})")
    _expect(out.found, "run(mesh) without a head must say it found one (found=True)")
    _expect(bool(out.reason.strip()) and "\n" not in out.reason, "reason must be one line")
    json.dumps(out.record())      # JSON-serialisable, for skeleton.json


def _skinning_output(out, art):
    import scipy.sparse as sp

    _expect(isinstance(out, Rig), f"run(mesh, skeleton) must return a Rig, got {type(out).__name__}")
    _expect(out.mesh is art.mesh and out.skeleton is art.skeleton,
            "the Rig must hold the mesh and the skeleton it was given")
    w = out.weights
    n, j = art.mesh.n_vertices, art.skeleton.n_joints
    _expect(sp.issparse(w) and w.format == "csr", f"weights must be a scipy.sparse CSR matrix, got {type(w).__name__}")
    _expect(w.shape == (n, j), f"weights have shape {w.shape}, expected ({n}, {j})")
    _expect(w.dtype == np.float64, f"weights must be float64, got {w.dtype}")
    _expect(bool(np.all(np.isfinite(w.data))) and (w.nnz == 0 or float(w.data.min()) >= 0),
            "weights must be finite and non-negative")
    rows = np.asarray(w.sum(axis=1)).ravel()
    worst = float(rows[np.argmax(np.abs(rows - 1))]) if n else 1.0
    _expect(abs(worst - 1) < 1e-9, f"every vertex's weights must sum to 1 (one row sums to {worst!r})")


def _exporter_output(out, art):
    _expect(isinstance(out, bytes) and len(out) > 0, "write(result, path) wrote an empty file")


_OUTPUT_CHECKS = {
    "head": _head_output, "repair": _repair_output, "endpoints": _endpoints_output, "field": _field_output,
    "graph": _graph_output, "embedder": _skeleton_output, "template": _skeleton_output,
    "skinning": _skinning_output, "exporter": _exporter_output,
}


@_check
def check_deterministic(stage, inputs=None):
    """Two runs give the same output bit for bit: the stage, and one rebuilt from its
    ``get_params()``, each on its own copy of the inputs (a PNG's metadata chunks aside)."""
    first = _instance(stage)
    second = type(first)(**first.get_params())
    art = _inputs_for(first, inputs)
    with tempfile.TemporaryDirectory(prefix="skelframe-check-") as tmp:
        (Path(tmp) / "a").mkdir()
        (Path(tmp) / "b").mkdir()
        out1 = _run(first, art, Path(tmp) / "a")
        out2 = _run(second, _fresh(art), Path(tmp) / "b")
    d = _difference(out1, out2)
    _expect(d is None, f"two runs on the same input differ: {d}")


@_check
def check_rejects_nonsense_parameters(stage, inputs=None):
    """``validate()`` raises ConfigError when any one parameter is a nonsense value."""
    s = _instance(stage)
    for name in s.param_names():
        params = {**s.get_params(), name: object()}
        try:
            _build_like_the_registry(type(s), params)
        except ConfigError:
            continue
        except Exception as exc:
            raise AssertionError(f"{name}=object() raised {type(exc).__name__} ({exc}), "
                                 "not a ConfigError") from exc
        raise AssertionError(f"{name}=object() was accepted (validate() must raise ConfigError)")


@_check
def check_bad_input_is_a_clear_error(stage, inputs=None):
    """Input that cannot be used raises a SkelframeError whose message is one line."""
    s = _instance(stage)
    art = _inputs_for(s, inputs)
    for what, args in _bad_inputs(s.kind, art):
        try:
            s.run(*args)
        except SkelframeError as exc:
            msg = str(exc).strip()
            _expect(bool(msg) and "\n" not in msg, f"on {what}: the message is not one line: {str(exc)!r}")
            continue
        except Exception as exc:
            raise AssertionError(f"on {what}: raised {type(exc).__name__} ({exc}), not a "
                                 "SkelframeError with one clear line") from exc
        raise AssertionError(f"on {what}: no error")


def _bad_inputs(kind: str, art) -> list[tuple[str, tuple]]:
    """(description, run arguments) that a stage of ``kind`` cannot use."""
    m = art.work_mesh
    n = m.n_vertices
    empty_graph = ContourGraph(_empty_multigraph())
    if kind == "head":
        nm = art.mesh.n_vertices
        return [("a mesh without faces", (Mesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=np.int64)),)),
                (f"a given head {nm + 5} out of range", (art.mesh, nm + 5))]
    if kind == "repair":
        return [("a mesh without faces", (Mesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=np.int64)),))]
    if kind == "endpoints":
        return [(f"head {n + 5} out of range", (m, n + 5)), ("head -1", (m, -1))]
    if kind == "field":
        return [(f"an extremity {n + 3} out of range", (m, Endpoints(art.endpoints.head, [n + 3], [1.0]))),
                (f"head {n + 3} out of range", (m, Endpoints(n + 3, art.endpoints.vertices, art.endpoints.values)))]
    if kind == "graph":
        return [("a field of 3 values on a larger mesh", (m, ScalarField(np.zeros(3)), art.endpoints))]
    if kind == "embedder":
        return [("an empty contour graph", (m, art.field, empty_graph))]
    if kind == "template":
        return [("an empty contour graph and a one-joint skeleton",
                 (m, art.field, empty_graph, Skeleton(np.zeros((1, 3)), [-1])))]
    if kind == "skinning":
        sk = art.skeleton
        nan_joint = sk.joints.copy()
        nan_joint[-1] = np.nan
        nan_vertex = np.array(art.mesh.vertices)
        nan_vertex[0] = np.inf
        return [("a skeleton with a NaN joint", (art.mesh, Skeleton(nan_joint, sk.parents, sk.names))),
                ("a mesh with an infinite vertex", (Mesh(nan_vertex, art.mesh.faces), sk)),
                ("a deforms flag per joint of the wrong length",
                 (art.mesh, Skeleton(sk.joints, sk.parents, sk.names, info={"deforms": [True]})))]
    return []


def _empty_multigraph():
    import networkx as nx

    return nx.MultiGraph()


# -- running them ------------------------------------------------------------------------
_CHECKS = (check_params_round_trip, check_output_types, check_deterministic,
           check_rejects_nonsense_parameters, check_bad_input_is_a_clear_error)


def stage_checks(stage) -> list[Callable]:
    """The checks that apply to ``stage`` (a class or an instance), in order.

    Each is called ``check(stage, inputs=None)``. An exporter has no bad-input check: its
    input is a finished run.
    """
    _expect_stage(stage)
    return [c for c in _CHECKS if not (c is check_bad_input_is_a_clear_error and stage.kind == "exporter")]


def _expect_stage(stage) -> None:
    cls = stage if isinstance(stage, type) else type(stage)
    if not issubclass(cls, Stage):
        raise TypeError(f"{stage!r} is not a skelframe stage (a subclass of skelframe.stages.Stage)")


def check_stage(stage, *, inputs=None) -> None:
    """Run every check of the contract on one stage.

    Parameters
    ----------
    stage : Stage subclass or instance
        A class is built with ``cls(**cls.example_params())``.
    inputs : skelframe.pipeline.RunResult or (Mesh, int), optional
        The artifacts to run the stage on (see :func:`make_inputs`), or a mesh and its head
        vertex. Default: ``stage.example_inputs()``, else the fox (the octopus for a template
        that does not match the fox).

    Raises
    ------
    AssertionError
        At the first failed check, naming the stage and the check.
    """
    if inputs is not None:
        inputs = _as_inputs(inputs)          # a (mesh, head) pair: one pipeline run for all checks
    for check in stage_checks(stage):
        check(stage, inputs=inputs)


def parametrize_with_checks(stages) -> Any:
    """A ``pytest.mark.parametrize`` over every (stage, check) pair.

    Parameters
    ----------
    stages : iterable of Stage subclasses or instances

    Returns
    -------
    pytest.MarkDecorator
        Parametrizes the arguments ``stage, check``, with ids such as
        ``template:bird-check_deterministic``; the test calls ``check(stage)``.
    """
    import pytest

    pairs = [(s, c) for s in stages for c in stage_checks(s)]
    ids = [f"{_label(s)}-{c.__name__}" for s, c in pairs]
    return pytest.mark.parametrize("stage, check", pairs, ids=ids)
