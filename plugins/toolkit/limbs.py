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
from skelframe_plugins.toolkit.body_graph import BodyGraph, arc_end_level
from skelframe_plugins.lib.contours import cap_level

__all__ = ["Trunk", "side_of_pair", "line_from", "add_chain", "add_tail", "add_extras"]


class Trunk:
    """The axis split into neck (E to head), spine (B to E) and tail (beyond B), with the limbs.

    ``E`` and ``B`` are the last two girdles on the axis from the head
    (:func:`skelframe_plugins.toolkit.anatomy.find_girdles`): the shoulders and the pelvis.

    Parameters
    ----------
    body : BodyGraph
        From :func:`skelframe_plugins.toolkit.body_graph.analyse_graph`.
    kind : str
        The template's name, for the error message (``"bird"``).

    Attributes
    ----------
    body : BodyGraph
        The ``body`` given.
    E, B : Girdle
        The shoulders and the pelvis.
    others : list of Girdle
        The girdles nearer the head than ``E`` (antennae, a second pair of arms ...).
    spine : Line
        Centre line from the pelvis ``B`` to the shoulders ``E``.
    neck : Line
        Centre line from the shoulders ``E`` to the head's tip.
    tail_path : list of int or None
        The axis from ``B`` to its end (a tail), or None when the axis ends at ``B``; see
        :func:`add_tail`.
    front, hind : list of Line, length 2
        The centre lines of the limbs at ``E`` and at ``B``, in the order of
        ``Girdle.limbs`` (:func:`side_of_pair` tells left from right).

    Raises
    ------
    StageError
        The axis has fewer than two girdles: one clear line that names ``kind`` and
        suggests ``--template none``.
    """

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
        # a limb's last joint (toe, hand_end) at the centre of its end cap, not on the tip vertex
        self.front = [_cut_at_cap(body, ln) for ln in self.front]
        self.hind = [_cut_at_cap(body, ln) for ln in self.hind]

    def down(self) -> np.ndarray:
        """The mean direction of the four limbs, from girdle to tip (down, for a standing animal).

        Returns
        -------
        (3,) float64
            The mean of the four vectors from each limb line's first point to its last, not
            normalised.
        """
        v = [ln.points[-1] - ln.points[0] for ln in self.front + self.hind]
        return np.mean(v, axis=0)


def _cut_at_cap(body: BodyGraph, line: Line) -> Line:
    """``line`` ending at the centre of its tip's end cap instead of on the tip vertex.

    The tip vertex is the farthest point of a flat foot or a blunt hand from the head, and
    moves across it when the head click moves; the cap's centre
    (:func:`skelframe_plugins.lib.contours.cap_level`, one limb radius in from a rounded or
    flat end, where artists put a toe joint) depends on the limb's shape. The samples past
    the cap's contour are moved onto its centre; the lengths stay those of the whole limb,
    so a fraction of the line means what it meant before (a joint at 97 % of a leg lands
    on the cap's centre), and ``length`` no longer adds up along the moved samples.

    Parameters
    ----------
    body : BodyGraph
    line : Line
        A limb's line, ending at a leaf (:func:`limb_line`); any other line is returned as is.

    Returns
    -------
    Line
        A new line with as many samples (``line`` itself when the tip has no cap: a pointed
        tip or a stub).
    """
    a, b = line.arcs[-1]
    if not body.is_leaf(b) or b == body.head:
        return line
    e = body.arc(a, b)
    f_tip = arc_end_level(e, b)
    cap = cap_level(body.mesh, body.values, e, body.pos[b], f_tip, arc_end_level(e, a))
    if cap is None:
        return line
    t, c = cap
    past = np.array([line.arcs[i] == (a, b) and abs(line.levels[i] - f_tip) <= abs(t - f_tip)
                     for i in range(len(line.points))])
    past[-1] = True
    P = line.points.copy()
    P[past] = c
    return Line(P, line.length.copy(), list(line.arcs), list(line.levels),
                None if line.widths is None else line.widths.copy())


def side_of_pair(lines: list[Line], origin: np.ndarray, frame: BodyFrame) -> list[str]:
    """Which limb of a pair is left and which right, from the body's left axis.

    Parameters
    ----------
    lines : list of Line, length 2
        The pair's centre lines (``Trunk.front`` or ``Trunk.hind``); each line's fourth
        sample (or its last, for a shorter line) is compared.
    origin : (3,) float64
        The girdle's position (``body.pos[girdle.node]``).
    frame : BodyFrame
        The body's frame (:func:`skelframe_plugins.toolkit.anatomy.body_frame`).

    Returns
    -------
    list of str
        ``["l", "r"]`` or ``["r", "l"]``, one side per line in order (the first line is
        ``"l"`` on a tie): the ``side`` to pass to :func:`add_chain`.

    Raises
    ------
    IndexError
        Fewer than two lines, or a line without samples.
    """
    s = [float((ln.points[min(len(ln.points) - 1, 3)] - origin) @ frame.left) for ln in lines]
    return ["l", "r"] if s[0] >= s[1] else ["r", "l"]


