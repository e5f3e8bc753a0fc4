"""Template ``biped``: the paper's quadruped reasoning applied to bipeds (section 4.2).

In the body's own frame (up = pelvis to shoulders, forward = where the feet point, left =
up × forward):

* ``hips``: the pelvis, midway between the two hip joints (the ``thigh`` joints), inside
  the pelvis; ``spine_01..`` on the line pelvis node → shoulders at ``spine_fractions``, pushed
  ``back`` of the way toward the back (the spine lies against the back, section 1.1);
  ``chest`` at the shoulder node, pushed back. (Without a thigh contour to measure, the
  pelvis node pushed back, as the spine.)
* ``neck`` and ``head`` at fractions of the line shoulders → head tip, ``head_end`` at the tip.
* arms: ``upper_arm`` (the shoulder joint, inside the deltoid) an arm radius in from the arm's
  root contour (the armpit) along the arm, toward the trunk; ``shoulder`` (clavicle) halfway
  from the top of the spine to it; ``forearm`` (elbow) at the sharpest bend of the arm's
  middle part (or ``elbow_fraction`` if the arm is straight), ``hand`` (wrist) at the bend
  near the end, ``hand_end`` at the finger tips.
* legs: ``thigh`` (the hip joint, the thigh's centre of rotation) above the centre of the
  thigh's cross-section a thigh radius below the crotch, one thigh radius above the crotch
  (the radius is the girth of the leg's upper third over 2π, at most half the distance
  between the two thighs); ``shin`` (knee) at the sharpest bend of the leg's middle, ``foot``
  (ankle) at the bend near the end, ``toe`` at the tip.
"""
from __future__ import annotations

import numpy as np

from skelframe import hookimpl
from skelframe.context import RunContext
from skelframe.stages import Template

from skelframe_plugins.toolkit.anatomy import (SkeletonBuilder, _index_at_length, _limb_radius, _line_from_index,
                                               bend_fraction, body_frame, detection_evidence, toward_surface)
from skelframe_plugins.toolkit.body_graph import analyse_graph
from skelframe_plugins.toolkit.limbs import Trunk, add_extras, line_from, side_of_pair
from skelframe_plugins.toolkit.params import check_fractions, is_number
from skelframe_plugins.toolkit.head_neck import head_and_neck

_HIP_DOWN = 1.0     # thigh radii down the leg's centre line where the thigh's centre is read
_HIP_UP = 1.0       # thigh radii above the crotch: the centre of the femoral head
_SHOULDER_IN = 1.0  # arm radii from the arm's root contour back toward the trunk
_CLAVICLE = 0.5     # the clavicle joint: this far from the top of the spine to the shoulder
#: a biped stands on its hind limbs, so they are not much shorter than the trunk they carry:
#: thigh to toe, a human's are 1.5-2 times the pelvis-to-shoulders length, a big-headed game
#: character's about 0.75. Hind "limbs" shorter than half the trunk are fins, flukes or tail
#: feathers (a dolphin's 0.20, a flying phoenix's 0.11 on the dev meshes); the biped abstains
_LEGS_TO_TRUNK = 0.5


def _hip_joints(lines, crotch_h: float, fr) -> list:
    """The hip joints (the thighs' centres of rotation) and each leg's centre line below its own.

    The leg's contours right under the crotch are pinched toward the saddle where the legs
    part, so each thigh's centre is read a thigh radius further down its centre line (the
    radius from the girth of the leg's upper third, and no more than half the distance between
    the two thighs' centres: two thighs side by side cannot be thicker than that, whatever a
    skirt or armour measures), and the joint is put above it, one radius above the crotch: a
    ball of the thigh's radius, sitting on the crotch, inside the pelvis. ``None`` (both legs)
    when a leg has no contour to measure.
    """
    radii = [_limb_radius(ln, 0.0, 0.33) for ln in lines]
    if any(r is None for r in radii):
        return [None, None]

    def centres(rs):
        idx = [_index_at_length(ln, _HIP_DOWN * r) for ln, r in zip(lines, rs)]
        return idx, [ln.points[i] for ln, i in zip(lines, idx)]

    idx, cs = centres(radii)
    gap = cs[0] - cs[1]
    half = 0.5 * float(np.linalg.norm(gap - (gap @ fr.up) * fr.up))
    if any(r > half for r in radii):
        radii = [min(r, half) for r in radii]
        idx, cs = centres(radii)
    return [(c + (crotch_h + _HIP_UP * r - float(c @ fr.up)) * fr.up, _line_from_index(ln, i))
            for ln, r, i, c in zip(lines, radii, idx, cs)]


