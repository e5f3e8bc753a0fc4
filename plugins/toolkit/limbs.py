"""Building blocks of the biped and quadruped templates: trunk, limbs, tail, extras.

Both templates share the same reasoning (paper section 4.2, "le même raisonnement peut
s'appliquer pour un bipède"): the pelvis and the spine move toward the back, girdle joints
(scapulae or clavicles, hips) are inserted between the trunk and each limb, and each limb,
the neck and the tail are split into joints at anatomical fractions of their centre line,
moved to the sharpest bend where the limb is bent.
"""
from __future__ import annotations

import numpy as np

from skelframe.errors import StageError

from skelframe_plugins.toolkit.anatomy import BodyFrame, Line, SkeletonBuilder, find_girdles, limb_line, sample_path, toward_surface
from skelframe_plugins.toolkit.body_graph import BodyGraph

__all__ = ["Trunk", "side_of_pair", "line_from", "add_chain", "add_tail", "add_extras"]


class Trunk:
    """The axis split into neck (E to head), spine (B to E) and tail (beyond B)."""

    def __init__(self, body: BodyGraph, kind: str):
        g = find_girdles(body)
        if len(g) < 2:
            raise StageError(f"{kind} template: the symmetry axis has {len(g)} branching node(s) "
                             f"with a pair of limbs; shoulders and hips are needed (try --template none)")
        self.body = body
        self.E, self.B = g[-2], g[-1]
        self.others = g[:-2]
        ax = body.axis
        iE, iB = ax.index(self.E.node), ax.index(self.B.node)
        self.spine = sample_path(body, list(reversed(ax[iE:iB + 1])))   # pelvis -> shoulders
        self.neck = sample_path(body, list(reversed(ax[:iE + 1])))     # shoulders -> head
        self.tail_path = ax[iB:] if iB < len(ax) - 1 else None
        self.front = [limb_line(body, self.E.node, w) for w in self.E.limbs]
        self.hind = [limb_line(body, self.B.node, w) for w in self.B.limbs]

    def down(self) -> np.ndarray:
        """Mean direction of the four limbs, girdle to tip."""
        v = [ln.points[-1] - ln.points[0] for ln in self.front + self.hind]
        return np.mean(v, axis=0)


def side_of_pair(lines: list[Line], origin: np.ndarray, frame: BodyFrame) -> list[str]:
    """``["l", "r"]`` or ``["r", "l"]`` for a pair of limbs, from the body's left axis."""
    s = [float((ln.points[min(len(ln.points) - 1, 3)] - origin) @ frame.left) for ln in lines]
    return ["l", "r"] if s[0] >= s[1] else ["r", "l"]


def line_from(p: np.ndarray, line: Line) -> Line:
    """``line`` with the point ``p`` put in front of it."""
    P = np.concatenate([np.asarray(p, float)[None], line.points])
    L = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    W = None if line.widths is None else np.concatenate([[np.nan], line.widths])
    return Line(P, L, [line.arcs[0]] + list(line.arcs), [line.levels[0]] + list(line.levels), W)


def add_chain(sk: SkeletonBuilder, line: Line, parent: int, names: list[str], fracs: list[float],
              side: str = "") -> int:
    """Joints along ``line`` at the given length fractions, each child of the previous."""
    suffix = f"_{side}" if side else ""
    for name, fr in zip(names, fracs):
        parent = sk.add(f"{name}{suffix}", line.at(fr), parent)
    return parent


def add_tail(sk: SkeletonBuilder, body: BodyGraph, path: list, parent: int, frame: BodyFrame,
             count: int, back: float, end_joint: bool = False) -> list:
    """``tail_01 … tail_NN`` along the tail, the first pushed toward the back, the last at
    58% of the tail, closer together near the root (``tail_end`` at the tip with
    ``end_joint``)."""
    line = sample_path(body, path)
    idx = []
    for k in range(count):
        # artists' tails (fox, rignet_2982) bunch their joints toward the root
        fr = 0.58 * (k / (count - 1)) ** 1.3 if count > 1 else 0.0
        i = line.index_at(fr)
        p = toward_surface(body, line, i, frame.up, back * (1 - fr)) if k == 0 else line.at(fr)
        parent = sk.add(f"tail_{k + 1:02d}", p, parent)
        idx.append(parent)
    if end_joint:
        sk.add("tail_end", line.at(0.97), parent)
    return idx


def add_extras(sk: SkeletonBuilder, body: BodyGraph, trunk_: Trunk, frame: BodyFrame,
               attach: dict, used: set) -> list[str]:
    """Chains for the off-axis branches no template slot took (ears, extra limbs).

    Branches between the shoulders and the head are ``ear``\\ s when paired, else
    ``appendage_NN``; anything else is an ``appendage_NN``. Each gets two joints.
    """
    added = []
    count = 0
    ax = body.axis
    iE = ax.index(trunk_.E.node)
    for u in ax:
        if body.is_leaf(u):
            continue
        free = [w for w in body.T.neighbors(u) if w not in ax and (u, w) not in used]
        if not free:
            continue
        lines = [limb_line(body, u, w) for w in free]
        parent = attach.get(u)
        if parent is None:
            # nearest joint already placed
            p = body.pos[u]
            parent = int(np.argmin([np.linalg.norm(np.asarray(j) - p) for j in sk.joints]))
        head_side = ax.index(u) < iE
        sides = side_of_pair(lines, body.pos[u], frame) if len(free) == 2 else [""] * len(free)
        for ln, sd in zip(lines, sides):
            if head_side and len(free) == 2:
                base = "ear"
            else:
                count += 1
                base = f"appendage_{count:02d}"
            add_chain(sk, ln, parent, [base, f"{base}_end"], [0.05, 0.95], sd)
            added.append(f"{base}{'_' + sd if sd else ''}")
    return added
