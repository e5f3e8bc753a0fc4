"""Which coordinate axis of a file is up, from where the body would touch the floor.

Array in, answer out: ``up_axis_from_ground(vertices, faces)`` returns an :class:`UpAxis`.

Files come Y-up (glTF, most game and DCC exports) or Z-up (scans, CAD, Blender's own
frame); nothing in a PLY or an OBJ says which. The rule asks the body itself: **a character
stands on its feet**. Put the floor under the model with a candidate axis as up, and look at
the surface that lies within a thin slab above it. Standing the right way up, that slab
holds several separate contacts, one per foot or hoof (two for a biped, four for a
quadruped, one ring of arm tips for an octopus); laid on its side, its back or its face, it
holds one broad patch of flank or back, or a lone nose, ear or tail tip. The axis with
the most separate contacts is up; on a tie, the one with the larger contact area (soles and
hooves are flat, a tip is not).

The slab (:data:`CONTACT_SLAB`, 2 % of the model's size) is a sole's thickness on a
character drawn to scale; two contacts are one when they are closer than
:data:`CONTACT_GAP` (3 %), less than the gap between a biped's feet; a contact counts when
it holds at least :data:`MIN_CONTACT_SHARE` of the largest one's samples (so a stray
sample of a toe is not a foot). They were set from those proportions, not searched;
docs/head-auto.md reports how often the rule is right on the development meshes.

Only the positive Y and Z axes are candidates: they are the two conventions files use,
and the two the exporters convert between (:mod:`skelframe_plugins.lib.axes`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from skelframe_plugins.lib.head_finder import mesh_arrays, surface_samples

__all__ = ["UpAxis", "up_axis_from_ground", "CANDIDATES", "CONTACT_SLAB", "CONTACT_GAP",
           "MIN_CONTACT_SHARE"]

#: the candidate up axes, in the order ties are broken
CANDIDATES = ("Y", "Z")
#: thickness of the floor slab, as a fraction of the model's largest bounding-box side
CONTACT_SLAB = 0.02
#: contacts closer than this (fraction of the model's size) are one contact
CONTACT_GAP = 0.03
#: a contact counts when it has at least this share of the largest contact's samples
MIN_CONTACT_SHARE = 0.1


@dataclass(frozen=True)
class UpAxis:
    """The up axis of a file, and the evidence.

    Parameters
    ----------
    axis : str
        ``"Y"`` or ``"Z"``.
    contacts : dict
        Per candidate axis: ``{"contacts": int, "area": float}``, the number of separate
        floor contacts and the share of the surface samples in the floor slab.
    how : str
        One sentence saying why.
    """

    axis: str
    contacts: dict
    how: str

    def record(self) -> dict:
        """JSON-ready: ``axis``, ``how`` and the evidence per candidate."""
        return {"axis": self.axis, "how": self.how, "candidates": self.contacts}


def floor_contacts(points: np.ndarray, up: np.ndarray, scale: float) -> tuple[int, float]:
    """Separate contacts, and the share of ``points`` touching the floor, with ``up`` up.

    Parameters
    ----------
    points : (n, 3) float
        Surface samples, uniform by area.
    up : (3,) float
        Unit up direction; the floor is at the lowest sample along it.
    scale : float
        The model's size (largest bounding-box side).

    Returns
    -------
    contacts : int
        Clusters of floor-slab samples (single linkage at ``CONTACT_GAP * scale``) with at
        least ``MIN_CONTACT_SHARE`` of the largest cluster's samples.
    area : float
        Share of the samples in the floor slab.
    """
    h = points @ np.asarray(up, dtype=np.float64)
    touch = np.flatnonzero(h - h.min() < CONTACT_SLAB * scale)
    Q = points[touch]
    pairs = cKDTree(Q).query_pairs(CONTACT_GAP * scale, output_type="ndarray")
    A = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])) if len(pairs) else
                      (np.zeros(0), (np.zeros(0, int), np.zeros(0, int))), shape=(len(Q), len(Q)))
    _, label = connected_components(A, directed=False)
    sizes = np.bincount(label)
    contacts = int((sizes >= max(1.0, MIN_CONTACT_SHARE * sizes.max())).sum())
    return contacts, len(touch) / len(points)


def up_axis_from_ground(vertices, faces, head=None, *, n_samples: int = 6000, seed: int = 0) -> UpAxis:
    """The file's up axis, ``"Y"`` or ``"Z"``: the one the body stands on most feet along.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    head : (3,) float, optional
        A point on the head; it breaks a tie in the number of contacts.
    n_samples : int
        Surface samples, uniform by area (the cost depends on this, not on ``n``).
    seed : int
        Seed of the sampling (the answer is deterministic for a seed).

    Returns
    -------
    UpAxis

    Raises
    ------
    ValueError
        Wrong shapes, no faces or no area.
    """
    V, F = mesh_arrays(vertices, faces)
    P, _ = surface_samples(V, F, int(n_samples), int(seed))
    scale = float(np.max(V.max(axis=0) - V.min(axis=0)))
    found = {}
    for axis in CANDIDATES:
        up = np.eye(3)["XYZ".index(axis)]
        n, area = floor_contacts(P, up, scale)
        found[axis] = {"contacts": n, "area": round(float(area), 6)}
        if head is not None:
            h = P @ up
            lift = (float(np.asarray(head, dtype=np.float64) @ up) - h.min()) / max(float(np.ptp(h)), 1e-300)
            found[axis]["head_height"] = round(float(lift), 6)
    # most separate contacts; then the head higher (when given), then the larger contact
    # area; then the order of CANDIDATES
    tie = "head_height" if head is not None else "area"
    best = max(CANDIDATES, key=lambda a: (found[a]["contacts"], found[a][tie], found[a]["area"],
                                          -CANDIDATES.index(a)))
    other = next(a for a in CANDIDATES if a != best)
    b, o = found[best], found[other]
    if b["contacts"] > o["contacts"]:
        why = f"{b['contacts']} separate floor contacts with +{best} up, {o['contacts']} with +{other} up"
    elif tie == "head_height":
        why = (f"{b['contacts']} floor contact(s) either way; the head stands higher with +{best} up "
               f"({b['head_height']:.2f} of the height against {o['head_height']:.2f})")
    else:
        why = (f"{b['contacts']} floor contact(s) either way; more of the surface on the floor with "
               f"+{best} up ({b['area']:.3f} against {o['area']:.3f})")
    return UpAxis(axis=best, contacts=found, how=why)
