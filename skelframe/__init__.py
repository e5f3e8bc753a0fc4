"""skelframe: animation skeletons from triangle meshes, as a plugin framework.

The core (this package) holds the artifacts, the hook specifications, the stage registry,
the pipeline, config and mesh I/O, and the command line. The stages themselves live in
plugins, the built-in ones included.
"""
__version__ = "0.2.0"

from .artifacts import ContourGraph, Endpoints, Mesh, Rig, ScalarField, Skeleton  # noqa: E402
from .errors import ConfigError, MeshError, SkelframeError, StageError  # noqa: E402
from .hookspecs import hookimpl  # noqa: E402

__all__ = [
    "Mesh", "Endpoints", "ScalarField", "ContourGraph", "Skeleton", "Rig",
    "SkelframeError", "MeshError", "ConfigError", "StageError", "hookimpl",
    "load_mesh", "Pipeline", "get_registry", "__version__",
]


def __getattr__(name):  # lazy, so "import skelframe" stays cheap
    if name == "load_mesh":
        from .meshio import load_mesh
        return load_mesh
    if name == "Pipeline":
        from .pipeline import Pipeline
        return Pipeline
    if name == "get_registry":
        from .registry import get_registry
        return get_registry
    raise AttributeError(name)