def line_from(p: np.ndarray, line: Line) -> Line:
    """``line`` with the point ``p`` put in front of it (a limb that starts at a girdle joint).

    Parameters
    ----------
    p : (3,) float
        The new first point.
    line : Line
        A line with at least one sample; it is not modified.

    Returns
    -------
    Line
        A new line of ``q + 1`` samples: lengths recomputed from ``p``, the first sample's
        arc and level repeated for ``p``, and a NaN width for it (when ``line`` has widths).

    Raises
    ------
    IndexError
        ``line`` has no samples.
    """
    P = np.concatenate([np.asarray(p, float)[None], line.points])
    L = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    W = None if line.widths is None else np.concatenate([[np.nan], line.widths])
    return Line(P, L, [line.arcs[0]] + list(line.arcs), [line.levels[0]] + list(line.levels), W)


def add_chain(sk: SkeletonBuilder, line: Line, parent: int, names: list[str], fracs: list[float],
              side: str = "") -> int:
    """Joints along ``line`` at the given length fractions, each child of the previous.

    Parameters
    ----------
    sk : SkeletonBuilder
        The skeleton being built; the joints are added to it.
    line : Line
        The limb's centre line.
    parent : int
        Index of the joint the chain hangs from (the chest, the hips).
    names : list of str
        The joints' names, without the side (``["thigh", "shin", "foot"]``).
    fracs : list of float
        Where each joint goes, as fractions of ``line.total`` (:meth:`Line.at`); as many as
        ``names`` (extra entries of the longer list are ignored).
    side : str, optional
        ``"l"`` or ``"r"`` (from :func:`side_of_pair`): appended as ``_l`` / ``_r`` to every
        name; ``""`` for none.

    Returns
    -------
    int
        Index of the chain's last joint (``parent`` when no joint was added).

    Raises
    ------
    ValueError
        A joint of one of these names is already in ``sk``.
    """
    suffix = f"_{side}" if side else ""
    for name, fr in zip(names, fracs):
        parent = sk.add(f"{name}{suffix}", line.at(fr), parent)
    return parent


def add_tail(sk: SkeletonBuilder, body: BodyGraph, path: list, parent: int, frame: BodyFrame,
             count: int, back: float, end_joint: bool = False) -> list:
    """Joints ``tail_01 … tail_NN`` along the tail, closer together near the root.

    The first is pushed toward the back, the last is at 58% of the tail (``tail_end`` at
    the tip with ``end_joint``).

    Parameters
    ----------
    sk : SkeletonBuilder
        The skeleton being built; the joints are added to it.
    body : BodyGraph
        From :func:`skelframe_plugins.toolkit.body_graph.analyse_graph`.
    path : list of int
        The tail's nodes from the pelvis (``Trunk.tail_path``).
    parent : int
        Index of the joint the tail hangs from (the hips).
    frame : BodyFrame
        The body's frame: ``tail_01`` moves toward ``frame.up``.
    count : int
        Number of ``tail_NN`` joints.
    back : float
        How far ``tail_01`` moves toward the back, as in :func:`toward_surface`.
    end_joint : bool, optional
        Also add ``tail_end`` at 97% of the tail.

    Returns
    -------
    list of int
        Indices of ``tail_01 … tail_NN`` in order (``tail_end`` is not in it).

    Raises
    ------
    KeyError
        Two consecutive nodes of ``path`` are not joined by an arc.
    ValueError
        ``sk`` already has a joint named ``tail_NN`` or ``tail_end``.
    """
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

    Parameters
    ----------
    sk : SkeletonBuilder
        The skeleton being built, its trunk and limbs already added; the chains are added to it.
    body : BodyGraph
        From :func:`skelframe_plugins.toolkit.body_graph.analyse_graph`.
    trunk_ : Trunk
        The body's trunk (its shoulders ``E`` tell ears from other appendages).
    frame : BodyFrame
        The body's frame, for the sides of a pair.
    attach : dict of int to int
        Axis node -> index of the joint its branches hang from; a branch of another axis
        node hangs from the placed joint nearest to the node.
    used : set of (int, int)
        ``(axis node, neighbour)`` pairs a template slot already took (the limbs, the tail).

    Returns
    -------
    list of str
        The name of each chain's first joint (``ear_l``, ``appendage_01`` ...), in the
        order added.

    Raises
    ------
    ValueError
        ``sk`` has no joint yet for a branch with no ``attach`` entry, or already has a
        joint of one of the new names.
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
