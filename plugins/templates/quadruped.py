"""Template ``quadruped`` (paper section 4.2).

Corrections to the raw embedding, as the paper lists them: the pelvis moves toward the back;
the spine gets three joints, shifted toward the rear where it bends most; scapula joints go
between the shoulders and each front leg, hip joints between the pelvis and each hind leg;
legs, neck, head and tail are split into anatomically placed joints (elbow and wrist, knee
and hock, paws).

Where the joints go, in the body's own frame (up = away from the feet, forward = pelvis to
shoulders, left = up × forward):

* ``hips``: the pelvis node pushed ``back`` of the way from its contour centre to the back.
* ``spine_01..``: centre line pelvis → shoulders at fractions ``spine_fractions``, pushed back.
* ``chest``: the shoulder node, pushed back; ``neck`` and ``head`` at fractions of the line
  shoulders → head tip, ``head_end`` near the tip.
* front leg: ``shoulder`` (scapula) beside the chest, ``upper_arm`` above the point where the
  leg leaves the trunk, ``forearm`` (elbow) there — the elbow of a quadruped sits at the
  bottom of the rib cage — ``hand`` (wrist) at the sharpest bend in the lower leg, ``hand_end``.
* hind leg: ``hip``, ``thigh`` above where the leg leaves the trunk, ``shin`` (knee/stifle)
  there, ``foot`` (hock) at the sharpest bend, ``toe`` near the tip.
* ``tail_01..`` along the tail, if the axis goes on past the pelvis.
"""
from __future__ import annotations

import numpy as np

from skelframe import hookimpl
from skelframe.context import RunContext
from skelframe.stages import Template

from skelframe_plugins.toolkit.anatomy import (SkeletonBuilder, bend_fraction, body_frame, detection_evidence,
                                               toward_surface)
from skelframe_plugins.toolkit.body_graph import analyse_graph
from skelframe_plugins.toolkit.head_neck import head_and_neck
from skelframe_plugins.toolkit.limbs import Trunk, add_extras, add_tail, line_from, side_of_pair
from skelframe_plugins.toolkit.params import check_fractions, is_int, is_number


def floor_normal(tr, body) -> np.ndarray:
    """Up for a standing quadruped: the normal of the plane through its four feet, toward the
    body (the legs themselves slant, so their mean direction tilts). Falls back to minus the
    legs' mean direction when the feet are nearly in a line."""
    tips = np.array([ln.points[-1] for ln in tr.front + tr.hind])
    c = tips.mean(axis=0)
    _, s, vt = np.linalg.svd(tips - c)
    n = vt[2]
    if s[1] < 1e-3 * (s[0] + 1e-300):
        n = -tr.down()
    mid = (body.pos[tr.E.node] + body.pos[tr.B.node]) / 2
    return n if (mid - c) @ n > 0 else -n


