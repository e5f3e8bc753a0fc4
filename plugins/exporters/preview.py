"""Exporter ``png``: ``preview.png``, the skeleton drawn over the mesh from several sides.

Drawn by :func:`skelframe.tools.render.render_skeleton` with Pillow and a numpy z-buffer: writing
it never imports matplotlib (a fraction of a second even in a fresh process).
"""
from __future__ import annotations

from skelframe import hookimpl
from skelframe.stages import Exporter

VIEWS = ("front", "side", "top")


class PreviewExporter(Exporter):
    """preview.png: the skeleton over the shaded mesh, front and side (off-screen, Pillow)."""

    name = "png"
    filename = "preview.png"
    default = True

    def __init__(self, views: tuple | list | str = ("front", "side"), show_names: bool = False,
                 width: int = 1600, height: int = 900):
        self.views = views
        self.show_names = show_names
        self.width = width
        self.height = height

    def _views(self) -> list:
        v = self.views
        if isinstance(v, str):
            return [s.strip() for s in v.split(",")]
        return list(v) if isinstance(v, (list, tuple)) else []

    def validate(self):
        v = self._views()
        self._check(bool(v) and len(v) <= 3 and all(isinstance(s, str) and s in VIEWS for s in v)
                    and len(set(v)) == len(v), "views",
                    "1 to 3 distinct views among front, side, top (a list or 'front,side')")
        self._check(isinstance(self.show_names, bool), "show_names", "true or false")
        for p in ("width", "height"):
            x = getattr(self, p)
            self._check(isinstance(x, int) and not isinstance(x, bool) and 200 <= x <= 4000,
                        p, "an integer number of pixels, 200-4000")

    def write(self, result, path):
        from skelframe.tools.render import render_skeleton

        self.validate()
        sk = result.skeleton
        render_skeleton(result.mesh, sk, path, views=self._views(), show_names=self.show_names,
                        size=(self.width, self.height),
                        title=f"{sk.n_joints} joints, template {sk.template}")


@hookimpl
def register_exporters(register):
    register(PreviewExporter)
