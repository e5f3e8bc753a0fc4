"""Exporter ``bvh``: ``skeleton.bvh``, the hierarchy and its rest pose as one frame of motion.

Written for picky readers (Blender, MotionBuilder, bvhio):

- ``HIERARCHY`` with one ``ROOT``; children as ``JOINT`` blocks; every leaf has an
  ``End Site``. ``OFFSET`` of a joint = its rest position minus its parent's; the root's
  ``OFFSET`` is its rest position and its position channels are absolute (the usual
  reading: the channel values replace the offset).
- Channels are uniform: ``CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation
  Yrotation`` on the root, ``CHANNELS 3 Zrotation Xrotation Yrotation`` on every joint.
- ``MOTION`` with ``Frames: 1``, ``Frame Time:`` (1 / ``fps``) and one line holding the rest
  pose: the root position, then zeros.
- Names: every character outside ``[A-Za-z0-9_]`` becomes ``_`` (no ``:``, ``.`` or spaces),
  a leading digit gets a ``_`` prefix, and duplicates get ``_2``, ``_3`` ...
- Numbers are written positionally with the shortest digits that round-trip
  (``numpy.format_float_positional``): always a ``.`` decimal, never an exponent, whatever
  the locale.
- End Site offset: along the direction of the leaf's incoming bone, :data:`END_SITE_FRACTION`
  of its length (a zero-length bone borrows the direction and length of the nearest
  non-degenerate ancestor bone), but never shorter than :data:`END_SITE_MIN` file units, so
  readers that make a bone of the last segment (Blender) get a short bone pointing the right
  way instead of a zero-length one they would replace (see :data:`END_SITE_MIN`).
- A skeleton with several roots gets one extra root joint at the origin
  (``skelframe_root``), since BVH allows one hierarchy.

No comments are written (many readers reject them). The coordinate options (``scale``,
``up_axis``, ``source_up_axis``, same meaning as for the USD exporter) are recorded in
``skeleton.json`` under ``config.export.bvh``, where the pipeline keeps every exporter's
parameters.
"""
from __future__ import annotations

import math
import re

import numpy as np

from skelframe import hookimpl
from skelframe.atomic import atomic_path
from skelframe.stages import Exporter

from skelframe_plugins.lib.axes import AXES, SOURCE_AXES, convert_points, source_up_axis
from skelframe_plugins.lib.names import make_unique

__all__ = ["BvhExporter", "bvh_names", "end_site_offsets", "bvh_document", "format_number",
           "END_SITE_FRACTION", "END_SITE_MIN"]

#: End Site length as a fraction of the leaf's incoming bone ...
END_SITE_FRACTION = 0.25
#: ... and at least this many file units. Blender's BVH importer takes any bone whose tail is
#: within 0.001 file units of its head for a zero-length one and moves the tail 0.1 units up
#: (times its import scale, which scales both sides alike, so the limit is 0.001 in the file's
#: own units whatever the import scale): in small units (a skeleton in metres with 4 mm toes,
#: or one written with a small ``scale``) a quarter of a short leaf bone falls under the limit
#: and the leaf comes out as a bone 0.1 units long pointing up, tens of times its real length.
#: Twice the limit leaves room for the importer's single-precision arithmetic. The choice over rescaling
#: the file: the coordinates stay those of skeleton.json times ``scale``, exactly; only a leaf
#: bone shorter than END_SITE_MIN / END_SITE_FRACTION = 0.008 units gets an End Site longer
#: than a quarter of it. (A skeleton whose bones themselves are shorter than 0.001 units is
#: beyond any End Site: Blender lengthens those bones too; export it with a larger ``scale``.)
END_SITE_MIN = 0.002
ROOT_CHANNELS = "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
JOINT_CHANNELS = "CHANNELS 3 Zrotation Xrotation Yrotation"
EXTRA_ROOT = "skelframe_root"


def format_number(x: float) -> str:
    """Shortest round-trip positional decimal: ``'0.5'``, ``'-0.0000008489'``, ``'42'``."""
    x = float(x) + 0.0          # no "-0"
    if not math.isfinite(x):
        raise ValueError(f"cannot write {x!r} to a BVH file")
    return np.format_float_positional(x, unique=True, trim="-")


def bvh_names(names) -> list[str]:
    """Names safe for picky BVH readers, unique.

    Parameters
    ----------
    names : sequence of str, length j

    Returns
    -------
    list of str, length j
        ``[A-Za-z_][A-Za-z0-9_]*`` each, first occurrences of duplicates unchanged.
    """
    safe = []
    for n in names:
        s = re.sub(r"[^A-Za-z0-9_]", "_", str(n))
        if not s or s[0].isdigit():
            s = "_" + s
        safe.append(s)
    return make_unique(safe)


