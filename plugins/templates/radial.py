"""Template ``radial``: a body and one chain per arm, for creatures like an octopus.

The symmetry search reports a class of more than two like branches at one node (section 3.2:
an invariance by rotation of angle 2π/#U); that node is the ``body``, the arms are the class's
branches, the head is the rest of the axis. Arms are numbered from the longest, turning
counter-clockwise seen from the head, so names are stable across runs.
"""
from __future__ import annotations

import numpy as np

from skelframe import hookimpl
from skelframe.errors import StageError
from skelframe.context import RunContext
from skelframe.stages import Template

from skelframe_plugins.toolkit.anatomy import SkeletonBuilder, detection_evidence, limb_line, sample_path
from skelframe_plugins.toolkit.body_graph import analyse_graph
from skelframe_plugins.toolkit.params import is_int


def rings_its_hub(body, node, arms) -> bool:
    """Whether the branches ``arms`` radiate all around ``node``, as a ring of arms does.

    The caller passes every branch of the node but the body's way to the head: the arms of
    an octopus that the symmetry search split into two classes still ring their hub together.

    The middle of each arm's centre line is taken, and the plane that fits those points best
    (the plane of the ring: perpendicular to a squid's arms, which all point forward; the
    floor of an octopus whose arms lie spread). A ring surrounds its hub: the node, seen in
    that plane, lies inside the convex hull of the arms' middles. A fan of like branches
    (tail feathers, the feathers of a wing, a hand's fingers) leaves its node at one side,
    on that hull's boundary or outside it. No number: inside or not.

    Parameters
    ----------
    body : BodyGraph
    node : int
        The node the class of like branches leaves.
    arms : list of int
        The first node of each branch.

    Returns
    -------
    bool
    """
    from scipy.spatial import ConvexHull, QhullError

    mids = np.array([limb_line(body, node, w).at(0.5) for w in arms])          # (k, 3)
    c = mids.mean(axis=0)
    _, _, vt = np.linalg.svd(mids - c)
    e1, e2 = vt[0], vt[1]                       # the ring's plane
    flat = np.stack([(mids - c) @ e1, (mids - c) @ e2], axis=1)                  # (k, 2)
    hub = np.array([(body.pos[node] - c) @ e1, (body.pos[node] - c) @ e2])
    try:
        eq = ConvexHull(flat).equations
    except (QhullError, ValueError):
        return False                            # the middles lie on a line: a fan
    return bool(np.all(eq[:, :2] @ hub + eq[:, 2] < 0))


def radial_class(body):
    """(node, members) of the largest symmetry class of more than two branches, or None."""
    best = None
    for s in body.sym["steps"]:
        for c in s.get("classes", []):
            if len(c) > 2 and (best is None or len(c) > len(best[1])):
                best = (s["node"], c)
    return best


class RadialTemplate(Template):
    """Radial symmetry (an octopus): a body joint, the head, one chain of joints per arm.

    Parameters
    ----------
    arm_joints : int
        Joints per arm (evenly spaced along its centre line, the last near the tip).
    head_joints : int
        Joints between the body and the head tip.
    """

    name = "radial"

    def __init__(self, arm_joints=4, head_joints=1):
        self.arm_joints = arm_joints
        self.head_joints = head_joints

    def validate(self):
        for p, lo in (("arm_joints", 1), ("head_joints", 0)):
            self._check(is_int(getattr(self, p), lo, 20), p, f"an integer {lo}-20")

    def match(self, mesh, field, graph, skeleton, context=None):
        body = analyse_graph(mesh, field, graph, RunContext.ensure(context).store(graph))
        ev = detection_evidence(body)
        rc = radial_class(body)
        ev["radial_class"] = len(rc[1]) if rc else 0
        # more than two like limbs around one node, and not a biped/quadruped's two girdles.
        # A bilateral body also shows like branches at one node: a mirror pair and a part on
        # the mirror plane (two legs and a tail, two arms and the neck), three at most in the
        # usual case. So the score is the share of the class that one pair and one midline
        # part cannot explain, (k - 3) / k: 0 for three, 0.25 for four, 0.625 for eight.
        if not rc:
            ev["why"] = "needs a symmetry class of more than two like branches around one node"
            return 0.0, ev
        if ev.get("girdles", 0) >= 2:
            ev["why"] = f"{ev['girdles']} girdles on the axis: a biped or a quadruped"
            return 0.0, ev
        k = len(rc[1])
        if k <= 3:
            ev["why"] = (f"a class of {k} like branches is what a bilateral body shows too "
                         f"(a pair and a midline part)")
            return 0.0, ev
        node = rc[0]
        ax = body.axis
        toward_head = ax[ax.index(node) - 1] if node in ax and ax.index(node) > 0 else None
        around = [w for w in sorted(body.T.neighbors(node)) if w != toward_head]
        ev["rings_its_hub"] = rings_its_hub(body, node, around)
        if not ev["rings_its_hub"]:
            ev["why"] = (f"its {k} like branches fan out to one side of their node (feathers, fingers), "
                         f"they do not ring it")
            return 0.0, ev
        return (k - 3) / k, ev

    def run(self, mesh, field, graph, skeleton, context=None):
        body = analyse_graph(mesh, field, graph, RunContext.ensure(context).store(graph))
        rc = radial_class(body)
        if rc is None:
            raise StageError("radial template: no symmetry class of more than two branches "
                             "(try --template none or biped/quadruped)")
        node, arms = rc
        centre = body.pos[node]
        ax = body.axis
        head_line = sample_path(body, list(reversed(ax[:ax.index(node) + 1])))
        up = head_line.points[-1] - centre
        up = up / (np.linalg.norm(up) + 1e-300)
        lines = {w: limb_line(body, node, w) for w in arms}
        # stable order: start at the longest arm, turn counter-clockwise seen from the head
        ref = max(arms, key=lambda w: (lines[w].total, -w))
        e1 = lines[ref].at(0.5) - centre
        e1 = e1 - (e1 @ up) * up
        e1 /= np.linalg.norm(e1) + 1e-300
        e2 = np.cross(up, e1)

        def angle(w):
            if w == ref:
                # exactly 0: computed, it is +-1e-16 and could wrap to 2 pi, renaming every arm
                return 0.0
            d = lines[w].at(0.5) - centre
            return float(np.arctan2(d @ e2, d @ e1)) % (2 * np.pi)

        order = sorted(arms, key=lambda w: (angle(w), w))
        sk = SkeletonBuilder()
        root = sk.add("body", centre, None)
        parent = root
        for k in range(self.head_joints):
            parent = sk.add(f"head_{k + 1:02d}" if self.head_joints > 1 else "head",
                            head_line.at((k + 1) / (self.head_joints + 1)), parent)
        sk.add("head_end", head_line.points[-1], parent)
        for a, w in enumerate(order):
            ln = lines[w]
            parent = root
            for k in range(self.arm_joints):
                fr = 0.05 + 0.9 * k / max(self.arm_joints - 1, 1)
                parent = sk.add(f"arm_{a + 1:02d}_{k + 1:02d}", ln.at(fr), parent, label=f"arm_{a + 1:02d}")
        info = {"template": "radial", "arms": len(order), "evidence": detection_evidence(body),
                "frame": {"up": up.round(4).tolist(), "forward": e1.round(4).tolist(),
                          "left": e2.round(4).tolist()}}
        return sk.build("radial", info)


@hookimpl
def register_templates(register):
    register(RadialTemplate)
