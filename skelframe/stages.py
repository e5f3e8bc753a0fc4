"""Base classes of the stage kinds.

A stage follows scikit-learn's conventions: explicit keyword parameters stored unchanged in
``__init__``, checked in :meth:`Stage.validate` (called before any work starts, so a bad
parameter fails fast), and :meth:`Stage.get_params` returns them for the round trip
``type(s)(**s.get_params())``. The class attribute ``name`` is what configs select; the
first line of the class docstring is the description ``skelframe plugins`` prints.

A stage method that does work (``run``, ``match``, ``prepare``) may take a keyword argument
``context``: the pipeline then passes it the run's :class:`~skelframe.context.RunContext`,
where stages share derived data (a factored Laplacian, a graph analysis) for one run. Called
on its own, such a stage gets ``context=None`` and makes a private one.
"""
from __future__ import annotations

import inspect
from typing import Any, ClassVar

from .errors import ConfigError

__all__ = [
    "Stage", "HeadFinder", "RepairStage", "EndpointDetector", "FieldSolver", "GraphBuilder",
    "Embedder", "Template", "Skinner", "Exporter", "KINDS",
]


class Stage:
    """Base class of every stage."""

    kind: ClassVar[str] = ""
    name: ClassVar[str] = ""

    @classmethod
    def param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [p.name for p in sig.parameters.values()
                if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]

    @classmethod
    def param_defaults(cls) -> dict[str, Any]:
        """Parameters and their defaults, in signature order."""
        sig = inspect.signature(cls.__init__)
        return {n: sig.parameters[n].default for n in cls.param_names()}

    @classmethod
    def example_params(cls) -> dict[str, Any]:
        """Parameters to build this stage with for the contract checks (:mod:`skelframe.testing`).

        Returns
        -------
        dict
            Keyword arguments of ``cls(**params)``; by default ``{}``, the defaults. Override
            it when the defaults cannot run on their own (the ``manual`` endpoints need vertex
            ids): the checks build the stage from these values.
        """
        return {}

    @classmethod
    def example_inputs(cls):
        """What the contract checks (:mod:`skelframe.testing`) run this stage on.

        Returns
        -------
        skelframe.pipeline.RunResult or (Mesh, int) or None
            A run's artifacts (:func:`skelframe.testing.make_inputs`), a mesh and its head
            vertex, or by default ``None``: a small run on the shipped fox (a template whose
            ``match`` scores 0 there is checked on a synthetic biped, then on a synthetic
            octopus).
        """
        return None

    @classmethod
    def description(cls) -> str:
        """First line of the class docstring."""
        doc = inspect.getdoc(cls) or ""
        return doc.strip().splitlines()[0] if doc.strip() else ""

    def get_params(self) -> dict[str, Any]:
        """The parameters this stage was built with (JSON-serialisable values)."""
        return {n: getattr(self, n) for n in self.param_names()}

    def validate(self) -> None:
        """Raise :class:`~skelframe.errors.ConfigError` on a bad parameter value."""

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    # helpers for validate()
    def _check(self, ok: bool, param: str, expected: str) -> None:
        if not ok:
            raise ConfigError(
                f"{self.kind}.{param} must be {expected}, got {getattr(self, param)!r}")


class HeadFinder(Stage):
    """Finds the head vertex and the file's up axis from the shape.

    ``run(mesh, head=None) -> Head``. With ``head`` None it chooses the head vertex (for
    ``--head auto``) and says how sure it is (``Head.confident``); with a vertex id it keeps
    that head and finds only the up axis (for the exporters' ``source_up_axis = "auto"``).
    The pipeline runs it on the input mesh only when one of those two is asked for.
    """

    kind = "head"

    def run(self, mesh, head=None):  # pragma: no cover - interface
        raise NotImplementedError


class RepairStage(Stage):
    """Turns an input mesh into one the method can use.

    ``run(mesh) -> (Mesh, dict)``: the mesh to compute on, and a report of what was done.
    ``suits(report) -> float`` says how well the stage fits a mesh, for ``repair = "auto"``.
    """

    kind = "repair"

    def run(self, mesh):  # pragma: no cover - interface
        raise NotImplementedError

    def suits(self, report: dict) -> float:
        """How well this repair fits a mesh with this :func:`~skelframe.topology.mesh_report`,
        for ``repair = "auto"``: 0 when it is not for such a mesh; the registered repair with
        the highest positive score runs (ties: by name). By default 0: only run when named.
        A closed connected manifold with nothing to clean is never repaired."""
        return 0.0