def end_site_offsets(joints: np.ndarray, parents: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """End Site offset of every leaf (see the module notes); zeros elsewhere.

    Along the leaf's incoming bone (or the nearest non-degenerate ancestor bone, or ``up``),
    ``max(END_SITE_FRACTION * length, END_SITE_MIN)`` long.

    Parameters
    ----------
    joints : (j, 3) float
        Rest positions, in the output coordinates.
    parents : (j,) int
        Parents before children, -1 for a root.
    up : (3,) float, optional
        Direction for a leaf with no non-degenerate ancestor bone (default ``+y``).

    Returns
    -------
    (j, 3) float64
    """
    c = np.asarray(joints, dtype=np.float64)
    p = np.asarray(parents, dtype=np.int64)
    j = len(c)
    up = np.array([0.0, 1.0, 0.0]) if up is None else np.asarray(up, dtype=np.float64)
    has_child = np.zeros(j, dtype=bool)
    has_child[p[p >= 0]] = True
    lengths = np.array([np.linalg.norm(c[i] - c[p[i]]) if p[i] >= 0 else 0.0 for i in range(j)])
    positive = lengths[lengths > 0]
    fallback = float(np.median(positive)) if len(positive) else 1.0
    out = np.zeros((j, 3))
    for leaf in np.nonzero(~has_child)[0]:
        k = leaf
        while k >= 0 and p[k] >= 0 and lengths[k] == 0:
            k = p[k]
        if k >= 0 and p[k] >= 0 and lengths[k] > 0:
            bone, length = c[k] - c[p[k]], lengths[k]
        else:
            length = fallback
            bone = length * up / np.linalg.norm(up)
        if END_SITE_FRACTION * length >= END_SITE_MIN:
            out[leaf] = END_SITE_FRACTION * bone
        else:
            out[leaf] = END_SITE_MIN / length * bone
    return out


def bvh_document(joints: np.ndarray, parents: np.ndarray, names, frame_time: float = 1 / 30,
                 up: np.ndarray | None = None) -> str:
    """The text of a one-frame BVH file.

    Parameters
    ----------
    joints : (j, 3) float
        Rest positions in the output coordinates.
    parents : (j,) int
        Parents before children, -1 for a root (several roots get an extra root).
    names : sequence of str, length j
        Already safe and unique (see :func:`bvh_names`).
    frame_time : float
        Seconds per frame.
    up : (3,) float, optional
        Passed to :func:`end_site_offsets`.

    Returns
    -------
    str
        Lines joined with ``\\n``, ending with a newline.
    """
    c = np.asarray(joints, dtype=np.float64)
    p = np.asarray(parents, dtype=np.int64)
    names = list(names)
    roots = np.nonzero(p < 0)[0]
    if len(c) == 0:
        raise ValueError("cannot write a BVH file without joints")
    if len(roots) > 1:
        extra = make_unique(names + [EXTRA_ROOT])[-1]
        c = np.vstack([np.zeros((1, 3)), c])
        p = np.concatenate([[-1], np.where(p >= 0, p + 1, 0)])
        names = [extra] + names
    children: list[list[int]] = [[] for _ in range(len(c))]
    for i in range(1, len(c)):
        children[p[i]].append(i)
    end = end_site_offsets(c, p, up)

    def vec(v) -> str:
        return " ".join(format_number(x) for x in v)

    lines = ["HIERARCHY"]
    order: list[int] = []   # joints in the order their channels appear
    # iterative depth-first walk: ("open", i, depth) then ("close", i, depth)
    stack: list[tuple[str, int, int]] = [("open", 0, 0)]
    while stack:
        what, i, d = stack.pop()
        tab = "\t" * d
        if what == "close":
            if not children[i]:
                lines += [f"{tab}\tEnd Site", f"{tab}\t{{", f"{tab}\t\tOFFSET {vec(end[i])}", f"{tab}\t}}"]
            lines.append(f"{tab}}}")
            continue
        order.append(i)
        if i == 0:
            lines += [f"ROOT {names[0]}", "{", f"\tOFFSET {vec(c[0])}", f"\t{ROOT_CHANNELS}"]
        else:
            lines += [f"{tab}JOINT {names[i]}", f"{tab}{{", f"{tab}\tOFFSET {vec(c[i] - c[p[i]])}",
                      f"{tab}\t{JOINT_CHANNELS}"]
        stack.append(("close", i, d))
        stack.extend(("open", k, d + 1) for k in reversed(children[i]))
    frame = [format_number(x) for x in c[0]] + ["0"] * (3 * len(order))
    lines += ["MOTION", "Frames: 1", f"Frame Time: {format_number(frame_time)}", " ".join(frame)]
    return "\n".join(lines) + "\n"


class BvhExporter(Exporter):
    """skeleton.bvh: joint hierarchy with the rest pose as a single frame (Blender, MotionBuilder)."""

    name = "bvh"
    filename = "skeleton.bvh"
    default = True

    def __init__(self, scale: float = 1.0, up_axis: str = "Y", source_up_axis: str = "Y",
                 fps: float = 30.0):
        self.scale = scale
        self.up_axis = up_axis
        self.source_up_axis = source_up_axis
        self.fps = fps

    def validate(self):
        self._check(self.up_axis in AXES, "up_axis", "'Y' or 'Z'")
        self._check(self.source_up_axis in SOURCE_AXES, "source_up_axis", "'Y', 'Z' or 'auto'")
        for p in ("scale", "fps"):
            v = getattr(self, p)
            self._check(isinstance(v, (int, float)) and not isinstance(v, bool)
                        and math.isfinite(v) and v > 0, p, "a positive number")

    def write(self, result, path):
        self.validate()
        sk = result.skeleton
        source = source_up_axis(result, self.source_up_axis, "export.bvh")
        joints = convert_points(sk.joints, float(self.scale), source, self.up_axis)
        up = np.array([0.0, 1.0, 0.0]) if self.up_axis == "Y" else np.array([0.0, 0.0, 1.0])
        text = bvh_document(joints, sk.parents, bvh_names(sk.names), 1.0 / float(self.fps), up)
        with atomic_path(path) as tmp:
            with open(tmp, "w", encoding="ascii", newline="\n") as fh:
                fh.write(text)


@hookimpl
def register_exporters(register):
    register(BvhExporter)
