"""Endpoint detector ``auto``: the extremities are the persistent maxima of the distance from the head.

Method, and why:

0. The head click is moved onto the body's mirror plane, to the nearest vertex there
   (``head_on_plane``, :func:`skelframe_plugins.lib.head_finder.head_on_mirror_plane`): a
   click beside the face's midline makes the field asymmetric, the paired limbs unlike and
   the template lost, and the skeleton should not depend on where on the head one clicked.
   Before that, with ``head_to_tip``, the click is moved to the tip of the protrusion it lies
   on when that could be a head (unpaired, on the plane, thick), so every click on one head
   gives one vertex. ``info["head"]`` records the vertex given and the one used.
1. ``d`` = Dijkstra surface distance from the head (the paper's Dirichlet values, section 2.2):
   limbs, tail, ears stick out, so their tips are local maxima of ``d``.
2. Topological persistence of those maxima, from the merge tree of the superlevel sets of
   ``d`` (elder rule: a union-find over a maximum spanning tree, which scipy builds in C, of
   the small graph of steepest-ascent basins, one per maximum, see :func:`skelframe_plugins.lib.persistence.max_persistence`).
   A maximum's persistence is the height of
   its bump above the saddle where it meets an older one: the length of the protrusion it
   tips. Keeping maxima whose persistence exceeds ``persistence * mesh.scale`` drops the
   bumps of a hoof or a paw and keeps the limbs; each dropped maximum is *clustered* into the
   elder maximum it merges with (the tip of the same limb), recorded in ``info``.
3. Verification against the field that will be solved with them: the Laplace problem is
   solved with the candidates (with the Laplacian, solver and ordering of the run's field
   stage when it has those parameters, as ``harmonic`` does; the defaults otherwise), and a
   candidate that is not a
   strict local maximum of it (two tips on one limb, or a tip whose distance is lower than
   the field around it) is dropped, lowest persistence first, and the field solved again,
   until every endpoint is one. So every returned endpoint is a leaf of the contour graph by
   construction, not by luck (docs/field-and-endpoints.md). The Laplacian and the final
   solution are kept in the run's context (:class:`skelframe.context.RunContext`), so the
   field stage that follows reuses them.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from skelframe import hookimpl
from skelframe.artifacts import Endpoints
from skelframe.errors import StageError
from skelframe.context import RunContext
from skelframe.stages import EndpointDetector

from skelframe_plugins.lib.extrema import is_strict_max
from skelframe_plugins.lib.extrema_repair import remove_free_extrema
from skelframe_plugins.lib.laplacian import (DEFAULT_FIELD, LAPLACIANS, ORDERINGS, SOLVERS, DirichletFactor,
                                             check_reachable, factor_order, laplacian, remember_solution)
from skelframe_plugins.lib.geodesic import check_vertex, surface_distance
from skelframe_plugins.lib.head_finder import head_on_mirror_plane
from skelframe_plugins.lib.persistence import persistent_maxima

__all__ = ["AutoEndpoints", "SHORT_LIMBS"]

#: what the check does with a candidate that is no maximum of the field: ``drop`` it, or
#: ``keep`` it by raising its Dirichlet value once (:func:`_verify_candidates`)
SHORT_LIMBS = ("drop", "keep")


class AutoEndpoints(EndpointDetector):
    """Extremities = persistent maxima of the surface distance from the head, checked against the harmonic field."""

    name = "auto"

    def __init__(self, persistence: float = 0.04, verify: bool = True, head_on_plane: bool = True,
                 head_to_tip: bool = True, short_limbs: str = "drop"):
        self.persistence = persistence
        self.short_limbs = short_limbs
        self.head_to_tip = head_to_tip
        self.verify = verify
        self.head_on_plane = head_on_plane

    def validate(self):
        self._check(isinstance(self.persistence, (int, float)) and not isinstance(self.persistence, bool)
                    and 0 <= self.persistence < 1, "persistence",
                    "a number in [0, 1) (fraction of the mesh's largest bounding-box side)")
        self._check(isinstance(self.verify, bool), "verify", "true or false")
        self._check(isinstance(self.head_on_plane, bool), "head_on_plane", "true or false")
        self._check(isinstance(self.head_to_tip, bool), "head_to_tip", "true or false")
        self._check(isinstance(self.short_limbs, str) and self.short_limbs in SHORT_LIMBS, "short_limbs",
                    " or ".join(f'"{x}"' for x in SHORT_LIMBS))

    def run(self, mesh, head, context=None):
        self.validate()
        context = RunContext.ensure(context)
        head = check_vertex(mesh, head, "head vertex")
        moved = None
        if self.head_on_plane:
            # the same skeleton wherever the head is clicked: a click beside the face's mirror
            # plane would make the field, hence the limbs, asymmetric (lib.head_finder)
            try:
                head, moved = head_on_mirror_plane(mesh.vertices, mesh.faces, mesh.edge_graph, head,
                                                   to_tip=self.head_to_tip)
            except ValueError as exc:          # no faces or no area: nothing to mirror
                moved = {"given": int(head), "used": int(head), "moved": 0.0, "why": str(exc)}
        d = surface_distance(mesh, head)
        reach = np.isfinite(d)
        # other components can hold no extremity of this skeleton: give them a value below
        # every reachable one so they merge into nothing and yield no maximum we keep
        dd = np.where(reach, d, -1.0)
        thr = float(self.persistence) * mesh.scale
        kept, kp, clusters, dropped, base = persistent_maxima(mesh.adjacency, dd, thr, saddles=True)
        ok = reach[kept] & (kept != head)
        kept, kp, base = kept[ok], kp[ok], base[ok]
        if len(kept) == 0:
            raise StageError("auto endpoints: no extremity found (the distance from the head has "
                             "no maximum away from it); give endpoints.vertices with endpoints.name = \"manual\"")
        rejected, raised = [], []
        values = d[kept]
        if self.verify:
            kept, kp, values = _verify_candidates(mesh, head, d, kept, kp,
                                                  base if self.short_limbs == "keep" else None, rejected, raised,
                                                  _solve_params(context.stage("field")), context.store(mesh))
        # stable output order: by vertex id
        o = np.argsort(kept)
        kept, kp, values = kept[o], kp[o], values[o]
        info = {
            "threshold": thr,
            "persistence_fraction": float(self.persistence),
            "persistence": {str(int(v)): _num(p) for v, p in zip(kept, kp)},
            "clusters": {str(int(m)): int(e) for m, e in sorted(clusters.items())
                         if reach[m] and dropped[m] > 0},
            "dropped_persistence": {str(int(m)): _num(dropped[m]) for m in sorted(clusters)
                                    if reach[m] and dropped[m] > 0},
            "rejected": rejected,
            "raised": raised,
            "unreachable_vertices": int(np.count_nonzero(~reach)),
        }
        if moved is not None:
            info["head"] = moved
        return Endpoints(head, kept, values, method=self.name, info=info)


def _solve_params(field_stage) -> SimpleNamespace:
    """The Laplace solve to check the candidates with: the ``laplacian``, ``solver`` and
    ``ordering`` parameters of the run's field stage where it has them (valid values only),
    the library's defaults otherwise (another field, or a detector run on its own)."""
    params = field_stage.get_params() if field_stage is not None else {}
    choices = {"laplacian": LAPLACIANS, "solver": SOLVERS, "ordering": ORDERINGS}
    return SimpleNamespace(**{k: params[k] if params.get(k) in allowed else getattr(DEFAULT_FIELD, k)
                              for k, allowed in choices.items()})


