"""Head and neck: where the neck and the head joints go along the line from the body to the head tip."""
from __future__ import annotations

from skelframe_plugins.toolkit.anatomy import narrowest_fraction

__all__ = ["head_and_neck"]


def head_and_neck(line, head_fraction, neck_fraction) -> tuple[float, float]:
    """Where the head and neck joints go on the line shoulders → head tip.

    ``"auto"``: the head joint at the throat, the narrowest contour between 30% and 75% of the
    line (where the skull starts: measured at 0.54 on the fox, 0.61 on the horse), and the
    neck halfway from the shoulders to it.
    """
    hf = (narrowest_fraction(line, 0.3, 0.75, 0.5) if head_fraction == "auto" else float(head_fraction))
    nf = 0.5 * hf if neck_fraction == "auto" else float(neck_fraction)
    return hf, min(nf, 0.95 * hf)
