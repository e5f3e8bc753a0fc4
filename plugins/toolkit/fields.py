"""Helpers for field stages: one check of the mesh and endpoints, the extremum report of ``info``,
and a parameter test.
"""
from __future__ import annotations

import math

import numpy as np

from skelframe.errors import StageError
from skelframe_plugins.lib.extrema import free_extrema, local_extrema
from skelframe_plugins.lib.geodesic import check_vertex

__all__ = ["check_field_input", "extrema_info", "is_positive_number"]


def is_positive_number(x, lo: float = 0.0, hi: float = math.inf) -> bool:
    """True for a finite real ``lo < x <= hi`` that is not a bool (``True`` is not a number here).

    Parameters
    ----------
    x : object
        The value to test (a stage parameter); any type.
    lo : float, optional
        Exclusive lower bound.
    hi : float, optional
        Inclusive upper bound.

    Returns
    -------
    bool
        Whether ``x`` is a Python ``int`` or ``float`` (``numpy.float64`` counts, numpy
        integers do not), finite and in ``(lo, hi]``. Never raises.
    """
    return (isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            and lo < x <= hi)


def check_field_input(mesh, endpoints, field: str) -> tuple[int, np.ndarray]:
    """Check the mesh and the endpoints before any solve; one-line StageError otherwise.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
        The mesh to solve on, ``vertices (n, 3) float64``, ``faces (m, 3) int64``.
    endpoints : skelframe.artifacts.Endpoints
        The head and the extremities, ``vertices (k,) int64``.
    field : str
        Name of the calling field, for the message.

    Returns
    -------
    head : int
        The head's vertex id.
    extremities : (k,) int64
        Distinct extremity ids, the head removed, sorted (a stable order for the solves).

    Raises
    ------
    StageError
        No faces; a head or extremity id out of range; the mesh is not one connected piece
        (a distance from the head is infinite on the other pieces).
    """
    from scipy.sparse.csgraph import connected_components

    if mesh.n_faces == 0:
        raise StageError(f"field {field}: the mesh has no faces")
    head = check_vertex(mesh, endpoints.head, "head vertex")
    for v in endpoints.vertices:
        check_vertex(mesh, v, "extremity vertex")
    ncomp, labels = connected_components(mesh.adjacency, directed=False)
    if ncomp > 1:
        # isolated (unreferenced) vertices are pieces too: they have no distance from the head
        outside = int(np.count_nonzero(labels != labels[head]))
        raise StageError(f"field {field}: the mesh has {ncomp} connected pieces ({outside} vertices "
                         "not reachable from the head); run a repair stage (clean or wrap) first")
    ext = np.unique(np.asarray(endpoints.vertices, dtype=np.int64))
    return head, ext[ext != head]


def extrema_info(mesh, values: np.ndarray, constrained) -> dict:
    """Local extrema of a field on the mesh edge graph (ties broken by vertex id), for ``info``.

    Parameters
    ----------
    mesh : skelframe.artifacts.Mesh
        The mesh the field lives on (its edge graph, ``Mesh.adjacency``).
    values : (n,) float64
        The field, one value per vertex.
    constrained : (k,) int
        The head first, then the extremities: the extrema a skeleton wants.

    Returns
    -------
    dict
        ``minima``, ``maxima``: all strict local extrema; ``free_minima``, ``free_maxima``:
        those that are not constrained vertices (what the filtering has to remove);
        ``head_is_min``: whether the head is the global minimum. Plain ints and bools.

    Raises
    ------
    IndexError
        ``constrained`` is empty.
    """
    mins, maxs = local_extrema(mesh.adjacency, values)
    fmin, fmax = free_extrema(mesh.adjacency, values, constrained)
    head = int(np.asarray(constrained).reshape(-1)[0])
    order0 = int(np.lexsort((np.arange(len(values)), values))[0])
    return {"minima": int(len(mins)), "maxima": int(len(maxs)),
            "free_minima": int(len(fmin)), "free_maxima": int(len(fmax)),
            "head_is_min": order0 == head}