def _shoulder_joint(ln, spine_top, fr):
    """The shoulder joint (the head of the humerus), inside the deltoid: the arm's root
    contour centre (the armpit, where the arm's contour closes, lies outside the joint) moved
    back along the arm's direction toward the trunk by the arm's radius, but no more than
    half its distance from the spine's top sideways."""
    root = ln.points[0]
    r = _limb_radius(ln, 0.0, 0.25)
    if r is None:
        return root.copy()
    ax = ln.points[_index_at_length(ln, 2 * r)] - root
    n = float(np.linalg.norm(ax))
    if n == 0:
        return root.copy()
    ax = ax / n
    move = _SHOULDER_IN * r
    side = abs(float(ax @ fr.left))
    if side > 0:
        move = min(move, 0.5 * abs(float((root - spine_top) @ fr.left)) / side)
    return root - move * ax


def facing(tr: Trunk, up: np.ndarray, mesh) -> tuple[np.ndarray, str]:
    """Forward direction of a biped: where its feet point.

    The axis is horizontal and across the line between the shoulders; its sign comes from the
    feet: a foot reaches further in front of the ankle (the toes) than behind it (the heel), so
    the centroid of the mesh's low vertices around each ankle (where the leg's centre line comes
    down to the foot's height) lies in front of it. When no foot is found, the legs' ends
    decide. Measured: right for Homer and brainstem (the artist's toes), wrong for the TOSCA
    gorilla, which is caught mid-stride with one foot far behind.
    """
    up = up / np.linalg.norm(up)
    V = np.asarray(mesh.vertices)
    h = V @ up
    floor, height = float(h.min()), float(np.ptp(h)) or 1.0

    def flat(p):
        return p - np.outer(p @ up, up) if p.ndim == 2 else p - (p @ up) * up

    lateral = flat(tr.front[0].points[0] - tr.front[1].points[0])
    axis = np.cross(lateral, up)
    if np.linalg.norm(axis) == 0:
        return np.cross(up, [1.0, 0, 0]), "undetermined"
    axis /= np.linalg.norm(axis)
    def ankle(ln):
        """Where the leg comes down to the foot: its first point below the foot's height."""
        below = np.flatnonzero(ln.points @ up < floor + 0.07 * height)
        return ln.points[below[0]] if len(below) else ln.at(0.85)

    ankles = [ankle(ln) for ln in tr.hind]
    dist = np.stack([np.linalg.norm(flat(V) - flat(a), axis=1) for a in ankles])
    low = h < floor + 0.06 * height
    feet = 0.0
    for k, ln in enumerate(tr.hind):
        # this leg's foot: low, nearer this ankle than the other one, within 15% of the height
        near = low & (dist[k] <= dist.min(axis=0)) & (dist[k] < 0.15 * height)
        if near.sum() >= 3:
            feet += float((V[near].mean(axis=0) - ankles[k]) @ axis)
    if abs(feet) > 1e-3 * max(ln.total for ln in tr.hind):
        return np.sign(feet) * axis, "feet"
    ends = float(sum((ln.points[-1] - a) @ axis for ln, a in zip(tr.hind, ankles)))
    return (np.sign(ends) or 1.0) * axis, "leg ends (no foot found)"


