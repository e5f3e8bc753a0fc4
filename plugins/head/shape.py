"""Head finder ``shape``: the head and the up axis from the body's geometry alone.

The head is the thickest unpaired extremity on the body's mirror plane
(:func:`skelframe_plugins.lib.head_finder.find_head`: extremities of the average geodesic
distance, the bilateral symmetry plane, a blob at the end of a neck or a snout, with a
confidence). The up axis is the one along which the body stands on the most separate feet
(:func:`skelframe_plugins.lib.ground.up_axis_from_ground`). Neither looks at which way the
file's axes point, so a model that arrives on its side gets the same head.
docs/head-auto.md has the method, why, and how often it is right.
"""
from __future__ import annotations

import numpy as np

from skelframe import hookimpl
from skelframe.artifacts import Head, Mesh
from skelframe.errors import SkelframeError
from skelframe.stages import HeadFinder

from skelframe_plugins.lib.ground import up_axis_from_ground
from skelframe_plugins.lib.head_finder import MIN_CONFIDENCE, find_head

__all__ = ["ShapeHeadFinder"]


class ShapeHeadFinder(HeadFinder):
    """The head: the thickest unpaired extremity on the mirror plane; up: where the feet stand."""

    name = "shape"

    def __init__(self, min_confidence: float = MIN_CONFIDENCE, n_samples: int = 3000, seed: int = 0):
        self.min_confidence = min_confidence
        self.n_samples = n_samples
        self.seed = seed

    def validate(self) -> None:
        self._check(isinstance(self.min_confidence, (int, float)) and not isinstance(self.min_confidence, bool)
                    and 0 <= self.min_confidence <= 1, "min_confidence", "a number in [0, 1]")
        self._check(isinstance(self.n_samples, int) and not isinstance(self.n_samples, bool)
                    and self.n_samples >= 100, "n_samples", "an integer >= 100")
        self._check(isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0,
                    "seed", "a non-negative integer")

    def run(self, mesh, head=None):
        """The head (found when ``head`` is None, else ``head`` kept) and the up axis.

        Parameters
        ----------
        mesh : Mesh
            The input mesh, any number of parts.
        head : int, optional
            A given head vertex.

        Returns
        -------
        Head

        Raises
        ------
        SkelframeError
            A mesh without faces or area, or a given head out of range.
        """
        if not isinstance(mesh, Mesh) or mesh.n_faces == 0:
            raise SkelframeError(f"head {self.name}: the mesh has no faces")
        V, F = mesh.vertices, mesh.faces
        if head is not None:
            if isinstance(head, bool) or not isinstance(head, (int, np.integer)) or not 0 <= int(head) < mesh.n_vertices:
                raise SkelframeError(f"head {self.name}: head vertex {head!r} is out of range "
                                     f"(the mesh has {mesh.n_vertices} vertices)")
            up = self._up(V, F, V[int(head)])
            return Head(vertex=int(head), found=False, confidence=1.0, confident=True, up_axis=up.axis,
                        method=self.name, reason=f"head given; up +{up.axis}: {up.how}",
                        info={"ground": up.record()})
        try:
            g = find_head(V, F, n_samples=int(self.n_samples), seed=int(self.seed))
        except ValueError as exc:
            raise SkelframeError(f"head {self.name}: {exc}") from None
        up = self._up(V, F, g.point)
        confident = g.confidence >= float(self.min_confidence)
        if confident:
            reason = f"{g.how}; file up +{up.axis}: {up.how}"
        else:
            why = "; ".join(g.doubts) if g.doubts else (
                f"the best extremity's margin over the runner-up is {g.confidence:.2f}")
            reason = (f"the head is not clear from the shape ({why}; confidence {g.confidence:.2f}, "
                      f"below head.min_confidence {float(self.min_confidence):g}; best guess vertex {g.vertex})")
        search = g.record()
        for key in ("method", "vertex", "confidence"):
            search.pop(key, None)
        return Head(vertex=g.vertex, found=True, confidence=g.confidence, confident=confident,
                    up_axis=up.axis, method=self.name, reason=reason,
                    info={"search": search, "ground": up.record()})

    def _up(self, V, F, head_point):
        try:
            return up_axis_from_ground(V, F, head_point, n_samples=2 * int(self.n_samples), seed=int(self.seed))
        except ValueError as exc:
            raise SkelframeError(f"head {self.name}: {exc}") from None


@hookimpl
def register_head_finders(register):
    register(ShapeHeadFinder)