class QuadrupedTemplate(Template):
    """Quadruped (section 4.2): pelvis and spine toward the back, scapulae, hips, legs, neck, tail.

    Parameters
    ----------
    back : float
        How far the spine joints move from the contour centre toward the back (0 = centre,
        1 = on the surface).
    hips_back : float
        The same for the pelvis (``hips``), which sits lower in the trunk than the spine.
    spine_fractions : list of float
        Where the spine joints sit on the line pelvis → shoulders; the default three lean
        toward the rear, where a quadruped's back bends.
    neck_fraction, head_fraction : float or "auto"
        Where ``neck`` and ``head`` sit on the line shoulders → head tip; ``"auto"``: the head
        at the throat (the narrowest contour), the neck halfway to it. The fixed defaults
        scored better against the artists' rigs in ../shared/data (docs/evaluation.md).
    tail_joints : int
        Joints along the tail.
    leg_top : float
        Height of the upper arm and thigh joints, as a fraction of the height from the floor
        to the back; they sit above the elbow or knee (the upper bone of a standing leg is
        near vertical).
    pelvis_fraction : float
        Where the pelvis and the hip joints sit on the line pelvis node → shoulders: a little
        in front of the branching node, which for a tailed animal is the root of the tail.
    end_joints : bool
        Add ``head_end``, ``hand_end`` and ``tail_end`` leaves at the tips (artists' rigs often
        end at the head, the paws and two thirds down the tail).
    extras : {"none", "chains"}
        What to do with extremities no slot takes (ears, a trunk, extra limbs): leave them out
        (the artists' rigs in ../shared/data have no ear joints), or give each a chain of two
        joints (``ear_l``, ``ear_end_l``, ``appendage_01`` ...).
    """

    name = "quadruped"

    def __init__(self, back=0.3, hips_back=0.25, spine_fractions=(0.2, 0.4, 0.6), neck_fraction=0.3,
                 head_fraction=0.5, tail_joints=3, leg_top=0.85, pelvis_fraction=0.2, end_joints=False,
                 extras="none"):
        self.extras = extras
        self.back = back
        self.hips_back = hips_back
        self.leg_top = leg_top
        self.pelvis_fraction = pelvis_fraction
        self.end_joints = end_joints
        self.spine_fractions = spine_fractions
        self.neck_fraction = neck_fraction
        self.head_fraction = head_fraction
        self.tail_joints = tail_joints

    def validate(self):
        for p in ("back", "hips_back", "leg_top"):
            self._check(is_number(getattr(self, p), 0, 1), p, "a number in [0, 1]")
        check_fractions(self, "spine_fractions")
        self._check(isinstance(self.end_joints, bool), "end_joints", "true or false")
        self._check(is_number(self.pelvis_fraction, 0, 0.5, open_hi=True), "pelvis_fraction", "a number in [0, 0.5)")
        for p in ("neck_fraction", "head_fraction"):
            v = getattr(self, p)
            self._check(v == "auto" or is_number(v, 0, 1, True, True), p, '"auto" or a number in (0, 1)')
        self._check(is_int(self.tail_joints, 1, 12), "tail_joints", "an integer 1-12")
        self._check(self.extras in ("none", "chains"), "extras", '"none" or "chains"')

    def match(self, mesh, field, graph, skeleton, context=None):
        body = analyse_graph(mesh, field, graph, RunContext.ensure(context).store(graph))
        ev = detection_evidence(body)
        if "dot_hips" not in ev:
            ev["why"] = (f"needs two girdles (pairs of like limbs) on the symmetry axis, found "
                         f"{ev['girdles']}")
            return 0.0, ev
        return min(ev["dot_hips"], ev["dot_shoulders"]), ev

    def run(self, mesh, field, graph, skeleton, context=None):
        body = analyse_graph(mesh, field, graph, RunContext.ensure(context).store(graph))
        tr = Trunk(body, "quadruped")
        fr = body_frame(floor_normal(tr, body), body.pos[tr.E.node] - body.pos[tr.B.node])
        sk = SkeletonBuilder()
        sp = tr.spine
        floor_h = float(np.min(mesh.vertices @ fr.up))
        V = mesh.vertices
        Vup = V @ fr.up
        Vflat = V - np.outer(Vup, fr.up)

        def back_height(p):
            """Height of the back above ``p``: the highest vertex close to the vertical through
            it (within 3% of the mesh's size, widened until some vertex is found). Close, so
            that a horse's neck, rising in front of its withers, does not count."""
            d = np.linalg.norm(Vflat - (p - (p @ fr.up) * fr.up), axis=1)
            for r in (0.03, 0.06, 0.12, 1.0):
                near = d < r * mesh.scale
                if near.any():
                    return float(Vup[near].max())
            return float(Vup.max())

        # the joint at the top of each leg (shoulder ball, hip ball): above the elbow or knee,
        # at ``leg_top`` of the height from the floor to the back there
        roots = {}
        for lines, girdle in ((tr.front, tr.E), (tr.hind, tr.B)):
            for ln, w in zip(lines, girdle.limbs):
                # above the elbow or knee: the upper bone of a standing leg is near vertical. A
                # front leg leaves the trunk behind its elbow, so its free part (its middle)
                # says where it stands
                p = ln.at(bend_fraction(ln, 0.2, 0.55, 0.3) if girdle is tr.B else 0.6)
                h = floor_h + self.leg_top * (back_height(p) - floor_h)
                roots[(girdle.node, w)] = p + (h - p @ fr.up) * fr.up
        # the pelvis sits a little in front of the branching node (which for a tailed animal
        # is the root of the tail), and the hip joints level with it
        ih = min(sp.index_at(self.pelvis_fraction), len(sp.points) - 2)
        # the hip balls sit in the rear part of the pelvis, behind its centre
        hip_fwd = sp.points[sp.index_at(0.6 * self.pelvis_fraction)] @ fr.forward
        for w in tr.B.limbs:
            r = roots[(tr.B.node, w)]
            roots[(tr.B.node, w)] = r + (hip_fwd - r @ fr.forward) * fr.forward
        hips = sk.add("hips", toward_surface(body, sp, ih, fr.up, self.hips_back), None)
        parent = hips
        f0 = sp.length[ih] / sp.total if sp.total else 0.0
        for k, x in enumerate(self.spine_fractions):
            i = sp.index_at(f0 + x * (1 - f0))
            parent = sk.add(f"spine_{k + 1:02d}", toward_surface(body, sp, i, fr.up, self.back), parent)
        chest_p = toward_surface(body, sp, len(sp.points) - 1, fr.up, self.back)
        chest = sk.add("chest", chest_p, parent)
        hf, nf = head_and_neck(tr.neck, self.head_fraction, self.neck_fraction)
        neck = sk.add("neck", tr.neck.at(nf), chest)
        head = sk.add("head", tr.neck.at(hf), neck)
        if self.end_joints:
            sk.add("head_end", tr.neck.at(0.97), head)

        used = set()
        hips_p = sk.joints[hips]
        for lines, girdle, top, base in ((tr.front, tr.E, chest_p, chest), (tr.hind, tr.B, hips_p, hips)):
            sides = side_of_pair(lines, body.pos[girdle.node], fr)
            for ln, w, sd in zip(lines, girdle.limbs, sides):
                used.add((girdle.node, w))
                root = roots[(girdle.node, w)]
                # the whole leg, from its top joint down the limb's centre line
                leg = line_from(root, ln)
                lateral = float((root - top) @ fr.left) * fr.left
                if girdle is tr.E:
                    j = sk.add(f"shoulder_{sd}", top + 0.7 * lateral, base)
                    j = sk.add(f"upper_arm_{sd}", root, j)
                    el = bend_fraction(leg, 0.3, 0.6, 0.45)
                    j = sk.add(f"forearm_{sd}", leg.at(el), j)
                    j = sk.add(f"hand_{sd}", leg.at(bend_fraction(leg, max(el + 0.2, 0.7), 0.95, 0.88)), j)
                    if self.end_joints:
                        sk.add(f"hand_end_{sd}", leg.at(0.98), j)
                else:
                    j = sk.add(f"hip_{sd}", top + 0.7 * lateral, base)
                    j = sk.add(f"thigh_{sd}", root, j)
                    kn = bend_fraction(leg, 0.25, 0.5, 0.38)
                    j = sk.add(f"shin_{sd}", leg.at(kn), j)
                    j = sk.add(f"foot_{sd}", leg.at(bend_fraction(leg, max(kn + 0.15, 0.55), 0.85, 0.68)), j)
                    sk.add(f"toe_{sd}", leg.at(0.97), j)
        tail = []
        if tr.tail_path:
            tail = add_tail(sk, body, tr.tail_path, hips, fr, self.tail_joints, self.back, self.end_joints)
        else:   # a tail the symmetry search did not put on the axis: the extra branch behind
            behind = [w for w in tr.B.extra]
            if behind:
                w = max(behind, key=lambda x: (float((body.pos[x] - body.pos[tr.B.node]) @ -fr.forward), -x))
                used.add((tr.B.node, w))
                tail = add_tail(sk, body, body.farthest_leaf_path(tr.B.node, w), hips, fr, self.tail_joints,
                                self.back, self.end_joints)
        extras = (add_extras(sk, body, tr, fr, {tr.E.node: chest, tr.B.node: hips}, used)
                  if self.extras == "chains" else [])
        info = {"template": "quadruped", "frame": {"up": fr.up.round(4).tolist(), "forward": fr.forward.round(4).tolist(),
                                                   "left": fr.left.round(4).tolist()},
                "evidence": detection_evidence(body), "tail": bool(tail), "extras": extras}
        return sk.build("quadruped", info)


@hookimpl
def register_templates(register):
    register(QuadrupedTemplate)