class BipedTemplate(Template):
    """Biped: spine toward the back, clavicles, hips, elbows and knees at the bends, hands, feet.

    Parameters
    ----------
    back : float
        How far the spine (and ``chest``) move from the contour centre toward the back; the
        pelvis lies between the hip joints (it moves so only when no thigh can be measured).
    spine_fractions : list of float
        Where the spine joints sit on the line pelvis → shoulders.
    neck_fraction, head_fraction : float or "auto"
        Where ``neck`` and ``head`` sit on the line shoulders → head tip; ``"auto"``: the head
        at the narrowest contour (the neck's top), the neck halfway to it. The fixed
        defaults scored better against the artist's rig in ../shared/data.
    elbow_fraction, knee_fraction : float
        Fallback positions along a straight arm or leg.
    end_joints : bool
        Add ``hand_end`` leaves at the finger tips.
    head_end : bool
        Add a ``head_end`` leaf at the top of the head (artists' rigs often stop at ``head``).
    extras : {"none", "chains"}
        What to do with extremities no slot takes (ears, a trunk, extra limbs): leave them out
        (the artists' rigs in ../shared/data have no ear joints), or give each a chain of two
        joints (``ear_l``, ``ear_end_l``, ``appendage_01`` ...).
    """

    name = "biped"

    def __init__(self, back=0.3, spine_fractions=(0.33, 0.67), neck_fraction=0.3,
                 head_fraction=0.6, elbow_fraction=0.45, knee_fraction=0.5, end_joints=False, head_end=False,
                 extras="none"):
        self.back = back
        self.end_joints = end_joints
        self.head_end = head_end
        self.extras = extras
        self.spine_fractions = spine_fractions
        self.neck_fraction = neck_fraction
        self.head_fraction = head_fraction
        self.elbow_fraction = elbow_fraction
        self.knee_fraction = knee_fraction

    def validate(self):
        self._check(is_number(self.back, 0, 1), "back", "a number in [0, 1]")
        check_fractions(self, "spine_fractions")
        for p in ("neck_fraction", "head_fraction"):
            v = getattr(self, p)
            self._check(v == "auto" or is_number(v, 0, 1, True, True), p, '"auto" or a number in (0, 1)')
        for p in ("elbow_fraction", "knee_fraction"):
            self._check(is_number(getattr(self, p), 0, 1, True, True), p, "a number in (0, 1)")
        self._check(isinstance(self.end_joints, bool), "end_joints", "true or false")
        self._check(isinstance(self.head_end, bool), "head_end", "true or false")
        self._check(self.extras in ("none", "chains"), "extras", '"none" or "chains"')

    def match(self, mesh, field, graph, skeleton, context=None):
        body = analyse_graph(mesh, field, graph, RunContext.ensure(context).store(graph))
        ev = detection_evidence(body)
        if "dot_hips" not in ev:
            ev["why"] = (f"needs two girdles (pairs of like limbs) on the symmetry axis, found "
                         f"{ev['girdles']}")
            return 0.0, ev
        tr = Trunk(body, "biped")
        ratio = float(np.mean([ln.total for ln in tr.hind])) / max(tr.spine.total, 1e-300)
        ev["legs_to_trunk"] = round(ratio, 4)
        if ratio < _LEGS_TO_TRUNK:
            ev["why"] = (f"the hind limbs are {ratio:.2f} times the trunk's length, less than "
                         f"{_LEGS_TO_TRUNK}: too short to stand on (fins, flukes, tail feathers?)")
            return 0.0, ev
        return 1.0 - min(ev["dot_hips"], ev["dot_shoulders"]), ev

    def run(self, mesh, field, graph, skeleton, context=None):
        body = analyse_graph(mesh, field, graph, RunContext.ensure(context).store(graph))
        tr = Trunk(body, "biped")
        up = body.pos[tr.E.node] - body.pos[tr.B.node]
        fwd, facing_from = facing(tr, up, mesh)
        fr = body_frame(up, fwd)
        sk = SkeletonBuilder()
        sp = tr.spine
        # the hip joints first: the pelvis joint lies between them
        hind_sides = side_of_pair(tr.hind, body.pos[tr.B.node], fr)
        hip_at = _hip_joints(tr.hind, float(body.pos[tr.B.node] @ fr.up), fr)
        if all(h is not None for h in hip_at):
            hips_p = 0.5 * (hip_at[0][0] + hip_at[1][0])
        else:
            hips_p = toward_surface(body, sp, 0, -fr.forward, self.back)
        hips = sk.add("hips", hips_p, None)
        parent = hips
        for k, x in enumerate(self.spine_fractions):
            parent = sk.add(f"spine_{k + 1:02d}", toward_surface(body, sp, sp.index_at(x), -fr.forward, self.back), parent)
        chest_p = toward_surface(body, sp, len(sp.points) - 1, -fr.forward, self.back)
        chest = sk.add("chest", chest_p, parent)
        hf, nf = head_and_neck(tr.neck, self.head_fraction, self.neck_fraction)
        neck = sk.add("neck", tr.neck.at(nf), chest)
        head = sk.add("head", tr.neck.at(hf), neck)
        if self.head_end:
            sk.add("head_end", tr.neck.points[-1], head)

        used = set()
        top_p = body.pos[tr.E.node]
        for ln, w, sd in zip(tr.front, tr.E.limbs, side_of_pair(tr.front, body.pos[tr.E.node], fr)):
            used.add((tr.E.node, w))
            ball = _shoulder_joint(ln, top_p, fr)
            j = sk.add(f"shoulder_{sd}", top_p + _CLAVICLE * (ball - top_p), chest)
            j = sk.add(f"upper_arm_{sd}", ball, j)
            el = bend_fraction(ln, 0.3, 0.65, self.elbow_fraction)
            j = sk.add(f"forearm_{sd}", ln.at(el), j)
            j = sk.add(f"hand_{sd}", ln.at(bend_fraction(ln, max(el + 0.2, 0.7), 0.92, 0.82)), j)
            if self.end_joints:
                sk.add(f"hand_end_{sd}", ln.points[-1], j)
        for ln, w, sd, ha in zip(tr.hind, tr.B.limbs, hind_sides, hip_at):
            used.add((tr.B.node, w))
            if ha is None:    # no contour to measure the thigh by: above the crotch
                root = ln.points[0]
                rise = float((hips_p - root) @ fr.up) * fr.up
                thigh_p, rest = root + 0.6 * rise, ln
            else:
                thigh_p, rest = ha
            j = sk.add(f"thigh_{sd}", thigh_p, hips)
            # the whole leg from the hip joint; the ankle first (where the foot turns forward),
            # then the knee: at a clear bend between them, else halfway (armour and clothes
            # make small wiggles that are no knee)
            leg = line_from(thigh_p, rest)
            an = bend_fraction(leg, 0.75, 0.95, 0.88)
            kn = bend_fraction(leg, 0.35 * an, 0.65 * an, self.knee_fraction * an, min_angle_deg=30.0)
            j = sk.add(f"shin_{sd}", leg.at(kn), j)
            j = sk.add(f"foot_{sd}", leg.at(an), j)
            sk.add(f"toe_{sd}", ln.points[-1], j)
        extras = (add_extras(sk, body, tr, fr, {tr.E.node: chest, tr.B.node: hips}, used)
                  if self.extras == "chains" else [])
        info = {"template": "biped", "frame": {"up": fr.up.round(4).tolist(), "forward": fr.forward.round(4).tolist(),
                                               "left": fr.left.round(4).tolist(), "forward_from": facing_from},
                "evidence": detection_evidence(body), "extras": extras}
        return sk.build("biped", info)


@hookimpl
def register_templates(register):
    register(BipedTemplate)
