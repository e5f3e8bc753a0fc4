"""The anatomy vocabulary of joint names and labels, in one place for the tools.

Artists' rigs name joints in many ways (``b_RightUpperArm_06``, ``thigh_l``, ``mixamorig:LeftFoot``);
skelframe's templates label them (``upper_arm_l``, ``spine_02``). The evaluation reads limbs
and sides from these words (which joints are the front limbs, which the hind ones), and the
pictures colour joints by side and trunk. Both use the sets and functions below.
"""
from __future__ import annotations

import re

__all__ = ["GIRDLE", "FRONT", "HIND", "LEFT", "RIGHT", "TRUNK", "tokens", "limb_of", "side_of", "is_trunk"]

#: words of the girdles and the trunk: a joint so named belongs to no limb, so a scapula or
#: a hip joint inserted between the trunk and a limb is not taken as the limb's start
GIRDLE = frozenset({"shoulder", "clavicle", "scapula", "collar", "collarbone", "hip", "hips", "pelvis",
                    "root", "spine", "chest", "neck", "head", "tail", "torso", "body"})
#: words of the front limbs (arms, forelegs)
FRONT = frozenset({"arm", "upperarm", "forearm", "lowerarm", "hand", "elbow", "wrist", "humerus",
                   "radius", "ulna", "finger", "fingers", "thumb", "palm", "front", "fore", "foreleg"})
#: words of the hind limbs (legs)
HIND = frozenset({"leg", "upleg", "upperleg", "lowerleg", "thigh", "shin", "calf", "knee", "foot", "feet",
                  "ankle", "toe", "toes", "femur", "tibia", "fibula", "hind", "rear", "heel"})
#: side words
LEFT = frozenset({"l", "left", "lf", "lft"})
RIGHT = frozenset({"r", "right", "rt", "rgt"})
#: words the pictures colour as the trunk (a joint with no side word)
TRUNK = frozenset({"head", "neck", "spine", "chest", "hips", "hip", "pelvis", "tail", "root", "torso", "jaw"})


def tokens(s: str) -> list[str]:
    """The lower-case words of a name: ``b_RightUpperArm_06`` -> ``['b', 'right', 'upper', 'arm', '06']``.

    Parameters
    ----------
    s : str

    Returns
    -------
    list of str
    """
    s = re.sub(r"([a-z])([A-Z])", r"\1_\2", s)
    s = re.sub(r"([A-Za-z])(\d)|(\d)([A-Za-z])", lambda m: "_".join(g for g in m.groups() if g), s)
    return [t for t in re.split(r"[^a-z0-9]+", s.lower()) if t]


def limb_of(s: str) -> str | None:
    """``"front"``, ``"hind"`` or ``None`` (a girdle, the trunk, or no limb word) for a name or label.

    Parameters
    ----------
    s : str

    Returns
    -------
    str or None
    """
    words = tokens(s)
    t = set(words) | {a + b for a, b in zip(words, words[1:])}   # "upper", "arm" -> "upperarm"
    if t & GIRDLE:
        return None
    if t & FRONT:
        return "front"
    if t & HIND:
        return "hind"
    return None


def side_of(s: str) -> str | None:
    """``"l"``, ``"r"`` or ``None`` from a label or joint name (``thigh_l``, ``b_LeftLeg01``).

    Parameters
    ----------
    s : str

    Returns
    -------
    str or None
        None when the name has no side word, or words of both sides.
    """
    t = set(tokens(s))
    if t & LEFT and not t & RIGHT:
        return "l"
    if t & RIGHT and not t & LEFT:
        return "r"
    return None


def is_trunk(s: str) -> bool:
    """Whether a name or label has one of the :data:`TRUNK` words."""
    return bool(set(tokens(s)) & TRUNK)
