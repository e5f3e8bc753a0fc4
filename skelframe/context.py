"""The run context: what the stages of one run share, owned by that run.

Several stages need the same expensive derived data: the field stage and the automatic
endpoint check both factor the mesh's Laplacian; the embedder and every template's
``match`` and ``run`` analyse the same contour graph; the pipeline asks for the mesh report
twice. That data lives on a :class:`RunContext`, created by :meth:`Pipeline.run
<skelframe.pipeline.Pipeline.run>` for one run, handed to every stage that takes a
``context`` keyword, and closed when the run ends. Nothing is remembered in module globals,
so two pipelines in one process, or two threads, never see each other's data, and a second
run of the same mesh starts cold (what ``skelframe compare`` times).

The model is trimesh's ``mesh.cache`` and potpourri3d's solver objects (the owner of the
data holds what is derived from it), except that here the *run* owns it: a mesh or a graph
is an input, and stays a small immutable value.

Examples
--------
A stage that shares a costly result keys it by the object it is derived from::

    def run(self, mesh, endpoints, context=None):
        context = RunContext.ensure(context)
        store = context.store(mesh)               # a dict for this mesh, in this run
        L = store.get("my-laplacian")
        if L is None:
            L = store["my-laplacian"] = build(mesh)
"""
from __future__ import annotations

import threading
import weakref
from typing import Any

__all__ = ["RunContext"]


class RunContext:
    """Derived data of the objects one run works on (meshes, fields, graphs), and the run's stages.

    Parameters
    ----------
    stages : dict, optional
        The run's configured stages by kind (``"field"`` -> the field stage ...), for a stage
        that must act like the one that comes after it (the automatic endpoint check solves
        the field the pipeline will solve, with its parameters). Read with :meth:`stage`.

    Notes
    -----
    Data is kept per *owner* object, in a :class:`weakref.WeakKeyDictionary` of this
    context: what is derived from a mesh goes away with the mesh or with the context,
    whichever goes first, and a recycled ``id()`` can never find another object's data.
    :meth:`store` and :meth:`forget` are thread-safe (the background Laplacian build of
    the harmonic field fills a store from another thread).
    """

    def __init__(self, stages: dict | None = None):
        self._stages = dict(stages or {})
        self._data: "weakref.WeakKeyDictionary[Any, dict]" = weakref.WeakKeyDictionary()
        self._lock = threading.Lock()
        self.closed = False

    @classmethod
    def ensure(cls, context: "RunContext | None") -> "RunContext":
        """``context`` itself, or a new private one for a stage called on its own."""
        return context if context is not None else cls()

    def store(self, owner) -> dict:
        """The dict of data derived from ``owner`` in this run (created empty on first use).

        Parameters
        ----------
        owner : object
            A hashable, weak-referenceable object (``Mesh``, ``ScalarField``,
            ``ContourGraph``: compared by identity).
        """
        with self._lock:
            d = self._data.get(owner)
            if d is None:
                d = self._data[owner] = {}
            return d

    def forget(self, owner) -> None:
        """Drop everything derived from ``owner`` (the pipeline calls it when a repair replaced
        the input mesh, so that a background build started on it is let go)."""
        with self._lock:
            self._data.pop(owner, None)

    def stage(self, kind: str):
        """The run's configured stage of ``kind``, or None (not given, or ``auto`` / ``none``)."""
        s = self._stages.get(kind)
        return None if isinstance(s, str) else s

    def close(self) -> None:
        """Drop all data; the context can still be used afterwards, empty."""
        with self._lock:
            self._data = weakref.WeakKeyDictionary()
        self.closed = True

    def __enter__(self) -> "RunContext":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"RunContext({len(self._data)} owners)"