class EndpointDetector(Stage):
    """Finds the Dirichlet constraints.

    ``run(mesh, head) -> Endpoints``; ``head`` is a vertex id.
    """

    kind = "endpoints"
    #: True for a detector whose ``vertices`` parameter takes the extremities a user names
    #: (``--endpoints 12;40;97`` on the command line, the fixed endpoints of ``compare``)
    takes_vertices: ClassVar[bool] = False

    def run(self, mesh, head):  # pragma: no cover - interface
        raise NotImplementedError

    def for_mesh(self, source, work) -> "EndpointDetector":
        """This detector for ``work``, a repaired proxy of the input mesh ``source``; by
        default ``self``. A detector whose parameters name vertices of the input (``manual``)
        returns a copy with the nearest vertices of the proxy."""
        return self

    def check_mesh(self, mesh) -> None:
        """Raise a one-line :class:`~skelframe.errors.SkelframeError` if the parameters cannot
        apply to ``mesh`` (a vertex id out of range); the pipeline calls it before any work.
        By default nothing."""


class FieldSolver(Stage):
    """Computes a scalar field. ``run(mesh, endpoints) -> ScalarField``."""

    kind = "field"

    def run(self, mesh, endpoints):  # pragma: no cover - interface
        raise NotImplementedError

    def prepare(self, mesh, context=None) -> None:
        """Start work that depends on ``mesh`` alone, in the background; by default nothing.

        The pipeline calls this before the endpoints are detected, so that a solver can
        overlap its set-up (``harmonic`` builds its Laplacian in a thread, into the run
        context's store of ``mesh``) with the detector's work. It must return at once and
        must not change any result.
        """

    def release(self, mesh) -> None:
        """Drop what :meth:`prepare` started for ``mesh`` outside the run context; by default
        nothing. The pipeline calls it when a repair replaced ``mesh`` by another (and drops
        the context's store of ``mesh`` itself)."""


class GraphBuilder(Stage):
    """Builds and filters the contour graph. ``run(mesh, field, endpoints) -> ContourGraph``."""

    kind = "graph"

    def run(self, mesh, field, endpoints):  # pragma: no cover - interface
        raise NotImplementedError


class Embedder(Stage):
    """Embeds a contour graph as a skeleton.

    ``run(mesh, field, graph) -> Skeleton``.
    """

    kind = "embedder"

    def run(self, mesh, field, graph):  # pragma: no cover - interface
        raise NotImplementedError


class Template(Stage):
    """Turns the raw embedding into a named anatomical skeleton.

    ``run(mesh, field, graph, skeleton) -> Skeleton``. ``match(mesh, field, graph, skeleton)``
    returns ``(score, evidence)`` for ``--template auto``: the template with the highest
    positive score is chosen, and every template's evidence is recorded. ``match`` is asked
    of the same configured instance that then runs, so it decides with the parameters the
    run uses.
    """

    kind = "template"

    def match(self, mesh, field, graph, skeleton) -> tuple[float, dict]:
        return 0.0, {}

    def run(self, mesh, field, graph, skeleton):  # pragma: no cover - interface
        raise NotImplementedError


class Skinner(Stage):
    """Binds the input mesh to the final skeleton with skin weights.

    ``run(mesh, skeleton) -> Rig``: ``mesh`` is the *input* mesh (the one exporters bind,
    ``RunResult.mesh``, even when the skeleton was computed on a repaired proxy), ``skeleton``
    the final skeleton, in the same coordinates. The :class:`~skelframe.artifacts.Rig` holds
    both and ``weights``, an ``(n, j)`` ``scipy.sparse.csr_matrix``: one row per vertex, one
    column per joint, rows summing to 1, no vertex without weight. A joint whose entry of
    ``skeleton.info["deforms"]`` (a list of ``j`` booleans, when there is one) is false gets
    no weight.
    """

    kind = "skinning"

    def run(self, mesh, skeleton):  # pragma: no cover - interface
        raise NotImplementedError


class Exporter(Stage):
    """Writes a run's result to a file.

    ``write(result, path)``: ``result`` is a :class:`skelframe.pipeline.RunResult`, ``path``
    the file to write (the caller makes the write atomic). ``filename`` is the default file
    name in the output folder; ``default`` says whether ``skelframe run`` writes it when
    ``--export`` is not given.
    """

    kind = "exporter"
    filename: ClassVar[str] = ""
    default: ClassVar[bool] = False

    def write(self, result, path):  # pragma: no cover - interface
        raise NotImplementedError


KINDS: dict[str, type[Stage]] = {
    "head": HeadFinder,
    "repair": RepairStage,
    "endpoints": EndpointDetector,
    "field": FieldSolver,
    "graph": GraphBuilder,
    "embedder": Embedder,
    "template": Template,
    "skinning": Skinner,
    "exporter": Exporter,
}

#: the hook that registers each kind
HOOKS: dict[str, str] = {
    "head": "register_head_finders",
    "repair": "register_repair_stages",
    "endpoints": "register_endpoint_detectors",
    "field": "register_field_solvers",
    "graph": "register_graph_builders",
    "embedder": "register_embedders",
    "template": "register_templates",
    "skinning": "register_skinning_stages",
    "exporter": "register_exporters",
}
