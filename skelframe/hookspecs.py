"""Hook specifications: one hook per stage kind, callback style.

A plugin module implements any of these with ``@skelframe.hookimpl`` and calls
``register(StageClass)`` once per stage it provides. The built-in stages in ``plugins/``
use exactly this path, through the entry-point group ``skelframe``.
"""
import pluggy

hookspec = pluggy.HookspecMarker("skelframe")
hookimpl = pluggy.HookimplMarker("skelframe")


@hookspec
def register_head_finders(register):
    """Register head finders (:class:`skelframe.stages.HeadFinder`)."""


@hookspec
def register_repair_stages(register):
    """Register mesh repair stages (:class:`skelframe.stages.RepairStage`)."""


@hookspec
def register_endpoint_detectors(register):
    """Register endpoint detectors (:class:`skelframe.stages.EndpointDetector`)."""


@hookspec
def register_field_solvers(register):
    """Register scalar-field solvers (:class:`skelframe.stages.FieldSolver`)."""


@hookspec
def register_graph_builders(register):
    """Register contour-graph builders (:class:`skelframe.stages.GraphBuilder`)."""


@hookspec
def register_embedders(register):
    """Register graph embedders (:class:`skelframe.stages.Embedder`)."""


@hookspec
def register_templates(register):
    """Register anatomy templates (:class:`skelframe.stages.Template`)."""


@hookspec
def register_skinning_stages(register):
    """Register skinning stages (:class:`skelframe.stages.Skinner`)."""


@hookspec
def register_exporters(register):
    """Register exporters (:class:`skelframe.stages.Exporter`)."""