def _verify_candidates(mesh, head, d, kept, kp, base, rejected, raised, field, store):
    """Make every candidate a strict maximum of the harmonic field solved with them.

    With ``base`` (``short_limbs = "keep"``), a candidate that is not one is first given a
    higher Dirichlet value, once: a short limb
    halfway along a long body (a T. rex's arm, a horse's tail) ends nearer to the head than
    the field that the longer limbs pull up around its base, so with its distance as its value
    it is no maximum. Its value becomes the field at the base of its protrusion (the saddle
    where its persistence was measured) plus the protrusion's length (that persistence), so
    the field climbs along the limb by the limb's length, as the distance does: with ``b``
    the field's response to a unit value at the tip, ``g = (u0[base] + p) / (1 - b[base])``
    (one back-substitution). A candidate still not a maximum after that (or any, without
    ``base``) is dropped, least persistent first, and the rest solved again, until every
    endpoint is one.

    The Laplacian is factored once for all candidates; dropping one frees its vertex through
    :meth:`DirichletFactor.solve_freed` (no new factorisation), and the final raw solution is
    kept in ``store`` (the run's store of ``mesh``) so the field stage that follows does not
    solve it again. ``field``: the solve's ``laplacian``, ``solver`` and ``ordering``.

    Returns
    -------
    kept, kp, values : (k,) arrays
        The endpoints, their persistence and their Dirichlet values.
    """
    check_reachable(mesh.adjacency, np.concatenate([[head], kept]).astype(np.int64), mesh.components)
    L = laplacian(mesh, field.laplacian, store)
    fixed = np.concatenate([[head], kept]).astype(np.int64)
    vals = np.concatenate([[0.0], d[kept]])
    fac = DirichletFactor(L, fixed, field.solver,
                          factor_order(mesh, field.laplacian, field.solver, field.ordering, store))
    freed: list[int] = []
    tried: set[int] = set()
    while True:
        raw = fac.solve_freed(vals, freed)
        alive = np.array([i for i in range(1, len(fixed)) if i not in freed], dtype=np.int64)
        cons = fixed[np.concatenate([[0], alive])]
        f, rank, _ = remove_free_extrema(mesh.adjacency, raw, cons)
        bad = alive[~is_strict_max(mesh.adjacency, f, fixed[alive], rank=rank)]
        if len(bad) == 0:
            break
        fresh = [] if base is None else [int(i) for i in bad if int(i) not in tried and base[i - 1] >= 0
                                         and np.isfinite(kp[i - 1])]
        if fresh:
            new = vals.copy()
            for i in fresh:
                tried.add(i)
                unit = np.zeros(len(fixed))
                unit[i] = 1.0
                b = fac.solve_freed(unit, freed)
                s = int(base[i - 1])
                if b[s] < 1.0:
                    u0 = raw[s] - vals[i] * b[s]
                    g = (u0 + float(kp[i - 1])) / (1.0 - b[s])
                    if g > vals[i]:
                        raised.append({"vertex": int(fixed[i]), "distance": _num(vals[i]), "value": _num(g),
                                       "reason": "below the field around its base: raised to the field "
                                                 "there plus the protrusion's length"})
                        new[i] = g
            if not np.array_equal(new, vals):
                vals = new
                continue
        # drop the least persistent failure only: removing one tip of a limb
        # usually turns its twin back into a maximum
        i = int(bad[-1])
        rejected.append({"vertex": int(fixed[i]), "persistence": _num(kp[i - 1]),
                         "reason": "not a strict maximum of the harmonic field"})
        raised[:] = [r for r in raised if r["vertex"] != int(fixed[i])]
        freed.append(i)
        if len(freed) == len(kept):
            raise StageError("auto endpoints: no candidate is a maximum of the harmonic field")
    keep = alive - 1
    remember_solution(store, field.laplacian, field.solver, fixed[np.concatenate([[0], alive])],
                      vals[np.concatenate([[0], alive])], raw, field.ordering)
    return kept[keep], kp[keep], vals[alive]


def _num(x) -> float | None:
    """JSON-safe float: ``None`` for the infinite persistence of the highest maximum."""
    x = float(x)
    return x if np.isfinite(x) else None


@hookimpl
def register_endpoint_detectors(register):
    register(AutoEndpoints)
