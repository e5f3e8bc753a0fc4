"""Which extremities the final skeleton left out, and which stage did it.

Every endpoint (an extremity the detector found: a foot, a hand, a tail tip) should end as a
leaf of the final skeleton. The graph stage may prune one (it lists them in its info as
``pruned_endpoints``); a template may leave one out when no slot of it takes that limb. This
module finds the second kind by geometry alone, so that no limb disappears without
``skeleton.json`` saying so.

The rule: the embedder's skeleton has a leaf at every endpoint kept by the graph stage. Walk
from that leaf towards the root up to the first joint where the skeleton branches: that is
the limb, from its root to its tip. The final skeleton *keeps* the limb when one of its leaves
lies closer to the tip than to the limb's root, i.e. it reaches past the middle of the limb.
No length or threshold is involved, so the rule holds at any scale and level of detail.
"""
from __future__ import annotations

import numpy as np

from .artifacts import Endpoints, Skeleton

__all__ = ["dropped_limbs"]


def dropped_limbs(raw: Skeleton, final: Skeleton, endpoints: Endpoints, vertices: np.ndarray,
                  pruned=(), template: str = "") -> list[dict]:
    """The endpoints the final skeleton does not end at, each with the stage that dropped it.

    Parameters
    ----------
    raw : Skeleton
        The embedder's skeleton (a leaf at every endpoint the graph kept).
    final : Skeleton
        The skeleton after the template.
    endpoints : Endpoints
    vertices : (n, 3) float64
        The vertices the endpoints index (the mesh the skeleton was computed on).
    pruned : iterable of int
        Endpoint vertices the graph stage pruned (its ``pruned_endpoints``).
    template : str
        The template's name, for the record.

    Returns
    -------
    list of dict
        ``{"vertex", "stage", "reason"}``, by vertex id.
    """
    pruned = {int(v) for v in pruned}
    out = [{"vertex": v, "stage": "graph", "reason": "pruned as a light leaf of the contour graph (beta)"}
           for v in sorted(pruned)]
    if final is raw or len(endpoints.vertices) == 0 or raw.n_joints == 0:
        return out
    children = [[] for _ in range(raw.n_joints)]
    for j, p in enumerate(raw.parents):
        if p >= 0:
            children[int(p)].append(j)
    leaves = final.joints[final.leaves] if final.n_joints else np.zeros((0, 3))
    if final.n_joints and final.parents[0] == -1:
        # a skeleton rooted at the head end keeps that end too (its root is not a leaf)
        leaves = np.vstack([leaves, final.joints[:1]])
    for v in sorted(int(x) for x in endpoints.vertices):
        if v in pruned:
            continue
        tip = np.asarray(vertices[v], dtype=np.float64)
        leaf = int(np.argmin(np.linalg.norm(raw.joints - tip, axis=1)))
        j = leaf
        while raw.parents[j] >= 0 and len(children[int(raw.parents[j])]) == 1:
            j = int(raw.parents[j])
        root = raw.joints[int(raw.parents[j])] if raw.parents[j] >= 0 else raw.joints[j]
        if len(leaves) and np.any(np.linalg.norm(leaves - tip, axis=1) < np.linalg.norm(leaves - root, axis=1)):
            continue
        out.append({"vertex": v, "stage": f"template {template}".strip(),
                    "reason": "no leaf of the template's skeleton reaches past the middle of this "
                              "limb (no slot of the template takes it)"})
    return sorted(out, key=lambda d: d["vertex"])
